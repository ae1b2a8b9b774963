"""robomem.average: stereotypes by union, stretching and DBA; smoothing; simplification.

Expected values are worked by hand or computed independently (a naive DTW in numpy,
scipy's rotations), never read back from the code under test.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from robomem import Trajectory, UsageError
from robomem.average import (
    DEFAULT_METHOD,
    Stereotype,
    quaternion_mean,
    simplify,
    smooth,
    stereotype,
)


def naive_dtw_cost(a: np.ndarray, b: np.ndarray) -> float:
    """The accumulated squared-Euclidean DTW cost, by the textbook recurrence."""
    n, m = len(a), len(b)
    acc = np.full((n + 1, m + 1), np.inf)
    acc[0, 0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            c = float(np.sum((a[i - 1] - b[j - 1]) ** 2))
            acc[i, j] = c + min(acc[i - 1, j], acc[i, j - 1], acc[i - 1, j - 1])
    return float(acc[n, m])


def walks(seed: int, count: int, low: int = 20, high: int = 40, d: int = 3) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    base = np.cumsum(rng.standard_normal((high, d)), axis=0)
    out = []
    for _ in range(count):
        n = int(rng.integers(low, high + 1))
        idx = np.linspace(0, high - 1, n)
        shape = np.column_stack([np.interp(idx, np.arange(high), base[:, k]) for k in range(d)])
        out.append(shape + 0.2 * rng.standard_normal((n, d)))
    return out


# --- union and stretch ----------------------------------------------------------------


def test_union_of_two_series_at_different_times() -> None:
    # a: 0 at t=0, 2 at t=2; b: 0, 1, 4 at t = 0, 1, 3 (relative to their own starts).
    a = Trajectory([10.0, 12.0], [[0, 0, 0], [2, 0, 0]], meta={"task_id": "a"})
    b = Trajectory([5.0, 6.0, 8.0], [[0, 0, 0], [1, 0, 0], [4, 0, 0]], meta={"task_id": "b"})
    s = stereotype([a, b], "union")
    assert s.times.tolist() == [0.0, 1.0, 2.0, 3.0]
    # t=1: a interpolated to 1; t=2: b interpolated to 2.5; t=3: a holds 2.
    assert s.positions[:, 0].tolist() == [0.0, 1.0, 2.25, 3.0]
    assert s.member_ids == ("a", "b")
    assert s.std[:, 0].tolist() == [0.0, 0.0, 0.25, 1.0]
    assert s.delta == 3.0


def test_stretch_to_the_longest_shortest_and_mean() -> None:
    short = np.array([[0.0], [1.0]])  # over 1 s
    long = np.array([[0.0], [4.0]])  # over 2 s
    times = [[3.0, 4.0], [0.0, 2.0]]
    s = stereotype([short, long], "stretch", times=times)
    # The short one is stretched to t = 0, 2: both end at t = 2.
    assert s.times.tolist() == [0.0, 2.0]
    assert s.positions[:, 0].tolist() == [0.0, 2.5]
    s = stereotype([short, long], "stretch", times=times, stretch_to="shortest")
    assert s.times.tolist() == [0.0, 1.0]
    assert s.positions[:, 0].tolist() == [0.0, 2.5]
    s = stereotype([short, long], "stretch", times=times, stretch_to="mean")
    assert s.times.tolist() == [0.0, 1.5]
    # Without stretching the short one holds 1 from t = 1: a kink the members lack.
    u = stereotype([short, long], "union", times=times)
    assert u.times.tolist() == [0.0, 1.0, 2.0]
    assert u.positions[:, 0].tolist() == [0.0, 1.5, 2.5]


def test_stretch_of_a_three_point_member() -> None:
    # Times 0, 1, 3 stretched to 6 s: 0, 2, 6.
    a = np.array([[0.0], [1.0], [3.0]])
    b = np.array([[0.0], [6.0]])
    s = stereotype([a, b], "stretch", times=[[0.0, 1.0, 3.0], [0.0, 6.0]])
    assert s.times.tolist() == [0.0, 2.0, 6.0]
    assert s.positions[:, 0].tolist() == [0.0, (1.0 + 2.0) / 2, 4.5]


@pytest.mark.parametrize("method", ["union", "stretch", "dba", "warp"])
def test_identical_members_return_themselves(method: str) -> None:
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.05, 0.2, 30))
    t -= t[0]
    p = np.cumsum(rng.standard_normal((30, 3)), axis=0)
    q = Rotation.from_rotvec(np.outer(np.linspace(0, 1, 30), [0.3, -0.2, 0.9])).as_quat()
    members = [Trajectory(t + 5 * k, p, q, meta={"task_id": f"m{k}"}) for k in range(4)]
    s = stereotype(members, method)  # type: ignore[arg-type]
    np.testing.assert_allclose(s.times, t, atol=1e-12)
    np.testing.assert_allclose(s.positions, p, atol=1e-12)
    assert s.orientations is not None
    same = np.abs(np.sum(s.orientations * q, axis=1))
    np.testing.assert_allclose(same, 1.0, atol=1e-12)
    np.testing.assert_allclose(s.std, 0.0, atol=1e-12)
    np.testing.assert_allclose(s.tube_radius, 0.0, atol=1e-12)


def test_a_stereotype_is_a_value() -> None:
    members = [np.zeros((3, 3)), np.ones((3, 3))]
    s = stereotype(members, "union")
    for array in (s.times, s.positions, s.std, s.tube_radius):
        assert not array.flags.writeable
        with pytest.raises(ValueError):
            array[0] = 1.0


def test_spread_and_tube_radius() -> None:
    # Members at 0, 1, 2, 3 and 10 about a mean of 3.2, all at one time each.
    values = [0.0, 1.0, 2.0, 3.0, 10.0]
    members = [np.array([[v, 0.0, 0.0], [v, 0.0, 0.0]]) for v in values]
    s = stereotype(members, "union", coverage=0.8)
    mean = np.mean(values)
    assert s.positions[0, 0] == pytest.approx(mean)
    assert s.std[0, 0] == pytest.approx(np.std(values))
    # 4 of 5 members within the 4th smallest distance to the mean.
    assert s.tube_radius[0] == pytest.approx(sorted(abs(v - mean) for v in values)[3])
    full = stereotype(members, "union", coverage=1.0)
    assert full.tube_radius[0] == pytest.approx(10.0 - mean)


def test_member_weights() -> None:
    a, b = np.array([[0.0], [0.0]]), np.array([[3.0], [3.0]])
    s = stereotype([a, b], "union", weights=[2.0, 1.0])
    assert s.positions[:, 0].tolist() == [1.0, 1.0]
    # A weight of 0 drops the member.
    s = stereotype([a, b], "union", weights=[0.0, 1.0])
    assert s.positions[:, 0].tolist() == [3.0, 3.0]
    assert s.tube_radius.tolist() == [0.0, 0.0]


def test_success_rate_ids_and_frames() -> None:
    def member(i: int, outcome: str | None) -> Trajectory:
        meta = {"task_id": f"T{i}"} | ({"outcome": outcome} if outcome else {})
        return Trajectory(
            [0.0, 1.0], [[0, 0, i], [1, 0, i]], frame="hand", reference="base", meta=meta
        )

    s = stereotype(
        [member(0, "succeeded"), member(1, "failed"), member(2, "succeeded"), member(3, None)],
        "union",
    )
    assert s.success_rate == pytest.approx(2 / 3)
    assert s.member_ids == ("T0", "T1", "T2", "T3")
    assert (s.frame, s.reference) == ("hand", "base")
    traj = s.as_trajectory()
    assert traj.frame == "hand"
    assert traj.meta["members"] == ["T0", "T1", "T2", "T3"]
    assert stereotype([np.zeros((2, 3))], "union").success_rate is None
    # an unknown outcome (an episode cut by a time window) is not a failure
    s = stereotype([member(0, "succeeded"), member(1, "unknown")], "union")
    assert s.success_rate == 1.0
    assert stereotype([member(0, "unknown"), member(1, "unknown")], "union").success_rate is None


# --- orientations -----------------------------------------------------------------------


def test_quaternion_mean_about_one_axis_is_the_mean_angle() -> None:
    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    angles = np.array([-0.4, 0.1, 0.3, 1.1])
    q = Rotation.from_rotvec(np.outer(angles, axis)).as_quat()
    q[1] = -q[1]  # the same rotation; must not matter
    mean = Rotation.from_quat(quaternion_mean(q)).as_rotvec()
    np.testing.assert_allclose(mean, angles.mean() * axis, atol=1e-12)
    w = np.array([1.0, 0.0, 2.0, 1.0])
    mean = Rotation.from_quat(quaternion_mean(q, w)).as_rotvec()
    np.testing.assert_allclose(mean, np.average(angles, weights=w) * axis, atol=1e-12)


def test_quaternion_mean_minimises_the_squared_angles() -> None:
    rng = np.random.default_rng(0)
    q = (Rotation.from_rotvec(0.4 * rng.standard_normal((7, 3)))).as_quat()
    mean = Rotation.from_quat(quaternion_mean(q))
    members = Rotation.from_quat(q)

    def cost(r: Rotation) -> float:
        return float(np.sum((r.inv() * members).magnitude() ** 2))

    best = cost(mean)
    for step in 0.01 * rng.standard_normal((50, 3)):
        assert cost(mean * Rotation.from_rotvec(step)) >= best - 1e-12


def test_union_averages_orientations_at_each_time() -> None:
    # Two members turning about z at different rates: the mean angle at each time.
    t = np.array([0.0, 1.0, 2.0])
    members = []
    for rate in (0.2, 0.6):
        q = Rotation.from_rotvec(np.outer(rate * t, [0, 0, 1])).as_quat()
        members.append(Trajectory(t, np.zeros((3, 3)), q))
    s = stereotype(members, "union")
    assert s.orientations is not None
    angles = Rotation.from_quat(s.orientations).as_rotvec()[:, 2]
    np.testing.assert_allclose(angles, 0.4 * t, atol=1e-12)


def test_orientations_are_dropped_when_a_member_lacks_them() -> None:
    a = Trajectory([0.0, 1.0], np.zeros((2, 3)), [[0, 0, 0, 1.0]] * 2)
    b = Trajectory([0.0, 1.0], np.ones((2, 3)))
    assert stereotype([a, b], "union").orientations is None


# --- DBA ---------------------------------------------------------------------------------


def test_dba_objective_never_increases_and_matches_a_naive_dtw() -> None:
    members = walks(1, 8)
    for anchor in (False, True):
        s = stereotype(members, "dba", max_iter=20, tol=0.0, anchor_ends=anchor)
        history = np.array(s.params["history"])
        assert len(history) >= 2
        assert np.all(np.diff(history) <= 1e-12 * history[:-1]), history
        assert history[-1] < history[0]
        if s.params["merged"] == 0:
            objective = sum(naive_dtw_cost(s.positions, m) for m in members)
            assert history[-1] == pytest.approx(objective, rel=1e-9)


def test_dba_anchors_the_ends_at_the_members_mean_ends() -> None:
    members = walks(2, 6)
    s = stereotype(members, "dba")
    np.testing.assert_allclose(s.start, np.mean([m[0] for m in members], axis=0), atol=1e-12)
    np.testing.assert_allclose(s.end, np.mean([m[-1] for m in members], axis=0), atol=1e-12)
    assert s.times[0] == 0.0
    assert np.all(np.diff(s.times) > 0)


def test_dba_starts_from_the_medoid() -> None:
    members = walks(4, 7)
    costs = np.array([[naive_dtw_cost(a, b) for b in members] for a in members])
    medoid = int(np.argmin(costs.sum(axis=1)))
    s = stereotype(members, "dba", max_iter=0, anchor_ends=False)
    assert s.params["medoid"] == str(medoid)
    if s.params["merged"] == 0:
        np.testing.assert_array_equal(s.positions, members[medoid])
    assert s.params["history"][0] == pytest.approx(costs[medoid].sum(), rel=1e-12)


def test_dba_length_choices() -> None:
    members = walks(5, 5, low=20, high=30)
    lengths = [len(m) for m in members]
    s = stereotype(members, "dba", length=17, max_iter=3)
    assert (s.params["length"], s.params["n_points"]) == (17, 17)
    assert len(s) == 17 - s.params["merged"]
    assert stereotype(members, "dba", length="longest").params["n_points"] == max(lengths)
    mean = stereotype(members, "dba", length="mean").params["n_points"]
    assert mean == round(np.mean(lengths))


def test_dba_timing_follows_the_members() -> None:
    # Members of one shape traversed in 2 s and in 4 s: the average lasts about 3 s.
    shape = np.column_stack([np.linspace(0, 1, 40), np.sin(np.linspace(0, 3, 40)), np.zeros(40)])
    slow = Trajectory(np.linspace(0, 4, 40), shape)
    fast = Trajectory(np.linspace(0, 2, 40), shape)
    s = stereotype([slow, fast], "dba")
    assert s.duration == pytest.approx(3.0)
    np.testing.assert_allclose(s.positions, shape, atol=1e-12)


# --- warp ---------------------------------------------------------------------------------


def test_warp_of_a_motion_and_its_slow_copy_is_the_motion_at_the_mean_pace() -> None:
    # B is A at half the speed: DTW matches them point for point, so the common clock
    # runs at 1.5× A's, and the average is A's path, timed by it.
    t = np.linspace(0.0, 2.0, 25)
    path = np.column_stack([np.sin(t), np.cos(2 * t), t**2])
    a = Trajectory(t, path, meta={"task_id": "a"})
    b = Trajectory(2 * t, path, meta={"task_id": "b"})
    s = stereotype([a, b], "warp")
    np.testing.assert_allclose(s.times, 1.5 * t, atol=1e-12)
    np.testing.assert_allclose(s.positions, path, atol=1e-12)
    np.testing.assert_allclose(s.tube_radius, 0.0, atol=1e-12)
    # The linear stretch to the mean duration is the same here.
    st = stereotype([a, b], "stretch", stretch_to="mean")
    np.testing.assert_allclose(st.positions, path, atol=1e-12)


def test_warp_starts_and_ends_at_the_members_mean_ends_and_stays_smooth() -> None:
    members = walks(9, 6)
    s = stereotype(members, "warp")
    np.testing.assert_allclose(s.start, np.mean([m[0] for m in members], axis=0), atol=1e-12)
    np.testing.assert_allclose(s.end, np.mean([m[-1] for m in members], axis=0), atol=1e-12)
    assert s.times[0] == 0.0
    assert s.times[-1] == pytest.approx(np.mean([len(m) - 1 for m in members]))
    assert np.all(np.diff(s.times) > 0)

    def length(p: np.ndarray) -> float:
        return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))

    # Each point is a mean of points interpolated along the members' own paths: its
    # path is no longer than the members' mean path (the triangle inequality).
    assert length(s.positions) <= np.mean([length(m) for m in members]) + 1e-9
    assert s.params["iterations"] >= 1


# --- curve --------------------------------------------------------------------------------


def evenly(path: np.ndarray, n: int) -> np.ndarray:
    """``n`` points evenly spaced along the polyline ``path`` (written out here, not
    robomem's)."""
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    at = np.linspace(0.0, along[-1], n)
    return np.column_stack([np.interp(at, along, path[:, c]) for c in range(path.shape[1])])


def lingering(seed: int, count: int) -> list[np.ndarray]:
    """Arcs that start slowly and end slowly (smoothstep timing), each its own bend and
    number of points, with a little noise."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        n = int(rng.integers(25, 45))
        u = np.linspace(0.0, 1.0, n)
        s = u * u * (3 - 2 * u)
        bend = rng.uniform(0.2, 0.4)
        p = np.column_stack([s, bend * np.sin(np.pi * s), 0.1 * s])
        out.append(p + 0.003 * rng.standard_normal(p.shape))
    return out


def test_curve_of_identical_evenly_spaced_members_returns_them() -> None:
    # A helix at constant speed: its points are evenly spaced along its own polyline,
    # so they are the curve, at distance 0, with their times and orientations.
    u = np.linspace(0.0, 2.0, 30)
    p = np.column_stack([np.cos(u), np.sin(u), 0.5 * u])
    t = np.cumsum(np.r_[0.0, np.linspace(0.1, 0.3, 29)])
    q = Rotation.from_rotvec(np.outer(u, [0.0, 0.0, 1.0])).as_quat()
    members = [Trajectory(t + 9 * k, p, q, meta={"task_id": f"h{k}"}) for k in range(3)]
    s = stereotype(members, "curve")
    np.testing.assert_allclose(s.positions, p, atol=1e-9)
    np.testing.assert_allclose(s.times, t, atol=1e-9)
    assert s.orientations is not None
    np.testing.assert_allclose(np.abs(np.sum(s.orientations * q, axis=1)), 1.0, atol=1e-12)
    np.testing.assert_allclose(s.tube_radius, 0.0, atol=1e-9)
    assert s.params["history"][0] == pytest.approx(0.0, abs=1e-9)


def test_curve_of_members_on_one_segment_spaces_them_evenly_along_it() -> None:
    # Every member goes from (0, 0, 0) to (2, 1, 0), lingering at both ends, in its own
    # number of points: the curve is the segment, 30 points evenly spaced along it.
    members = []
    for n in (21, 30, 37):
        u = np.linspace(0.0, 1.0, n)
        s = u * u * (3 - 2 * u)
        members.append(np.column_stack([2 * s, s, np.zeros(n)]))
    s = stereotype(members, "curve", length=30)
    segment = np.column_stack([np.linspace(0, 2, 30), np.linspace(0, 1, 30), np.zeros(30)])
    np.testing.assert_allclose(s.positions, segment, atol=1e-9)
    assert s.times[0] == 0.0
    assert s.times[-1] == pytest.approx(np.mean([20, 29, 36]))
    assert np.all(np.diff(s.times) > 0)


def test_curve_times_follow_the_members_progress() -> None:
    # One segment at constant speed, traversed in 2 s and in 4 s: halfway along its path
    # the curve is where the members are, on average, halfway along theirs, at 1.5 s.
    u = np.linspace(0.0, 1.0, 41)
    p = np.column_stack([u, 2 * u, -u])
    members = [Trajectory(np.linspace(0, 2, 41), p), Trajectory(np.linspace(0, 4, 41), p)]
    s = stereotype(members, "curve", length=21)
    np.testing.assert_allclose(s.times, np.linspace(0.0, 3.0, 21), atol=1e-9)
    # Members that linger at their ends: the curve moves no faster than they do.
    lingerers = lingering(6, 5)
    times = [np.linspace(0.0, 4.0 + k, len(m)) for k, m in enumerate(lingerers)]
    c = stereotype(lingerers, "curve", times=times)

    def top_speed(t: np.ndarray, x: np.ndarray) -> float:
        return float(np.max(np.linalg.norm(np.diff(x, axis=0), axis=1) / np.diff(t)))

    assert top_speed(c.times, c.positions) <= max(
        top_speed(t, m) for t, m in zip(times, lingerers, strict=True)
    )
    assert c.times[-1] == pytest.approx(np.mean([t[-1] for t in times]))


def test_curve_is_closer_to_lingering_members_than_union_and_reports_its_distance() -> None:
    members = lingering(4, 6)
    curve = stereotype(members, "curve")
    union = stereotype(members, "union")

    def closeness(average: np.ndarray) -> float:
        return float(
            np.mean([np.sqrt(naive_dtw_cost(evenly(average, len(m)), m)) for m in members])
        )

    assert closeness(curve.positions) < 0.9 * closeness(union.positions)
    # Its objective is the mean DTW distance of its points to the members, the lowest of
    # the rounds (no point was merged here, so the points are the curve's).
    assert curve.params["merged"] == 0
    mean_distance = np.mean([np.sqrt(naive_dtw_cost(curve.positions, m)) for m in members])
    assert min(curve.params["history"]) == pytest.approx(mean_distance, rel=1e-12)
    assert curve.params["iterations"] >= 1


def test_curve_starts_and_ends_at_the_members_mean_ends_within_their_mean_path() -> None:
    members = lingering(5, 7) + walks(9, 3, d=3)
    s = stereotype(members, "curve")
    np.testing.assert_allclose(s.start, np.mean([m[0] for m in members], axis=0), atol=1e-12)
    np.testing.assert_allclose(s.end, np.mean([m[-1] for m in members], axis=0), atol=1e-12)

    def length(p: np.ndarray) -> float:
        return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))

    assert length(s.positions) <= np.mean([length(m) for m in members]) + 1e-9
    assert s.params["length"] == "mean"
    assert s.params["n_points"] == round(np.mean([len(m) for m in members]))


# --- the default ---------------------------------------------------------------------------


def test_default_method_is_documented() -> None:
    members = walks(6, 4)
    s = stereotype(members)
    assert s.method == DEFAULT_METHOD


# --- smoothing ----------------------------------------------------------------------------


def test_smoothing_reports_its_deviation_and_widens_the_tube() -> None:
    rng = np.random.default_rng(7)
    t = np.linspace(0, 2, 60)
    clean = np.column_stack([np.sin(t), np.cos(t), t])
    members = [clean + 0.01 * rng.standard_normal(clean.shape) for _ in range(3)]
    s = stereotype(members, "union", times=[t, t, t])
    out = smooth(s)
    report = out.processing[-1]
    assert report["step"] == "smooth"
    deviation = np.linalg.norm(out.positions - s.positions, axis=1)
    assert report["max_deviation"] == pytest.approx(deviation.max())
    assert 0 < report["max_deviation"] < 0.05
    # Smoothing brings the average closer to the clean curve than the noise leaves it.
    assert np.abs(out.positions - clean).mean() < np.abs(s.positions - clean).mean()
    np.testing.assert_allclose(out.tube_radius, s.tube_radius + deviation)
    # A huge lam leaves only the straight-line fit of each coordinate.
    flat = smooth(s, lam=1e5)
    for c in range(3):
        line = np.polyval(np.polyfit(t, s.positions[:, c], 1), t)
        np.testing.assert_allclose(flat.positions[:, c], line, atol=1e-4)


def test_smoothing_a_trajectory_keeps_its_times_and_records_the_step() -> None:
    t = np.linspace(0, 1, 20)
    traj = Trajectory(t, np.column_stack([t, t**2, np.zeros(20)]), meta={"task_id": "x"})
    out = smooth(traj, lam=1e-4)
    assert isinstance(out, Trajectory)
    np.testing.assert_array_equal(out.times, t)
    assert out.meta["processing"][0]["step"] == "smooth"
    assert out.meta["task_id"] == "x"


# --- simplification -------------------------------------------------------------------------


def test_simplify_drops_collinear_points_and_keeps_a_bump() -> None:
    x = np.arange(7.0)
    p = np.column_stack([x, np.zeros(7), np.zeros(7)])
    p[3, 1] = 0.5  # a bump of 0.5 m in the middle
    traj = Trajectory(x, p)
    kept = simplify(traj, 0.4)
    assert kept.positions[:, 0].tolist() == [0.0, 3.0, 6.0]
    assert kept.meta["processing"][0]["points"] == 3
    # (2, 0) is |2·0.5 − 0·3| / |(3, 0.5)| from the segment (0, 0)–(3, 0.5), as is (4, 0).
    assert kept.meta["processing"][0]["max_deviation"] == pytest.approx(1 / np.sqrt(9.25))
    flat = simplify(traj, 0.6)
    assert flat.positions[:, 0].tolist() == [0.0, 6.0]
    assert flat.meta["processing"][0]["max_deviation"] == pytest.approx(0.5)


def test_simplify_keeping_timing_keeps_changes_of_speed() -> None:
    # A straight path, slow then fast: geometry alone drops every inner point; in time,
    # at t = 1 the chord from t=0 (x=0) to t=2 (x=4) is at x=2, but the motion is at 1.
    t = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
    x = np.array([0.0, 0.5, 1.0, 2.5, 4.0])
    traj = Trajectory(t, np.column_stack([x, np.zeros(5), np.zeros(5)]))
    assert len(simplify(traj, 0.1)) == 2
    timed = simplify(traj, 0.1, keep_timing=True)
    assert timed.positions[:, 0].tolist() == [0.0, 1.0, 4.0]
    assert timed.meta["processing"][0]["max_deviation"] == pytest.approx(0.0)


def test_simplify_a_stereotype_keeps_its_spread_aligned() -> None:
    members = walks(8, 3)
    s = stereotype(members, "union")
    out = simplify(s, 0.5)
    assert isinstance(out, Stereotype)
    kept = np.isin(s.times, out.times)
    np.testing.assert_array_equal(out.tube_radius, s.tube_radius[kept])
    np.testing.assert_array_equal(out.std, s.std[kept])
    assert out.processing[-1]["points"] == len(out) < len(s)
    # Every dropped point lies within the tolerance of the simplified path.
    assert out.processing[-1]["max_deviation"] <= 0.5


# --- bad input ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"method": "mean"}, "method must be one of"),
        ({"stretch_to": "median"}, "stretch_to must be one of"),
        ({"coverage": 0.0}, "coverage"),
        ({"weights": [1.0]}, "weights has shape"),
        ({"weights": [1.0, -1.0]}, r"weights\[1\]"),
        ({"weights": [0.0, 0.0]}, "all 0"),
        ({"max_iter": -1}, "max_iter"),
        ({"method": "dba", "length": 0}, "length"),
        ({"method": "dba", "length": "median"}, "length must be"),
        ({"method": "curve", "length": 1}, "at least 2 points"),
        ({"method": "curve", "length": "medoid"}, "length must be 'mean'"),
        ({"times": [[0.0, 1.0]]}, "times has 1 entries"),
        ({"times": [[0.0, 0.0], [0.0, 1.0]]}, "strictly increasing"),
    ],
)
def test_bad_arguments(kwargs: dict[str, object], message: str) -> None:
    members = [np.zeros((2, 3)), np.ones((2, 3))]
    with pytest.raises(UsageError, match=message):
        stereotype(members, **kwargs)  # type: ignore[arg-type]


def test_bad_members() -> None:
    with pytest.raises(UsageError, match="non-empty"):
        stereotype([])
    with pytest.raises(UsageError, match="member 1 has 2 dimensions"):
        stereotype([np.zeros((2, 3)), np.zeros((2, 2))], "union")
    with pytest.raises(UsageError, match="member 0 contains NaN"):
        stereotype([np.full((2, 3), np.nan)], "union")
    with pytest.raises(UsageError, match="own times"):
        stereotype([Trajectory([0.0], [[0, 0, 0]])], "union", times=[[0.0]])
    with pytest.raises(UsageError, match="a Trajectory is 3-D"):
        stereotype([np.zeros((2, 2))], "union").as_trajectory()


def test_a_trusted_stereotype_holds_what_it_was_given() -> None:
    import dataclasses

    from robomem.average import Stereotype, stereotype

    rng = np.random.default_rng(5)
    made = stereotype([rng.normal(size=(15, 3)) + k * 0.01 for k in range(3)], "warp", n_jobs=1)
    values = {f.name: getattr(made, f.name) for f in dataclasses.fields(made)}
    trusted = Stereotype._trusted(**values)
    for name, value in values.items():
        got = getattr(trusted, name)
        if isinstance(value, np.ndarray):
            assert got is value  # no copy
        else:
            assert got == value
    defaults = Stereotype._trusted(**{k: values[k] for k in list(values)[:8]})
    assert (defaults.success_rate, defaults.frame, defaults.processing) == (None, "", ())
    assert dict(defaults.params) == {}
    with pytest.raises(TypeError, match="needs the field 'orientations'"):
        Stereotype._trusted(times=made.times, positions=made.positions)
    with pytest.raises(TypeError, match="no field 'bogus'"):
        Stereotype._trusted(**values, bogus=1)
