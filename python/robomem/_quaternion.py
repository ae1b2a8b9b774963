"""The quaternion product, shared by the simulator, the scene files and the planner.

Quaternions are ``(x, y, z, w)``. The product is written on the four components, so
that it serves one quaternion (four floats) and many at once (four arrays: the columns
of an ``(n, 4)`` array, ``q.T``), with the same arithmetic in both; it imports nothing of
robomem, so any module may use it.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TypeVar

import numpy as np
import numpy.typing as npt

__all__ = ["quat_mul"]

_C = TypeVar("_C", float, npt.NDArray[np.float64])


def quat_mul(a: Iterable[_C], b: Iterable[_C]) -> tuple[_C, _C, _C, _C]:
    """The Hamilton product ``a b`` of quaternions given by their components.

    Parameters
    ----------
    a, b : iterable of 4 floats, or of 4 arrays of one shape
        ``(x, y, z, w)``; arrays multiply element by element (e.g. ``q.T`` of an
        ``(n, 4)`` array ``q``).

    Returns
    -------
    tuple of 4 floats or arrays
        ``(x, y, z, w)`` of the product (``np.column_stack`` turns four columns back
        into an ``(n, 4)`` array).
    """
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )
