"""The file of a motion KB: one SQLite connection to it, its transactions, and how it is
opened, checked and upgraded (``_Connection``, the base of :class:`~robomem.kb.MotionKB`).

**The file.** Journal mode WAL (one writer and any number of readers at once, in any
number of processes; a reader sees each write completely or not at all) and
``synchronous=FULL`` (a write that returned survives a crash of the process or of the
machine). Every write (:meth:`~robomem.kb.MotionKB.add`,
:meth:`~robomem.kb.MotionKB.add_many`, :meth:`~robomem.kb.MotionKB.delete`,
:meth:`~robomem.kb.MotionKB.import_json`) is one transaction: a process killed in the
middle of one leaves the file as it was before it. Writers wait up to ``timeout``
seconds for each other, then raise :class:`~robomem.errors.StoreBusyError` with nothing
written.

Opening a file runs the migrations from its version up to
:data:`~robomem.kb.schema.SCHEMA_VERSION` in one transaction (a new or empty file starts
at version 0); a file of a *newer* version, a file that is not SQLite, or a SQLite
database that is not a motion KB is a :class:`~robomem.errors.StoreError` naming it. A
read-only KB (``readonly=True``) never writes, so it must already be at this version, or
at an older one that lacks only steps not needed for reading (the ``postures`` table of
version 2 and the ``joint_paths`` of version 3: they read as empty). The version and the
steps are read from :mod:`robomem.kb.schema` when a file is opened.

The file's header is checked only while the process holds no connection to it: closing
any descriptor of a file drops the process's SQLite locks on it (see ``_open``).
"""

from __future__ import annotations

import builtins
import os
import sqlite3
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import robomem.kb.schema as schema
from robomem.errors import SourceNotFoundError, StoreBusyError, StoreError, UsageError
from robomem.kb.schema import KB_FORMAT, _migrate

_SQLITE_HEADER = b"SQLite format 3\x00"

_OPEN_FILES: dict[tuple[int, int], int] = {}
"""This process's open MotionKB connections, per file (device, inode): see ``_open``."""
_OPEN_FILES_LOCK = threading.Lock()


class _Connection:
    """One connection to a motion KB's file: opened (checked, upgraded), its reads and
    its write transactions, closed. :class:`~robomem.kb.MotionKB` is one; its caches are
    dropped by :meth:`_invalidate` after every write and when the file changed."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        readonly: bool,
        timeout: float,
        any_thread: bool,
    ) -> None:
        self.path = Path(path)
        self.readonly = bool(readonly)
        self._same_thread = not any_thread
        self._conn: sqlite3.Connection | None = None
        self._held: tuple[int, int] | None = None  # the file's id in _OPEN_FILES
        self._version: int | None = None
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
            if version > schema.SCHEMA_VERSION:
                raise self._fail(
                    f"is a motion KB of schema version {version}, newer than this robomem "
                    f"reads (version {schema.SCHEMA_VERSION}); upgrade robomem"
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
                lacking = [m for m in schema.MIGRATIONS if m.version > version]
                if version < schema.SCHEMA_VERSION and (
                    version == 0 or any(m.needed_to_read for m in lacking)
                ):
                    raise self._fail(
                        f"is a motion KB of schema version {version}; open it writable "
                        f"once to upgrade it to version {schema.SCHEMA_VERSION}"
                        if version
                        else "is empty, not a motion KB"
                    )
                conn.execute("PRAGMA query_only = ON")
            else:
                mode = conn.execute("PRAGMA journal_mode = WAL").fetchone()[0]
                if str(mode).lower() != "wal":  # pragma: no cover - e.g. a network filesystem
                    raise self._fail(f"cannot be put in WAL mode (journal mode {mode})")
                conn.execute("PRAGMA synchronous = FULL")
                if version < schema.SCHEMA_VERSION:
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
            if found > schema.SCHEMA_VERSION:
                raise self._fail(f"was upgraded to schema version {found} by a newer robomem")
            if found < schema.SCHEMA_VERSION:
                _migrate(conn, found, schema.SCHEMA_VERSION)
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
        """Forget what was read of the file (a subclass keeps its caches here)."""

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
