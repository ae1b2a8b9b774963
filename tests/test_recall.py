"""Adapting a remembered motion to a new start and goal, and recalling with a solver."""

from __future__ import annotations

import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from robomem.average import Stereotype
from robomem.errors import UsageError
from robomem.kb import MotionKB
from robomem.model import Trajectory
from robomem.recall import RecallResult, adapt, progress, recall

# A 3-point path with legs of length 1 and 3: the middle point is a quarter of the way
# along the path, although it is the middle by index.
PATH = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 3.0, 0.0]])


def as_stereotype(positions: Any, orientations: Any = None) -> Stereotype:
    p = np.asarray(positions, dtype=np.float64)
    n = p.shape[0]
    return Stereotype(
        times=np.arange(n, dtype=np.float64),
        positions=p,
        orientations=None if orientations is None else np.asarray(orientations, dtype=float),
        std=np.full((n, 3), 0.01),
        tube_radius=np.full(n, 0.02),
        coverage=0.9,
        member_ids=("a", "b"),
        method="warp",
    )


def test_progress_is_by_path_length_not_index() -> None:
    assert progress(PATH).tolist() == [0.0, 0.25, 1.0]
    assert progress([[1.0, 1, 1]] * 3).tolist() == [0.0, 0.5, 1.0]  # zero length: by index
    assert progress([[1.0, 2, 3]]).tolist() == [0.0]


# The seed's four cases, by hand: T_start = start − (0, 0, 0), T_end = goal − (1, 3, 0),
# and the middle point moves by 0.25 · T_end + 0.75 · T_start.
FOUR_CASES = {
    "neither": ([0, 0, 0], [1, 3, 0], [[0, 0, 0], [1, 0, 0], [1, 3, 0]]),
    # T_start = (0, 0, 4): the middle moves 0.75 of it.
    "start": ([0, 0, 4], [1, 3, 0], [[0, 0, 4], [1, 0, 3], [1, 3, 0]]),
    # T_end = (0, 0, 4): the middle moves 0.25 of it.
    "end": ([0, 0, 0], [1, 3, 4], [[0, 0, 0], [1, 0, 1], [1, 3, 4]]),
    # T_start = (2, 0, 0), T_end = (0, 0, 8): (1, 0, 0) + (0, 0, 2) + (1.5, 0, 0).
    "both": ([2, 0, 0], [1, 3, 8], [[2, 0, 0], [2.5, 0, 2], [1, 3, 8]]),
}


@pytest.mark.parametrize("case", FOUR_CASES, ids=list(FOUR_CASES))
def test_the_seeds_four_cases_by_hand(case: str) -> None:
    start, goal, expected = FOUR_CASES[case]
    quats = [[0, 0, 0, 1.0], [0, 0, 0.6, 0.8], [0, 0.6, 0, 0.8]]
    st = as_stereotype(PATH, quats)
    out = adapt(st, start, goal)
    assert isinstance(out, Stereotype)
    assert_array_equal(out.positions, np.array(expected, dtype=float))
    assert_array_equal(out.orientations, st.orientations)  # type: ignore[arg-type]
    assert_array_equal(out.times, st.times)
    assert_array_equal(out.tube_radius, st.tube_radius)
    assert out.member_ids == st.member_ids
    report = out.processing[-1]
    assert report["step"] == "adapt" and report["rotate"] is False
    assert report["translation_start"] == (np.array(start, float) - PATH[0]).tolist()
    assert report["translation_end"] == (np.array(goal, float) - PATH[-1]).tolist()
    assert report["max_shift"] == pytest.approx(
        np.max(np.linalg.norm(np.array(expected) - PATH, axis=1))
    )
    # The same on a Trajectory.
    traj = Trajectory([0.0, 1.0, 2.0], PATH, quats, frame="hand", reference="base", meta={"k": 1})
    moved = adapt(traj, start, goal)
    assert isinstance(moved, Trajectory)
    assert_array_equal(moved.positions, np.array(expected, dtype=float))
    assert (moved.frame, moved.reference, moved.meta["k"]) == ("hand", "base", 1)
    assert moved.meta["processing"][-1]["step"] == "adapt"
    assert_array_equal(traj.positions, PATH)  # the input is left alone


def test_by_index_the_middle_point_would_move_differently() -> None:
    # Index fraction 0.5 would put the middle at (1, 0, 2) for the "end" case.
    out = adapt(as_stereotype(PATH), [0, 0, 0], [1, 3, 4])
    assert out.positions[1].tolist() == [1.0, 0.0, 1.0]


def test_a_zero_length_path_blends_by_index() -> None:
    out = adapt(as_stereotype([[1.0, 1, 1]] * 3), [0, 0, 0], [2, 0, 0])
    # T_start = (−1, −1, −1), T_end = (1, −1, −1): the middle moves by their mean.
    assert out.positions.tolist() == [[0, 0, 0], [1, 0, 0], [2, 0, 0]]


