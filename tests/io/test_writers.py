"""Round trips of the simulated-log writers through robomem's own readers.

The inputs built here are the truth: what the readers give back is compared with them
(frames, stamps and translations exactly, rotations to 1e-15, composed poses to 1e-12).
"""

from __future__ import annotations

import gzip
import math
import random
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

pytest.importorskip("robomem._core", reason="the Rust extension robomem._core is not built")

from robomem._core import TransformRecords
from robomem.io.bags import read_bag_tf
from robomem.io.knowrob import read_tasks
from robomem.io.motion import load_buffer
from robomem.io.tfjson import read_tfjson
from robomem.io.writers import (
    LoggedFailure,
    LoggedTask,
    MotionLog,
    Perception,
    TransformSample,
    failure_label,
    timepoint_name,
    write_bag,
    write_owl,
    write_tfjson,
    write_truth,
)

EPOCH_NS = 1_700_000_000_000_000_000
STEP_NS = 20_000_000
STEPS = 101  # 2 s at 20 ms
DYNAMIC = (("map", "base"), ("base", "link1"), ("link1", "link2"))
STATIC = (
    TransformSample(
        "link2", "tool", (0.0, 0.0, 0.1034), (0.0, 0.0, -0.3826834323650898, 0.9238795325112867)
    ),
    TransformSample("base", "camera", (0.2, -0.05, 1.3), (0.5, -0.5, 0.5, -0.5)),
)
KNOWROB = "{http://knowrob.org/kb/knowrob.owl#}"
RDF = "{http://www.w3.org/1999/02/22-rdf-syntax-ns#}"


def unit_quaternion(rng: random.Random) -> tuple[float, float, float, float]:
    while True:
        q = [rng.gauss(0.0, 1.0) for _ in range(4)]
        norm = math.sqrt(sum(v * v for v in q))
        if norm > 1e-3:
            return (q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm)


def matrix(translation: tuple[float, ...], q: tuple[float, ...]) -> np.ndarray:
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w), translation[0]],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w), translation[1]],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y), translation[2]],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


@pytest.fixture(scope="module")
def motion() -> MotionLog:
    rng = random.Random(7)
    messages = []
    for k in range(STEPS):
        stamp = EPOCH_NS + k * STEP_NS
        items = tuple(
            TransformSample(
                parent,
                child,
                (rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-1, 1)),
                unit_quaternion(rng),
            )
            # link1 -> link2 is published only every other tick, like a slower joint
            for parent, child in DYNAMIC
            if child != "link2" or k % 2 == 0
        )
        messages.append((stamp, items))
    return MotionLog(static=STATIC, messages=tuple(messages))


def expected_rows(
    log: MotionLog,
) -> list[tuple[int, str, str, tuple[float, ...], tuple[float, ...], bool]]:
    first = log.messages[0][0]
    rows: list[tuple[int, str, str, tuple[float, ...], tuple[float, ...], bool]] = [
        (first, t.parent, t.child, t.translation, t.rotation, True) for t in log.static
    ]
    for stamp, items in log.messages:
        rows += [(stamp, t.parent, t.child, t.translation, t.rotation, False) for t in items]
    return rows


def check_records(records: TransformRecords, log: MotionLog) -> None:
    rows = expected_rows(log)
    stamps = records.stamps
    assert len(records) == len(rows)
    assert stamps.tolist() == [r[0] for r in rows]
    assert records.parents == [r[1] for r in rows]
    assert records.children == [r[2] for r in rows]
    np.testing.assert_array_equal(records.translations, np.array([r[3] for r in rows]))
    np.testing.assert_allclose(
        records.rotations, np.array([r[4] for r in rows]), rtol=0, atol=1e-15
    )
    assert records.is_static.tolist() == [r[5] for r in rows]


def pose_of_link2(log: MotionLog, stamp: int) -> np.ndarray:
    """T(map <- link2) at a stamp where every dynamic edge was published."""
    (_, items) = next(m for m in log.messages if m[0] == stamp)
    by_edge = {(t.parent, t.child): matrix(t.translation, t.rotation) for t in items}
    pose: np.ndarray = by_edge[("map", "base")] @ by_edge[("base", "link1")]
    result: np.ndarray = pose @ by_edge[("link1", "link2")]
    return result


