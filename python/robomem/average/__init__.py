"""Stereotypical motions: one representative trajectory for a cluster of trajectories.

A cluster of similar motions (say the GRASPs of one cluster of
:class:`~robomem.cluster.TrajectoryDBSCAN`) becomes something a robot can follow once it
is averaged into one motion, its *stereotype*. :func:`stereotype` does it five ways:

``"union"`` (the seed's method)
    Every member's times are taken relative to its own start; the stereotype's times
    are the union of all of them. At each of these times a member without a point there
    is interpolated linearly between its neighbouring points, and past its end it holds
    its last point; the stereotype is the (weighted) mean of the members, point by point.
    All members are averaged at once, not pairwise. Times closer than a nanosecond
    (relative to the duration, for motions longer than a second) count as one.
``"stretch"`` (the seed's improvement)
    First each member's times are scaled to one duration,
    ``t_new = t_first + (t_old − t_first) · L / (t_last − t_first)``, with ``L`` the
    duration of the longest member (``stretch_to="longest"``), the shortest
    (``"shortest"``) or the mean (``"mean"``); then as ``"union"``. Shortening a motion
    asks the robot for higher speeds, which it may not reach: ``"longest"`` is the
    default for that reason.
``"dba"`` (DTW barycenter averaging, Petitjean et al. 2011; the kernel is in the Rust
core)
    Starting from the cluster's medoid (the member of least weighted sum of DTW costs to
    the others), every member is aligned to the current average by DTW and each point of
    the average is replaced by the weighted mean of the member points aligned to it,
    until the objective, the weighted sum of the DTW costs, improves by less than
    ``tol`` (relative) or after ``max_iter`` rounds. It never increases from one round
    to the next. ``length`` chooses the number of points ("medoid", "mean", "longest" or
    a number; the medoid resampled linearly). With ``anchor_ends=True`` (the default)
    the first and last points are held at the weighted means of the members' first and
    last points, where the seed's average puts them: plain DBA lets every member point
    aligned to the first or last point pull it, and its ends drift into the motion. The
    times of a point are the weighted mean of the times of the member points aligned
    to it (relative to each member's start); consecutive points that end up at the same
    time (members that stay on one point for two points of the average) are merged.
    A DBA barycenter is jagged where the members lie apart: neighbouring points average
    different subsets of member points, and the path it traces can be several times
    longer than any member's.
``"warp"`` (DBA's alignment, the seed's averaging)
    DBA as above gives, for every member, its *clock*: at each point of the
    barycenter, the mean time of the member points aligned to it, from 0 to the
    member's duration. The common clock is the weighted mean of the members' clocks.
    Each member is re-timed through its own clock onto the common one (a piecewise
    linear, non-decreasing map of its times), then averaged as ``"union"`` does, at the
    common clock's times: a non-linear ``"stretch"`` chosen by DTW. Every member is
    interpolated along its own path, so the average is as smooth as the members are;
    it starts and ends at the members' mean start and end.
``"curve"`` (the DTW curve; the rounds are in the Rust core)
    The polyline whose ``length`` points, spaced evenly along it, are closest to the
    members: it minimises the weighted mean DTW distance from those points to the
    members, so it judges the path a stereotype traces and not how its points are
    spread along it (members sampled in time crowd their points where the robot moves
    slowly). From the ``"stretch"`` average, each round aligns every member to the
    evenly spaced points by DTW and, with those alignments fixed, solves a least
    squares for the polyline's vertices, each member weighted by the inverse of its
    distance (Weiszfeld's iteration: the sum of distances decreases, not of their
    squares), the first and last vertices held at the members' mean start and end. A
    round is damped towards the previous vertices, and kept no longer than the
    members' mean path: the distance alone would reward zig-zags, which put more
    evenly spaced points where the members linger. The rounds stop when one does not
    lower the lowest distance so far by ``tol``; the best curve is returned. Its times
    follow the members' progress: at a fraction of its path, the members' mean time of
    reaching that fraction of theirs (from 0 to their mean duration, at speeds like
    theirs). Its orientations, spread and tube come from its final alignment, as DBA's.

Which is the default was decided by the evaluation in ``benches/bench_average.py``
(``docs/benchmarks.md``): see :data:`DEFAULT_METHOD`.

Besides positions, a :class:`Stereotype` carries the mean orientation at each point
(the geodesic mean of the members' unit quaternions, aligned as the positions are), the
spread of the members about it, its start, end and ``delta = |end − start|``, the
member ids, the parameters that made it and its members' success rate. (It is defined
in :mod:`robomem.model`, with the other values, so that the motion KB stores it without
this module; ``robomem.average.Stereotype`` is the same class.)

Post-processing, on stereotypes or trajectories: :func:`smooth` (a smoothing spline per
coordinate) and :func:`simplify` (Ramer-Douglas-Peucker in 3-D, or keeping the timing),
each reporting how far it moved the motion.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, Literal, TypeAlias, overload

import numpy as np
import numpy.typing as npt
from scipy.interpolate import make_smoothing_spline
from scipy.spatial.transform import Rotation, Slerp

from robomem import _core
from robomem.errors import UsageError
from robomem.model import Stereotype, Trajectory, outcome_label
from robomem.preprocess import progress, resample_arc_length

__all__ = [
    "DEFAULT_METHOD",
    "Member",
    "Stereotype",
    "quaternion_mean",
    "simplify",
    "smooth",
    "stereotype",
]

FloatArray = npt.NDArray[np.float64]
Method: TypeAlias = Literal["union", "stretch", "dba", "warp", "curve"]
Member: TypeAlias = "Trajectory | npt.ArrayLike"
"""A member: a :class:`~robomem.model.Trajectory`, or an array ``(n_points, d)``."""

DEFAULT_METHOD: Method = "curve"
"""The method :func:`stereotype` uses unless told otherwise: ``"curve"``.

