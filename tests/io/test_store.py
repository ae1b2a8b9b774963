"""Tests of the Parquet episode store: exact round trips, modes, atomicity, errors."""

from __future__ import annotations

import json
import os
import re
import struct
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robomem.errors import (
    FormatError,
    RecordError,
    RobomemError,
    SourceNotFoundError,
    StoreError,
    UsageError,
)
from robomem.io import store
from robomem.io.store import iter_episodes, list_parts, read_episodes, write_episodes
from robomem.model import Trajectory

PART_NAME = re.compile(r"^part-\d{8}T\d{6}\.\d{9}Z-[0-9a-f]{8}\.parquet$")


# ------------------------------------------------------------------ independent checks


def names(folder: Path) -> list[str]:
    return sorted(entry.name for entry in folder.iterdir())


def bits(array: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
    return np.ascontiguousarray(array, dtype=np.float64).view(np.uint64)


def strictly_equal(a: Any, b: Any) -> bool:
    """JSON value equality that tells 1, 1.0 and True apart and compares float bits."""
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return struct.pack("<d", a) == struct.pack("<d", b)
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(strictly_equal(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(strictly_equal(x, y) for x, y in zip(a, b, strict=True))
    return bool(a == b)


def assert_same(got: Trajectory, want: Trajectory) -> None:
    assert got.frame == want.frame
    assert got.reference == want.reference
    assert got.times.dtype == np.float64
    assert got.times.shape == want.times.shape
    assert np.array_equal(bits(got.times), bits(want.times))
    assert got.positions.shape == want.positions.shape
    assert np.array_equal(bits(got.positions), bits(want.positions))
    if want.orientations is None:
        assert got.orientations is None
    else:
        assert got.orientations is not None
        assert got.orientations.shape == want.orientations.shape
        assert np.array_equal(bits(got.orientations), bits(want.orientations))
    assert strictly_equal(dict(got.meta), dict(want.meta))


def traj(n: int = 3, *, offset: float = 0.0, quats: bool = False, **meta: Any) -> Trajectory:
    times = offset + np.arange(n, dtype=np.float64)
    positions = np.column_stack([times, -times, np.full(n, offset)])
    orientations = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)) if quats else None
    return Trajectory(times, positions, orientations, "r_wrist", "base_link", meta)


# ------------------------------------------------------------------------- strategies

finite = st.floats(allow_nan=False, allow_infinity=False)
json_scalars = st.none() | st.booleans() | st.integers() | finite | st.text(max_size=8)
json_values = st.recursive(
    json_scalars,
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=12,
)
promoted = st.fixed_dictionaries(
    {},
    optional={
        "task_id": st.text(max_size=10),
        "task_type": st.text(max_size=10),
        "context": st.sampled_from(["GRASP", "PUTDOWN", "REACH"]),
        "outcome": st.sampled_from(["succeeded", "failed"]) | st.booleans(),
        "start": finite,
        "end": st.integers(-(2**53), 2**53),
    },
)
metas = st.builds(
    lambda extra, keys: {**extra, **keys},
    st.dictionaries(st.text(max_size=8), json_values, max_size=5),
    promoted,
)


@st.composite
def trajectories(draw: st.DrawFn) -> Trajectory:
    n = draw(st.integers(1, 12))
    # Bounded so that differences of times stay finite; extremes still cover 1e307 and
    # subnormals. Unique by value, so 0.0 and -0.0 never both appear.
    times = sorted(
        draw(
            st.lists(
                st.floats(-1e307, 1e307, allow_nan=False) | st.sampled_from([-0.0, 5e-324]),
                min_size=n,
                max_size=n,
                unique=True,
            )
        )
    )
    coords = finite | st.sampled_from([-0.0, 0.0, 1.7976931348623157e308, -5e-324])
    positions = np.array(draw(st.lists(st.tuples(coords, coords, coords), min_size=n, max_size=n)))
    orientations = None
    if draw(st.booleans()):
        raw = draw(
            st.lists(
                st.tuples(*[st.floats(-1, 1) | st.just(-0.0)] * 4).filter(
                    lambda q: sum(c * c for c in q) > 0.01
                ),
                min_size=n,
                max_size=n,
            )
        )
        q = np.array(raw, dtype=np.float64)
        orientations = q / np.linalg.norm(q, axis=1, keepdims=True)
    frame = draw(st.text(max_size=12))
    reference = draw(st.text(max_size=12))
    meta = draw(metas)
    return Trajectory(np.array(times), positions, orientations, frame, reference, meta)


# ------------------------------------------------------------------------- round trip


def _identity(t: Trajectory) -> object:
    """Episodes the store tells apart: another task id, frame or reference (no sources
    here), or no task id at all."""
    task_id = t.meta.get("task_id")
    return (task_id, t.frame, t.reference) if isinstance(task_id, str) else id(t)


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(items=st.lists(trajectories(), min_size=1, max_size=5, unique_by=_identity))
def test_round_trip_is_exact(tmp_path: Path, items: list[Trajectory]) -> None:
    folder = tmp_path / f"store-{os.urandom(4).hex()}"
    parts = write_episodes(folder, items)
    assert len(parts) == 1
    got = read_episodes(folder)
    assert len(got) == len(items)
    for g, w in zip(got, items, strict=True):
        assert_same(g, w)


def test_minus_zero_and_extremes_survive_bit_for_bit(tmp_path: Path) -> None:
    times = np.array([-0.0, 5e-324, 1.0, 1e307])
    positions = np.array(
        [[-0.0, 0.0, -0.0], [1.7976931348623157e308, -5e-324, 2.2250738585072014e-308]] * 2
    )
    quats = np.array([[-0.0, 0.0, -0.0, 1.0], [0.0, -0.0, 0.0, -1.0]] * 2)
    original = Trajectory(times, positions, quats, "f", "r", {"z": -0.0, "big": 2**80})
    write_episodes(tmp_path / "s", [original])
    (got,) = read_episodes(tmp_path / "s")
    assert np.signbit(got.times[0])
    assert got.positions[0].tolist() == [0.0, 0.0, 0.0]
    assert np.signbit(got.positions[0]).tolist() == [True, False, True]
    assert got.positions[1, 1] == -5e-324
    assert got.orientations is not None
    assert np.signbit(got.orientations[:2, :]).tolist() == [
        [True, False, True, False],
        [False, True, False, True],
    ]
    assert np.signbit(got.meta["z"]) and got.meta["big"] == 2**80


def test_one_point_empty_and_missing_orientations_are_told_apart(tmp_path: Path) -> None:
    one = Trajectory(np.array([3.5]), np.array([[1.0, 2.0, 3.0]]), np.array([[0, 0, 0, 1.0]]))
    empty_with = Trajectory(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 4)))
    empty_without = Trajectory(np.zeros(0), np.zeros((0, 3)))
    write_episodes(tmp_path / "s", [one, empty_with, empty_without])
    a, b, c = read_episodes(tmp_path / "s")
    assert a.times.tolist() == [3.5]
    assert a.positions.tolist() == [[1.0, 2.0, 3.0]]
    assert a.orientations is not None and a.orientations.tolist() == [[0.0, 0.0, 0.0, 1.0]]
    assert b.orientations is not None and b.orientations.shape == (0, 4)
    assert len(b) == 0 and b.positions.shape == (0, 3)
    assert c.orientations is None


