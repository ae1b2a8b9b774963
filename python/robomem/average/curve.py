"""The DTW curve (``"curve"``, the default): the polyline whose evenly spaced points are
closest to the members, its rounds in the Rust core, its times from the members' progress;
see :func:`robomem.average.stereotype`."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from robomem import _core
from robomem.average.alignment import _aligned, _aligned_average, _length, _mean_point
from robomem.average.members import _Members
from robomem.average.pointwise import _stretched, _union_points
from robomem.errors import UsageError
from robomem.shapes.preprocess import progress, resample_arc_length

FloatArray = npt.NDArray[np.float64]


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
