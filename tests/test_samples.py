"""The sample-data generator: formats, invariants, and truth checked independently.

The forward kinematics in ``truth.json`` is checked against a composition of the logged
tf.json transforms with scipy rotations, and outcomes against the OWL log's own
failure links, so neither check reuses the generator's code.
"""

from __future__ import annotations

import gzip
import hashlib
import importlib.util
import json
import re
from collections import defaultdict
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from lxml import etree
from scipy.spatial.transform import Rotation

from robomem.errors import UsageError
from robomem.samples import (
    APPROACH_FAMILIES,
    REFERENCE_FRAME,
    WRIST_FRAME,
    SampleTruth,
    generate_experiment,
)

ROOT = Path(__file__).resolve().parent.parent
BUNDLED = ROOT / "examples" / "data" / "pr2-grasp"
FILES = ("task_log.owl", "tf.json.gz", "truth.json")

NS = {
    "rdf": "http://www.w3.org/1999/02/22-rdf-syntax-ns#",
    "owl": "http://www.w3.org/2002/07/owl#",
    "knowrob": "http://knowrob.org/kb/knowrob.owl#",
    "rdfs": "http://www.w3.org/2000/01/rdf-schema#",
}
LOG = "http://knowrob.org/kb/cram_log.owl#"
RDF_ABOUT = f"{{{NS['rdf']}}}about"
RDF_RESOURCE = f"{{{NS['rdf']}}}resource"

WRIST_CHAIN = (
    "base_link",
    "torso_lift_link",
    "r_shoulder_pan_link",
    "r_shoulder_lift_link",
    "r_upper_arm_roll_link",
    "r_upper_arm_link",
    "r_elbow_flex_link",
    "r_forearm_roll_link",
    "r_forearm_link",
    "r_wrist_flex_link",
    "r_wrist_roll_link",
)
HEX24 = re.compile(r"[0-9a-f]{24}")


@dataclass
class Experiment:
    folder: Path
    truth: SampleTruth
    docs: list[dict[str, Any]]
    lines: list[str]


def _read(folder: Path, truth: SampleTruth) -> Experiment:
    text = gzip.decompress((folder / "tf.json.gz").read_bytes()).decode("utf-8")
    lines = text.splitlines()
    return Experiment(folder, truth, [json.loads(line) for line in lines], lines)


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> Experiment:
    folder = tmp_path_factory.mktemp("small")
    return _read(folder, generate_experiment(folder, n_grasps=4, seed=2))


@pytest.fixture(scope="module")
def bundled() -> Experiment:
    truth = SampleTruth.from_json((BUNDLED / "truth.json").read_text(encoding="utf-8"))
    return _read(BUNDLED, truth)


@pytest.fixture(params=["small", "bundled"])
def experiment(request: pytest.FixtureRequest) -> Experiment:
    return request.getfixturevalue(request.param)  # type: ignore[no-any-return]


def _edges(docs: list[dict[str, Any]]) -> dict[tuple[str, str], list[tuple[int, dict[str, Any]]]]:
    """(parent, child) → [(stamp_ms, transform)] in file order."""
    edges: dict[tuple[str, str], list[tuple[int, dict[str, Any]]]] = defaultdict(list)
    for doc in docs:
        for entry in doc["transforms"]:
            key = (entry["header"]["frame_id"], entry["child_frame_id"])
            edges[key].append((entry["header"]["stamp"]["$date"], entry["transform"]))
    return edges


# --------------------------------------------------------------------------- determinism


def test_same_seed_gives_byte_identical_files(tmp_path: Path) -> None:
    generate_experiment(tmp_path / "a", n_grasps=3, seed=11)
    generate_experiment(tmp_path / "b", n_grasps=3, seed=11)
    for name in FILES:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    generate_experiment(tmp_path / "c", n_grasps=3, seed=12)
    assert (tmp_path / "c" / "tf.json.gz").read_bytes() != (
        tmp_path / "a" / "tf.json.gz"
    ).read_bytes()


def test_gzip_header_has_no_time_and_no_name(small: Experiment) -> None:
    header = (small.folder / "tf.json.gz").read_bytes()[:10]
    assert header[:3] == b"\x1f\x8b\x08"
    assert header[3] == 0  # no FNAME, no FEXTRA …
    assert header[4:8] == b"\x00\x00\x00\x00"  # mtime 0


