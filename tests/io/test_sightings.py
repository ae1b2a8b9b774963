"""robomem.io.sightings: perception results with poses, and manipulations, from OWL logs.

Expected values on the real logs were read by hand from the files (grep), not taken
from the reader's output.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from robomem.errors import FormatError, RecordError, SourceNotFoundError, UsageError
from robomem.io.sightings import read_sightings
from robomem.io.writers import LoggedTask, Perception, write_owl

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "knowrob"
PICK_AND_PLACE = DATA / "pick-and-place" / "cram_log.owl"
PANCAKE = DATA / "pancakemaking" / "pf_1.owl"
TABLESETTING = DATA / "tablesetting" / "sim_exp1.owl"


def needs(path: Path) -> Path:
    if not path.is_file():
        pytest.skip(f"shared KnowRob data not found at {path} (../shared is absent)")
    return path


# ---------------------------------------------------------------- hand-written documents


def owl(body: str, extra_dtd: str = "") -> str:
    return f"""<?xml version="1.0" encoding="utf-8"?>
<!DOCTYPE rdf:RDF [
    <!ENTITY xsd "http://www.w3.org/2001/XMLSchema#" >
    <!ENTITY knowrob "http://knowrob.org/kb/knowrob.owl#" >
    <!ENTITY log "http://knowrob.org/kb/cram_log.owl#" >{extra_dtd}
]>
<rdf:RDF xmlns:owl="http://www.w3.org/2002/07/owl#"
     xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#"
     xmlns:knowrob="http://knowrob.org/kb/knowrob.owl#">
{body}
</rdf:RDF>
"""


def individual(ident: str, *lines: str) -> str:
    inner = "\n".join(f"        {line}" for line in lines)
    return (
        f'    <owl:namedIndividual rdf:about="&log;{ident}">\n{inner}\n    </owl:namedIndividual>'
    )


def ref(prop: str, target: str) -> str:
    return f'<knowrob:{prop} rdf:resource="&log;{target}"/>'


def text(prop: str, value: str) -> str:
    return f'<knowrob:{prop} rdf:datatype="&xsd;string">{value}</knowrob:{prop}>'


def perception_task(
    ident: str, result: str, start: str = "timepoint_10", end: str = "timepoint_11"
) -> str:
    return individual(
        ident,
        '<rdf:type rdf:resource="&knowrob;UIMAPerception"/>',
        text("taskContext", "UIMA-PERCEIVE"),
        ref("startTime", start),
        ref("endTime", end),
        ref("perceptionResult", result),
    )


def result(
    ident: str, pose: str | None, *, kind: str | None = "Cup", time: str | None = "timepoint_10.5"
) -> str:
    lines = ['<rdf:type rdf:resource="&knowrob;CRAMDesignator"/>']
    if kind is not None:
        lines.append(text("designatorObjectType", kind))
    if time is not None:
        lines.append(ref("equationTime", time))
    if pose is not None:
        lines.append(ref("eventOccursAt", pose))
    return individual(ident, *lines)


def pose(ident: str, matrix: np.ndarray | list[list[float]], frame: str | None = "map") -> str:
    m = np.asarray(matrix, dtype=float)
    lines = ['<rdf:type rdf:resource="&knowrob;RotationMatrix3D"/>']
    lines += [
        f'<knowrob:m{i}{j} rdf:datatype="&xsd;double">{float(m[i, j])!r}</knowrob:m{i}{j}>'
        for i in range(4)
        for j in range(4)
    ]
    if frame is not None:
        lines.append(text("relativeTo", frame))
    return individual(ident, *lines)


def obj(ident: str, cls: str, *designators: str) -> str:
    return individual(
        ident,
        f'<rdf:type rdf:resource="&knowrob;{cls}"/>',
        *(ref("designator", d) for d in designators),
    )


def homogeneous(rotation: Rotation, position: list[float]) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rotation.as_matrix()
    m[:3, 3] = position
    return m


def write(tmp_path: Path, body: str, name: str = "log.owl") -> Path:
    path = tmp_path / name
    path.write_text(owl(body), encoding="utf-8")
    return path


def line_of(path: Path, needle: str) -> int:
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if needle in line:
            return number
    raise AssertionError(needle)


# ---------------------------------------------------------------- poses


def test_pose_matrices_become_positions_and_quaternions(tmp_path: Path) -> None:
    rotations = Rotation.random(6, random_state=7)
    positions = np.random.default_rng(3).uniform(-2, 2, size=(6, 3))
    body = []
    for k in range(6):
        body += [
            perception_task(f"UIMAPerception_{k}", f"designator_{k}"),
            result(f"designator_{k}", f"RotationMatrix3D_{k}", time=f"timepoint_{100 + k}.25"),
            pose(f"RotationMatrix3D_{k}", homogeneous(rotations[k], list(positions[k])), "/map"),
        ]
    log = read_sightings(write(tmp_path, "\n".join(body)))
    assert (log.results, log.without_pose, len(log.sightings)) == (6, 0, 6)
    for k, s in enumerate(log.sightings):
        assert s.designator == f"designator_{k}"
        assert s.object == f"designator_{k}"  # no object individual links it
        assert (s.kind, s.frame, s.task) == ("Cup", "map", f"UIMAPerception_{k}")
        assert s.time == 100 + k + 0.25
        np.testing.assert_allclose(s.position, positions[k], rtol=0, atol=1e-12)
        q = np.asarray(s.orientation)
        assert q[3] >= 0 and abs(np.linalg.norm(q) - 1) < 1e-12
        expected = rotations[k].as_quat()
        expected *= np.sign(expected[3])
        np.testing.assert_allclose(q, expected, rtol=0, atol=1e-9)
        # and back: the quaternion rotates like the matrix
        np.testing.assert_allclose(
            Rotation.from_quat(q).as_matrix(), rotations[k].as_matrix(), atol=1e-9
        )


def test_sightings_are_in_time_order_and_identities_follow_links(tmp_path: Path) -> None:
    eye = np.eye(4)
    body = "\n".join(
        [
            perception_task("P_late", "designator_late"),
            perception_task("P_early", "designator_early"),
            perception_task("P_chain", "designator_chain_result"),
            result("designator_late", "pose_late", kind=None, time="timepoint_20"),
            result("designator_early", "pose_early", time="timepoint_5"),
            # The result is linked to no object itself; its chain leads to one.
            individual(
                "designator_chain_request", ref("successorDesignator", "designator_chain_result")
            ),
            result("designator_chain_result", "pose_chain", kind=None, time="timepoint_7"),
            individual(
                "designator_chain_result", ref("successorDesignator", "designator_chain_next")
            ),
            pose("pose_late", eye),
            pose("pose_early", eye),
            pose("pose_chain", eye),
            obj("Cup_Ab3dE9xQ", "Cup", "designator_late", "designator_early"),
            obj("Plate_Zz1", "Plate", "designator_chain_next"),
        ]
    )
    log = read_sightings(write(tmp_path, body))
    assert [s.designator for s in log.sightings] == [
        "designator_early",
        "designator_chain_result",
        "designator_late",
    ]
    assert [s.object for s in log.sightings] == ["Cup_Ab3dE9xQ", "Plate_Zz1", "Cup_Ab3dE9xQ"]
    # designatorObjectType first, else the object's class
    assert [s.kind for s in log.sightings] == ["Cup", "Plate", "Cup"]


def test_time_falls_back_to_the_perception_end(tmp_path: Path) -> None:
    body = "\n".join(
        [
            perception_task("P_1", "designator_1", end="timepoint_42.5"),
            result("designator_1", "pose_1", time=None),
            pose("pose_1", np.eye(4)),
        ]
    )
    (s,) = read_sightings(write(tmp_path, body)).sightings
    assert s.time == 42.5


def test_results_without_a_pose_are_counted_not_dropped(tmp_path: Path) -> None:
    body = "\n".join(
        [
            perception_task("P_1", "designator_1"),
            perception_task("P_2", "designator_2"),
            perception_task("P_3", "designator_undescribed"),
            result("designator_1", "pose_1"),
            result("designator_2", None),
            pose("pose_1", np.eye(4)),
            # a designator with a pose that no perception names: not a sighting
            result("designator_other", "pose_1"),
        ]
    )
    log = read_sightings(write(tmp_path, body))
    assert (log.results, log.without_pose, len(log.sightings)) == (3, 2, 1)
    assert log.describe() == "3 perception results, 1 with a pose"


def test_manipulations_resolve_to_object_identities(tmp_path: Path) -> None:
    body = "\n".join(
        [
            perception_task("P_1", "designator_1"),
            result("designator_1", "pose_1"),
            pose("pose_1", np.eye(4)),
            obj("Cup_1", "Cup", "designator_1"),
            individual(
                "CRAMAction_grasp",
                text("taskContext", "GRASP"),
                ref("startTime", "timepoint_10"),
                ref("endTime", "timepoint_15"),
                ref("objectActedOn", "designator_1"),  # a designator: its object
                ref("objectActedOn", "Cup_1"),  # the object itself: once
                ref("objectActedOn", "designator_unknown"),  # unresolvable: as written
            ),
            individual(
                "Event_point",
                ref("startTime", "timepoint_16"),
                ref("objectActedOn", "Cup_1"),
            ),
        ]
    )
    log = read_sightings(write(tmp_path, body))
    grasp, point = log.manipulations
    assert (grasp.task, grasp.context, grasp.start, grasp.end) == (
        "CRAMAction_grasp",
        "GRASP",
        10.0,
        15.0,
    )
    assert grasp.objects == ("Cup_1", "designator_unknown")
    assert (point.context, point.start, point.end, point.objects) == (None, 16.0, 16.0, ("Cup_1",))


# ---------------------------------------------------------------- write_owl


def test_reads_what_write_owl_writes(tmp_path: Path) -> None:
    rot = Rotation.from_euler("z", 40, degrees=True)
    seen = Perception(
        "designator_aa",
        "Cup_object_aa",
        "Cup",
        (0.8, -0.1, 0.775),
        tuple(rot.as_quat()),
        1767225602.5,
    )
    other = Perception(
        "designator_bb",
        "Box_object_bb",
        "Box",
        (0.6, 0.2, 0.8),
        (0, 0, 0, 1),
        1767225603.25,
        frame="odom",
    )
    top = LoggedTask(
        "CRAMAction_top",
        "CRAMAction",
        "ANONYMOUS-TOP-LEVEL",
        1767225600.0,
        1767225610.0,
        subtasks=(
            LoggedTask(
                "CRAMAction_grasp",
                "CRAMAction",
                "GRASP",
                1767225601.0,
                1767225609.0,
                objects=("designator_aa",),
                subtasks=(
                    LoggedTask(
                        "UIMAPerception_1",
                        "UIMAPerception",
                        "UIMA-PERCEIVE",
                        1767225601.0,
                        1767225602.5,
                        perception=seen,
                    ),
                    LoggedTask(
                        "UIMAPerception_2",
                        "UIMAPerception",
                        "UIMA-PERCEIVE",
                        1767225602.5,
                        1767225603.25,
                        perception=other,
                    ),
                ),
            ),
        ),
    )
    log = read_sightings(write_owl(tmp_path / "task_log.owl", top))
    assert (log.results, log.without_pose) == (2, 0)
    a, b = log.sightings
    assert (a.object, a.kind, a.frame, a.designator, a.task) == (
        "Cup_object_aa",
        "Cup",
        "map",
        "designator_aa",
        "UIMAPerception_1",
    )
    assert a.time == 1767225602.5
    np.testing.assert_allclose(a.position, (0.8, -0.1, 0.775), atol=1e-12)
    np.testing.assert_allclose(a.orientation, rot.as_quat(), atol=1e-12)
    assert (b.object, b.kind, b.frame, b.time) == ("Box_object_bb", "Box", "odom", 1767225603.25)
    (grasp,) = log.manipulations
    assert (grasp.task, grasp.objects) == ("CRAMAction_grasp", ("Cup_object_aa",))
    assert {s.source for s in log.sightings} == {str(tmp_path / "task_log.owl")}


# ---------------------------------------------------------------- errors


def test_a_matrix_that_is_not_rigid_names_line_and_individual(tmp_path: Path) -> None:
    sheared = np.eye(4)
    sheared[0, 1] = 0.2
    body = "\n".join(
        [
            perception_task("P_1", "designator_1"),
            result("designator_1", "RotationMatrix3D_bad"),
            pose("RotationMatrix3D_bad", sheared),
        ]
    )
    path = write(tmp_path, body)
    line = line_of(path, 'rdf:about="&log;RotationMatrix3D_bad"')
    with pytest.raises(RecordError, match="not a rigid transform") as info:
        read_sightings(path)
    assert info.value.location == f"line {line} (RotationMatrix3D_bad)"
    assert info.value.source == str(path)
    skipped = read_sightings(path, on_error="skip")
    assert skipped.sightings == ()
    assert skipped.skipped == {"pose not rigid": (1, f"line {line} (RotationMatrix3D_bad)")}
    assert skipped.describe() == "1 perception result, with a pose (1 skipped as invalid)"


@pytest.mark.parametrize(
    ("matrix", "message"),
    [
        (np.diag([1.0, 1.0, -1.0, 1.0]), "reflection"),
        (np.vstack([np.eye(4)[:3], [0.0, 0.0, 0.5, 1.0]]), "bottom row"),
    ],
)
def test_reflections_and_projective_rows_are_refused(
    tmp_path: Path, matrix: np.ndarray, message: str
) -> None:
    body = "\n".join(
        [perception_task("P_1", "d_1"), result("d_1", "pose_1"), pose("pose_1", matrix)]
    )
    with pytest.raises(RecordError, match=message):
        read_sightings(write(tmp_path, body))


def test_a_rigid_matrix_printed_with_few_digits_is_accepted(tmp_path: Path) -> None:
    m = np.round(homogeneous(Rotation.from_euler("xyz", [10, 20, 30], degrees=True), [1, 2, 3]), 7)
    body = "\n".join([perception_task("P_1", "d_1"), result("d_1", "pose_1"), pose("pose_1", m)])
    (s,) = read_sightings(write(tmp_path, body)).sightings
    np.testing.assert_allclose(s.position, (1, 2, 3))


def test_a_missing_pose_names_the_designator(tmp_path: Path) -> None:
    body = "\n".join(
        [perception_task("P_1", "designator_1"), result("designator_1", "RotationMatrix3D_gone")]
    )
    path = write(tmp_path, body)
    line = line_of(path, 'rdf:about="&log;designator_1"')
    with pytest.raises(RecordError, match="RotationMatrix3D_gone.*no such pose") as info:
        read_sightings(path)
    assert info.value.location == f"line {line} (designator_1)"


def test_a_bad_time_names_the_designator(tmp_path: Path) -> None:
    body = "\n".join(
        [
            perception_task("P_1", "designator_1"),
            result("designator_1", "pose_1", time="timepoint_soon"),
            pose("pose_1", np.eye(4)),
        ]
    )
    path = write(tmp_path, body)
    line = line_of(path, 'rdf:about="&log;designator_1"')
    with pytest.raises(RecordError, match="equationTime 'timepoint_soon'") as info:
        read_sightings(path)
    assert info.value.location == f"line {line} (designator_1)"
    assert read_sightings(path, on_error="skip").skipped == {
        "bad timepoint": (1, f"line {line} (designator_1)")
    }


def test_no_time_at_all_is_an_error(tmp_path: Path) -> None:
    body = "\n".join(
        [
            individual("P_1", ref("perceptionResult", "designator_1")),
            result("designator_1", "pose_1", time=None),
            pose("pose_1", np.eye(4)),
        ]
    )
    with pytest.raises(RecordError, match="found neither"):
        read_sightings(write(tmp_path, body))


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            lambda t: t.replace('<knowrob:m12 rdf:datatype="&xsd;double">0.0</knowrob:m12>', ""),
            "m12 is missing",
        ),
        (
            lambda t: t.replace(
                '<knowrob:m12 rdf:datatype="&xsd;double">0.0</knowrob:m12>',
                "<knowrob:m12>zero</knowrob:m12>",
            ),
            "m12 'zero': expected a number",
        ),
        (
            lambda t: t.replace(
                '<knowrob:m12 rdf:datatype="&xsd;double">0.0</knowrob:m12>',
                "<knowrob:m12>nan</knowrob:m12>",
            ),
            "finite",
        ),
        (
            lambda t: t.replace(
                '<knowrob:relativeTo rdf:datatype="&xsd;string">map</knowrob:relativeTo>', ""
            ),
            "relativeTo",
        ),
    ],
)
def test_incomplete_poses_are_record_errors(tmp_path: Path, edit, message: str) -> None:
    body = "\n".join(
        [perception_task("P_1", "d_1"), result("d_1", "pose_1"), pose("pose_1", np.eye(4))]
    )
    path = tmp_path / "log.owl"
    path.write_text(edit(owl(body)), encoding="utf-8")
    with pytest.raises(RecordError, match=message) as info:
        read_sightings(path)
    assert "(pose_1)" in str(info.value.location)


def test_a_manipulation_without_a_start_is_an_error(tmp_path: Path) -> None:
    body = individual("CRAMAction_x", text("taskContext", "GRASP"), ref("objectActedOn", "Cup_1"))
    path = write(tmp_path, body)
    with pytest.raises(RecordError, match="startTime") as info:
        read_sightings(path)
    assert info.value.location == f"line {line_of(path, 'CRAMAction_x')} (CRAMAction_x)"
    assert read_sightings(path, on_error="skip").manipulations == ()


def test_file_and_argument_errors(tmp_path: Path) -> None:
    with pytest.raises(SourceNotFoundError):
        read_sightings(tmp_path / "absent.owl")
    with pytest.raises(FormatError, match="directory"):
        read_sightings(tmp_path)
    broken = tmp_path / "broken.owl"
    broken.write_text(owl(individual("x", ref("designator", "d")))[:-20], encoding="utf-8")
    with pytest.raises(FormatError, match="malformed XML"):
        read_sightings(broken)
    not_rdf = tmp_path / "not_rdf.owl"
    not_rdf.write_text("<html><owl:namedIndividual/></html>", encoding="utf-8")
    with pytest.raises(FormatError):
        read_sightings(not_rdf)
    with pytest.raises(UsageError, match="on_error"):
        read_sightings(broken, on_error="ignore")
    with pytest.raises(UsageError, match="tolerance"):
        read_sightings(broken, tolerance=0)


def test_external_entities_are_not_read(tmp_path: Path) -> None:
    secret = tmp_path / "secret.txt"
    secret.write_text("SECRET-KIND", encoding="utf-8")
    dtd = f'\n    <!ENTITY secret SYSTEM "{secret.as_uri()}" >'
    body = "\n".join(
        [
            perception_task("P_1", "d_1"),
            result("d_1", "pose_1", kind="&secret;"),
            pose("pose_1", np.eye(4)),
        ]
    )
    path = tmp_path / "log.owl"
    path.write_text(owl(body, extra_dtd=dtd), encoding="utf-8")
    # The entity is never loaded, so the document refers to an entity it does not
    # define: refused, saying which, where. The secret appears nowhere.
    with pytest.raises(FormatError, match=r"log\.owl, line \d+: malformed XML: Entity 'secret'"):
        read_sightings(path)


# ---------------------------------------------------------------- the real logs


def test_the_real_pick_and_place_log_has_results_but_no_poses() -> None:
    log = read_sightings(needs(PICK_AND_PLACE))
    # grep -c perceptionResult: 13 links (no declaration of the property), none with
    # an eventOccursAt (grep -c eventOccursAt: 0).
    assert (log.results, log.without_pose, log.sightings) == (13, 13, ())
    assert log.describe() == "13 perception results, none with a pose"
    assert log.skipped == {}
    # 21 objectActedOn lines, one of them the property declaration.
    assert len(log.manipulations) == 20
    first = log.manipulations[0]
    assert (first.task, first.objects, first.start, first.end) == (
        "UIMAPerception_f4EjbBKP",
        ("UIMAPerception_f4EjbBKP_object_0",),
        1396512459.0,
        1396512464.0,
    )


@pytest.mark.parametrize("path", [PANCAKE, TABLESETTING], ids=["pancake", "tablesetting"])
def test_the_real_simulation_logs_have_no_perception(path: Path) -> None:
    log = read_sightings(needs(path))
    assert (log.results, log.without_pose, log.sightings) == (0, 0, ())
    assert log.describe() == "no perception results"
    assert log.manipulations[0].objects[0].startswith("Cup_object_")
