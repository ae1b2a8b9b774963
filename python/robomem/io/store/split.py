"""One write split over several tasks.

robomem.ingest's distributed ingest: the client opens the store and names the parts
(job_part_names); each task writes its own, staged under a hidden name that readers
ignore (write_named_part); once every task is in, the client puts the parts in place,
removes repeats across them and applies the mode to the parts that were there before
(finish_split_write). A retried task writes the same staged name again: os.replace
puts its file in place of the earlier attempt's, so a part is never there twice. A job
that fails removes what it staged (discard_split_write); readers never saw any of it.
"""

from __future__ import annotations

import os
import time
import uuid
from collections.abc import Collection, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from robomem.errors import StoreError, UsageError
from robomem.io.store.encode import _batch, _Key, _row_groups
from robomem.io.store.folder import (
    _PART_RE,
    _atomic_write,
    _fsync_dir,
    _open_store_for_reading,
    _open_store_for_writing,
    _part_ns,
    _part_paths,
    _read_manifest,
)
from robomem.io.store.parts import _stored_keys
from robomem.io.store.write import (
    WriteMode,
    Written,
    _checked_keys,
    _drop_rows,
    _first_of_each,
    _write_part,
)
from robomem.model import Trajectory


def _staged(name: str) -> str:
    return f".{name}.staged"


def job_part_names(path: str | os.PathLike[str], count: int) -> list[str]:
    """``count`` new part names, in order, sorting after every part of the store (which
    is created when missing, as by :func:`write_episodes`)."""
    folder = Path(path)
    try:
        _open_store_for_writing(folder)
        existing = _part_paths(folder)
    except OSError as exc:
        raise StoreError(f"cannot write the episode store {folder}: {exc}") from exc
    ns = time.time_ns()
    if existing:
        ns = max(ns, _part_ns(existing[-1].name) + 1)
    job = uuid.uuid4().hex
    names = []
    for k in range(count):
        seconds, fraction = divmod(ns + k, 1_000_000_000)
        stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime(seconds))
        tag = uuid.uuid5(uuid.NAMESPACE_OID, f"{job}/{k}").hex[:8]
        names.append(f"part-{stamp}.{fraction:09d}Z-{tag}.parquet")
    return names


def stored_keys(path: str | os.PathLike[str]) -> frozenset[_Key]:
    """The identities of the episodes the store holds (none when it does not exist)."""
    folder = Path(path)
    if not folder.is_dir() or _read_manifest(folder) is None:
        return frozenset()
    return frozenset(
        key for part in _part_paths(folder) for key in _stored_keys(part) if key is not None
    )


def write_named_part(
    path: str | os.PathLike[str],
    trajectories: Sequence[Trajectory],
    name: str,
    *,
    exclude: Collection[_Key] = frozenset(),
) -> tuple[Written, list[_Key | None]]:
    """Stage ``trajectories`` as the part ``name`` of an existing store (a hidden file
    that :func:`finish_split_write` puts in place), replacing what a retried task's
    earlier attempt staged.

    Repeats within ``trajectories`` are written once and episodes in ``exclude`` not at
    all, both counted as by :func:`write_episodes`. Returns what was written (the staged
    file) and the identity of each row written, in order.
    """
    if not _PART_RE.match(name):
        raise UsageError(f"{name!r} is not a part file name of an episode store")
    folder = _open_store_for_reading(path)
    items = list(trajectories)
    keys = _checked_keys(items)
    chosen, skipped = _first_of_each(keys)
    if exclude:
        kept = []
        for i in chosen:
            key = keys[i]
            if key is not None and key in exclude:
                entry = skipped.setdefault("already in the store", [0, key[0]])
                entry[0] += 1
            else:
                kept.append(i)
        chosen = kept
    rows = [items[i] for i in chosen]
    batches = [_batch(group, first) for first, group in _row_groups(rows)]
    written: list[Path] = []
    try:
        if batches:
            written.append(_atomic_write(folder, _staged(name), lambda h: _write_part(h, batches)))
        else:  # nothing (any longer): what an earlier attempt staged is not put in place
            (folder / _staged(name)).unlink(missing_ok=True)
    except (OSError, pa.ArrowException) as exc:
        raise StoreError(f"cannot write the episode store {folder}: {exc}") from exc
    done = Written(
        written,
        stored=len(rows),
        points=sum(len(t) for t in rows),
        skipped={reason: (int(n), str(first)) for reason, (n, first) in sorted(skipped.items())},
    )
    return done, [keys[i] for i in chosen]