def test_bad_arguments_raise_usage_error(tmp_path: Path) -> None:
    for kwargs in ({"n_grasps": 0}, {"n_grasps": 2.0}, {"seed": -1}, {"n_grasps": True}):
        with pytest.raises(UsageError):
            generate_experiment(tmp_path, **kwargs)


def test_truth_json_round_trips(small: Experiment) -> None:
    text = (small.folder / "truth.json").read_text(encoding="utf-8")
    assert text == small.truth.to_json()
    assert SampleTruth.from_json(text).to_json() == text
    with pytest.raises(UsageError):
        SampleTruth.from_json('{"format": "other"}')


# --------------------------------------------------------------------------- tf.json


def test_tf_lines_have_the_mongoexport_layout(experiment: Experiment) -> None:
    topics = []
    for line, doc in zip(experiment.lines, experiment.docs, strict=True):
        # compact separators, floats as repr: re-serialising gives the same text
        assert json.dumps(doc, separators=(",", ":")) == line
        assert list(doc) == ["_id", "transforms", "__recorded", "__topic", "__host"]
        assert list(doc["_id"]) == ["$oid"]
        assert HEX24.fullmatch(doc["_id"]["$oid"])
        assert list(doc["__recorded"]) == ["$date"]
        assert doc["__host"] == "pr2"
        topics.append(doc["__topic"])
        assert doc["transforms"]
        for entry in doc["transforms"]:
            assert list(entry) == ["header", "child_frame_id", "transform"]
            header = entry["header"]
            assert list(header) == ["seq", "stamp", "frame_id"]
            assert isinstance(header["seq"], int)
            assert list(header["stamp"]) == ["$date"]
            stamp = header["stamp"]["$date"]
            assert isinstance(stamp, int)
            assert doc["__recorded"]["$date"] >= stamp
            assert header["frame_id"].startswith("/")
            assert entry["child_frame_id"].startswith("/")
            assert list(entry["transform"]) == ["translation", "rotation"]
            assert list(entry["transform"]["translation"]) == ["x", "y", "z"]
            assert list(entry["transform"]["rotation"]) == ["x", "y", "z", "w"]
            values = [*entry["transform"]["translation"].values()]
            values += entry["transform"]["rotation"].values()
            assert all(isinstance(v, float) for v in values)
        stamps = {e["header"]["stamp"]["$date"] for e in doc["transforms"]}
        assert len(stamps) == 1  # one document, one instant
    assert topics[0] == "/tf_static"
    assert topics.count("/tf_static") == 1
    assert set(topics[1:]) == {"/tf"}
    oids = [doc["_id"]["$oid"] for doc in experiment.docs]
    assert len(set(oids)) == len(oids)


def test_stamps_strictly_increase_per_edge(experiment: Experiment) -> None:
    for edge, samples in _edges(experiment.docs).items():
        stamps = np.array([stamp for stamp, _ in samples])
        assert np.all(np.diff(stamps) > 0), edge


def test_quaternions_are_unit(experiment: Experiment) -> None:
    for samples in _edges(experiment.docs).values():
        for _, transform in samples:
            q = np.array(list(transform["rotation"].values()))
            assert abs(np.linalg.norm(q) - 1.0) < 1e-12


def test_frames_form_a_tree_with_static_edges(experiment: Experiment) -> None:
    edges = _edges(experiment.docs)
    parents: dict[str, str] = {}
    for parent, child in edges:
        assert child not in parents, f"{child} has two parents"
        parents[child] = parent
    for upper, lower in pairwise(WRIST_CHAIN):
        assert parents["/" + lower] == "/" + upper
    assert parents["/base_link"] == "/base_footprint"
    assert parents["/base_footprint"] == "/odom_combined"
    children: dict[str, int] = defaultdict(int)
    for parent in parents.values():
        children[parent] += 1
    assert max(children.values()) >= 2  # side branches: head, left arm
    assert {"/head_pan_link", "/head_tilt_link", "/l_shoulder_pan_link"} <= set(parents)
    static = {
        (e["header"]["frame_id"], e["child_frame_id"]) for e in experiment.docs[0]["transforms"]
    }
    assert ("/r_upper_arm_roll_link", "/r_upper_arm_link") in static
    assert ("/r_forearm_roll_link", "/r_forearm_link") in static
    for edge in static:
        assert len(edges[edge]) == 1  # published once, never on /tf


