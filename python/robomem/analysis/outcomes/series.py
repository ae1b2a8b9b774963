"""A motion as the analyses measure it: its reach, the series DTW compares, words.

:func:`reach` tells whether an episode moved, :func:`pose_series` makes the series of
``shape="pose"`` or ``"positions"`` (defined in ``docs/outcomes.md``, "Motions and
their outcomes", steps 1 and 3), :func:`describe_motion` says a motion in words.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from robomem.analysis.outcomes.terms import ORIENTATION_SCALE, FloatArray, Shape
from robomem.errors import UsageError
from robomem.model import Trajectory

if TYPE_CHECKING:
    from robomem.model import Stereotype


def reach(trajectory: Trajectory) -> float:
    """The largest distance (m) of a point from the first point: ``max_i |p_i − p_0|``."""
    if len(trajectory) < 2:
        return 0.0
    p = trajectory.positions
    return float(np.max(np.linalg.norm(p - p[0], axis=1)))


def pose_series(
    positions: npt.ArrayLike,
    orientations: npt.ArrayLike | None,
    shape: Shape = "pose",
    orientation_scale: float = ORIENTATION_SCALE,
) -> FloatArray:
    """The series DTW compares for a motion (``shape`` in ``docs/outcomes.md``).

    Parameters
    ----------
    positions : array_like of shape (n, 3)
    orientations : array_like of shape (n, 4) or None
        Unit quaternions ``(x, y, z, w)``; needed for ``shape="pose"``.
    shape : {"pose", "positions"}
    orientation_scale : float
        ``ℓ`` in metres.

    Returns
    -------
    ndarray of shape (n, 12) for "pose", (n, 3) for "positions"
        Positions first, then ``ℓ`` times the rotation matrices row by row.

    Examples
    --------
    >>> pose_series([[1.0, 2.0, 3.0]], [[0.0, 0.0, 0.0, 1.0]], "pose", 0.5).tolist()
    [[1.0, 2.0, 3.0, 0.5, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.5]]
    """
    p = np.asarray(positions, dtype=np.float64)
    if shape == "positions":
        return p
    if orientations is None:
        raise UsageError("shape='pose' needs orientations; use shape='positions'")
    q = np.asarray(orientations, dtype=np.float64)
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    rot = np.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
            2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
            2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
        ],
        axis=1,
    )  # fmt: skip
    return np.hstack([p, orientation_scale * rot])


def _series_of(t: Trajectory | Stereotype, shape: Shape, scale: float) -> FloatArray:
    return pose_series(t.positions, t.orientations, shape, scale)


def describe_motion(positions: FloatArray, duration: float) -> str:
    """A motion in words: ``"path 0.52 m in 3.1 s, net (+0.31, −0.05, −0.20) m"``.

    Parameters
    ----------
    positions : ndarray of shape (n, 3)
    duration : float
        Seconds.
    """
    p = np.asarray(positions, dtype=np.float64)
    path = float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(p) > 1 else 0.0
    net = p[-1] - p[0]
    parts = ", ".join(f"{v:+.2f}" for v in net)
    return f"path {path:.2f} m in {duration:.1f} s, net ({parts}) m"
