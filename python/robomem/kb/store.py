"""The motion knowledge base: stereotypes remembered in one SQLite file, and recalled.

A :class:`MotionKB` is an embedded SQLite database (the standard library's
:mod:`sqlite3`; nothing to install, nothing to run). It stores
:class:`~robomem.average.Stereotype` values with their provenance (the member ids and
the parameters are the stereotype's own; the source logs and the time it was stored are
kept beside it), keyed by

- ``task``: the task kind, e.g. ``GRASP``;
- ``frame``: the moving frame, e.g. ``panda_hand``;
- ``reference``: the frame its positions are in, e.g. ``panda_link0``;
- ``robot``: which robot, a free string (``""`` when it does not matter).

**The file.** Journal mode WAL (one writer and any number of readers at once, in any
number of processes; a reader sees each write completely or not at all) and
``synchronous=FULL`` (a write that returned survives a crash of the process or of the
machine). Every write (:meth:`MotionKB.add`, :meth:`~MotionKB.add_many`,
:meth:`~MotionKB.delete`, :meth:`~MotionKB.import_json`) is one transaction: a process
killed in the middle of one leaves the file as it was before it. Writers wait up to
``timeout`` seconds for each other, then raise :class:`~robomem.errors.StoreBusyError`
with nothing written.

**Schema** (``PRAGMA user_version`` is its version, :data:`SCHEMA_VERSION`):

=============== ====================================================================
table           content
=============== ====================================================================
``kb_info``     ``format`` = ``robomem-motion-kb``, ``created`` (ISO 8601, UTC)
``migrations``  one row per schema version applied: version, description, when
``motions``     one row per stereotype (below); index on
                ``(task, frame, reference, robot, delta)``
``postures``    (version 2) the posture memory of :mod:`robomem.plan.memory`: goal
                configurations of the paths planned, per ``robot`` and ``workcell``
                (``id``, ``robot``, ``workcell``, ``n_joints``, ``joints`` as a BLOB
                like the arrays below, ``created``)
``joint_paths`` (version 3) the path memory of :mod:`robomem.plan.memory`: joint paths
                planned and remembered, shortened offline, per ``robot``,
                ``workcell`` and ``task`` (``id``, the three keys, ``n_joints``,
                ``n_waypoints``, ``waypoints`` as a BLOB (n_waypoints × n_joints),
                ``created``)
=============== ====================================================================

A row of ``motions``: ``id`` (never reused), the four key columns, ``delta``
(``|end − start|``), the start and end points (``start_x`` … ``end_z``, for the query),
``n_points``, ``n_members``, ``method``, ``success_rate``, ``created`` (ISO 8601, UTC),
``sources`` (a JSON array of strings), ``info`` (JSON: the stereotype's ``coverage``,
``member_ids``, ``method``, ``params``, ``success_rate``, ``frame``, ``reference`` and
``processing``), and the arrays ``times`` (n), ``positions`` (n × 3), ``orientations``
(n × 4, or NULL), ``std`` (n × 3) and ``tube_radius`` (n) as BLOBs of little-endian
IEEE-754 doubles, row-major, their shapes given by ``n_points``. A stereotype comes back
bit for bit (``-0.0`` included), its arrays read-only; ``params`` and ``processing`` come
back equal, with tuples as lists. Stereotypes are 3-D (positions of a frame in a
reference frame).

Opening a file runs the migrations from its version up to :data:`SCHEMA_VERSION` in one
transaction (a new or empty file starts at version 0); a file of a *newer* version, a
file that is not SQLite, or a SQLite database that is not a motion KB is a
:class:`~robomem.errors.StoreError` naming it. A read-only KB (``readonly=True``) never
writes, so it must already be at this version, or at an older one that lacks only steps
not needed for reading (the ``postures`` table of version 2 and the ``joint_paths`` of
version 3: they read as empty).

**The query** (:meth:`MotionKB.query`): given a start ``s`` and a goal ``g``, with
``Δ = |g − s|``, the *candidates* are the stereotypes under the key whose own
``Δ' = |e' − s'|`` satisfies ``|Δ − Δ'| ≤ eps_delta`` (the seed's first step: motions
that cover about the same distance), ranked by the score

    ``score = |s' − s| + |e' − g|``   (Euclidean, metres; lower is better)

of how well their start and end match the given ones; ties go to the smaller
``|Δ − Δ'|``, then to the smaller id (the motion stored first). At most ``limit`` come
back. For the query the KB keeps, per ``(task, frame)``, the ``Δ'`` of every stereotype
sorted (with their ids, starts and ends) in memory, loaded on the first query and again
only after the file changed (``PRAGMA data_version``, or a write through this object);
the candidates are a bisected slice of it, so a query costs ``O(log N + C)`` for ``N``
stored and ``C`` candidates, and only the arrays of the ``limit`` returned are read from
the file (and kept, decoded, until it changes: up to 1,024 motions). Lengths are
computed as ``sqrt((x² + y²) + z²)`` in that order, so that any implementation doing
the same gets the same ranking bit for bit.

**JSON** (:meth:`MotionKB.export_json`, :meth:`MotionKB.import_json`): an object
``{"format": "robomem-motion-kb", "version": 1, "motions": [...]}``, each motion
``{"id", "task", "frame", "reference", "robot", "created", "sources", "stereotype"}``
with the stereotype as :meth:`~robomem.average.Stereotype.to_dict` writes it. Importing
validates the whole file before writing anything (errors name the JSON path of the bad
element, e.g. ``$.motions[3].stereotype.times[7]``), keeps ``created`` and gives new
ids.

:func:`learn` fills a KB from an episode store: episodes grouped by task kind, frame and
reference, clustered by shape, each cluster averaged into a stereotype and stored.
"""

from __future__ import annotations

import builtins
import json
import math
import os
import sqlite3
import threading
import uuid
from collections import defaultdict
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Literal, NotRequired, Required, TypedDict

import numpy as np
import numpy.typing as npt

from robomem import _core
from robomem._json import plain_json
from robomem.average import Stereotype
from robomem.errors import (
    FormatError,
    RecordError,
    SourceNotFoundError,
    StoreBusyError,
    StoreError,
    UsageError,
)
from robomem.model import Trajectory

if TYPE_CHECKING:
    from distributed import Client

__all__ = [
    "EXPORT_VERSION",
    "KB_FORMAT",
    "SCHEMA_VERSION",
    "Candidate",
    "LearnReport",
    "LearnedGroup",
    "MotionEntry",
    "MotionKB",
    "MotionSummary",
    "StoredMotion",
    "UnknownKeyError",
    "export_record",
    "learn",
    "task_kind",
]

KB_FORMAT = "robomem-motion-kb"
"""The ``format`` entry of ``kb_info`` and of exported JSON."""

SCHEMA_VERSION = 3
"""The schema version this module writes, and the newest it opens."""

EXPORT_VERSION = 1
"""The ``version`` of the JSON that :meth:`MotionKB.export_json` writes."""

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

_SQLITE_HEADER = b"SQLite format 3\x00"

_OPEN_FILES: dict[tuple[int, int], int] = {}
"""This process's open MotionKB connections, per file (device, inode): see ``_open``."""
_OPEN_FILES_LOCK = threading.Lock()


class UnknownKeyError(UsageError):
    """A query for a task kind, frame, reference or robot under which nothing is stored."""


# --- values ------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class StoredMotion:
    """A stereotype as the KB holds it.

    Attributes
    ----------
    id : int
        Its row id, never reused.
    task, frame, reference, robot : str
        Its key.
    stereotype : Stereotype
        The motion, as it was stored (bit for bit).
    sources : tuple of str
        The logs its members came from.
    created : datetime
        When it was stored (UTC).
    """

    id: int
    task: str
    frame: str
    reference: str
    robot: str
    stereotype: Stereotype
    sources: tuple[str, ...]
    created: datetime

    def __repr__(self) -> str:
        return (
            f"StoredMotion({self.id}, {self.task!r}, {self.frame!r} in {self.reference!r}"
            f"{f', robot {self.robot!r}' if self.robot else ''}, {self.stereotype!r})"
        )


@dataclass(frozen=True)
class MotionSummary:
    """What :meth:`MotionKB.list` says of a stored motion, without reading its arrays."""

    id: int
    task: str
    frame: str
    reference: str
    robot: str
    delta: float
    start: tuple[float, float, float]
    end: tuple[float, float, float]
    n_points: int
    n_members: int
    method: str
    success_rate: float | None
    created: datetime


@dataclass(frozen=True, eq=False)
class Candidate:
    """A stored motion that a query found.

    Attributes
    ----------
    motion : StoredMotion
        The motion, with its arrays.
    score : float
        ``start_distance + end_distance`` (lower is better).
    delta : float
        The stored motion's ``|end − start|``.
    delta_difference : float
        ``|Δ − delta|`` for the query's ``Δ = |goal − start|``.
    start_distance, end_distance : float
        ``|s' − start|`` and ``|e' − goal|``.
    """

    motion: StoredMotion
    score: float
    delta: float
    delta_difference: float
    start_distance: float
    end_distance: float

    @property
    def id(self) -> int:
        """The stored motion's id."""
        return self.motion.id