def test_tuples_in_meta_come_back_as_lists(tmp_path: Path) -> None:
    original = traj(objects=("cup", "bowl"), nested={"pair": (1, 2.5)})
    write_episodes(tmp_path / "s", [original])
    (got,) = read_episodes(tmp_path / "s")
    assert got.meta["objects"] == ["cup", "bowl"]
    assert type(got.meta["objects"]) is list
    assert got.meta["nested"] == {"pair": [1, 2.5]}


# ------------------------------------------------------------------------- the schema


def test_schema_and_promoted_columns(tmp_path: Path) -> None:
    items = [
        traj(
            task_id="CRAMAction_1",
            task_type="CRAMAction",
            context="GRASP",
            outcome="succeeded",
            start=10,
            end=12.5,
            other=[1],
        ),
        traj(quats=True, outcome={"succeeded": False, "failures": ["ObjectNotFound"]}),
        traj(outcome=True, context=7),
    ]
    (part,) = write_episodes(tmp_path / "s", items)
    table = pq.read_table(part)
    schema = table.schema
    assert schema.field("times").type == pa.list_(pa.float64())
    assert schema.field("positions").type == pa.list_(pa.list_(pa.float64(), 3))
    assert schema.field("orientations").type == pa.list_(pa.list_(pa.float64(), 4))
    for name in ("episode_id", "frame", "reference", "meta_json", "task_id", "context"):
        assert schema.field(name).type == pa.string()
    assert schema.field("start").type == pa.float64()
    rows = table.to_pylist()
    assert rows[0]["episode_id"] == "CRAMAction_1"
    assert re.fullmatch(r"[0-9a-f]{32}", rows[1]["episode_id"])
    assert [r["task_id"] for r in rows] == ["CRAMAction_1", None, None]
    assert [r["task_type"] for r in rows] == ["CRAMAction", None, None]
    assert [r["context"] for r in rows] == ["GRASP", None, None]
    assert [r["outcome"] for r in rows] == ["succeeded", "failed", "succeeded"]
    assert [r["start"] for r in rows] == [10.0, None, None]
    assert [r["end"] for r in rows] == [12.5, None, None]
    assert [r["orientations"] is None for r in rows] == [True, False, True]
    assert rows[0]["positions"] == [[0.0, -0.0, 0.0], [1.0, -1.0, 0.0], [2.0, -2.0, 0.0]]
    # meta_json is JSON with sorted keys
    assert rows[0]["meta_json"] == json.dumps(
        {
            "context": "GRASP",
            "end": 12.5,
            "other": [1],
            "outcome": "succeeded",
            "start": 10,
            "task_id": "CRAMAction_1",
            "task_type": "CRAMAction",
        }
    )
    manifest = json.loads((tmp_path / "s" / "_robomem_store.json").read_text())
    assert manifest["format"] == "robomem-episode-store"
    assert manifest["version"] == 1


