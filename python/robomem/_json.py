"""Values as plain JSON: what the KB and stereotypes write, checked before it is written."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from robomem.errors import UsageError

__all__ = ["plain_json"]


def plain_json(value: Any, where: str) -> Any:
    """``value`` as plain JSON values, or a UsageError naming ``where``."""
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        if not math.isfinite(value):
            raise UsageError(f"{where} is {value!r}: JSON holds finite numbers only")
        return float(value)
    if isinstance(value, Mapping):
        out: dict[str, Any] = {}
        for key, item in value.items():
            if not isinstance(key, str):
                raise UsageError(f"{where} has the key {key!r}: JSON keys are strings")
            out[key] = plain_json(item, f"{where}[{key!r}]")
        return out
    if isinstance(value, list | tuple):
        return [plain_json(item, f"{where}[{i}]") for i, item in enumerate(value)]
    raise UsageError(
        f"{where} is of type {type(value).__qualname__}, which JSON cannot carry "
        "(use dict, list, str, int, float, bool or None)"
    )
