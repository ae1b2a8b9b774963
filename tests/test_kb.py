"""The motion KB: round trips, the file and its schema, JSON, and the query."""

from __future__ import annotations

import dataclasses
import json
import math
import sqlite3
import subprocess
import sys
import textwrap
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robomem.average import Stereotype, stereotype
from robomem.errors import FormatError, RecordError, SourceNotFoundError, StoreError, UsageError
from robomem.kb import MIGRATIONS, Migration, MotionKB, UnknownKeyError
from robomem.kb import connection as kb_connection
from robomem.kb import query as kb_query
from robomem.kb import schema as kb_schema


def make_stereotype(
    rng: np.random.Generator,
    n: int = 20,
    *,
    start: Any = None,
    end: Any = None,
    orientations: bool = True,
    method: str = "warp",
    frame: str = "",
    reference: str = "",
) -> Stereotype:
    """A stereotype with random values of every kind (a -0.0 among them)."""
    s = rng.normal(size=3) if start is None else np.asarray(start, dtype=np.float64)
    e = rng.normal(size=3) if end is None else np.asarray(end, dtype=np.float64)
    u = np.linspace(0.0, 1.0, n)[:, np.newaxis]
    positions = s + u * (e - s) + (u * (1 - u)) * rng.normal(size=(n, 3))
    if n > 2:
        positions[1, 1] = -0.0
    positions[0], positions[-1] = s, e
    q = rng.normal(size=(n, 4)) if orientations else None
    if q is not None:
        q /= np.linalg.norm(q, axis=1, keepdims=True)
    return Stereotype(
        times=np.cumsum(rng.uniform(0.01, 0.1, n)) - 0.01,
        positions=positions,
        orientations=q,
        std=rng.uniform(0, 0.01, (n, 3)),
        tube_radius=rng.uniform(0, 0.02, n),
        coverage=0.9,
        member_ids=tuple(f"task_{k}" for k in range(int(rng.integers(1, 6)))),
        method=method,
        params={
            "method": method,
            "history": [float(v) for v in rng.uniform(size=3)],
            "length": "medoid",
            "dim_weights": None,
            "nested": {"a": [1, 2, {"b": True}]},
        },
        success_rate=float(rng.choice([0.0, 0.5, 1.0])),
        frame=frame,
        reference=reference,
        processing=({"step": "smooth", "lam": 0.1, "max_deviation": 0.001},),
    )


