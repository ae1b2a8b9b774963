"""The checks the writers' values share: vectors and quaternions as tuples of finite floats."""

from __future__ import annotations

import math
from collections.abc import Iterable

Vector3 = tuple[float, float, float]
Quaternion = tuple[float, float, float, float]
_UNIT_TOLERANCE = 1e-9


def _floats(values: Iterable[float], n: int, what: str, where: str) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: {what} must be {n} numbers") from None
    if len(out) != n:
        raise ValueError(f"{where}: {what} must have {n} values, got {len(out)}")
    if not all(math.isfinite(v) for v in out):
        raise ValueError(f"{where}: {what} {out!r} is not finite")
    return out