@pytest.mark.parametrize(
    ("value", "fragment"),
    [
        (float("nan"), "finite"),
        (float("inf"), "finite"),
        ([1.0, float("-inf")], "[1]"),
        (object(), "not JSON-compatible"),
        (np.int64(3), "numpy.int64"),
        ({1: "a"}, "keys must be strings"),
        ({"a": {"b": {2.5}}}, "['a']['b']"),
    ],
)
def test_meta_that_json_cannot_carry_is_refused(tmp_path: Path, value: Any, fragment: str) -> None:
    folder = tmp_path / "s"
    write_episodes(folder, [traj(task_id="keep")])
    with pytest.raises(UsageError) as caught:
        write_episodes(folder, [traj(), traj(bad=value)])
    assert fragment in str(caught.value)
    assert "trajectory 1" in str(caught.value)
    # nothing was written
    assert len(list_parts(folder)) == 1
    assert [t.meta["task_id"] for t in read_episodes(folder)] == ["keep"]


def test_non_trajectory_and_bad_mode_are_usage_errors(tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="trajectory 1"):
        write_episodes(tmp_path / "s", [traj(), "nope"])  # type: ignore[list-item]
    with pytest.raises(UsageError, match="mode"):
        write_episodes(tmp_path / "s", [traj()], mode="merge")  # type: ignore[arg-type]
    assert not (tmp_path / "s").exists()


# ------------------------------------------------------------------------------ modes


def test_append_twice_reads_all_in_order(tmp_path: Path) -> None:
    folder = tmp_path / "s"
    first = write_episodes(folder, [traj(task_id="a"), traj(task_id="b")])
    second = write_episodes(folder, [traj(task_id="c", quats=True)])
    third = write_episodes(folder, [traj(task_id="d"), traj(task_id="e")])
    parts = list_parts(folder)
    assert parts == [*first, *second, *third]
    assert all(PART_NAME.match(p.name) for p in parts)
    assert sorted(p.name for p in parts) == [p.name for p in parts]
    assert [t.meta["task_id"] for t in read_episodes(folder)] == ["a", "b", "c", "d", "e"]
    assert [t.meta["task_id"] for t in iter_episodes(folder)] == ["a", "b", "c", "d", "e"]