def test_all_dynamic_frames_are_dumped_once_a_second(experiment: Experiment) -> None:
    dynamic = {
        (e["header"]["frame_id"], e["child_frame_id"])
        for doc in experiment.docs[1:]
        for e in doc["transforms"]
    }
    start = experiment.docs[1]["transforms"][0]["header"]["stamp"]["$date"]
    by_stamp = {
        doc["transforms"][0]["header"]["stamp"]["$date"]: doc for doc in experiment.docs[1:]
    }
    last = max(by_stamp)
    dumps = range(start, last + 1, 1000)
    assert len(dumps) > 10
    for stamp in dumps:
        edges = {
            (e["header"]["frame_id"], e["child_frame_id"]) for e in by_stamp[stamp]["transforms"]
        }
        assert edges == dynamic, stamp
    # between dumps, only what moved: the tucked left arm never appears
    left = ("/torso_lift_link", "/l_shoulder_pan_link")
    left_stamps = [stamp for stamp, _ in _edges(experiment.docs)[left]]
    assert left_stamps == list(dumps)


def test_base_stands_still_during_grasps(experiment: Experiment) -> None:
    base = _edges(experiment.docs)[("/odom_combined", "/base_footprint")]
    for task in experiment.truth.grasps:
        inside = [t for stamp, t in base if task.start * 1000 <= stamp <= task.end * 1000]
        assert inside
        assert all(t == inside[0] for t in inside), task.id
    assert len({json.dumps(t) for _, t in base}) > 100  # but it does drive in between


# --------------------------------------------------------------------------- task_log.owl


def _owl(folder: Path) -> dict[str, dict[str, list[str]]]:
    """Individual local name → property local name → values (resources' local names)."""
    tree = etree.parse(str(folder / "task_log.owl"))
    individuals: dict[str, dict[str, list[str]]] = {}
    for element in tree.getroot():
        if not isinstance(element.tag, str) or RDF_ABOUT not in element.attrib:
            continue
        about = element.get(RDF_ABOUT)
        assert about is not None
        if not about.startswith(LOG):
            continue
        props: dict[str, list[str]] = defaultdict(list)
        props["_element"].append(etree.QName(element).localname)
        for child in element:
            name = etree.QName(child).localname
            resource = child.get(RDF_RESOURCE)
            if resource is not None:
                local = resource.rsplit("#", 1)[1]
                props[name].append(local)
            else:
                props[name].append(child.text or "")
        individuals[about[len(LOG) :]] = dict(props)
    return individuals


def test_owl_is_well_formed_with_the_vocabulary_of_the_real_log(experiment: Experiment) -> None:
    text = (experiment.folder / "task_log.owl").read_text(encoding="utf-8")
    assert text.startswith('<?xml version="1.0" encoding="utf-8"?>\n\n<!DOCTYPE rdf:RDF [')
    assert '<!ENTITY log "http://knowrob.org/kb/cram_log.owl#" >' in text
    individuals = _owl(experiment.folder)
    grasps = [
        name
        for name, props in individuals.items()
        if props.get("type") == ["CRAMAction"] and props.get("taskContext") == ["GRASP"]
    ]
    assert len(grasps) == experiment.truth.n_grasps
    top = [n for n, p in individuals.items() if p.get("taskContext") == ["ANONYMOUS-TOP-LEVEL"]]
    assert len(top) == 1
    for name, props in individuals.items():
        kind = props["_element"][0]
        if name.startswith("timepoint_"):
            assert kind == "NamedIndividual"
            assert props["type"] == ["TimePoint"]
        else:
            assert kind == "namedIndividual"
        if "startTime" in props and "endTime" in props:
            start = int(props["startTime"][0].removeprefix("timepoint_"))
            end = int(props["endTime"][0].removeprefix("timepoint_"))
            assert start <= end, name
            if name in grasps:
                assert start < end
        for prop, values in props.items():
            if prop in {"_element", "taskContext", "type", "label"}:
                continue
            for value in values:
                assert value in individuals, f"{name} {prop} → {value} is not defined"
        if name.startswith("designator_"):
            assert props["type"] == ["CRAMDesignator"]
    for name in grasps:
        assert len(individuals[name]["objectActedOn"]) == 1


