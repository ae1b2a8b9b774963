"""The motion KB itself: :class:`MotionKB`, which stores stereotypes under their keys,
lists, gets, deletes and queries them, exports and imports them as JSON, and keeps the
memory planner's postures and joint paths.

The file and its transactions are :mod:`robomem.kb.connection`'s, the rows
:mod:`robomem.kb.codec`'s, the ranking :mod:`robomem.kb.query`'s; a MotionKB keeps
the query's index per ``(task, frame)`` and the motions last decoded, until the file
changes.
"""

from __future__ import annotations

import builtins
import math
import os
import uuid
from collections import defaultdict
from collections.abc import Iterable, Iterator, Mapping, Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from robomem.errors import StoreError, UsageError
from robomem.kb.codec import (
    _FULL_COLUMNS,
    _INSERT,
    _SUMMARY_COLUMNS,
    _blob,
    _decode,
    _dumps,
    _encode,
    _key_text,
    _parse_export,
    _Row,
    export_record,
)
from robomem.kb.connection import _Connection
from robomem.kb.query import UnknownKeyError, _KeyIndex, _rank, check_point
from robomem.kb.schema import EXPORT_VERSION, KB_FORMAT, _iso, _now
from robomem.kb.values import Candidate, MotionEntry, MotionSummary, StoredMotion
from robomem.model import Stereotype

__all__ = ["MotionKB"]

FloatArray = npt.NDArray[np.float64]

_CACHED_MOTIONS = 1_024  # decoded motions a MotionKB keeps (then it starts afresh): ~14 MiB


class MotionKB(_Connection):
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
    thread or process; any number may read at once). See :mod:`robomem.kb.connection` for
    the file.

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
        self._indices: dict[tuple[str, str], dict[tuple[str, str], _KeyIndex]] = {}
        self._keys: dict[tuple[str, str, str, str], int] | None = None
        # Motions decoded, by id (their arrays are read-only), until the file changes:
        # a long-lived reader (a service) recalls the same few again and again.
        self._motions: dict[int, StoredMotion] = {}
        super().__init__(path, readonly=readonly, timeout=timeout, any_thread=any_thread)

    # -- life cycle

    def __enter__(self) -> MotionKB:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._conn is None else "read-only" if self.readonly else "open"
        return f"MotionKB({str(self.path)!r}, {state})"

    def _invalidate(self) -> None:
        self._indices.clear()
        self._keys = None
        self._motions.clear()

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
        found = {i: self._motions[i] for i in wanted if i in self._motions}
        missing = [i for i in wanted if i not in found]
        if missing:
            marks = ", ".join("?" * len(missing))
            with self._reading() as conn:
                rows = conn.execute(
                    f"SELECT {_FULL_COLUMNS} FROM motions WHERE id IN ({marks})",  # noqa: S608
                    missing,
                ).fetchall()
            # The cache starts afresh when full; what this call found stays in the answer.
            if len(self._motions) + len(rows) > _CACHED_MOTIONS:
                self._motions.clear()
            for row in rows:
                key = int(row[0])
                found[key] = self._decode(row)
                if len(self._motions) < _CACHED_MOTIONS:
                    self._motions[key] = found[key]
        return {i: found[i] for i in wanted if i in found}

    def _decode(self, row: Sequence[Any]) -> StoredMotion:
        return _decode(row, self._fail)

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
            Best first (see :mod:`robomem.kb.query` for the score and the tie rule);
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
