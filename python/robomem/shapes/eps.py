"""Choosing eps for DBSCAN without labels: k-distances, their knee, the silhouette.

:func:`suggest_eps`. The *k-distance* of a series is its DTW distance to its
``k = min_samples − 1``-th nearest *other* series (so that a series whose k-distance is
at most ``eps`` has ``min_samples`` neighbours counting itself, i.e. is a core series).
``method="knee"`` is the classic rule: the knee of the sorted k-distance curve, found
Kneedle-style as the point farthest below the chord of the curve normalised to the unit
square. It falls far short on data with many classes (ArticularyWordRecognition, 25
classes: ARI 0.11 against 0.61 at the best eps), because the knee sits where the curve
turns up into the outliers, and that eps merges classes. ``method="silhouette"`` (the
default) instead tries ``n_candidates`` values of eps, the quantiles
``0, 1/(n_candidates − 1), …, 1`` of the k-distances, runs DBSCAN at each, and keeps the
eps whose labelling has the highest mean silhouette over *all* series, noise counting 0
(so it trades cluster separation against coverage). Measured with ``min_samples=5`` on
raw series (``benches/bench_cluster.py``): ArticularyWordRecognition ARI 0.51 (best eps
on a grid 0.61, knee 0.11); LIBRAS ARI 0.21 (best 0.27, knee 0.12); with arc-length
resampling 0.70 (best 0.70) and 0.21 (best 0.28). It needs all pairwise distances, O(n²)
time and memory.
"""

# X (a collection of series) and D (a distance matrix) follow scikit-learn's naming.
# ruff: noqa: N803, N806

from __future__ import annotations

from collections.abc import Callable
from numbers import Integral
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import numpy.typing as npt
from sklearn.metrics import silhouette_samples

from robomem.errors import UsageError
from robomem.shapes.dbscan import _graph_from_matrix, dbscan_graph
from robomem.shapes.distances import _distance_matrix

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["k_distances", "knee_index", "plot_k_distance", "suggest_eps"]

FloatArray = npt.NDArray[np.float64]


def k_distances(
    X: Any,
    min_samples: int = 5,
    *,
    metric: Literal["dtw", "precomputed"] = "dtw",
    sakoe_chiba_radius: int | None = None,
    weights: npt.ArrayLike | str | None = None,
    preprocess: Callable[[list[FloatArray]], Any] | None = None,
    n_jobs: int | None = None,
) -> FloatArray:
    """Each series' DTW distance to its ``(min_samples − 1)``-th nearest other series.

    Parameters
    ----------
    X : series (see :func:`robomem.shapes.preprocess.as_series`), or with
        ``metric="precomputed"`` an array of shape (n_series, n_series) of distances.
    min_samples : int
        As for DBSCAN; ``k = min_samples − 1`` (at least 1).

    Returns
    -------
    ndarray of shape (n_series,)
        In input order (sort it for the k-distance curve).

    Examples
    --------
    >>> D = np.array([[0, 1, 4], [1, 0, 2], [4, 2, 0]], float)
    >>> k_distances(D, 2, metric="precomputed").tolist()
    [1.0, 1.0, 2.0]
    """
    D = _distance_matrix(X, metric, sakoe_chiba_radius, weights, preprocess, n_jobs)
    return _k_distances(D, min_samples)


def _k_distances(D: FloatArray, min_samples: int) -> FloatArray:
    n = D.shape[0]
    k = max(1, int(min_samples) - 1)
    if n < 2:
        return np.zeros(n)
    k = min(k, n - 1)
    others = D.copy()
    np.fill_diagonal(others, np.inf)  # "other" series only, even if a duplicate is at 0
    return np.asarray(np.partition(others, k - 1, axis=1)[:, k - 1], dtype=np.float64)