def assert_same_stereotype(a: Stereotype, b: Stereotype) -> None:
    for name in ("times", "positions", "std", "tube_radius"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape and x.dtype == y.dtype == np.float64, name
        assert x.tobytes() == y.tobytes(), name  # bit for bit, -0.0 included
    if a.orientations is None:
        assert b.orientations is None
    else:
        assert b.orientations is not None
        assert a.orientations.tobytes() == b.orientations.tobytes()
    assert a.coverage == b.coverage
    assert a.member_ids == b.member_ids
    assert a.method == b.method
    assert dict(a.params) == dict(b.params)
    assert a.success_rate == b.success_rate
    assert (a.frame, a.reference) == (b.frame, b.reference)
    assert [dict(p) for p in a.processing] == [dict(p) for p in b.processing]


@pytest.fixture
def path(tmp_path: Path) -> Path:
    return tmp_path / "motions.sqlite"


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(7)


# --- round trips -----------------------------------------------------------------------


def test_stored_is_loaded_exactly(path: Path, rng: np.random.Generator) -> None:
    real = stereotype([rng.normal(size=(12, 3)) + k * 0.01 for k in range(4)], "warp", n_jobs=1)
    made = [make_stereotype(rng), make_stereotype(rng, 1, orientations=False), real]
    before = datetime.now(UTC)
    with MotionKB(path) as kb:
        ids = [
            kb.add(made[0], task="GRASP", frame="hand", reference="base", sources=["a.owl"]),
            kb.add(made[1], task="GRASP", frame="hand", reference="base", robot="pr2"),
            kb.add(real, task="PLACE", frame="tool", reference="map", sources=("x", "y")),
        ]
        assert ids == [1, 2, 3]
        assert len(kb) == 3
    with MotionKB(path, readonly=True) as kb:
        for i, original in zip(ids, made, strict=True):
            got = kb.get(i)
            assert got.id == i
            assert_same_stereotype(original, got.stereotype)
            assert before <= got.created <= datetime.now(UTC)
        first, second, third = (kb.get(i) for i in ids)
    assert (first.task, first.frame, first.reference, first.robot) == ("GRASP", "hand", "base", "")
    assert first.sources == ("a.owl",)
    assert second.robot == "pr2" and second.sources == ()
    assert (third.task, third.frame, third.reference, third.sources) == (
        "PLACE",
        "tool",
        "map",
        ("x", "y"),
    )


def test_list_summarises_without_arrays(path: Path, rng: np.random.Generator) -> None:
    with MotionKB(path) as kb:
        a = make_stereotype(rng, 5, start=[0, 0, 0], end=[3, 4, 0])
        kb.add(a, task="GRASP", frame="hand", reference="base")
        kb.add(make_stereotype(rng), task="GRASP", frame="hand", reference="base", robot="b")
        kb.add(make_stereotype(rng), task="PLACE", frame="hand", reference="base")
        everything = kb.list()
        assert [m.id for m in everything] == [1, 2, 3]
        s = everything[0]
        assert (s.delta, s.start, s.end) == (5.0, (0.0, 0.0, 0.0), (3.0, 4.0, 0.0))
        assert (s.n_points, s.n_members, s.method) == (5, len(a.member_ids), "warp")
        assert s.success_rate == a.success_rate
        assert [m.id for m in kb.list(task="GRASP")] == [1, 2]
        assert [m.id for m in kb.list(robot="")] == [1, 3]
        assert [m.id for m in kb.list(task="GRASP", robot="b")] == [2]
        assert kb.list(frame="nothing") == []
        assert kb.keys() == {
            ("GRASP", "hand", "base", ""): 1,
            ("GRASP", "hand", "base", "b"): 1,
            ("PLACE", "hand", "base", ""): 1,
        }


def test_delete(path: Path, rng: np.random.Generator) -> None:
    with MotionKB(path) as kb:
        ids = [kb.add(make_stereotype(rng), task="T", frame="f", reference="r") for _ in range(3)]
        kb.delete(ids[1])
        assert [m.id for m in kb.list()] == [ids[0], ids[2]]
        with pytest.raises(UsageError, match="no motion with id 2"):
            kb.get(ids[1])
        with pytest.raises(UsageError, match="no motion with id 2"):
            kb.delete(ids[1])
        # Ids are never reused.
        assert kb.add(make_stereotype(rng), task="T", frame="f", reference="r") == 4


def test_add_checks_everything_before_writing(path: Path, rng: np.random.Generator) -> None:
    good = make_stereotype(rng, frame="hand", reference="base")
    nan = make_stereotype(rng)
    std = nan.std.copy()
    std[3, 1] = np.nan
    nan = dataclasses.replace(nan, std=std)
    flat = Stereotype(
        np.arange(3.0), np.zeros((3, 2)), None, np.zeros((3, 2)), np.zeros(3), 0.9, (), "union"
    )
    odd = Stereotype(
        np.arange(2.0),
        np.zeros((2, 3)),
        None,
        np.zeros((2, 3)),
        np.zeros(2),
        0.9,
        (),
        "union",
        params={"thing": object()},
    )
    key = {"task": "T", "frame": "hand", "reference": "base"}
    with MotionKB(path) as kb:
        cases: list[tuple[dict[str, Any], str]] = [
            ({"stereotype": "no"}, "expected a Stereotype"),
            ({"stereotype": good, "task": ""}, "task must not be empty"),
            ({"stereotype": good, "frame": "elbow"}, "of frame 'hand', not 'elbow'"),
            ({"stereotype": good, "reference": "map"}, "in 'base', not 'map'"),
            ({"stereotype": good, "robot": 3}, "robot must be a string"),
            ({"stereotype": good, "sources": "a.owl"}, "sources must be a sequence"),
            ({"stereotype": nan}, "std holds NaN"),
            ({"stereotype": flat}, "3-D motions"),
            ({"stereotype": odd}, r"params\['thing'\] is of type object"),
        ]
        for change, message in cases:
            entry = {"stereotype": good, **key, **change}
            with pytest.raises(UsageError, match=message):
                kb.add_many([{"stereotype": good, **key}, entry])  # type: ignore[list-item]
        assert len(kb) == 0


def test_add_many_is_one_transaction(path: Path, rng: np.random.Generator) -> None:
    with MotionKB(path) as kb:
        kb.add(make_stereotype(rng), task="T", frame="hand", reference="base")
    # A trigger makes the database itself refuse the second row of the batch.
    with sqlite3.connect(path) as raw:
        raw.execute(
            "CREATE TRIGGER refuse BEFORE INSERT ON motions WHEN NEW.task = 'BAD' "
            "BEGIN SELECT RAISE(ABORT, 'refused'); END"
        )
    raw.close()
    with MotionKB(path) as kb:
        entries = [
            {"stereotype": make_stereotype(rng), "task": t, "frame": "hand", "reference": "base"}
            for t in ("OK", "BAD", "OK")
        ]
        with pytest.raises(StoreError, match="refused"):
            kb.add_many(entries)  # type: ignore[arg-type]
        assert [m.task for m in kb.list()] == ["T"]
        assert kb.add_many(entries[:1]) == [2]  # the failed batch took no id  # type: ignore[arg-type]


# --- the file ----------------------------------------------------------------------------


def test_schema_version_wal_and_migrations_table(path: Path) -> None:
    MotionKB(path).close()
    with sqlite3.connect(path) as raw:
        assert raw.execute("PRAGMA user_version").fetchone()[0] == kb_schema.SCHEMA_VERSION
        assert raw.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        versions = [r[0] for r in raw.execute("SELECT version FROM migrations")]
        assert versions == list(range(1, kb_schema.SCHEMA_VERSION + 1))
        fmt = raw.execute("SELECT value FROM kb_info WHERE key = 'format'").fetchone()[0]
        assert fmt == "robomem-motion-kb"
        plans = " ".join(
            str(r)
            for r in raw.execute(
                "EXPLAIN QUERY PLAN SELECT id FROM motions WHERE task = 'a' AND frame = 'b' "
                "AND reference = 'c' AND robot = '' AND delta BETWEEN 0.1 AND 0.2"
            )
        )
        assert "motions_by_key" in plans
    raw.close()


def test_an_older_schema_is_upgraded_when_opened(
    path: Path, rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch
) -> None:
    motion = make_stereotype(rng)
    with MotionKB(path) as kb:
        kb.add(motion, task="T", frame="hand", reference="base")

    def add_notes(conn: sqlite3.Connection) -> None:
        conn.execute("ALTER TABLE motions ADD COLUMN note TEXT NOT NULL DEFAULT ''")

    nxt = kb_schema.SCHEMA_VERSION + 1
    monkeypatch.setattr(kb_schema, "SCHEMA_VERSION", nxt)
    monkeypatch.setattr(kb_schema, "MIGRATIONS", (*MIGRATIONS, Migration(nxt, "notes", add_notes)))
    with pytest.raises(StoreError, match=f"open it writable once to upgrade it to version {nxt}"):
        MotionKB(path, readonly=True)
    with MotionKB(path) as kb:
        assert kb.schema_version == nxt
        assert_same_stereotype(kb.get(1).stereotype, motion)
    with sqlite3.connect(path) as raw:
        assert raw.execute("PRAGMA user_version").fetchone()[0] == nxt
        rows = raw.execute("SELECT version, description FROM migrations ORDER BY version")
        assert [tuple(r) for r in rows] == [
            *((m.version, m.description) for m in MIGRATIONS),
            (nxt, "notes"),
        ]
        assert raw.execute("SELECT note FROM motions").fetchone()[0] == ""
    raw.close()
    with MotionKB(path, readonly=True) as kb:
        assert len(kb) == 1


def test_a_version_1_file_gains_the_posture_memory(
    path: Path, rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch
) -> None:
    motion = make_stereotype(rng)
    with monkeypatch.context() as m:  # a KB as robomem wrote it before the memory planner
        m.setattr(kb_schema, "SCHEMA_VERSION", 1)
        m.setattr(kb_schema, "MIGRATIONS", MIGRATIONS[:1])
        with MotionKB(path) as kb:
            kb.add(motion, task="T", frame="hand", reference="base")
    # Read-only, it opens as it is (recall needs no postures), the posture memory empty.
    with MotionKB(path, readonly=True) as kb:
        assert kb.schema_version == 1 and len(kb) == 1
        assert kb.postures(robot="panda", workcell="shelf") == []
    with MotionKB(path) as kb:
        assert kb.schema_version == kb_schema.SCHEMA_VERSION
        assert kb.postures(robot="panda", workcell="shelf") == []
        assert_same_stereotype(kb.get(1).stereotype, motion)
        first, second = rng.normal(size=7), rng.normal(size=7)
        kb.add_posture(first, robot="panda", workcell="shelf")
        kb.add_posture(second, robot="panda", workcell="shelf")
        kb.add_posture(-first, robot="panda", workcell="table")
    with MotionKB(path, readonly=True) as kb:
        kept = kb.postures(robot="panda", workcell="shelf")
        # The latest first, bit for bit.
        assert [q.tobytes() for q in kept] == [second.tobytes(), first.tobytes()]
        assert [q.tobytes() for q in kb.postures(robot="panda", workcell="shelf", limit=1)] == [
            second.tobytes()
        ]
        assert kb.postures(workcell="table") == []
        with pytest.raises(StoreError, match="read-only"):
            kb.add_posture(first)
    with MotionKB(path) as kb, pytest.raises(UsageError, match="finite joint values"):
        kb.add_posture([0.0, math.nan])


def test_a_version_2_file_gains_the_path_memory(
    path: Path, rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch
) -> None:
    with monkeypatch.context() as m:  # a KB as robomem wrote it before the path memory
        m.setattr(kb_schema, "SCHEMA_VERSION", 2)
        m.setattr(kb_schema, "MIGRATIONS", MIGRATIONS[:2])
        with MotionKB(path) as kb:
            kb.add(make_stereotype(rng), task="T", frame="hand", reference="base")
            kb.add_posture(rng.normal(size=7), robot="panda", workcell="shelf")
    with MotionKB(path, readonly=True) as kb:  # read-only: as it is, the path memory empty
        assert kb.schema_version == 2
        assert kb.joint_paths(robot="panda", workcell="shelf", task="T") == []
    with MotionKB(path) as kb:
        assert kb.schema_version == 3 and len(kb.postures(robot="panda", workcell="shelf")) == 1
        first, second = rng.normal(size=(4, 7)), rng.normal(size=(2, 7))
        kb.add_joint_path(first, robot="panda", workcell="shelf", task="T")
        kb.add_joint_path(second, robot="panda", workcell="shelf", task="T")
        kb.add_joint_path(first, robot="panda", workcell="table", task="T")
    with MotionKB(path, readonly=True) as kb:
        kept = kb.joint_paths(robot="panda", workcell="shelf", task="T")
        # The latest first, bit for bit, in their shapes.
        assert [w.shape for w in kept] == [(2, 7), (4, 7)]
        assert [w.tobytes() for w in kept] == [second.tobytes(), first.tobytes()]
        assert len(kb.joint_paths(robot="panda", workcell="shelf", task="T", limit=1)) == 1
        assert kb.joint_paths(robot="panda", workcell="shelf", task="other") == []
        for bad in (0, True, 1.5):
            with pytest.raises(UsageError, match="limit must be an integer >= 1"):
                kb.joint_paths(robot="panda", workcell="shelf", task="T", limit=bad)  # type: ignore[arg-type]
        with pytest.raises(StoreError, match="read-only"):
            kb.add_joint_path(first)
    with MotionKB(path) as kb:
        for bad in ([[0.0, 1.0]], [[0.0, math.inf], [1.0, 2.0]], [0.0, 1.0]):
            with pytest.raises(UsageError, match="at least 2 waypoints of finite"):
                kb.add_joint_path(bad)


def test_a_failed_migration_leaves_the_file_as_it_was(
    path: Path, rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch
) -> None:
    with MotionKB(path) as kb:
        kb.add(make_stereotype(rng), task="T", frame="hand", reference="base")

    def broken(conn: sqlite3.Connection) -> None:
        conn.execute("ALTER TABLE motions ADD COLUMN note TEXT")
        conn.execute("SELECT no_such_function()")

    now = kb_schema.SCHEMA_VERSION
    monkeypatch.setattr(kb_schema, "SCHEMA_VERSION", now + 1)
    monkeypatch.setattr(
        kb_schema, "MIGRATIONS", (*MIGRATIONS, Migration(now + 1, "broken", broken))
    )
    with pytest.raises(StoreError, match="no_such_function"):
        MotionKB(path)
    with sqlite3.connect(path) as raw:
        assert raw.execute("PRAGMA user_version").fetchone()[0] == now
        columns = [r[1] for r in raw.execute("PRAGMA table_info(motions)")]
        assert "note" not in columns
    raw.close()


def test_a_newer_schema_is_a_clear_error(path: Path) -> None:
    MotionKB(path).close()
    with sqlite3.connect(path) as raw:
        raw.execute("PRAGMA user_version = 7")
    raw.close()
    for readonly in (False, True):
        with pytest.raises(StoreError) as info:
            MotionKB(path, readonly=readonly)
        message = str(info.value)
        assert str(path) in message
        assert (
            f"schema version 7, newer than this robomem reads (version {kb_schema.SCHEMA_VERSION})"
            in message
        )


@pytest.mark.parametrize(
    "content",
    [b"\x00\x01garbage" * 500, b"not a database at all\n", b"SQLite format 2\x00" + b"\x00" * 100],
    ids=["binary", "text", "other header"],
)
def test_a_file_that_is_not_sqlite_is_a_clear_error(path: Path, content: bytes) -> None:
    path.write_bytes(content)
    for readonly in (False, True):
        with pytest.raises(StoreError, match=r"is not a SQLite file") as info:
            MotionKB(path, readonly=readonly)
        assert str(path) in str(info.value)
    assert path.read_bytes() == content  # untouched


def test_another_sqlite_database_is_not_taken_for_a_kb(path: Path) -> None:
    with sqlite3.connect(path) as raw:
        raw.execute("CREATE TABLE people (name TEXT)")
    raw.close()
    with pytest.raises(StoreError, match="not a robomem motion KB .*people"):
        MotionKB(path)
    with pytest.raises(StoreError, match="not a folder|is not a file"):
        MotionKB(path.parent)


def test_a_corrupted_file_is_a_clear_error(path: Path, rng: np.random.Generator) -> None:
    with MotionKB(path) as kb:
        kb.add_many(
            [
                {
                    "stereotype": make_stereotype(rng, 200),
                    "task": "T",
                    "frame": "f",
                    "reference": "r",
                }
                for _ in range(20)
            ]
        )
    data = bytearray(path.read_bytes())
    assert len(data) > 40_000
    garbage = np.random.default_rng(0).integers(0, 256, len(data) - 4096, dtype=np.uint8)
    data[4096:] = garbage.tobytes()  # page 1 (the schema) is intact, the rest is not
    path.write_bytes(bytes(data))

    def use() -> None:
        with MotionKB(path) as kb:
            kb.list()
            for i in range(1, 21):
                kb.get(i)

    with pytest.raises(StoreError) as info:
        use()
    assert str(path) in str(info.value)
    assert "malformed" in str(info.value) or "not a" in str(info.value)


def test_a_truncated_file_is_a_clear_error(path: Path, rng: np.random.Generator) -> None:
    with MotionKB(path) as kb:
        for _ in range(10):
            kb.add(make_stereotype(rng, 300), task="T", frame="f", reference="r")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 3])
    with pytest.raises(StoreError) as info, MotionKB(path, readonly=True) as kb:
        [kb.get(i) for i in range(1, 11)]
    assert str(path) in str(info.value)


