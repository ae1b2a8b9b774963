"""The averages point by point at common times: ``"union"`` and ``"stretch"`` (the members
at the union of their times, stretched first or not) and ``"warp"``'s (the members re-timed
onto the common clock of their DBA alignment); see :func:`robomem.average.stereotype`."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation, Slerp

from robomem.average.members import _Members
from robomem.average.orientation import _consistent_signs, quaternion_mean
from robomem.average.spread import _spread

FloatArray = npt.NDArray[np.float64]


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
