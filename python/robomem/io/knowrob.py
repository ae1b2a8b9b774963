"""Read KnowRob / CRAM OWL task logs (``cram_log.owl``) into :class:`~robomem.model.Task` values.

A CRAM log is an RDF/XML document: a flat list of ``owl:namedIndividual`` (or
``owl:NamedIndividual``, or ``rdf:Description``) elements directly under ``rdf:RDF``;
typed-node elements and nested descriptions are not read. Properties are matched by their
local name whatever their namespace, so the ``knowrob.org`` and the older
``ias.cs.tum.edu`` namespaces both work. Individual ids are the local names of
``rdf:about`` (the part after ``#``, or after the last ``/`` when there is no ``#``).

Which individuals are tasks
    An individual is a task when it has a ``knowrob:taskContext`` or a
    ``knowrob:endTime``, and it is not a failure, i.e. no individual names it as a
    ``caughtFailure`` or ``eventFailure``. A task must have exactly one ``startTime``
    and one ``endTime``; a missing one is a record error. Individuals with only a
    ``startTime`` are point events (failures in real logs) and are not tasks, and
    neither are designators, timepoints, images, objects or experiment metadata
    (those have no ``taskContext`` and no ``endTime``). In the pick-and-place log
    this rule gives exactly the 1427 individuals that carry a ``taskContext``.

Time format
    ``startTime`` / ``endTime`` name a timepoint individual
    ``timepoint_<seconds>``, where ``<seconds>`` is digits with an optional fraction:
    ``timepoint_1396512489`` → 1396512489.0 (unix seconds), ``timepoint_11.604`` →
    11.604 (relative seconds, simulation logs), ``timepoint_1396512489.123``.
    Anything else is a record error, and so is a task that ends before it starts
    (``end == start`` is allowed: CRAM logs whole seconds).

The task tree
    The parent of a task is the first task, in document order, that lists it as a
    ``subAction``; individuals that are not tasks (``ExperimentMetaData``,
    ``RobotExperiment``) are never parents. ``subtasks`` are the ``subAction``
    entries that are tasks of the log, in log order, without repeats. A
    ``subAction`` chain that loops back to an ancestor is a record error of the
    task that closes the loop.

Outcome rule
    CRAM writes ``eventFailure`` on the task that raised a failure and
    ``caughtFailure`` on the ``WithFailureHandling`` tasks that caught it. For a task
    ``T``, the failures that escape it are defined bottom-up::

        escaped(T) = (eventFailure(T) ∪ ⋃ escaped(child)) − caughtFailure(T)

    so a failure escapes ``T`` when it was raised in ``T`` or below and was caught
    neither by ``T`` nor by a task between ``T`` and the raising task. ``T`` failed
    when ``escaped(T)`` is not empty, and succeeded otherwise. Where the log has a
    ``knowrob:taskSuccess`` boolean (simulation logs), it alone decides the task's
    own ``succeeded``. ``Outcome.failures`` lists the classes (the failures'
    ``rdf:type`` local names) of every failure referenced, raised or caught, by
    ``T`` or any task below it, ordered by the position of the failure individual
    in the file, without repeats. A task that recovered from a failure lower down
    therefore succeeded yet still names the failure class.

    ``Outcome.escaped`` lists the classes of ``escaped(T)``, in the same order: why
    ``T`` failed. :attr:`Outcome.recovered` is the rest of ``failures``, the
    classes caught inside ``T`` (or, for a caught-only reference, caught by a task
    of ``T``'s subtree). A task that succeeded has no escaped classes: where
    ``taskSuccess true`` overrules a non-empty ``escaped(T)``, those failures count
    as recovered; where ``taskSuccess false`` fails a task with an empty
    ``escaped(T)``, it failed with no escaped class (the log does not say why).

What real logs leave out (read, and counted in :attr:`TaskLog.incomplete`)
    CRAM's logger writes some things only in part, and such a log is read as it is:

    - a ``caughtFailure`` or ``eventFailure`` that names an individual the file never
      defines, or defines without an ``rdf:type`` (the PR2 pick-and-place and dough
      rolling logs of the public collection name ``WithFailureHandling_…_failure_1``
      from several tasks and define it nowhere): a failure of unknown class, named
      ``"unknown"`` (:data:`UNKNOWN`) in :attr:`Outcome.failures` and ``escaped``; the
      outcome rule is unchanged, as the failure's identity is known;
    - a task without an ``rdf:type``: its type is ``"unknown"``;
    - a task that never ended (the robot or the logger stopped first). CRAM's logger
      writes every task's ``endTime``, as ``timepoint_`` followed by the time the task
      ended, and so as a bare ``timepoint_`` for a task that has none; the
      ``taskSuccess`` it then writes is the default of a task not yet ended (true or
      false by the logger's version), not an outcome. Such a task ends at the log's
      last time (the latest ``startTime`` or ``endTime`` of any task, never before its
      own start) and its own outcome is unknown (``succeeded`` None). A task without
      any ``endTime`` (a log cut by other means) is read the same way, except that a
      ``taskSuccess`` it has decides its outcome.

    Each is counted by kind with its first location. ``strict=True`` makes them record
    errors, as they were before: for a log that must be complete.

    What is not read leniently: times that contradict each other (a task that ends
    before it starts, two ``endTime`` values), a timepoint that is not one, a bad
    ``taskSuccess``, a ``subAction`` cycle. Those are not missing, they are wrong, and
    nothing says which of the values to believe.

Errors
    A missing file raises :class:`~robomem.errors.SourceNotFoundError`. Malformed
    XML (or a document that is not ``rdf:RDF``) raises
    :class:`~robomem.errors.FormatError` with the line, whatever ``on_error`` says:
    the parser cannot resume after it. Record-level problems (bad times, end before
    start, a bad ``taskSuccess``, repeated single-valued properties, a ``subAction``
    cycle; with ``strict=True`` also what the log leaves out, above) raise
    :class:`~robomem.errors.RecordError` naming the line and the individual; with
    ``on_error="skip"`` the task is dropped and counted in :attr:`TaskLog.skipped`
    (references to it from other tasks then no longer resolve).

Safety and memory
    The file is streamed with :func:`lxml.etree.iterparse`; each individual is
    cleared, and its finished siblings deleted, once read. Only tasks and the
    classes of non-bulk individuals (not designators, timepoints or images) are
    kept, so failure references can be resolved after streaming (failures come
    after the tasks that name them). Entities declared in the document's internal
    DTD subset (``&log;``, ``&knowrob;``) are expanded; external entities and the
    network are never used.
"""

