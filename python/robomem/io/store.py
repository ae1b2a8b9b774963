"""The episode store: trajectories and their metadata in a folder of Parquet files.

A store is a folder holding a manifest ``_robomem_store.json`` (format name and
version) and part files ``part-<utc timestamp>-<uuid8>.parquet``. Every call of
:func:`write_episodes` adds exactly one part file, written to a hidden temporary file
in the same folder, flushed to disk and then renamed into place with
:func:`os.replace`. A reader therefore sees each write completely or not at all, and
two processes appending at the same time never touch the same file. Readers list the
part files whose names match the pattern above, sorted by name; the timestamp in the
name makes that the order in which they were written. Temporary files (hidden, ending
in ``.tmp``) and anything else in the folder are ignored.

An episode is stored once. Its identity is its task id (``meta["task_id"]``), its
frame and reference, and the files it was cut from (``meta["sources"]``, compared as
absolute paths, a relative one taken from the current folder, in any order).
:func:`write_episodes` does not store again an episode the store already holds, nor
one given twice; it counts them (:attr:`Written.skipped`). With ``mode="replace"`` the
new episode replaces the stored one instead: the new part is put in place first, then
every part that held an old copy is rewritten without it (through a temporary file and
:func:`os.replace`, keeping its name and so its place in the order). A write
interrupted between the two leaves both copies, never neither. Trajectories without a
string task id have no identity to compare and are always stored.

One writer at a time. Every write holds the store's writer lock (``flock`` on the
file ``.lock`` in the folder, :func:`writing`) from reading what the store holds to
putting its part in place, so two processes (or threads) writing one store at once
take turns, and the second sees what the first wrote: an episode both write is stored
once. A writer waits for the lock up to ``timeout`` seconds (30 by default), then
raises :class:`~robomem.errors.StoreBusyError` with nothing written. The lock is the
kernel's: a writer that is killed releases it, and what it had not yet renamed into
place (hidden temporary files) is removed by the next writer. Readers take no lock.
On Windows there is no such lock and writers must not overlap.

Schema of a part file, one row per trajectory:

============== ========================================= ==================================
column         Arrow type                                content
============== ========================================= ==================================
episode_id     string                                    ``meta["task_id"]`` when it is a
                                                         string, else a random uuid (hex)
frame          string                                    :attr:`Trajectory.frame`
reference      string                                    :attr:`Trajectory.reference`
times          list<float64>                             ``times``, n values
positions      list<fixed_size_list<float64, 3>>         ``positions``, n rows of x, y, z
orientations   list<fixed_size_list<float64, 4>>, null   ``orientations`` (x, y, z, w), or
                                                         null when there are none
meta_json      string                                    ``meta`` as JSON, sorted keys
task_id        string, null                              promoted from ``meta``
task_type      string, null                              promoted from ``meta``
context        string, null                              promoted from ``meta``
outcome        string, null                              promoted from ``meta``
start          float64, null                             promoted from ``meta``
end            float64, null                             promoted from ``meta``
============== ========================================= ==================================

The promoted columns exist so that a store can be queried (with pyarrow, DuckDB,
Polars, or the ``where`` argument of :func:`read_episodes`) without parsing JSON; the
string columns hold the meta value when it is a string and are null otherwise, except
``outcome``, which also takes ``"succeeded"``/``"failed"`` from a boolean or from a
mapping with a boolean ``"succeeded"`` entry. ``start`` and ``end`` hold numeric meta
values. ``meta_json`` is the only source of ``meta`` on reading.

Round trip. Floats are stored as IEEE-754 doubles, so times, positions and
orientations come back bit for bit (``-0.0`` included). ``meta`` must be
JSON-compatible: mappings with string keys, lists, strings, integers, finite floats,
booleans and None. It comes back equal, with two changes that JSON makes: tuples come
back as lists and mappings as dicts. Anything else (NaN, infinity, a numpy integer, an
object, a non-string key) raises :class:`~robomem.errors.UsageError` before anything
is written. Nothing is ever unpickled on reading.
"""

from __future__ import annotations

