"""DTW barycenter averaging (``"dba"``, and ``"warp"``'s alignment): from the medoid, the
rounds in the Rust core; see :func:`robomem.average.stereotype`."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from robomem import _core
from robomem.average.alignment import _aligned, _aligned_average, _length, _mean_point
from robomem.average.members import _Members
from robomem.average.pointwise import _warped

FloatArray = npt.NDArray[np.float64]


def _resample_index(points: FloatArray, n: int) -> FloatArray:
    """``points`` resampled linearly over its index to ``n`` points."""
    if points.shape[0] == n:
        return points.copy()
    src = np.linspace(0.0, 1.0, points.shape[0])
    dst = np.linspace(0.0, 1.0, n)
    return np.column_stack([np.interp(dst, src, points[:, c]) for c in range(points.shape[1])])


def _medoid(m: _Members, band: int | None, dim_weights: Sequence[float] | None, n_jobs: int) -> int:
    from robomem.shapes.metrics import cdist_dtw

    costs = cdist_dtw(
        m.positions,
        sakoe_chiba_radius=band,
        weights=dim_weights,
        squared=True,
        n_jobs=n_jobs or None,
    )
    return int(np.argmin(costs @ m.weights))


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
