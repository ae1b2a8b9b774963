"""Deprecated: DTW metrics are :mod:`robomem.shapes.metrics`.

This module re-exports its public names for one release and warns when imported.
"""

from __future__ import annotations

import warnings

from robomem.shapes.metrics import PRECISIONS as PRECISIONS
from robomem.shapes.metrics import DatasetLike as DatasetLike
from robomem.shapes.metrics import PruningStats, cdist_dtw, dtw, dtw_neighbors, dtw_path
from robomem.shapes.metrics import SeriesLike as SeriesLike

__all__ = ["PruningStats", "cdist_dtw", "dtw", "dtw_neighbors", "dtw_path"]

warnings.warn(
    "robomem.metrics is deprecated and will be removed in the next release: "
    "import from robomem.shapes.metrics instead",
    DeprecationWarning,
    stacklevel=2,
)