import calendar
import contextlib
import json
import math
import os
import re
import threading
import time
import uuid
from collections.abc import Callable, Collection, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from robomem.errors import (
    FormatError,
    RecordError,
    SourceNotFoundError,
    StoreBusyError,
    StoreError,
    UsageError,
)
from robomem.model import Trajectory, outcome_label

__all__ = [
    "MANIFEST_NAME",
    "SCHEMA",
    "STORE_FORMAT",
    "STORE_VERSION",
    "WHERE_COLUMNS",
    "Written",
    "check_store",
    "iter_episodes",
    "list_parts",
    "read_episodes",
    "write_episodes",
    "writing",
]

STORE_FORMAT = "robomem-episode-store"
"""The ``format`` entry of the manifest."""

STORE_VERSION = 1
"""The ``version`` entry of the manifest this module writes and the newest it reads."""

MANIFEST_NAME = "_robomem_store.json"
"""The manifest's file name inside a store folder."""

LOCK_NAME = ".lock"
"""The file inside a store folder that writers lock (module docstring)."""

LOCK_TIMEOUT = 30.0
"""Seconds a writer waits for another to finish, by default."""

FloatArray = npt.NDArray[np.float64]
WriteMode = Literal["append", "replace", "overwrite", "error"]
Where = Mapping[str, "str | Collection[str | None] | None"]
_MODES = ("append", "replace", "overwrite", "error")

# Names sort in write order: the timestamp has fixed width, nanosecond resolution.
_PART_RE = re.compile(r"^part-(\d{8}T\d{6})\.(\d{9})Z-([0-9a-f]{8})\.parquet$")

# A row group holds at most this many points, so that list offsets (int32) never
# overflow and a reader never needs one huge buffer.
_MAX_POINTS_PER_ROW_GROUP = 4_000_000
_MAX_ROWS_PER_ROW_GROUP = 50_000

_STRING_PROMOTED = ("task_id", "task_type", "context", "outcome")
_FLOAT_PROMOTED = ("start", "end")

WHERE_COLUMNS = ("episode_id", "frame", "reference", *_STRING_PROMOTED)
"""Columns that the ``where`` argument of :func:`read_episodes` can match."""


def _points_type(width: int) -> pa.DataType:
    return pa.list_(pa.field("element", pa.list_(pa.field("element", pa.float64()), width)))


SCHEMA: pa.Schema = pa.schema(
    [
        pa.field("episode_id", pa.string(), nullable=False),
        pa.field("frame", pa.string(), nullable=False),
        pa.field("reference", pa.string(), nullable=False),
        pa.field("times", pa.list_(pa.field("element", pa.float64())), nullable=False),
        pa.field("positions", _points_type(3), nullable=False),
        pa.field("orientations", _points_type(4), nullable=True),
        pa.field("meta_json", pa.string(), nullable=False),
        *(pa.field(name, pa.string(), nullable=True) for name in _STRING_PROMOTED),
        *(pa.field(name, pa.float64(), nullable=True) for name in _FLOAT_PROMOTED),
    ],
    metadata={b"robomem.format": STORE_FORMAT.encode(), b"robomem.version": b"1"},
)

_STRING_COLUMNS = ["episode_id", "frame", "reference", "meta_json", *_STRING_PROMOTED]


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


# ------------------------------------------------------------------------- folders


def _fsync_dir(folder: Path) -> None:
    """Make a rename inside ``folder`` durable (POSIX only; Windows has no such call)."""
    if os.name == "nt":
        return
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    except OSError:  # some filesystems refuse fsync on a directory
        pass
    finally:
        os.close(fd)


