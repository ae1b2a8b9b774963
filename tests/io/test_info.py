"""What a log holds (robomem.io.info), checked against the logs read independently."""

from __future__ import annotations

import gzip
import json
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
from lxml import etree

from robomem.errors import FormatError, SourceNotFoundError
from robomem.io.info import MotionLogInfo, TaskLogInfo, describe

ROOT = Path(__file__).resolve().parents[2]
SIM = ROOT / "examples" / "data" / "sim"
PR2 = ROOT / "examples" / "data" / "pr2-grasp"
SHARED = ROOT.parent / "shared" / "data"


def need_shared(*parts: str) -> Path:
    path = SHARED.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"{path} is absent (../shared is not beside this checkout)")
    return path


def tfjson_by_hand(path: Path) -> dict[str, Any]:
    """Documents, and per child frame: parent, static, transforms, first/last stamp (s)."""
    documents = 0
    edges: dict[str, dict[str, Any]] = {}
    with gzip.open(path, "rt") as stream:
        for line in stream:
            if not line.strip():
                continue
            documents += 1
            doc = json.loads(line)
            static = doc["__topic"] == "/tf_static"
            for item in doc["transforms"]:
                child = item["child_frame_id"].lstrip("/")
                stamp = item["header"]["stamp"]["$date"] / 1000
                edge = edges.setdefault(
                    child,
                    {
                        "parent": item["header"]["frame_id"].lstrip("/"),
                        "static": static,
                        "n": 0,
                        "stamps": [],
                    },
                )
                edge["n"] += 1
                edge["stamps"].append(stamp)
    return {"documents": documents, "edges": edges}


@pytest.mark.parametrize(
    "log", [PR2 / "tf.json.gz", *sorted(SIM.glob("experiment-*/tf.json.gz"))], ids=str
)
def test_a_tfjson_log_is_described_as_its_lines_say(log):
    expected = tfjson_by_hand(log)
    info = describe(log)
    assert isinstance(info, MotionLogInfo) and info.kind == "motion" and info.format == "tfjson"
    assert info.messages == expected["documents"]
    edges = expected["edges"]
    assert info.transforms == sum(e["n"] for e in edges.values())
    frames = set(edges) | {e["parent"] for e in edges.values()}
    assert set(info.frames) == frames
    assert set(info.roots) == frames - set(edges)
    assert {e.child: e.parent for e in info.edges} == {c: e["parent"] for c, e in edges.items()}
    for edge in info.edges:
        truth = edges[edge.child]
        assert edge.static == truth["static"], edge.child
        assert edge.transforms == truth["n"], edge.child
        if not edge.static:
            assert edge.first == pytest.approx(min(truth["stamps"]), abs=1e-6)
            assert edge.last == pytest.approx(max(truth["stamps"]), abs=1e-6)
            assert edge.rate == pytest.approx(
                (truth["n"] - 1) / (max(truth["stamps"]) - min(truth["stamps"]))
            )
        else:
            assert edge.first is None and edge.rate is None
    moving = [s for e in edges.values() if not e["static"] for s in e["stamps"]]
    assert info.start == pytest.approx(min(moving), abs=1e-6)
    assert info.end == pytest.approx(max(moving), abs=1e-6)
    assert info.duration == pytest.approx(max(moving) - min(moving), abs=1e-6)
    # The tree lists every edge once, each child below its parent.
    order = [e.child for e in info.edges]
    assert sorted(order) == sorted(edges)
    for k, edge in enumerate(info.edges):
        assert edge.parent in info.roots or order.index(edge.parent) < k
    lines = info.tree_lines()
    assert len(lines) == len(frames)
    assert lines[0] == info.roots[0]
    assert json.loads(json.dumps(info.to_json()))["edges"][0]["child"] == info.edges[0].child


def bag_by_hand(path: Path) -> dict[str, Any]:
    """Every message read with rosbags: per topic counts, per child transforms and stamps."""
    from rosbags.highlevel import AnyReader

    topics: Counter[tuple[str, str]] = Counter()
    edges: dict[str, dict[str, Any]] = {}
    with AnyReader([path]) as reader:
        for conn, _, raw in reader.messages():
            topics[conn.topic, conn.msgtype] += 1
            if conn.topic not in ("/tf", "/tf_static"):
                continue
            for item in reader.deserialize(raw, conn.msgtype).transforms:
                edge = edges.setdefault(
                    item.child_frame_id.lstrip("/"),
                    {
                        "parent": item.header.frame_id.lstrip("/"),
                        "static": conn.topic == "/tf_static",
                        "n": 0,
                        "stamps": [],
                    },
                )
                edge["n"] += 1
                stamp = item.header.stamp
                edge["stamps"].append(stamp.sec + stamp.nanosec * 1e-9)
    return {"topics": topics, "edges": edges}


