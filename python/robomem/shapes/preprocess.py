"""Preparing trajectories for shape clustering.

Every function takes a collection of series and returns a list of float64 arrays of
shape ``(n_points_i, d)``, one per series, in input order:

- a sequence of arrays of shape ``(n_i, d)`` (variable lengths; a 1-D array is a
  univariate series of shape ``(n_i, 1)``) or of :class:`~robomem.model.Trajectory`
  objects (their ``positions``, shape ``(n_i, 3)``);
- a 3-D array of shape ``(n_series, length, d)``;
- a 2-D array of shape ``(n_samples, n_features)``, read as ``n_samples`` univariate
  series of length ``n_features`` (so tabular data, e.g. scikit-learn's test data, works).

**Arc-length resampling** (:func:`resample_arc_length`) puts ``n_points`` points at equal
distances along each path: with ``s_0 = 0``, ``s_k = Σ_{j<k} |p_{j+1} − p_j|`` and total
length ``L``, point ``i`` is the path interpolated linearly at ``s = i·L/(n_points − 1)``.
This removes speed (how long the robot dwelt where) and keeps the geometry, so DTW then
compares shapes; a path of zero length becomes ``n_points`` copies of its point.

**Relative to start** (:func:`relative_to_start`) subtracts each series' first point, so
series that differ only by where they started compare as equal.

**Dimension weights** (:func:`inverse_variance_weights`) are weights ``w_k`` of the DTW
local cost ``Σ_k w_k (a_k − b_k)²``, passed to the metric (``weights=``), never applied
to the data: ``w_k = 1 / var_k`` over all points of all series, rescaled to mean 1, so
that each dimension counts equally whatever its units.

Which of these help was measured, not assumed (``benches/bench_cluster.py``, ARI against
the class labels). Arc-length resampling to the recorded length helped on
ArticularyWordRecognition for every estimator (DBSCAN at its best eps 0.61 → 0.70,
HDBSCAN 0.71 → 0.77, k-medoids 0.87 → 0.88) and on LIBRAS for the density-based ones
(DBSCAN 0.27 → 0.28, HDBSCAN 0.16 → 0.16) but not k-medoids (0.38 → 0.34). Relative to
start hurt on ArticularyWordRecognition everywhere (HDBSCAN 0.71 → 0.27) and was mixed on
LIBRAS. Inverse-variance weights changed nothing on ArticularyWordRecognition (its
channels already have equal variance) and were mixed on LIBRAS. See :class:`Preprocess`.
"""

# X (a collection of series) and D (a distance matrix) follow scikit-learn's naming.
# ruff: noqa: N803, N806

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, TypeAlias

import numpy as np
import numpy.typing as npt

from robomem.errors import UsageError
from robomem.model import Trajectory

__all__ = [
    "Preprocess",
    "SeriesInput",
    "as_series",
    "inverse_variance_weights",
    "progress",
    "relative_to_start",
    "resample_arc_length",
]

FloatArray = npt.NDArray[np.float64]
SeriesInput: TypeAlias = "Sequence[npt.ArrayLike | Trajectory] | npt.NDArray[Any]"


