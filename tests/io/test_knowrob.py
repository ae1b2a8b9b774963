"""Tests of the KnowRob / CRAM OWL task-log reader.

Values asserted on the real logs were read by hand from the files (grep), not taken
from the reader's output.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest
from lxml import etree

from robomem.errors import FormatError, RecordError, SourceNotFoundError, UsageError
from robomem.io import knowrob
from robomem.io.knowrob import TaskLog, parse_timepoint, read_tasks
from robomem.model import Outcome

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "knowrob"
PICK_AND_PLACE = DATA / "pick-and-place" / "cram_log.owl"
TABLESETTING = DATA / "tablesetting" / "sim_exp1.owl"
PANCAKE = DATA / "pancakemaking" / "pf_1.owl"

KNOWROB = "http://knowrob.org/kb/knowrob.owl#"
LOG = "http://knowrob.org/kb/cram_log.owl#"
IAS_KNOWROB = "http://ias.cs.tum.edu/kb/knowrob.owl#"
IAS_LOG = "http://ias.cs.tum.edu/kb/cram_log.owl#"


def _needs(path: Path) -> Path:
    if not path.is_file():
        pytest.skip(f"shared KnowRob data not found at {path.resolve()} (../shared is absent)")
    return path


@pytest.fixture(scope="module")
def pick_and_place() -> TaskLog:
    return read_tasks(_needs(PICK_AND_PLACE))


def _shared_logs() -> list[Path]:
    return sorted(DATA.glob("**/*.owl")) if DATA.is_dir() else []


@pytest.mark.parametrize(
    "path", _shared_logs() or [DATA / "absent.owl"], ids=lambda p: p.relative_to(DATA).as_posix()
)
def test_every_shared_log_reads_by_default(path: Path) -> None:
    # Every task log put in ../shared/data/knowrob (the public collection's, as a user
    # downloads them) reads by default: every task, nothing skipped. What the log leaves
    # out may be counted in incomplete; each kind is one this reader documents.
    log = read_tasks(_needs(path))
    assert log.tasks and log.skipped == {}
    assert set(log.incomplete) <= {
        knowrob._UNDEFINED_FAILURE,
        knowrob._UNTYPED_TASK,
        knowrob._CUT_OFF_TASK,
        knowrob._NEVER_ENDED_TASK,
    }


# ---------------------------------------------------------------- inline documents


def owl(body: str, *, knowrob_ns: str = KNOWROB, log_ns: str = LOG, extra_dtd: str = "") -> str:
    """A CRAM-style document: internal DTD entities, then the individuals in ``body``."""
    return f"""<?xml version="1.0" encoding="utf-8"?>
