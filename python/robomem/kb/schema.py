"""The schema of a motion KB's file: its tables, its versions and the migrations
between them, and the names the file and its JSON export are known by.

**Schema** (``PRAGMA user_version`` is its version, :data:`SCHEMA_VERSION`):

=============== ====================================================================
table           content
=============== ====================================================================
``kb_info``     ``format`` = ``robomem-motion-kb``, ``created`` (ISO 8601, UTC)
``migrations``  one row per schema version applied: version, description, when
``motions``     one row per stereotype (its columns: :mod:`robomem.kb.codec`); index
                on ``(task, frame, reference, robot, delta)``
``postures``    (version 2) the posture memory of :mod:`robomem.plan.memory`: goal
                configurations of the paths planned, per ``robot`` and ``workcell``
                (``id``, ``robot``, ``workcell``, ``n_joints``, ``joints`` as a BLOB
                like a motion's arrays, ``created``)
``joint_paths`` (version 3) the path memory of :mod:`robomem.plan.memory`: joint paths
                planned and remembered, shortened offline, per ``robot``,
                ``workcell`` and ``task`` (``id``, the three keys, ``n_joints``,
                ``n_waypoints``, ``waypoints`` as a BLOB (n_waypoints × n_joints),
                ``created``)
=============== ====================================================================

A new version appends its step to :data:`MIGRATIONS` and raises :data:`SCHEMA_VERSION`;
opening a file (:mod:`robomem.kb.connection`) upgrades it. Times in the file are ISO
8601 text in UTC, to the microsecond (``_iso``).
"""

from __future__ import annotations

import sqlite3
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime

from robomem.errors import StoreError

__all__ = ["EXPORT_VERSION", "KB_FORMAT", "MIGRATIONS", "SCHEMA_VERSION", "Migration"]

KB_FORMAT = "robomem-motion-kb"
"""The ``format`` entry of ``kb_info`` and of exported JSON."""

SCHEMA_VERSION = 3
"""The schema version this module writes, and the newest it opens."""

EXPORT_VERSION = 1
"""The ``version`` of the JSON that :meth:`~robomem.kb.MotionKB.export_json` writes."""


def _now() -> datetime:
    return datetime.now(UTC)


def _iso(moment: datetime) -> str:
    return moment.astimezone(UTC).isoformat(timespec="microseconds")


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