def knee_index(values: npt.ArrayLike) -> int:
    """Index of the knee of an increasing curve, Kneedle-style.

    The curve ``(i, values[i])`` (``values`` sorted increasingly) is scaled to the unit
    square; the knee is the point farthest below the chord from the first point to the
    last, i.e. the index maximising ``x_i − y_i``.

    Examples
    --------
    >>> knee_index([1.0, 1.1, 1.2, 1.3, 5.0, 9.0])
    3
    """
    y = np.sort(np.asarray(values, dtype=np.float64))
    if y.size < 3 or y[-1] == y[0]:
        return int(y.size // 2)
    x = np.linspace(0.0, 1.0, y.size)
    yn = (y - y[0]) / (y[-1] - y[0])
    return int(np.argmax(x - yn))


def _coverage_silhouette(D: FloatArray, labels: npt.NDArray[np.int64]) -> float:
    clustered = labels >= 0
    if np.unique(labels[clustered]).size < 2:
        return -1.0
    inner = D[np.ix_(clustered, clustered)]
    scores = silhouette_samples(inner, labels[clustered], metric="precomputed")
    return float(np.sum(scores) / labels.size)


def _suggest_from_matrix(D: FloatArray, min_samples: int, method: str, n_candidates: int) -> float:
    kd = _k_distances(D, min_samples)
    if method == "knee":
        return float(np.sort(kd)[knee_index(kd)])
    if method != "silhouette":
        raise UsageError(f"method must be 'silhouette' or 'knee', got {method!r}")
    candidates = np.unique(np.quantile(kd, np.linspace(0.0, 1.0, max(2, n_candidates))))
    best_eps, best_score = float(candidates[-1]), -np.inf
    for eps in candidates:
        labels, _ = dbscan_graph(_graph_from_matrix(D, float(eps)), min_samples)
        score = _coverage_silhouette(D, labels)
        if score > best_score:  # strict: ties keep the smaller eps
            best_eps, best_score = float(eps), score
    return best_eps


def suggest_eps(
    X: Any,
    min_samples: int = 5,
    *,
    method: Literal["silhouette", "knee"] = "silhouette",
    metric: Literal["dtw", "precomputed"] = "dtw",
    n_candidates: int = 50,
    sakoe_chiba_radius: int | None = None,
    weights: npt.ArrayLike | str | None = None,
    preprocess: Callable[[list[FloatArray]], Any] | None = None,
    n_jobs: int | None = None,
) -> float:
    """An eps for :class:`TrajectoryDBSCAN`, chosen without labels.

    See the module docstring for the two methods and how they were measured:
    ``"silhouette"`` (default) tries the ``n_candidates`` quantiles of the k-distances
    and keeps the one with the best silhouette (noise scoring 0); ``"knee"`` is the
    knee of the sorted k-distance curve (``k = min_samples − 1``, neighbours other than
    the series itself).

    Parameters
    ----------
    X : series, or with ``metric="precomputed"`` an (n, n) array of DTW distances.
    min_samples : int
        The ``min_samples`` DBSCAN will use.

    Returns
    -------
    float

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> X = [c + 0.05 * rng.standard_normal((20, 1)) for c in (0.0, 3.0) for _ in range(10)]
    >>> eps = suggest_eps(X, min_samples=5)
    >>> from robomem.shapes.estimators import TrajectoryDBSCAN
    >>> TrajectoryDBSCAN(eps=eps, min_samples=5).fit(X).n_clusters_
    2
    """
    if isinstance(min_samples, bool) or not isinstance(min_samples, Integral) or min_samples < 1:
        raise UsageError(f"min_samples must be a positive integer, got {min_samples!r}")
    D = _distance_matrix(X, metric, sakoe_chiba_radius, weights, preprocess, n_jobs)
    return _suggest_from_matrix(D, int(min_samples), method, n_candidates)


def plot_k_distance(
    X: Any,
    min_samples: int = 5,
    eps: float | None = None,
    ax: Axes | None = None,
    *,
    metric: Literal["dtw", "precomputed"] = "dtw",
    sakoe_chiba_radius: int | None = None,
    weights: npt.ArrayLike | str | None = None,
    preprocess: Callable[[list[FloatArray]], Any] | None = None,
    n_jobs: int | None = None,
) -> Axes:
    """Plot the sorted k-distance curve with the chosen eps and the knee marked.

    ``X`` is series or (``metric="precomputed"``) a distance matrix; ``eps`` defaults to
    :func:`suggest_eps`. Returns the Axes (a new figure's when ``ax`` is None).

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> D = np.abs(np.subtract.outer(np.arange(8.0), np.arange(8.0)))
    >>> ax = plot_k_distance(D, 3, eps=2.0, metric="precomputed")
    >>> ax.get_ylabel()
    'DTW distance to the 2nd nearest other series'
    """
    import matplotlib.pyplot as plt

    D = _distance_matrix(X, metric, sakoe_chiba_radius, weights, preprocess, n_jobs)
    kd = np.sort(_k_distances(D, min_samples))
    if eps is None:
        eps = _suggest_from_matrix(D, min_samples, "silhouette", 50)
    if ax is None:
        _, ax = plt.subplots()
    k = max(1, min_samples - 1)
    ax.plot(np.arange(kd.size), kd, label=f"{k}-distance (sorted)")
    knee = knee_index(kd)
    ax.plot([knee], [kd[knee]], "o", label=f"knee: {kd[knee]:.4g}")
    ax.axhline(eps, color="C3", linestyle="--", label=f"eps = {eps:.4g}")
    suffix = {1: "st", 2: "nd", 3: "rd"}.get(k if k < 20 else k % 10, "th")
    ax.set_xlabel("series, sorted by k-distance")
    ax.set_ylabel(f"DTW distance to the {k}{suffix} nearest other series")
    ax.legend()
    return ax