def test_readonly(path: Path, rng: np.random.Generator) -> None:
    with pytest.raises(SourceNotFoundError, match="no such motion KB"):
        MotionKB(path, readonly=True)
    assert not path.exists()
    path.write_bytes(b"")
    with pytest.raises(StoreError, match="empty"):
        MotionKB(path, readonly=True)
    path.unlink()
    with MotionKB(path) as kb:
        kb.add(make_stereotype(rng), task="T", frame="hand", reference="base")
    before = path.read_bytes()
    with MotionKB(path, readonly=True) as kb:
        assert len(kb) == 1 and kb.readonly
        with pytest.raises(StoreError, match="read-only"):
            kb.add(make_stereotype(rng), task="T", frame="hand", reference="base")
        with pytest.raises(StoreError, match="read-only"):
            kb.delete(1)
        with pytest.raises(StoreError, match="read-only"):
            kb.import_json(path)
        assert len(kb.query([0, 0, 0], [1, 0, 0], task="T", frame="hand", eps_delta=9)) == 1
    assert path.read_bytes() == before


def test_closed_kb_says_so(path: Path) -> None:
    kb = MotionKB(path)
    kb.close()
    kb.close()
    with pytest.raises(UsageError, match="closed"):
        len(kb)


READER = textwrap.dedent(
    """
    import sys, time
    from robomem.kb import MotionKB
    want = int(sys.argv[2])
    counts = []
    with MotionKB(sys.argv[1], readonly=True) as kb:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            found = kb.query([0, 0, 0], [1, 0, 0], task="T", frame="f", eps_delta=10, limit=500)
            counts.append(len(found))
            assert all(c.motion.stereotype.positions.shape[1] == 3 for c in found)
            if len(counts) == 1:
                print("ready", flush=True)  # the writer starts once every reader has read
            if counts[-1] == want:
                break
    assert counts == sorted(counts), counts
    print(counts[0], counts[-1], len(set(counts)))
    """
)