def test_part_names_sort_after_existing_even_if_the_clock_goes_back(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = tmp_path / "s"
    write_episodes(folder, [traj(task_id="late")])
    monkeypatch.setattr("robomem.io.store.folder.time.time_ns", lambda: 1_000_000_000)  # 1970
    write_episodes(folder, [traj(task_id="after")])
    assert [t.meta["task_id"] for t in read_episodes(folder)] == ["late", "after"]


def test_mode_error(tmp_path: Path) -> None:
    folder = tmp_path / "s"
    write_episodes(folder, [traj(task_id="a")], mode="error")  # new store: fine
    with pytest.raises(StoreError, match="mode='error'"):
        write_episodes(folder, [traj(task_id="b")], mode="error")
    assert [t.meta["task_id"] for t in read_episodes(folder)] == ["a"]


def test_mode_overwrite_replaces_only_our_parts(tmp_path: Path) -> None:
    folder = tmp_path / "s"
    old = write_episodes(folder, [traj(task_id="a")]) + write_episodes(folder, [traj(task_id="b")])
    notes = folder / "notes.txt"
    notes.write_text("keep me")
    new = write_episodes(folder, [traj(task_id="c")], mode="overwrite")
    assert [t.meta["task_id"] for t in read_episodes(folder)] == ["c"]
    assert not any(p.exists() for p in old)
    assert list_parts(folder) == new
    assert notes.read_text() == "keep me"
    assert (folder / "_robomem_store.json").exists()


def test_overwrite_with_nothing_empties_the_store(tmp_path: Path) -> None:
    folder = tmp_path / "s"
    write_episodes(folder, [traj()])
    assert write_episodes(folder, [], mode="overwrite") == []
    assert read_episodes(folder) == []
    assert list_parts(folder) == []


def test_overwrite_keeps_old_parts_when_the_new_part_fails(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = tmp_path / "s"
    write_episodes(folder, [traj(task_id="old")])

    def crash(src: Any, dst: Any) -> None:
        raise OSError("disk on fire")

    monkeypatch.setattr("robomem.io.store.folder.os.replace", crash)
    with pytest.raises(StoreError, match="disk on fire"):
        write_episodes(folder, [traj(task_id="new")], mode="overwrite")
    monkeypatch.undo()
    assert [t.meta["task_id"] for t in read_episodes(folder)] == ["old"]


def test_empty_write_creates_an_empty_store(tmp_path: Path) -> None:
    assert write_episodes(tmp_path / "s", []) == []
    assert read_episodes(tmp_path / "s") == []


def test_concurrent_appends_do_not_collide(tmp_path: Path) -> None:
    folder = tmp_path / "s"
    write_episodes(folder, [])
    errors: list[BaseException] = []

    def worker(k: int) -> None:
        try:
            for j in range(5):
                write_episodes(folder, [traj(task_id=f"{k}-{j}")])
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    ids = [t.meta["task_id"] for t in read_episodes(folder)]
    assert sorted(ids) == sorted(f"{k}-{j}" for k in range(4) for j in range(5))
    for k in range(4):  # each writer's own appends stay in order
        assert [i for i in ids if i.startswith(f"{k}-")] == [f"{k}-{j}" for j in range(5)]


def test_an_episode_written_again_is_skipped_and_counted(tmp_path: Path) -> None:
    folder = tmp_path / "s"
    log = ["run/task_log.owl", "run/tf.json.gz"]
    first = write_episodes(folder, [traj(task_id="a", sources=log), traj(task_id="b", sources=log)])
    assert first.stored == 2 and first.skipped == {}
    again = write_episodes(
        folder,
        [
            traj(task_id="a", sources=["./run/tf.json.gz", "run//task_log.owl"]),  # same files
            traj(task_id="c", sources=log),
            traj(task_id="c", sources=log, offset=1.0),  # given twice: the first is kept
            traj(task_id="b", sources=["other/task_log.owl"]),  # another run's "b"
        ],
    )
    assert again.stored == 2
    assert again.skipped == {"already in the store": (1, "a"), "given more than once": (1, "c")}
    got = read_episodes(folder)
    assert [t.meta["task_id"] for t in got] == ["a", "b", "c", "b"]
    assert got[2].times[0] == 0.0
    # another frame or reference of the same task is another episode
    other = Trajectory(np.arange(2.0), np.zeros((2, 3)), None, "l_wrist", "base_link",
                       {"task_id": "a", "sources": log})  # fmt: skip
    assert write_episodes(folder, [other]).stored == 1
    # without a task id there is nothing to compare: always stored
    assert write_episodes(folder, [traj(), traj()]).stored == 2
    assert len(read_episodes(folder)) == 7


def test_mode_replace_puts_the_new_copy_in_place_of_the_old(tmp_path: Path) -> None:
    folder = tmp_path / "s"
    (old,) = write_episodes(folder, [traj(task_id="a"), traj(task_id="b")])
    (lone,) = write_episodes(folder, [traj(task_id="c")])
    new = write_episodes(
        folder, [traj(task_id="a", offset=5.0), traj(task_id="c", offset=7.0)], mode="replace"
    )
    assert new.stored == 2 and new.replaced == 2 and new.skipped == {}
    got = read_episodes(folder)
    assert [(t.meta["task_id"], t.times[0]) for t in got] == [("b", 0.0), ("a", 5.0), ("c", 7.0)]
    assert old.exists() and not lone.exists()  # rewritten in place; emptied, removed
    assert list_parts(folder) == [old, *new]
    assert not [n for n in names(folder) if n.endswith(".tmp")]


def test_replace_interrupted_after_the_new_part_keeps_both_copies(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = tmp_path / "s"
    write_episodes(folder, [traj(task_id="a"), traj(task_id="b")])
    real = os.replace
    calls: list[str] = []

    def second_fails(src: Any, dst: Any) -> None:
        calls.append(Path(dst).name)
        if len(calls) == 2:
            raise OSError("disk on fire")
        real(src, dst)

    monkeypatch.setattr("robomem.io.store.folder.os.replace", second_fails)
    with pytest.raises(StoreError, match="disk on fire"):
        write_episodes(folder, [traj(task_id="a", offset=5.0)], mode="replace")
    monkeypatch.undo()
    got = [(t.meta["task_id"], t.times[0]) for t in read_episodes(folder)]
    assert got == [("a", 0.0), ("b", 0.0), ("a", 5.0)]  # both copies, never neither
    assert not [n for n in names(folder) if n.endswith(".tmp")]
    write_episodes(folder, [traj(task_id="a", offset=5.0)], mode="replace")  # a rerun mends it
    assert [(t.meta["task_id"], t.times[0]) for t in read_episodes(folder)] == [
        ("b", 0.0),
        ("a", 5.0),
    ]


def test_an_unknown_outcome_is_stored_and_queried_as_such(tmp_path: Path) -> None:
    folder = tmp_path / "s"
    write_episodes(
        folder,
        [traj(task_id="w", outcome="unknown"), traj(task_id="s", outcome=True), traj(task_id="n")],
    )
    table = pq.read_table(list_parts(folder)[0], columns=["task_id", "outcome"])
    assert table.column("outcome").to_pylist() == ["unknown", "succeeded", None]
    found = read_episodes(folder, where={"outcome": "unknown"})
    assert [t.meta["task_id"] for t in found] == ["w"]


# ------------------------------------------------------------------------- atomicity


def test_crash_at_rename_leaves_old_content_and_no_temp_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = tmp_path / "s"
    write_episodes(folder, [traj(task_id="a")])
    before = names(folder)

    def crash(src: Any, dst: Any) -> None:
        assert Path(src).name.endswith(".tmp")  # the data sits in a temp file until here
        assert Path(src).stat().st_size > 0
        raise KeyboardInterrupt

    monkeypatch.setattr("robomem.io.store.folder.os.replace", crash)
    with pytest.raises(KeyboardInterrupt):
        write_episodes(folder, [traj(task_id="b")])
    monkeypatch.undo()
    assert names(folder) == before
    assert [t.meta["task_id"] for t in read_episodes(folder)] == ["a"]


def test_crash_midway_through_the_parquet_writer(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = tmp_path / "s"
    write_episodes(folder, [traj(task_id="a")])
    before = names(folder)
    real_write_batch = pq.ParquetWriter.write_batch
    calls = {"n": 0}

    def write_batch(self: pq.ParquetWriter, batch: pa.RecordBatch, **kw: Any) -> None:
        calls["n"] += 1
        if calls["n"] == 2:
            raise RuntimeError("killed midway")
        real_write_batch(self, batch, **kw)

    monkeypatch.setattr(pq.ParquetWriter, "write_batch", write_batch)
    # two row groups, two batches
    monkeypatch.setattr("robomem.io.store.encode._MAX_ROWS_PER_ROW_GROUP", 1)
    with pytest.raises(RuntimeError, match="killed midway"):
        write_episodes(folder, [traj(task_id="b"), traj(task_id="c")])
    monkeypatch.undo()
    assert calls["n"] == 2
    assert names(folder) == before
    assert [t.meta["task_id"] for t in read_episodes(folder)] == ["a"]


def test_readers_ignore_leftover_temp_files(tmp_path: Path) -> None:
    """A hard crash (power loss) can leave a temp file behind; readers skip it."""
    folder = tmp_path / "s"
    (part,) = write_episodes(folder, [traj(task_id="a")])
    (folder / f".{part.name}.deadbeef.tmp").write_bytes(b"PAR1 half a file")
    (folder / "part-20990101T000000.000000000Z-00000000.parquet.tmp").write_bytes(b"junk")
    assert [t.meta["task_id"] for t in read_episodes(folder)] == ["a"]
    write_episodes(folder, [traj(task_id="b")])  # and writers are not disturbed
    assert [t.meta["task_id"] for t in read_episodes(folder)] == ["a", "b"]


def test_row_groups_split_large_writes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("robomem.io.store.encode._MAX_POINTS_PER_ROW_GROUP", 5)
    items = [traj(3, offset=k, task_id=str(k)) for k in range(7)]
    (part,) = write_episodes(tmp_path / "s", items)
    with pq.ParquetFile(part) as parquet:
        assert parquet.num_row_groups == 7  # 3 + 3 > 5 points
    for g, w in zip(read_episodes(tmp_path / "s"), items, strict=True):
        assert_same(g, w)


# ------------------------------------------------------------------------ filtering


def test_where_and_filter(tmp_path: Path) -> None:
    folder = tmp_path / "s"
    write_episodes(
        folder,
        [
            traj(task_id="1", context="GRASP", outcome="succeeded"),
            traj(task_id="2", context="REACH", outcome="failed"),
        ],
    )
    write_episodes(
        folder, [traj(task_id="3", context="GRASP", outcome="failed"), traj(task_id="4")]
    )

    def ids(**kw: Any) -> list[str]:
        return [t.meta["task_id"] for t in read_episodes(folder, **kw)]

    assert ids(where={"context": "GRASP"}) == ["1", "3"]
    assert ids(where={"context": "GRASP", "outcome": "failed"}) == ["3"]
    assert ids(where={"context": ["REACH", None]}) == ["2", "4"]
    assert ids(where={"outcome": None}) == ["4"]
    assert ids(filter=lambda t: t.meta.get("outcome") == "failed") == ["2", "3"]
    assert ids(where={"context": "GRASP"}, filter=lambda t: t.meta["task_id"] != "1") == ["3"]
    with pytest.raises(UsageError, match="'colour'"):
        read_episodes(folder, where={"colour": "red"})
    with pytest.raises(UsageError, match="strings"):
        read_episodes(folder, where={"context": [1]})  # type: ignore[list-item]


# --------------------------------------------------------------------------- errors


def test_missing_folder(tmp_path: Path) -> None:
    missing = tmp_path / "nowhere"
    with pytest.raises(SourceNotFoundError) as caught:
        read_episodes(missing)
    assert str(missing) in str(caught.value)
    assert isinstance(caught.value, FileNotFoundError)
    with pytest.raises(SourceNotFoundError):
        iter_episodes(missing)  # raised at the call, not at the first next()


def test_folder_without_manifest_is_not_a_store(tmp_path: Path) -> None:
    with pytest.raises(StoreError, match=re.escape("_robomem_store.json")):
        read_episodes(tmp_path)


def test_refuses_to_write_into_a_foreign_folder(tmp_path: Path) -> None:
    foreign = tmp_path / "photos"
    foreign.mkdir()
    (foreign / "cat.jpg").write_bytes(b"meow")
    with pytest.raises(StoreError) as caught:
        write_episodes(foreign, [traj()])
    assert str(foreign) in str(caught.value)
    assert names(foreign) == ["cat.jpg"]
    with pytest.raises(StoreError):
        write_episodes(foreign, [traj()], mode="overwrite")
    assert names(foreign) == ["cat.jpg"]
    # a file where the folder should be
    with pytest.raises(StoreError, match="not a folder"):
        write_episodes(foreign / "cat.jpg", [traj()])


def test_empty_existing_folder_becomes_a_store(tmp_path: Path) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    write_episodes(empty, [traj(task_id="x")])
    assert [t.meta["task_id"] for t in read_episodes(empty)] == ["x"]


def test_foreign_or_newer_manifest(tmp_path: Path) -> None:
    folder = tmp_path / "s"
    write_episodes(folder, [traj()])
    manifest = folder / "_robomem_store.json"
    manifest.write_text(json.dumps({"format": "robomem-episode-store", "version": 2}))
    with pytest.raises(StoreError, match="version 2"):
        read_episodes(folder)
    with pytest.raises(StoreError, match="version 2"):
        write_episodes(folder, [traj()])
    manifest.write_text(json.dumps({"format": "something-else", "version": 1}))
    with pytest.raises(StoreError, match="not a robomem episode store"):
        read_episodes(folder)
    manifest.write_text("{not json")
    with pytest.raises(FormatError, match=re.escape("_robomem_store.json")):
        read_episodes(folder)


@pytest.mark.parametrize("damage", ["garbage", "truncated", "empty"])
def test_corrupt_part_file_is_a_format_error_naming_it(tmp_path: Path, damage: str) -> None:
    folder = tmp_path / "s"
    write_episodes(folder, [traj(task_id="a")])
    (part,) = write_episodes(folder, [traj(task_id="b", quats=True)])
    data = part.read_bytes()
    part.write_bytes(
        {"garbage": b"\x00" * 200, "truncated": data[: len(data) // 2], "empty": b""}[damage]
    )
    with pytest.raises(FormatError) as caught:
        read_episodes(folder)
    assert part.name in str(caught.value)
    assert caught.value.source == str(part)
    # streaming yields the good part first, then fails on the bad one
    stream = iter_episodes(folder)
    assert next(stream).meta["task_id"] == "a"
    with pytest.raises(FormatError, match=re.escape(part.name)):
        next(stream)


def _rewrite_part(part: Path, table: pa.Table) -> None:
    part.unlink()
    pq.write_table(table, part)


def test_part_with_a_missing_column(tmp_path: Path) -> None:
    (part,) = write_episodes(tmp_path / "s", [traj()])
    _rewrite_part(part, pq.read_table(part).drop_columns(["positions"]))
    with pytest.raises(FormatError) as caught:
        read_episodes(tmp_path / "s")
    assert part.name in str(caught.value)
    assert "'positions'" in str(caught.value)


def test_part_with_a_wrong_column_type(tmp_path: Path) -> None:
    (part,) = write_episodes(tmp_path / "s", [traj()])
    table = pq.read_table(part)
    index = table.schema.get_field_index("times")
    flat = pa.array([["0", "1", "2"]], type=pa.list_(pa.string()))
    _rewrite_part(part, table.set_column(index, "times", flat))
    with pytest.raises(FormatError, match=r"'times'.*list<.*string>") as caught:
        read_episodes(tmp_path / "s")
    assert part.name in str(caught.value)


def test_part_with_invalid_rows(tmp_path: Path) -> None:
    (part,) = write_episodes(tmp_path / "s", [traj(), traj(task_id="x")])
    table = pq.read_table(part)
    index = table.schema.get_field_index("meta_json")
    _rewrite_part(part, table.set_column(index, "meta_json", pa.array(["{}", "[1, 2]"])))
    with pytest.raises(FormatError, match="row 1"):
        read_episodes(tmp_path / "s")
    index = table.schema.get_field_index("times")
    backwards = pa.array([[2.0, 1.0, 0.0], [0.0, 1.0, 2.0]], type=pa.list_(pa.float64()))
    _rewrite_part(part, table.set_column(index, "times", backwards))
    with pytest.raises(RecordError, match="row 0") as caught:
        read_episodes(tmp_path / "s")
    assert part.name in str(caught.value)


def test_every_store_error_is_a_robomem_error() -> None:
    for cls in (StoreError, FormatError, SourceNotFoundError, RecordError, UsageError):
        assert issubclass(cls, RobomemError)


def test_sources_are_compared_as_absolute_paths(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    folder = tmp_path / "s"
    write_episodes(folder, [traj(task_id="a", sources=["run/tf.json.gz"])])
    again = write_episodes(folder, [traj(task_id="a", sources=[str(tmp_path / "run/tf.json.gz")])])
    assert again.stored == 0 and again.skipped == {"already in the store": (1, "a")}


# --- one write split over tasks (robomem.ingest on Dask) ----------------------------------


def episode(task_id: str, source: str, n: int = 5) -> Trajectory:
    return Trajectory(
        np.arange(n, dtype=float),
        np.full((n, 3), float(len(task_id))),
        frame="hand",
        reference="base",
        meta={"task_id": task_id, "sources": [source]},
    )


def split_write(folder: Path, chunks: list[list[Trajectory]], mode: str) -> store.Written:
    """What robomem.ingest does on workers, in one process: a part a chunk, one written
    twice (a retried task), then finished."""
    before = [p.name for p in list_parts(folder)] if folder.exists() else []
    parts = store.job_part_names(folder, len(chunks))
    exclude = store.stored_keys(folder) if mode == "append" else frozenset()
    results = []
    seen_before = len(read_episodes(folder)) if before else 0
    for k, (name, chunk) in enumerate(zip(parts, chunks, strict=True)):
        results.append(store.write_named_part(folder, chunk, name, exclude=exclude))
        if k == 0:  # the retry writes the same part again, in its place
            results[0] = store.write_named_part(folder, chunk, name, exclude=exclude)
    assert [p.name for p in list_parts(folder)] == before  # staged: not read yet
    assert len(read_episodes(folder)) == seen_before
    return store.finish_split_write(folder, parts, results, before=before, mode=mode)


@pytest.mark.parametrize("mode", ["append", "replace", "overwrite"])
def test_a_split_write_stores_what_one_write_stores(tmp_path: Path, mode: str) -> None:
    first = [episode("a", "x"), episode("b", "x", 7), episode("c", "y")]
    chunks = [
        [episode("b", "x", 7), episode("d", "y", 3), episode("d", "y", 3)],  # b: stored; d twice
        [episode("e", "z", 4), episode("d", "y", 3)],  # d again, in another part
        [],
    ]
    one, split = tmp_path / "one", tmp_path / "split"
    for folder in (one, split):
        write_episodes(folder, first)
    expected = write_episodes(one, [t for chunk in chunks for t in chunk], mode=mode)
    got = split_write(split, chunks, mode)
    assert (got.stored, got.points, got.replaced) == (
        expected.stored,
        expected.points,
        expected.replaced,
    )
    assert {k: n for k, (n, _) in got.skipped.items()} == {
        k: n for k, (n, _) in expected.skipped.items()
    }

    def content(folder: Path) -> list[tuple[str, int]]:
        return sorted((t.meta["task_id"], len(t)) for t in read_episodes(folder))

    assert content(split) == content(one)
    assert len(got) == 2  # the two chunks with episodes, each once
    assert not [
        p for p in split.iterdir() if p.name.startswith(".") and p.name != ".lock"
    ]  # nothing staged left


def test_a_discarded_split_write_leaves_the_store_as_it_was(tmp_path: Path) -> None:
    write_episodes(tmp_path, [episode("a", "x")])
    before = sorted(p.name for p in tmp_path.iterdir())
    names = store.job_part_names(tmp_path, 2)
    store.write_named_part(tmp_path, [episode("b", "x")], names[0])
    (tmp_path / f"..{names[1]}.staged.1234abcd.tmp").write_bytes(b"half")  # a killed attempt
    store.discard_split_write(tmp_path, names)
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    assert [t.meta["task_id"] for t in read_episodes(tmp_path)] == ["a"]


def test_split_part_names_sort_after_the_store_and_are_checked(tmp_path: Path) -> None:
    write_episodes(tmp_path, [episode("a", "x")])
    names = store.job_part_names(tmp_path, 3)
    assert names == sorted(names) and names[0] > list_parts(tmp_path)[-1].name
    assert len(set(names)) == 3 and names != store.job_part_names(tmp_path, 3)
    with pytest.raises(UsageError, match="not a part file name"):
        store.write_named_part(tmp_path, [episode("b", "x")], "../escape.parquet")