<!DOCTYPE rdf:RDF [
    <!ENTITY xsd "http://www.w3.org/2001/XMLSchema#" >
    <!ENTITY knowrob "{knowrob_ns}" >
    <!ENTITY log "{log_ns}" >{extra_dtd}
]>
<rdf:RDF xmlns="{log_ns}"
     xmlns:owl="http://www.w3.org/2002/07/owl#"
     xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#"
     xmlns:rdfs="http://www.w3.org/2000/01/rdf-schema#"
     xmlns:knowrob="{knowrob_ns}"
     xmlns:log="{log_ns}">
    <owl:Class rdf:about="&knowrob;CRAMAction"/>
{body}
</rdf:RDF>
"""


def task(
    ident: str,
    *,
    type: str = "CRAMAction",
    context: str | None = "GRASP",
    start: str | None = "timepoint_10",
    end: str | None = "timepoint_20",
    extra: str = "",
    element: str = "namedIndividual",
) -> str:
    lines = [f'    <owl:{element} rdf:about="&log;{ident}">']
    lines.append(f'        <rdf:type rdf:resource="&knowrob;{type}"/>')
    if context is not None:
        lines.append(
            '        <knowrob:taskContext rdf:datatype="&xsd;string">'
            f"{context}</knowrob:taskContext>"
        )
    if start is not None:
        lines.append(f'        <knowrob:startTime rdf:resource="&log;{start}"/>')
    if end is not None:
        lines.append(f'        <knowrob:endTime rdf:resource="&log;{end}"/>')
    if extra:
        lines.append(extra)
    lines.append(f"    </owl:{element}>")
    return "\n".join(lines)


def sub(*children: str) -> str:
    return "\n".join(f'        <knowrob:subAction rdf:resource="&log;{c}"/>' for c in children)


def raises(failure: str) -> str:
    return f'        <knowrob:eventFailure rdf:resource="&log;{failure}"/>'


def catches(failure: str) -> str:
    return f'        <knowrob:caughtFailure rdf:resource="&log;{failure}"/>'


def failure(ident: str, cls: str, at: str = "timepoint_15") -> str:
    return f"""    <owl:namedIndividual rdf:about="&log;{ident}">
        <rdf:type rdf:resource="&knowrob;{cls}"/>
        <knowrob:startTime rdf:resource="&log;{at}"/>
    </owl:namedIndividual>"""


def write(tmp_path: Path, text: str, name: str = "cram_log.owl") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def line_of(text: str, needle: str) -> int:
    return text[: text.index(needle)].count("\n") + 1


# ---------------------------------------------------------------- timepoints


@pytest.mark.parametrize(
    ("name", "seconds"),
    [
        ("timepoint_1396512489", 1396512489.0),
        ("timepoint_11.604", 11.604),
        ("timepoint_1396512489.123", 1396512489.123),
        ("timepoint_0", 0.0),
    ],
)
def test_parse_timepoint(name: str, seconds: float) -> None:
    assert parse_timepoint(name) == seconds


@pytest.mark.parametrize(
    "name",
    ["timepoint_", "timepoint_abc", "timepoint_-1", "timepoint_1e9", "timepoint_1.", "tp_12", ""],
)
def test_parse_timepoint_rejects(name: str) -> None:
    with pytest.raises(ValueError, match="timepoint"):
        parse_timepoint(name)


# ---------------------------------------------------------------- the pick-and-place log


def test_pick_and_place_cram_actions(pick_and_place: TaskLog) -> None:
    actions = pick_and_place.select(type="CRAMAction")
    assert len(actions) == 12
    grasps = pick_and_place.select(type="CRAMAction", context="GRASP")
    assert [(t.id, t.start, t.end) for t in grasps] == [
        ("CRAMAction_487HDNIf", 1396512489.0, 1396512505.0),
        ("CRAMAction_b4J5EATJ", 1396512783.0, 1396512809.0),
        ("CRAMAction_Q3WbLQFi", 1396512859.0, 1396512877.0),
    ]
    putdowns = pick_and_place.select(context="PUTDOWN")
    assert [(t.id, t.start, t.end) for t in putdowns] == [
        ("CRAMAction_RSBNbTVb", 1396512584.0, 1396512603.0),
        ("CRAMAction_AsmN7uyN", 1396512913.0, 1396512926.0),
        ("CRAMAction_c379i19Q", 1396512941.0, 1396512966.0),
        ("CRAMAction_DCyoz5pF", 1396512998.0, 1396513022.0),
    ]


def test_pick_and_place_task_rule(pick_and_place: TaskLog) -> None:
    # 1427 individuals carry a knowrob:taskContext (grep -c); failures, designators,
    # timepoints, images and objects are not tasks.
    assert len(pick_and_place.tasks) == 1427
    assert pick_and_place.skipped == {}
    ids = pick_and_place.by_id()
    assert len(ids) == 1427
    for prefix in ("designator_", "timepoint_"):
        assert not [i for i in ids if i.startswith(prefix)]
    assert not [i for i in ids if "_failure_" in i or "_image_" in i or "_object_" in i]
    assert pick_and_place.tasks[0].id == "WithFailureHandling_skMw3nCq"  # the first, line 95
    assert all(t.source == str(PICK_AND_PLACE) for t in pick_and_place.tasks)


def test_pick_and_place_grasp_details(pick_and_place: TaskLog) -> None:
    grasp = pick_and_place.by_id()["CRAMAction_487HDNIf"]
    assert grasp.type == "CRAMAction"
    assert grasp.context == "GRASP"
    assert grasp.duration == 16.0
    assert grasp.objects == ("designator_8je1OA756UX3FK",)
    assert grasp.subtasks == ("WithFailureHandling_xk8usIUS",)
    assert grasp.previous == "WithFailureHandling_6RgklxVB"
    assert grasp.next is None
    # line 1165: WithFailureHandling_QbFKK5HC lists it as its third subAction
    assert grasp.parent == "WithFailureHandling_QbFKK5HC"
    parent = pick_and_place.by_id()["WithFailureHandling_QbFKK5HC"]
    assert parent.subtasks == (
        "WithFailureHandling_4PBk8Yr2",
        "WithFailureHandling_6RgklxVB",
        "CRAMAction_487HDNIf",
    )
    assert parent.previous == "WithFailureHandling_eA3YVPOC"


def test_pick_and_place_perception(pick_and_place: TaskLog) -> None:
    tasks = pick_and_place.by_id()
    # lines 1768-1779 and 2070
    assert tasks["UIMAPerception_xMr0Zuh7"].perception_requests == ("designator_9oyLgvGbW0j4qr",)
    with_result = [
        t for t in pick_and_place.tasks if "designator_8je1OA756UX3FK" in t.perception_results
    ]
    assert [t.id for t in with_result] == ["UIMAPerception_teoJMqBc"]  # line 773


def test_pick_and_place_top_level(pick_and_place: TaskLog) -> None:
    top = pick_and_place.by_id()["CRAMAction_KG1OHPHw"]
    assert (top.context, top.start, top.end) == ("DEMO", 1396512425.0, 1396513242.0)
    assert top.parent is None
    assert top.subtasks == ("CRAMAction_xPY9fAsI",)
    assert pick_and_place.by_id()["CRAMAction_xPY9fAsI"].parent == "CRAMAction_KG1OHPHw"


def test_pick_and_place_failure_raised_and_caught(pick_and_place: TaskLog) -> None:
    tasks = pick_and_place.by_id()
    # line 1788: eventFailure PerformOnProcessModule_LFp2Qznv_failure_0, whose class
    # (line 18293) is ObjectNotFound; line 1797: its parent catches it.
    raiser = tasks["PerformOnProcessModule_LFp2Qznv"]
    assert not raiser.outcome.succeeded
    assert raiser.outcome.label == "failed"
    assert raiser.outcome.failures == ("ObjectNotFound",)
    assert raiser.parent == "WithFailureHandling_uYo8Exui"
    catcher = tasks["WithFailureHandling_uYo8Exui"]
    assert catcher.outcome.succeeded
    assert catcher.outcome.failures == ("ObjectNotFound",)
    assert catcher.subtasks == ("PerformOnProcessModule_LFp2Qznv",)
    # line 5298-5299: a task that raises and catches its own failure recovered
    own = tasks["WithFailureHandling_0gM7hliD"]
    assert own.outcome == Outcome(succeeded=True, failures=("TFCacheError",))


def test_pick_and_place_failure_classes(pick_and_place: TaskLog) -> None:
    # The failure individuals (from line 18290) are of three classes; the first is
    # ObjectNotFound, the first ManipulationPoseUnreachable follows, TFCacheError later.
    seen = {name for t in pick_and_place.tasks for name in t.outcome.failures}
    assert seen == {"ManipulationPoseUnreachable", "ObjectNotFound", "TFCacheError"}
    top = pick_and_place.by_id()["CRAMAction_KG1OHPHw"]
    assert top.outcome.failures == ("ObjectNotFound", "ManipulationPoseUnreachable", "TFCacheError")
    # every failure is caught on its way up: the top-level actions all succeeded
    assert all(t.outcome.succeeded for t in pick_and_place.select(type="CRAMAction"))
    assert pick_and_place.select(type="CRAMAction", outcome="failed") == []


def test_pick_and_place_escaped_and_recovered(pick_and_place: TaskLog) -> None:
    # Read by hand (grep for subAction / eventFailure / caughtFailure, then the failure
    # individuals' rdf:type from line 18290 on):
    # - the GRASPs CRAMAction_487HDNIf (line 1146), _b4J5EATJ (7307), _Q3WbLQFi (8582)
    #   and the PUTDOWN CRAMAction_RSBNbTVb (2610) have no eventFailure or caughtFailure
    #   anywhere in their subAction subtrees;
    # - PUTDOWN CRAMAction_AsmN7uyN (9304) holds WithFailureHandling_c3xPXVW7 (9311),
    #   whose retries _mXYhOhlR (9187), _Sx5gdJ6e (9228), _CTNYRhEZ (9279) each raise a
    #   ManipulationPoseUnreachable (18376 …) that c3xPXVW7 catches (9298-9300);
    # - PUTDOWN CRAMAction_c379i19Q (9905) holds WithFailureHandling_yIjFAMaa (9912),
    #   catching the ManipulationPoseUnreachable of _cYjKY3bC (9618) and _v9tpsZmr
    #   (9661) at 9900-9901; _JArOCloG (9639-9640) and _vhzFeKuQ (9682-9683) raise and
    #   catch their own TFCacheError; the first failure individual met is
    #   CRAMPerform_vLjK4fRs_failure_0 (ManipulationPoseUnreachable, line 18370, caught at
    #   9606), before the first TFCacheError (18400);
    # - PUTDOWN CRAMAction_DCyoz5pF (10851) holds WithFailureHandling_VwC2EIZh (10858),
    #   catching five ManipulationPoseUnreachable at 10843-10847; its _oAsQ7OCK (10421)
    #   catches WithFailureHandling_vhzFeKuQ_failure_0, a TFCacheError (line 18412),
    #   which comes before the first ManipulationPoseUnreachable of its own (18418).
    # Nothing escapes any of them: every failure is recovered.
    tasks = pick_and_place.by_id()
    expected = {
        "CRAMAction_487HDNIf": (),
        "CRAMAction_b4J5EATJ": (),
        "CRAMAction_Q3WbLQFi": (),
        "CRAMAction_RSBNbTVb": (),
        "CRAMAction_AsmN7uyN": ("ManipulationPoseUnreachable",),
        "CRAMAction_c379i19Q": ("ManipulationPoseUnreachable", "TFCacheError"),
        "CRAMAction_DCyoz5pF": ("TFCacheError", "ManipulationPoseUnreachable"),
    }
    for ident, recovered in expected.items():
        outcome = tasks[ident].outcome
        assert tasks[ident].context in ("GRASP", "PUTDOWN")
        assert outcome.succeeded, ident
        assert outcome.escaped == (), ident
        assert outcome.recovered == recovered == outcome.failures, ident
    # A retry that failed: WithFailureHandling_mXYhOhlR (line 9178) raises its own
    # ManipulationPoseUnreachable (9187) and does not catch it; its child
    # _dFw4sCEi catches CRAMPerform_ah4Mc4rD_failure_0 (9174, also that class).
    retry = tasks["WithFailureHandling_mXYhOhlR"].outcome
    assert retry == Outcome(
        succeeded=False,
        failures=("ManipulationPoseUnreachable",),
        escaped=("ManipulationPoseUnreachable",),
    )
    assert retry.recovered == ()
    # WithFailureHandling_JArOCloG (9632) raises and catches its own TFCacheError.
    own = tasks["WithFailureHandling_JArOCloG"].outcome
    assert (own.succeeded, own.escaped, own.recovered) == (True, (), ("TFCacheError",))
    # the failed tasks are exactly those with escaped classes
    for t in pick_and_place.tasks:
        assert t.outcome.succeeded == (not t.outcome.escaped), t.id


def test_select_validates_outcome(pick_and_place: TaskLog) -> None:
    with pytest.raises(UsageError, match="outcome"):
        pick_and_place.select(outcome="Succeeded")


# ---------------------------------------------------------------- simulation logs


def test_tablesetting_relative_times_and_task_success() -> None:
    log = read_tasks(_needs(TABLESETTING))
    assert len(log.tasks) == 14
    tasks = log.by_id()
    touching = tasks["TouchingSituation_EvO7fYw7"]
    assert (touching.type, touching.context) == ("TouchingSituation", "ContactKitchenTableCup")
    assert (touching.start, touching.end) == (11.414, 14.437)
    assert touching.next == "TouchingSituation_CktkKhx0"
    # ExperimentMetaData lists the tasks as subActions but is not a task itself
    assert touching.parent is None
    grasp = tasks["GraspingSomething_0La8obMa"]
    assert (grasp.context, grasp.start, grasp.end) == ("GraspCup", 13.887, 21.734)
    assert grasp.objects == ("Cup_object_yYXWRWQpelZIFK",)
    episode = tasks["PancakeEpisode_4EpcGCy5"]
    assert (episode.start, episode.end) == (11.413, 35.487)
    # every task says taskSuccess true
    assert all(t.outcome.succeeded for t in log.tasks)


def test_pancake_upper_case_named_individual() -> None:
    log = read_tasks(_needs(PANCAKE))
    assert len(log.tasks) == 14
    first = log.tasks[0]
    assert first.id == "TouchingSituation_t2lPtJjeoC36ORIq"
    assert (first.start, first.end) == (11.604, 14.391)
    assert log.by_id()["PancakeEpisode_ik6DwbP8fjcAU0mi"].end == 33.549
    assert len(log.select(type="GraspingSomething", outcome="succeeded")) == 2


# ---------------------------------------------------------------- inline: dialects


def test_ias_namespace(tmp_path: Path) -> None:
    text = owl(
        task("CRAMAction_a", extra=sub("ArmMovement_b"))
        + "\n"
        + task("ArmMovement_b", type="ArmMovement", context="VOLUNTARY-BODY-MOVEMENT-ARMS"),
        knowrob_ns=IAS_KNOWROB,
        log_ns=IAS_LOG,
    )
    log = read_tasks(write(tmp_path, text))
    assert [(t.id, t.type, t.context) for t in log.tasks] == [
        ("CRAMAction_a", "CRAMAction", "GRASP"),
        ("ArmMovement_b", "ArmMovement", "VOLUNTARY-BODY-MOVEMENT-ARMS"),
    ]
    assert log.by_id()["ArmMovement_b"].parent == "CRAMAction_a"


def test_lower_and_upper_case_named_individual(tmp_path: Path) -> None:
    text = owl(
        task("CRAMAction_lower", element="namedIndividual")
        + "\n"
        + task("CRAMAction_upper", element="NamedIndividual", start="timepoint_11.5")
    )
    log = read_tasks(write(tmp_path, text))
    assert [(t.id, t.start) for t in log.tasks] == [
        ("CRAMAction_lower", 10.0),
        ("CRAMAction_upper", 11.5),
    ]


def test_empty_designators(tmp_path: Path) -> None:
    extra = "\n".join(
        [
            '        <knowrob:objectActedOn rdf:resource="&log;designator_empty"/>',
            "        <knowrob:objectActedOn/>",
            '        <knowrob:perceptionResult rdf:resource=""/>',
            '        <knowrob:perceptionRequest rdf:resource="&log;designator_req"/>',
        ]
    )
    body = "\n".join(
        [
            task("UIMAPerception_x", type="UIMAPerception", extra=extra),
            '    <owl:namedIndividual rdf:about="&log;designator_empty"/>',
            '    <owl:namedIndividual rdf:about="&log;designator_req">',
            '        <rdf:type rdf:resource="&knowrob;CRAMDesignator"/>',
            "    </owl:namedIndividual>",
        ]
    )
    (only,) = read_tasks(write(tmp_path, owl(body))).tasks
    assert only.objects == ("designator_empty",)
    assert only.perception_results == ()
    assert only.perception_requests == ("designator_req",)


def test_point_events_and_metadata_are_not_tasks(tmp_path: Path) -> None:
    body = "\n".join(
        [
            task("CRAMAction_a"),
            # a start time alone (like a failure) does not make a task
            '    <owl:namedIndividual rdf:about="&log;Event_point">',
            '        <rdf:type rdf:resource="&knowrob;Event"/>',
            '        <knowrob:startTime rdf:resource="&log;timepoint_12"/>',
            "    </owl:namedIndividual>",
            '    <owl:namedIndividual rdf:about="&log;ExperimentMetaData_m">',
            '        <rdf:type rdf:resource="&knowrob;ExperimentMetaData"/>',
            sub("CRAMAction_a"),
            "    </owl:namedIndividual>",
            '    <owl:namedIndividual rdf:about="&log;timepoint_10">',
            '        <rdf:type rdf:resource="&knowrob;TimePoint"/>',
            "    </owl:namedIndividual>",
            # an end time without a context does make one
            task("Event_span", type="Event", context=None),
        ]
    )
    log = read_tasks(write(tmp_path, owl(body)))
    assert [t.id for t in log.tasks] == ["CRAMAction_a", "Event_span"]
    assert log.tasks[0].parent is None
    assert log.tasks[1].context is None


# ---------------------------------------------------------------- inline: outcomes


def test_failure_caught_lower_down_recovers(tmp_path: Path) -> None:
    body = "\n".join(
        [
            task("CRAMAction_top", extra=sub("WithFailureHandling_mid")),
            task(
                "WithFailureHandling_mid",
                type="WithFailureHandling",
                extra=sub("PerformOnProcessModule_leaf") + "\n" + catches("F_1"),
            ),
            task("PerformOnProcessModule_leaf", type="PerformOnProcessModule", extra=raises("F_1")),
            failure("F_1", "ObjectNotFound"),
        ]
    )
    tasks = read_tasks(write(tmp_path, owl(body))).by_id()
    assert tasks["PerformOnProcessModule_leaf"].outcome.label == "failed"
    assert tasks["WithFailureHandling_mid"].outcome.label == "succeeded"
    assert tasks["CRAMAction_top"].outcome.label == "succeeded"
    for ident in tasks:
        assert tasks[ident].outcome.failures == ("ObjectNotFound",)
    assert tasks["PerformOnProcessModule_leaf"].parent == "WithFailureHandling_mid"


def test_failure_not_caught_fails_every_ancestor(tmp_path: Path) -> None:
    body = "\n".join(
        [
            task("CRAMAction_top", extra=sub("CRAMPerform_mid", "CRAMPerform_sibling")),
            task("CRAMPerform_mid", type="CRAMPerform", extra=sub("PerformOnProcessModule_leaf")),
            task("CRAMPerform_sibling", type="CRAMPerform"),
            task("PerformOnProcessModule_leaf", type="PerformOnProcessModule", extra=raises("F_1")),
            failure("F_1", "ManipulationPoseUnreachable"),
        ]
    )
    log = read_tasks(write(tmp_path, owl(body)))
    tasks = log.by_id()
    for ident in ("PerformOnProcessModule_leaf", "CRAMPerform_mid", "CRAMAction_top"):
        assert not tasks[ident].outcome.succeeded, ident
        assert tasks[ident].outcome.failures == ("ManipulationPoseUnreachable",)
    assert tasks["CRAMPerform_sibling"].outcome == Outcome(succeeded=True)
    assert [t.id for t in log.select(outcome="succeeded")] == ["CRAMPerform_sibling"]


def test_failure_caught_at_the_top_only(tmp_path: Path) -> None:
    body = "\n".join(
        [
            task(
                "WithFailureHandling_top",
                type="WithFailureHandling",
                extra=sub("CRAMPerform_mid", "CRAMPerform_other") + "\n" + catches("F_1"),
            ),
            task("CRAMPerform_mid", type="CRAMPerform", extra=raises("F_1")),
            task("CRAMPerform_other", type="CRAMPerform", extra=raises("F_2")),
            failure("F_2", "TFCacheError"),
            failure("F_1", "ObjectNotFound"),
        ]
    )
    tasks = read_tasks(write(tmp_path, owl(body))).by_id()
    assert not tasks["CRAMPerform_mid"].outcome.succeeded
    # F_2 is not caught by the top, so the top failed; classes in failure-individual order
    top = tasks["WithFailureHandling_top"]
    assert top.outcome == Outcome(
        succeeded=False, failures=("TFCacheError", "ObjectNotFound"), escaped=("TFCacheError",)
    )
    assert top.outcome.recovered == ("ObjectNotFound",)
    assert tasks["CRAMPerform_mid"].outcome.escaped == ("ObjectNotFound",)


def test_escaped_classes_bottom_up(tmp_path: Path) -> None:
    # leaf raises F_1 (ObjectNotFound) and F_2 (ObjectLost); mid catches F_1; F_2 escapes
    # mid and top; a sibling raises F_3 (TFCacheError) and catches it itself.
    body = "\n".join(
        [
            task("CRAMAction_top", extra=sub("WithFailureHandling_mid", "WithFailureHandling_sib")),
            task(
                "WithFailureHandling_mid",
                type="WithFailureHandling",
                extra=sub("PerformOnProcessModule_leaf") + "\n" + catches("F_1"),
            ),
            task(
                "PerformOnProcessModule_leaf",
                type="PerformOnProcessModule",
                extra=raises("F_1") + "\n" + raises("F_2"),
            ),
            task(
                "WithFailureHandling_sib",
                type="WithFailureHandling",
                extra=raises("F_3") + "\n" + catches("F_3"),
            ),
            failure("F_1", "ObjectNotFound"),
            failure("F_2", "ObjectLost"),
            failure("F_3", "TFCacheError"),
        ]
    )
    tasks = read_tasks(write(tmp_path, owl(body))).by_id()
    leaf = tasks["PerformOnProcessModule_leaf"].outcome
    assert (leaf.escaped, leaf.recovered) == (("ObjectNotFound", "ObjectLost"), ())
    mid = tasks["WithFailureHandling_mid"].outcome
    assert (mid.succeeded, mid.escaped, mid.recovered) == (
        False,
        ("ObjectLost",),
        ("ObjectNotFound",),
    )
    top = tasks["CRAMAction_top"].outcome
    assert top == Outcome(
        succeeded=False,
        failures=("ObjectNotFound", "ObjectLost", "TFCacheError"),
        escaped=("ObjectLost",),
    )
    assert top.recovered == ("ObjectNotFound", "TFCacheError")
    sib = tasks["WithFailureHandling_sib"].outcome
    assert (sib.succeeded, sib.escaped, sib.recovered) == (True, (), ("TFCacheError",))


def test_task_success_overrules_the_escaped_set(tmp_path: Path) -> None:
    false = '        <knowrob:taskSuccess rdf:datatype="&xsd;boolean">false</knowrob:taskSuccess>'
    true = '        <knowrob:taskSuccess rdf:datatype="&xsd;boolean">true</knowrob:taskSuccess>'
    body = "\n".join(
        [
            task(
                "GraspingSomething_yes", type="GraspingSomething", extra=true + "\n" + raises("F")
            ),
            task(
                "GraspingSomething_no", type="GraspingSomething", extra=false + "\n" + raises("G")
            ),
            failure("F", "ObjectNotFound"),
            failure("G", "ObjectLost"),
        ]
    )
    tasks = read_tasks(write(tmp_path, owl(body))).by_id()
    # the log says it succeeded: what was raised counts as recovered
    yes = tasks["GraspingSomething_yes"].outcome
    assert (yes.escaped, yes.recovered) == ((), ("ObjectNotFound",))
    # the log says it failed, and the failure escaped it
    no = tasks["GraspingSomething_no"].outcome
    assert (no.succeeded, no.escaped, no.recovered) == (False, ("ObjectLost",), ())


def test_outcome_checks_escaped() -> None:
    with pytest.raises(UsageError, match="not among the failures"):
        Outcome(succeeded=False, failures=("ObjectNotFound",), escaped=("ObjectLost",))
    with pytest.raises(UsageError, match="succeeded has no escaped"):
        Outcome(succeeded=True, failures=("ObjectLost",), escaped=("ObjectLost",))
    assert Outcome(succeeded=False).recovered == ()


def test_repeated_failure_classes_listed_once(tmp_path: Path) -> None:
    body = "\n".join(
        [
            task(
                "WithFailureHandling_top",
                type="WithFailureHandling",
                extra=sub("CRAMPerform_a", "CRAMPerform_b")
                + "\n"
                + catches("F_1")
                + "\n"
                + catches("F_2"),
            ),
            task("CRAMPerform_a", type="CRAMPerform", extra=raises("F_1")),
            task("CRAMPerform_b", type="CRAMPerform", extra=raises("F_2")),
            failure("F_1", "ObjectNotFound"),
            failure("F_2", "ObjectNotFound"),
        ]
    )
    top = read_tasks(write(tmp_path, owl(body))).by_id()["WithFailureHandling_top"]
    assert top.outcome == Outcome(succeeded=True, failures=("ObjectNotFound",))


def test_task_success_decides(tmp_path: Path) -> None:
    false = '        <knowrob:taskSuccess rdf:datatype="&xsd;boolean">false</knowrob:taskSuccess>'
    true = '        <knowrob:taskSuccess rdf:datatype="&xsd;boolean">true</knowrob:taskSuccess>'
    body = "\n".join(
        [
            task("GraspingSomething_no", type="GraspingSomething", extra=false),
            task(
                "GraspingSomething_yes", type="GraspingSomething", extra=true + "\n" + raises("F")
            ),
            failure("F", "ObjectNotFound"),
        ]
    )
    tasks = read_tasks(write(tmp_path, owl(body))).by_id()
    assert tasks["GraspingSomething_no"].outcome == Outcome(succeeded=False)
    assert tasks["GraspingSomething_yes"].outcome == Outcome(
        succeeded=True, failures=("ObjectNotFound",)
    )


def test_bad_task_success(tmp_path: Path) -> None:
    maybe = '        <knowrob:taskSuccess rdf:datatype="&xsd;boolean">maybe</knowrob:taskSuccess>'
    text = owl(task("GraspingSomething_x", extra=maybe))
    path = write(tmp_path, text)
    with pytest.raises(RecordError, match="taskSuccess 'maybe'"):
        read_tasks(path)
    line = line_of(text, 'rdf:about="&log;GraspingSomething_x"')
    assert read_tasks(path, on_error="skip").skipped == {
        "bad taskSuccess": (1, f"line {line} (GraspingSomething_x)")
    }


def test_undefined_failure_is_of_unknown_class(tmp_path: Path) -> None:
    # As the PR2 logs of the public collection have it: a WithFailureHandling task
    # catches a failure that the file never defines, and a task below raises it; a
    # second handler names the same individual. Worked by hand from the outcome rule:
    # the raiser failed (the failure escapes it), the handlers caught it.
    body = "\n".join(
        [
            task("WithFailureHandling_a", extra=sub("CRAMPerform_x") + "\n" + catches("F_1")),
            task("CRAMPerform_x", extra=raises("F_1")),
            task("WithFailureHandling_b", extra=catches("F_1")),
            task("CRAMAction_c", extra=raises("F_2")),
            failure("F_2", "ObjectNotFound"),
        ]
    )
    text = owl(body)
    path = write(tmp_path, text, "pr2.owl")
    log = read_tasks(path)
    tasks = log.by_id()
    assert knowrob.UNKNOWN == "unknown"
    assert tasks["CRAMPerform_x"].outcome == Outcome(
        succeeded=False, failures=("unknown",), escaped=("unknown",)
    )
    assert tasks["WithFailureHandling_a"].outcome == Outcome(succeeded=True, failures=("unknown",))
    assert tasks["WithFailureHandling_b"].outcome == Outcome(succeeded=True, failures=("unknown",))
    assert tasks["CRAMAction_c"].outcome == Outcome(
        succeeded=False, failures=("ObjectNotFound",), escaped=("ObjectNotFound",)
    )
    line = line_of(text, 'rdf:about="&log;WithFailureHandling_a"')
    assert log.skipped == {}
    assert log.incomplete == {
        "failures without a class in this file (read as class 'unknown')": (
            1,
            f"line {line} (WithFailureHandling_a): F_1",
        )
    }

    with pytest.raises(RecordError, match="failure 'F_1' is not defined with an rdf:type"):
        read_tasks(path, strict=True)
    strict = read_tasks(path, strict=True, on_error="skip")
    assert sorted(strict.by_id()) == ["CRAMAction_c"]
    assert strict.skipped["undefined failure"][0] == 3
    assert strict.incomplete == {}


def test_untyped_failure_is_of_unknown_class(tmp_path: Path) -> None:
    untyped = """    <owl:namedIndividual rdf:about="&log;F_1">
        <knowrob:startTime rdf:resource="&log;timepoint_15"/>
    </owl:namedIndividual>"""
    path = write(tmp_path, owl(task("CRAMAction_a", extra=raises("F_1")) + "\n" + untyped))
    log = read_tasks(path)
    assert log.tasks[0].outcome.escaped == ("unknown",)
    [(count, _)] = log.incomplete.values()
    assert count == 1


def test_untyped_task_is_of_unknown_type(tmp_path: Path) -> None:
    typed = '        <rdf:type rdf:resource="&knowrob;CRAMAction"/>\n'
    text = owl(task("CRAMAction_a").replace(typed, ""))
    path = write(tmp_path, text)
    [only] = read_tasks(path).tasks
    assert (only.type, only.start, only.end, only.outcome) == (
        "unknown",
        10.0,
        20.0,
        Outcome(succeeded=True),
    )
    line = line_of(text, 'rdf:about="&log;CRAMAction_a"')
    assert read_tasks(path).incomplete == {
        "tasks without an rdf:type (read as type 'unknown')": (1, f"line {line} (CRAMAction_a)")
    }
    with pytest.raises(RecordError, match="expected an rdf:type"):
        read_tasks(path, strict=True)


def test_task_cut_off_ends_at_the_logs_last_time(tmp_path: Path) -> None:
    # The robot stopped inside CRAMAction_top: neither it nor its open child has an
    # endTime. The latest time of any task is 42.5 (the finished sibling's end).
    body = "\n".join(
        [
            task("CRAMAction_top", end=None, extra=sub("CRAMAction_done", "CRAMAction_open")),
            task("CRAMAction_done", start="timepoint_12", end="timepoint_42.5"),
            task("CRAMAction_open", start="timepoint_30", end=None, extra=raises("F")),
            task("CRAMAction_late", start="timepoint_50", end=None),
            failure("F", "ObjectNotFound", at="timepoint_31"),
        ]
    )
    text = owl(body)
    path = write(tmp_path, text)
    tasks = read_tasks(path).by_id()
    assert [(t.start, t.end) for t in tasks.values()] == [
        (10.0, 50.0),  # the last time is the latest start, 50
        (12.0, 42.5),
        (30.0, 50.0),
        (50.0, 50.0),  # never before its own start
    ]
    # An open task's own outcome is unknown; the failure it raised still escapes to
    # its parent, whose outcome is unknown too (it never ended either).
    assert tasks["CRAMAction_open"].outcome == Outcome(None, failures=("ObjectNotFound",))
    assert tasks["CRAMAction_top"].outcome == Outcome(None, failures=("ObjectNotFound",))
    assert tasks["CRAMAction_done"].outcome == Outcome(succeeded=True)
    line = line_of(text, 'rdf:about="&log;CRAMAction_top"')
    reason = "tasks without an endTime (read as ending at the log's last time, outcome unknown)"
    assert read_tasks(path).incomplete == {reason: (3, f"line {line} (CRAMAction_top)")}
    with pytest.raises(RecordError, match="CRAMAction_top.*expected an endTime"):
        read_tasks(path, strict=True)


def test_cut_off_task_keeps_a_logged_task_success(tmp_path: Path) -> None:
    no = '        <knowrob:taskSuccess rdf:datatype="&xsd;boolean">false</knowrob:taskSuccess>'
    path = write(tmp_path, owl(task("CRAMAction_a", end=None, extra=no)))
    assert read_tasks(path).tasks[0].outcome == Outcome(succeeded=False)


NEVER_ENDED = (
    "tasks whose endTime is 'timepoint_' without a time, the logger's mark of a task that "
    "never ended (read as ending at the log's last time, outcome unknown)"
)


@pytest.mark.parametrize("default", ["true", "false"])
def test_task_that_never_ended_as_the_logger_writes_it(tmp_path: Path, default: str) -> None:
    # CRAM's logger writes every endTime as "timepoint_" + the task's end, so a task
    # that never ended gets a bare "timepoint_" (and a TimePoint individual of that
    # name), and a taskSuccess that is its version's default, true or false.
    success = (
        f'        <knowrob:taskSuccess rdf:datatype="&xsd;boolean">{default}</knowrob:taskSuccess>'
    )
    body = "\n".join(
        [
            task("CRAMAction_top", end="timepoint_", extra=sub("CRAMAction_done") + "\n" + success),
            task("CRAMAction_done", start="timepoint_12", end="timepoint_42.5"),
            '    <owl:namedIndividual rdf:about="&log;timepoint_">\n'
            '        <rdf:type rdf:resource="&knowrob;TimePoint"/>\n'
            "    </owl:namedIndividual>",
        ]
    )
    text = owl(body)
    path = write(tmp_path, text)
    log = read_tasks(path)
    tasks = log.by_id()
    assert (tasks["CRAMAction_top"].start, tasks["CRAMAction_top"].end) == (10.0, 42.5)
    assert tasks["CRAMAction_top"].outcome == Outcome(succeeded=None)
    assert tasks["CRAMAction_done"].outcome == Outcome(succeeded=True)
    line = line_of(text, 'rdf:about="&log;CRAMAction_top"')
    assert log.incomplete == {NEVER_ENDED: (1, f"line {line} (CRAMAction_top)")}
    assert log.skipped == {}
    with pytest.raises(RecordError, match="endTime 'timepoint_' has no time"):
        read_tasks(path, strict=True)


def test_pick_and_place_stopped_midway(tmp_path: Path) -> None:
    # The real log as the logger would have written it had the robot stopped at time
    # CUT: tasks begun after it are not there, and those open at it end "timepoint_".
    # The oracle is the whole file's reading: every task that ended by CUT reads the
    # same; the open ones end at the cut log's last time, taken here from its text.
    text = _needs(PICK_AND_PLACE).read_text(encoding="utf-8")
    whole = read_tasks(PICK_AND_PLACE).by_id()
    cut = sorted(t.start for t in whole.values())[len(whole) // 2]
    start_re = re.compile(r'startTime rdf:resource="&log;timepoint_([0-9.]+)"')
    end_re = re.compile(r'endTime rdf:resource="&log;timepoint_([0-9.]+)"')
    kept, open_ids, dropped = [], [], 0
    for block in text.split("\n\n"):
        about = re.search(r'rdf:about="&log;([^"]+)"', block)
        started, ended = start_re.search(block), end_re.search(block)
        if started and float(started.group(1)) > cut:  # a task or failure after the stop
            dropped += "taskContext" in block
            continue
        if about and "taskContext" in block and ended and float(ended.group(1)) > cut:
            open_ids.append(about.group(1))
            block = end_re.sub('endTime rdf:resource="&log;timepoint_"', block)
        kept.append(block)
    cut_text = "\n\n".join(kept)
    times = [
        float(v)
        for v in re.findall(r'(?:start|end)Time rdf:resource="&log;timepoint_([0-9.]+)"', cut_text)
    ]
    last = max(times)
    assert dropped > 100 and len(open_ids) >= 2
    log = read_tasks(write(tmp_path, cut_text))
    got = log.by_id()
    assert len(got) == len(whole) - dropped
    for ident, t in got.items():
        want = whole[ident]
        if ident in open_ids:
            assert (t.start, t.end, t.outcome.succeeded) == (
                want.start,
                max(want.start, last),
                None,
            )
        else:
            assert (t.start, t.end, t.outcome) == (want.start, want.end, want.outcome)
    assert log.incomplete[NEVER_ENDED][0] == len(open_ids)


def test_failure_typed_without_a_class_name(tmp_path: Path) -> None:
    # A logger without a default condition mapping types a failure "&knowrob;" alone.
    bare = failure("F_1", "")
    path = write(tmp_path, owl(task("CRAMAction_a", extra=raises("F_1")) + "\n" + bare))
    log = read_tasks(path)
    assert log.tasks[0].outcome == Outcome(False, failures=("unknown",), escaped=("unknown",))
    assert next(iter(log.incomplete.values()))[0] == 1


def test_failures_of_one_task_written_under_one_name(tmp_path: Path) -> None:
    # The logger names every failure of a task "<task>_failure_0" (its index is never
    # incremented): the individual is written once per failure, and a handler catching
    # the second names "<task>_failure_1", which is never defined.
    body = "\n".join(
        [
            task(
                "WithFailureHandling_h",
                extra=sub("CRAMAction_r") + "\n" + catches("CRAMAction_r_failure_1"),
            ),
            task(
                "CRAMAction_r",
                extra=raises("CRAMAction_r_failure_0") + "\n" + raises("CRAMAction_r_failure_0"),
            ),
            failure("CRAMAction_r_failure_0", "ObjectNotFound", at="timepoint_13"),
            failure("CRAMAction_r_failure_0", "ManipulationFailed", at="timepoint_14"),
        ]
    )
    log = read_tasks(write(tmp_path, owl(body)))
    tasks = log.by_id()
    # Raised: _failure_0 (its first definition's class); the handler caught _failure_1,
    # another failure, so _failure_0 escapes the handler too. Classes are in file order
    # of the failures, an undefined one at the task first naming it (the handler).
    assert tasks["CRAMAction_r"].outcome == Outcome(
        False, failures=("ObjectNotFound",), escaped=("ObjectNotFound",)
    )
    assert tasks["WithFailureHandling_h"].outcome == Outcome(
        False, failures=("unknown", "ObjectNotFound"), escaped=("ObjectNotFound",)
    )
    assert next(iter(log.incomplete.values()))[0] == 1


def test_pick_and_place_with_its_failures_undefined(tmp_path: Path) -> None:
    # The real log, its failure individuals removed as the dough-rolling logs have
    # them: every task reads, with the same times and outcomes as from the whole file
    # (the oracle), and every failure class becomes "unknown".
    text = _needs(PICK_AND_PLACE).read_text(encoding="utf-8")
    whole = read_tasks(PICK_AND_PLACE)
    ids = set(re.findall(r'(?:caught|event)Failure rdf:resource="&log;([^"]+)"', text))
    kept = []
    removed = 0
    for block in text.split("\n\n"):
        if any(f'rdf:about="&log;{fid}"' in block for fid in ids):
            removed += 1
            continue
        kept.append(block)
    assert removed == len(ids) > 0
    path = write(tmp_path, "\n\n".join(kept))
    log = read_tasks(path)
    assert [(t.id, t.start, t.end, t.outcome.succeeded) for t in log.tasks] == [
        (t.id, t.start, t.end, t.outcome.succeeded) for t in whole.tasks
    ]
    for got, want in zip(log.tasks, whole.tasks, strict=True):
        assert got.outcome.failures == (("unknown",) if want.outcome.failures else ())
        assert got.outcome.escaped == (("unknown",) if want.outcome.escaped else ())
    [(count, _)] = log.incomplete.values()
    assert count == len(ids)


# ---------------------------------------------------------------- inline: bad input


def test_end_before_start(tmp_path: Path) -> None:
    text = owl(
        "\n".join(
            [
                task("CRAMAction_good"),
                task("CRAMAction_bad", start="timepoint_30", end="timepoint_20"),
                task("CRAMAction_worse", start="timepoint_40.5", end="timepoint_40.25"),
            ]
        )
    )
    path = write(tmp_path, text, "backwards.owl")
    line = line_of(text, 'rdf:about="&log;CRAMAction_bad"')
    with pytest.raises(RecordError) as info:
        read_tasks(path)
    message = str(info.value)
    assert "backwards.owl" in message
    assert f"line {line}" in message
    assert "CRAMAction_bad" in message
    assert "ends before it starts" in message
    assert info.value.source == str(path)
    assert info.value.location == f"line {line} (CRAMAction_bad)"

    log = read_tasks(path, on_error="skip")
    assert [t.id for t in log.tasks] == ["CRAMAction_good"]
    assert log.skipped == {"end before start": (2, f"line {line} (CRAMAction_bad)")}


def test_equal_start_and_end_is_allowed(tmp_path: Path) -> None:
    path = write(tmp_path, owl(task("CRAMAction_a", start="timepoint_5", end="timepoint_5")))
    assert read_tasks(path).tasks[0].duration == 0.0


@pytest.mark.parametrize("bad", ["timepoint_abc", "timepoint_12:30", "time_12"])
def test_bad_timepoint(tmp_path: Path, bad: str) -> None:
    text = owl(task("CRAMAction_a", end=bad))
    path = write(tmp_path, text)
    with pytest.raises(RecordError, match=f"endTime '{bad}'.*expected 'timepoint_<seconds>'"):
        read_tasks(path)
    log = read_tasks(path, on_error="skip")
    assert log.tasks == ()
    line = line_of(text, 'rdf:about="&log;CRAMAction_a"')
    assert log.skipped == {"bad timepoint": (1, f"line {line} (CRAMAction_a)")}


@pytest.mark.parametrize(
    ("missing", "start", "end"),
    [("startTime", None, "timepoint_20"), ("endTime", "timepoint_10", None)],
)
def test_missing_time(tmp_path: Path, missing: str, start: str | None, end: str | None) -> None:
    # Strictly, both are record errors; by default a missing endTime is read (the test
    # of cut-off tasks below) and a missing startTime is not: nothing says when it began.
    text = owl(task("CRAMAction_a", start=start, end=end) + "\n" + task("CRAMAction_b"))
    path = write(tmp_path, text)
    with pytest.raises(RecordError, match=f"CRAMAction_a.*expected an? {missing}"):
        read_tasks(path, strict=True)
    log = read_tasks(path, on_error="skip", strict=True)
    assert [t.id for t in log.tasks] == ["CRAMAction_b"]
    assert list(log.skipped) == [f"missing {missing}"]


def test_repeated_start_time(tmp_path: Path) -> None:
    extra = '        <knowrob:startTime rdf:resource="&log;timepoint_11"/>'
    path = write(tmp_path, owl(task("CRAMAction_a", extra=extra)))
    with pytest.raises(RecordError, match="expected one startTime, found 2"):
        read_tasks(path)


def test_subaction_cycle(tmp_path: Path) -> None:
    body = "\n".join(
        [
            task("CRAMAction_a", extra=sub("CRAMAction_b")),
            task("CRAMAction_b", extra=sub("CRAMAction_a")),
            task("CRAMAction_c"),
        ]
    )
    path = write(tmp_path, owl(body))
    with pytest.raises(RecordError, match="cycle"):
        read_tasks(path)
    log = read_tasks(path, on_error="skip")
    assert log.skipped["subAction cycle"][0] == 1
    assert len(log.tasks) == 2
    assert "CRAMAction_c" in log.by_id()


def test_malformed_xml(tmp_path: Path) -> None:
    text = owl(task("CRAMAction_a")).replace("</owl:namedIndividual>", "</owl:namedIndividul>")
    path = write(tmp_path, text, "broken_log.owl")
    line = line_of(text, "</owl:namedIndividul>")
    for on_error in ("raise", "skip"):
        with pytest.raises(FormatError) as info:
            read_tasks(path, on_error=on_error)
        message = str(info.value)
        assert "broken_log.owl" in message
        assert f"line {line}" in message
        assert "malformed XML" in message


@pytest.mark.parametrize(
    ("change", "words"),
    [
        # a class in a namespace the logger was not told to declare (&saphari;)
        (
            ('rdf:resource="&knowrob;CRAMAction"/>', 'rdf:resource="&saphari;Intrusion"/>'),
            "Entity 'saphari' not defined",
        ),
        # a task title written as it is, unescaped
        (("GRASP</knowrob:taskContext>", "PICK & PLACE</knowrob:taskContext>"), "EntityRef"),
    ],
    ids=["undeclared-entity", "unescaped-ampersand"],
)
def test_text_the_logger_leaves_unescaped_is_not_xml(
    tmp_path: Path, change: tuple[str, str], words: str
) -> None:
    # Not read: the file is not well-formed XML. The error names the line and the cause.
    text = owl(task("CRAMAction_a")).replace(*change)
    path = write(tmp_path, text)
    with pytest.raises(FormatError, match=words) as info:
        read_tasks(path)
    assert f"line {line_of(text, change[1])}" in str(info.value)


def test_truncated_file(tmp_path: Path) -> None:
    text = owl(task("CRAMAction_a"))
    path = write(tmp_path, text[: text.index("<knowrob:endTime")], "cut.owl")
    with pytest.raises(FormatError, match=r"cut\.owl, line \d+: malformed XML"):
        read_tasks(path)


def test_not_rdf(tmp_path: Path) -> None:
    path = write(tmp_path, '<?xml version="1.0"?>\n<tasks><task/></tasks>\n', "plain.xml")
    with pytest.raises(FormatError, match="expected an rdf:RDF document"):
        read_tasks(path)


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nowhere" / "cram_log.owl"
    with pytest.raises(SourceNotFoundError, match=r"cram_log\.owl") as info:
        read_tasks(path)
    assert isinstance(info.value, FileNotFoundError)


def test_directory_is_not_a_log(tmp_path: Path) -> None:
    with pytest.raises(FormatError, match="directory"):
        read_tasks(tmp_path)


def test_on_error_is_checked(tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="on_error"):
        read_tasks(tmp_path / "x.owl", on_error="ignore")


def test_external_entities_are_not_read(tmp_path: Path) -> None:
    secret = tmp_path / "secret.txt"
    secret.write_text("SECRET-CONTEXT", encoding="utf-8")
    dtd = f'\n    <!ENTITY secret SYSTEM "{secret.as_uri()}" >'
    text = owl(task("CRAMAction_a", context="&secret;"), extra_dtd=dtd)
    path = write(tmp_path, text)
    # The entity is never loaded, so the document refers to an entity it does not
    # define: refused, saying which, where. The secret appears nowhere.
    with pytest.raises(FormatError) as info:
        read_tasks(path)
    assert re.search(
        r"cram_log\.owl, line \d+: malformed XML: Entity 'secret' not defined", str(info.value)
    )
    assert "SECRET" not in str(info.value)


# ---------------------------------------------------------------- streaming


def test_streaming_drops_what_it_has_read(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    n_designators = 20_000
    designators = "\n".join(
        f'    <owl:namedIndividual rdf:about="&log;designator_{i:08d}">\n'
        '        <rdf:type rdf:resource="&knowrob;CRAMDesignator"/>\n'
        f'        <knowrob:equationTime rdf:resource="&log;timepoint_{i}"/>\n'
        "    </owl:namedIndividual>"
        for i in range(n_designators)
    )
    body = task("CRAMAction_first") + "\n" + designators + "\n" + task("CRAMAction_last")
    path = write(tmp_path, owl(body), "big.owl")

    widest = 0
    collect = knowrob._collect

    def spy(element: etree._Element, *args: Any, **kwargs: Any) -> None:
        nonlocal widest
        parent = element.getparent()
        assert parent is not None
        widest = max(widest, len(parent))
        return collect(element, *args, **kwargs)

    monkeypatch.setattr(knowrob, "_collect", spy)
    log = read_tasks(path)
    assert [t.id for t in log.tasks] == ["CRAMAction_first", "CRAMAction_last"]
    # rdf:RDF holds the current individual and the siblings the parser has read ahead
    # (one input block), never the 20 000 already streamed past
    assert widest < n_designators // 20