def test_many_readers_at_once_while_one_writes(path: Path, rng: np.random.Generator) -> None:
    with MotionKB(path) as kb:
        for _ in range(5):
            kb.add(make_stereotype(rng, 50), task="T", frame="f", reference="r")
        readers = [
            subprocess.Popen(
                [sys.executable, "-c", READER, str(path), "45"],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
            for _ in range(4)
        ]
        for reader in readers:  # each has read the 5 rows before any new one is written
            assert reader.stdout is not None and reader.stdout.readline() == "ready\n"
        for _ in range(40):  # one transaction each, while they read
            kb.add(make_stereotype(rng, 50), task="T", frame="f", reference="r")
        results = [r.communicate(timeout=120) for r in readers]
    for reader, (out, err) in zip(readers, results, strict=True):
        assert reader.returncode == 0, err
        first, last, distinct = map(int, out.split())
        # Each reader saw the store as it was when it began, and every row written
        # while it read (its counts only grew): 5 before, all 45 at the end.
        assert (first, last) == (5, 45)
        assert distinct >= 2


def test_a_reader_sees_writes_and_deletes_of_other_connections(
    path: Path, rng: np.random.Generator
) -> None:
    s, g = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]
    motion = {"start": s, "end": g}
    with MotionKB(path) as writer:
        first = writer.add(make_stereotype(rng, **motion), task="T", frame="f", reference="r")
        with MotionKB(path, readonly=True) as reader:
            assert [c.id for c in reader.query(s, g, task="T", frame="f")] == [first]
            second = writer.add(make_stereotype(rng, **motion), task="T", frame="f", reference="r")
            assert [c.id for c in reader.query(s, g, task="T", frame="f")] == [first, second]
            writer.delete(first)
            assert [c.id for c in reader.query(s, g, task="T", frame="f")] == [second]
            writer.add(make_stereotype(rng), task="OTHER", frame="f", reference="r")
            assert set(reader.keys()) == {("T", "f", "r", ""), ("OTHER", "f", "r", "")}


# --- JSON --------------------------------------------------------------------------------


