"""Writing episodes: :func:`write_episodes` (one new part a call, episodes stored once,
the modes), what it did (:class:`Written`), a part rewritten without some rows.
"""

from __future__ import annotations

import os
from collections.abc import Collection, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import pyarrow as pa
import pyarrow.parquet as pq

from robomem.errors import StoreError, UsageError
from robomem.io.store.encode import _batch, _episode_key, _Key, _meta_to_json, _row_groups
from robomem.io.store.folder import _atomic_write, _fsync_dir, _part_name, _part_paths
from robomem.io.store.lock import writing
from robomem.io.store.parts import _stored_keys
from robomem.io.store.schema import _STRING_COLUMNS, MAX_GROUP_ROWS, SCHEMA
from robomem.model import Trajectory

WriteMode = Literal["append", "replace", "overwrite", "error"]
_MODES = ("append", "replace", "overwrite", "error")


class Written(list[Path]):
    """What :func:`write_episodes` did: the part files it added (a list of Path), and
    the episodes it stored, skipped and replaced.

    Attributes
    ----------
    stored : int
        Trajectories written.
    points : int
        Their points.
    skipped : dict of str to (int, str)
        Reason → (count, first task id) of the trajectories not written: ``"already in
        the store"`` (mode ``"append"``), ``"given more than once"`` (a repeat within
        the call: the first is written).
    replaced : int
        Stored trajectories removed because a new copy replaced them (mode
        ``"replace"``).
    """

    def __init__(
        self,
        parts: Iterable[Path] = (),
        *,
        stored: int = 0,
        points: int = 0,
        skipped: Mapping[str, tuple[int, str]] | None = None,
        replaced: int = 0,
    ) -> None:
        super().__init__(parts)
        self.stored = stored
        self.points = points
        self.skipped: dict[str, tuple[int, str]] = dict(skipped or {})
        self.replaced = replaced


def _write_part(handle: Any, batches: Iterable[pa.RecordBatch | pa.Table]) -> None:
    with pq.ParquetWriter(
        handle, SCHEMA, compression="zstd", use_dictionary=_STRING_COLUMNS
    ) as writer:
        for batch in batches:
            if isinstance(batch, pa.Table):
                writer.write_table(batch, row_group_size=MAX_GROUP_ROWS)
            else:
                writer.write_batch(batch, row_group_size=MAX_GROUP_ROWS)


def _drop_rows(folder: Path, part: Path, drop: Collection[int]) -> None:
    """Rewrite ``part`` without the rows ``drop`` (atomically, under the same name);
    remove it when no row is left."""
    parquet = pq.ParquetFile(part)  # its keys were read, and its row counts checked, first
    if parquet.metadata.num_rows <= len(drop):
        part.unlink()
        return
    groups: list[pa.Table] = []
    first = 0
    for index in range(parquet.num_row_groups):
        table = parquet.read_row_group(index, columns=SCHEMA.names)
        keep = [i for i in range(table.num_rows) if first + i not in drop]
        first += table.num_rows
        if keep:
            groups.append(table.take(pa.array(keep, type=pa.int64())).cast(SCHEMA))
    _atomic_write(folder, part.name, lambda handle: _write_part(handle, groups))


def _checked_keys(items: Sequence[Any]) -> list[_Key | None]:
    """Each item's identity; UsageError for an item that is not a Trajectory or meta that
    JSON cannot carry, before anything is written."""
    keys: list[_Key | None] = []
    for index, item in enumerate(items):
        if not isinstance(item, Trajectory):
            raise UsageError(
                f"trajectory {index} is a {type(item).__name__}, expected robomem.Trajectory"
            )
        _, plain = _meta_to_json(item.meta, index)  # bad meta anywhere: nothing written
        keys.append(_episode_key(item.frame, item.reference, plain))
    return keys


def _first_of_each(keys: Sequence[_Key | None]) -> tuple[list[int], dict[str, list[Any]]]:
    """The indices to write (the first of each identity, and every one without), and
    the repeats counted as ``reason → [count, first task id]``."""
    skipped: dict[str, list[Any]] = {}
    given: set[_Key] = set()
    chosen: list[int] = []
    for index, key in enumerate(keys):
        if key is not None and key in given:
            entry = skipped.setdefault("given more than once", [0, key[0]])
            entry[0] += 1
            continue
        if key is not None:
            given.add(key)
        chosen.append(index)
    return chosen, skipped


