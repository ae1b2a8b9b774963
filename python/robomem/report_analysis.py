"""Deprecated: the report's analysis section is :mod:`robomem.report.analysis`.

This module re-exports its public names for one release and warns when imported.
"""

from __future__ import annotations

import warnings

from robomem.report.analysis import Analysis, KindAreas, build_analysis

__all__ = ["Analysis", "KindAreas", "build_analysis"]

warnings.warn(
    "robomem.report_analysis is deprecated and will be removed in the next release: "
    "import from robomem.report.analysis instead",
    DeprecationWarning,
    stacklevel=2,
)
