"""The truth writer: what was simulated, as JSON."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from robomem.io.writers.atomic import _atomic


def write_truth(path: str | os.PathLike[str], data: dict[str, Any]) -> Path:
    """Write what was simulated as JSON: sorted keys, floats exact, atomically.

    Parameters
    ----------
    path : str or path-like
        The file (e.g. ``truth.json``).
    data : dict
        JSON-compatible values; NaN and infinity are refused.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ValueError
        If ``data`` holds NaN or infinity.
    TypeError
        If ``data`` holds values JSON cannot represent.
    """
    target = Path(path)
    text = json.dumps(data, sort_keys=True, indent=1, allow_nan=False, ensure_ascii=False)
    with _atomic(target) as stream:
        stream.write(text.encode("utf-8") + b"\n")
    return target