def test_owl_tasks_and_outcomes_agree_with_truth(experiment: Experiment) -> None:
    individuals = _owl(experiment.folder)
    tasks = {n: p for n, p in individuals.items() if "taskContext" in p}
    truth = {task.id: task for task in experiment.truth.tasks}
    assert set(tasks) == set(truth)
    parent_of = {child: name for name, p in tasks.items() for child in p.get("subAction", [])}

    def ancestors(name: str) -> list[str]:
        chain = [name]
        while chain[-1] in parent_of:
            chain.append(parent_of[chain[-1]])
        return chain

    raised = {failure: name for name, p in tasks.items() for failure in p.get("eventFailure", [])}
    caught = {failure: name for name, p in tasks.items() for failure in p.get("caughtFailure", [])}
    for failure, catcher in caught.items():
        assert catcher in ancestors(raised[failure])
    for failure in raised:
        assert failure == f"{raised[failure]}_failure_0"
        assert individuals[failure]["type"] == ["ManipulationPoseUnreachable"]
        assert individuals[failure]["label"] == ["CRAM-PLAN-FAILURES:MANIPULATION-POSE-UNREACHABLE"]
    for name, props in tasks.items():
        expected = truth[name]
        assert props["type"] == [expected.type]
        assert props["taskContext"] == [expected.context]
        assert props["startTime"] == [f"timepoint_{expected.start}"]
        assert props["endTime"] == [f"timepoint_{expected.end}"]
        assert tuple(props.get("subAction", [])) == expected.subtasks
        assert parent_of.get(name) == expected.parent
        inside = [f for f, raiser in raised.items() if name in ancestors(raiser)]
        unrecovered = [f for f in inside if f not in caught or name not in ancestors(caught[f])]
        assert expected.succeeded == (not unrecovered), name
        assert bool(expected.failures) == bool(inside)
        siblings = tasks[parent_of[name]]["subAction"] if name in parent_of else [name]
        position = siblings.index(name)
        assert props.get("previousAction", []) == siblings[max(position - 1, 0) : position]
        assert props.get("nextAction", []) == siblings[position + 1 : position + 2]


# --------------------------------------------------------------------------- truth


def _compose_wrist(docs: list[dict[str, Any]], stamps: np.ndarray) -> tuple[np.ndarray, Rotation]:
    """Wrist in base_link at ``stamps`` from the latest logged transform of each edge."""
    edges = _edges(docs)
    positions = np.zeros((len(stamps), 3))
    rotation = Rotation.identity(len(stamps))
    for upper, lower in pairwise(WRIST_CHAIN):
        samples = edges[("/" + upper, "/" + lower)]
        edge_stamps = np.array([stamp for stamp, _ in samples])
        if len(samples) == 1:  # a static edge
            index = np.zeros(len(stamps), dtype=int)
        else:
            index = np.searchsorted(edge_stamps, stamps, side="right") - 1
            assert np.all(index >= 0)
        t = np.array([list(samples[i][1]["translation"].values()) for i in index])
        q = np.array([list(samples[i][1]["rotation"].values()) for i in index])
        positions = positions + rotation.apply(t)
        rotation = rotation * Rotation.from_quat(q)
    return positions, rotation


def test_truth_covers_every_tf_stamp_of_each_grasp_window(experiment: Experiment) -> None:
    tf_stamps = [
        doc["transforms"][0]["header"]["stamp"]["$date"]
        for doc in experiment.docs
        if doc["__topic"] == "/tf"
    ]
    grasps = experiment.truth.grasps
    assert set(experiment.truth.wrist) == {task.id for task in grasps}
    for task in grasps:
        samples = experiment.truth.wrist[task.id]
        expected = [s for s in tf_stamps if task.start * 1000 <= s <= task.end * 1000]
        assert samples.stamps_ms.tolist() == expected
        assert samples.positions.shape == (len(expected), 3)
        assert samples.orientations.shape == (len(expected), 4)
        assert np.allclose(np.linalg.norm(samples.orientations, axis=1), 1.0, atol=1e-12)