@pytest.mark.parametrize(
    ("parts", "fmt"),
    [
        (("bags", "tf_example.bag"), "rosbag1"),
        (("bags", "tf_example"), "rosbag2"),
        (("bags", "nav2_turtlebot.mcap"), "mcap"),
    ],
)
def test_a_bag_is_described_as_its_messages_say(parts, fmt):
    bag = need_shared(*parts)
    expected = bag_by_hand(bag)
    info = describe(bag)
    assert isinstance(info, MotionLogInfo) and info.format == fmt
    assert {(t.topic, t.type): t.messages for t in info.topics} == dict(expected["topics"])
    tf_messages = sum(n for (topic, _), n in expected["topics"].items() if "tf" in topic)
    assert info.messages == tf_messages
    edges = expected["edges"]
    assert info.transforms == sum(e["n"] for e in edges.values())
    assert len(info.frames) == len(set(edges) | {e["parent"] for e in edges.values()})
    for edge in info.edges:
        truth = edges[edge.child]
        assert (edge.parent, edge.static, edge.transforms) == (
            truth["parent"],
            truth["static"],
            truth["n"],
        )
        if not edge.static:
            assert edge.first == pytest.approx(min(truth["stamps"]), abs=1e-6)
            assert edge.last == pytest.approx(max(truth["stamps"]), abs=1e-6)
    moving = [s for e in edges.values() if not e["static"] for s in e["stamps"]]
    assert (info.start, info.end) == pytest.approx((min(moving), max(moving)), abs=1e-6)


def test_the_nav2_tree_has_all_34_frames_under_map():
    info = describe(need_shared("bags", "nav2_turtlebot.mcap"))
    assert len(info.frames) == 34 and info.roots == ("map",)
    lines = info.tree_lines()
    assert len(lines) == 34
    assert lines[1].startswith("└─ odom") and "moving" in lines[1]
    assert any(line.strip().startswith("│") and "oakd_link" in line for line in lines)


def tasks_by_hand(owl: Path) -> tuple[Counter[str], float, float]:
    """taskContext values of every individual that has one, and the span of their times."""
    rdf = "{http://www.w3.org/1999/02/22-rdf-syntax-ns#}"
    contexts: Counter[str] = Counter()
    times: list[float] = []
    for element in etree.parse(str(owl)).getroot():
        values = {etree.QName(child).localname: child for child in element}
        if "taskContext" not in values:
            continue
        contexts[values["taskContext"].text.strip()] += 1
        for name in ("startTime", "endTime"):
            ref = values[name].get(f"{rdf}resource")
            times.append(float(ref.rsplit("timepoint_", 1)[1]))
    return contexts, min(times), max(times)


@pytest.mark.parametrize("folder", sorted(SIM.glob("experiment-*")), ids=lambda p: p.name)
def test_a_task_log_is_counted_by_context_and_outcome(folder):
    contexts, first, last = tasks_by_hand(folder / "task_log.owl")
    info = describe(folder / "task_log.owl")
    assert isinstance(info, TaskLogInfo) and info.kind == "tasks"
    counted: Counter[str] = Counter()
    for group in info.groups:
        counted[group.context or ""] += group.tasks
    assert counted == contexts
    assert info.tasks == sum(contexts.values())
    assert (info.start, info.end) == (first, last)
    # The grasps' outcomes are the simulator's truth.
    truth = Counter(
        e["outcome"] for e in json.loads((folder / "truth.json").read_text())["episodes"]
    )
    grasps = next(g for g in info.groups if g.context == "GRASP")
    assert grasps.outcomes == {k: truth[k] for k in ("succeeded", "failed") if truth[k]}
    assert sum(info.outcomes.values()) == info.tasks
    assert json.loads(json.dumps(info.to_json()))["tasks"] == info.tasks


def test_describe_tells_bad_input(tmp_path):
    with pytest.raises(SourceNotFoundError, match="missing"):
        describe(tmp_path / "missing.bag")
    odd = tmp_path / "notes.txt"
    odd.write_bytes(b"PK\x03\x04 a zip file")
    with pytest.raises(FormatError, match="not a motion log"):
        describe(odd)
    bad = tmp_path / "tf.json"
    with gzip.open(PR2 / "tf.json.gz", "rt") as stream:
        good = [next(stream) for _ in range(3)]
    bad.write_text("{oops\n" + "".join(good))
    with pytest.raises(FormatError, match="line 1: malformed JSON"):
        describe(bad)
    info = describe(bad, on_error="skip")
    assert isinstance(info, MotionLogInfo)
    assert info.skipped == {"malformed JSON": (1, f"{bad}, line 1")}
    assert info.transforms == sum(len(json.loads(line)["transforms"]) for line in good)