def _atomic_write(folder: Path, name: str, write: Callable[[Any], None]) -> Path:
    """Write ``folder/name`` through a hidden temp file, fsync and :func:`os.replace`."""
    final = folder / name
    temp = folder / f".{name}.{uuid.uuid4().hex[:8]}.tmp"
    try:
        with temp.open("xb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temp, final)  # noqa: PTH105  (the one call that must be atomic)
    except BaseException:
        temp.unlink(missing_ok=True)
        raise
    _fsync_dir(folder)
    return final


def _part_paths(folder: Path) -> list[Path]:
    return sorted(
        (entry for entry in folder.iterdir() if _PART_RE.match(entry.name)),
        key=lambda entry: entry.name,
    )


def _part_ns(name: str) -> int:
    """The UTC nanosecond timestamp in a part file name."""
    match = _PART_RE.match(name)
    if match is None:  # pragma: no cover - only called on matching names
        return 0
    seconds = calendar.timegm(time.strptime(match.group(1), "%Y%m%dT%H%M%S"))
    return seconds * 1_000_000_000 + int(match.group(2))


def _part_name(existing: Sequence[Path]) -> str:
    """A new part name that sorts after every existing part, even if the clock stepped back."""
    ns = time.time_ns()
    if existing:
        ns = max(ns, _part_ns(existing[-1].name) + 1)
    seconds, fraction = divmod(ns, 1_000_000_000)
    stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime(seconds))
    return f"part-{stamp}.{fraction:09d}Z-{uuid.uuid4().hex[:8]}.parquet"