from __future__ import annotations

import contextlib
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

from lxml import etree

from robomem._skips import SkipCounter, check_on_error
from robomem.errors import FormatError, RecordError, SourceNotFoundError, UsageError
from robomem.model import Outcome, Task

__all__ = [
    "UNKNOWN",
    "TaskLog",
    "iter_individuals",
    "parse_timepoint",
    "read_properties",
    "read_tasks",
]

_RDF = "{http://www.w3.org/1999/02/22-rdf-syntax-ns#}"
_RDF_ABOUT = _RDF + "about"
_RDF_ID = _RDF + "ID"
_RDF_RESOURCE = _RDF + "resource"

# Top-level elements that describe one individual, in any namespace.
_INDIVIDUAL_TAGS = ("{*}namedIndividual", "{*}NamedIndividual", "{*}Description")

_SINGLE = (
    "taskContext",
    "goalContext",
    "startTime",
    "endTime",
    "previousAction",
    "nextAction",
    "taskSuccess",
)
_MULTI = (
    "subAction",
    "objectActedOn",
    "perceptionRequest",
    "perceptionResult",
    "caughtFailure",
    "eventFailure",
)
_PROPERTIES = frozenset(("type", *_SINGLE, *_MULTI))

# Individuals of these classes are numerous and never failures: their class is not kept.
_BULK_TYPES = frozenset(("CRAMDesignator", "TimePoint", "CameraImage"))

UNKNOWN = "unknown"
"""The class of a failure, and the type of a task, that the log does not give."""

_UNDEFINED_FAILURE = f"failures without a class in this file (read as class {UNKNOWN!r})"
_UNTYPED_TASK = f"tasks without an rdf:type (read as type {UNKNOWN!r})"
_CUT_OFF_TASK = "tasks without an endTime (read as ending at the log's last time, outcome unknown)"
_NEVER_ENDED_TASK = (
    "tasks whose endTime is 'timepoint_' without a time, the logger's mark of a task that "
    "never ended (read as ending at the log's last time, outcome unknown)"
)
_EMPTY_TIMEPOINT = "timepoint_"

_TIMEPOINT = re.compile(r"timepoint_([0-9]+(?:\.[0-9]+)?)")
_OUTCOMES = ("succeeded", "failed", "unknown")


@dataclass(frozen=True)
class TaskLog:
    """The tasks of one task log.

    Attributes
    ----------
    source : str
        The file the tasks were read from.
    tasks : tuple of Task, of length n_tasks
        In document order.
    skipped : dict of str to (int, str)
        Reason → (count, first location such as ``"line 1146 (CRAMAction_x)"``) of
        the tasks dropped with ``on_error="skip"``; empty otherwise.
    incomplete : dict of str to (int, str)
        What the log leaves out and was read as unknown (module docstring: failures
        without a class, tasks without a type or an end), kind → (count, first
        location); empty with ``strict=True``.
    """

    source: str
    tasks: tuple[Task, ...]
    skipped: dict[str, tuple[int, str]] = field(default_factory=dict)
    incomplete: dict[str, tuple[int, str]] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.tasks)

    def by_id(self) -> dict[str, Task]:
        """Return the tasks keyed by id.

        Returns
        -------
        dict of str to Task
            One entry per task, in document order.
        """
        return {task.id: task for task in self.tasks}

    def select(
        self,
        *,
        type: str | None = None,
        context: str | None = None,
        outcome: str | None = None,
    ) -> list[Task]:
        """Return the tasks that match every given criterion, in document order.

        Matching is exact and case-sensitive on the local names as the log spells
        them (``type="CRAMAction"``, ``context="GRASP"``).

        Parameters
        ----------
        type : str, optional
            The ``rdf:type`` local name.
        context : str, optional
            The ``taskContext``.
        outcome : {"succeeded", "failed", "unknown"}, optional
            :attr:`Outcome.label`.

        Returns
        -------
        list of Task
            Possibly empty.

        Raises
        ------
        UsageError
            If ``outcome`` is not ``"succeeded"``, ``"failed"`` or ``"unknown"``.
        """
        if outcome is not None and outcome not in _OUTCOMES:
            raise UsageError(f"outcome must be 'succeeded', 'failed' or 'unknown', got {outcome!r}")
        return [
            task
            for task in self.tasks
            if (type is None or task.type == type)
            and (context is None or task.context == context)
            and (outcome is None or task.outcome.label == outcome)
        ]


def parse_timepoint(name: str) -> float:
    """Return the seconds a timepoint individual names.

    Parameters
    ----------
    name : str
        The local name, ``timepoint_<digits>[.<digits>]``.

    Returns
    -------
    float
        Seconds: ``"timepoint_1396512489"`` → ``1396512489.0``,
        ``"timepoint_11.604"`` → ``11.604``.

    Raises
    ------
    ValueError
        If ``name`` does not have that form.
    """
    match = _TIMEPOINT.fullmatch(name)
    if match is None:
        raise ValueError(f"expected a timepoint like 'timepoint_1396512489', got {name!r}")
    return float(match.group(1))


def read_tasks(path: str | Path, *, on_error: str = "raise", strict: bool = False) -> TaskLog:
    """Read the tasks of a KnowRob / CRAM OWL task log.

    The rules (which individuals are tasks, the time format, the outcome) are in
    the module docstring.

    Parameters
    ----------
    path : str or Path
        A ``cram_log.owl`` file (RDF/XML).
    on_error : {"raise", "skip"}
        What to do with a task whose record is invalid: raise
        :class:`~robomem.errors.RecordError`, or drop it and count it in
        :attr:`TaskLog.skipped`. Malformed XML always raises.
    strict : bool
        Also treat what the log leaves out (a failure without a class, a task without a
        type or an end: module docstring) as an invalid record, instead of reading it
        as unknown and counting it in :attr:`TaskLog.incomplete`.

    Returns
    -------
    TaskLog
        The tasks in document order.

    Raises
    ------
    SourceNotFoundError
        If ``path`` does not exist.
    FormatError
        If the file is not well-formed XML or not an ``rdf:RDF`` document.
    RecordError
        With ``on_error="raise"``, for the first invalid task.
    UsageError
        If ``on_error`` is neither ``"raise"`` nor ``"skip"``.
    """
    check_on_error(on_error)
    file = Path(path)
    source = str(path)
    if not file.exists():
        raise SourceNotFoundError("no such file", source=source)
    if file.is_dir():
        raise FormatError("expected an OWL file, got a directory", source=source)
    raws, kinds = _stream(file, source)
    return _resolve(raws, kinds, source, on_error, strict)


@dataclass(slots=True)
class _Raw:
    """The properties of one candidate task, as read (values are local names or text)."""

    id: str
    line: int
    props: dict[str, list[str]]

    @property
    def location(self) -> str:
        return f"line {self.line} ({self.id})"

    def values(self, name: str) -> list[str]:
        """The non-empty values of a property, in document order."""
        return [v for v in self.props.get(name, ()) if v]


class _ProblemError(Exception):
    """A record-level problem, before it is raised as RecordError or counted as a skip;
    ``location`` names the individual it is about, when that is not the record's own."""

    def __init__(self, reason: str, message: str, location: str = "") -> None:
        super().__init__(message)
        self.reason = reason
        self.message = message
        self.location = location


def _local(uri: str) -> str:
    cut = uri.rfind("#")
    if cut < 0:
        cut = uri.rfind("/")
    return uri[cut + 1 :]


def _iterparse(file: Path) -> Iterator[tuple[str, etree._Element]]:
    # lxml-stubs do not describe iterparse; this wrapper gives the loop its types.
    # resolve_entities="internal": expand the internal DTD subset only (&log; …).
    events: Any = etree.iterparse(
        str(file),
        events=("end",),
        tag=_INDIVIDUAL_TAGS,
        resolve_entities="internal",
        no_network=True,
        load_dtd=False,
        huge_tree=False,
        remove_comments=True,
        remove_pis=True,
    )
    for event, element in events:
        yield cast(str, event), cast(etree._Element, element)
    root = cast("etree._Element | None", getattr(events, "root", None))
    if root is not None and _local_tag(root) != "RDF":
        raise _NotRdfError(_local_tag(root), _line(root))


class _NotRdfError(Exception):
    def __init__(self, tag: str, line: int | None) -> None:
        super().__init__(tag)
        self.tag = tag
        self.line = line


def _line(element: etree._Element) -> int | None:
    # lxml-stubs leave sourceline untyped.
    return cast("int | None", element.sourceline)


def _local_tag(element: etree._Element) -> str:
    tag = element.tag
    return tag[tag.rfind("}") + 1 :] if isinstance(tag, str) else ""


def _stream(file: Path, source: str) -> tuple[dict[str, _Raw], dict[str, tuple[str, int]]]:
    """Stream the individuals: candidate tasks in full, others by class only.

    Returns
    -------
    raws : dict of str to _Raw
        Candidate tasks (individuals with a taskContext or an endTime), in document
        order, keyed by id.
    kinds : dict of str to (str, int)
        Id → (class, line) of the other individuals, except bulk classes.
    """
    raws: dict[str, _Raw] = {}
    kinds: dict[str, tuple[str, int]] = {}
    for ident, element in iter_individuals(file, source):
        _collect(element, ident, raws, kinds)
    return raws, kinds


def iter_individuals(file: Path, source: str) -> Iterator[tuple[str, etree._Element]]:
    """Stream the individuals of an OWL file: (local id, element), in document order.

    Only direct children of ``rdf:RDF`` with an ``rdf:about`` or ``rdf:ID`` are
    individuals. Each element is valid until the next one is yielded: it is then
    cleared, and its finished siblings deleted, so that memory stays flat.

    Raises
    ------
    FormatError
        Malformed XML, or a document that is not ``rdf:RDF`` (with the line).
    """
    try:
        for _event, element in _iterparse(file):
            parent = element.getparent()
            if parent is None or parent.getparent() is not None:
                continue  # only direct children of rdf:RDF are individuals
            about = element.get(_RDF_ABOUT) or element.get(_RDF_ID)
            if about:
                yield _local(about), element
            # Free what has been read: this element's content and its finished siblings.
            element.clear()
            while element.getprevious() is not None:
                del parent[0]
    except etree.XMLSyntaxError as err:
        line = err.lineno if err.lineno else None
        message = err.msg if getattr(err, "msg", None) else str(err)
        raise FormatError(
            f"malformed XML: {message}",
            source=source,
            location=f"line {line}" if line else None,
        ) from None
    except _NotRdfError as err:
        raise FormatError(
            f"expected an rdf:RDF document, found root element <{err.tag}>",
            source=source,
            location=f"line {err.line}" if err.line else None,
        ) from None


def read_properties(element: etree._Element, wanted: frozenset[str]) -> dict[str, list[str]]:
    """The ``wanted`` properties of an individual's element, by local name, in order.

    A value is the local name of its ``rdf:resource`` when it has one, else its stripped
    text.
    """
    props: dict[str, list[str]] = {}
    for child in element:
        tag = child.tag
        if not isinstance(tag, str):
            continue
        name = tag[tag.rfind("}") + 1 :]
        if name not in wanted:
            continue
        resource = child.get(_RDF_RESOURCE)
        value = _local(resource) if resource is not None else (child.text or "").strip()
        props.setdefault(name, []).append(value)
    return props


def _collect(
    element: etree._Element,
    ident: str,
    raws: dict[str, _Raw],
    kinds: dict[str, tuple[str, int]],
) -> None:
    props = read_properties(element, _PROPERTIES)
    line = _line(element) or 0
    known = raws.get(ident)
    if known is not None:  # RDF merges repeated descriptions of one individual
        for name, values in props.items():
            known.props.setdefault(name, []).extend(values)
    elif "taskContext" in props or "endTime" in props:
        if ident in kinds:
            props.setdefault("type", []).insert(0, kinds.pop(ident)[0])
        raws[ident] = _Raw(ident, line, props)
    else:
        types = [t for t in props.get("type", ()) if t]
        if types and types[0] not in _BULK_TYPES and ident not in kinds:
            kinds[ident] = (types[0], line)


@dataclass(slots=True)
class _Fields:
    """A validated candidate task, before the tree and outcome are known."""

    raw: _Raw
    type: str
    context: str | None
    goal_context: str | None
    start: float
    end: float
    previous: str | None
    next: str | None
    success: bool | None
    children: list[str]
    objects: tuple[str, ...]
    requests: tuple[str, ...]
    results: tuple[str, ...]
    raised: list[str]
    caught: list[str]
    cut_off: bool  # no endTime, or 'timepoint_': ``end`` is the log's last time
    never_ended: bool  # endTime 'timepoint_': its taskSuccess is the logger's default
    gaps: list[str]  # what it leaves out, as counted in TaskLog.incomplete


def _values(raw: _Raw, name: str) -> list[str]:
    return raw.values(name)


def _single(raw: _Raw, name: str) -> str | None:
    values = _values(raw, name)
    if len(values) > 1:
        raise _ProblemError(
            f"repeated {name}", f"expected one {name}, found {len(values)}", raw.location
        )
    return values[0] if values else None


def _unique(values: list[str]) -> list[str]:
    return list(dict.fromkeys(values))


def _timepoint(raw: _Raw, name: str) -> float | None:
    """The time of a ``timepoint_…`` property, or None when it is absent."""
    value = _single(raw, name)
    if value is None:
        return None
    try:
        return parse_timepoint(value)
    except ValueError:
        if value == _EMPTY_TIMEPOINT:
            raise _ProblemError(
                "bad timepoint",
                f"{name} {value!r} has no time (the logger's mark of a task that never "
                "ended; read by default, not with strict)",
                raw.location,
            ) from None
        raise _ProblemError(
            "bad timepoint",
            f"{name} {value!r}: expected 'timepoint_<seconds>' such as "
            "'timepoint_1396512489' or 'timepoint_11.604'",
            raw.location,
        ) from None


def _time(raw: _Raw, name: str) -> float:
    time = _timepoint(raw, name)
    if time is None:
        raise _ProblemError(f"missing {name}", f"expected a {name} on this task, found none")
    return time


def _check(raw: _Raw, failure_classes: dict[str, str | None], last: float | None) -> _Fields:
    """``raw`` validated; with ``last`` (not strict: the log's last time) what it leaves
    out is read as unknown, else it is a problem."""
    gaps: list[str] = []
    types = _values(raw, "type")
    if not types:
        if last is None:
            raise _ProblemError("missing rdf:type", "expected an rdf:type on this task, found none")
        types, gaps = [UNKNOWN], [*gaps, _UNTYPED_TASK]
    start = _time(raw, "startTime")
    if last is not None and _single(raw, "endTime") == _EMPTY_TIMEPOINT:
        end, gaps = max(start, last), [*gaps, _NEVER_ENDED_TASK]
    else:
        logged = _timepoint(raw, "endTime")  # strictly, 'timepoint_' is a bad timepoint
        if logged is not None:
            end = logged
        elif last is None:
            raise _ProblemError("missing endTime", "expected an endTime on this task, found none")
        else:
            end, gaps = max(start, last), [*gaps, _CUT_OFF_TASK]
    if end < start:
        raise _ProblemError(
            "end before start", f"task ends before it starts: endTime {end!r} < startTime {start!r}"
        )
    success_text = _single(raw, "taskSuccess")
    success: bool | None = None
    if success_text is not None:
        lowered = success_text.lower()
        if lowered in ("true", "1"):
            success = True
        elif lowered in ("false", "0"):
            success = False
        else:
            raise _ProblemError(
                "bad taskSuccess", f"taskSuccess {success_text!r}: expected 'true' or 'false'"
            )
    raised = _unique(_values(raw, "eventFailure"))
    caught = _unique(_values(raw, "caughtFailure"))
    for failure in (*raised, *caught):
        if failure_classes.get(failure) is None:
            raise _ProblemError(
                "undefined failure",
                f"failure {failure!r} is not defined with an rdf:type in this file",
            )
    return _Fields(
        raw=raw,
        type=types[0],
        context=_single(raw, "taskContext"),
        goal_context=_single(raw, "goalContext"),
        start=start,
        end=end,
        previous=_single(raw, "previousAction"),
        next=_single(raw, "nextAction"),
        success=success,
        children=_unique(_values(raw, "subAction")),
        objects=tuple(_unique(_values(raw, "objectActedOn"))),
        requests=tuple(_unique(_values(raw, "perceptionRequest"))),
        results=tuple(_unique(_values(raw, "perceptionResult"))),
        raised=raised,
        caught=caught,
        cut_off=_CUT_OFF_TASK in gaps or _NEVER_ENDED_TASK in gaps,
        never_ended=_NEVER_ENDED_TASK in gaps,
        gaps=gaps,
    )


def _last_time(raws: dict[str, _Raw]) -> float:
    """The latest startTime or endTime of any candidate task that parses (0.0 if none)."""
    last = 0.0
    for raw in raws.values():
        for name in ("startTime", "endTime"):
            for value in raw.values(name):
                with contextlib.suppress(ValueError):  # the task's own check reports it
                    last = max(last, parse_timepoint(value))
    return last


def _resolve(
    raws: dict[str, _Raw],
    kinds: dict[str, tuple[str, int]],
    source: str,
    on_error: str,
    strict: bool,
) -> TaskLog:
    skips = SkipCounter()
    incomplete = SkipCounter()

    def problem(raw: _Raw, issue: _ProblemError) -> None:
        if on_error == "raise":
            raise RecordError(issue.message, source=source, location=raw.location) from None
        skips.add(issue.reason, raw.location)

    failure_ids: dict[str, _Raw] = {}  # each failure → the first task naming it
    for raw in raws.values():
        for fid in (*_values(raw, "eventFailure"), *_values(raw, "caughtFailure")):
            failure_ids.setdefault(fid, raw)

    failure_classes: dict[str, str | None] = {}
    failure_rank: dict[str, int] = {}
    for fid in failure_ids:
        if fid in raws:
            types = _values(raws[fid], "type")
            failure_classes[fid] = types[0] if types else None
            failure_rank[fid] = raws[fid].line
        elif fid in kinds:
            failure_classes[fid], failure_rank[fid] = kinds[fid]
        else:
            failure_classes[fid] = None
        if failure_classes[fid] is None and not strict:  # module docstring: read as unknown
            failure_classes[fid] = UNKNOWN
            failure_rank.setdefault(fid, failure_ids[fid].line)
            incomplete.add(_UNDEFINED_FAILURE, f"{failure_ids[fid].location}: {fid}")

    last = None if strict else _last_time(raws)
    fields: dict[str, _Fields] = {}
    for raw in raws.values():
        if raw.id in failure_ids:
            continue
        try:
            fields[raw.id] = _check(raw, failure_classes, last)
        except _ProblemError as issue:
            problem(raw, issue)

    order = _post_order(fields, problem)

    parents: dict[str, str] = {}
    for ident, task in fields.items():  # document order: the first lister wins
        for child in task.children:
            parents.setdefault(child, ident)

    escaped: dict[str, set[str]] = {}
    seen: dict[str, set[str]] = {}
    for ident in order:
        task = fields[ident]
        up = set(task.raised)
        met = set(task.raised) | set(task.caught)
        for child in task.children:
            up |= escaped[child]
            met |= seen[child]
        up.difference_update(task.caught)
        escaped[ident] = up
        seen[ident] = met

    tasks = []
    for ident, task in fields.items():
        ranked = sorted(seen[ident], key=lambda fid: (failure_rank.get(fid, 0), fid))
        classes = [failure_classes[fid] or "" for fid in ranked]
        for gap in task.gaps:
            incomplete.add(gap, task.raw.location)
        succeeded: bool | None = not escaped[ident]
        if task.success is not None and not task.never_ended:
            succeeded = task.success
        elif task.cut_off:
            succeeded = None  # it never ended: how is not known
        why = (
            [failure_classes[f] or "" for f in ranked if f in escaped[ident]]
            if succeeded is False
            else []
        )
        tasks.append(
            Task(
                id=ident,
                type=task.type,
                context=task.context,
                start=task.start,
                end=task.end,
                outcome=Outcome(
                    succeeded=succeeded,
                    failures=tuple(dict.fromkeys(classes)),
                    escaped=tuple(dict.fromkeys(why)),
                ),
                source=source,
                goal_context=task.goal_context,
                parent=parents.get(ident),
                subtasks=tuple(task.children),
                previous=task.previous,
                next=task.next,
                objects=task.objects,
                perception_requests=task.requests,
                perception_results=task.results,
            )
        )
    return TaskLog(
        source=source,
        tasks=tuple(tasks),
        skipped=skips.as_dict(),
        incomplete=incomplete.as_dict(),
    )


def _post_order(
    fields: dict[str, _Fields], problem: Callable[[_Raw, _ProblemError], None]
) -> list[str]:
    """Children before parents; drops subAction entries that are not tasks.

    A task that lists one of its ancestors as a subAction is reported through
    ``problem`` (which raises, or counts the skip); it is then removed and the walk
    starts again, so the result is always acyclic.
    """
    for task in fields.values():
        task.children = [child for child in task.children if child in fields]
    while True:
        cyclic = _find_cycle(fields)
        if cyclic is None:
            break
        ident, ancestor = cyclic
        problem(
            fields[ident].raw,
            _ProblemError(
                "subAction cycle",
                f"subAction {ancestor!r} is also an ancestor of this task (a cycle)",
            ),
        )
        del fields[ident]
        for task in fields.values():
            task.children = [child for child in task.children if child != ident]
    order: list[str] = []
    done: set[str] = set()
    for top in fields:
        if top in done:
            continue
        stack: list[tuple[str, int]] = [(top, 0)]
        while stack:
            ident, index = stack.pop()
            children = fields[ident].children
            if index < len(children):
                stack.append((ident, index + 1))
                child = children[index]
                if child not in done:
                    stack.append((child, 0))
            elif ident not in done:
                done.add(ident)
                order.append(ident)
    return order


def _find_cycle(fields: dict[str, _Fields]) -> tuple[str, str] | None:
    """Return (task, its subAction that is also its ancestor), or None."""
    state: dict[str, int] = {}  # 1 on the current path, 2 finished
    for top in fields:
        if top in state:
            continue
        state[top] = 1
        stack: list[tuple[str, int]] = [(top, 0)]
        while stack:
            ident, index = stack[-1]
            children = fields[ident].children
            if index == len(children):
                state[ident] = 2
                stack.pop()
                continue
            stack[-1] = (ident, index + 1)
            child = children[index]
            mark = state.get(child)
            if mark == 1:
                return ident, child
            if mark is None:
                state[child] = 1
                stack.append((child, 0))
    return None