def as_series(X: SeriesInput, *, min_series: int = 1) -> list[FloatArray]:
    """The series of ``X`` as a list of float64 arrays of shape ``(n_points_i, d)``.

    Parameters
    ----------
    X : sequence of array_like of shape (n_points_i, d) or Trajectory, or ndarray
        See the module docstring: a 3-D array is ``(n_series, length, d)``; a 2-D array
        is ``n_samples`` univariate series of length ``n_features``.
    min_series : int
        Fewer series than this is a :class:`~robomem.errors.UsageError`.

    Raises
    ------
    UsageError
        No series, an empty series, NaN or infinity, or series of different ``d``.

    Examples
    --------
    >>> [s.shape for s in as_series([[1.0, 2.0, 3.0], np.zeros((2, 3))[:, :1]])]
    [(3, 1), (2, 1)]
    >>> as_series(np.zeros((4, 5)))[0].shape
    (5, 1)
    """
    if isinstance(X, np.ndarray) and np.iscomplexobj(X):
        raise UsageError("Complex data not supported: series must be real numbers")
    if isinstance(X, np.ndarray) and X.dtype != object:
        if X.ndim == 2 and X.shape[1] == 0:
            raise UsageError(
                f"series of length 0: found 0 feature(s) (shape={X.shape}) while a minimum of 1 "
                "is required."
            )
        if X.ndim == 2:
            X = X[:, :, np.newaxis]
        elif X.ndim != 3:
            raise UsageError(
                "an array of series must have shape (n_series, length, d) or "
                f"(n_samples, n_features), got shape {X.shape}"
            )
    out: list[FloatArray] = []
    for i, item in enumerate(X):
        raw = item.positions if isinstance(item, Trajectory) else item
        try:
            if np.iscomplexobj(np.asarray(raw)):
                raise UsageError(f"series {i}: Complex data not supported")
            series = np.asarray(raw, dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise UsageError(f"series {i} is not an array of numbers: {err}") from None
        if series.ndim == 1:
            series = series[:, np.newaxis]
        if series.ndim != 2:
            raise UsageError(f"series {i} must have shape (n_points, d), got {series.shape}")
        if series.shape[0] == 0 or series.shape[1] == 0:
            raise UsageError(f"series {i} is empty (shape {series.shape})")
        if not np.all(np.isfinite(series)):
            raise UsageError(f"series {i} contains NaN or infinity")
        if out and series.shape[1] != out[0].shape[1]:
            raise UsageError(
                f"series {i} has {series.shape[1]} dimensions, series 0 has {out[0].shape[1]}"
            )
        out.append(series)
    if len(out) < min_series:
        raise UsageError(
            f"expected at least {min_series} series, got {len(out)} (n_samples={len(out)})"
        )
    return out


def resample_arc_length(X: SeriesInput, n_points: int) -> list[FloatArray]:
    """Resample each series to ``n_points`` points equally spaced along its path.

    Parameters
    ----------
    X : sequence of array_like of shape (n_points_i, d) or Trajectory, or ndarray
        The series (see :func:`as_series`).
    n_points : int
        Points per output series, at least 2.

    Returns
    -------
    list of ndarray of shape (n_points, d)
        The first and last points are kept; a zero-length path repeats its first point.

    Examples
    --------
    >>> path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 3.0]])
    >>> resample_arc_length([path], 5)[0]
    array([[0., 0.],
           [1., 0.],
           [1., 1.],
           [1., 2.],
           [1., 3.]])
    """
    if isinstance(n_points, bool) or not isinstance(n_points, int | np.integer) or n_points < 2:
        raise UsageError(f"n_points must be an integer of at least 2, got {n_points!r}")
    out: list[FloatArray] = []
    for series in as_series(X):
        steps = np.linalg.norm(np.diff(series, axis=0), axis=1)
        # Repeated points add no length and would make the arc-length abscissa flat.
        keep = np.concatenate([[True], steps > 0])
        points, steps = series[keep], steps[steps > 0]
        total = float(steps.sum())
        if points.shape[0] < 2 or total == 0.0:
            out.append(np.repeat(series[:1], n_points, axis=0))
            continue
        s = np.concatenate([[0.0], np.cumsum(steps)])
        targets = np.linspace(0.0, s[-1], n_points)
        resampled = np.column_stack(
            [np.interp(targets, s, points[:, k]) for k in range(points.shape[1])]
        )
        out.append(resampled)
    return out


def progress(positions: npt.ArrayLike) -> FloatArray:
    """The fraction of the path's length covered at each point, from 0 to 1.

    ``p_i = L_i / L`` with ``L_i`` the length of the path up to point ``i``; a path of
    zero length gives the index fraction ``i / (n − 1)``, a single point ``[0]``.

    Examples
    --------
    >>> progress([[0, 0, 0], [1, 0, 0], [1, 3, 0]]).tolist()
    [0.0, 0.25, 1.0]
    >>> progress([[2, 2, 2], [2, 2, 2], [2, 2, 2]]).tolist()
    [0.0, 0.5, 1.0]
    """
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 2 or p.shape[0] == 0:
        raise UsageError(f"positions must have shape (n_points, d), got {p.shape}")
    n = p.shape[0]
    if n == 1:
        return np.zeros(1)
    cumulative = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    total = float(cumulative[-1])
    if total > 0.0:
        out = cumulative / total
        out[-1] = 1.0
        return np.asarray(out, dtype=np.float64)
    return np.linspace(0.0, 1.0, n)


def relative_to_start(X: SeriesInput) -> list[FloatArray]:
    """Each series minus its first point: shape only, not where it started.

    Examples
    --------
    >>> relative_to_start([np.array([[1.0, 2.0], [2.0, 4.0]])])[0]
    array([[0., 0.],
           [1., 2.]])
    """
    return [series - series[0] for series in as_series(X)]


def inverse_variance_weights(X: SeriesInput) -> FloatArray:
    """DTW dimension weights ``1 / var_k`` over all points, rescaled to mean 1.

    A dimension that never varies gets weight 0 (it cannot tell series apart), unless
    none varies, in which case every weight is 1.

    Returns
    -------
    ndarray of shape (d,)

    Examples
    --------
    >>> X = [np.array([[0.0, 0.0], [1.0, 10.0]]), np.array([[1.0, 10.0], [0.0, 0.0]])]
    >>> inverse_variance_weights(X)
    array([1.98019802, 0.01980198])
    """
    series = as_series(X)
    pooled = np.concatenate(series, axis=0)
    var = pooled.var(axis=0)
    if not np.any(var > 0):
        return np.ones(pooled.shape[1])
    weights = np.where(var > 0, 1.0 / np.where(var > 0, var, 1.0), 0.0)
    return np.asarray(weights / weights.mean(), dtype=np.float64)


@dataclass(frozen=True)
class Preprocess:
    """A preprocessing step for the estimators' ``preprocess=`` parameter.

    Calling it applies, in order, arc-length resampling (if ``n_points`` is set) and
    the start offset (if ``relative``).

    Parameters
    ----------
    n_points : int or None
        Resample each series to this many points along its path
        (:func:`resample_arc_length`); None keeps the samples as recorded.
    relative : bool
        Subtract each series' first point (:func:`relative_to_start`).

    Notes
    -----
    Both default to off. ``relative`` stays off because it hurt on both measured
    datasets (module docstring); use it only when trajectories of one kind really start
    at different places. ``n_points`` helped the density-based estimators on both
    datasets and is the recommended setting (e.g. the typical recorded length), but it
    has no data-independent default value, so it is opt-in.

    Examples
    --------
    >>> step = Preprocess(n_points=3, relative=True)
    >>> step([np.array([[1.0, 1.0], [3.0, 1.0]])])[0]
    array([[0., 0.],
           [1., 0.],
           [2., 0.]])
    """

    n_points: int | None = None
    relative: bool = False

    def __call__(self, X: SeriesInput) -> list[FloatArray]:
        series = as_series(X)
        if self.n_points is not None:
            series = resample_arc_length(series, self.n_points)
        if self.relative:
            series = relative_to_start(series)
        return series


PreprocessFn: TypeAlias = Callable[[list[FloatArray]], Sequence[npt.ArrayLike]]