def _read_manifest(folder: Path) -> dict[str, Any] | None:
    manifest = folder / MANIFEST_NAME
    if not manifest.is_file():
        return None
    try:
        content = json.loads(manifest.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FormatError(
            f"the store manifest cannot be read as JSON ({exc})", source=str(manifest)
        ) from exc
    if not isinstance(content, dict) or content.get("format") != STORE_FORMAT:
        raise StoreError(
            f"{manifest} is not a robomem episode store manifest (expected format {STORE_FORMAT!r})"
        )
    version = content.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise FormatError(
            f"the store version is {version!r}, expected a positive integer",
            source=str(manifest),
        )
    if version > STORE_VERSION:
        raise StoreError(
            f"{folder} is an episode store of version {version}, newer than this "
            f"robomem reads (version {STORE_VERSION}); upgrade robomem"
        )
    return content


def _write_manifest(folder: Path) -> None:
    content = {
        "format": STORE_FORMAT,
        "version": STORE_VERSION,
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "columns": {field.name: str(field.type) for field in SCHEMA},
    }
    data = (json.dumps(content, indent=2, sort_keys=True) + "\n").encode("utf-8")
    _atomic_write(folder, MANIFEST_NAME, lambda handle: handle.write(data))


def _open_store_for_writing(folder: Path) -> None:
    if folder.exists() and not folder.is_dir():
        raise StoreError(f"{folder} is not a folder; an episode store is a folder")
    if not folder.exists():
        folder.mkdir(parents=True, exist_ok=True)
    if _read_manifest(folder) is not None:
        return
    _refuse_foreign(folder)
    _write_manifest(folder)


def _ours(name: str) -> bool:
    """A file a writer makes in a store that is not yet one: the lock, temporary files."""
    return name == LOCK_NAME or (name.startswith(".") and name.endswith((".tmp", ".staged")))


def _refuse_foreign(folder: Path) -> None:
    """StoreError for a folder without a manifest that holds anything but our files."""
    if folder.is_dir() and any(not _ours(entry.name) for entry in folder.iterdir()):
        raise StoreError(
            f"{folder} is not empty and is not a robomem episode store (it has no "
            f"{MANIFEST_NAME}); refusing to write into it"
        )


def _open_store_for_reading(path: str | os.PathLike[str]) -> Path:
    folder = Path(path)
    if not folder.exists():
        raise SourceNotFoundError("no such episode store folder", source=str(folder))
    if not folder.is_dir():
        raise StoreError(f"{folder} is not a folder; an episode store is a folder")
    if _read_manifest(folder) is None:
        raise StoreError(f"{folder} is not a robomem episode store (it has no {MANIFEST_NAME})")
    return folder


_held = threading.local()  # the folders this thread holds the writer lock of


def _lock(fd: int, folder: Path, timeout: float) -> None:
    import fcntl

    deadline = time.monotonic() + timeout
    while True:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return
        except BlockingIOError:
            if time.monotonic() >= deadline:
                raise StoreBusyError(
                    f"{folder} is busy: another process is writing it (waited {timeout:g} s "
                    f"for its lock, {folder / LOCK_NAME}); nothing was written"
                ) from None
            time.sleep(0.02)


def _remove_leftovers(folder: Path) -> None:
    """What killed writers left: hidden temporary and staged files (the lock is held, so
    no writer is using them)."""
    for entry in folder.iterdir():
        if entry.name != LOCK_NAME and _ours(entry.name):
            entry.unlink(missing_ok=True)


@contextlib.contextmanager
def writing(path: str | os.PathLike[str], *, timeout: float | None = None) -> Iterator[Path]:
    """Hold the writer lock of the episode store ``path`` (created when missing, as by
    :func:`write_episodes`) for the ``with`` block: no other writer writes it meanwhile
    (module docstring). Writes in the block by this thread do not wait for it again.

    Raises
    ------
    StoreBusyError
        Another writer held it for longer than ``timeout`` seconds (None:
        :data:`LOCK_TIMEOUT`).
    StoreError
        ``path`` is not a store folder, or the lock file cannot be opened.
    """
    folder = Path(path)
    wait = LOCK_TIMEOUT if timeout is None else float(timeout)
    held: set[str] = _held.__dict__.setdefault("folders", set())
    key = str(folder.absolute())
    if key in held:  # this thread holds it already (a write inside a locked block)
        yield folder
        return
    if folder.exists() and not folder.is_dir():
        raise StoreError(f"{folder} is not a folder; an episode store is a folder")
    try:
        if folder.is_dir() and _read_manifest(folder) is None:
            _refuse_foreign(folder)  # before any lock file is made in it
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(folder / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise StoreError(f"cannot lock the episode store {folder}: {exc}") from exc
    try:
        if os.name != "nt":
            _lock(fd, folder, wait)
        held.add(key)
        try:
            try:
                _open_store_for_writing(folder)
                _remove_leftovers(folder)
            except OSError as exc:
                raise StoreError(f"cannot write the episode store {folder}: {exc}") from exc
            yield folder
        finally:
            held.discard(key)
    finally:
        os.close(fd)  # releases the lock


# ---------------------------------------------------------------------------- public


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


def _stored_keys(part: Path) -> list[_Key | None]:
    """The identity of each row of a part file, reading only the columns it needs."""
    try:
        with part.open("rb") as handle:
            parquet = pq.ParquetFile(handle)
            _check_row_counts(parquet.metadata, part)
            table = parquet.read(columns=["frame", "reference", "meta_json"])
        table.validate(full=True)
    except FormatError:
        raise
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise FormatError(
            f"cannot read the part file as Parquet ({exc})", source=str(part)
        ) from exc
    keys: list[_Key | None] = []
    columns = zip(
        table.column("frame").to_pylist(),
        table.column("reference").to_pylist(),
        table.column("meta_json").to_pylist(),
        strict=True,
    )
    for row, (frame, reference, text) in enumerate(columns):
        try:
            meta = json.loads(text) if isinstance(text, str) else None
        except json.JSONDecodeError as exc:
            raise FormatError(
                f"meta_json is not valid JSON ({exc})", source=str(part), location=f"row {row}"
            ) from exc
        if isinstance(meta, dict) and isinstance(frame, str) and isinstance(reference, str):
            keys.append(_episode_key(frame, reference, meta))
        else:
            keys.append(None)
    return keys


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


# ------------------------------------------------- one write split over several tasks
#
# robomem.ingest's distributed ingest: the client opens the store and names the parts
# (job_part_names); each task writes its own, staged under a hidden name that readers
# ignore (write_named_part); once every task is in, the client puts the parts in place,
# removes repeats across them and applies the mode to the parts that were there before
# (finish_split_write). A retried task writes the same staged name again: os.replace
# puts its file in place of the earlier attempt's, so a part is never there twice. A job
# that fails removes what it staged (discard_split_write); readers never saw any of it.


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


def check_store(path: str | os.PathLike[str]) -> list[str]:
    """The store's own consistency check: ``[]`` when it is sound, else one sentence a
    problem.

    It checks the manifest; that every part file reads as Parquet with the store's
    schema and meta that is JSON; and that no episode (its identity, module docstring)
    is held twice. What killed writers left behind (hidden temporary files, which
    readers ignore and the next writer removes) is not a problem.

    Raises
    ------
    SourceNotFoundError, StoreError
        ``path`` is no episode store at all.
    """
    folder = _open_store_for_reading(path)
    problems: list[str] = []
    where: dict[_Key, str] = {}
    for part in _part_paths(folder):
        try:
            schema = pq.read_schema(part)
        except (pa.ArrowException, OSError, ValueError) as exc:
            problems.append(f"{part}: cannot be read as Parquet ({exc})")
            continue
        if not schema.remove_metadata().equals(SCHEMA):
            problems.append(f"{part}: its schema is not the store's ({schema})")
            continue
        try:
            keys = _stored_keys(part)
        except FormatError as exc:
            problems.append(str(exc))
            continue
        for row, key in enumerate(keys):
            if key is None:
                continue
            if key in where:
                problems.append(
                    f"{part}, row {row}: episode {key[0]!r} is held twice (also in {where[key]})"
                )
            else:
                where[key] = f"{part.name}, row {row}"
    return problems


def list_parts(path: str | os.PathLike[str]) -> list[Path]:
    """The part files of a store, in write order.

    Raises
    ------
    SourceNotFoundError
        ``path`` does not exist.
    StoreError
        ``path`` is not a robomem episode store.
    """
    return _part_paths(_open_store_for_reading(path))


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


def _same_type(found: pa.DataType, expected: pa.DataType) -> bool:
    """Type equality that ignores the names of list items (writers differ there)."""
    if pa.types.is_list(expected):
        return pa.types.is_list(found) and _same_type(found.value_type, expected.value_type)
    if pa.types.is_fixed_size_list(expected):
        return (
            pa.types.is_fixed_size_list(found)
            and found.list_size == expected.list_size
            and _same_type(found.value_type, expected.value_type)
        )
    return bool(found == expected)


MAX_GROUP_ROWS = 1 << 20
"""The most rows (episodes) a part's row group holds: what the writer puts in one at most,
and what the reader takes (pyarrow's own default)."""


def _check_row_counts(meta: pq.FileMetaData, part: Path) -> None:
    """FormatError unless the footer's row counts agree and are within MAX_GROUP_ROWS.

    The reader allocates for the rows a row group claims before it decodes a page, so a
    part of a few kilobytes claiming 3e11 rows took all memory (a fuzzing finding:
    ``tests/fuzz-findings/store/part-claims-rows-it-lacks``). Only the row groups' counts
    are read: building a column chunk's metadata from a corrupt footer aborts the process
    in pyarrow 26 (``store/part-bad-level-histogram``), where reading reports an error.
    """
    total = 0
    for index in range(meta.num_row_groups):
        rows = meta.row_group(index).num_rows
        if not 0 <= rows <= MAX_GROUP_ROWS:
            raise FormatError(
                f"row group {index} claims {rows} rows; a part's row group holds at most "
                f"{MAX_GROUP_ROWS}",
                source=str(part),
            )
        total += rows
    if total != meta.num_rows:
        raise FormatError(
            f"the row groups claim {total} rows, the file's footer {meta.num_rows}",
            source=str(part),
        )


def _read_part(part: Path) -> pa.Table:
    try:
        with part.open("rb") as handle:
            parquet = pq.ParquetFile(handle)
            names = set(parquet.schema_arrow.names)
            for field in SCHEMA:
                if field.name not in names:
                    raise FormatError(
                        f"the part file has no column {field.name!r} (expected type {field.type})",
                        source=str(part),
                    )
                found = parquet.schema_arrow.field(field.name).type
                if not _same_type(found, field.type):
                    raise FormatError(
                        f"the column {field.name!r} has type {found}, expected {field.type}",
                        source=str(part),
                    )
            _check_row_counts(parquet.metadata, part)
            table = parquet.read(columns=SCHEMA.names)
            table.validate(full=True)  # Parquet does not check, e.g., that strings are UTF-8
    except FormatError:
        raise
    except (pa.ArrowException, OSError, ValueError) as exc:  # a corrupt file: also ValueError
        raise FormatError(
            f"cannot read the part file as Parquet ({exc})", source=str(part)
        ) from exc
    return table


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