class MotionEntry(TypedDict):
    """One motion for :meth:`MotionKB.add_many`: the arguments of :meth:`MotionKB.add`."""

    stereotype: Required[Stereotype]
    task: Required[str]
    frame: Required[str]
    reference: Required[str]
    robot: NotRequired[str]
    sources: NotRequired[Sequence[str]]


@dataclass(frozen=True)
class _Row:
    """A motion checked and encoded, ready to insert."""

    task: str
    frame: str
    reference: str
    robot: str
    delta: float
    start: tuple[float, float, float]
    end: tuple[float, float, float]
    n_points: int
    n_members: int
    method: str
    success_rate: float | None
    created: str
    sources: str
    info: str
    blobs: tuple[bytes, bytes, bytes | None, bytes, bytes]


@dataclass(frozen=True)
class _KeyIndex:
    """The motions of one key, sorted by (delta, id)."""

    delta: FloatArray
    ids: IntArray
    points: FloatArray  # (6, k): the rows start x, y, z and end x, y, z, each contiguous


# --- helpers -----------------------------------------------------------------------------


def _norm3(v: FloatArray) -> FloatArray:
    """``sqrt((x² + y²) + z²)`` along the last axis, in exactly that order."""
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return np.asarray(np.sqrt((x * x + y * y) + z * z), dtype=np.float64)


def _now() -> datetime:
    return datetime.now(UTC)


def _iso(moment: datetime) -> str:
    return moment.astimezone(UTC).isoformat(timespec="microseconds")


def _key_text(value: Any, name: str, *, empty: bool = False) -> str:
    if not isinstance(value, str):
        raise UsageError(f"{name} must be a string, not {type(value).__name__}")
    if not value and not empty:
        raise UsageError(f"{name} must not be empty")
    return value


def _dumps(value: Any) -> str:
    return json.dumps(value, allow_nan=False, ensure_ascii=False, separators=(",", ":"))


def _blob(array: FloatArray) -> bytes:
    return np.ascontiguousarray(array, dtype="<f8").tobytes()


def _encode(
    stereotype: Any,
    *,
    task: Any,
    frame: Any,
    reference: Any,
    robot: Any,
    sources: Any,
    created: datetime | None,
    where: str,
) -> _Row:
    if not isinstance(stereotype, Stereotype):
        raise UsageError(f"{where}: expected a Stereotype, got {type(stereotype).__name__}")
    task = _key_text(task, f"{where}: task")
    frame = _key_text(frame, f"{where}: frame")
    reference = _key_text(reference, f"{where}: reference")
    robot = _key_text(robot, f"{where}: robot", empty=True)
    if stereotype.frame and stereotype.frame != frame:
        raise UsageError(f"{where}: the stereotype is of frame {stereotype.frame!r}, not {frame!r}")
    if stereotype.reference and stereotype.reference != reference:
        raise UsageError(
            f"{where}: the stereotype is in {stereotype.reference!r}, not {reference!r}"
        )
    if isinstance(sources, str) or not isinstance(sources, Iterable):
        raise UsageError(f"{where}: sources must be a sequence of strings")
    source_list = list(sources)
    if not all(isinstance(s, str) for s in source_list):
        raise UsageError(f"{where}: sources must be strings")
    n = len(stereotype)
    if n == 0:
        raise UsageError(f"{where}: the stereotype has no points")
    shapes = {
        "times": (n,),
        "positions": (n, 3),
        "std": (n, 3),
        "tube_radius": (n,),
        "orientations": (n, 4),
    }
    for name, shape in shapes.items():
        array = getattr(stereotype, name)
        if array is None:
            continue
        if array.shape != shape:
            raise UsageError(
                f"{where}: {name} has shape {array.shape}, expected {shape} "
                "(the KB holds 3-D motions)"
            )
        if not np.all(np.isfinite(array)):
            raise UsageError(f"{where}: the stereotype's {name} holds NaN or infinity")
    info = {
        "coverage": plain_json(stereotype.coverage, f"{where}: coverage"),
        "member_ids": [str(m) for m in stereotype.member_ids],
        "method": stereotype.method,
        "params": plain_json(stereotype.params, f"{where}: params"),
        "success_rate": plain_json(stereotype.success_rate, f"{where}: success_rate"),
        "frame": stereotype.frame,
        "reference": stereotype.reference,
        "processing": plain_json(list(stereotype.processing), f"{where}: processing"),
    }
    p = np.asarray(stereotype.positions, dtype=np.float64)
    start, end = p[0], p[-1]
    q = stereotype.orientations
    return _Row(
        task=task,
        frame=frame,
        reference=reference,
        robot=robot,
        delta=float(_norm3(end - start)),
        start=(float(start[0]), float(start[1]), float(start[2])),
        end=(float(end[0]), float(end[1]), float(end[2])),
        n_points=n,
        n_members=len(stereotype.member_ids),
        method=stereotype.method,
        success_rate=stereotype.success_rate,
        created=_iso(created if created is not None else _now()),
        sources=_dumps(source_list),
        info=_dumps(info),
        blobs=(
            _blob(stereotype.times),
            _blob(p),
            None if q is None else _blob(q),
            _blob(stereotype.std),
            _blob(stereotype.tube_radius),
        ),
    )


_INSERT = """
INSERT INTO motions (task, frame, reference, robot, delta,
    start_x, start_y, start_z, end_x, end_y, end_z, n_points, n_members, method,
    success_rate, created, sources, info, times, positions, orientations, std, tube_radius)
VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)
"""

_FULL_COLUMNS = (
    "id, task, frame, reference, robot, n_points, created, sources, info, "
    "times, positions, orientations, std, tube_radius"
)
_SUMMARY_COLUMNS = (
    "id, task, frame, reference, robot, delta, start_x, start_y, start_z, "
    "end_x, end_y, end_z, n_points, n_members, method, success_rate, created"
)


# --- schema and migrations -------------------------------------------------------------


def _schema_1(conn: sqlite3.Connection) -> None:
    conn.execute("CREATE TABLE kb_info (key TEXT PRIMARY KEY, value TEXT NOT NULL) WITHOUT ROWID")
    conn.executemany(
        "INSERT INTO kb_info (key, value) VALUES (?, ?)",
        [("format", KB_FORMAT), ("created", _iso(_now()))],
    )
    conn.execute(
        """CREATE TABLE motions (
            id INTEGER PRIMARY KEY AUTOINCREMENT,
            task TEXT NOT NULL,
            frame TEXT NOT NULL,
            reference TEXT NOT NULL,
            robot TEXT NOT NULL,
            delta REAL NOT NULL,
            start_x REAL NOT NULL, start_y REAL NOT NULL, start_z REAL NOT NULL,
            end_x REAL NOT NULL, end_y REAL NOT NULL, end_z REAL NOT NULL,
            n_points INTEGER NOT NULL CHECK (n_points >= 1),
            n_members INTEGER NOT NULL,
            method TEXT NOT NULL,
            success_rate REAL,
            created TEXT NOT NULL,
            sources TEXT NOT NULL,
            info TEXT NOT NULL,
            times BLOB NOT NULL,
            positions BLOB NOT NULL,
            orientations BLOB,
            std BLOB NOT NULL,
            tube_radius BLOB NOT NULL
        )"""
    )
    conn.execute("CREATE INDEX motions_by_key ON motions (task, frame, reference, robot, delta)")


@dataclass(frozen=True)
class Migration:
    """One step of the schema: what upgrades a file from ``version − 1`` to ``version``."""

    version: int
    description: str
    apply: Callable[[sqlite3.Connection], None]
    #: Whether reading motions needs it: a read-only KB of an older version opens as it
    #: is when no step it lacks is needed for reading (what they add reads as empty).
    needed_to_read: bool = True


def _schema_2(conn: sqlite3.Connection) -> None:
    conn.execute(
        """CREATE TABLE postures (
            id INTEGER PRIMARY KEY AUTOINCREMENT,
            robot TEXT NOT NULL,
            workcell TEXT NOT NULL,
            n_joints INTEGER NOT NULL CHECK (n_joints >= 1),
            joints BLOB NOT NULL,
            created TEXT NOT NULL
        )"""
    )
    conn.execute("CREATE INDEX postures_by_key ON postures (robot, workcell, id)")


def _schema_3(conn: sqlite3.Connection) -> None:
    conn.execute(
        """CREATE TABLE joint_paths (
            id INTEGER PRIMARY KEY AUTOINCREMENT,
            robot TEXT NOT NULL,
            workcell TEXT NOT NULL,
            task TEXT NOT NULL,
            n_joints INTEGER NOT NULL CHECK (n_joints >= 1),
            n_waypoints INTEGER NOT NULL CHECK (n_waypoints >= 2),
            waypoints BLOB NOT NULL,
            created TEXT NOT NULL
        )"""
    )
    conn.execute("CREATE INDEX joint_paths_by_key ON joint_paths (robot, workcell, task, id)")


