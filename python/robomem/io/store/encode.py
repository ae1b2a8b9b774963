"""Trajectories into Arrow: meta checked as plain JSON, the promoted values, an
episode's identity, the record batches of a part and their row groups.
"""

from __future__ import annotations

import json
import math
import uuid
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa

from robomem.errors import UsageError
from robomem.io.store.schema import _FLOAT_PROMOTED, _STRING_PROMOTED, SCHEMA
from robomem.model import Trajectory, outcome_label

FloatArray = npt.NDArray[np.float64]

# A row group holds at most this many points, so that list offsets (int32) never
# overflow and a reader never needs one huge buffer.
_MAX_POINTS_PER_ROW_GROUP = 4_000_000
_MAX_ROWS_PER_ROW_GROUP = 50_000


# ---------------------------------------------------------------------------- meta


def _plain_json(value: Any, where: str) -> Any:
    """``value`` as plain JSON types (dict, list, str, int, float, bool, None).

    Raises UsageError naming ``where`` (e.g. ``meta['objects'][2]``) for anything
    that JSON cannot carry exactly.
    """
    if value is None or isinstance(value, bool):
        return value
    if isinstance(value, str):
        return str(value)
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise UsageError(f"{where} is {value!r}; meta values must be finite numbers")
        return float(value)
    if isinstance(value, Mapping):
        out: dict[str, Any] = {}
        for key, item in value.items():
            if not isinstance(key, str):
                raise UsageError(
                    f"{where} has the key {key!r} of type {type(key).__name__}; "
                    "meta keys must be strings"
                )
            out[str(key)] = _plain_json(item, f"{where}[{key!r}]")
        return out
    if isinstance(value, list | tuple):
        return [_plain_json(item, f"{where}[{i}]") for i, item in enumerate(value)]
    raise UsageError(
        f"{where} is of type {type(value).__module__}.{type(value).__qualname__}, "
        "which is not JSON-compatible (use dict, list, str, int, float, bool or None)"
    )


def _meta_to_json(meta: Mapping[str, Any], index: int) -> tuple[str, dict[str, Any]]:
    plain = _plain_json(meta, f"trajectory {index}: meta")
    text = json.dumps(plain, sort_keys=True, allow_nan=False, ensure_ascii=False)
    return text, plain


def _promoted_string(name: str, meta: Mapping[str, Any]) -> str | None:
    value = meta.get(name)
    if name == "outcome" and value is not None:
        label = outcome_label(meta)
        return None if label == "unknown" and value != "unknown" else label
    if isinstance(value, str):
        return value
    return None


# An episode's identity: task id, frame, reference, and its sources as absolute paths.
_Key = tuple[str, str, str, tuple[str, ...]]


def _episode_key(frame: str, reference: str, meta: Mapping[str, Any]) -> _Key | None:
    """The identity of an episode (module docstring), or None without a string task id."""
    task_id = meta.get("task_id")
    if not isinstance(task_id, str):
        return None
    sources = meta.get("sources")
    names: tuple[str, ...] = ()
    if isinstance(sources, list | tuple):
        names = tuple(sorted({str(Path(v).absolute()) for v in sources if isinstance(v, str)}))
    return (task_id, frame, reference, names)


def _promoted_float(name: str, meta: Mapping[str, Any]) -> float | None:
    value = meta.get(name)
    if isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    return None


# ------------------------------------------------------------------- arrow <-> numpy


def _offsets_and_flat(blocks: Sequence[FloatArray]) -> tuple[pa.Array, pa.Array]:
    counts = np.array([block.shape[0] for block in blocks], dtype=np.int64)
    offsets = np.zeros(len(blocks) + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    flat = (
        np.concatenate([block.reshape(-1) for block in blocks])
        if blocks
        else np.zeros(0, dtype=np.float64)
    )
    return pa.array(offsets.astype(np.int32), type=pa.int32()), pa.array(flat, type=pa.float64())


def _list_array(blocks: Sequence[FloatArray]) -> pa.Array:
    """list<float64> from 1-d arrays."""
    offsets, flat = _offsets_and_flat(blocks)
    return pa.ListArray.from_arrays(offsets, flat)


def _points_array(blocks: Sequence[FloatArray], width: int) -> pa.Array:
    """list<fixed_size_list<float64, width>> from arrays of shape (n_i, width)."""
    offsets, flat = _offsets_and_flat(blocks)
    child = pa.FixedSizeListArray.from_arrays(flat, width)
    return pa.ListArray.from_arrays(offsets, child)


def _batch(trajectories: Sequence[Trajectory], first_index: int) -> pa.RecordBatch:
    columns: dict[str, list[Any]] = {
        name: [] for name in ("episode_id", "frame", "reference", "meta_json")
    }
    for name in (*_STRING_PROMOTED, *_FLOAT_PROMOTED):
        columns[name] = []
    for offset, traj in enumerate(trajectories):
        text, plain = _meta_to_json(traj.meta, first_index + offset)
        task_id = plain.get("task_id")
        columns["episode_id"].append(task_id if isinstance(task_id, str) else uuid.uuid4().hex)
        columns["frame"].append(traj.frame)
        columns["reference"].append(traj.reference)
        columns["meta_json"].append(text)
        for name in _STRING_PROMOTED:
            columns[name].append(_promoted_string(name, plain))
        for name in _FLOAT_PROMOTED:
            columns[name].append(_promoted_float(name, plain))

    times = _list_array([traj.times for traj in trajectories])
    positions = _points_array([traj.positions for traj in trajectories], 3)
    quats = [
        traj.orientations if traj.orientations is not None else np.zeros((0, 4))
        for traj in trajectories
    ]
    quat_list = _points_array(quats, 4)
    mask = pa.array([traj.orientations is None for traj in trajectories], type=pa.bool_())
    orientations = pa.ListArray.from_arrays(quat_list.offsets, quat_list.values, mask=mask)

    arrays: dict[str, pa.Array] = {
        "times": times,
        "positions": positions,
        "orientations": orientations,
    }
    for name, values in columns.items():
        arrays[name] = pa.array(values, type=SCHEMA.field(name).type)
    return pa.RecordBatch.from_arrays(
        [arrays[field.name].cast(field.type) for field in SCHEMA], schema=SCHEMA
    )


def _row_groups(trajectories: Sequence[Trajectory]) -> Iterator[tuple[int, Sequence[Trajectory]]]:
    start = 0
    while start < len(trajectories):
        stop, points = start, 0
        while stop < len(trajectories) and stop - start < _MAX_ROWS_PER_ROW_GROUP:
            n = len(trajectories[stop])
            if stop > start and points + n > _MAX_POINTS_PER_ROW_GROUP:
                break
            points += n
            stop += 1
        yield start, trajectories[start:stop]
        start = stop
