"""The report's look, shared by all its figures: sizes, colours, figure helpers.

The PNG sizes (:func:`png_size`), the cluster palette and the colours of noise and of the
episodes not learned from, colour mixing (light to dark along time), and the helpers the
plotly figures (:func:`line3d`) and the matplotlib PNG twins (:func:`mpl_figure`,
:func:`save_png`) of every section use. The bottom of :mod:`robomem.report`: it imports
no other module of it.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from robomem.errors import UsageError

if TYPE_CHECKING:
    from matplotlib.figure import Figure as MplFigure

FloatArray = npt.NDArray[np.float64]

PNG_DPI = 100
"""Pixels per inch of the PNG files: a figure of w × h inches is ``100 w × 100 h`` pixels."""

INCHES: dict[str, tuple[float, float]] = {
    "trajectories": (12.0, 8.0),
    "clustering": (12.0, 5.0),
    "timings": (10.0, 4.5),
    "outcomes": (12.0, 5.0),  # the analysis section (robomem.report.analysis)
    "sightings": (8.0, 7.0),
}
RECALL_PANEL = 4.0  # inches per recall panel, three to a row
RECALL_COLUMNS = 3

# Cluster hues (matplotlib's tab10 without its red and grey, kept for the held-out
# episodes and noise).
PALETTE: tuple[tuple[int, int, int], ...] = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (188, 189, 34),
    (23, 190, 207),
)
GREY = (127, 127, 127)
RED = (214, 39, 40)


def png_size(name: str, n_recall: int = 0) -> tuple[int, int]:
    """The pixel size (width, height) of a figure's PNG file.

    ``name`` is ``"trajectories"``, ``"clustering"``, ``"timings"``, ``"outcomes"``,
    ``"sightings"`` or ``"recall"`` (with ``n_recall`` panels, three to a row).

    Examples
    --------
    >>> png_size("trajectories"), png_size("recall", 4)
    ((1200, 800), (1200, 800))
    """
    if name == "recall":
        if n_recall < 1:
            raise UsageError("a recall figure needs at least one example")
        cols = min(RECALL_COLUMNS, n_recall)
        rows = math.ceil(n_recall / RECALL_COLUMNS)
        return round(cols * RECALL_PANEL * PNG_DPI), round(rows * RECALL_PANEL * PNG_DPI)
    w, h = INCHES[name]
    return round(w * PNG_DPI), round(h * PNG_DPI)


# --- colours -----------------------------------------------------------------------------


def rgb(c: tuple[float, float, float]) -> str:
    return f"rgb({round(c[0])},{round(c[1])},{round(c[2])})"


def _mix(c: tuple[int, int, int], other: tuple[int, int, int], t: float) -> tuple[float, ...]:
    return tuple((1 - t) * a + t * b for a, b in zip(c, other, strict=True))


def _light(c: tuple[int, int, int]) -> tuple[float, float, float]:
    r, g, b = _mix(c, (255, 255, 255), 0.72)
    return (r, g, b)


def shade(c: tuple[int, int, int]) -> tuple[float, float, float]:
    r, g, b = _mix(c, (0, 0, 0), 0.45)
    return (r, g, b)


def colour_scale(c: tuple[int, int, int]) -> list[list[Any]]:
    """A plotly colour scale from a light tint of ``c`` (time 0) to a dark shade (the end)."""
    return [[0.0, rgb(_light(c))], [0.5, rgb(c)], [1.0, rgb(shade(c))]]


def mpl_colour(c: tuple[float, ...]) -> tuple[float, float, float]:
    return (c[0] / 255.0, c[1] / 255.0, c[2] / 255.0)


def colour_ramp(c: tuple[int, int, int], t: FloatArray) -> FloatArray:
    """RGB rows (0..1) from light to dark along ``t`` in [0, 1] (matplotlib colours)."""
    light, mid, dark = (np.array(mpl_colour(x)) for x in (_light(c), c, shade(c)))
    t = t[:, np.newaxis]
    first = light + (mid - light) * np.clip(t * 2, 0, 1)
    second = mid + (dark - mid) * np.clip(t * 2 - 1, 0, 1)
    return np.asarray(np.where(t < 0.5, first, second), dtype=np.float64)


def cluster_hue(index: int) -> tuple[int, int, int]:
    return PALETTE[index % len(PALETTE)]


def time_fraction(times: FloatArray) -> FloatArray:
    t = np.asarray(times, dtype=np.float64)
    span = float(t[-1] - t[0]) if t.size else 0.0
    if span <= 0:
        return np.zeros(t.size)
    return np.asarray((t - t[0]) / span, dtype=np.float64)


# --- figures -----------------------------------------------------------------------------


def line3d(go: Any, points: FloatArray, name: str, line: dict[str, Any], **options: Any) -> Any:
    """A plotly 3-D line through ``points`` (n, 3), with ``options`` for the trace."""
    return go.Scatter3d(
        x=points[:, 0],
        y=points[:, 1],
        z=points[:, 2],
        mode="lines",
        name=name,
        line=line,
        **options,
    )


def mpl_figure(width: float, height: float) -> MplFigure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=PNG_DPI)
    FigureCanvasAgg(fig)
    return fig


def save_png(fig: MplFigure, path: Path) -> Path:
    fig.savefig(path, dpi=PNG_DPI, format="png")
    return path