def test_one_point_goes_to_the_start() -> None:
    out = adapt(as_stereotype([[1.0, 1, 1]]), [0, 0, 0], [2, 0, 0])
    assert out.positions.tolist() == [[0.0, 0.0, 0.0]]


def numpy_blend(p: np.ndarray, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """The module docstring's blend, written out in numpy: the reference the core's one
    pass must equal to the last bit."""
    n = len(p)
    steps = np.sqrt(np.sum(np.diff(p, axis=0) ** 2, axis=1))
    length = np.concatenate([[0.0], np.cumsum(steps)])
    if n == 1:
        frac = np.zeros(1)
    elif length[-1] > 0:
        frac = length / length[-1]
        frac[-1] = 1.0
    else:
        frac = np.linspace(0.0, 1.0, n)
    frac = frac[:, np.newaxis]
    out = p + frac * (goal - p[-1]) + (1.0 - frac) * (start - p[0])
    out[0], out[-1] = (start, goal) if n > 1 else (start, start)
    return out


def test_adapt_keeps_the_fields_and_nothing_cached() -> None:
    motion = as_stereotype(PATH)
    object.__setattr__(motion, "_cached_length", 99.0)  # as a cached property would
    out = adapt(motion, [0, 0, 0], [1, 3, 1])
    assert not hasattr(out, "_cached_length")
    assert out.member_ids == motion.member_ids and out.times is motion.times
    assert out.processing[:-1] == motion.processing


@pytest.mark.parametrize("seed", range(5))
def test_the_blend_equals_numpys_to_the_last_bit(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for n in (1, 2, 3, 7, 50, 333):
        p = rng.normal(size=(n, 3)) * rng.uniform(0.01, 3.0)
        if n > 2 and seed == 4:
            p[:] = p[0]  # zero length: by index
        start, goal = rng.normal(size=3), rng.normal(size=3)
        out = adapt(as_stereotype(p), start, goal)
        expected = numpy_blend(p, start, goal)
        assert_array_equal(out.positions, expected)
        shift = np.max(np.linalg.norm(expected - p, axis=1))
        assert out.processing[-1]["max_shift"] == shift
        # rotated first: the blend of the rotated points, the shift from the stored ones
        turned = adapt(as_stereotype(p), start, goal, rotate=True)
        rotvec = turned.processing[-1]["rotation"]
        if rotvec is not None:
            from scipy.spatial.transform import Rotation

            q = p[0] + Rotation.from_rotvec(rotvec).apply(p - p[0])
            assert_allclose(turned.positions, numpy_blend(q, start, goal), atol=1e-12)


# Rotate, then blend, by hand. The path goes (0,0,0) → (0,1,0) → (2,1,0) → (2,0,0): legs of
# 1, 2, 1 (progress 0, 1/4, 3/4, 1) and a start-to-end direction of +x.
HOOK = np.array([[0.0, 0, 0], [0, 1, 0], [2, 1, 0], [2, 0, 0]])


def test_rotate_turns_the_direction_then_blends() -> None:
    quats = np.tile([0.0, 0.0, 0.0, 1.0], (4, 1))
    st = as_stereotype(HOOK, quats)
    # Goal along +y at the same distance: a quarter turn about z, (x, y) → (−y, x); then
    # nothing is left to blend.
    turned = adapt(st, [0, 0, 0], [0, 2, 0], rotate=True)
    assert_allclose(turned.positions, [[0, 0, 0], [-1, 0, 0], [-1, 2, 0], [0, 2, 0]], atol=1e-15)
    half = np.sqrt(0.5)
    assert turned.orientations is not None
    assert_allclose(turned.orientations, np.tile([0, 0, half, half], (4, 1)), atol=1e-15)
    assert turned.processing[-1]["rotation"] == pytest.approx([0, 0, np.pi / 2])
    # The plain blend instead: T_end = (−2, 2, 0), moved by 0.25 and 0.75 of it.
    plain = adapt(st, [0, 0, 0], [0, 2, 0])
    assert_allclose(plain.positions, [[0, 0, 0], [-0.5, 1.5, 0], [0.5, 2.5, 0], [0, 2, 0]])
    assert_array_equal(plain.orientations, quats)  # type: ignore[arg-type]
    # Rotated, then both ends moved: T_start = (1, 0, 0), T_end = (1, 4, 0) − (0, 2, 0):
    # (−1, 0, 0) + ¼ (1, 2, 0) + ¾ (1, 0, 0) = (0, 0.5, 0);
    # (−1, 2, 0) + ¾ (1, 2, 0) + ¼ (1, 0, 0) = (0, 3.5, 0).
    both = adapt(st, [1, 0, 0], [1, 4, 0], rotate=True)
    assert_allclose(both.positions, [[1, 0, 0], [0, 0.5, 0], [0, 3.5, 0], [1, 4, 0]], atol=1e-15)


def test_rotate_half_a_turn_and_no_direction() -> None:
    st = as_stereotype(HOOK)
    back = adapt(st, [0, 0, 0], [-2, 0, 0], rotate=True)
    # Opposite directions: half a turn about an axis perpendicular to +x; lengths are kept.
    assert_allclose(back.positions[-1], [-2, 0, 0], atol=1e-15)
    assert_allclose(np.linalg.norm(np.diff(back.positions, axis=0), axis=1), [1, 2, 1], rtol=1e-12)
    assert_allclose(np.linalg.norm(back.processing[-1]["rotation"]), np.pi)
    # A goal at the start has no direction: no rotation, the plain blend.
    still = adapt(st, [0, 0, 0], [0, 0, 0], rotate=True)
    assert still.processing[-1]["rotation"] is None
    assert_array_equal(still.positions, adapt(st, [0, 0, 0], [0, 0, 0]).positions)
    # Nor has a loop that ends where it starts.
    loop = as_stereotype([[0, 0, 0], [1, 0, 0], [0, 0, 0]])
    assert adapt(loop, [0, 0, 0], [0, 1, 0], rotate=True).processing[-1]["rotation"] is None


def test_rotate_keeps_unit_quaternions_of_a_trajectory() -> None:
    rng = np.random.default_rng(3)
    q = rng.normal(size=(4, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    traj = Trajectory(np.arange(4.0), HOOK, q)
    out = adapt(traj, [0.5, 0.5, 0.5], [0.1, 0.9, 1.7], rotate=True)
    assert out.orientations is not None
    assert_allclose(np.linalg.norm(out.orientations, axis=1), 1.0, atol=1e-12)
    assert out.positions[0].tolist() == [0.5, 0.5, 0.5]
    assert out.positions[-1].tolist() == [0.1, 0.9, 1.7]


def test_adapt_errors() -> None:
    st = as_stereotype(PATH)
    with pytest.raises(UsageError, match="start must be finite"):
        adapt(st, [0, np.nan, 0], [1, 3, 0])
    with pytest.raises(UsageError, match="goal must be 3 numbers"):
        adapt(st, [0, 0, 0], [1, 3])
    with pytest.raises(UsageError, match="Stereotype or a Trajectory"):
        adapt(PATH, [0, 0, 0], [1, 3, 0])  # type: ignore[call-overload]


# --- recall with a solver ---------------------------------------------------------------


class FakeSolver:
    """Reaches every point with z ≥ 0 (joints: the position itself)."""

    dof = 3

    def __init__(self) -> None:
        self.calls = 0

    def solve(self, position: Any, orientation: Any = None, seed: Any = None) -> np.ndarray | None:
        self.calls += 1
        p = np.asarray(position, dtype=np.float64)
        return p.copy() if p[2] >= -1e-12 else None


class WallChecker:
    """Collides beyond x = 5."""

    def in_collision(self, joints: Any) -> bool:
        return bool(np.asarray(joints)[0] > 5.0)


def line(start: Any, end: Any, dip: float, n: int = 5) -> Stereotype:
    """Start to end in ``n`` points, the inner ones ``dip`` lower."""
    s, e = np.asarray(start, float), np.asarray(end, float)
    p = s + np.linspace(0, 1, n)[:, np.newaxis] * (e - s)
    p[1:-1, 2] -= dip
    return as_stereotype(p)


@pytest.fixture
def kb(tmp_path: Path) -> Iterator[MotionKB]:
    kb = MotionKB(tmp_path / "kb.sqlite")
    key = {"task": "GRASP", "frame": "hand", "reference": "base"}
    # Ranked best first for start (0, 0, 1), goal (4, 0, 1):
    kb.add(line([0, 0, 1], [4, 0, 1], dip=0.5), **key)  # 1: stays above z = 0
    kb.add(line([0, 0, 1.1], [4, 0, 1.1], dip=2.0), **key)  # 2: dips below: 3 of 5 unreachable
    kb.add(line([0, 0, 1.2], [4, 0, 1.2], dip=0.2), **key)  # 3: fine
    kb.add(line([3, 0, 1.2], [7, 0, 1.2], dip=0.2), **key)  # 4: fine, but far off
    with kb:
        yield kb


def test_recall_without_a_solver_keeps_every_candidate(kb: MotionKB) -> None:
    found = recall(kb, [0, 0, 1], [4, 0, 1], task="GRASP", frame="hand")
    assert isinstance(found, RecallResult) and isinstance(found, list)
    assert [r.candidate.id for r in found] == [1, 2, 3, 4]
    assert found.discarded == () and found.considered == 4
    for r in found:
        assert r.check is None and r.accepted
        assert r.motion.positions[0].tolist() == [0.0, 0.0, 1.0]
        assert r.motion.positions[-1].tolist() == [4.0, 0.0, 1.0]
        assert r.motion.processing[-1]["step"] == "adapt"
    # What the KB returned is left as it was stored.
    assert found[3].candidate.motion.stereotype.positions[0].tolist() == [3.0, 0.0, 1.2]


def test_recall_discards_what_the_solver_cannot_follow(kb: MotionKB) -> None:
    solver = FakeSolver()
    found = recall(kb, [0, 0, 1], [4, 0, 1], task="GRASP", frame="hand", solver=solver)
    assert [r.candidate.id for r in found] == [1, 3, 4]
    assert [r.candidate.id for r in found.discarded] == [2]
    assert found.summary() == {"candidates": 4, "accepted": 3, "discarded": 1}
    bad = found.discarded[0]
    assert bad.check is not None and not bad.accepted
    assert bad.check.unreachable_fraction == pytest.approx(0.6)
    for r in found:
        assert r.check is not None and r.check.accepted
        assert r.check.unreachable_fraction == 0.0
    assert solver.calls == 4 * 5
    # With a tolerance of 60 % unreachable, the dipping one is kept (the rule is ≤).
    loose = recall(
        kb, [0, 0, 1], [4, 0, 1], task="GRASP", frame="hand", solver=solver, max_unreachable=0.6
    )
    assert [r.candidate.id for r in loose] == [1, 2, 3, 4] and not loose.discarded


def test_recall_discards_collisions(kb: MotionKB) -> None:
    found = recall(
        kb,
        [3, 0, 1],
        [7, 0, 1],
        task="GRASP",
        frame="hand",
        solver=FakeSolver(),
        collision=WallChecker(),
    )
    # Every adapted path now runs to x = 7, through the wall.
    assert list(found) == []
    assert len(found.discarded) == 4
    assert all(r.check is not None and r.check.in_collision > 0 for r in found.discarded)


def test_recall_arguments(kb: MotionKB) -> None:
    args: dict[str, Any] = {"task": "GRASP", "frame": "hand"}
    with pytest.raises(UsageError, match="collision needs a solver"):
        recall(kb, [0, 0, 1], [4, 0, 1], collision=WallChecker(), **args)
    with pytest.raises(UsageError, match="solve"):
        recall(kb, [0, 0, 1], [4, 0, 1], solver=object(), **args)  # type: ignore[arg-type]
    with pytest.raises(UsageError, match="max_unreachable"):
        recall(kb, [0, 0, 1], [4, 0, 1], solver=FakeSolver(), max_unreachable=2, **args)
    with pytest.raises(UsageError, match="start must be finite"):
        recall(kb, [0, 0, np.inf], [4, 0, 1], **args)
    rotated = recall(kb, [0, 0, 1], [0, 4, 1], rotate=True, limit=1, **args)
    assert_allclose(rotated[0].motion.positions[2], [0, 2, 0.5], atol=1e-12)


def test_recall_with_a_real_chain() -> None:
    """A planar arm (links of 1 m and a 0.5 m tool): it reaches 0.5–1.5 m from its base."""
    from robomem.kinematics import Joint, PathCheck, SerialChain

    arm = SerialChain(
        [
            Joint("shoulder", "revolute", axis=(0, 0, 1), lower=-3.0, upper=3.0),
            Joint("elbow", "revolute", xyz=(1, 0, 0), axis=(0, 0, 1), lower=-3.0, upper=3.0),
        ],
        tool_offset=(0.5, 0.0, 0.0),
    )
    angle = np.linspace(0, np.pi / 2, 30)[:, np.newaxis]
    arc = np.hstack([np.cos(angle), np.sin(angle), 0 * angle])
    key = {"task": "REACH", "frame": "tool", "reference": "base"}
    with MotionKB(Path(tempfile.mkdtemp()) / "kb.sqlite") as kb:
        inside = kb.add(as_stereotype(1.2 * arc), **key)
        bulge = 1.2 * arc + np.sin(2 * angle) * np.array([0.6, 0.6, 0.0])  # out to 2.05 m
        outside = kb.add(as_stereotype(bulge), **key)
        found = recall(kb, [1.2, 0, 0], [0, 1.2, 0], solver=arm, **key)  # type: ignore[arg-type]
    assert [r.candidate.id for r in found] == [inside]
    assert [r.candidate.id for r in found.discarded] == [outside]
    for r in (*found, *found.discarded):
        assert isinstance(r.check, PathCheck)
    assert found[0].check is not None and found[0].check.unreachable_fraction == 0.0
    assert found.discarded[0].check is not None
    assert found.discarded[0].check.unreachable_fraction > 0.25
