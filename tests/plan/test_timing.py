"""robomem.plan.timing: limits from URDF, shortcutting, time-optimal time parameterisation."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from robomem.errors import FormatError, UsageError
from robomem.plan.timing import (
    PANDA_ACCELERATION,
    JointLimits,
    densify,
    is_free_from,
    post_process,
    shortcut,
    time_parameterize,
)

PANDA = Path(__file__).resolve().parents[2] / "examples" / "robots" / "panda.urdf"

# Tolerances of the sampled trajectories against the limits: time_parameterize's
# limit_tolerance (TOPP-RA keeps the path parameter's acceleration constant between grid
# points, so on a curve the joints' can exceed the limits a little).
VELOCITY_TOLERANCE = 1.02
ACCELERATION_TOLERANCE = 1.02


def box_limits(n: int = 2, v: float = 1.0, a: float = 2.0) -> JointLimits:
    return JointLimits(lower=[-5.0] * n, upper=[5.0] * n, velocity=v, acceleration=a)


class Box:
    """A forbidden box in joint space; counts the configurations it is asked about."""

    def __init__(self, lo: list[float], hi: list[float]) -> None:
        self.lo, self.hi = np.array(lo), np.array(hi)
        self.asked = 0

    def inside(self, q: np.ndarray) -> np.ndarray:
        q = np.atleast_2d(q)
        return np.all((q >= self.lo) & (q <= self.hi), axis=1)

    def __call__(self, configurations: np.ndarray) -> bool:
        self.asked += len(configurations)
        return not bool(np.any(self.inside(configurations)))


def bang_coast_bang(distance: float, v: float, a: float) -> float:
    """Hand-worked minimum time of a rest-to-rest move of ``distance`` under |v|, |a|."""
    if distance * a <= v * v:  # triangle: accelerate half way, brake half way
        return 2.0 * math.sqrt(distance / a)
    return distance / v + v / a


# --- limits ---------------------------------------------------------------------------------


def test_limits_from_the_panda_urdf() -> None:
    limits = JointLimits.from_urdf(PANDA, "panda_link0", "panda_hand")
    # The <limit> attributes of examples/robots/panda.urdf, joint by joint.
    np.testing.assert_allclose(limits.velocity, [2.175] * 4 + [2.61] * 3)
    np.testing.assert_allclose(limits.lower[[0, 3, 5]], [-2.9671, -3.1416, -0.0873])
    np.testing.assert_allclose(limits.upper[[0, 3, 5]], [2.9671, 0.0, 3.8223])
    np.testing.assert_allclose(limits.acceleration, [15, 7.5, 10, 12.5, 15, 20, 20])
    assert limits.jerk is not None
    assert limits.names == tuple(f"panda_joint{k}" for k in range(1, 8))


def test_limits_from_urdf_other_robot_needs_acceleration(tmp_path: Path) -> None:
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(
        '<robot name="r"><link name="a"/><link name="b"/>'
        '<joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
        '<limit lower="-1" upper="1" velocity="0.5"/></joint></robot>'
    )
    with pytest.raises(UsageError, match="acceleration"):
        JointLimits.from_urdf(urdf, "a", "b")
    limits = JointLimits.from_urdf(urdf, "a", "b", acceleration=3.0)
    assert limits.velocity.tolist() == [0.5] and limits.acceleration.tolist() == [3.0]
    assert limits.jerk is None


def test_limits_from_urdf_without_velocity(tmp_path: Path) -> None:
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(
        '<robot name="r"><link name="a"/><link name="b"/>'
        '<joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
        '<limit lower="-1" upper="1"/></joint></robot>'
    )
    with pytest.raises(FormatError, match=r"arm\.urdf.*joint name=\"j\".*velocity"):
        JointLimits.from_urdf(urdf, "a", "b", acceleration=1.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"velocity": 0.0}, "velocity limits must be finite and positive"),
        ({"acceleration": [1.0, -1.0]}, "acceleration limits must be finite and positive"),
        ({"velocity": math.inf}, "velocity limits"),
        ({"acceleration": [1.0, 2.0, 3.0]}, "acceleration limits must be one number or 2"),
        ({"lower": [2.0, 0.0]}, "lower <= upper"),
    ],
)
def test_bad_limits(kwargs: dict[str, object], match: str) -> None:
    args: dict[str, object] = {
        "lower": [-1.0, -1.0],
        "upper": [1.0, 0.0],
        "velocity": 1.0,
        "acceleration": 1.0,
    }
    args.update(kwargs)
    with pytest.raises(UsageError, match=match):
        JointLimits(**args)  # type: ignore[arg-type]


# --- time parameterisation ------------------------------------------------------------------


@pytest.mark.parametrize(
    ("delta", "v", "a"),
    [
        ([2.0, 0.0], 1.0, 2.0),  # coasts: 0.5 s up, 1.5 s at 1 rad/s, 0.5 s down
        ([0.3, 0.0], 1.0, 2.0),  # triangle: never reaches 1 rad/s
        ([1.0, 3.0], 1.0, 2.0),  # joint 2 limits; joint 1 follows along the line
    ],
)
def test_straight_segment_is_bang_coast_bang(delta: list[float], v: float, a: float) -> None:
    path = np.array([[0.0, 0.0], delta])
    trajectory = time_parameterize(path, box_limits(v=v, a=a), dt=0.01, gridpoints=400)
    expected = bang_coast_bang(float(np.max(np.abs(delta))), v, a)
    assert trajectory.duration == pytest.approx(expected, rel=5e-3)
    # On the line: every sample is a multiple of delta.
    direction = np.asarray(delta) / np.linalg.norm(delta)
    off = trajectory.positions - np.outer(trajectory.positions @ direction, direction)
    assert np.max(np.abs(off)) < 1e-9
    np.testing.assert_allclose(trajectory.positions[[0, -1]], path)
    assert np.all(trajectory.velocities[[0, -1]] == 0.0)


def test_sampled_at_a_fixed_rate() -> None:
    trajectory = time_parameterize([[0.0, 0.0], [2.0, 0.0]], box_limits(), dt=0.02)
    steps = np.diff(trajectory.times)
    np.testing.assert_allclose(steps[:-1], 0.02)
    assert 0 < steps[-1] <= 0.02 + 1e-12
    assert trajectory.times[0] == 0.0


def zigzag(n: int = 6, width: float = 1.0, joints: int = 2) -> np.ndarray:
    qs = np.zeros((n, joints))
    qs[:, 0] = np.linspace(0.0, 3.0, n)
    qs[1::2, 1] = width
    return qs


def panda_path() -> np.ndarray:
    return np.array(
        [
            [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
            [1.0, 0.3, -0.5, -2.0, 0.2, 1.8, 0.7],
            [1.2, -0.2, 0.4, -1.0, 0.5, 1.0, 0.0],
            [0.2, -0.2, 0.4, -1.0, 0.5, 1.0, 0.0],
            [-0.5, 0.4, 0.1, -1.8, -0.3, 2.2, 1.2],
        ]
    )


@pytest.mark.parametrize("blend", [0.0, 0.05, 0.2])
def test_limits_respected_at_every_sample(blend: float) -> None:
    limits = JointLimits.from_urdf(PANDA, "panda_link0", "panda_hand")
    trajectory = time_parameterize(panda_path(), limits, blend=blend, dt=0.005)
    assert trajectory.interpolation == ("linear" if blend == 0 else "spline")
    assert np.all(np.abs(trajectory.velocities) <= limits.velocity * VELOCITY_TOLERANCE)
    assert np.all(np.abs(trajectory.accelerations) <= limits.acceleration * ACCELERATION_TOLERANCE)
    # And the positions agree with the velocities (finite differences, independently).
    q, t = trajectory.positions, trajectory.times
    speed = np.abs(np.diff(q, axis=0)) / np.diff(t)[:, None]
    assert np.all(speed <= limits.velocity * VELOCITY_TOLERANCE)
    assert np.all((q >= limits.lower) & (q <= limits.upper))


def test_rounding_corners_is_faster_and_stays_near_the_segments() -> None:
    limits = JointLimits.from_urdf(PANDA, "panda_link0", "panda_hand")
    path = panda_path()
    linear = time_parameterize(path, limits, blend=0.0)
    rounded = time_parameterize(path, limits, blend=0.2)
    assert rounded.duration < linear.duration
    # The distance to the segments, computed here on the samples: within the blend.
    distance = np.full(len(rounded.positions), np.inf)
    for a, b in itertools.pairwise(path):
        d = b - a
        t = np.clip((rounded.positions - a) @ d / (d @ d), 0, 1)
        distance = np.minimum(
            distance, np.linalg.norm(rounded.positions - a - t[:, None] * d, axis=1)
        )
    assert np.max(distance) <= 0.2 + 1e-9
    assert rounded.deviation == pytest.approx(np.max(distance), abs=0.02)
    np.testing.assert_allclose(rounded.positions[[0, -1]], path[[0, -1]])
    # The linear one passes through every waypoint at rest.
    for waypoint in path:
        nearest = np.argmin(np.linalg.norm(linear.positions - waypoint, axis=1))
        assert np.linalg.norm(linear.positions[nearest] - waypoint) < 0.05


def test_rounded_corner_in_an_obstacle_falls_back_to_linear() -> None:
    # An L-shaped path around a box whose corner the path just misses: any rounding of
    # the corner of more than 0.01 rad cuts into the box.
    path = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    box = Box([1.0, 0.01], [1.99, 1.0])
    assert box(densify(path, 0.01))
    trajectory = time_parameterize(path, box_limits(), is_free=box, blend=0.3, retries=2)
    assert trajectory.interpolation == "linear"
    assert trajectory.checks > 0 and box.asked >= trajectory.checks
    assert not np.any(box.inside(trajectory.positions))
    # Without the check, the rounding cuts into the box: that is what the check is for.
    free = time_parameterize(path, box_limits(), blend=0.3)
    assert free.interpolation == "spline"
    assert np.any(box.inside(free.positions))


def test_only_the_corner_near_an_obstacle_stops() -> None:
    path = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    box = Box([1.0, 0.01], [1.99, 1.0])  # inside the first corner, (2, 0)
    trajectory = time_parameterize(path, box_limits(), is_free=box, blend=0.3, dt=0.005)
    assert trajectory.interpolation == "spline"
    assert not np.any(box.inside(trajectory.positions))
    gap = np.linalg.norm(trajectory.positions[:, None] - path[None], axis=2).min(axis=0)
    assert gap[1] < 1e-3  # passes through the first corner (at rest) ...
    assert gap[2] > 0.02  # ... and rounds the second
    at_first = int(np.argmin(np.linalg.norm(trajectory.positions - path[1], axis=1)))
    assert np.linalg.norm(trajectory.velocities[at_first]) < 0.05


def test_rounded_corner_away_from_obstacles_is_kept() -> None:
    path = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    box = Box([3.0, 3.0], [4.0, 4.0])
    trajectory = time_parameterize(path, box_limits(), is_free=box, blend=0.3)
    assert trajectory.interpolation == "spline"
    assert trajectory.checks == box.asked > 0


def test_max_deviation_forces_linear() -> None:
    trajectory = time_parameterize(zigzag(), box_limits(), blend=0.3, max_deviation=1e-4)
    assert trajectory.interpolation == "linear" and trajectory.deviation == 0.0


def test_single_waypoint() -> None:
    trajectory = time_parameterize([[0.1, 0.2], [0.1, 0.2]], box_limits())
    assert trajectory.duration == 0.0 and trajectory.positions.tolist() == [[0.1, 0.2]]


@pytest.mark.parametrize(
    ("path", "match"),
    [
        ([[0.0, 0.0], [math.nan, 1.0]], r"path\[1\] must be finite"),
        ([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]], "3 joint values a waypoint, the limits 2"),
        ([0.0, 1.0], r"shape \(n_waypoints, n_joints\)"),
        ([[0.0, 0.0], [6.0, 0.0]], r"path\[1\] is outside the joint limits"),
    ],
)
def test_bad_paths(path: object, match: str) -> None:
    with pytest.raises(UsageError, match=match):
        time_parameterize(path, box_limits())  # type: ignore[arg-type]
    if "outside" not in match and "joint values" not in match:
        with pytest.raises(UsageError, match=match):
            shortcut(path, Box([9.0, 9.0], [9.0, 9.0]))  # type: ignore[arg-type]


def test_bad_settings() -> None:
    with pytest.raises(UsageError, match="dt must be positive"):
        time_parameterize(zigzag(), box_limits(), dt=0.0)
    with pytest.raises(UsageError, match="resolution"):
        shortcut(zigzag(), Box([9.0, 9.0], [9.0, 9.0]), resolution=-1.0)
    with pytest.raises(UsageError, match="attempts"):
        shortcut(zigzag(), Box([9.0, 9.0], [9.0, 9.0]), attempts=-1)


def test_trajectory_figures() -> None:
    trajectory = time_parameterize([[0.0, 0.0], [2.0, 0.0]], box_limits(), dt=0.02)
    assert trajectory.path_length() == pytest.approx(2.0)
    q, dt = trajectory.positions, 0.02
    uniform = q if trajectory.times[-1] - trajectory.times[-2] > dt - 1e-9 else q[:-1]
    expected = sum(
        float(np.sum((uniform[k + 3] - 3 * uniform[k + 2] + 3 * uniform[k + 1] - uniform[k]) ** 2))
        / dt**6
        * dt
        for k in range(len(uniform) - 3)
    )
    assert trajectory.jerk_squared_sum() == pytest.approx(expected)
    assert trajectory.jerk_squared_sum() > 0


# --- shortcutting ---------------------------------------------------------------------------


ZIGZAG_OVER_BOX = np.array(
    [[0.0, 0.0], [1.0, 1.5], [2.0, 0.7], [2.5, 1.5], [3.0, 0.7], [4.0, 1.5], [5.0, 0.0]]
)


def path_length(qs: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(qs, axis=0), axis=1)))


def test_shortcut_straightens_a_zigzag_in_free_space() -> None:
    path = zigzag()
    result = shortcut(path, Box([9.0, 9.0], [9.0, 9.0]), seed=1, attempts=200)
    straight = math.hypot(3.0, 1.0)
    assert path_length(path) > 1.8 * straight
    assert straight - 1e-9 <= path_length(result.path) <= 1.02 * straight
    np.testing.assert_array_equal(result.path[[0, -1]], path[[0, -1]])


def test_shortcut_never_collides() -> None:
    # A zig-zag over a box: the free shortcuts pass above it, never through.
    path = ZIGZAG_OVER_BOX
    box = Box([2.0, -0.5], [3.0, 0.5])
    assert box(densify(path, 0.01))  # the input is free
    # Every point of a new segment is within resolution / 2 of a checked configuration,
    # so none is in the box shrunk by that much (a discrete check can clip a corner).
    resolution = 0.01
    m = resolution / 2
    core = Box([2.0 + m, -0.5 + m], [3.0 - m, 0.5 - m])
    for seed in range(20):
        result = shortcut(path, box, seed=seed, attempts=100, resolution=resolution)
        assert core(densify(result.path, 0.0005)), f"seed {seed}"
        assert path_length(result.path) <= path_length(path) + 1e-9
        np.testing.assert_array_equal(result.path[[0, -1]], path[[0, -1]])
        assert path_length(result.path) > 5.0 + 1e-6  # the box is in the way


def test_shortcut_counts_its_checks() -> None:
    box = Box([2.0, -0.5], [3.0, 0.5])
    path = ZIGZAG_OVER_BOX
    result = shortcut(path, box, seed=3, attempts=50)
    assert result.checks == box.asked > 0


def test_shortcut_stops_after_max_empty_draws_that_shorten_nothing() -> None:
    # Around a box that blocks every chord: after the first pass no draw can shorten the
    # path, so with max_empty=k exactly k draws are made; counted here by a wrapped
    # generator, independently of the function's own check count.
    path = np.array([[0.0, 0.0], [0.0, 2.0], [2.0, 2.0], [2.0, 0.0]])
    box = Box([0.05, -1.0], [1.95, 1.95])

    class Counting:
        def __init__(self) -> None:
            self.rng, self.draws = np.random.default_rng(5), 0

        def uniform(self, *args: object, **kwargs: object) -> np.ndarray:
            self.draws += 1
            return self.rng.uniform(*args, **kwargs)  # type: ignore[arg-type]

    for k in (1, 4, 9):
        counting = Counting()
        out = shortcut(path, box, rng=counting, attempts=100, max_empty=k)  # type: ignore[arg-type]
        assert counting.draws == k
        np.testing.assert_array_equal(out.path, path)
    unlimited = Counting()
    shortcut(path, box, rng=unlimited, attempts=100)  # type: ignore[arg-type]
    assert unlimited.draws == 100
    # In free space a draw that shortens resets the count: the zigzag still straightens.
    free = shortcut(zigzag(), Box([9.0, 9.0], [9.0, 9.0]), seed=1, attempts=200, max_empty=20)
    assert path_length(free.path) <= 1.02 * math.hypot(3.0, 1.0)
    with pytest.raises(UsageError, match="max_empty must be >= 1"):
        shortcut(path, box, max_empty=0)


def test_shortcut_is_deterministic_for_a_seed() -> None:
    path = ZIGZAG_OVER_BOX
    box = Box([2.0, -0.5], [3.0, 0.5])
    a = shortcut(path, box, seed=7)
    b = shortcut(path, box, seed=7)
    c = shortcut(path, box, rng=np.random.default_rng(7))
    np.testing.assert_array_equal(a.path, b.path)
    np.testing.assert_array_equal(a.path, c.path)
    assert a.checks == b.checks
    others = [shortcut(path, box, seed=s).path for s in range(8, 12)]
    assert any(o.shape != a.path.shape or not np.array_equal(o, a.path) for o in others)


def test_is_free_from_a_collision_checker() -> None:
    class Checker:
        def __init__(self) -> None:
            self.calls = 0

        def in_collision(self, joints: object) -> bool:
            self.calls += 1
            return bool(np.asarray(joints)[0] > 1.0)

    checker = Checker()
    is_free = is_free_from(checker)
    assert is_free(np.array([[0.0, 0.0], [0.5, 0.0]]))
    assert not is_free(np.array([[0.0, 0.0], [2.0, 0.0], [3.0, 0.0]]))
    assert checker.calls == 4  # the first collision ends the check


def test_densify() -> None:
    dense = densify([[0.0, 0.0], [1.0, 0.0], [1.0, 0.5]], 0.3)
    assert np.max(np.linalg.norm(np.diff(dense, axis=0), axis=1)) <= 0.3
    assert len(dense) == 1 + 4 + 2
    assert PANDA_ACCELERATION[1] == 7.5


def test_post_process_shortens_and_never_collides() -> None:
    box = Box([2.0, -0.5], [3.0, 0.5])
    path = ZIGZAG_OVER_BOX
    baseline = time_parameterize(path, box_limits(), blend=0.0)
    trajectory = post_process(path, box_limits(), box, seed=1, resolution=0.01)
    assert trajectory.checks == box.asked > 0
    assert trajectory.duration < baseline.duration
    assert box(densify(trajectory.positions, 0.01))


def test_post_process_falls_back_to_the_input_when_the_result_collides() -> None:
    # A checker that passes everything the first time it is asked, then fails everything
    # off the input's segments: the final check catches what the first ones let through.
    path = ZIGZAG_OVER_BOX
    calls = []

    def is_free(configurations: np.ndarray) -> bool:
        calls.append(len(configurations))
        near = np.min(
            [np.linalg.norm(configurations - q, axis=1) for q in densify(path, 0.001)], axis=0
        )
        return bool(len(calls) == 1 or np.all(near < 1e-3))

    trajectory = post_process(path, box_limits(), is_free, attempts=1, resolution=0.05)
    assert trajectory.interpolation == "linear"
    expected = time_parameterize(path, box_limits(), blend=0.0)
    np.testing.assert_allclose(trajectory.positions, expected.positions)


def test_a_path_straight_motions_can_replace_needs_no_random_draws() -> None:
    # Free space: from the start, the middle waypoints go, each neighbour pair seeing the
    # other; what is left is the chord, with the checks of those segments alone.
    seen: list[int] = []

    def free(q: np.ndarray) -> bool:
        seen.append(len(q))
        return True

    path = np.array([[0.0, 0.0], [0.5, 0.4], [1.0, 0.0], [1.5, 0.3], [2.0, 0.0]])
    out = shortcut(path, free, attempts=100, resolution=0.1)
    assert np.allclose(out.path, [[0.0, 0.0], [2.0, 0.0]])
    # Hand-worked: the chords 0→2 (length 1.0) then 0→3 (1.53) then 0→4 (2.0), each cut
    # every 0.1 rad with its start: 11, 17 and 21 configurations.
    assert seen == [11, 17, 21] and out.checks == 49
