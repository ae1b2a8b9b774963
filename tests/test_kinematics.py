"""robomem.kinematics: serial chains from URDF, FK against pybullet, IK, path validation."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from robomem.errors import FormatError, InputError, SourceNotFoundError, UsageError
from robomem.kinematics import (
    CollisionChecker,
    Joint,
    MotionChecks,
    PathCheck,
    Reachability,
    SerialChain,
    validate_path,
)

ROOT = Path(__file__).resolve().parents[1]
PR2 = ROOT / "examples" / "robots" / "pr2_right_arm.urdf"
READY = np.array([0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4])


def panda_urdf() -> Path:
    pybullet_data = pytest.importorskip("pybullet_data")
    return Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"


def angle(a, b) -> float:
    """The rotation angle between unit quaternions (rad), from the chords: exact when small."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    b = b if np.dot(a, b) >= 0 else -b
    return 4.0 * math.atan2(np.linalg.norm(a - b), np.linalg.norm(a + b))


def rotation(q) -> np.ndarray:
    """The rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def random_q(chain: SerialChain, rng: np.random.Generator, margin: float = 0.0) -> np.ndarray:
    lo = np.where(np.isfinite(chain.lower), chain.lower + margin, -math.pi)
    hi = np.where(np.isfinite(chain.upper), chain.upper - margin, math.pi)
    return rng.uniform(lo, hi)


def within_limits(chain: SerialChain, q) -> bool:
    return bool(np.all(q >= chain.lower) and np.all(q <= chain.upper))


def planar() -> SerialChain:
    """Two links of 1.0 and 0.5 m in the xy plane, both joints about z."""
    return SerialChain(
        [
            Joint("shoulder", "revolute", axis=(0, 0, 1), lower=-3.0, upper=3.0),
            Joint("elbow", "revolute", xyz=(1, 0, 0), axis=(0, 0, 1), lower=-3.0, upper=3.0),
            Joint("tool", "fixed", xyz=(0.5, 0, 0)),
        ],
        base_link="base",
        tip_link="tool",
    )


# --- the Panda against pybullet ---------------------------------------------------------


@pytest.fixture(scope="module")
def pybullet_panda():
    pb = pytest.importorskip("pybullet")
    urdf = panda_urdf()
    cid = pb.connect(pb.DIRECT)
    robot = pb.loadURDF(str(urdf), useFixedBase=True, physicsClientId=cid)
    links = {
        pb.getJointInfo(robot, j, physicsClientId=cid)[12].decode(): j
        for j in range(pb.getNumJoints(robot, physicsClientId=cid))
    }
    yield pb, cid, robot, links
    pb.disconnect(cid)


def _set(pb, cid, robot, q) -> None:
    for j, v in enumerate(q):
        pb.resetJointState(robot, j, float(v), physicsClientId=cid)


def _pybullet_pose_in_double(pb, cid, robot, link: int, q) -> tuple[np.ndarray, np.ndarray]:
    """The link frame's position and rotation matrix from pybullet's double-precision
    Jacobians (getLinkState reports float32 only).

    For a point x of the link, column i of the linear Jacobian is ``z_i × (x − p_i)``
    and column i of the angular one is ``z_i``. Joints 1 and 2 of the Panda both sit at
    ``p = (0, 0, 0.333)`` with independent axes, so ``x − p`` solves the stacked
    ``[z_1]_× d = a_1``, ``[z_2]_× d = a_2``. The frame's axes are the differences of
    the points at its origin and at its unit vectors. ``localPosition`` is in the link
    frame (pybullet 3.2.6: a zero offset gives the link frame's origin, not the centre
    of mass, as test_panda_jacobian_matches_pybullet shows for panda_hand).
    """
    joints = [*map(float, q), 0.0, 0.0]
    zeros = [0.0] * len(joints)
    pivot = np.array([0.0, 0.0, 0.333])

    def point(local) -> np.ndarray:
        lin, ang = pb.calculateJacobian(
            robot, link, list(local), joints, zeros, zeros, physicsClientId=cid
        )
        lin, ang = np.array(lin), np.array(ang)
        cross = [
            np.array([[0, -z[2], z[1]], [z[2], 0, -z[0]], [-z[1], z[0], 0]]) for z in ang.T[:2]
        ]
        d, *_ = np.linalg.lstsq(np.vstack(cross), np.concatenate(lin.T[:2]), rcond=None)
        return pivot + d

    origin = point(np.zeros(3))
    axes = np.stack([point(e) - origin for e in np.eye(3)], axis=1)
    return origin, axes


@pytest.mark.parametrize("tip", ["panda_link8", "panda_hand"])
def test_panda_fk_matches_pybullet(pybullet_panda, tip):
    """Our FK against pybullet's for random configurations.

    getLinkState reports float32: for panda_link8 (whose centre of mass is its frame)
    its position is ours rounded to float32 (within half a float32 ulp); the hand's is
    derived from its centre-of-mass frame in float32, so within a few 1e-7 m. In double
    precision, through calculateJacobian, both agree to 1e-9 m and 1e-9 in rotation.
    """
    pb, cid, robot, links = pybullet_panda
    chain = SerialChain.from_urdf(panda_urdf(), "panda_link0", tip)
    assert chain.dof == 7
    assert chain.joint_names == tuple(f"panda_joint{k}" for k in range(1, 8))
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = random_q(chain, rng)
        _set(pb, cid, robot, q)
        state = pb.getLinkState(
            robot, links[tip], computeForwardKinematics=True, physicsClientId=cid
        )
        position, orientation = chain.fk(q)
        reported = np.array(state[4])
        if tip == "panda_link8":
            half_ulp = np.spacing(np.abs(reported).astype(np.float32)).astype(float) / 2
            assert np.all(np.abs(position - reported) <= half_ulp + 1e-12)
        else:
            assert np.abs(position - reported).max() < 5e-7
        assert angle(orientation, np.array(state[5])) < 1e-6
        origin, axes = _pybullet_pose_in_double(pb, cid, robot, links[tip], q)
        assert np.abs(position - origin).max() < 1e-9
        assert np.abs(rotation(orientation) - axes).max() < 1e-9


@pytest.mark.parametrize("tip", ["panda_link8", "panda_hand"])
def test_panda_jacobian_matches_pybullet(pybullet_panda, tip):
    pb, cid, robot, links = pybullet_panda
    chain = SerialChain.from_urdf(panda_urdf(), "panda_link0", tip)
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = random_q(chain, rng)
        joints = [*q.tolist(), 0.0, 0.0]
        lin, ang = pb.calculateJacobian(
            robot,
            links[tip],
            [0.0, 0.0, 0.0],
            joints,
            [0.0] * 9,
            [0.0] * 9,
            physicsClientId=cid,
        )
        jac = chain.jacobian(q)
        assert jac.shape == (6, 7)
        assert np.abs(jac[:3] - np.array(lin)[:, :7]).max() < 1e-12
        assert np.abs(jac[3:] - np.array(ang)[:, :7]).max() < 1e-12


def test_jacobian_matches_finite_differences():
    chain = SerialChain.from_urdf(PR2, "base_link", "r_gripper_tool_frame")
    rng = np.random.default_rng(2)
    h = 1e-6
    for _ in range(10):
        q = random_q(chain, rng, 0.01)
        jac = chain.jacobian(q)
        for i in range(chain.dof):
            dq = np.zeros(chain.dof)
            dq[i] = h
            (pa, _), (pb_, _) = chain.fk(q + dq), chain.fk(q - dq)
            np.testing.assert_allclose(jac[:3, i], (pa - pb_) / (2 * h), atol=1e-8)


# --- the PR2 arm -------------------------------------------------------------------------


def test_pr2_chain_and_fk_by_hand():
    chain = SerialChain.from_urdf(PR2, "torso_lift_link", "r_wrist_roll_link")
    assert chain.dof == 7
    assert chain.joint_names == (
        "r_shoulder_pan_joint",
        "r_shoulder_lift_joint",
        "r_upper_arm_roll_joint",
        "r_elbow_flex_joint",
        "r_forearm_roll_joint",
        "r_wrist_flex_joint",
        "r_wrist_roll_joint",
    )
    assert np.isinf(chain.lower[[4, 6]]).all() and np.isinf(chain.upper[[4, 6]]).all()
    np.testing.assert_allclose(
        chain.lower[[0, 1, 2, 3, 5]], [-2.2853981634, -0.5236, -3.9, -2.3213, -2.18]
    )
    # Stretched forwards: shoulder 0.188 m to the right, 0.1 + 0.4 + 0.321 m out.
    position, orientation = chain.fk(np.zeros(7))
    np.testing.assert_allclose(position, [0.821, -0.188, 0.0], atol=1e-15)
    np.testing.assert_allclose(orientation, [0, 0, 0, 1], atol=1e-15)
    # Pan 90° to the left: the stretched arm points along +y from the shoulder.
    position, _ = chain.fk([math.pi / 2, 0, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(position, [0.0, -0.188 + 0.821, 0.0], atol=1e-12)
    q = np.array([0.0, 0.0, 0.0, -math.pi / 2, 0.0, 0.0, 0.0])
    position, _ = chain.fk(q)  # elbow flex −90° about y turns the forearm from +x to +z
    np.testing.assert_allclose(position, [0.5, -0.188, 0.321], atol=1e-12)
    # From the base, with the prismatic torso and the tool frame: 8 joints.
    whole = SerialChain.from_urdf(PR2, "base_link", "r_gripper_tool_frame")
    assert whole.dof == 8 and whole.joint_names[0] == "torso_lift_joint"
    position, _ = whole.fk([0.2, *np.zeros(7)])
    np.testing.assert_allclose(position, [-0.05 + 1.001, -0.188, 0.739675 + 0.2], atol=1e-12)


def test_tool_offset():
    chain = SerialChain.from_urdf(
        PR2, "torso_lift_link", "r_wrist_roll_link", tool_offset=[0.18, 0.0, 0.0]
    )
    tool = SerialChain.from_urdf(PR2, "torso_lift_link", "r_gripper_tool_frame")
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = random_q(chain, rng)
        np.testing.assert_allclose(chain.fk(q)[0], tool.fk(q)[0], atol=1e-14)
    turned = SerialChain.from_urdf(
        PR2, "torso_lift_link", "r_wrist_roll_link", tool_offset=[0, 0, 0, 0, 0, 1, 0]
    )
    _, orientation = turned.fk(np.zeros(7))
    assert angle(orientation, np.array([0, 0, 1.0, 0])) < 1e-12


# --- inverse kinematics ------------------------------------------------------------------


def _chains():
    yield "pr2", SerialChain.from_urdf(PR2, "torso_lift_link", "r_wrist_roll_link")
    yield "pr2 tool", SerialChain.from_urdf(PR2, "base_link", "r_gripper_tool_frame")
    urdf = panda_urdf()
    yield "panda hand", SerialChain.from_urdf(urdf, "panda_link0", "panda_hand")
    yield "panda link8", SerialChain.from_urdf(urdf, "panda_link0", "panda_link8")


@pytest.mark.parametrize("full_pose", [False, True], ids=["position", "pose"])
def test_ik_round_trips(full_pose):
    """Random q → FK → IK from a nearby seed (and from the default seed) → FK."""
    rng = np.random.default_rng(4)
    for name, chain in _chains():
        far = 0
        for _ in range(100):
            q = random_q(chain, rng, 0.05)
            position, orientation = chain.fk(q)
            target_o = orientation if full_pose else None
            nearby = q + rng.uniform(-0.1, 0.1, chain.dof)
            for seed in (nearby, None):
                got = chain.solve(position, target_o, seed, tolerance=1e-6)
                if got is None:
                    assert seed is None, f"{name}: failed from a nearby seed"
                    far += 1
                    continue
                assert within_limits(chain, got)
                p, o = chain.fk(got)
                assert np.linalg.norm(p - position) <= 1e-6
                if full_pose:
                    assert angle(o, orientation) <= 1e-3
        assert far <= 3, f"{name}: {far} of 100 failed from the default seed"


def test_ik_respects_limits_and_refuses_the_unreachable():
    chain = SerialChain.from_urdf(PR2, "torso_lift_link", "r_wrist_roll_link")
    rng = np.random.default_rng(5)
    # Targets all over a 3 m cube: most out of reach. Every configuration returned,
    # solved or not, is within the limits.
    targets = rng.uniform(-1.5, 1.5, (200, 3))
    joints, ok = chain.solve_path(targets, restarts=2)
    assert joints.shape == (200, 7) and ok.dtype == bool
    assert all(within_limits(chain, q) for q in joints)
    # Nothing farther than 0.1 + 0.4 + 0.321 m from the shoulder is solved.
    reach = np.linalg.norm(targets - [0.0, -0.188, 0.0], axis=1)
    assert ok.any() and not ok[reach > 0.821 + 1e-4].any()
    for q, good, target in zip(joints, ok, targets, strict=True):
        if good:
            assert np.linalg.norm(chain.fk(q)[0] - target) <= 1e-4
    assert chain.solve([2.0, 0.0, 0.0]) is None
    # A planar arm whose elbow bends one way only (0.2 <= q2 <= 2.5): from a seed on
    # the other side it leaves the limit and ends elbow up; a target that needs
    # |q2| < 0.2 (almost stretched) is refused.
    one_way = SerialChain(
        [
            Joint("shoulder", "continuous", axis=(0, 0, 1)),
            Joint("elbow", "revolute", xyz=(1, 0, 0), axis=(0, 0, 1), lower=0.2, upper=2.5),
        ],
        tool_offset=(0.5, 0, 0),
    )
    got = one_way.solve([1.0, 0.5, 0.0], seed=[0.5, -1.0], restarts=0, tolerance=1e-10)
    np.testing.assert_allclose(got, [0.0, math.pi / 2], atol=1e-9)
    stretched, _ = one_way.fk([0.0, 0.1])  # within reach, but only with q2 = ±0.1
    assert one_way.solve(stretched) is None
    joints, ok = one_way.solve_path([stretched])
    assert not ok[0]
    np.testing.assert_allclose(joints[0][1], 0.2)  # as close as the limit allows


def test_ik_within_limits_on_the_panda():
    chain = SerialChain.from_urdf(panda_urdf(), "panda_link0", "panda_hand")
    rng = np.random.default_rng(6)
    solved = 0
    for _ in range(30):
        q = random_q(chain, rng)
        q[3] = chain.upper[3]  # joint 4 at its upper limit (0: stretched)
        position, orientation = chain.fk(q)
        got = chain.solve(position + rng.uniform(-0.05, 0.05, 3), orientation, q)
        if got is not None:
            assert within_limits(chain, got)
            solved += 1
    assert solved >= 20, solved


def test_solve_path_warm_start_continuity():
    chain = SerialChain.from_urdf(panda_urdf(), "panda_link0", "panda_hand")
    home, down = chain.fk(READY)
    t = np.linspace(0, 2 * math.pi, 60)
    positions = home + np.stack([0.1 * np.sin(t), 0.15 * np.sin(t), 0.1 * (1 - np.cos(t))], axis=1)
    orientations = np.tile(down, (len(t), 1))
    for o in (None, orientations):
        joints, ok = chain.solve_path(positions, o, READY)
        assert ok.all()
        steps = np.abs(np.diff(np.vstack([READY, joints]), axis=0)).max(axis=1)
        assert steps.max() < 0.1  # 1.6 cm apart in space: small steps in joint space
        # The same as solving point by point from the previous solution.
        warm = READY
        for k in range(len(t)):
            one = chain.solve(positions[k], None if o is None else o[k], warm)
            assert one is not None
            np.testing.assert_allclose(one, joints[k], atol=1e-12)
            warm = one
    # The first point starts from the seed: another seed, another first solution branch.
    elbow_other = READY.copy()
    elbow_other[0], elbow_other[2] = 1.5, -1.5
    joints, ok = chain.solve_path(positions[:1], None, elbow_other)
    assert ok.all()
    assert np.abs(joints[0] - chain.solve_path(positions[:1], None, READY)[0][0]).max() > 0.1


def test_solve_path_warm_start_skips_failures():
    chain = planar()
    positions = [[1.0, 0.5, 0.0], [5.0, 0.0, 0.0], [1.0, 0.55, 0.0]]
    joints, ok = chain.solve_path(positions, seed=[0.5, -1.0], restarts=0)
    assert ok.tolist() == [True, False, True]
    # The third point starts from the first solution (elbow down), not the failed attempt.
    assert joints[2][1] < 0 and abs(joints[2][1] - joints[0][1]) < 0.2


def test_planar_fk_and_ik_by_hand():
    chain = planar()
    position, orientation = chain.fk([math.pi / 6, math.pi / 3])
    np.testing.assert_allclose(position, [math.sqrt(3) / 2, 1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(
        orientation, [0, 0, math.sin(math.pi / 4), math.cos(math.pi / 4)], atol=1e-15
    )
    # (1, 0.5): elbow down from an elbow-down seed: q = (2 atan 0.5, −90°).
    got = chain.solve([1.0, 0.5, 0.0], seed=[0.5, -1.0], tolerance=1e-10)
    np.testing.assert_allclose(got, [2 * math.atan(0.5), -math.pi / 2], atol=1e-9)
    got = chain.solve([1.0, 0.5, 0.0], seed=[-0.2, 1.0], tolerance=1e-10)
    np.testing.assert_allclose(got, [0.0, math.pi / 2], atol=1e-9)


def test_settings_and_arguments():
    chain = planar()
    with pytest.raises(UsageError, match="shape"):
        chain.fk([0.0])
    with pytest.raises(UsageError, match="finite"):
        chain.fk([0.0, math.nan])
    with pytest.raises(UsageError, match="orientation"):
        chain.solve([1, 0, 0], [0, 0, 0, 0])
    with pytest.raises(UsageError, match="damping"):
        chain.solve([1, 0, 0], damping=0.0)
    with pytest.raises(UsageError, match="max_iter"):
        chain.solve([1, 0, 0], max_iter=-1)
    with pytest.raises(UsageError, match="seed"):
        chain.solve([1, 0, 0], seed=[0, 0, 0])
    with pytest.raises(UsageError, match="positions"):
        chain.solve_path(np.zeros((4, 2)))
    with pytest.raises(UsageError, match="orientations"):
        chain.solve_path(np.zeros((4, 3)), np.zeros((3, 4)))
    with pytest.raises(UsageError, match="tool_offset"):
        SerialChain(list(chain.joints), tool_offset=[1, 2])
    with pytest.raises(UsageError, match="no movable joint"):
        SerialChain([Joint("a", "fixed")])
    with pytest.raises(UsageError, match="axis"):
        SerialChain([Joint("a", "revolute", axis=(0, 0, 0), lower=-1, upper=1)])
    with pytest.raises(UsageError, match="limits"):
        SerialChain([Joint("a", "prismatic", lower=1, upper=0)])
    with pytest.raises(UsageError, match="kind"):
        SerialChain([Joint("a", "planar")])  # type: ignore[arg-type]
    with pytest.raises(UsageError, match="3 numbers"):
        SerialChain([Joint("a", "continuous", axis=(0, 1))])  # type: ignore[arg-type]
    assert "shoulder" in repr(chain)


# --- validate_path -----------------------------------------------------------------------


class FakeSolver:
    """Two 'joints' equal to the target's x and y; a point is reachable when x >= 0.

    Records the seed of every call, to check the warm start.
    """

    dof = 2

    def __init__(self) -> None:
        self.seeds: list[object] = []

    def solve(self, position, orientation=None, seed=None):
        self.seeds.append(None if seed is None else np.asarray(seed).tolist())
        x, y, _ = np.asarray(position, dtype=float)
        return None if x < 0 else np.array([x, y])


class FakePathSolver(FakeSolver):
    def __init__(self) -> None:
        super().__init__()
        self.calls = 0

    def solve_path(self, positions, orientations=None, seed=None):
        self.calls += 1
        p = np.asarray(positions)
        ok = p[:, 0] >= 0
        return np.where(ok[:, None], p[:, :2], 99.0), ok

    def solve(self, position, orientation=None, seed=None):
        raise AssertionError("validate_path must use solve_path")


class Collides:
    """Configurations with y == 5 collide."""

    def in_collision(self, joints) -> bool:
        return bool(np.asarray(joints)[1] == 5.0)


def _path(xs):
    return np.array([[x, float(k), 0.0] for k, x in enumerate(xs)])


def test_protocols():
    assert isinstance(planar(), Reachability)
    assert isinstance(FakeSolver(), Reachability)
    assert isinstance(Collides(), CollisionChecker)
    assert not isinstance(object(), Reachability)


def test_validate_path_by_hand_point_by_point():
    solver = FakeSolver()
    # Points 0, 3, 4 and 7 unreachable (x < 0): 4 of 8.
    positions = _path([-1, 1, 2, -1, -1, 5, 6, -1])
    check = validate_path(positions, solver, seed=[0.5, 0.5])
    assert isinstance(check, PathCheck)
    assert check.reachable.tolist() == [False, True, True, False, False, True, True, False]
    assert check.unreachable_fraction == 0.5 and not check.accepted
    assert check.in_collision == 0 and check.seconds >= 0
    # Held at the ends, linear in between: points 3 and 4 are 1/3 and 2/3 of the way
    # from point 2 (2, 2) to point 5 (5, 5).
    np.testing.assert_allclose(
        check.joints,
        [[1, 1], [1, 1], [2, 2], [3, 3], [4, 4], [5, 5], [6, 6], [6, 6]],
    )
    # Warm start: the seed until a point was solved, then the last solution.
    assert solver.seeds == [
        [0.5, 0.5],
        [0.5, 0.5],
        [1.0, 1.0],
        [2.0, 2.0],
        [2.0, 2.0],
        [2.0, 2.0],
        [5.0, 5.0],
        [6.0, 6.0],
    ]


def test_validate_path_25_percent_rule():
    two_of_eight = _path([1, -1, 2, 3, 4, -1, 6, 7])
    check = validate_path(two_of_eight, FakeSolver())
    assert check.unreachable_fraction == 0.25 and check.accepted
    three_of_eight = _path([1, -1, 2, 3, -1, -1, 6, 7])
    assert not validate_path(three_of_eight, FakeSolver()).accepted
    assert validate_path(three_of_eight, FakeSolver(), max_unreachable=0.375).accepted
    none = validate_path(_path([-1, -1]), FakeSolver())
    assert none.unreachable_fraction == 1.0 and np.isnan(none.joints).all()


def test_validate_path_uses_solve_path_and_counts_collisions():
    solver = FakePathSolver()
    positions = _path([1, 2, -1, 3, 4, 5, 6, 7])  # point 2 unreachable; point 5 collides
    check = validate_path(positions, solver, collision=Collides())
    assert solver.calls == 1
    assert check.reachable.tolist() == [True, True, False, True, True, False, True, True]
    assert check.in_collision == 1 and check.unreachable_fraction == 0.25 and check.accepted
    # The solver's own values (99) are replaced by interpolation.
    # Point 2 halfway between (2, 1) and (3, 3); point 5 between (4, 4) and (6, 6).
    np.testing.assert_allclose(check.joints[2], [2.5, 2.0])
    np.testing.assert_allclose(check.joints[5], [5.0, 5.0])


def test_validate_path_with_a_real_chain():
    chain = planar()
    positions = [[1.0, 0.5, 0.0], [1.2, 0.3, 0.0], [3.0, 0.0, 0.0], [1.2, 0.4, 0.0]]
    check = validate_path(positions, chain, seed=[0.5, -1.0])
    assert check.reachable.tolist() == [True, True, False, True]
    np.testing.assert_allclose(check.joints[2], (check.joints[1] + check.joints[3]) / 2)
    with pytest.raises(UsageError, match="max_unreachable"):
        validate_path(positions, chain, max_unreachable=1.5)
    with pytest.raises(UsageError, match="empty"):
        validate_path(np.zeros((0, 3)), chain)
    with pytest.raises(UsageError, match="orientations"):
        validate_path(positions, chain, orientations=np.zeros((2, 4)))


def test_validate_path_rejects_bad_solver_output():
    class Wrong(FakeSolver):
        def solve(self, position, orientation=None, seed=None):
            return np.zeros(3)

    with pytest.raises(UsageError, match="shape"):
        validate_path(_path([1, 2]), Wrong())


# --- URDF errors -------------------------------------------------------------------------


def _urdf(tmp_path: Path, body: str, name: str = "robot.urdf") -> Path:
    path = tmp_path / name
    path.write_text(f'<?xml version="1.0"?>\n<robot name="r">\n{body}\n</robot>\n')
    return path


LINKS = '<link name="a"/><link name="b"/><link name="c"/>'
AB = (
    '<joint name="ab" type="revolute"><parent link="a"/><child link="b"/>'
    '<limit lower="-1" upper="1"/></joint>'
)
BC = '<joint name="bc" type="continuous"><parent link="b"/><child link="c"/></joint>'


def test_missing_file(tmp_path):
    with pytest.raises(SourceNotFoundError) as err:
        SerialChain.from_urdf(tmp_path / "nope.urdf", "a", "b")
    assert err.value.source == str(tmp_path / "nope.urdf")
    with pytest.raises(InputError, match="not a file"):
        SerialChain.from_urdf(tmp_path, "a", "b")


def test_malformed_xml(tmp_path):
    path = tmp_path / "bad.urdf"
    path.write_text('<robot name="r">\n<link name="a">\n</robot>\n')
    with pytest.raises(FormatError, match="malformed XML") as err:
        SerialChain.from_urdf(path, "a", "b")
    assert err.value.source == str(path) and err.value.location.startswith("line")
    other = tmp_path / "other.xml"
    other.write_text("<html/>")
    with pytest.raises(FormatError, match="robot"):
        SerialChain.from_urdf(other, "a", "b")


def test_external_entities_are_not_read(tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_text("SECRET")
    path = tmp_path / "xxe.urdf"
    path.write_text(
        f'<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY s SYSTEM "file://{secret}">]>\n'
        f'<robot name="r"><link name="a"/><link name="&s;"/><link name="b"/>{AB}</robot>\n'
    )
    with pytest.raises(FormatError) as err:
        SerialChain.from_urdf(path, "a", "b")
    assert "SECRET" not in str(err.value)


def test_unknown_links(tmp_path):
    path = _urdf(tmp_path, LINKS + AB + BC)
    with pytest.raises(UsageError, match="no link 'hand'.*links are: a, b, c") as err:
        SerialChain.from_urdf(path, "a", "hand")
    assert str(path) in str(err.value)
    with pytest.raises(UsageError, match="base_link"):
        SerialChain.from_urdf(path, "world", "c")
    assert SerialChain.from_urdf(path, "a", "c").dof == 2


def test_not_a_serial_chain(tmp_path):
    # a → b, a → c: c is not below b.
    ac = '<joint name="ac" type="continuous"><parent link="a"/><child link="c"/></joint>'
    path = _urdf(tmp_path, LINKS + AB + ac)
    with pytest.raises(UsageError, match="not below 'b'.*not a serial chain"):
        SerialChain.from_urdf(path, "b", "c")
    with pytest.raises(UsageError, match="not below"):
        SerialChain.from_urdf(_urdf(tmp_path, LINKS + AB + BC, "up.urdf"), "c", "a")
    with pytest.raises(UsageError, match="same link"):
        SerialChain.from_urdf(path, "a", "a")
    # Two joints above one link: not a tree at all.
    twice = (
        LINKS
        + AB
        + BC
        + '<joint name="ac" type="fixed"><parent link="a"/><child link="c"/></joint>'
    )
    with pytest.raises(FormatError, match="child of two joints") as err:
        SerialChain.from_urdf(_urdf(tmp_path, twice, "twice.urdf"), "a", "c")
    assert 'joint name="ac"' in err.value.location
    # Joints that loop: b → c → b, so going up from c never reaches a.
    loop = (
        LINKS
        + '<joint name="bc" type="continuous"><parent link="b"/><child link="c"/></joint>'
        + '<joint name="cb" type="continuous"><parent link="c"/><child link="b"/></joint>'
    )
    with pytest.raises(FormatError, match="loop"):
        SerialChain.from_urdf(_urdf(tmp_path, loop, "loop.urdf"), "a", "c")
    # Only fixed joints in between.
    fixed = '<joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>'
    with pytest.raises(UsageError, match="no movable joint"):
        SerialChain.from_urdf(_urdf(tmp_path, LINKS + fixed, "fixed.urdf"), "a", "b")


AB_LINKS = '<parent link="a"/><child link="b"/>'


@pytest.mark.parametrize(
    ("kind", "inside", "message"),
    [
        ("revolute", AB_LINKS, "needs a <limit>"),
        ("floating", AB_LINKS, "'floating' is not supported"),
        ("continuous", AB_LINKS + '<mimic joint="x"/>', "mimic"),
        ("continuous", AB_LINKS + '<axis xyz="0 0"/>', "3 finite numbers"),
        ("continuous", AB_LINKS + '<axis xyz="0 0 0"/>', "must not be zero"),
        ("revolute", AB_LINKS + '<origin xyz="1 x 0"/><limit/>', "3 finite numbers"),
        ("prismatic", AB_LINKS + '<limit lower="1" upper="0"/>', "above upper"),
        ("prismatic", AB_LINKS + '<limit lower="nan"/>', "finite number"),
        ("fixed", '<parent link="a"/><child link="z"/>', "'z' is not defined"),
        ("fixed", '<child link="b"/>', "no <parent"),
    ],
)
def test_bad_joints_name_the_file_and_the_element(tmp_path, kind, inside, message):
    path = _urdf(tmp_path, LINKS + f'<joint name="ab" type="{kind}">{inside}</joint>')
    with pytest.raises(FormatError, match=message) as err:
        SerialChain.from_urdf(path, "a", "b")
    assert err.value.source == str(path)
    assert 'joint name="ab"' in err.value.location and "line 3" in err.value.location


# --- motions and paths (MotionChecks) ---------------------------------------------------


class DiscChecker(MotionChecks):
    """A point in the plane that collides inside the disc of radius 0.3 about (1, 0)."""

    step = 0.125  # exact in binary: the counts below are exact

    def __init__(self) -> None:
        self.checked: list[tuple[float, float]] = []

    @property
    def dof(self) -> int:
        return 2

    def in_collision(self, joints):
        x, y = np.asarray(joints, dtype=np.float64)
        self.checked.append((float(x), float(y)))
        return bool((x - 1.0) ** 2 + y**2 < 0.3**2)


def test_motions_are_checked_every_step():
    c = DiscChecker()
    assert c.motion_free([0, 0], [0, 1])  # length 1: 8 steps of 0.125, the end included
    assert c.checked == [(0.0, k * 0.125) for k in range(1, 9)]
    c.checked.clear()
    assert c.motion_free([0, 0], [0, 1], include_end=False)
    assert len(c.checked) == 7
    c.checked.clear()
    # along the x axis: 0.125, 0.25, … 0.75 (inside: 0.7 < x < 1.3) and no further
    assert not c.motion_free([0, 0], [2, 0])
    assert c.checked == [(k * 0.125, 0.0) for k in range(1, 7)]


def test_free_prefix_and_path_free():
    c = DiscChecker()
    around = [[0, 0], [0, 1], [2, 1], [2, 0]]  # 1 m and more from the disc's centre
    assert c.free_prefix(around) == 4 and c.path_free(around)
    through = [[0, 0], [0, 1], [1, 1], [1, -1], [2, -1]]  # the third motion crosses it
    assert c.free_prefix(through) == 3 and not c.path_free(through)
    assert c.free_prefix([[1, 0], [0, 0]]) == 0  # starts inside
    with pytest.raises(UsageError, match=r"shape \(n_waypoints, 2\), got \(0,\)"):
        c.free_prefix([])


def test_the_checkers_share_the_motion_checks():
    pytest.importorskip("pybullet")
    from robomem.plan.scene import SceneChecker
    from robomem.sim.checker import WorldChecker

    for name in ("motion_free", "free_prefix", "path_free"):
        for cls in (SceneChecker, WorldChecker):
            assert getattr(cls, name) is getattr(MotionChecks, name), (cls, name)
            assert name not in vars(cls)
