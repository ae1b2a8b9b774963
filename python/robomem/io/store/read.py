"""Reading episodes: the ``where`` filters on the columns, the rows of a part back into
trajectories (checked), :func:`iter_episodes` and :func:`read_episodes`.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Collection, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from robomem.errors import FormatError, RecordError, UsageError
from robomem.io.store.folder import _open_store_for_reading, _part_paths
from robomem.io.store.parts import _read_part
from robomem.io.store.schema import WHERE_COLUMNS
from robomem.model import Trajectory

Where = Mapping[str, "str | Collection[str | None] | None"]


def _check_where(where: Where | None) -> list[tuple[str, list[str], bool]]:
    """``where`` as (column, wanted strings, matches null) triples, or UsageError."""
    checked: list[tuple[str, list[str], bool]] = []
    for column, wanted in (where or {}).items():
        if column not in WHERE_COLUMNS:
            raise UsageError(
                f"where can match {', '.join(WHERE_COLUMNS)}; got the column {column!r}"
            )
        if wanted is None or isinstance(wanted, str):
            values: list[Any] = [wanted]
        elif isinstance(wanted, Collection):
            values = list(wanted)
        else:
            raise UsageError(
                f"where[{column!r}] must be a string, None or a collection of them, "
                f"got {type(wanted).__name__}"
            )
        if any(v is not None and not isinstance(v, str) for v in values):
            raise UsageError(f"where[{column!r}] must hold strings or None")
        checked.append((column, [v for v in values if v is not None], None in values))
    return checked


def _where_mask(table: pa.Table, where: list[tuple[str, list[str], bool]]) -> Any:
    mask: Any = None
    for column, strings, with_null in where:
        col = table.column(column)
        hit = pc.fill_null(pc.is_in(col, value_set=pa.array(strings, type=pa.string())), False)
        if with_null:
            hit = pc.or_(hit, pc.is_null(col))
        mask = hit if mask is None else pc.and_(mask, hit)
    return mask


def _check_points(
    column: pa.ListArray, width: int, name: str, part: Path
) -> tuple[np.ndarray[Any, Any], np.ndarray[Any, Any]]:
    """The offsets (n_rows + 1,) and the flat float64 values of a list column."""
    if width == 1:
        child = column.values
        flat_arrow = child
        child_nulls = 0
    else:
        child = column.values
        child_nulls = child.null_count
        flat_arrow = child.values.slice(child.offset * width, len(child) * width)
    if child_nulls or flat_arrow.null_count:
        raise FormatError(f"the column {name!r} holds null values", source=str(part))
    offsets = column.offsets.to_numpy(zero_copy_only=False).astype(np.int64)
    flat = flat_arrow.to_numpy(zero_copy_only=False)
    return offsets, flat


def _trajectories(
    table: pa.Table,
    part: Path,
    filter: Callable[[Trajectory], bool] | None,
) -> Iterator[Trajectory]:
    for name in ("episode_id", "frame", "reference", "times", "positions", "meta_json"):
        if table.column(name).null_count:
            raise FormatError(f"the column {name!r} holds null values", source=str(part))
    times_col = table.column("times").combine_chunks()
    pos_col = table.column("positions").combine_chunks()
    quat_col = table.column("orientations").combine_chunks()
    t_off, t_flat = _check_points(times_col, 1, "times", part)
    p_off, p_flat = _check_points(pos_col, 3, "positions", part)
    q_off, q_flat = _check_points(quat_col, 4, "orientations", part)
    q_null = quat_col.is_null().to_numpy(zero_copy_only=False)
    frames = table.column("frame").to_pylist()
    references = table.column("reference").to_pylist()
    metas = table.column("meta_json").to_pylist()
    rows = table.column("row_index").to_pylist()

    for i in range(table.num_rows):
        location = f"row {rows[i]}"
        try:
            meta = json.loads(metas[i])
        except json.JSONDecodeError as exc:
            raise FormatError(
                f"meta_json is not valid JSON ({exc})", source=str(part), location=location
            ) from exc
        if not isinstance(meta, dict):
            raise FormatError(
                "meta_json must hold a JSON object", source=str(part), location=location
            )
        times = t_flat[t_off[i] : t_off[i + 1]]
        positions = p_flat[3 * p_off[i] : 3 * p_off[i + 1]].reshape(-1, 3)
        quats = None if q_null[i] else q_flat[4 * q_off[i] : 4 * q_off[i + 1]].reshape(-1, 4)
        try:
            traj = Trajectory(
                times=times,
                positions=positions,
                orientations=quats,
                frame=frames[i],
                reference=references[i],
                meta=meta,
            )
        except UsageError as exc:
            raise RecordError(str(exc), source=str(part), location=location) from exc
        if filter is None or filter(traj):
            yield traj


def iter_episodes(
    path: str | os.PathLike[str],
    *,
    where: Where | None = None,
    filter: Callable[[Trajectory], bool] | None = None,
) -> Iterator[Trajectory]:
    """Stream the trajectories of a store, one part file in memory at a time.

    Parameters
    ----------
    path : str or path-like
        The store folder.
    where : mapping, optional
        Column filters applied before any JSON is parsed: each key is one of
        :data:`WHERE_COLUMNS` and each value a string, None (matches a null) or a
        collection of them (matches any). All keys must match, e.g.
        ``{"context": "GRASP", "outcome": ["succeeded", None]}``.
    filter : callable, optional
        Keeps the trajectories for which ``filter(trajectory)`` is true.

    Yields
    ------
    Trajectory
        In write order: part files sorted by name, rows in order.

    Raises
    ------
    SourceNotFoundError
        The folder does not exist.
    StoreError
        The folder is not a robomem episode store.
    FormatError
        A part file is not Parquet, is truncated, or lacks a column (the message
        names the file and the column).
    RecordError
        A row holds a trajectory that is not valid (names the file and the row).
    """
    checked = _check_where(where)
    folder = _open_store_for_reading(path)
    return _iter_parts(_part_paths(folder), checked, filter)


def _iter_parts(
    parts: list[Path],
    where: list[tuple[str, list[str], bool]],
    filter: Callable[[Trajectory], bool] | None,
) -> Iterator[Trajectory]:
    for part in parts:
        table = _read_part(part)
        table = table.append_column(
            "row_index", pa.array(np.arange(table.num_rows, dtype=np.int64))
        )
        if where:
            table = table.filter(_where_mask(table, where))
        yield from _trajectories(table, part, filter)


def read_episodes(
    path: str | os.PathLike[str],
    *,
    where: Where | None = None,
    filter: Callable[[Trajectory], bool] | None = None,
) -> list[Trajectory]:
    """Read the trajectories of a store, in write order.

    Takes the same arguments and raises the same errors as :func:`iter_episodes`.

    Returns
    -------
    list of Trajectory
        Part files sorted by name, rows in order.
    """
    return list(iter_episodes(path, where=where, filter=filter))
