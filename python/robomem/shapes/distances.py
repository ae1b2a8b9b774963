"""What the clusterers are given: the series with their dimension weights, and the full
DTW matrix of them.

:func:`_prepare` reads the series (:func:`robomem.shapes.preprocess.as_series`),
preprocesses them if asked, and resolves the dimension weights (``None``,
``"inverse_variance"`` or one weight a dimension); :func:`_distance_matrix` is the
matrix of their DTW distances (:func:`robomem.shapes.metrics.cdist_dtw`), or a
precomputed one, checked.
"""

# X (a collection of series) and D (a distance matrix) follow scikit-learn's naming.
# ruff: noqa: N803, N806

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from robomem.errors import UsageError
from robomem.shapes.metrics import cdist_dtw
from robomem.shapes.preprocess import SeriesInput, as_series, inverse_variance_weights

FloatArray = npt.NDArray[np.float64]


def _prepare(
    X: SeriesInput,
    preprocess: Callable[[list[FloatArray]], Any] | None,
    weights: npt.ArrayLike | str | None,
    *,
    min_series: int = 1,
) -> tuple[list[FloatArray], FloatArray | None]:
    """The (preprocessed) series and the resolved dimension weights."""
    if sp.issparse(X):
        raise TypeError(
            "a sparse matrix is not a collection of series: pass arrays of shape (n, d)"
        )
    series = as_series(X, min_series=min_series)
    if preprocess is not None:
        series = as_series(preprocess(series), min_series=min_series)
    d = series[0].shape[1]
    if weights is None:
        return series, None
    if isinstance(weights, str):
        return series, inverse_variance_weights(series)
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (d,) or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise UsageError(
            f"weights must be {d} finite non-negative numbers (one per dimension), "
            f"got shape {w.shape}"
        )
    return series, w


def _distance_matrix(
    X: Any,
    metric: str,
    sakoe_chiba_radius: int | None,
    weights: npt.ArrayLike | str | None,
    preprocess: Callable[[list[FloatArray]], Any] | None,
    n_jobs: int | None,
) -> FloatArray:
    if metric == "precomputed":
        D = np.asarray(X, dtype=np.float64)
        if D.ndim != 2 or D.shape[0] != D.shape[1] or not np.all(np.isfinite(D)):
            raise UsageError("precomputed distances must be a finite (n, n) array")
        return D
    if metric != "dtw":
        raise UsageError(f"metric must be 'dtw' or 'precomputed', got {metric!r}")
    series, w = _prepare(X, preprocess, weights)
    return np.asarray(
        cdist_dtw(series, sakoe_chiba_radius=sakoe_chiba_radius, weights=w, n_jobs=n_jobs),
        dtype=np.float64,
    )