def finish_split_write(
    path: str | os.PathLike[str],
    names: Sequence[str],
    results: Sequence[tuple[Written, Sequence[_Key | None]] | None],
    *,
    before: Sequence[str],
    mode: WriteMode,
) -> Written:
    """After every task of a split write: its staged parts put in place (in the order of
    ``names``), the repeats across them removed (the first kept), then ``mode`` applied
    to the parts ``before`` it (``"replace"``: their copies of the episodes written
    removed; ``"overwrite"``: they are removed), and the attempts' temporary files
    cleared. ``results[k]`` is what :func:`write_named_part` returned for ``names[k]``
    (None: nothing was written).
    """
    folder = Path(path)
    seen: set[_Key] = set()
    skipped: dict[str, list[Any]] = {}
    parts: list[Path] = []
    stored = points = replaced = 0
    try:
        for name, result in zip(names, results, strict=True):
            if result is not None and result[0]:
                os.replace(folder / _staged(name), folder / name)  # noqa: PTH105
        _fsync_dir(folder)
        for name, result in zip(names, results, strict=True):
            for temp in folder.glob(f".{_staged(name)}.*.tmp"):
                temp.unlink(missing_ok=True)
            if result is None:
                continue
            written, keys = result
            for reason, (n, first) in written.skipped.items():
                entry = skipped.setdefault(reason, [0, first])
                entry[0] += n
            stored += written.stored
            points += written.points
            drop = set()
            for row, key in enumerate(keys):
                if key is None:
                    continue
                if key in seen:
                    drop.add(row)
                    entry = skipped.setdefault("given more than once", [0, key[0]])
                    entry[0] += 1
                seen.add(key)
            part = folder / name
            if drop:
                table = pq.read_table(part, columns=["positions"])
                lengths = pc.list_value_length(table.column("positions")).to_pylist()
                points -= sum(int(lengths[row]) for row in drop)
                stored -= len(drop)
                _drop_rows(folder, part, drop)
            if part.exists():
                parts.append(part)
        old = [folder / name for name in before if (folder / name).exists()]
        if mode == "replace" and seen:
            for part in old:
                rows = {r for r, key in enumerate(_stored_keys(part)) if key in seen}
                if rows:
                    _drop_rows(folder, part, rows)
                    replaced += len(rows)
        if mode == "overwrite":
            for part in old:
                part.unlink(missing_ok=True)
        _fsync_dir(folder)
    except (OSError, pa.ArrowException) as exc:
        raise StoreError(f"cannot write the episode store {folder}: {exc}") from exc
    return Written(
        parts,
        stored=stored,
        points=points,
        skipped={reason: (int(n), str(first)) for reason, (n, first) in sorted(skipped.items())},
        replaced=replaced,
    )


def discard_split_write(path: str | os.PathLike[str], names: Sequence[str]) -> None:
    """Remove what a failed split write staged (and its attempts' temporary files); the
    store is as it was before the job. A task still running when this is called may
    stage its file afterwards: hidden, it is never read, and the next call removes it."""
    folder = Path(path)
    if not folder.is_dir():
        return
    for name in names:
        (folder / _staged(name)).unlink(missing_ok=True)
        for temp in folder.glob(f".{_staged(name)}.*.tmp"):
            temp.unlink(missing_ok=True)
