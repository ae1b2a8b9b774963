"""Motions as shapes: DTW between them, their preparation, their clustering.

The modules, each importing only those listed before it:

- :mod:`~robomem.shapes.metrics`: exact DTW (:func:`dtw`, :func:`dtw_path`), the DTW
  matrix (:func:`cdist_dtw`) and the ε-graph (:func:`dtw_neighbors`);
- :mod:`~robomem.shapes.preprocess`: the series read (:func:`as_series`), arc-length
  resampling and progress, start-relative shapes, dimension weights (:class:`Preprocess`);
- :mod:`~robomem.shapes.distributed`: the DTW matrix and the ε-graph on a Dask cluster
  (given with its client by :mod:`robomem.distributed`);
- :mod:`~robomem.shapes.distances`: what the clusterers are given (series, dimension
  weights, the full DTW matrix);
- :mod:`~robomem.shapes.dbscan`: DBSCAN on the ε-graph (:func:`dbscan_graph`);
- :mod:`~robomem.shapes.eps`: eps chosen without labels (:func:`suggest_eps`,
  :func:`k_distances`, :func:`knee_index`, :func:`plot_k_distance`);
- :mod:`~robomem.shapes.clustering`: motions clustered as :func:`robomem.learn.learn`
  does (:func:`cluster_motions`, :func:`auto_min_cluster_size`, :class:`MotionClusters`);
- :mod:`~robomem.shapes.estimators`: the scikit-learn estimators
  (:class:`TrajectoryDBSCAN`, :class:`TrajectoryOPTICS`, :class:`TrajectoryHDBSCAN`,
  :class:`TrajectoryKMedoids`).

Their public names are importable from here too, each imported when first asked for
(scikit-learn takes a second to import, which reading DTW distances should not wait for).
"""

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from robomem.shapes.clustering import MotionClusters, auto_min_cluster_size, cluster_motions
    from robomem.shapes.dbscan import dbscan_graph
    from robomem.shapes.eps import k_distances, knee_index, plot_k_distance, suggest_eps
    from robomem.shapes.estimators import (
        TrajectoryDBSCAN,
        TrajectoryHDBSCAN,
        TrajectoryKMedoids,
        TrajectoryOPTICS,
    )
    from robomem.shapes.metrics import PruningStats, cdist_dtw, dtw, dtw_neighbors, dtw_path
    from robomem.shapes.preprocess import (
        Preprocess,
        SeriesInput,
        as_series,
        inverse_variance_weights,
        progress,
        relative_to_start,
        resample_arc_length,
    )

_LAZY = {
    "PruningStats": "robomem.shapes.metrics",
    "cdist_dtw": "robomem.shapes.metrics",
    "dtw": "robomem.shapes.metrics",
    "dtw_neighbors": "robomem.shapes.metrics",
    "dtw_path": "robomem.shapes.metrics",
    "Preprocess": "robomem.shapes.preprocess",
    "SeriesInput": "robomem.shapes.preprocess",
    "as_series": "robomem.shapes.preprocess",
    "inverse_variance_weights": "robomem.shapes.preprocess",
    "progress": "robomem.shapes.preprocess",
    "relative_to_start": "robomem.shapes.preprocess",
    "resample_arc_length": "robomem.shapes.preprocess",
    "dbscan_graph": "robomem.shapes.dbscan",
    "k_distances": "robomem.shapes.eps",
    "knee_index": "robomem.shapes.eps",
    "plot_k_distance": "robomem.shapes.eps",
    "suggest_eps": "robomem.shapes.eps",
    "MotionClusters": "robomem.shapes.clustering",
    "auto_min_cluster_size": "robomem.shapes.clustering",
    "cluster_motions": "robomem.shapes.clustering",
    "TrajectoryDBSCAN": "robomem.shapes.estimators",
    "TrajectoryHDBSCAN": "robomem.shapes.estimators",
    "TrajectoryKMedoids": "robomem.shapes.estimators",
    "TrajectoryOPTICS": "robomem.shapes.estimators",
}

__all__ = [
    "MotionClusters",
    "Preprocess",
    "PruningStats",
    "SeriesInput",
    "TrajectoryDBSCAN",
    "TrajectoryHDBSCAN",
    "TrajectoryKMedoids",
    "TrajectoryOPTICS",
    "as_series",
    "auto_min_cluster_size",
    "cdist_dtw",
    "cluster_motions",
    "dbscan_graph",
    "dtw",
    "dtw_neighbors",
    "dtw_path",
    "inverse_variance_weights",
    "k_distances",
    "knee_index",
    "plot_k_distance",
    "progress",
    "relative_to_start",
    "resample_arc_length",
    "suggest_eps",
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'robomem.shapes' has no attribute {name!r}")
    value = getattr(import_module(module), name)
    globals()[name] = value  # looked up once
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})