def write_episodes(
    path: str | os.PathLike[str],
    trajectories: Iterable[Trajectory],
    *,
    mode: WriteMode = "append",
    timeout: float | None = None,
) -> Written:
    """Write trajectories into an episode store as one new part file.

    An episode the store already holds, or one given twice, is not written again (its
    identity, and ``mode="replace"``, in the module docstring).

    Parameters
    ----------
    path : str or path-like
        The store folder. It is created when missing; an existing folder must be a
        robomem store or empty.
    trajectories : iterable of Trajectory
        What to write, in order. Their ``meta`` must be JSON-compatible (see the
        module docstring).
    mode : {"append", "replace", "overwrite", "error"}
        ``"append"`` adds a part with the episodes the store does not hold yet (the
        others are skipped and counted); ``"replace"`` adds a part with all of them
        and then removes the stored copies of the episodes it holds; ``"error"``
        raises StoreError when the store already holds a part; ``"overwrite"`` adds the
        new part and, only once it is in place, removes the parts that were there
        before.
    timeout : float, optional
        Seconds to wait for another writer of the store to finish (module docstring);
        None: :data:`LOCK_TIMEOUT`.

    Returns
    -------
    Written
        The part file written: one path, or none when nothing is left to write (an
        empty overwrite still removes the old parts); with the counts of what was
        stored, skipped (by reason) and replaced.

    Raises
    ------
    UsageError
        A bad ``mode``, an item that is not a Trajectory, or meta that JSON cannot
        carry exactly. Nothing is written.
    StoreBusyError
        Another writer held the store for longer than ``timeout``. Nothing is written.
    StoreError
        The folder is not a store, ``mode="error"`` and the store has episodes, or
        the part file cannot be written (the store is left as it was).
    FormatError
        A part file of the store cannot be read to compare episodes with.

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> from robomem.model import Trajectory
    >>> from robomem.io.store import read_episodes
    >>> folder = tempfile.mkdtemp()
    >>> traj = Trajectory(
    ...     np.array([0.0, 1.0]), np.zeros((2, 3)), meta={"task_id": "a", "context": "GRASP"}
    ... )
    >>> parts = write_episodes(folder, [traj])
    >>> [t.meta["context"] for t in read_episodes(folder)]
    ['GRASP']
    >>> again = write_episodes(folder, [traj])
    >>> again, again.skipped, len(read_episodes(folder))
    ([], {'already in the store': (1, 'a')}, 1)
    """
    if mode not in _MODES:
        raise UsageError(f"mode must be one of {', '.join(map(repr, _MODES))}, got {mode!r}")
    items = list(trajectories)
    keys = _checked_keys(items)
    chosen, skipped = _first_of_each(keys)
    given = {key for key in keys if key is not None}

    def skip(reason: str, key: _Key) -> None:
        entry = skipped.setdefault(reason, [0, key[0]])
        entry[0] += 1

    folder = Path(path)
    replaced = 0
    with writing(folder, timeout=timeout):
        try:
            before = _part_paths(folder)
            if mode == "error" and before:
                raise StoreError(
                    f"{folder} already holds {len(before)} part file(s) and mode='error'"
                )
            # Rows of the old parts that hold an episode being written: part -> row numbers.
            old_rows: dict[Path, set[int]] = {}
            if mode in ("append", "replace") and given:
                for part in before:
                    for row, key in enumerate(_stored_keys(part)):
                        if key is not None and key in given:
                            old_rows.setdefault(part, set()).add(row)
                            if mode == "append":
                                given.discard(key)
                                skip("already in the store", key)
                if mode == "append":
                    chosen = [i for i in chosen if keys[i] is None or keys[i] in given]
                    old_rows = {}
            kept = [items[i] for i in chosen]
            # Build every row group before touching the disk: bad meta leaves no trace.
            batches = [_batch(group, first) for first, group in _row_groups(kept)]
            written: list[Path] = []
            if batches:
                written.append(
                    _atomic_write(
                        folder, _part_name(before), lambda handle: _write_part(handle, batches)
                    )
                )
            for part, rows in old_rows.items():  # "replace": only once the new part is in place
                _drop_rows(folder, part, rows)
                replaced += len(rows)
            if mode == "overwrite":
                for old in before:
                    old.unlink(missing_ok=True)
            if (mode == "overwrite" and before) or old_rows:
                _fsync_dir(folder)
        except (OSError, pa.ArrowException) as exc:
            raise StoreError(f"cannot write the episode store {folder}: {exc}") from exc
    return Written(
        written,
        stored=len(kept),
        points=sum(len(t) for t in kept),
        skipped={reason: (int(n), str(first)) for reason, (n, first) in sorted(skipped.items())},
        replaced=replaced,
    )
