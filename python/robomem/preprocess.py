"""Deprecated: preparing series for shape clustering is :mod:`robomem.shapes.preprocess`.

This module re-exports its public names for one release and warns when imported.
"""

from __future__ import annotations

import warnings

from robomem.shapes.preprocess import (
    Preprocess,
    SeriesInput,
    as_series,
    inverse_variance_weights,
    progress,
    relative_to_start,
    resample_arc_length,
)
from robomem.shapes.preprocess import PreprocessFn as PreprocessFn

__all__ = [
    "Preprocess",
    "SeriesInput",
    "as_series",
    "inverse_variance_weights",
    "progress",
    "relative_to_start",
    "resample_arc_length",
]

warnings.warn(
    "robomem.preprocess is deprecated and will be removed in the next release: "
    "import from robomem.shapes.preprocess instead",
    DeprecationWarning,
    stacklevel=2,
)
