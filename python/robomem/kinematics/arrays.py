"""The float arrays of the kinematics, and the vectors and point arrays given checked."""

from __future__ import annotations

from typing import TypeAlias

import numpy as np
import numpy.typing as npt

from robomem.errors import UsageError

FloatArray: TypeAlias = npt.NDArray[np.float64]


def _vector(value: npt.ArrayLike, size: int, what: str) -> FloatArray:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise UsageError(f"{what} must be {size} numbers: {err}") from None
    if array.shape != (size,):
        raise UsageError(f"{what} must have shape ({size},), got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise UsageError(f"{what} must be finite, got {array.tolist()}")
    return np.ascontiguousarray(array)


def _points(value: npt.ArrayLike, width: int, what: str, count: int | None = None) -> FloatArray:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise UsageError(f"{what} must be numbers: {err}") from None
    if array.ndim == 1 and array.shape[0] == width and count in (None, 1):
        array = array.reshape(1, width)
    if array.ndim != 2 or array.shape[1] != width:
        raise UsageError(f"{what} must have shape (n, {width}), got {array.shape}")
    if count is not None and array.shape[0] != count:
        raise UsageError(f"{what}: {array.shape[0]} rows for {count} points")
    if not np.all(np.isfinite(array)):
        row = int(np.flatnonzero(~np.all(np.isfinite(array), axis=1))[0])
        raise UsageError(f"{what}[{row}] must be finite, got {array[row].tolist()}")
    return np.ascontiguousarray(array)
