"""Deprecated: clustering by shape is :mod:`robomem.shapes` (the estimators in
:mod:`robomem.shapes.estimators`, eps in :mod:`robomem.shapes.eps`, DBSCAN on the ε-graph
in :mod:`robomem.shapes.dbscan`, :func:`cluster_motions` in
:mod:`robomem.shapes.clustering`).

This module re-exports its public names for one release and warns when imported.
"""

from __future__ import annotations

import warnings

from robomem.shapes.clustering import MotionClusters as MotionClusters
from robomem.shapes.clustering import auto_min_cluster_size, cluster_motions
from robomem.shapes.dbscan import dbscan_graph
from robomem.shapes.eps import k_distances, knee_index, plot_k_distance, suggest_eps
from robomem.shapes.estimators import (
    TrajectoryDBSCAN,
    TrajectoryHDBSCAN,
    TrajectoryKMedoids,
    TrajectoryOPTICS,
)

__all__ = [
    "TrajectoryDBSCAN",
    "TrajectoryHDBSCAN",
    "TrajectoryKMedoids",
    "TrajectoryOPTICS",
    "auto_min_cluster_size",
    "cluster_motions",
    "dbscan_graph",
    "k_distances",
    "knee_index",
    "plot_k_distance",
    "suggest_eps",
]

warnings.warn(
    "robomem.cluster is deprecated and will be removed in the next release: "
    "import from robomem.shapes instead",
    DeprecationWarning,
    stacklevel=2,
)