def filled(path: Path, rng: np.random.Generator) -> MotionKB:
    kb = MotionKB(path)
    kb.add(make_stereotype(rng), task="GRASP", frame="hand", reference="base", sources=["a"])
    kb.add(make_stereotype(rng, 1, orientations=False), task="GRASP", frame="hand", reference="b")
    kb.add(make_stereotype(rng, 7), task="PLACE", frame="hand", reference="base", robot="pr2")
    return kb


def test_export_and_import_give_back_the_same_motions(
    tmp_path: Path, rng: np.random.Generator
) -> None:
    out = tmp_path / "export.json"
    with filled(tmp_path / "a.sqlite", rng) as a:
        a.delete(1)  # ids need not be 1, 2, …
        assert a.export_json(out) == 2
        originals = [a.get(m.id) for m in a.list()]
    data = json.loads(out.read_text())
    assert (data["format"], data["version"]) == ("robomem-motion-kb", 1)
    assert [m["id"] for m in data["motions"]] == [2, 3]
    assert not list(tmp_path.glob(".*.tmp"))
    with MotionKB(tmp_path / "b.sqlite") as b:
        b.add(make_stereotype(rng), task="OTHER", frame="hand", reference="base")
        ids = b.import_json(out)
        assert ids == [2, 3]
        for original, new_id in zip(originals, ids, strict=True):
            got = b.get(new_id)
            assert_same_stereotype(original.stereotype, got.stereotype)
            for name in ("task", "frame", "reference", "robot", "sources", "created"):
                assert getattr(got, name) == getattr(original, name), name
        # Exporting the imported motions again gives the same records, but for the ids.
        again = tmp_path / "again.json"
        b.delete(1)
        b.export_json(again)
    strip = [{k: v for k, v in m.items() if k != "id"} for m in data["motions"]]
    assert [
        {k: v for k, v in m.items() if k != "id"} for m in json.loads(again.read_text())["motions"]
    ] == strip


def edit(data: dict[str, Any], where: str, value: Any) -> None:
    """Set ``data`` at a JSON path like ``$.motions[0].stereotype.times[2]``."""
    parts = [p for p in where.removeprefix("$").replace("[", ".").replace("]", "").split(".") if p]
    target: Any = data
    for part in parts[:-1]:
        target = target[int(part)] if isinstance(target, list) else target[part]
    last = parts[-1]
    if value is KeyError:
        del target[last]
    elif isinstance(target, list):
        target[int(last)] = value
    else:
        target[last] = value


BAD = [
    ("$.format", "other", FormatError, "$.format", "not a motion KB export"),
    ("$.version", 2, FormatError, "$.version", "newer robomem"),
    ("$.version", "1", FormatError, "$.version", "positive integer version"),
    ("$.motions", {}, RecordError, "$.motions", "array of motions"),
    ("$.motions[1]", [], RecordError, "$.motions[1]", "expected a JSON object"),
    ("$.motions[0].task", KeyError, RecordError, "$.motions[0]", "no 'task'"),
    ("$.motions[0].frame", "", RecordError, "$.motions[0].frame", "non-empty string"),
    ("$.motions[0].colour", "red", RecordError, "$.motions[0].colour", "unknown key"),
    ("$.motions[0].robot", None, RecordError, "$.motions[0].robot", "expected a string"),
    ("$.motions[1].sources", ["a", 3], RecordError, "$.motions[1].sources[1]", "a string"),
    ("$.motions[0].created", "yesterday", RecordError, "$.motions[0].created", "ISO 8601"),
    ("$.motions[0].id", 1.5, RecordError, "$.motions[0].id", "an integer"),
    (
        "$.motions[2].stereotype.positions[3][1]",
        "x",
        RecordError,
        "$.motions[2].stereotype.positions[3][1]",
        "finite number, got 'x'",
    ),
    (
        "$.motions[2].stereotype.positions[3][1]",
        True,
        RecordError,
        "$.motions[2].stereotype.positions[3][1]",
        "finite number, got True",
    ),
    (
        "$.motions[0].stereotype.times[2]",
        0.0,
        RecordError,
        "$.motions[0].stereotype.times[2]",
        "strictly increase",
    ),
    (
        "$.motions[0].stereotype.orientations[4]",
        [1.0, 0.0, 0.0],
        RecordError,
        "$.motions[0].stereotype.orientations[4]",
        "array of 4 numbers",
    ),
    (
        "$.motions[0].stereotype.std",
        [[0.0, 0.0, 0.0]],
        RecordError,
        "$.motions[0].stereotype.std",
        "has 1 points, times has 20",
    ),
    (
        "$.motions[0].stereotype.coverage",
        1.5,
        RecordError,
        "$.motions[0].stereotype.coverage",
        r"in \(0, 1\]",
    ),
    (
        "$.motions[0].stereotype.member_ids",
        ["a", 1],
        RecordError,
        "$.motions[0].stereotype.member_ids[1]",
        "expected a string",
    ),
    (
        "$.motions[0].stereotype.method",
        KeyError,
        RecordError,
        "$.motions[0].stereotype",
        "no 'method'",
    ),
    (
        "$.motions[0].stereotype.extra",
        1,
        RecordError,
        "$.motions[0].stereotype.extra",
        "unknown key",
    ),
    (
        "$.motions[0].stereotype.positions",
        [[0.0, 0.0]] * 20,
        RecordError,
        "$.motions[0].stereotype.std[0]",
        "expected an array of 2 numbers",
    ),
    (
        "$.motions[0].stereotype",
        Stereotype(
            np.arange(2.0), np.zeros((2, 2)), None, np.zeros((2, 2)), np.zeros(2), 0.9, (), "union"
        ).to_dict(),
        RecordError,
        "$.motions[0].stereotype",
        "the KB holds 3-D motions",
    ),
]


@pytest.mark.parametrize(("where", "value", "error", "location", "message"), BAD)
def test_bad_json_names_the_element(
    tmp_path: Path,
    rng: np.random.Generator,
    where: str,
    value: Any,
    error: type[Exception],
    location: str,
    message: str,
) -> None:
    good = tmp_path / "good.json"
    with filled(tmp_path / "a.sqlite", rng) as a:
        a.export_json(good)
    data = json.loads(good.read_text())
    edit(data, where, value)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    with MotionKB(tmp_path / "b.sqlite") as b:
        with pytest.raises(error, match=message) as info:
            b.import_json(bad)
        assert len(b) == 0  # nothing written
    assert isinstance(info.value, FormatError | RecordError)
    assert info.value.source == str(bad)
    assert info.value.location == location
    assert str(info.value).startswith(f"{bad}, {location}: ")