def test_truth_fk_agrees_with_composed_tf_at_dump_stamps(experiment: Experiment) -> None:
    first = experiment.docs[1]["transforms"][0]["header"]["stamp"]["$date"]
    chain = {("/" + a, "/" + b) for a, b in pairwise(WRIST_CHAIN)}
    dynamic_chain = chain - {
        (e["header"]["frame_id"], e["child_frame_id"]) for e in experiment.docs[0]["transforms"]
    }
    by_stamp = {
        doc["transforms"][0]["header"]["stamp"]["$date"]: doc for doc in experiment.docs[1:]
    }
    for task in experiment.truth.grasps:
        samples = experiment.truth.wrist[task.id]
        dumps = [i for i, s in enumerate(samples.stamps_ms.tolist()) if (s - first) % 1000 == 0]
        assert len(dumps) >= 3
        for i in dumps:  # every chain edge is stamped exactly here
            stamp = int(samples.stamps_ms[i])
            edges = {
                (e["header"]["frame_id"], e["child_frame_id"])
                for e in by_stamp[stamp]["transforms"]
            }
            assert dynamic_chain <= edges
        positions, rotation = _compose_wrist(experiment.docs, samples.stamps_ms[dumps])
        np.testing.assert_allclose(samples.positions[dumps], positions, rtol=0, atol=1e-12)
        dots = np.abs(np.sum(rotation.as_quat() * samples.orientations[dumps], axis=1))
        np.testing.assert_allclose(dots, 1.0, rtol=0, atol=1e-12)


def test_truth_fk_agrees_with_composed_tf_everywhere(experiment: Experiment) -> None:
    for task in experiment.truth.grasps:
        samples = experiment.truth.wrist[task.id]
        positions, rotation = _compose_wrist(experiment.docs, samples.stamps_ms)
        np.testing.assert_allclose(samples.positions, positions, rtol=0, atol=1e-12)
        dots = np.abs(np.sum(rotation.as_quat() * samples.orientations, axis=1))
        np.testing.assert_allclose(dots, 1.0, rtol=0, atol=1e-12)


def test_grasps_move_the_wrist_smoothly_through_distinct_families(bundled: Experiment) -> None:
    grasps = bundled.truth.grasps
    assert {task.approach for task in grasps} == set(APPROACH_FAMILIES)
    ends = defaultdict(list)
    for task in grasps:
        samples = bundled.truth.wrist[task.id]
        assert 0.1 < np.linalg.norm(samples.positions[-1] - samples.positions[0]) < 1.5
        steps = np.linalg.norm(np.diff(samples.positions, axis=0), axis=1)
        assert steps.max() < 0.05  # metres per 20 ms tick: no jumps
        if task.succeeded:
            ends[task.approach].append(samples.positions[-1])
    # the wrist's final positions cluster by family
    centres = {family: np.mean(points, axis=0) for family, points in ends.items()}
    for family, points in ends.items():
        for point in points:
            own = np.linalg.norm(point - centres[family])
            other = min(np.linalg.norm(point - c) for f, c in centres.items() if f != family)
            assert own < other


# --------------------------------------------------------------------------- bundled set


def _content_hashes(folder: Path) -> dict[str, str]:
    return {
        "task_log.owl": hashlib.sha256((folder / "task_log.owl").read_bytes()).hexdigest(),
        "truth.json": hashlib.sha256((folder / "truth.json").read_bytes()).hexdigest(),
        # the decompressed text: zlib builds may compress the same bytes differently
        "tf.json": hashlib.sha256(
            gzip.decompress((folder / "tf.json.gz").read_bytes())
        ).hexdigest(),
    }


def test_bundled_folder_is_what_the_script_regenerates(tmp_path: Path) -> None:
    spec = importlib.util.spec_from_file_location(
        "make_sample_data", ROOT / "examples" / "make_sample_data.py"
    )
    assert spec is not None and spec.loader is not None
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    assert script.OUT_DIR == BUNDLED
    generate_experiment(tmp_path, n_grasps=script.N_GRASPS, seed=script.SEED)
    assert _content_hashes(tmp_path) == _content_hashes(BUNDLED)


def test_bundled_folder_is_small_and_varied(bundled: Experiment) -> None:
    total = sum((BUNDLED / name).stat().st_size for name in FILES)
    assert total <= 10 * 1024 * 1024
    assert sorted(p.name for p in BUNDLED.iterdir()) == sorted(FILES)
    grasps = bundled.truth.grasps
    assert any(not task.succeeded for task in grasps)
    assert any(task.succeeded and task.failures for task in grasps)  # recovered
    assert any(task.succeeded and not task.failures for task in grasps)
    assert sum(task.context == "PUTDOWN" for task in bundled.truth.tasks) == sum(
        task.succeeded for task in grasps
    )
    assert WRIST_FRAME == "r_wrist_roll_link"
    assert REFERENCE_FRAME == "base_link"
