"""The OWL writer: a task log as CRAM's ``cram_log.owl``.

``cram_log.owl`` (:func:`write_owl`)
    RDF/XML in the vocabulary and layout of CRAM's OWL exporter, in this order: the
    DOCTYPE with the ``owl``, ``xsd``, ``knowrob``, ``rdfs``, ``rdf`` and ``log``
    entities; property and class declarations; the events (tasks, parents before
    children) as ``owl:namedIndividual`` with ``rdf:type``, ``knowrob:taskContext``,
    ``knowrob:goalContext``, ``knowrob:startTime`` / ``endTime``, ``knowrob:subAction``
    (in order), ``knowrob:previousAction`` / ``nextAction`` between siblings,
    ``knowrob:objectActedOn``, ``knowrob:perceptionRequest`` /
    ``perceptionResult``, ``knowrob:eventFailure`` (on the raising task) and
    ``knowrob:caughtFailure`` (on the catching one); the perceived objects (typed, e.g.
    ``knowrob:Cup``, with a ``knowrob:designator`` for each perception of them: an object
    seen several times is one individual, in the order first seen, its designators in
    the order of the perceptions); the designators (``CRAMDesignator``;
    a perception result has ``knowrob:designatorObjectType``, ``knowrob:equationTime``
    and ``knowrob:eventOccursAt`` a pose); the poses (``RotationMatrix3D`` with
    ``knowrob:m00`` … ``knowrob:m33`` as ``xsd:double``, the row-major 4x4 matrix
    ``T(frame ← object)``, and ``knowrob:relativeTo`` the frame); the failures (typed by
    class, ``rdfs:label`` ``CRAM-PLAN-FAILURES:<UPPER-KEBAB>``, ``knowrob:startTime``);
    and the timepoints as ``owl:NamedIndividual`` (capital N, as the real logs) of type
    ``knowrob:TimePoint``, in time order. A time ``t`` seconds is named
    ``timepoint_<t>`` rounded to the millisecond: whole seconds as plain integers
    (``timepoint_1396512489``), else with the fraction and no trailing zeros
    (``timepoint_1396512489.12``).
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Iterator
from pathlib import Path
from xml.sax.saxutils import escape

from robomem.io.writers.atomic import _atomic
from robomem.io.writers.task_log import (
    LoggedTask,
    Perception,
    _milliseconds,
    _timepoint_ms,
    failure_label,
)
from robomem.io.writers.values import _UNIT_TOLERANCE

# Ids become URI fragments after "&log;" and local names of the reader: keep them NCNames.
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_.\-]*")


def _name(value: str, what: str) -> str:
    if not isinstance(value, str) or _NAME.fullmatch(value) is None:
        raise ValueError(
            f"{what} {value!r}: expected a name of letters, digits, '_', '.', '-' "
            "(not starting with a digit, '.' or '-')"
        )
    return value


def _text(value: str) -> str:
    return escape(value)


def _double(value: float) -> str:
    return f'rdf:datatype="&xsd;double">{float(value)!r}'


class _Timepoints:
    def __init__(self) -> None:
        self.ms: set[int] = set()

    def ref(self, seconds: float, what: str) -> str:
        ms = _milliseconds(seconds, what)
        self.ms.add(ms)
        return f"&log;{_timepoint_ms(ms)}"


#: The file name robomem's generators (:mod:`robomem.samples`, :mod:`robomem.sim`) give
#: the task logs they write. Real CRAM logs are called ``cram_log.owl``; ours are named
#: apart so that a generated log is never taken for a recorded one (the readers go by
#: content and read any ``*.owl``, so the name changes nothing else).
TASK_LOG = "task_log.owl"

#: The head of a cram_log.owl, as CRAM writes it: the entity block, the namespaces and
#: the ontology element.
OWL_HEADER = """<?xml version="1.0" encoding="utf-8"?>

<!DOCTYPE rdf:RDF [
    <!ENTITY owl "http://www.w3.org/2002/07/owl#" >
    <!ENTITY xsd "http://www.w3.org/2001/XMLSchema#" >
    <!ENTITY knowrob "http://knowrob.org/kb/knowrob.owl#" >
    <!ENTITY rdfs "http://www.w3.org/2000/01/rdf-schema#" >
    <!ENTITY rdf "http://www.w3.org/1999/02/22-rdf-syntax-ns#" >
    <!ENTITY log "http://knowrob.org/kb/cram_log.owl#" >
]>

<rdf:RDF xmlns="http://knowrob.org/kb/cram_log.owl#"
     xml:base="http://knowrob.org/kb/cram_log.owl"
     xmlns:owl="http://www.w3.org/2002/07/owl#"
     xmlns:xsd="http://www.w3.org/2001/XMLSchema#"
     xmlns:knowrob="http://knowrob.org/kb/knowrob.owl#"
     xmlns:rdfs="http://www.w3.org/2000/01/rdf-schema#"
     xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#"
     xmlns:log="http://knowrob.org/kb/cram_log.owl#">

    <owl:Ontology rdf:about="http://knowrob.org/kb/cram_log.owl">
        <owl:imports rdf:resource="knowrob.owl"/>
    </owl:Ontology>
"""

_OWL_PROPERTIES = (
    "startTime",
    "endTime",
    "previousAction",
    "nextAction",
    "subAction",
    "objectActedOn",
    "eventFailure",
    "caughtFailure",
    "designator",
    "successorDesignator",
    "equationTime",
    "eventOccursAt",
    "perceptionRequest",
    "perceptionResult",
    "taskContext",
    "goalContext",
)
_MATRIX_KEYS = tuple(f"m{i}{j}" for i in range(4) for j in range(4))


def _check_tree(top: LoggedTask) -> None:
    """Unique ids, sound times and failures, caught failures raised at or below the catcher."""
    seen: set[str] = set()

    # An object individual is one physical object: seen again, it gets another designator,
    # so its name recurs (with the same type) while every other id is used once.
    object_types: dict[str, str] = {}

    def claim(ident: str, what: str) -> None:
        _name(ident, what)
        if ident in seen:
            raise ValueError(f"{what} {ident!r}: the id is used twice in the log")
        seen.add(ident)

    for task in top.walk():
        where = f"task {task.id!r}"
        if not isinstance(task, LoggedTask):
            raise ValueError(f"expected LoggedTask, got {type(task).__name__}")
        claim(task.id, "task id")
        _name(task.type, f"{where}: type")
        if not isinstance(task.context, str):
            raise ValueError(f"{where}: context must be a string, got {task.context!r}")
        start = _milliseconds(task.start, f"{where}: start")
        end = _milliseconds(task.end, f"{where}: end")
        if end < start:
            raise ValueError(f"{where}: ends ({task.end!r}) before it starts ({task.start!r})")
        for obj in task.objects:
            _name(obj, f"{where}: object")
        for failure in task.failures_raised:
            claim(failure.id, f"{where}: failure id")
            _name(failure.cls, f"{where}: failure class")
            _milliseconds(failure.time, f"{where}: failure {failure.id!r} time")
        if task.perception is not None:
            p = task.perception
            claim(p.designator_id, f"{where}: designator id")
            claim(p.request_id, f"{where}: request designator id")
            claim(p.pose_id, f"{where}: pose id")
            _name(p.object_type, f"{where}: object type")
            known = object_types.get(p.object_name)
            if known is None:
                claim(p.object_name, f"{where}: object name")
                object_types[p.object_name] = p.object_type
            elif known != p.object_type:
                raise ValueError(
                    f"{where}: object {p.object_name!r} is perceived as a {p.object_type!r}, "
                    f"before as a {known!r}"
                )
            _milliseconds(p.time, f"{where}: perception time")
            norm = math.sqrt(math.fsum(v * v for v in p.orientation))
            if abs(norm - 1.0) > _UNIT_TOLERANCE:
                raise ValueError(f"{where}: perception orientation is not a unit quaternion")
    for task in top.walk():
        below = {f.id for t in task.walk() for f in t.failures_raised}
        for fid in task.failures_caught:
            if fid not in below:
                raise ValueError(
                    f"task {task.id!r}: caught failure {fid!r} is not raised by it or below it"
                )


def _task_lines(task: LoggedTask, parent: LoggedTask | None, times: _Timepoints) -> Iterator[str]:
    where = f"task {task.id!r}"
    yield f'    <owl:namedIndividual rdf:about="&log;{task.id}">'
    yield f'        <rdf:type rdf:resource="&knowrob;{task.type}"/>'
    yield (
        f'        <knowrob:taskContext rdf:datatype="&xsd;string">{_text(task.context)}'
        "</knowrob:taskContext>"
    )
    if task.goal_context is not None:
        yield (
            f'        <knowrob:goalContext rdf:datatype="&xsd;string">'
            f"{_text(task.goal_context)}</knowrob:goalContext>"
        )
    yield f'        <knowrob:startTime rdf:resource="{times.ref(task.start, where)}"/>'
    yield f'        <knowrob:endTime rdf:resource="{times.ref(task.end, where)}"/>'
    for child in task.subtasks:
        yield f'        <knowrob:subAction rdf:resource="&log;{child.id}"/>'
    if parent is not None:
        siblings = parent.subtasks
        position = next(i for i, s in enumerate(siblings) if s is task)
        if position > 0:
            yield (
                f'        <knowrob:previousAction rdf:resource="&log;{siblings[position - 1].id}"/>'
            )
        if position + 1 < len(siblings):
            yield f'        <knowrob:nextAction rdf:resource="&log;{siblings[position + 1].id}"/>'
    for obj in dict.fromkeys(task.objects):
        yield f'        <knowrob:objectActedOn rdf:resource="&log;{obj}"/>'
    if task.perception is not None:
        p = task.perception
        yield f'        <knowrob:perceptionRequest rdf:resource="&log;{p.request_id}"/>'
        yield f'        <knowrob:perceptionResult rdf:resource="&log;{p.designator_id}"/>'
    for failure in task.failures_raised:
        yield f'        <knowrob:eventFailure rdf:resource="&log;{failure.id}"/>'
    for fid in dict.fromkeys(task.failures_caught):
        yield f'        <knowrob:caughtFailure rdf:resource="&log;{fid}"/>'
    yield "    </owl:namedIndividual>"
    yield ""


def _owl_lines(top: LoggedTask, epoch_note: str | None) -> Iterator[str]:
    times = _Timepoints()
    tasks = list(top.walk())
    parents: dict[int, LoggedTask] = {id(c): t for t in tasks for c in t.subtasks}
    perceptions = [t.perception for t in tasks if t.perception is not None]
    failures = [f for t in tasks for f in t.failures_raised]

    yield OWL_HEADER
    if epoch_note is not None:
        if "--" in epoch_note or epoch_note.endswith("-"):
            raise ValueError(f"epoch_note {epoch_note!r}: an XML comment cannot hold '--'")
        yield f"    <!-- {epoch_note} -->"
        yield ""
    yield "    <!-- Property Definitions -->"
    yield ""
    for name in _OWL_PROPERTIES:
        yield f'    <owl:ObjectProperty rdf:about="&knowrob;{name}"/>'
        yield ""
    yield "    <!-- Class Definitions -->"
    yield ""
    for cls in dict.fromkeys([*(t.type for t in tasks), "TimePoint"]):
        yield f'    <owl:Class rdf:about="&knowrob;{cls}"/>'
        yield ""

    yield "    <!-- Event Individuals -->"
    yield ""
    for task in tasks:
        yield from _task_lines(task, parents.get(id(task)), times)

    yield "    <!-- Object Individuals -->"
    yield ""
    # One individual per object, with a designator for each time it was seen, in order.
    sightings: dict[str, list[Perception]] = {}
    for p in perceptions:
        sightings.setdefault(p.object_name, []).append(p)
    for name, seen in sightings.items():
        yield f'    <owl:namedIndividual rdf:about="&log;{name}">'
        yield f'        <rdf:type rdf:resource="&knowrob;{seen[0].object_type}"/>'
        for p in seen:
            yield f'        <knowrob:designator rdf:resource="&log;{p.designator_id}"/>'
        yield "    </owl:namedIndividual>"
        yield ""

    yield "    <!-- Designator Individuals -->"
    yield ""
    declared = {name for p in perceptions for name in (p.designator_id, p.object_name)}
    for p in perceptions:
        yield f'    <owl:namedIndividual rdf:about="&log;{p.request_id}">'
        yield '        <rdf:type rdf:resource="&knowrob;CRAMDesignator"/>'
        yield f'        <knowrob:successorDesignator rdf:resource="&log;{p.designator_id}"/>'
        yield "    </owl:namedIndividual>"
        yield ""
        when = times.ref(p.time, f"designator {p.designator_id!r}")
        yield f'    <owl:namedIndividual rdf:about="&log;{p.designator_id}">'
        yield '        <rdf:type rdf:resource="&knowrob;CRAMDesignator"/>'
        yield (
            '        <knowrob:designatorObjectType rdf:datatype="&xsd;string">'
            f"{_text(p.object_type)}</knowrob:designatorObjectType>"
        )
        yield f'        <knowrob:equationTime rdf:resource="{when}"/>'
        yield f'        <knowrob:eventOccursAt rdf:resource="&log;{p.pose_id}"/>'
        yield "    </owl:namedIndividual>"
        yield ""
    for obj in dict.fromkeys(o for t in tasks for o in t.objects):
        if obj in declared:
            continue
        yield f'    <owl:namedIndividual rdf:about="&log;{obj}">'
        yield '        <rdf:type rdf:resource="&knowrob;CRAMDesignator"/>'
        yield "    </owl:namedIndividual>"
        yield ""

    yield "    <!-- Pose Individuals -->"
    yield ""
    for p in perceptions:
        yield f'    <owl:namedIndividual rdf:about="&log;{p.pose_id}">'
        yield '        <rdf:type rdf:resource="&knowrob;RotationMatrix3D"/>'
        values = [v for row in p.matrix() for v in row]
        for key, value in zip(_MATRIX_KEYS, values, strict=True):
            yield f"        <knowrob:{key} {_double(value)}</knowrob:{key}>"
        yield (
            f'        <knowrob:relativeTo rdf:datatype="&xsd;string">{_text(p.frame)}'
            "</knowrob:relativeTo>"
        )
        yield "    </owl:namedIndividual>"
        yield ""

    yield "    <!-- Failure Individuals -->"
    yield ""
    for failure in failures:
        at = times.ref(failure.time, f"failure {failure.id!r}")
        yield f'    <owl:namedIndividual rdf:about="&log;{failure.id}">'
        yield f'        <rdf:type rdf:resource="&knowrob;{failure.cls}"/>'
        yield (
            f'        <rdfs:label rdf:datatype="&xsd;string">{failure_label(failure.cls)}'
            "</rdfs:label>"
        )
        yield f'        <knowrob:startTime rdf:resource="{at}"/>'
        yield "    </owl:namedIndividual>"
        yield ""

    yield "    <!-- Timepoint Individuals -->"
    yield ""
    for ms in sorted(times.ms):
        yield f'    <owl:NamedIndividual rdf:about="&log;{_timepoint_ms(ms)}">'
        yield '        <rdf:type rdf:resource="&knowrob;TimePoint"/>'
        yield "    </owl:NamedIndividual>"
        yield ""
    yield "</rdf:RDF>"


def write_owl(
    path: str | os.PathLike[str], top: LoggedTask, *, epoch_note: str | None = None
) -> Path:
    """Write a task tree as a CRAM ``cram_log.owl`` (layout in the module docstring).

    Parameters
    ----------
    path : str or path-like
        The file to write (replaced atomically); its folder is created if missing.
    top : LoggedTask
        The top-level task (e.g. ``CRAMAction`` ``ANONYMOUS-TOP-LEVEL``).
    epoch_note : str or None, default None
        A comment written after the ontology header, e.g. what the times count from
        (``"times: seconds of the simulation clock"``). It cannot hold ``--``.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ValueError
        On an id used twice (an object individual's name recurs only as the
        ``object_name`` of perceptions with the same ``object_type``) or not a name
        (letters, digits, ``_ . -``), a negative or non-finite time, a task ending before
        it starts, a caught failure not raised by the catcher or below it, or a perception
        quaternion that is not unit.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from robomem.io.knowrob import read_tasks
    >>> task = LoggedTask("CRAMAction_a1", "CRAMAction", "ANONYMOUS-TOP-LEVEL", 10.0, 12.5)
    >>> out = write_owl(pathlib.Path(tempfile.mkdtemp()) / "cram_log.owl", task)
    >>> [(t.id, t.start, t.end) for t in read_tasks(out).tasks]
    [('CRAMAction_a1', 10.0, 12.5)]
    """
    _check_tree(top)
    if epoch_note is not None and ("--" in epoch_note or epoch_note.endswith("-")):
        raise ValueError(f"epoch_note {epoch_note!r}: an XML comment cannot hold '--'")
    target = Path(path)
    with _atomic(target) as stream:
        for line in _owl_lines(top, epoch_note):
            stream.write(line.encode("utf-8") + b"\n")
    return target
