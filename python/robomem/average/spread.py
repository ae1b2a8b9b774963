"""The members' spread about an average: per coordinate the weighted standard deviation,
and the radius of the tube that covers a fraction of them."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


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