MIGRATIONS: tuple[Migration, ...] = (
    Migration(1, "the motions table, kb_info", _schema_1),
    Migration(
        2,
        "the postures table (the memory planner's posture memory)",
        _schema_2,
        needed_to_read=False,
    ),
    Migration(
        3,
        "the joint_paths table (the memory planner's path memory)",
        _schema_3,
        needed_to_read=False,
    ),
)
"""Every schema step, in order; step ``k`` turns version ``k − 1`` into ``k``. A future
version appends its step (``ALTER TABLE …``, a new index) and raises
:data:`SCHEMA_VERSION`; files of every older version then upgrade when opened."""


def _migrate(conn: sqlite3.Connection, found: int, target: int) -> None:
    """Apply the steps ``found + 1 … target`` (inside the caller's transaction)."""
    if found == 0:
        conn.execute(
            "CREATE TABLE IF NOT EXISTS migrations (version INTEGER PRIMARY KEY, "
            "description TEXT NOT NULL, applied TEXT NOT NULL)"
        )
    steps = {m.version: m for m in MIGRATIONS}
    for version in range(found + 1, target + 1):
        step = steps.get(version)
        if step is None:  # pragma: no cover - a packaging mistake
            raise StoreError(f"no migration to schema version {version}")
        step.apply(conn)
        conn.execute(
            "INSERT INTO migrations (version, description, applied) VALUES (?, ?, ?)",
            (version, step.description, _iso(_now())),
        )
        conn.execute(f"PRAGMA user_version = {int(version)}")


# --- the KB ------------------------------------------------------------------------------

_CACHED_MOTIONS = 1_024  # decoded motions a MotionKB keeps (then it starts afresh): ~14 MiB


