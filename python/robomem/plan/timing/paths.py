"""Piecewise-linear joint paths: checked, without repeats, densified, measured."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from robomem.errors import UsageError

FloatArray = npt.NDArray[np.float64]


def _path(path: npt.ArrayLike, n_joints: int | None = None, what: str = "path") -> FloatArray:
    try:
        qs = np.array(path, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise UsageError(f"{what} must be an array of joint values: {err}") from None
    if qs.ndim != 2 or qs.shape[0] < 1 or qs.shape[1] < 1:
        raise UsageError(f"{what} must have shape (n_waypoints, n_joints), got {qs.shape}")
    if n_joints is not None and qs.shape[1] != n_joints:
        raise UsageError(f"{what} has {qs.shape[1]} joint values a waypoint, the limits {n_joints}")
    bad = ~np.all(np.isfinite(qs), axis=1)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise UsageError(f"{what}[{row}] must be finite, got {qs[row].tolist()}")
    return qs


def _resolution(resolution: float) -> float:
    if not (math.isfinite(resolution) and resolution > 0):
        raise UsageError(f"resolution must be a positive number of rad, got {resolution}")
    return float(resolution)


def _distinct(qs: FloatArray) -> FloatArray:
    """The waypoints without repeats (consecutive ones closer than 1e-12)."""
    keep = np.r_[True, np.linalg.norm(np.diff(qs, axis=0), axis=1) > 1e-12]
    return qs[keep]


def _segment(a: FloatArray, b: FloatArray, resolution: float) -> FloatArray:
    """Points from ``a`` (excluded) to ``b`` (included) at most ``resolution`` apart."""
    n = max(1, math.ceil(float(np.linalg.norm(b - a)) / resolution))
    u = np.arange(1, n + 1, dtype=np.float64)[:, None] / n
    out = a + u * (b - a)
    out[-1] = b
    return out


def densify(path: npt.ArrayLike, resolution: float) -> FloatArray:
    """The configurations along a piecewise-linear path at most ``resolution`` apart.

    Every waypoint is kept; between two, the segment is split into equal parts of at most
    ``resolution`` (Euclidean joint-space distance, rad).

    >>> densify([[0.0], [1.0]], 0.3).ravel().tolist()
    [0.0, 0.25, 0.5, 0.75, 1.0]
    """
    qs = _path(path)
    step = _resolution(resolution)
    parts = [qs[:1]] + [_segment(qs[k], qs[k + 1], step) for k in range(len(qs) - 1)]
    return np.concatenate(parts)


def _length(qs: FloatArray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(qs, axis=0), axis=1)))


def _distance_to_path(points: FloatArray, qs: FloatArray) -> FloatArray:
    """Each point's Euclidean distance to the nearest segment of the polyline ``qs``."""
    if len(qs) == 1:
        return np.asarray(np.linalg.norm(points - qs[0], axis=1), dtype=np.float64)
    a, d = qs[:-1], np.diff(qs, axis=0)
    best = np.full(len(points), np.inf)
    for k in range(len(d)):
        t = np.clip((points - a[k]) @ d[k] / float(d[k] @ d[k]), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(points - (a[k] + t[:, None] * d[k]), axis=1))
    return best