Chosen by ``benches/bench_average.py`` (figures in ``docs/benchmarks.md``): of the
methods here it was the closest to its members everywhere, by the mean DTW distance
after arc-length resampling: 11.0 % closer than ``"union"`` on the simulated GRASPs
(``"warp"`` 6.2 %, DBA and tslearn's DBA 4–5 % farther than ``"union"``), 5.8 % on
ArticularyWordRecognition and 8.7 % on LIBRAS (tslearn's DBA 5.0 % and 5.7 %), at
11–18× tslearn's speed. It starts and ends exactly where ``"union"`` does, at the
members' mean start and end, and its path is no longer than its members' mean path (a
DBA barycenter traced paths 3× longer than its members' on the simulated GRASPs, a
jagged motion no robot should follow).
"""

_METHODS = ("union", "stretch", "dba", "warp", "curve")
# (max_iter, tol): for "dba" and "warp", then for "curve" (whose rounds cost an alignment
# each and settle within a few; see robomem_core::curve).
_ROUNDS = ((30, 1e-5), (8, 3e-3))
_STRETCH = ("longest", "shortest", "mean")
_SUCCESS = "succeeded"


# --- members ---------------------------------------------------------------------------


@dataclass(frozen=True)
class _Members:
    times: list[FloatArray]  # relative to each member's start
    positions: list[FloatArray]
    orientations: list[FloatArray] | None
    weights: FloatArray
    ids: tuple[str, ...]
    success_rate: float | None
    frame: str
    reference: str


def _members(
    members: Sequence[Member],
    times: Sequence[npt.ArrayLike] | None,
    weights: npt.ArrayLike | None,
) -> _Members:
    if isinstance(members, Trajectory) or len(members) == 0:
        raise UsageError("members must be a non-empty sequence of trajectories or arrays")
    if times is not None and len(times) != len(members):
        raise UsageError(f"times has {len(times)} entries for {len(members)} members")
    ts: list[FloatArray] = []
    ps: list[FloatArray] = []
    qs: list[FloatArray] | None = []
    ids: list[str] = []
    outcomes: list[bool] = []
    frames: set[str] = set()
    references: set[str] = set()
    for i, m in enumerate(members):
        if isinstance(m, Trajectory):
            if times is not None:
                raise UsageError(f"member {i} is a Trajectory: it has its own times")
            t, p = m.times, m.positions
            q = m.orientations
            ids.append(str(m.meta.get("task_id", i)))
            label = outcome_label(m.meta)
            if label in (_SUCCESS, "failed"):  # an unknown outcome is neither
                outcomes.append(label == _SUCCESS)
            frames.add(m.frame)
            references.add(m.reference)
        else:
            try:
                p = np.asarray(m, dtype=np.float64)
            except (TypeError, ValueError) as err:
                raise UsageError(f"member {i} is not an array of numbers: {err}") from None
            if p.ndim == 1:
                p = p[:, np.newaxis]
            if p.ndim != 2 or p.shape[0] == 0 or p.shape[1] == 0:
                raise UsageError(f"member {i} must have shape (n_points, d), got {p.shape}")
            if not np.all(np.isfinite(p)):
                raise UsageError(f"member {i} contains NaN or infinity")
            if times is None:
                t = np.arange(p.shape[0], dtype=np.float64)
            else:
                t = np.asarray(times[i], dtype=np.float64)
                if t.shape != (p.shape[0],):
                    raise UsageError(
                        f"times[{i}] has shape {t.shape}, member {i} has {p.shape[0]} points"
                    )
                if not np.all(np.isfinite(t)) or (t.size > 1 and not np.all(np.diff(t) > 0)):
                    raise UsageError(f"times[{i}] must be finite and strictly increasing")
            q = None
            ids.append(str(i))
            frames.add("")
            references.add("")
        if ps and p.shape[1] != ps[0].shape[1]:
            raise UsageError(
                f"member {i} has {p.shape[1]} dimensions, member 0 has {ps[0].shape[1]}"
            )
        ts.append(np.asarray(t - t[0], dtype=np.float64))
        ps.append(np.ascontiguousarray(p, dtype=np.float64))
        if q is None:
            qs = None
        elif qs is not None:
            qs.append(np.asarray(q, dtype=np.float64))
    if weights is None:
        w = np.ones(len(ps))
    else:
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != (len(ps),):
            raise UsageError(f"weights has shape {w.shape}, expected ({len(ps)},)")
        bad = np.flatnonzero(~(np.isfinite(w) & (w >= 0)))
        if bad.size:
            raise UsageError(f"weights[{bad[0]}] must be finite and >= 0, not {w[bad[0]]}")
        if not np.any(w > 0):
            raise UsageError("weights are all 0: no member to average")
    return _Members(
        times=ts,
        positions=ps,
        orientations=qs,
        weights=w,
        ids=tuple(ids),
        success_rate=float(np.mean(outcomes)) if outcomes else None,
        frame=frames.pop() if len(frames) == 1 else "",
        reference=references.pop() if len(references) == 1 else "",
    )


# --- statistics --------------------------------------------------------------------------


def quaternion_mean(
    quaternions: npt.ArrayLike, weights: npt.ArrayLike | None = None, *, iterations: int = 20
) -> FloatArray:
    """The geodesic (Karcher) mean of unit quaternions ``(x, y, z, w)``, over axis -2.

    ``quaternions`` has shape ``(..., k, 4)``: ``k`` rotations to average for each
    leading index. ``q`` and ``-q`` are the same rotation and count the same. The mean
    minimises the weighted sum of squared rotation angles to the members; it is found by
    Gauss-Newton steps from the sign-aligned normalised sum, and is unique when the
    members lie within a ball of radius π/2. For rotations about one axis it is the
    rotation by the weighted mean angle.

    Examples
    --------
    >>> from scipy.spatial.transform import Rotation
    >>> q = Rotation.from_rotvec([[0, 0, 0.1], [0, 0, 0.5], [0, 0, 1.2]]).as_quat()
    >>> round(float(Rotation.from_quat(quaternion_mean(q)).magnitude()), 12)
    0.6
    """
    q = np.asarray(quaternions, dtype=np.float64)
    if q.ndim < 2 or q.shape[-1] != 4:
        raise UsageError(f"quaternions must have shape (..., k, 4), got {q.shape}")
    lead, k = q.shape[:-2], q.shape[-2]
    w = np.ones(k) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != (k,) or not np.all(w >= 0) or not np.any(w > 0):
        raise UsageError(f"weights must be {k} numbers >= 0, not all 0")
    w = w / w.sum()
    q = q.reshape(-1, k, 4)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    # Start: the weighted sum with every sign turned towards the heaviest member.
    ref = q[:, int(np.argmax(w))][:, np.newaxis]
    signs = np.where(np.sum(q * ref, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    start = np.einsum("k,nkc->nc", w, q * signs)
    mean = start / np.linalg.norm(start, axis=-1, keepdims=True)
    for _ in range(iterations):
        # The members seen from the mean, in the tangent space at the mean.
        offsets = _log(_multiply(_conjugate(mean)[:, np.newaxis], q))
        step = np.einsum("k,nkc->nc", w, offsets)
        mean = _multiply(mean, _exp(step))
        mean /= np.linalg.norm(mean, axis=-1, keepdims=True)
        if float(np.max(np.linalg.norm(step, axis=-1))) < 1e-10:
            break
    return np.asarray(mean.reshape(*lead, 4), dtype=np.float64)


# Quaternions (x, y, z, w) in numpy, vectorised: scipy's Rotation objects cost more to
# build than these few operations on the thousands of quaternions of a stereotype.


def _conjugate(q: FloatArray) -> FloatArray:
    return np.asarray(q * np.array([-1.0, -1.0, -1.0, 1.0]), dtype=np.float64)


def _multiply(a: FloatArray, b: FloatArray) -> FloatArray:
    """The Hamilton product ``a b`` (the rotation ``b`` first, then ``a``)."""
    av, aw = a[..., :3], a[..., 3:]
    bv, bw = b[..., :3], b[..., 3:]
    v = aw * bv + bw * av + np.cross(av, bv)
    w = aw * bw - np.sum(av * bv, axis=-1, keepdims=True)
    return np.concatenate([v, w], axis=-1)


def _log(q: FloatArray) -> FloatArray:
    """The rotation vector of unit quaternions (the angle in ``[0, π]``, either sign)."""
    q = np.where(q[..., 3:] < 0, -q, q)
    s = np.linalg.norm(q[..., :3], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., 3:])
    # angle / s → 2 / w as s → 0 (then w → 1).
    scale = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0 / q[..., 3:])
    return np.asarray(q[..., :3] * scale, dtype=np.float64)


def _exp(r: FloatArray) -> FloatArray:
    """The unit quaternion of rotation vectors."""
    angle = np.linalg.norm(r, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(θ/2) / θ → 1/2 − θ²/48 as θ → 0.
    sinc = np.where(angle > 1e-8, np.sin(half) / np.where(angle > 1e-8, angle, 1.0), 0.5)
    return np.concatenate([r * sinc, np.cos(half)], axis=-1)


def _consistent_signs(q: FloatArray) -> FloatArray:
    """``q`` with each quaternion's sign chosen to be closest to the one before."""
    out = q.copy()
    for i in range(1, out.shape[0]):
        if float(out[i] @ out[i - 1]) < 0:
            out[i] = -out[i]
    return out


def _weighted_quantile(values: FloatArray, weights: FloatArray, fraction: float) -> FloatArray:
    """Per row of ``values`` (n, k): the least value ``v`` with weight of ``values ≤ v``
    at least ``fraction`` of the total."""
    order = np.argsort(values, axis=1, kind="stable")
    sorted_values = np.take_along_axis(values, order, axis=1)
    cum = np.cumsum(weights[order], axis=1) / weights.sum()
    idx = np.argmax(cum >= fraction * (1 - 1e-12), axis=1)
    return np.asarray(sorted_values[np.arange(values.shape[0]), idx], dtype=np.float64)


def _spread(
    mean: FloatArray, points: FloatArray, weights: FloatArray, coverage: float
) -> tuple[FloatArray, FloatArray]:
    """``points`` (n, k, d): per-coordinate weighted std and the covering tube radius."""
    wn = weights / weights.sum()
    diff = points - mean[:, np.newaxis, :]
    std = np.sqrt(np.einsum("k,nkd->nd", wn, diff**2))
    radius = _weighted_quantile(np.linalg.norm(diff, axis=2), weights, coverage)
    return std, radius


# --- the methods ---------------------------------------------------------------------------


def _stretched(times: list[FloatArray], to: str) -> list[FloatArray]:
    durations = np.array([float(t[-1]) for t in times])
    if to == "longest":
        target = float(durations.max())
    elif to == "shortest":
        target = float(durations[durations > 0].min()) if np.any(durations > 0) else 0.0
    else:
        target = float(durations[durations > 0].mean()) if np.any(durations > 0) else 0.0
    # A member of one point has no duration to scale and stays at t = 0.
    return [t * (target / d) if d > 0 else t for t, d in zip(times, durations, strict=True)]


def _union_points(m: _Members, times: list[FloatArray]) -> tuple[FloatArray, FloatArray]:
    """The union of ``times`` (merged within a nanosecond, see :func:`stereotype`) and
    every member at each of those times ``(n, k, d)``, holding its ends."""
    grid = np.unique(np.concatenate(times))
    # Times equal but for rounding (members' stamps made relative to their starts) are
    # one time: a spacing below a nanosecond in a motion of seconds is noise.
    if grid.size > 1:
        close = np.diff(grid) <= 1e-9 * max(1.0, float(np.abs(grid).max()))
        grid = grid[np.concatenate([[True], ~close])]
    # All members in one interpolation a coordinate: member k's times shifted by k·gap
    # (beyond every duration) and the grid clipped to its times, so that it holds its
    # first and last points outside them.
    k_members = len(times)
    gap = 2.0 * (float(grid[-1]) - float(grid[0])) + 1.0
    shift = gap * np.arange(k_members)
    xp = np.concatenate([t + o for t, o in zip(times, shift, strict=True)])
    at = np.concatenate([np.clip(grid, t[0], t[-1]) + o for t, o in zip(times, shift, strict=True)])
    stacked = np.concatenate(m.positions)
    points = np.stack([np.interp(at, xp, stacked[:, c]) for c in range(stacked.shape[1])], axis=1)
    return grid, points.reshape(k_members, grid.size, -1).transpose(1, 0, 2)


def _union(
    m: _Members, times: list[FloatArray], coverage: float
) -> tuple[FloatArray, FloatArray, FloatArray | None, FloatArray, FloatArray]:
    grid, points = _union_points(m, times)
    w = m.weights
    mean = np.einsum("k,nkd->nd", w / w.sum(), points)
    quats = None
    if m.orientations is not None:
        per_member = []
        for t, q in zip(times, m.orientations, strict=True):
            if t.shape[0] == 1:
                per_member.append(np.repeat(q[:1], grid.shape[0], axis=0))
                continue
            inside = np.clip(grid, t[0], t[-1])
            per_member.append(Slerp(t, Rotation.from_quat(q))(inside).as_quat())
        quats = _consistent_signs(quaternion_mean(np.stack(per_member, axis=1), w))
    std, radius = _spread(mean, points, w, coverage)
    return grid, mean, quats, std, radius


def _resample_index(points: FloatArray, n: int) -> FloatArray:
    """``points`` resampled linearly over its index to ``n`` points."""
    if points.shape[0] == n:
        return points.copy()
    src = np.linspace(0.0, 1.0, points.shape[0])
    dst = np.linspace(0.0, 1.0, n)
    return np.column_stack([np.interp(dst, src, points[:, c]) for c in range(points.shape[1])])


def _medoid(m: _Members, band: int | None, dim_weights: Sequence[float] | None, n_jobs: int) -> int:
    from robomem.metrics import cdist_dtw

    costs = cdist_dtw(
        m.positions,
        sakoe_chiba_radius=band,
        weights=dim_weights,
        squared=True,
        n_jobs=n_jobs or None,
    )
    return int(np.argmin(costs @ m.weights))


def _cells(
    m: _Members, paths: Sequence[npt.NDArray[np.int64]]
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.intp]]:
    """The cells of all members' DTW ``paths`` at once: the average's point, the
    member's point as a row of the members' points stacked in order, and the member."""
    offsets = np.cumsum([0] + [p.shape[0] for p in m.positions[:-1]])
    rows = np.concatenate([p[:, 0] for p in paths])
    cols = np.concatenate([p[:, 1] + o for p, o in zip(paths, offsets, strict=True)])
    owner = np.repeat(np.arange(len(paths)), [p.shape[0] for p in paths])
    return rows, cols, owner


def _aligned(
    m: _Members, paths: Sequence[npt.NDArray[np.int64]], n: int, *, points: bool, orientations: bool
) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    """Per point of an average of ``n`` points and per member: the mean of the member's
    points (if ``points``; else an empty array), times and orientations (if
    ``orientations`` and the members have them) that its DTW ``paths`` align to it."""
    k_members, d = len(m.positions), m.positions[0].shape[1]
    rows, cols, owner = _cells(m, paths)
    at = rows * k_members + owner
    counts = np.bincount(at, minlength=n * k_members).astype(np.float64)

    def mean_of(values: FloatArray) -> FloatArray:
        """Per (point, member) the mean of ``values`` (cells, c) over its cells."""
        c = values.shape[1]
        flat = (at[:, np.newaxis] * c + np.arange(c)).ravel()
        sums = np.bincount(flat, values.ravel(), n * k_members * c).reshape(n, k_members, c)
        return np.asarray(sums / counts.reshape(n, k_members, 1), dtype=np.float64)

    t_al = mean_of(np.concatenate(m.times)[cols, np.newaxis])[:, :, 0]
    out = mean_of(np.concatenate(m.positions)[cols]) if points else np.empty((0, k_members, d))
    q_al = None
    if orientations and m.orientations is not None:
        # The member's orientations aligned to each point: a few neighbours, so the
        # normalised sum of the sign-aligned quaternions (their chordal mean).
        q = np.concatenate([_consistent_signs(q) for q in m.orientations])[cols]
        q_al = mean_of(q)
        q_al /= np.linalg.norm(q_al, axis=2, keepdims=True)
    return out, t_al, q_al


def _first_of_equal_times(times: FloatArray) -> npt.NDArray[np.bool_]:
    """Which points to keep of a non-decreasing ``times``: the first of each run of equal
    times, except that a run ending the motion keeps its last, so that the end stays."""
    keep = np.concatenate([[True], np.diff(times) > 0])
    if times.size > 1 and not keep[-1]:
        last_kept = np.flatnonzero(keep)[-1]
        keep[last_kept] = last_kept == 0
        keep[-1] = True
    return keep


def _length(m: _Members, length: int | str, medoid: int | None) -> int:
    """The number of points ``length`` asks for (``medoid``: the medoid's index, for
    ``"medoid"``)."""
    lengths = np.array([p.shape[0] for p in m.positions])
    if isinstance(length, str):
        if length == "medoid" and medoid is not None:
            return int(lengths[medoid])
        if length == "mean":
            return round(float(np.average(lengths, weights=m.weights)))
        if length == "longest":
            return int(lengths.max())
        raise UsageError(
            f"length must be 'medoid', 'mean', 'longest' or a number, not {length!r}"
            if medoid is not None
            else f"length must be 'mean', 'longest' or a number, not {length!r}"
        )
    if isinstance(length, bool) or not isinstance(length, int | np.integer) or length < 1:
        raise UsageError(f"length must be a positive integer, not {length!r}")
    return int(length)


def _aligned_average(
    m: _Members,
    times: FloatArray,
    positions: FloatArray,
    aligned: FloatArray,
    aligned_orientations: FloatArray | None,
    coverage: float,
    info: dict[str, Any],
) -> tuple[FloatArray, FloatArray, FloatArray | None, FloatArray, FloatArray, dict[str, Any]]:
    """An average of ``positions`` at ``times`` with its members' ``aligned`` points and
    orientations (from :func:`_aligned`): its mean orientations, spread and tube, the
    points of equal time merged (in DBA, the same member points aligned twice), and
    ``info`` with the number merged."""
    w = m.weights
    quats = (
        None
        if aligned_orientations is None
        else _consistent_signs(quaternion_mean(aligned_orientations, w))
    )
    std, radius = _spread(positions, aligned, w, coverage)
    keep = _first_of_equal_times(times)
    info["merged"] = int(times.size - keep.sum())
    return (
        times[keep],
        positions[keep],
        None if quats is None else quats[keep],
        std[keep],
        radius[keep],
        info,
    )


def _mean_point(m: _Members, wn: FloatArray, index: int) -> FloatArray:
    """The members' point ``index`` (0: the starts, -1: the ends), averaged by ``wn``."""
    return np.asarray(wn @ np.stack([p[index] for p in m.positions]), dtype=np.float64)


def _dba(
    m: _Members,
    *,
    length: int | str,
    max_iter: int,
    tol: float,
    band: int | None,
    dim_weights: Sequence[float] | None,
    anchor_ends: bool,
    coverage: float,
    n_jobs: int,
    warp: bool,
) -> tuple[FloatArray, FloatArray, FloatArray | None, FloatArray, FloatArray, dict[str, Any]]:
    w = m.weights
    medoid = _medoid(m, band, dim_weights, n_jobs)
    n = _length(m, length, medoid)
    init = np.ascontiguousarray(_resample_index(m.positions[medoid], n))
    wn = w / w.sum()
    anchors: dict[str, list[float] | None] = {"anchor_start": None, "anchor_end": None}
    if anchor_ends:
        anchors["anchor_start"] = [float(v) for v in _mean_point(m, wn, 0)]
        if n > 1:
            anchors["anchor_end"] = [float(v) for v in _mean_point(m, wn, -1)]
    bary, history, iterations, converged, paths = _core.dba(
        m.positions,
        init,
        weights=w,
        band=band,
        dim_weights=None if dim_weights is None else [float(v) for v in dim_weights],
        max_iter=max_iter,
        tol=tol,
        n_jobs=n_jobs,
        **anchors,
    )
    points, t_al, q_al = _aligned(m, paths, n, points=not warp, orientations=not warp)
    times = t_al @ wn
    info = {
        "iterations": int(iterations),
        "converged": bool(converged),
        "history": [float(v) for v in history],
        "medoid": m.ids[medoid],
        "n_points": n,
    }
    if warp:
        return (*_warped(m, t_al, coverage), info)
    return _aligned_average(m, times, bary, points, q_al, coverage, info)


def _runs_kept(t: FloatArray) -> npt.NDArray[np.bool_]:
    """Of each run of equal values in the non-decreasing ``t``, the last, except that the
    first run keeps its first: so that the first and the last points both stay.

    >>> _runs_kept(np.array([0.0, 0.0, 1.0, 2.0, 2.0])).tolist()
    [True, False, True, False, True]
    """
    keep = np.concatenate([np.diff(t) > 0, [True]])
    end_of_first = int(np.argmax(keep))
    if end_of_first > 0:
        keep[end_of_first] = False
        keep[0] = True
    return keep


def _warped(
    m: _Members, aligned_times: FloatArray, coverage: float
) -> tuple[FloatArray, FloatArray, FloatArray | None, FloatArray, FloatArray]:
    """The members re-timed onto the common clock of their DBA alignment, then averaged
    point-wise at the clock's times (see :func:`stereotype`, method ``"warp"``)."""
    w = m.weights
    wn = w / w.sum()
    n, k_members = aligned_times.shape
    durations = np.array([float(t[-1]) for t in m.times])
    # Each member's clock: its mean aligned time at each barycenter point, from its own
    # start to its own end; the common clock is their weighted mean.
    clocks = aligned_times.copy()
    clocks[0] = 0.0
    if n > 1:
        clocks[-1] = durations
    common = np.maximum.accumulate(clocks @ wn)
    grid = common[np.concatenate([[True], np.diff(common) > 0])]
    d = m.positions[0].shape[1]
    points = np.empty((grid.size, k_members, d))
    per_member_q: list[FloatArray] = []
    for k in range(k_members):
        # The member's time → common time, through its clock (knots merged where the
        # clock stands still, their common times averaged).
        clock = clocks[:, k]
        starts = np.flatnonzero(np.concatenate([[True], np.diff(clock) > 0]))
        knots = clock[starts]
        targets = np.add.reduceat(common, starts) / np.diff(np.append(starts, n))
        retimed = (
            np.interp(m.times[k], knots, targets) if knots.size > 1 else np.zeros_like(m.times[k])
        )
        keep = _runs_kept(retimed)
        t, x = retimed[keep], m.positions[k][keep]
        points[:, k, :] = np.column_stack([np.interp(grid, t, x[:, c]) for c in range(d)])
        if m.orientations is not None:
            q = m.orientations[k][keep]
            if t.size == 1:
                per_member_q.append(np.repeat(q, grid.size, axis=0))
            else:
                inside = np.clip(grid, t[0], t[-1])
                per_member_q.append(Slerp(t, Rotation.from_quat(q))(inside).as_quat())
    mean = np.einsum("k,nkd->nd", wn, points)
    quats = None
    if m.orientations is not None:
        quats = _consistent_signs(quaternion_mean(np.stack(per_member_q, axis=1), w))
    std, radius = _spread(mean, points, w, coverage)
    return grid - grid[0], mean, quats, std, radius


def _progress_times(m: _Members, points: FloatArray) -> FloatArray:
    """``"curve"``'s times: at the fraction ``σ`` of its path, the members' weighted mean
    time of reaching the fraction ``σ`` of theirs (a member that stands still over a
    stretch of its path counts the middle of that stay; the first stay its start, the
    last its end)."""
    wn = m.weights / m.weights.sum()
    at = progress(points)
    # Every member's progress, shifted by 2k so that one interpolation serves them all.
    sizes = np.array([t.size for t in m.times])
    owner = np.repeat(np.arange(sizes.size), sizes)
    f = np.concatenate([progress(p) for p in m.positions]) + 2.0 * owner
    t = np.concatenate(m.times)
    starts = np.flatnonzero(np.concatenate([[True], np.diff(f) > 0]))
    stays = np.add.reduceat(t, starts) / np.diff(np.append(starts, t.size))
    first = np.concatenate([[True], owner[starts[1:]] != owner[starts[:-1]]])
    last = np.concatenate([first[1:], [True]])
    stays[first] = t[starts[first]]
    ends = np.cumsum(sizes) - 1
    stays[last] = t[ends]
    reached = np.interp(
        (at[np.newaxis, :] + 2.0 * np.arange(sizes.size)[:, np.newaxis]).ravel(), f[starts], stays
    ).reshape(sizes.size, at.size)
    return np.asarray(wn @ reached, dtype=np.float64)


def _curve(
    m: _Members,
    *,
    length: int | str,
    max_iter: int,
    tol: float,
    band: int | None,
    dim_weights: Sequence[float] | None,
    coverage: float,
    n_jobs: int,
) -> tuple[FloatArray, FloatArray, FloatArray | None, FloatArray, FloatArray, dict[str, Any]]:
    """The polyline whose evenly spaced points are closest to the members by DTW (see
    :func:`stereotype`, method ``"curve"``; the rounds are ``robomem_core::curve``)."""
    w = m.weights
    wn = w / w.sum()
    n = _length(m, length, None)
    if n < 2:
        raise UsageError(f'"curve" needs a length of at least 2 points, not {n}')
    # From the seed's stretched average, n points evenly spaced along it, its ends at
    # the members' mean start and end.
    _, stretched = _union_points(m, _stretched(m.times, "longest"))
    init = resample_arc_length([np.einsum("k,nkd->nd", wn, stretched)], n)[0]
    init[0] = _mean_point(m, wn, 0)
    init[-1] = _mean_point(m, wn, -1)
    points, _, history, iterations, converged, paths = _core.curve(
        m.positions,
        np.ascontiguousarray(init),
        weights=w,
        band=band,
        dim_weights=None if dim_weights is None else [float(x) for x in dim_weights],
        max_iter=max_iter,
        tol=tol,
        n_jobs=n_jobs,
    )
    spread, _, q_al = _aligned(m, paths, n, points=True, orientations=True)
    times = _progress_times(m, points)
    info = {
        "iterations": int(iterations),
        "converged": bool(converged),
        "history": [float(v) for v in history],
        "n_points": n,
    }
    return _aligned_average(m, times, points, spread, q_al, coverage, info)


def stereotype(
    members: Sequence[Member],
    method: Method = DEFAULT_METHOD,
    *,
    times: Sequence[npt.ArrayLike] | None = None,
    weights: npt.ArrayLike | None = None,
    stretch_to: Literal["longest", "shortest", "mean"] = "longest",
    length: int | Literal["medoid", "mean", "longest"] | None = None,
    max_iter: int | None = None,
    tol: float | None = None,
    sakoe_chiba_radius: int | None = None,
    dim_weights: Sequence[float] | None = None,
    anchor_ends: bool = True,
    coverage: float = 0.9,
    n_jobs: int | None = None,
) -> Stereotype:
    """The stereotypical motion of ``members``.

    Parameters
    ----------
    members : sequence of Trajectory or array_like of shape (n_points_i, d)
        The motions to average (a cluster). Arrays take their times from ``times``.
    method : {"union", "stretch", "dba", "warp", "curve"}
        See the module docstring; the default is :data:`DEFAULT_METHOD`.
    times : sequence of array_like, optional
        For array members: each member's times (strictly increasing); by default the
        point index ``0, 1, 2, …``.
    weights : array_like of shape (n_members,), optional
        Member weights (``≥ 0``, not all 0); by default all 1.
    stretch_to : {"longest", "shortest", "mean"}
        ``"stretch"`` only: the duration every member is scaled to.
    length : int or {"medoid", "mean", "longest"}, optional
        ``"dba"``, ``"warp"`` and ``"curve"``: the number of points of the barycenter
        or curve (before merging points of equal time); by default ``"medoid"`` for
        ``"dba"`` and ``"warp"``, ``"mean"`` for ``"curve"`` (which has no medoid).
    max_iter, tol : int, float, optional
        ``"dba"``, ``"warp"`` and ``"curve"``: at most ``max_iter`` rounds, stopping
        once the objective improves by at most ``tol`` relative (``"curve"``: improves
        on its lowest so far). By default 30 and ``1e-5``, for ``"curve"`` 8 and
        ``3e-3``.
    sakoe_chiba_radius, dim_weights : int or None, sequence of float or None
        ``"dba"``, ``"warp"`` and ``"curve"``: the DTW Sakoe-Chiba radius and per-dimension weights
        of the alignments (see :func:`robomem.metrics.dtw`).
    anchor_ends : bool
        ``"dba"`` and ``"warp"``: hold the barycenter's first and last points at the
        members' mean first and last points (the ``"warp"`` average starts and ends
        there in any case).
    coverage : float
        In ``(0, 1]``: the fraction of the members ``tube_radius`` covers.
    n_jobs : int, optional
        Threads for the alignments of ``"dba"``, ``"warp"`` and ``"curve"`` (``None``
        for one per core).

    Returns
    -------
    Stereotype

    Raises
    ------
    UsageError
        No members, members of different dimensions, bad weights or times, an unknown
        method or option.

    Examples
    --------
    Two one-dimensional motions sampled at different times (the seed's example):

    >>> a = np.array([[0.0], [2.0]])
    >>> b = np.array([[0.0], [1.0], [4.0]])
    >>> s = stereotype([a, b], "union", times=[[0.0, 2.0], [0.0, 1.0, 3.0]])
    >>> s.times.tolist(), s.positions[:, 0].tolist()
    ([0.0, 1.0, 2.0, 3.0], [0.0, 1.0, 2.25, 3.0])
    """
    if method not in _METHODS:
        raise UsageError(f"method must be one of {', '.join(_METHODS)}, not {method!r}")
    if stretch_to not in _STRETCH:
        raise UsageError(f"stretch_to must be one of {', '.join(_STRETCH)}, not {stretch_to!r}")
    if not (0.0 < coverage <= 1.0):
        raise UsageError(f"coverage must be in (0, 1], not {coverage!r}")
    max_iter = _ROUNDS[method == "curve"][0] if max_iter is None else max_iter
    tol = _ROUNDS[method == "curve"][1] if tol is None else tol
    if isinstance(max_iter, bool) or not isinstance(max_iter, int) or max_iter < 0:
        raise UsageError(f"max_iter must be an integer >= 0, not {max_iter!r}")
    if not (np.isfinite(tol) and tol >= 0):
        raise UsageError(f"tol must be a number >= 0, not {tol!r}")
    m = _members(members, times, weights)
    params: dict[str, Any] = {"method": method}
    if method in ("dba", "warp", "curve"):
        threads = 0 if n_jobs is None else int(n_jobs)
        if threads < 0:
            raise UsageError(f"n_jobs must be >= 1 or None, not {n_jobs!r}")
        if length is None:
            length = "mean" if method == "curve" else "medoid"
        shared: dict[str, Any] = {
            "length": length,
            "max_iter": max_iter,
            "tol": tol,
            "band": sakoe_chiba_radius,
            "dim_weights": dim_weights,
            "coverage": coverage,
            "n_jobs": threads,
        }
        if method == "curve":
            t, pos, quats, std, radius, info = _curve(m, **shared)
        else:
            t, pos, quats, std, radius, info = _dba(
                m, **shared, anchor_ends=anchor_ends, warp=method == "warp"
            )
            info["anchor_ends"] = anchor_ends
        params.update(
            length=length,
            max_iter=max_iter,
            tol=tol,
            sakoe_chiba_radius=sakoe_chiba_radius,
            dim_weights=None if dim_weights is None else list(dim_weights),
            **info,
        )
    else:
        member_times = m.times if method == "union" else _stretched(m.times, stretch_to)
        if method == "stretch":
            params["stretch_to"] = stretch_to
        t, pos, quats, std, radius = _union(m, member_times, coverage)
    params["coverage"] = coverage
    if weights is not None:
        params["weights"] = [float(v) for v in m.weights]
    return Stereotype(
        times=t,
        positions=pos,
        orientations=quats,
        std=std,
        tube_radius=radius,
        coverage=coverage,
        member_ids=m.ids,
        method=method,
        params=params,
        success_rate=m.success_rate,
        frame=m.frame,
        reference=m.reference,
    )


# --- post-processing ------------------------------------------------------------------------


def _parts(motion: Stereotype | Trajectory) -> tuple[FloatArray, FloatArray]:
    if not isinstance(motion, Stereotype | Trajectory):
        raise UsageError(f"expected a Stereotype or a Trajectory, got {type(motion).__name__}")
    return np.asarray(motion.times), np.asarray(motion.positions)


def _with_report(
    motion: Stereotype | Trajectory, report: dict[str, Any], **changes: Any
) -> Stereotype | Trajectory:
    if isinstance(motion, Stereotype):
        return replace(motion, processing=(*motion.processing, report), **changes)
    meta: dict[str, Any] = dict(motion.meta)
    meta["processing"] = [*meta.get("processing", []), report]
    return Trajectory(
        changes.get("times", motion.times),
        changes.get("positions", motion.positions),
        changes.get("orientations", motion.orientations),
        frame=motion.frame,
        reference=motion.reference,
        meta=meta,
    )


@overload
def smooth(motion: Stereotype, lam: float | None = ...) -> Stereotype: ...
@overload
def smooth(motion: Trajectory, lam: float | None = ...) -> Trajectory: ...
def smooth(motion: Stereotype | Trajectory, lam: float | None = None) -> Stereotype | Trajectory:
    """``motion`` with its positions replaced by a smoothing spline of each coordinate.

    Each coordinate ``x(t)`` becomes the cubic smoothing spline ``f`` minimising
    ``Σ_i (x_i − f(t_i))² + lam · ∫ f''(t)² dt`` (:func:`scipy.interpolate.make_smoothing_spline`),
    sampled at the same times: larger ``lam`` is smoother, in units of
    ``seconds³``; ``None`` chooses ``lam`` by generalised cross-validation. Orientations
    and times are kept. The report appended to ``processing`` (or to
    ``meta["processing"]`` of a trajectory) gives ``lam`` and ``max_deviation``, the
    largest distance from an original point to its smoothed one; a stereotype's
    ``tube_radius`` grows by each point's deviation, so that it still covers its members.

    Motions of fewer than 5 points are returned unchanged (a deviation of 0).
    """
    t, p = _parts(motion)
    if lam is not None and not (np.isfinite(lam) and lam >= 0):
        raise UsageError(f"lam must be a number >= 0 or None, not {lam!r}")
    if t.shape[0] < 5:
        report = {"step": "smooth", "lam": lam, "max_deviation": 0.0}
        return _with_report(motion, report)
    smoothed = np.column_stack(
        [make_smoothing_spline(t, p[:, c], lam=lam)(t) for c in range(p.shape[1])]
    )
    deviation = np.linalg.norm(smoothed - p, axis=1)
    report = {
        "step": "smooth",
        "lam": lam,
        "max_deviation": float(deviation.max()),
    }
    changes: dict[str, Any] = {"positions": smoothed}
    if isinstance(motion, Stereotype):
        changes["tube_radius"] = motion.tube_radius + deviation
    return _with_report(motion, report, **changes)


def _segment_distances(p: FloatArray, a: int, b: int) -> FloatArray:
    """Distances of ``p[a+1:b]`` to the segment ``p[a]``–``p[b]``."""
    seg = p[b] - p[a]
    rel = p[a + 1 : b] - p[a]
    denom = float(seg @ seg)
    u = np.zeros(rel.shape[0]) if denom == 0.0 else np.clip(rel @ seg / denom, 0.0, 1.0)
    return np.asarray(np.linalg.norm(rel - u[:, np.newaxis] * seg, axis=1))


def _synchronised_distances(t: FloatArray, p: FloatArray, a: int, b: int) -> FloatArray:
    """Distances of ``p[a+1:b]`` to the chord's point at the same time."""
    u = (t[a + 1 : b] - t[a]) / (t[b] - t[a])
    on_chord = p[a] + u[:, np.newaxis] * (p[b] - p[a])
    return np.asarray(np.linalg.norm(p[a + 1 : b] - on_chord, axis=1))


def _rdp(
    t: FloatArray, p: FloatArray, tolerance: float, keep_timing: bool
) -> npt.NDArray[np.bool_]:
    keep = np.zeros(p.shape[0], dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, p.shape[0] - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        dist = _synchronised_distances(t, p, a, b) if keep_timing else _segment_distances(p, a, b)
        k = int(np.argmax(dist))
        if dist[k] > tolerance:
            split = a + 1 + k
            keep[split] = True
            stack.extend([(a, split), (split, b)])
    return keep


def _deviations(
    t: FloatArray, p: FloatArray, keep: npt.NDArray[np.bool_], keep_timing: bool
) -> FloatArray:
    kept: list[int] = np.flatnonzero(keep).tolist()
    out = np.zeros(p.shape[0])
    for a, b in itertools.pairwise(kept):
        if b - a >= 2:
            out[a + 1 : b] = (
                _synchronised_distances(t, p, a, b) if keep_timing else _segment_distances(p, a, b)
            )
    return out


@overload
def simplify(motion: Stereotype, tolerance: float, *, keep_timing: bool = ...) -> Stereotype: ...
@overload
def simplify(motion: Trajectory, tolerance: float, *, keep_timing: bool = ...) -> Trajectory: ...
def simplify(
    motion: Stereotype | Trajectory, tolerance: float, *, keep_timing: bool = False
) -> Stereotype | Trajectory:
    """``motion`` with the points Ramer-Douglas-Peucker can drop within ``tolerance``.

    The first and last points are kept; between two kept points, the point farthest from
    the segment joining them is kept if it is farther than ``tolerance`` (in the units of
    the positions, metres for trajectories), recursively. With ``keep_timing`` the
    distance of a point is instead to where the segment is *at the point's time*
    (moving at constant speed from one kept point to the next; the synchronised
    Euclidean distance of top-down time-ratio simplification), so that following the
    simplified motion in time stays within ``tolerance`` of the original at every one
    of its times, not just along the path.

    The report appended to ``processing`` (or ``meta["processing"]``) gives the
    tolerance, the points kept out of how many, and ``max_deviation``, the largest
    distance (by the same measure) from a dropped point to the simplified motion.
    """
    t, p = _parts(motion)
    if not (np.isfinite(tolerance) and tolerance >= 0):
        raise UsageError(f"tolerance must be a number >= 0, not {tolerance!r}")
    keep = _rdp(t, p, float(tolerance), keep_timing) if p.shape[0] > 2 else np.ones(len(t), bool)
    deviation = _deviations(t, p, keep, keep_timing)
    report = {
        "step": "simplify",
        "tolerance": float(tolerance),
        "keep_timing": keep_timing,
        "points": int(keep.sum()),
        "of": int(p.shape[0]),
        "max_deviation": float(deviation.max()) if deviation.size else 0.0,
    }
    changes: dict[str, Any] = {"times": t[keep], "positions": p[keep]}
    if motion.orientations is not None:
        changes["orientations"] = motion.orientations[keep]
    if isinstance(motion, Stereotype):
        changes["std"] = motion.std[keep]
        changes["tube_radius"] = motion.tube_radius[keep]
    return _with_report(motion, report, **changes)