class MotionKB:
    """A knowledge base of stereotypical motions in one SQLite file.

    Parameters
    ----------
    path : str or path-like
        The file; created when missing (unless ``readonly``).
    readonly : bool
        Open for reading only: writes raise :class:`~robomem.errors.StoreError`, and
        the file must exist and be at :data:`SCHEMA_VERSION`.
    timeout : float
        Seconds to wait for another process's write to finish.
    any_thread : bool
        Let the connection be used from any thread, one thread at a time (a pool of
        readers handed from thread to thread); by default only the thread that opened it
        may use it.

    Raises
    ------
    SourceNotFoundError
        ``readonly`` and there is no such file.
    StoreError
        The file is not SQLite, is not a motion KB, was written by a newer robomem
        (a newer schema), or cannot be opened or created.

    Notes
    -----
    One object holds one connection: use it from one thread at a time (open one per
    thread or process; any number may read at once). See the module docstring for the file.

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> from robomem.average import stereotype
    >>> members = [np.array([[0.0, 0, 0], [0.5, 0, 0], [1.0, 0, 0]]) + k * 0.01 for k in range(3)]
    >>> path = Path(tempfile.mkdtemp()) / "motions.sqlite"
    >>> with MotionKB(path) as kb:
    ...     first = kb.add(stereotype(members, "union"), task="PUSH", frame="hand",
    ...                    reference="base")
    ...     [c.id for c in kb.query([0, 0, 0], [1, 0, 0], task="PUSH", frame="hand")]
    [1]
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        readonly: bool = False,
        timeout: float = 30.0,
        any_thread: bool = False,
    ) -> None:
        self.path = Path(path)
        self.readonly = bool(readonly)
        self._same_thread = not any_thread
        self._conn: sqlite3.Connection | None = None
        self._held: tuple[int, int] | None = None  # the file's id in _OPEN_FILES
        self._version: int | None = None
        self._indices: dict[tuple[str, str], dict[tuple[str, str], _KeyIndex]] = {}
        self._keys: dict[tuple[str, str, str, str], int] | None = None
        # Motions decoded, by id (their arrays are read-only), until the file changes:
        # a long-lived reader (a service) recalls the same few again and again.
        self._motions: dict[int, StoredMotion] = {}
        self._timeout = float(timeout)
        self._conn = self._open(self._timeout)

    # -- opening

    def _fail(self, what: str, exc: BaseException | None = None) -> StoreError:
        detail = f" ({exc})" if exc is not None else ""
        return StoreError(f"{self.path}: {what}{detail}")

    def _check_file(self) -> bool:
        """Whether the file exists with content; StoreError if it is no SQLite file."""
        if not self.path.exists():
            if self.readonly:
                raise SourceNotFoundError("no such motion KB", source=str(self.path))
            return False
        if not self.path.is_file():
            raise self._fail("is not a file; a motion KB is a SQLite file")
        try:
            with self.path.open("rb") as handle:
                head = handle.read(len(_SQLITE_HEADER))
        except OSError as exc:
            raise self._fail("cannot be read", exc) from exc
        if not head:
            if self.readonly:
                raise self._fail("is empty, not a motion KB")
            return False
        if head != _SQLITE_HEADER:
            raise self._fail(
                "is not a SQLite file (it does not begin with 'SQLite format 3'), "
                "so not a robomem motion KB"
            )
        return True

    def _open(self, timeout: float) -> sqlite3.Connection:
        # SQLite's locks are POSIX advisory locks, which belong to the process: closing
        # *any* descriptor of the file drops every lock the process holds on it (SQLite's
        # "How To Corrupt An SQLite Database File", 2.2.1). The header check below opens
        # and closes the file, so it runs only while this process has no connection to
        # it; otherwise another process's writer, seeing no reader, would checkpoint and
        # delete the WAL under this process's readers (stale reads, then "malformed").
        with _OPEN_FILES_LOCK:
            held = self._file_id()
            if held is None or _OPEN_FILES.get(held, 0) == 0:
                self._check_file()
            elif not self.path.is_file():  # pragma: no cover - replaced meanwhile
                raise self._fail("is not a file; a motion KB is a SQLite file")
            try:
                if self.readonly:
                    uri = self.path.absolute().as_uri() + "?mode=ro"
                    conn = sqlite3.connect(
                        uri, uri=True, timeout=timeout, isolation_level=None,
                        check_same_thread=self._same_thread,
                    )  # fmt: skip
                else:
                    conn = sqlite3.connect(
                        self.path, timeout=timeout, isolation_level=None,
                        check_same_thread=self._same_thread,
                    )  # fmt: skip
            except sqlite3.Error as exc:
                raise self._fail("cannot be opened as SQLite", exc) from exc
            try:
                self._prepare(conn)
                self._held = self._file_id()
            except BaseException:
                conn.close()
                raise
            if self._held is not None:
                _OPEN_FILES[self._held] = _OPEN_FILES.get(self._held, 0) + 1
        return conn

    def _file_id(self) -> tuple[int, int] | None:
        """The file's (device, inode), or None when there is none."""
        try:
            st = os.stat(self.path)  # noqa: PTH116 - a stat opens no descriptor
        except OSError:
            return None
        return (st.st_dev, st.st_ino)

    def _prepare(self, conn: sqlite3.Connection) -> None:
        try:
            version = int(conn.execute("PRAGMA user_version").fetchone()[0])
            if version > SCHEMA_VERSION:
                raise self._fail(
                    f"is a motion KB of schema version {version}, newer than this robomem "
                    f"reads (version {SCHEMA_VERSION}); upgrade robomem"
                )
            if version == 0:
                tables = [
                    r[0]
                    for r in conn.execute(
                        "SELECT name FROM sqlite_master WHERE type = 'table' "
                        "AND name NOT LIKE 'sqlite_%' ORDER BY name"
                    )
                ]
                if tables:
                    raise self._fail(
                        "is a SQLite database but not a robomem motion KB (it has the "
                        f"tables {', '.join(tables)} and no schema version)"
                    )
            if self.readonly:
                lacking = [m for m in MIGRATIONS if m.version > version]
                if version < SCHEMA_VERSION and (
                    version == 0 or any(m.needed_to_read for m in lacking)
                ):
                    raise self._fail(
                        f"is a motion KB of schema version {version}; open it writable "
                        f"once to upgrade it to version {SCHEMA_VERSION}"
                        if version
                        else "is empty, not a motion KB"
                    )
                conn.execute("PRAGMA query_only = ON")
            else:
                mode = conn.execute("PRAGMA journal_mode = WAL").fetchone()[0]
                if str(mode).lower() != "wal":  # pragma: no cover - e.g. a network filesystem
                    raise self._fail(f"cannot be put in WAL mode (journal mode {mode})")
                conn.execute("PRAGMA synchronous = FULL")
                if version < SCHEMA_VERSION:
                    self._upgrade(conn)
            fmt = conn.execute("SELECT value FROM kb_info WHERE key = 'format'").fetchone()
        except sqlite3.Error as exc:
            raise self._fail("is not a readable motion KB", exc) from exc
        if fmt is None or fmt[0] != KB_FORMAT:
            raise self._fail(f"is a SQLite database but not a robomem motion KB ({KB_FORMAT})")
        self._version = int(conn.execute("PRAGMA user_version").fetchone()[0])
        self._data_version = self._read_data_version(conn)

    def _upgrade(self, conn: sqlite3.Connection) -> None:
        conn.execute("BEGIN IMMEDIATE")
        try:
            # Another process may have upgraded it while this one waited for the lock.
            found = int(conn.execute("PRAGMA user_version").fetchone()[0])
            if found > SCHEMA_VERSION:
                raise self._fail(f"was upgraded to schema version {found} by a newer robomem")
            if found < SCHEMA_VERSION:
                _migrate(conn, found, SCHEMA_VERSION)
            conn.execute("COMMIT")
        except BaseException:
            conn.execute("ROLLBACK")
            raise

    @staticmethod
    def _read_data_version(conn: sqlite3.Connection) -> int:
        return int(conn.execute("PRAGMA data_version").fetchone()[0])

    # -- life cycle

    @property
    def schema_version(self) -> int:
        """The schema version of the open file."""
        return int(self._version or 0)

    def close(self) -> None:
        """Close the connection (idempotent)."""
        if self._conn is not None:
            with _OPEN_FILES_LOCK:
                self._conn.close()
                self._conn = None
                held, self._held = self._held, None
                if held is not None:
                    _OPEN_FILES[held] -= 1
                    if not _OPEN_FILES[held]:
                        del _OPEN_FILES[held]

    def __enter__(self) -> MotionKB:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._conn is None else "read-only" if self.readonly else "open"
        return f"MotionKB({str(self.path)!r}, {state})"

    @property
    def _db(self) -> sqlite3.Connection:
        if self._conn is None:
            raise UsageError(f"the motion KB {self.path} is closed")
        return self._conn

    @contextmanager
    def _reading(self, *, snapshot: bool = False) -> Iterator[sqlite3.Connection]:
        """Reads, sqlite errors as StoreError. One statement is atomic by itself; with
        ``snapshot`` the statements inside share one read transaction."""
        conn = self._db
        try:
            if not snapshot:
                yield conn
                return
            conn.execute("BEGIN")
            try:
                yield conn
            finally:
                conn.execute("COMMIT")
        except sqlite3.Error as exc:
            raise self._fail("cannot be read", exc) from exc

    @contextmanager
    def _writing(self) -> Iterator[sqlite3.Connection]:
        """One write transaction: everything in it is committed, or nothing."""
        if self.readonly:
            raise self._fail("is open read-only")
        conn = self._db
        try:
            conn.execute("BEGIN IMMEDIATE")
            try:
                yield conn
                conn.execute("COMMIT")
            except BaseException:
                if conn.in_transaction:
                    conn.execute("ROLLBACK")
                raise
        except sqlite3.OperationalError as exc:
            if exc.sqlite_errorcode in (sqlite3.SQLITE_BUSY, sqlite3.SQLITE_LOCKED):
                raise StoreBusyError(
                    f"{self.path} is busy: another process is writing it (waited "
                    f"{self._timeout:g} s); nothing was written"
                ) from exc
            raise self._fail("cannot be written", exc) from exc
        except sqlite3.Error as exc:
            raise self._fail("cannot be written", exc) from exc
        finally:
            self._invalidate()

    def _invalidate(self) -> None:
        self._indices.clear()
        self._keys = None
        self._motions.clear()

    def _refresh(self) -> None:
        """Forget the cached index if another connection changed the file."""
        try:
            version = self._read_data_version(self._db)
        except sqlite3.Error as exc:
            raise self._fail("cannot be read", exc) from exc
        if version != self._data_version:
            self._data_version = version
            self._invalidate()

    def check(self) -> builtins.list[str]:
        """SQLite's ``PRAGMA integrity_check``: ``[]`` when the file is sound."""
        with self._reading() as conn:
            rows = [str(r[0]) for r in conn.execute("PRAGMA integrity_check")]
        return [] if rows == ["ok"] else rows

    # -- writing

    def add(
        self,
        stereotype: Stereotype,
        *,
        task: str,
        frame: str,
        reference: str,
        robot: str = "",
        sources: Sequence[str] = (),
    ) -> int:
        """Store one stereotype (one transaction); return its id.

        Parameters
        ----------
        stereotype : Stereotype
            A 3-D motion with finite values; ``params`` and ``processing`` must be
            JSON-compatible.
        task, frame, reference : str
            Its key: task kind, moving frame, reference frame (non-empty). If the
            stereotype names its frame or reference, they must agree.
        robot : str
            Which robot (``""`` for any).
        sources : sequence of str
            The logs its members came from.

        Raises
        ------
        UsageError
            Anything of the above not so (nothing is written).
        StoreError
            Read-only, or the write failed (nothing is written).
        """
        return self.add_many(
            [
                MotionEntry(
                    stereotype=stereotype,
                    task=task,
                    frame=frame,
                    reference=reference,
                    robot=robot,
                    sources=sources,
                )
            ]
        )[0]

    def add_many(self, entries: Iterable[MotionEntry]) -> builtins.list[int]:
        """Store several stereotypes in one transaction: all of them, or none.

        Each entry holds the arguments of :meth:`add` (``stereotype``, ``task``,
        ``frame``, ``reference``, optional ``robot`` and ``sources``). Every entry is
        checked before anything is written. Returns the ids, in order.
        """
        rows = []
        for i, entry in enumerate(entries):
            if not isinstance(entry, Mapping):
                raise UsageError(f"entry {i}: expected a mapping of add()'s arguments")
            unknown = set(entry) - {"stereotype", "task", "frame", "reference", "robot", "sources"}
            if unknown:
                raise UsageError(f"entry {i}: unknown keys {sorted(unknown)}")
            missing = [k for k in ("stereotype", "task", "frame", "reference") if k not in entry]
            if missing:
                raise UsageError(f"entry {i}: missing {', '.join(missing)}")
            rows.append(
                _encode(
                    entry["stereotype"],
                    task=entry["task"],
                    frame=entry["frame"],
                    reference=entry["reference"],
                    robot=entry.get("robot", ""),
                    sources=entry.get("sources", ()),
                    created=None,
                    where=f"entry {i}",
                )
            )
        return self._insert(rows)

    def _insert(self, rows: Sequence[_Row]) -> builtins.list[int]:
        ids = []
        with self._writing() as conn:
            for r in rows:
                cursor = conn.execute(
                    _INSERT,
                    (
                        r.task,
                        r.frame,
                        r.reference,
                        r.robot,
                        r.delta,
                        *r.start,
                        *r.end,
                        r.n_points,
                        r.n_members,
                        r.method,
                        r.success_rate,
                        r.created,
                        r.sources,
                        r.info,
                        *r.blobs,
                    ),
                )
                ids.append(int(cursor.lastrowid or 0))
        return ids

    def add_posture(self, joints: npt.ArrayLike, *, robot: str = "", workcell: str = "") -> int:
        """Remember a goal configuration of a planned path (one transaction); its id.

        The posture memory of :class:`robomem.plan.MemoryPlanner`, kept per ``robot`` and
        ``workcell`` (``""`` for any): the postures that workcell let the arm use.

        Raises
        ------
        UsageError
            ``joints`` not a non-empty 1-D array of finite numbers, or a key not a string.
        StoreError
            Read-only, or the write failed (nothing is written).
        """
        q = np.asarray(joints, dtype=np.float64)
        if q.ndim != 1 or q.size == 0 or not np.all(np.isfinite(q)):
            raise UsageError(f"a posture must be finite joint values, got shape {q.shape}")
        robot = _key_text(robot, "robot", empty=True)
        workcell = _key_text(workcell, "workcell", empty=True)
        with self._writing() as conn:
            cursor = conn.execute(
                "INSERT INTO postures (robot, workcell, n_joints, joints, created) "
                "VALUES (?, ?, ?, ?, ?)",
                (robot, workcell, int(q.size), _blob(q), _iso(_now())),
            )
            return int(cursor.lastrowid or 0)

    def postures(
        self, *, robot: str = "", workcell: str = "", limit: int | None = None
    ) -> builtins.list[FloatArray]:
        """The postures remembered for ``robot`` and ``workcell``, the latest first (at
        most ``limit``)."""
        robot = _key_text(robot, "robot", empty=True)
        workcell = _key_text(workcell, "workcell", empty=True)
        if self.schema_version < 2:  # a read-only KB from before the posture memory
            return []
        rows = self._latest(
            "SELECT n_joints, joints FROM postures WHERE robot = ? AND workcell = ? "
            "ORDER BY id DESC",
            (robot, workcell),
            limit,
        )
        out = []
        for n, blob in rows:
            q = np.frombuffer(blob, dtype="<f8")
            if q.size != n:
                raise self._fail(f"holds a posture of {q.size} values where {n} were written")
            out.append(q.astype(np.float64))
        return out

    def _latest(self, sql: str, args: tuple[Any, ...], limit: int | None) -> builtins.list[Any]:
        """The rows of ``sql`` (latest first), at most ``limit`` (an integer ≥ 1) of them."""
        if limit is not None:
            if isinstance(limit, bool) or not isinstance(limit, int) or limit < 1:
                raise UsageError(f"limit must be an integer >= 1, not {limit!r}")
            sql += " LIMIT ?"
            args += (limit,)
        with self._reading() as conn:
            return conn.execute(sql, args).fetchall()

    def add_joint_path(
        self, waypoints: npt.ArrayLike, *, robot: str = "", workcell: str = "", task: str = ""
    ) -> int:
        """Remember a joint path planned for ``task`` (one transaction); its id.

        The path memory of :class:`robomem.plan.MemoryPlanner`, kept per ``robot``,
        ``workcell`` and ``task`` (``""`` for any): waypoints joined by straight joint
        motions that were free in that workcell.

        Raises
        ------
        UsageError
            ``waypoints`` not an ``(m ≥ 2, n ≥ 1)`` array of finite numbers, or a key not
            a string.
        StoreError
            Read-only, or the write failed (nothing is written).
        """
        w = np.asarray(waypoints, dtype=np.float64)
        if w.ndim != 2 or w.shape[0] < 2 or w.shape[1] < 1 or not np.all(np.isfinite(w)):
            raise UsageError(
                f"a joint path must be at least 2 waypoints of finite joint values, got shape "
                f"{w.shape}"
            )
        robot = _key_text(robot, "robot", empty=True)
        workcell = _key_text(workcell, "workcell", empty=True)
        task = _key_text(task, "task", empty=True)
        with self._writing() as conn:
            cursor = conn.execute(
                "INSERT INTO joint_paths (robot, workcell, task, n_joints, n_waypoints, "
                "waypoints, created) VALUES (?, ?, ?, ?, ?, ?, ?)",
                (robot, workcell, task, int(w.shape[1]), int(w.shape[0]), _blob(w), _iso(_now())),
            )
            return int(cursor.lastrowid or 0)

    def joint_paths(
        self, *, robot: str = "", workcell: str = "", task: str = "", limit: int | None = None
    ) -> builtins.list[FloatArray]:
        """The joint paths remembered for ``robot``, ``workcell`` and ``task``, the latest
        first (at most ``limit``), each ``(n_waypoints, n_joints)``."""
        robot = _key_text(robot, "robot", empty=True)
        workcell = _key_text(workcell, "workcell", empty=True)
        task = _key_text(task, "task", empty=True)
        if self.schema_version < 3:  # a read-only KB from before the path memory
            return []
        rows = self._latest(
            "SELECT n_joints, n_waypoints, waypoints FROM joint_paths WHERE robot = ? AND "
            "workcell = ? AND task = ? ORDER BY id DESC",
            (robot, workcell, task),
            limit,
        )
        out = []
        for n, m, blob in rows:
            w = np.frombuffer(blob, dtype="<f8")
            if w.size != n * m:
                raise self._fail(
                    f"holds a joint path of {w.size} values where {m} × {n} were written"
                )
            out.append(w.astype(np.float64).reshape(m, n))
        return out

    def delete(self, id: int) -> None:
        """Remove the motion ``id`` (one transaction).

        Raises
        ------
        UsageError
            No motion has this id.
        """
        key = self._id(id)
        with self._writing() as conn:
            if conn.execute("DELETE FROM motions WHERE id = ?", (key,)).rowcount == 0:
                raise UsageError(f"{self.path} holds no motion with id {key}")

    @staticmethod
    def _id(value: Any) -> int:
        if isinstance(value, bool) or not isinstance(value, int | np.integer):
            raise UsageError(f"a motion id is an integer, not {value!r}")
        return int(value)

    # -- reading

    def __len__(self) -> int:
        with self._reading() as conn:
            return int(conn.execute("SELECT COUNT(*) FROM motions").fetchone()[0])

    def get(self, id: int) -> StoredMotion:
        """The motion ``id``, arrays and all.

        Raises
        ------
        UsageError
            No motion has this id.
        StoreError
            Its row cannot be decoded (names the file and the id).
        """
        key = self._id(id)
        found = self._load([key])
        if key not in found:
            raise UsageError(f"{self.path} holds no motion with id {key}")
        return found[key]

    def _load(self, ids: Sequence[int], *, refreshed: bool = False) -> dict[int, StoredMotion]:
        if not ids:
            return {}
        if not refreshed:  # (query has just looked)
            self._refresh()  # the cache holds only what the file holds now
        wanted = [int(i) for i in ids]
        missing = [i for i in wanted if i not in self._motions]
        if missing:
            marks = ", ".join("?" * len(missing))
            with self._reading() as conn:
                rows = conn.execute(
                    f"SELECT {_FULL_COLUMNS} FROM motions WHERE id IN ({marks})",  # noqa: S608
                    missing,
                ).fetchall()
            if len(self._motions) + len(rows) > _CACHED_MOTIONS:
                self._motions.clear()
            for row in rows:
                self._motions[int(row[0])] = self._decode(row)
        return {i: self._motions[i] for i in wanted if i in self._motions}

    def _decode(self, row: Sequence[Any]) -> StoredMotion:
        (mid, task, frame, reference, robot, n, created, sources, info, *blobs) = row
        where = f"motion {mid}"

        def array(blob: Any, name: str, width: int | None) -> FloatArray:
            size = n * (width or 1)
            if not isinstance(blob, bytes) or len(blob) != 8 * size:
                got = len(blob) if isinstance(blob, bytes) else type(blob).__name__
                raise self._fail(
                    f"{where}: the column {name!r} holds {got} bytes, expected {8 * size} "
                    f"({n} points)"
                )
            # Read-only views of the row's bytes (a copy only on big-endian machines).
            out = np.frombuffer(blob, dtype="<f8").astype(np.float64, copy=False)
            out.flags.writeable = False
            return out.reshape(n, width) if width else out

        try:
            meta = json.loads(info)
            source_list = json.loads(sources)
            when = datetime.fromisoformat(created)
        except (TypeError, ValueError) as exc:
            raise self._fail(f"{where}: its info, sources or created cannot be read", exc) from exc
        if not isinstance(meta, dict) or not isinstance(source_list, list):
            raise self._fail(f"{where}: its info must be a JSON object, sources an array")
        times, positions, quats, std, radius = blobs
        t = array(times, "times", None)
        if n > 1 and not np.all(t[1:] > t[:-1]):
            raise self._fail(f"{where}: its times are not strictly increasing")
        try:
            # The arrays are read-only views of the row's bytes, of the lengths checked
            # above: a stereotype of them needs no copy and no second check.
            st = Stereotype._trusted(
                times=t,
                positions=array(positions, "positions", 3),
                orientations=None if quats is None else array(quats, "orientations", 4),
                std=array(std, "std", 3),
                tube_radius=array(radius, "tube_radius", None),
                coverage=float(meta["coverage"]),
                member_ids=tuple(str(m) for m in meta["member_ids"]),
                method=str(meta["method"]),
                params=MappingProxyType(dict(meta["params"])),
                success_rate=meta["success_rate"],
                frame=str(meta["frame"]),
                reference=str(meta["reference"]),
                processing=tuple(dict(p) for p in meta["processing"]),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise self._fail(f"{where}: its info is incomplete", exc) from exc
        return StoredMotion(
            id=int(mid),
            task=task,
            frame=frame,
            reference=reference,
            robot=robot,
            stereotype=st,
            sources=tuple(str(s) for s in source_list),
            created=when,
        )

    def list(
        self,
        task: str | None = None,
        frame: str | None = None,
        reference: str | None = None,
        robot: str | None = None,
    ) -> builtins.list[MotionSummary]:
        """Summaries of the stored motions (no arrays read), by id; ``None`` matches any."""
        where, args = [], []
        for name, value in (
            ("task", task),
            ("frame", frame),
            ("reference", reference),
            ("robot", robot),
        ):
            if value is not None:
                where.append(f"{name} = ?")
                args.append(_key_text(value, name, empty=True))
        clause = f" WHERE {' AND '.join(where)}" if where else ""
        with self._reading() as conn:
            rows = conn.execute(
                f"SELECT {_SUMMARY_COLUMNS} FROM motions{clause} ORDER BY id",  # noqa: S608
                args,
            ).fetchall()
        return [
            MotionSummary(
                id=int(r[0]),
                task=r[1],
                frame=r[2],
                reference=r[3],
                robot=r[4],
                delta=float(r[5]),
                start=(float(r[6]), float(r[7]), float(r[8])),
                end=(float(r[9]), float(r[10]), float(r[11])),
                n_points=int(r[12]),
                n_members=int(r[13]),
                method=r[14],
                success_rate=None if r[15] is None else float(r[15]),
                created=datetime.fromisoformat(r[16]),
            )
            for r in rows
        ]

    def keys(self) -> dict[tuple[str, str, str, str], int]:
        """Every key ``(task, frame, reference, robot)`` with how many motions it holds."""
        self._refresh()
        if self._keys is None:
            with self._reading() as conn:
                rows = conn.execute(
                    "SELECT task, frame, reference, robot, COUNT(*) FROM motions "
                    "GROUP BY task, frame, reference, robot ORDER BY task, frame, reference, robot"
                ).fetchall()
            self._keys = {(r[0], r[1], r[2], r[3]): int(r[4]) for r in rows}
        return dict(self._keys)

    # -- the query

    def _key_indices(self, task: str, frame: str) -> dict[tuple[str, str], _KeyIndex]:
        cached = self._indices.get((task, frame))
        if cached is not None:
            return cached
        with self._reading() as conn:
            rows = conn.execute(
                "SELECT reference, robot, id, delta, start_x, start_y, start_z, "
                "end_x, end_y, end_z FROM motions WHERE task = ? AND frame = ? "
                "ORDER BY reference, robot, delta, id",
                (task, frame),
            ).fetchall()
        groups: dict[tuple[str, str], builtins.list[Any]] = defaultdict(builtins.list)
        for r in rows:
            groups[(r[0], r[1])].append(r[2:])
        out = {}
        for key, items in groups.items():
            numbers = np.array(items, dtype=np.float64)
            out[key] = _KeyIndex(
                delta=np.ascontiguousarray(numbers[:, 1]),
                ids=np.array([i[0] for i in items], dtype=np.int64),
                points=np.ascontiguousarray(numbers[:, 2:8].T),
            )
        self._indices[(task, frame)] = out
        return out

    def _unknown(self, task: str, frame: str, reference: str | None, robot: str | None) -> str:
        keys = self.keys()
        if not keys:
            return f"{self.path} holds no motion at all"
        tasks = sorted({k[0] for k in keys})
        if task not in tasks:
            return f"no motion of task {task!r} is stored; known tasks: {', '.join(tasks)}"
        of_task = [k for k in keys if k[0] == task]
        described = ", ".join(
            f"{f} in {r}" + (f" (robot {b!r})" if b else "") for _, f, r, b in sorted(of_task)
        )
        asked = f"frame {frame!r}"
        if reference is not None:
            asked += f" in {reference!r}"
        if robot is not None:
            asked += f" (robot {robot!r})"
        return f"no motion of task {task!r} is stored for {asked}; known for {task}: {described}"

    def query(
        self,
        start: npt.ArrayLike,
        goal: npt.ArrayLike,
        *,
        task: str,
        frame: str,
        reference: str | None = None,
        robot: str | None = None,
        eps_delta: float = 0.05,
        limit: int = 5,
    ) -> builtins.list[Candidate]:
        """The stored motions that best fit a move from ``start`` to ``goal``.

        Parameters
        ----------
        start, goal : array_like of shape (3,)
            Where the motion should start and end, in the reference frame.
        task, frame : str
            The key to search under.
        reference, robot : str, optional
            Also match these (``None``: any).
        eps_delta : float
            The tolerance on ``|Δ − Δ'|`` (metres, ``≥ 0``).
        limit : int
            At most this many candidates (``≥ 1``).

        Returns
        -------
        list of Candidate
            Best first (see the module docstring for the score and the tie rule);
            empty when no stored motion covers about the same distance.

        Raises
        ------
        UsageError
            Non-finite or malformed coordinates, a bad ``eps_delta`` or ``limit``.
        UnknownKeyError
            Nothing is stored under the key (the message lists what is).
        """
        s = check_point(start, "start")
        g = check_point(goal, "goal")
        task = _key_text(task, "task")
        frame = _key_text(frame, "frame")
        if reference is not None:
            reference = _key_text(reference, "reference", empty=True)
        if robot is not None:
            robot = _key_text(robot, "robot", empty=True)
        eps = float(eps_delta)
        if not (math.isfinite(eps) and eps >= 0):
            raise UsageError(f"eps_delta must be a finite number >= 0, not {eps_delta!r}")
        if isinstance(limit, bool) or not isinstance(limit, int) or limit < 1:
            raise UsageError(f"limit must be an integer >= 1, not {limit!r}")
        dx, dy, dz = float(g[0] - s[0]), float(g[1] - s[1]), float(g[2] - s[2])
        given = math.sqrt((dx * dx + dy * dy) + dz * dz)  # _norm3's order, in floats
        for _ in range(5):
            self._refresh()
            groups = [
                index
                for (ref, rob), index in self._key_indices(task, frame).items()
                if (reference is None or ref == reference) and (robot is None or rob == robot)
            ]
            if not groups:
                raise UnknownKeyError(self._unknown(task, frame, reference, robot))
            chosen = _rank(groups, s, g, given, eps, limit)
            motions = self._load([row[0] for row in chosen], refreshed=True)
            if len(motions) == len(chosen):
                return [
                    Candidate(
                        motion=motions[i],
                        score=score,
                        delta=d,
                        delta_difference=dd,
                        start_distance=sd,
                        end_distance=ed,
                    )
                    for i, score, d, dd, sd, ed in chosen
                ]
            self._invalidate()  # deleted meanwhile by another process: look again
        raise self._fail("changed under every one of 5 attempts to query it")  # pragma: no cover

    # -- JSON

    def export_json(self, path: str | os.PathLike[str]) -> int:
        """Write every motion to a JSON file (atomically); return how many.

        The file is written to a hidden temporary file beside ``path``, flushed to disk
        and renamed into place: a reader sees the old file or the new, never part of
        one. Motions are in id order, one a line.
        """
        target = Path(path)
        temp = target.with_name(f".{target.name}.{uuid.uuid4().hex[:8]}.tmp")
        count = 0
        try:
            with self._reading(snapshot=True) as conn, temp.open("x", encoding="utf-8") as out:
                header = _dumps({"format": KB_FORMAT, "version": EXPORT_VERSION})
                out.write(header[:-1] + ',"motions":[')
                cursor = conn.execute(f"SELECT {_FULL_COLUMNS} FROM motions ORDER BY id")  # noqa: S608
                for row in cursor:
                    record = export_record(self._decode(row))
                    out.write(("\n" if count == 0 else ",\n") + _dumps(record))
                    count += 1
                out.write("\n]}\n")
                out.flush()
                os.fsync(out.fileno())
            os.replace(temp, target)  # noqa: PTH105  (the one call that must be atomic)
        except OSError as exc:
            raise StoreError(f"cannot write {target}: {exc}") from exc
        finally:
            temp.unlink(missing_ok=True)
        return count

    def export_records(self) -> Iterator[dict[str, Any]]:
        """Every motion as :meth:`export_json` writes it (:func:`export_record`), in id
        order, from one read transaction (a consistent snapshot)."""
        with self._reading(snapshot=True) as conn:
            cursor = conn.execute(f"SELECT {_FULL_COLUMNS} FROM motions ORDER BY id")  # noqa: S608
            for row in cursor:
                yield export_record(self._decode(row))

    def import_json(self, path: str | os.PathLike[str]) -> builtins.list[int]:
        """Add every motion of a JSON file that :meth:`export_json` wrote (one
        transaction); return their new ids, in file order.

        Raises
        ------
        SourceNotFoundError
            No such file.
        FormatError
            Not JSON (names the line and column), or not a motion KB export, or of a
            newer version.
        RecordError
            An element is missing or invalid: the error's ``location`` is its JSON
            path, e.g. ``$.motions[3].stereotype.positions[17][2]``. Nothing is written.
        """
        if self.readonly:
            raise self._fail("is open read-only")
        source = str(path)
        rows = _parse_export(Path(path), source)
        return self._insert(rows)


def export_record(motion: StoredMotion) -> dict[str, Any]:
    """One motion as :meth:`MotionKB.export_json` writes it: its key, creation time,
    sources and ``stereotype`` (:meth:`~robomem.average.Stereotype.to_dict`)."""
    return {
        "id": motion.id,
        "task": motion.task,
        "frame": motion.frame,
        "reference": motion.reference,
        "robot": motion.robot,
        "created": _iso(motion.created),
        "sources": list(motion.sources),
        "stereotype": motion.stereotype.to_dict(),
    }


def check_point(value: npt.ArrayLike, name: str) -> FloatArray:
    """``value`` as a finite float64 point of shape (3,); else a UsageError naming it."""
    # already checked (recall checks, then query and adapt again): no copy, no numpy call
    if (
        type(value) is np.ndarray
        and value.dtype == np.float64
        and value.shape == (3,)
        and math.isfinite(value[0])
        and math.isfinite(value[1])
        and math.isfinite(value[2])
    ):
        return value
    try:
        p = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise UsageError(f"{name} must be 3 numbers (x, y, z), not {value!r}") from None
    if p.shape != (3,):
        raise UsageError(f"{name} must be 3 numbers (x, y, z), got shape {p.shape}")
    if not np.isfinite(p).all():
        raise UsageError(f"{name} must be finite, got {p.tolist()}")
    return p


def _rank(
    groups: Sequence[_KeyIndex],
    s: FloatArray,
    g: FloatArray,
    given: float,
    eps: float,
    limit: int,
) -> builtins.list[tuple[int, float, float, float, float, float]]:
    """The ``limit`` best candidates of ``groups``, best first: ``(id, score, Δ',
    |Δ − Δ'|, start distance, end distance)``.

    Each group's window (bisected a little wider than ``eps``, then the exact test) is
    ranked by the core (``robomem_core::recall::rank``, one pass in Rust); the groups'
    best are then merged by the same order: score, then ``|Δ − Δ'|``, then id.
    """
    start, goal = (float(s[0]), float(s[1]), float(s[2])), (float(g[0]), float(g[1]), float(g[2]))
    found = []
    for index in groups:
        found += _core.recall_rank(
            index.delta, index.ids, index.points, start, goal, given, eps, limit
        )
    if len(groups) > 1:
        found.sort(key=lambda row: (row[1], row[3], row[0]))
    return found[:limit]


# --- JSON import -------------------------------------------------------------------------


def _reject_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number")


def _parse_export(path: Path, source: str) -> builtins.list[_Row]:
    if not path.is_file():
        raise SourceNotFoundError("no such JSON file", source=source)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise FormatError(f"not UTF-8 text ({exc})", source=source) from exc
    except OSError as exc:
        raise FormatError(f"cannot be read ({exc})", source=source) from exc
    try:
        data = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as exc:
        raise FormatError(
            f"not valid JSON: {exc.msg}",
            source=source,
            location=f"line {exc.lineno}, column {exc.colno}",
        ) from exc
    except ValueError as exc:  # NaN, Infinity
        raise FormatError(f"not valid JSON: {exc}", source=source) from exc
    if not isinstance(data, dict):
        raise FormatError(
            f"expected a JSON object with format {KB_FORMAT!r}", source=source, location="$"
        )
    if data.get("format") != KB_FORMAT:
        raise FormatError(
            f"not a motion KB export (format is {data.get('format')!r}, expected {KB_FORMAT!r})",
            source=source,
            location="$.format",
        )
    version = data.get("version")
    if type(version) is not int or version < 1:
        raise FormatError(
            f"expected a positive integer version, got {version!r}",
            source=source,
            location="$.version",
        )
    if version > EXPORT_VERSION:
        raise FormatError(
            f"written by a newer robomem (version {version}; this reads {EXPORT_VERSION})",
            source=source,
            location="$.version",
        )
    motions = data.get("motions")
    if not isinstance(motions, list):
        raise RecordError("expected an array of motions", source=source, location="$.motions")
    rows = []
    keys = {"id", "task", "frame", "reference", "robot", "created", "sources", "stereotype"}
    for i, item in enumerate(motions):
        at = f"$.motions[{i}]"

        def fail(where: str, message: str) -> RecordError:
            return RecordError(message, source=source, location=where)

        if not isinstance(item, dict):
            raise fail(at, f"expected a JSON object, got {type(item).__name__}")
        for key in ("task", "frame", "reference", "stereotype"):
            if key not in item:
                raise fail(at, f"the motion has no {key!r}")
        unknown = sorted(set(item) - keys)
        if unknown:
            raise fail(f"{at}.{unknown[0]}", f"unknown key (expected {', '.join(sorted(keys))})")
        for key, may_be_empty in (("task", False), ("frame", False), ("reference", False)):
            value = item[key]
            if not isinstance(value, str) or (not value and not may_be_empty):
                raise fail(f"{at}.{key}", f"expected a non-empty string, got {value!r}")
        robot = item.get("robot", "")
        if not isinstance(robot, str):
            raise fail(f"{at}.robot", f"expected a string, got {robot!r}")
        sources = item.get("sources", [])
        if not isinstance(sources, list):
            raise fail(f"{at}.sources", "expected an array of strings")
        for j, s in enumerate(sources):
            if not isinstance(s, str):
                raise fail(f"{at}.sources[{j}]", f"expected a string, got {s!r}")
        created: datetime | None = None
        if "created" in item:
            try:
                created = datetime.fromisoformat(item["created"])
            except (TypeError, ValueError):
                raise fail(
                    f"{at}.created", f"expected an ISO 8601 time, got {item['created']!r}"
                ) from None
            if created.tzinfo is None:
                raise fail(f"{at}.created", "expected a time with its UTC offset")
        if "id" in item and type(item["id"]) is not int:
            raise fail(f"{at}.id", f"expected an integer, got {item['id']!r}")
        st = Stereotype.from_dict(item["stereotype"], source=source, location=f"{at}.stereotype")
        try:
            rows.append(
                _encode(
                    st,
                    task=item["task"],
                    frame=item["frame"],
                    reference=item["reference"],
                    robot=robot,
                    sources=sources,
                    created=created,
                    where=at,
                )
            )
        except UsageError as exc:
            raise fail(f"{at}.stereotype", str(exc).removeprefix(f"{at}: ")) from None
    return rows


# --- learning ----------------------------------------------------------------------------


def task_kind(trajectory: Trajectory) -> str:
    """The task kind of an episode: ``meta["context"]`` (CRAM's ``taskContext``, e.g.
    ``GRASP``) when it is a non-empty string, else ``meta["task_type"]``, else ``""``."""
    for key in ("context", "task_type"):
        value = trajectory.meta.get(key)
        if isinstance(value, str) and value:
            return value
    return ""


@dataclass(frozen=True)
class LearnedGroup:
    """What :func:`learn` did with one group of episodes (one task kind, frame, reference).

    Attributes
    ----------
    task, frame, reference : str
        The group's key.
    episodes : int
        Its episodes.
    clusters : int
        How many clusters were found (each became one stored motion).
    noise : int
        Episodes in no cluster: each stored as a motion of its own when ``noise="keep"``
        (then ``singles == noise``), else not learned from.
    stored : tuple of int
        The ids of the stored motions: the clusters' in cluster order, then the
        one-member motions.
    skipped : str or None
        Why nothing was stored from the group, or None.
    singles : int
        How many of ``stored`` are motions of one episode.
    min_cluster_size : int
        The one used (given, or :func:`robomem.cluster.auto_min_cluster_size`).
    """

    task: str
    frame: str
    reference: str
    episodes: int
    clusters: int
    noise: int
    stored: tuple[int, ...]
    skipped: str | None = None
    singles: int = 0
    min_cluster_size: int = 0


@dataclass(frozen=True)
class LearnReport:
    """The outcome of :func:`learn`: one entry a group, and the episodes left out."""

    groups: tuple[LearnedGroup, ...]
    ignored: Mapping[str, int] = field(default_factory=dict)

    @property
    def stored(self) -> tuple[int, ...]:
        """Every id stored, in order."""
        return tuple(i for g in self.groups for i in g.stored)


Clusterer = Literal["hdbscan", "dbscan"]
OutcomeFilter = Literal["succeeded", "failed", "unknown", "any"]


NoisePolicy = Literal["keep", "drop"]


def check_clustering(
    clusterer: object,
    min_cluster_size: object,
    tolerance: object = 0.0,
    noise: object = "keep",
) -> None:
    """Raise :class:`~robomem.errors.UsageError` unless ``clusterer`` is ``"hdbscan"`` or
    ``"dbscan"``, ``min_cluster_size`` None or an integer of at least 2, ``tolerance`` a
    number of at least 0 and ``noise`` ``"keep"`` or ``"drop"``."""
    if min_cluster_size is not None:
        if isinstance(min_cluster_size, bool) or not isinstance(min_cluster_size, int):
            raise UsageError(f"min_cluster_size must be an integer >= 2, not {min_cluster_size!r}")
        if min_cluster_size < 2:
            raise UsageError(f"min_cluster_size must be an integer >= 2, not {min_cluster_size}")
    if clusterer not in ("hdbscan", "dbscan"):
        raise UsageError(f"clusterer must be 'hdbscan' or 'dbscan', not {clusterer!r}")
    if (
        isinstance(tolerance, bool)
        or not isinstance(tolerance, int | float)
        or not math.isfinite(tolerance)
        or tolerance < 0
    ):
        raise UsageError(f"tolerance must be a finite number >= 0 (metres), not {tolerance!r}")
    if noise not in ("keep", "drop"):
        raise UsageError(f"noise must be 'keep' or 'drop', not {noise!r}")


def group_episodes(
    episodes: str | os.PathLike[str] | Iterable[Trajectory],
    *,
    task: str | None = None,
    frame: str | None = None,
    reference: str | None = None,
    outcome: OutcomeFilter = "any",
) -> tuple[dict[tuple[str, str, str], list[Trajectory]], dict[str, int]]:
    """Episodes grouped by (task kind, frame, reference), and those left out by reason.

    Parameters
    ----------
    episodes : path-like or iterable of Trajectory
        An episode store folder (read with the frame and reference as filters) or
        trajectories.
    task, frame, reference : str, optional
        Only episodes of this task kind (:func:`task_kind`), frame and reference.
    outcome : {"succeeded", "failed", "unknown", "any"}
        Only episodes of this outcome (:func:`robomem.model.outcome_label` of their
        meta: ``"unknown"`` when it records none, e.g. episodes cut by time windows).

    Returns
    -------
    groups : dict of (str, str, str) to list of Trajectory
        In input order within a group.
    ignored : dict of str to int
        Reason → episodes left out (another frame or reference, task kind or outcome,
        ``"outcome unknown"`` apart from the other outcomes, or no task kind, frame or
        reference to group by).

    Raises
    ------
    UsageError
        If an item is not a Trajectory.
    """
    from robomem.io.store import iter_episodes
    from robomem.model import outcome_label

    if isinstance(episodes, str | os.PathLike):
        where: dict[str, str] = {}
        if frame is not None:
            where["frame"] = frame
        if reference is not None:
            where["reference"] = reference
        source: Iterable[Trajectory] = iter_episodes(episodes, where=where)
    else:
        source = episodes
    groups: dict[tuple[str, str, str], list[Trajectory]] = defaultdict(list)
    ignored: dict[str, int] = defaultdict(int)
    for i, traj in enumerate(source):
        if not isinstance(traj, Trajectory):
            raise UsageError(f"episode {i} is a {type(traj).__name__}, not a Trajectory")
        kind = task_kind(traj)
        if (frame is not None and traj.frame != frame) or (
            reference is not None and traj.reference != reference
        ):
            ignored["other frame or reference"] += 1
        elif task is not None and kind != task:
            ignored["other task kind"] += 1
        elif outcome != "any" and (label := outcome_label(traj.meta)) != outcome:
            ignored["outcome unknown" if label == "unknown" else f"outcome not {outcome}"] += 1
        elif not kind or not traj.frame or not traj.reference:
            ignored["no task kind, frame or reference"] += 1
        else:
            groups[(kind, traj.frame, traj.reference)].append(traj)
    return dict(groups), dict(ignored)


def learn(
    episodes: str | os.PathLike[str] | Iterable[Trajectory],
    kb: MotionKB,
    *,
    task: str | None = None,
    frame: str | None = None,
    reference: str | None = None,
    robot: str = "",
    method: Literal["union", "stretch", "dba", "warp", "curve"] | None = None,
    clusterer: Clusterer = "hdbscan",
    min_cluster_size: int | None = None,
    tolerance: float = 0.01,
    noise: NoisePolicy = "keep",
    outcome: OutcomeFilter = "succeeded",
    on_stored: Callable[[StoredMotion, int, int], None] | None = None,
    on_group: Callable[[LearnedGroup], None] | None = None,
    on_groups: Callable[[int], None] | None = None,
    client: Client | None = None,
) -> LearnReport:
    """Learn stereotypes from episodes into ``kb``.

    The episodes (an episode store folder, or trajectories) of the chosen ``outcome``
    are grouped by task kind (:func:`task_kind`), frame and reference, and each group is
    clustered by DTW shape with :func:`robomem.cluster.cluster_motions`: ``"hdbscan"``
    (the best label-free default of ``docs/benchmarks.md``) or ``"dbscan"`` at
    :func:`~robomem.cluster.suggest_eps`, then episodes that are the same motion (at
    most ``tolerance`` metres apart, root mean square along their alignment) joined in
    one cluster. Each cluster is averaged (:func:`robomem.average.stereotype` with
    ``method``, by default :data:`robomem.average.DEFAULT_METHOD`) and stored with the
    members' ``meta["sources"]`` as its sources, a group's motions in one transaction
    (a learn stopped in the middle leaves whole groups, never part of one). Episodes in no
    cluster are, with ``noise="keep"`` (the default), stored as motions of one member
    each (``n_members == 1`` in :meth:`MotionKB.list`): a robot's first successes are
    worth recalling before any of them repeats. Callbacks (for progress):
    ``on_groups(number of groups)`` once the episodes are read,
    ``on_stored(motion, cluster label or -1 for a one-member motion, member count)``
    for each motion once its group is committed, and ``on_group(LearnedGroup)`` after
    each group.

    Parameters
    ----------
    task, frame, reference : str, optional
        Only episodes of this task kind, frame, reference.
    robot : str
        The robot key to store under.
    min_cluster_size : int, optional
        The fewest episodes of a cluster (at least 2); by default
        :func:`robomem.cluster.auto_min_cluster_size` of the group's size (2 below 30
        episodes, up to 5 from 50).
    tolerance : float
        Episodes this close (metres, RMS along the DTW alignment) are one motion.
    noise : {"keep", "drop"}
        What becomes of episodes in no cluster.
    outcome : {"succeeded", "failed", "unknown", "any"}
        Which episodes to learn from, by outcome (:func:`group_episodes`; ``"any"``:
        all). Episodes of an unknown outcome left out are counted as ``"outcome
        unknown"``.
    client : distributed.Client, optional
        Run on this Dask cluster (the ``dask`` extra): each group's DTW matrix in blocks
        on the workers (:func:`robomem.distributed.cdist_dtw`, the same matrix), and the
        averaging of each of its clusters as a task; the clustering and every write to
        ``kb`` stay in this process. The same motions are stored, in the same order.

    Returns
    -------
    LearnReport
        Per group: episodes, clusters, noise, the stored ids (and why nothing was stored,
        if so); the episodes left out by reason.
    """
    from robomem.average import DEFAULT_METHOD, stereotype
    from robomem.cluster import cluster_motions

    check_clustering(clusterer, min_cluster_size, tolerance, noise)
    if outcome not in ("succeeded", "failed", "unknown", "any"):
        raise UsageError(
            f"outcome must be 'succeeded', 'failed', 'unknown' or 'any', not {outcome!r}"
        )
    robot = _key_text(robot, "robot", empty=True)
    groups, ignored = group_episodes(
        episodes, task=task, frame=frame, reference=reference, outcome=outcome
    )
    if on_groups is not None:
        on_groups(len(groups))

    chosen_method = DEFAULT_METHOD if method is None else method

    def averaged(sets: Sequence[Sequence[Trajectory]]) -> builtins.list[Stereotype]:
        if client is None:
            return [stereotype(chosen, chosen_method) for chosen in sets]
        from robomem.distributed import on_worker

        cluster: Any = client  # distributed's API is untyped
        futures = [
            cluster.submit(on_worker, stereotype, c, chosen_method, pure=False) for c in sets
        ]
        try:
            return builtins.list(cluster.gather(futures))
        finally:
            cluster.cancel(futures)

    def store(
        sets: Sequence[Sequence[Trajectory]], key: tuple[str, str, str], marks: Sequence[int]
    ) -> builtins.list[int]:
        """A group's motions in one transaction (all of them or none), then reported."""
        kind, fr, ref = key
        entries: builtins.list[MotionEntry] = []
        for st, chosen in zip(averaged(sets), sets, strict=True):
            sources: dict[str, None] = {}
            for m in chosen:
                for s in m.meta.get("sources", ()) or ():
                    if isinstance(s, str):
                        sources[s] = None
            entries.append(
                MotionEntry(
                    stereotype=st,
                    task=kind,
                    frame=fr,
                    reference=ref,
                    robot=robot,
                    sources=builtins.list(sources),
                )
            )
        ids = kb.add_many(entries) if entries else []
        if on_stored is not None:
            for new_id, chosen, label in zip(ids, sets, marks, strict=True):
                on_stored(kb.get(new_id), label, len(chosen))
        return ids

    report = []
    for key, members in sorted(groups.items()):
        found = cluster_motions(
            members,
            clusterer=clusterer,
            min_cluster_size=min_cluster_size,
            tolerance=tolerance,
            client=client,
        )
        labels = found.labels.tolist()
        clusters = [
            [m for m, k in zip(members, labels, strict=True) if k == label]
            for label in range(found.n_clusters)
        ]
        alone = [[m] for m, k in zip(members, labels, strict=True) if k < 0]
        sets = clusters + (alone if noise == "keep" else [])
        marks = [*range(found.n_clusters), *([-1] * (len(sets) - found.n_clusters))]
        stored = store(sets, key, marks)
        singles = stored[found.n_clusters :]
        why = None
        if not stored:
            why = (
                f"no cluster of {found.min_cluster_size} or more among {len(members)} "
                f"episodes, and noise dropped"
            )
        group = LearnedGroup(
            *key,
            episodes=len(members),
            clusters=found.n_clusters,
            noise=found.n_noise,
            stored=tuple(stored),
            skipped=why,
            singles=len(singles),
            min_cluster_size=found.min_cluster_size,
        )
        report.append(group)
        if on_group is not None:
            on_group(group)
    return LearnReport(groups=tuple(report), ignored=dict(ignored))
