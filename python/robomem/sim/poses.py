"""Poses in ``map`` and the arithmetic on them: quaternions ``(x, y, z, w)``, unit norm.

:class:`Pose` is the simulator's rigid pose (metres, ROS-order quaternions; see
:mod:`robomem.sim.world` for the conventions); the private helpers compose, invert and
normalise poses and quaternions for the scenes and the world.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from robomem._quaternion import quat_mul

__all__ = ["Pose"]

FloatArray = npt.NDArray[np.float64]


# --------------------------------------------------------------------------- values


@dataclass(frozen=True)
class Pose:
    """A rigid pose in ``map``.

    Parameters
    ----------
    position : tuple of 3 float
        Metres.
    orientation : tuple of 4 float
        Unit quaternion ``(x, y, z, w)``.
    """

    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

    def to_dict(self) -> dict[str, list[float]]:
        """Return a JSON-friendly dict ``{"position": [...], "orientation": [...]}``."""
        return {"position": list(self.position), "orientation": list(self.orientation)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Pose:
        """Inverse of :meth:`to_dict`."""
        p = [float(v) for v in d["position"]]
        o = [float(v) for v in d["orientation"]]
        return cls((p[0], p[1], p[2]), (o[0], o[1], o[2], o[3]))

    @classmethod
    def of(cls, position: npt.ArrayLike, orientation: npt.ArrayLike = (0.0, 0.0, 0.0, 1.0)) -> Pose:
        """Build a pose from array-likes of shape (3,) and (4,) (``x, y, z, w``)."""
        p = np.asarray(position, dtype=np.float64).reshape(3)
        o = np.asarray(orientation, dtype=np.float64).reshape(4)
        return _pose(p.tolist(), o.tolist())

    def matrix(self) -> FloatArray:
        """Return the homogeneous transform, ndarray of shape (4, 4)."""
        m = np.eye(4)
        m[:3, :3] = _matrix_from_quat(self.orientation)
        m[:3, 3] = self.position
        return m


# --------------------------------------------------------------------------- maths


def _quat_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def _matrix_from_quat(q: Sequence[float]) -> FloatArray:
    x, y, z, w = (float(v) for v in q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _quat_conj(q: Sequence[float]) -> tuple[float, float, float, float]:
    return (-q[0], -q[1], -q[2], q[3])


def _rotate(q: Sequence[float], v: Sequence[float]) -> tuple[float, float, float]:
    r = quat_mul(quat_mul(q, (v[0], v[1], v[2], 0.0)), _quat_conj(q))
    return (r[0], r[1], r[2])


def _compose(a: Pose, b: Pose) -> Pose:
    """Return ``a * b`` (b expressed in a's frame, mapped to a's parent)."""
    r = _rotate(a.orientation, b.position)
    p = (a.position[0] + r[0], a.position[1] + r[1], a.position[2] + r[2])
    return Pose(p, _normalized(quat_mul(a.orientation, b.orientation)))


def _inverse(a: Pose) -> Pose:
    qi = _quat_conj(a.orientation)
    r = _rotate(qi, a.position)
    return Pose((-r[0], -r[1], -r[2]), qi)


def _normalized(q: Sequence[float]) -> tuple[float, float, float, float]:
    n = math.sqrt(sum(v * v for v in q))
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def _angle_between(a: Sequence[float], b: Sequence[float]) -> float:
    """Rotation angle (rad) between two unit quaternions."""
    d = abs(sum(x * y for x, y in zip(a, b, strict=True)))
    return 2.0 * math.acos(min(1.0, d))


def _pose(position: Sequence[float], orientation: Sequence[float]) -> Pose:
    p = [float(v) for v in position]
    o = [float(v) for v in orientation]
    return Pose((p[0], p[1], p[2]), (o[0], o[1], o[2], o[3]))