def test_json_that_does_not_parse(tmp_path: Path, rng: np.random.Generator) -> None:
    good = tmp_path / "good.json"
    with filled(tmp_path / "a.sqlite", rng) as a:
        a.export_json(good)
        text = good.read_text()
        cut = tmp_path / "cut.json"
        cut.write_text(text[: len(text) // 2])
        with pytest.raises(FormatError, match="not valid JSON") as info:
            a.import_json(cut)
        assert info.value.location is not None and info.value.location.startswith("line ")
        nan = tmp_path / "nan.json"
        nan.write_text(text.replace("0.9", "NaN", 1))
        with pytest.raises(FormatError, match="NaN is not a JSON number"):
            a.import_json(nan)
        with pytest.raises(SourceNotFoundError):
            a.import_json(tmp_path / "missing.json")
        (tmp_path / "list.json").write_text("[]")
        with pytest.raises(FormatError, match="expected a JSON object"):
            a.import_json(tmp_path / "list.json")
        assert len(a) == 3


# --- the query ---------------------------------------------------------------------------


def brute_force(
    motions: list[Any],
    start: list[float],
    goal: list[float],
    *,
    task: str,
    frame: str,
    reference: str | None,
    robot: str | None,
    eps: float,
    limit: int,
) -> list[tuple[int, float]]:
    """Every stored motion looked at, in plain Python arithmetic."""

    def norm(a: Any, b: Any) -> float:
        dx, dy, dz = (float(a[i]) - float(b[i]) for i in range(3))
        return math.sqrt((dx * dx + dy * dy) + dz * dz)

    given = norm(goal, start)
    rows = []
    for m in motions:
        if (m.task, m.frame) != (task, frame):
            continue
        if (reference is not None and m.reference != reference) or (
            robot is not None and m.robot != robot
        ):
            continue
        p = m.stereotype.positions
        dd = abs(given - norm(p[-1], p[0]))
        if dd <= eps:
            score = norm(p[0], start) + norm(p[-1], goal)
            rows.append((score, dd, m.id))
    return [(i, score) for score, _, i in sorted(rows)[:limit]]


coordinate = st.floats(-1.0, 1.0, allow_nan=False, width=32).map(float)
point = st.tuples(coordinate, coordinate, coordinate).map(list)
chosen = st.sampled_from


@settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(
    motions=st.lists(
        st.tuples(point, point, chosen(["T", "U"]), chosen(["r", "s"]), chosen(["", "b"])),
        min_size=1,
        max_size=40,
    ),
    queries=st.lists(
        st.tuples(
            point,
            point,
            chosen([None, "r", "s"]),
            chosen([None, "", "b"]),
            st.sampled_from([0.0, 0.05, 0.3, 1.0, 5.0]),
            st.integers(1, 6),
        ),
        min_size=1,
        max_size=8,
    ),
)
def test_query_equals_a_brute_force_scan(
    tmp_path_factory: pytest.TempPathFactory, motions: list[Any], queries: list[Any]
) -> None:
    rng = np.random.default_rng(0)
    path = tmp_path_factory.mktemp("query") / "kb.sqlite"
    with MotionKB(path) as kb:
        kb.add_many(
            [
                {
                    "stereotype": make_stereotype(rng, 4, start=s, end=e, orientations=False),
                    "task": task,
                    "frame": "hand",
                    "reference": ref,
                    "robot": robot,
                }
                for s, e, task, ref, robot in motions
            ]
        )
        stored = [kb.get(m.id) for m in kb.list()]
        for start, goal, ref, robot, eps, limit in queries:
            args = {"task": "T", "frame": "hand", "reference": ref, "robot": robot}
            expected = brute_force(stored, start, goal, eps=eps, limit=limit, **args)
            try:
                found = kb.query(start, goal, eps_delta=eps, limit=limit, **args)
            except UnknownKeyError:
                assert not any(
                    m.task == "T"
                    and (ref is None or m.reference == ref)
                    and (robot is None or m.robot == robot)
                    for m in stored
                )
                continue
            assert [(c.id, c.score) for c in found] == expected
            for c in found:
                p = c.motion.stereotype.positions
                assert c.score == c.start_distance + c.end_distance
                assert c.delta == kb_query._norm3(p[-1] - p[0])
                assert c.delta_difference <= eps


def test_query_ranks_by_score_then_delta_then_id(path: Path, rng: np.random.Generator) -> None:
    s, g = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]
    with MotionKB(path) as kb:
        # Both end 0.5 from the goal (score 0.5); b's Δ' is farther from Δ = 1.
        b = kb.add(
            make_stereotype(rng, start=s, end=[1.5, 0, 0]), task="T", frame="f", reference="r"
        )
        a = kb.add(
            make_stereotype(rng, start=s, end=[1, 0.5, 0]), task="T", frame="f", reference="r"
        )
        a2 = kb.add(
            make_stereotype(rng, start=s, end=[1, 0.5, 0]), task="T", frame="f", reference="r"
        )
        near = kb.add(
            make_stereotype(rng, start=s, end=[1, 0.25, 0]), task="T", frame="f", reference="r"
        )
        far = kb.add(
            make_stereotype(rng, start=s, end=[3, 0, 0]), task="T", frame="f", reference="r"
        )
        found = kb.query(s, g, task="T", frame="f", eps_delta=0.6, limit=10)
        assert [c.id for c in found] == [near, a, a2, b]
        assert far not in [c.id for c in found]
        assert [c.id for c in kb.query(s, g, task="T", frame="f", eps_delta=0.6, limit=2)] == [
            near,
            a,
        ]
        assert found[1].score == 0.5 and found[3].score == 0.5
        assert found[3].delta_difference == 0.5
        # eps_delta = 0: only an exactly equal Δ' qualifies.
        exact = kb.add(
            make_stereotype(rng, start=[5, 5, 5], end=[5, 5, 6]), task="T", frame="f", reference="r"
        )
        assert [c.id for c in kb.query(s, g, task="T", frame="f", eps_delta=0.0)] == [exact]
        assert kb.query([9, 9, 9], [9, 9, 9.01], task="T", frame="f", eps_delta=0.001) == []


def _add_fan(kb: MotionKB, rng: np.random.Generator, count: int) -> None:
    """``count`` motions from the origin to (1, 0, k / 1000), ids 1 … count in that order."""
    kb.add_many(
        [
            {
                "stereotype": make_stereotype(rng, 5, start=[0, 0, 0], end=[1, 0, k / 1000]),
                "task": "T",
                "frame": "f",
                "reference": "r",
            }
            for k in range(count)
        ]
    )


def _spy_on_loads(monkeypatch: pytest.MonkeyPatch) -> list[list[int]]:
    """The ids of every MotionKB._load call from now on."""
    loaded: list[list[int]] = []
    original = MotionKB._load

    def spy(self: MotionKB, ids: Any, **options: Any) -> Any:
        loaded.append(list(ids))
        return original(self, ids, **options)

    monkeypatch.setattr(MotionKB, "_load", spy)
    return loaded


def test_query_reads_only_the_arrays_it_returns(
    path: Path, rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch
) -> None:
    with MotionKB(path) as kb:
        _add_fan(kb, rng, 200)
        loaded = _spy_on_loads(monkeypatch)
        statements: list[str] = []
        assert kb._conn is not None
        kb._conn.set_trace_callback(statements.append)
        for _ in range(3):
            found = kb.query([0, 0, 0], [1, 0, 0], task="T", frame="f", limit=3)
            assert [c.id for c in found] == [1, 2, 3]
        assert loaded == [[1, 2, 3]] * 3
        # The index of Δ is read once; later queries read nothing but the three rows.
        index_reads = [s for s in statements if "ORDER BY reference, robot, delta" in s]
        assert len(index_reads) == 1


def test_a_full_cache_never_drops_what_was_asked_for(
    path: Path, rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr("robomem.kb.store._CACHED_MOTIONS", 4)
    with MotionKB(path) as kb:
        _add_fan(kb, rng, 10)
        loaded = _spy_on_loads(monkeypatch)
        found = kb.query([0, 0, 0], [1, 0, 0], task="T", frame="f", limit=3)
        assert [c.id for c in found] == [1, 2, 3]
        # 3 of 4 cached; the next answer holds one of them and two more: the cache starts
        # afresh, but the answer keeps all three (before, the query had to look again)
        found = kb.query([0, 0, 0], [1, 0, 0.003], task="T", frame="f", limit=3)
        assert [c.id for c in found] == [4, 3, 5]
        assert loaded == [[1, 2, 3], [4, 3, 5]]
        everything = kb._load(list(range(1, 11)))  # more than the cache holds
        assert list(everything) == list(range(1, 11))
        for i, motion in everything.items():
            assert motion.id == i


def test_query_errors(path: Path, rng: np.random.Generator) -> None:
    with MotionKB(path) as kb:
        with pytest.raises(UnknownKeyError, match="holds no motion at all"):
            kb.query([0, 0, 0], [1, 0, 0], task="GRASP", frame="hand")
        kb.add(make_stereotype(rng), task="GRASP", frame="hand", reference="base")
        kb.add(make_stereotype(rng), task="GRASP", frame="hand", reference="map", robot="pr2")
        kb.add(make_stereotype(rng), task="PLACE", frame="hand", reference="base")
        with pytest.raises(UnknownKeyError, match="task 'PUSH' .*known tasks: GRASP, PLACE"):
            kb.query([0, 0, 0], [1, 0, 0], task="PUSH", frame="hand")
        with pytest.raises(
            UnknownKeyError,
            match=r"for frame 'tool'; known for GRASP: hand in base, hand in map \(robot 'pr2'\)",
        ):
            kb.query([0, 0, 0], [1, 0, 0], task="GRASP", frame="tool")
        with pytest.raises(UnknownKeyError, match="for frame 'hand' in 'odom'"):
            kb.query([0, 0, 0], [1, 0, 0], task="GRASP", frame="hand", reference="odom")
        with pytest.raises(UnknownKeyError, match=r"in 'base' \(robot 'pr2'\)"):
            kb.query(
                [0, 0, 0], [1, 0, 0], task="GRASP", frame="hand", reference="base", robot="pr2"
            )
        assert isinstance(UnknownKeyError("x"), UsageError)
        for bad, message in [
            ([0, np.nan, 0], "start must be finite"),
            ([0, np.inf, 0], "start must be finite"),
            ([0, 0], r"got shape \(2,\)"),
            ("abc", "3 numbers"),
        ]:
            with pytest.raises(UsageError, match=message):
                kb.query(bad, [1, 0, 0], task="GRASP", frame="hand")
        with pytest.raises(UsageError, match="goal must be finite"):
            kb.query([0, 0, 0], [1, 0, -np.inf], task="GRASP", frame="hand")
        with pytest.raises(UsageError, match="eps_delta"):
            kb.query([0, 0, 0], [1, 0, 0], task="GRASP", frame="hand", eps_delta=-1)
        with pytest.raises(UsageError, match="limit"):
            kb.query([0, 0, 0], [1, 0, 0], task="GRASP", frame="hand", limit=0)


def test_stereotype_dict_round_trip(rng: np.random.Generator) -> None:
    original = make_stereotype(rng, 9, frame="hand", reference="base")
    text = json.dumps(original.to_dict(), allow_nan=False)
    back = Stereotype.from_dict(json.loads(text))
    assert_same_stereotype(original, back)
    assert math.copysign(1.0, back.positions[1, 1]) == -1.0  # -0.0 survives JSON
    minimal = {
        k: v
        for k, v in original.to_dict().items()
        if k in ("times", "positions", "std", "tube_radius", "coverage", "member_ids", "method")
    }
    plain = Stereotype.from_dict(minimal)
    assert plain.orientations is None and plain.frame == "" and plain.processing == ()
    with pytest.raises(RecordError, match="expected a JSON object") as info:
        Stereotype.from_dict([], source="x.json", location="$.s")
    assert (info.value.source, info.value.location) == ("x.json", "$.s")
    bad = make_stereotype(rng)
    radius = bad.tube_radius.copy()
    radius[2] = np.inf
    bad = dataclasses.replace(bad, tube_radius=radius)
    with pytest.raises(UsageError, match="tube_radius holds NaN or infinity"):
        bad.to_dict()


def test_a_second_open_keeps_this_process_readers_locks(
    path: Path, rng: np.random.Generator
) -> None:
    # POSIX locks belong to the process: had the second open's header check closed a
    # descriptor of the file, this process's reader would lose its lock, the writer in
    # the other process would take itself for the last connection and delete the WAL,
    # and the reader would go on reading its old snapshot (and, later, torn pages).
    with MotionKB(path) as kb:
        kb.add(make_stereotype(rng), task="GRASP", frame="hand", reference="base")
    reader = MotionKB(path, readonly=True)
    assert len(reader) == 1
    second = MotionKB(path, readonly=True)  # opened while the reader holds the file
    writer = textwrap.dedent(
        """
        import sys
        from robomem.kb import MotionKB
        with MotionKB(sys.argv[1]) as kb:
            st = kb.get(1).stereotype
            for _ in range(3):
                kb.add(st, task="GRASP", frame="hand", reference="base")
        """
    )
    try:
        for round_ in range(1, 4):
            subprocess.run([sys.executable, "-c", writer, str(path)], check=True, timeout=120)
            # The writer saw this process's reader: it left the WAL (the last
            # connection to close deletes it), and the reader sees every row.
            assert path.with_name(path.name + "-wal").exists()
            assert len(reader) == 1 + 3 * round_
            assert len(second) == 1 + 3 * round_
    finally:
        second.close()
        reader.close()
    assert not kb_connection._OPEN_FILES


def test_a_reader_for_any_thread_is_handed_between_threads(tmp_path: Path) -> None:
    import threading

    from robomem.average import stereotype
    from robomem.errors import StoreError

    path = tmp_path / "m.sqlite"
    members = [np.array([[0.0, 0, 0], [0.5, 0, 0], [1.0, 0, 0]]) + k * 0.01 for k in range(3)]
    with MotionKB(path) as kb:
        kb.add(stereotype(members, "union"), task="PUSH", frame="hand", reference="base")
    pooled = MotionKB(path, readonly=True, any_thread=True)
    own = MotionKB(path, readonly=True)
    got: dict[str, object] = {}

    def elsewhere() -> None:
        got["pooled"] = [
            c.id for c in pooled.query([0, 0, 0], [1, 0, 0], task="PUSH", frame="hand")
        ]
        try:
            own.query([0, 0, 0], [1, 0, 0], task="PUSH", frame="hand")
        except StoreError as exc:  # the default: its own thread only
            got["own"] = str(exc)

    worker = threading.Thread(target=elsewhere)
    worker.start()
    worker.join()
    assert got["pooled"] == [1]
    assert "thread" in str(got["own"])
    assert [c.id for c in pooled.query([0, 0, 0], [1, 0, 0], task="PUSH", frame="hand")] == [
        1
    ]  # back here
    pooled.close()
    own.close()


def test_import_of_a_hand_written_export(tmp_path: Path) -> None:
    # A document written by hand to the export format (not by export_json): what it
    # says is what the KB holds, and recall finds the motion by its Δ, computed here.
    doc = {
        "format": "robomem-motion-kb",
        "version": 1,
        "motions": [
            {
                "id": 41,
                "task": "GRASP",
                "frame": "hand",
                "reference": "base",
                "robot": "pr2",
                "created": "2014-04-03T08:08:09+00:00",
                "sources": ["run-1/cram_log.owl"],
                "stereotype": {
                    "times": [0.0, 0.5, 1.0],
                    "positions": [[0.0, 0.0, 0.0], [0.1, 0.0, 0.05], [0.3, 0.0, 0.4]],
                    "std": [[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.02, 0.0]],
                    "tube_radius": [0.0, 0.01, 0.02],
                    "coverage": 0.9,
                    "member_ids": ["a", "b"],
                    "method": "union",
                    "success_rate": 0.5,
                },
            }
        ],
    }
    path = tmp_path / "by-hand.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    with MotionKB(tmp_path / "kb.sqlite") as kb:
        [new] = kb.import_json(path)
        got = kb.get(new)
        assert (got.task, got.frame, got.reference, got.robot) == ("GRASP", "hand", "base", "pr2")
        assert got.sources == ("run-1/cram_log.owl",)
        assert got.created == datetime(2014, 4, 3, 8, 8, 9, tzinfo=UTC)
        s = got.stereotype
        assert s.positions.tolist() == doc["motions"][0]["stereotype"]["positions"]
        assert s.times.tolist() == [0.0, 0.5, 1.0] and s.tube_radius.tolist() == [0.0, 0.01, 0.02]
        assert (s.orientations, s.coverage, s.member_ids) == (None, 0.9, ("a", "b"))
        assert (s.method, s.success_rate, s.frame, s.reference) == ("union", 0.5, "", "")
        # Δ = |goal − start| = |(0.3, 0, 0.4)| = 0.5
        found = kb.query(
            np.array([1.0, 1.0, 0.0]),
            np.array([1.3, 1.0, 0.4]),
            task="GRASP",
            frame="hand",
            eps_delta=1e-9,
        )
        assert [c.id for c in found] == [new]
        assert found[0].delta == pytest.approx(0.5, abs=1e-15)
        assert found[0].delta_difference == pytest.approx(0.0, abs=1e-12)
        # a move of 0.8 m: |0.8 − 0.5| = 0.3 > 0.1, nothing fits
        far = kb.query(
            np.array([0.0, 0.0, 0.0]),
            np.array([0.0, 0.0, 0.8]),
            task="GRASP",
            frame="hand",
            eps_delta=0.1,
        )
        assert far == []