def check_buffer(path: Path, log: MotionLog) -> None:
    buffer, skipped = load_buffer([path])
    assert not skipped.as_dict()
    stamps = np.array([EPOCH_NS + k * STEP_NS for k in (0, 10, 50, 100)], dtype=np.int64)
    poses = buffer.lookup_many_ns("link2", "map", stamps)
    for stamp, pose in zip(stamps.tolist(), poses, strict=True):
        got = matrix(tuple(pose[:3]), tuple(pose[3:]))
        np.testing.assert_allclose(got, pose_of_link2(log, stamp), rtol=0, atol=1e-12)
    # a static edge composed in: the tool in the camera frame
    stamp = int(stamps[1])
    static = {(t.parent, t.child): matrix(t.translation, t.rotation) for t in log.static}
    base_link2 = np.linalg.inv(
        next(
            matrix(t.translation, t.rotation)
            for t in next(m for m in log.messages if m[0] == stamp)[1]
            if t.child == "base"
        )
    ) @ pose_of_link2(log, stamp)
    want = np.linalg.inv(static[("base", "camera")]) @ base_link2 @ static[("link2", "tool")]
    pose = buffer.lookup_many_ns("tool", "camera", np.array([stamp], dtype=np.int64))[0]
    np.testing.assert_allclose(matrix(tuple(pose[:3]), tuple(pose[3:])), want, rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- tf.json


@pytest.mark.parametrize("compress", [True, False])
def test_tfjson_round_trip(tmp_path: Path, motion: MotionLog, compress: bool) -> None:
    path = write_tfjson(tmp_path / ("tf.json.gz" if compress else "tf.json"), motion, gzip=compress)
    head = path.read_bytes()[:2]
    assert (head == b"\x1f\x8b") is compress
    check_records(read_tfjson(path), motion)
    check_buffer(path, motion)


def test_tfjson_layout(tmp_path: Path, motion: MotionLog) -> None:
    import json

    path = write_tfjson(tmp_path / "tf.json", motion, gzip=False, host="panda")
    lines = path.read_text().splitlines()
    assert len(lines) == 1 + len(motion.messages)
    docs = [json.loads(line) for line in lines]
    assert [list(d) for d in docs[:2]] == [
        ["_id", "transforms", "__recorded", "__topic", "__host"]
    ] * 2
    assert docs[0]["__topic"] == "/tf_static" and docs[1]["__topic"] == "/tf"
    assert all(d["__host"] == "panda" for d in docs)
    oids = [d["_id"]["$oid"] for d in docs]
    assert len(set(oids)) == len(oids)
    assert all(len(o) == 24 and int(o, 16) >= 0 for o in oids)
    entry = docs[1]["transforms"][0]
    assert entry["header"]["frame_id"] == "/map" and entry["child_frame_id"] == "/base"
    assert entry["header"]["stamp"] == {"$date": EPOCH_NS // 1_000_000}
    assert docs[1]["__recorded"] == {"$date": EPOCH_NS // 1_000_000}
    plain = write_tfjson(tmp_path / "plain.json", motion, gzip=False, leading_slash=False)
    assert '"frame_id":"map"' in plain.read_text()
    assert read_tfjson(plain).parents == read_tfjson(path).parents


def test_tfjson_deterministic(tmp_path: Path, motion: MotionLog) -> None:
    a = write_tfjson(tmp_path / "a" / "tf.json.gz", motion).read_bytes()
    b = write_tfjson(tmp_path / "b" / "tf.json.gz", motion).read_bytes()
    assert a == b
    assert a[4:8] == b"\0\0\0\0"  # mtime 0
    assert gzip.decompress(a).count(b"\n") == 1 + len(motion.messages)
    # overwriting replaces the file and leaves no temporary behind
    write_tfjson(tmp_path / "a" / "tf.json.gz", motion)
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["tf.json.gz"]


def test_tfjson_rejects_sub_millisecond(tmp_path: Path) -> None:
    edge = TransformSample("map", "base", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    log = MotionLog(static=(), messages=((EPOCH_NS + 1, (edge,)),))
    with pytest.raises(ValueError, match=r"map -> base.*1700000000000000001.*milliseconds"):
        write_tfjson(tmp_path / "tf.json", log)
    assert not list(tmp_path.iterdir())


# --------------------------------------------------------------------------- bags


@pytest.mark.parametrize("kind", ["mcap", "rosbag1", "sqlite3"])
def test_bag_round_trip(tmp_path: Path, motion: MotionLog, kind: str) -> None:
    path = write_bag(tmp_path / "episode", motion, kind=kind)  # type: ignore[arg-type]
    assert path.is_file() if kind == "rosbag1" else (path / "metadata.yaml").is_file()
    check_records(read_bag_tf(path), motion)
    check_buffer(path, motion)
    # written twice (over the first), the bag reads back the same
    write_bag(path, motion, kind=kind)  # type: ignore[arg-type]
    check_records(read_bag_tf(path), motion)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["episode"]


@pytest.mark.parametrize(("kind", "name"), [("mcap", "motion.mcap"), ("sqlite3", "motion.db3")])
def test_bag_single_storage_file(tmp_path: Path, motion: MotionLog, kind: str, name: str) -> None:
    path = write_bag(tmp_path / name, motion, kind=kind)  # type: ignore[arg-type]
    assert path.is_file()
    check_records(read_bag_tf(path), motion)
    write_bag(path, motion, kind=kind)  # type: ignore[arg-type]
    check_records(read_bag_tf(path), motion)
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]


@pytest.mark.parametrize("kind", ["mcap", "rosbag1", "sqlite3"])
def test_bag_nanoseconds_exact(tmp_path: Path, kind: str) -> None:
    stamps = [EPOCH_NS + 1, EPOCH_NS + 999_999_999, EPOCH_NS + 1_000_000_000]
    items = [
        TransformSample("odom", "base", (float(i), 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
        for i in range(3)
    ]
    log = MotionLog(
        static=(), messages=tuple((s, (t,)) for s, t in zip(stamps, items, strict=True))
    )
    records = read_bag_tf(write_bag(tmp_path / "b", log, kind=kind))  # type: ignore[arg-type]
    assert records.stamps.tolist() == stamps
    assert not records.is_static.any()


def test_bag_static_qos(tmp_path: Path, motion: MotionLog) -> None:
    path = write_bag(tmp_path / "q", motion, kind="mcap")
    text = (path / "metadata.yaml").read_text()
    assert "/tf_static" in text and "durability: 1" in text


def test_bag_rejects_unknown_kind(tmp_path: Path, motion: MotionLog) -> None:
    with pytest.raises(ValueError, match="kind"):
        write_bag(tmp_path / "x", motion, kind="ros3")  # type: ignore[arg-type]


# --------------------------------------------------------------------------- validation


def test_backwards_stamp_names_edge() -> None:
    a = TransformSample("map", "base", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    b = TransformSample("base", "arm", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    with pytest.raises(ValueError, match=r"map -> base at stamp 2000000 ns.*increase"):
        MotionLog(static=(), messages=((2_000_000, (a, b)), (2_000_000, (a,))))
    with pytest.raises(ValueError, match=r"base -> arm at stamp 1000000 ns.*time order"):
        MotionLog(static=(), messages=((2_000_000, (a,)), (1_000_000, (b,))))
    with pytest.raises(ValueError, match=r"map -> base at stamp 5 ns.*increase"):
        MotionLog(static=(), messages=((5, (a, a)),))


def test_non_unit_quaternion_names_edge() -> None:
    bad = TransformSample("map", "base", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0 + 1e-8))
    with pytest.raises(ValueError, match=r"map -> base at stamp 40000000 ns.*unit quaternion"):
        MotionLog(static=(), messages=((40_000_000, (bad,)),))
    with pytest.raises(ValueError, match=r"map -> base \(static|map -> base at stamp 0 ns"):
        ok = TransformSample("a", "b", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
        MotionLog(static=(bad,), messages=((0, (ok,)),))
    # within tolerance is accepted
    fine = TransformSample("map", "base", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0 + 1e-10))
    MotionLog(static=(), messages=((0, (fine,)),)).check()


def test_numpy_inputs(tmp_path: Path) -> None:
    edge = TransformSample("map", "base", np.array([1.0, 2.0, 3.0]), np.array([0.0, 0.0, 0.0, 1.0]))  # type: ignore[arg-type]
    log = MotionLog(static=(), messages=((np.int64(EPOCH_NS), (edge,)),))  # type: ignore[arg-type]
    assert type(log.messages[0][0]) is int
    assert read_tfjson(write_tfjson(tmp_path / "tf.json", log, gzip=False)).stamps.tolist() == [
        EPOCH_NS
    ]
    seen = Perception(
        "designator_1",
        "Cup_1",
        "Cup",
        np.array([1.0, 2.0, 3.0]),
        np.array([0.0, 0.0, 0.0, 1.0]),  # type: ignore[arg-type]
        np.float64(T0),
    )
    top = LoggedTask(
        "UIMAPerception_1",
        "UIMAPerception",
        "UIMA-PERCEIVE",
        np.float64(T0),
        T0 + 1,
        perception=seen,
    )
    text = write_owl(tmp_path / "c.owl", top).read_text()
    assert "np." not in text and ">3.0</knowrob:m23>" in text
    assert read_tasks(tmp_path / "c.owl").tasks[0].start == T0


def test_sample_validation() -> None:
    with pytest.raises(ValueError, match="leading '/'"):
        TransformSample("/map", "base", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    with pytest.raises(ValueError, match=r"map -> base: translation"):
        TransformSample("map", "base", (0.0, math.nan, 0.0), (0.0, 0.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="own parent"):
        TransformSample("map", "map", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    edge = TransformSample("map", "base", [1, 2, 3], np.array([0.0, 0.0, 0.0, 1.0]))  # type: ignore[arg-type]
    assert edge.translation == (1.0, 2.0, 3.0) and type(edge.rotation[3]) is float
    with pytest.raises(ValueError, match="stamp"):
        MotionLog(static=(), messages=((1.5, (edge,)),))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="static"):
        MotionLog(static=(edge,), messages=())


# --------------------------------------------------------------------------- OWL

T0 = 1_396_512_489.0


def task_tree() -> LoggedTask:
    seen = Perception(
        designator_id="designator_cup1",
        object_name="Cup_1",
        object_type="Cup",
        position=(1.25, -0.375, 0.8125),
        orientation=(0.0, 0.0, 0.3826834323650898, 0.9238795325112867),
        time=T0 + 1.5,
    )
    perceive = LoggedTask(
        "UIMAPerception_p1",
        "UIMAPerception",
        "UIMA-PERCEIVE",
        T0 + 1.0,
        T0 + 1.5,
        objects=("Cup_1",),
        perception=seen,
    )
    unreachable = LoggedFailure(
        "ArmMovement_a1_failure_0", "ManipulationPoseUnreachable", T0 + 2.25
    )
    attempt = LoggedTask(
        "ArmMovement_a1",
        "ArmMovement",
        "VOLUNTARY-BODY-MOVEMENT-ARMS",
        T0 + 1.5,
        T0 + 2.25,
        objects=("designator_cup1",),
        failures_raised=(unreachable,),
    )
    retry = LoggedTask(
        "ArmMovement_a2",
        "ArmMovement",
        "VOLUNTARY-BODY-MOVEMENT-ARMS",
        T0 + 2.25,
        T0 + 4.123,
        objects=("designator_cup1",),
    )
    handling = LoggedTask(
        "WithFailureHandling_h1",
        "WithFailureHandling",
        "WITH-FAILURE-HANDLING",
        T0 + 1.5,
        T0 + 4.123,
        subtasks=(attempt, retry),
        failures_caught=(unreachable.id,),
    )
    grasp1 = LoggedTask(
        "CRAMAction_g1",
        "CRAMAction",
        "GRASP",
        T0 + 1.0,
        T0 + 4.123,
        subtasks=(perceive, handling),
        objects=("designator_cup1",),
        goal_context="(GRASP Cup_1)",
    )
    lost = LoggedFailure("ArmMovement_a3_failure_0", "ManipulationPoseUnreachable", T0 + 6.0)
    hopeless = LoggedTask(
        "ArmMovement_a3",
        "ArmMovement",
        "VOLUNTARY-BODY-MOVEMENT-ARMS",
        T0 + 5.0,
        T0 + 6.0,
        failures_raised=(lost,),
    )
    grasp2 = LoggedTask(
        "CRAMAction_g2",
        "CRAMAction",
        "GRASP",
        T0 + 5.0,
        T0 + 6.0,
        subtasks=(hopeless,),
        objects=("designator_plate",),
        goal_context='<plate & "co">',
    )
    return LoggedTask(
        "CRAMAction_top",
        "CRAMAction",
        "ANONYMOUS-TOP-LEVEL",
        T0,
        T0 + 6.5,
        subtasks=(grasp1, grasp2),
    )


def test_owl_round_trip(tmp_path: Path) -> None:
    top = task_tree()
    log = read_tasks(write_owl(tmp_path / "cram_log.owl", top, epoch_note="unix seconds"))
    got = log.by_id()
    built = list(top.walk())
    assert [t.id for t in log.tasks] == [t.id for t in built]
    parents = {c.id: t.id for t in built for c in t.subtasks}
    for want in built:
        task = got[want.id]
        assert (task.type, task.context, task.goal_context) == (
            want.type,
            want.context,
            want.goal_context,
        )
        assert task.start == pytest.approx(want.start, abs=1e-9)
        assert task.end == pytest.approx(want.end, abs=1e-9)
        assert task.parent == parents.get(want.id)
        assert task.subtasks == tuple(c.id for c in want.subtasks)
        assert task.objects == want.objects
    assert got["UIMAPerception_p1"].perception_results == ("designator_cup1",)
    assert got["UIMAPerception_p1"].perception_requests == ("designator_cup1_request",)
    assert got["ArmMovement_a1"].next == "ArmMovement_a2"
    assert got["ArmMovement_a2"].previous == "ArmMovement_a1"
    assert got["CRAMAction_g1"].next == "CRAMAction_g2" and got["CRAMAction_g1"].previous is None
    outcome = {ident: (t.outcome.succeeded, t.outcome.failures) for ident, t in got.items()}
    failure = ("ManipulationPoseUnreachable",)
    assert outcome["ArmMovement_a1"] == (False, failure)
    assert outcome["WithFailureHandling_h1"] == (True, failure)
    assert outcome["CRAMAction_g1"] == (True, failure)
    assert outcome["ArmMovement_a2"] == (True, ())
    assert outcome["UIMAPerception_p1"] == (True, ())
    assert outcome["CRAMAction_g2"] == (False, failure)
    assert outcome["CRAMAction_top"] == (False, failure)


def test_owl_conventions_and_pose(tmp_path: Path) -> None:
    top = task_tree()
    path = write_owl(tmp_path / "cram_log.owl", top)
    text = path.read_text()
    assert text.startswith('<?xml version="1.0" encoding="utf-8"?>')
    for entity in ("owl", "xsd", "knowrob", "rdfs", "rdf", "log"):
        assert f"<!ENTITY {entity} " in text
    assert '<owl:namedIndividual rdf:about="&log;CRAMAction_g1">' in text
    assert '<owl:NamedIndividual rdf:about="&log;timepoint_1396512489">' in text
    assert "&log;timepoint_1396512493.123" in text and "&log;timepoint_1396512490.5" in text
    assert '&lt;plate &amp; "co"&gt;' in text
    assert "CRAM-PLAN-FAILURES:MANIPULATION-POSE-UNREACHABLE" in text
    parser = etree.XMLParser(no_network=True, load_dtd=True, remove_comments=True)
    root = etree.parse(str(path), parser).getroot()
    timepoints = [e for e in root if str(e.tag).endswith("}NamedIndividual")]
    assert timepoints and all(resource(e, f"{RDF}type") == "TimePoint" for e in timepoints)
    assert not any(
        str(e.tag).endswith("}namedIndividual") and "#timepoint_" in e.get(f"{RDF}about", "")
        for e in root
    )
    about = {e.get(f"{RDF}about", "").rpartition("#")[2]: e for e in root}
    pose = about[resource(about["designator_cup1"], f"{KNOWROB}eventOccursAt")]
    assert resource(pose, f"{RDF}type") == "RotationMatrix3D"
    assert text_of(pose, f"{KNOWROB}relativeTo") == "map"
    got = np.array(
        [[float(text_of(pose, f"{KNOWROB}m{i}{j}")) for j in range(4)] for i in range(4)]
    )
    seen = top.subtasks[0].subtasks[0].perception
    assert seen is not None
    np.testing.assert_allclose(got, matrix(seen.position, seen.orientation), rtol=0, atol=1e-12)
    cup = about["Cup_1"]
    assert resource(cup, f"{RDF}type") == "Cup"
    assert resource(cup, f"{KNOWROB}designator") == "designator_cup1"
    failure = about["ArmMovement_a1_failure_0"]
    assert resource(failure, f"{RDF}type") == "ManipulationPoseUnreachable"
    assert "designator_plate" in about  # referenced designators are declared


def child_of(element: etree._Element, tag: str) -> etree._Element:
    found = element.find(tag)
    assert found is not None, f"no {tag} in {element.get(f'{RDF}about')}"
    return found


def resource(element: etree._Element, tag: str) -> str:
    """The local name an element's property refers to with rdf:resource."""
    return child_of(element, tag).get(f"{RDF}resource", "").rpartition("#")[2]


def text_of(element: etree._Element, tag: str) -> str:
    return child_of(element, tag).text or ""


def test_owl_deterministic(tmp_path: Path) -> None:
    a = write_owl(tmp_path / "a.owl", task_tree()).read_bytes()
    b = write_owl(tmp_path / "b.owl", task_tree()).read_bytes()
    assert a == b


def test_owl_validation(tmp_path: Path) -> None:
    ok = LoggedTask("T_1", "CRAMAction", "X", 1.0, 2.0)
    with pytest.raises(ValueError, match="before it starts"):
        write_owl(tmp_path / "x.owl", LoggedTask("T_1", "CRAMAction", "X", 2.0, 1.0))
    with pytest.raises(ValueError, match="used twice"):
        write_owl(
            tmp_path / "x.owl", LoggedTask("T_0", "CRAMAction", "X", 1.0, 2.0, subtasks=(ok, ok))
        )
    with pytest.raises(ValueError, match="not raised by it or below"):
        write_owl(
            tmp_path / "x.owl",
            LoggedTask("T_0", "CRAMAction", "X", 1.0, 2.0, failures_caught=("F",)),
        )
    with pytest.raises(ValueError, match="expected a name"):
        write_owl(tmp_path / "x.owl", LoggedTask("T 0", "CRAMAction", "X", 1.0, 2.0))
    with pytest.raises(ValueError, match="'--'"):
        write_owl(tmp_path / "x.owl", ok, epoch_note="a -- b")
    assert not list(tmp_path.iterdir())


def test_owl_one_object_seen_twice_is_one_individual(tmp_path: Path) -> None:
    def perceive(task_id: str, designator: str, start: float, object_type: str) -> LoggedTask:
        seen = Perception(
            designator, "Cup_stable1", object_type, (1.0, 0.0, 0.8), (0, 0, 0, 1), start
        )
        return LoggedTask(task_id, "UIMAPerception", "UIMA-PERCEIVE", start, start, perception=seen)

    first, second = perceive("P_1", "d_1", T0, "Cup"), perceive("P_2", "d_2", T0 + 1, "Cup")
    top = LoggedTask("T_0", "CRAMAction", "X", T0, T0 + 2, subtasks=(first, second))
    path = write_owl(tmp_path / "x.owl", top)
    root = etree.parse(
        str(path), etree.XMLParser(no_network=True, load_dtd=True, remove_comments=True)
    ).getroot()
    cups = [e for e in root if e.get(f"{RDF}about", "").endswith("#Cup_stable1")]
    assert len(cups) == 1
    links = [
        e.get(f"{RDF}resource", "").rpartition("#")[2] for e in cups[0].iter(f"{KNOWROB}designator")
    ]
    assert links == ["d_1", "d_2"]
    log = read_tasks(path).by_id()
    assert log["P_1"].perception_results == ("d_1",) and log["P_2"].perception_results == ("d_2",)
    clash = perceive("P_2", "d_2", T0 + 1, "Box")
    with pytest.raises(ValueError, match="perceived as a 'Box', before as a 'Cup'"):
        write_owl(
            tmp_path / "y.owl",
            LoggedTask("T_0", "CRAMAction", "X", T0, T0 + 2, subtasks=(first, clash)),
        )
    task_named_so = LoggedTask("Cup_stable1", "CRAMAction", "X", T0, T0)
    with pytest.raises(ValueError, match="used twice"):
        write_owl(
            tmp_path / "z.owl",
            LoggedTask("T_0", "CRAMAction", "X", T0, T0 + 2, subtasks=(task_named_so, first)),
        )


def test_names() -> None:
    assert timepoint_name(1396512489.0) == "timepoint_1396512489"
    assert timepoint_name(1396512489.1) == "timepoint_1396512489.1"
    assert timepoint_name(1396512489.0004) == "timepoint_1396512489"
    assert timepoint_name(11.604) == "timepoint_11.604"
    assert failure_label("ObjectNotFound") == "CRAM-PLAN-FAILURES:OBJECT-NOT-FOUND"
    with pytest.raises(ValueError):
        timepoint_name(-1.0)


def test_truth(tmp_path: Path) -> None:
    import json

    path = write_truth(tmp_path / "truth.json", {"b": [0.1, 2], "a": {"y": 1, "x": None}})
    text = path.read_text()
    assert json.loads(text) == {"a": {"x": None, "y": 1}, "b": [0.1, 2]}
    assert text.index('"a"') < text.index('"b"') and text.index('"x"') < text.index('"y"')
    with pytest.raises(ValueError):
        write_truth(tmp_path / "bad.json", {"x": math.nan})
    assert not (tmp_path / "bad.json").exists()
