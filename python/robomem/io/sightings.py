"""Read object sightings (perception results with poses) and manipulations from a task log.

A CRAM ``cram_log.owl`` records what the robot perceived as designators: a perception
task names its result with ``knowrob:perceptionResult``; the result designator may
carry the perceived object's class (``knowrob:designatorObjectType``), the time it
was seen (``knowrob:equationTime``, a timepoint) and its pose (``knowrob:eventOccursAt``,
a ``RotationMatrix3D`` individual). Object individuals link their designators with
``knowrob:designator``; designators that describe one object over time are chained
with ``knowrob:successorDesignator``. Tasks that act on objects name them with
``knowrob:objectActedOn``. The individuals are read as :mod:`robomem.io.knowrob` reads
them (the same streaming, safety, id and namespace rules; see its module docstring).

What a sighting is
    One perception result (a designator named by some individual's
    ``perceptionResult``) that has an ``eventOccursAt`` pose. Results without a pose
    are counted in :attr:`SightingLog.without_pose` (the real KnowRob logs have only
    such stubs) and results that are named but not described in the file count as
    without a pose too. Designators that no perception names as its result are not
    sightings, whatever they carry.

Time
    The result's ``equationTime`` (a ``timepoint_<seconds>`` individual, parsed by
    :func:`robomem.io.knowrob.parse_timepoint`); where the result has none, the
    ``endTime`` of the perception task that names it (the result exists once the
    perception is over). Neither is a record error.

Pose
    The ``RotationMatrix3D`` individual's ``m00`` … ``m33`` are the row-major 4x4
    homogeneous matrix ``T(frame ← object)`` (``mIJ`` is row I, column J) and
    ``knowrob:relativeTo`` names ``frame`` (a leading ``/`` is dropped). The matrix
    must be a rigid transform within ``tolerance``: all 16 entries finite, the bottom
    row ``(0, 0, 0, 1)``, ``RᵀR = I`` entry by entry, ``det R > 0``. The position is
    the last column; the orientation is the unit quaternion ``(x, y, z, w)`` of R
    with ``w ≥ 0``.

Identity
    :attr:`Sighting.object` is the object individual linked (``knowrob:designator``)
    to the result designator; if none links it directly, the individual linked to the
    nearest designator along its ``successorDesignator`` chain, later designators
    first, then earlier ones; if none, the designator id itself. :attr:`Sighting.kind`
    is the result's ``designatorObjectType``, else the object individual's
    ``rdf:type`` local name, else ``""``.

Manipulations
    Every individual with an ``objectActedOn`` is a manipulation: its ``startTime``
    is required and its ``endTime`` defaults to the start (a point event). Each
    object acted on is resolved to an identity as above: an object individual is
    itself, a designator is its object (the one linked to it or along its chain), and
    anything else stays as written. Failures (individuals a task names as
    ``eventFailure`` / ``caughtFailure``) never act on objects in CRAM logs; nothing
    here needs to tell them apart.

Errors
    A missing file raises :class:`~robomem.errors.SourceNotFoundError`; malformed XML
    or a document that is not ``rdf:RDF`` raises :class:`~robomem.errors.FormatError`
    with the line. Record problems raise :class:`~robomem.errors.RecordError` naming
    the line and the individual: a result whose pose individual is not in the file,
    lacks a matrix entry or a frame, has a non-numeric entry or is not rigid; a bad or
    missing time; a repeated single-valued property (``eventOccursAt``,
    ``equationTime``, ``relativeTo``, a matrix entry, a manipulation's times). With
    ``on_error="skip"`` the sighting or manipulation is dropped and counted in
    :attr:`SightingLog.skipped` by reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from lxml import etree
from scipy.spatial.transform import Rotation

from robomem._skips import SkipCounter, check_on_error
from robomem.errors import FormatError, RecordError, SourceNotFoundError, UsageError
from robomem.io.knowrob import (
    _line,
    _ProblemError,
    _Raw,
    _single,
    _timepoint,
    iter_individuals,
    read_properties,
)

__all__ = ["Manipulation", "Sighting", "SightingLog", "read_sightings"]

Vector3 = tuple[float, float, float]
Quaternion = tuple[float, float, float, float]

_MATRIX_KEYS = tuple(f"m{i}{j}" for i in range(4) for j in range(4))
_RESOURCE_PROPS = frozenset(
    (
        "type",
        "designator",
        "successorDesignator",
        "equationTime",
        "eventOccursAt",
        "perceptionResult",
        "objectActedOn",
        "startTime",
        "endTime",
    )
)
_TEXT_PROPS = frozenset(("designatorObjectType", "relativeTo", "taskContext", *_MATRIX_KEYS))
_PROPERTIES = _RESOURCE_PROPS | _TEXT_PROPS
# Properties that make an individual worth keeping (rdf:type alone does not).
_KEEP = _PROPERTIES - {"type"}


@dataclass(frozen=True, slots=True)
class Sighting:
    """One perceived object with its pose: a perception result of a task log.

    Attributes
    ----------
    object : str
        The object's identity: the linked object individual's local name, else the
        designator id (see the module docstring).
    kind : str
        ``designatorObjectType``, else the object individual's class, else ``""``.
    time : float
        When it was seen, seconds (unix seconds in real logs).
    position : tuple of 3 float
        Metres, in ``frame``.
    orientation : tuple of 4 float
        Unit quaternion ``(x, y, z, w)``, ``w ≥ 0``, in ``frame``.
    frame : str
        The pose's ``relativeTo`` frame, e.g. ``map``.
    designator : str
        The result designator's id.
    task : str
        The perception task that names the result (the first in document order).
    source : str
        The task log it was read from.
    """

    object: str
    kind: str
    time: float
    position: Vector3
    orientation: Quaternion
    frame: str
    designator: str
    task: str
    source: str


@dataclass(frozen=True, slots=True)
class Manipulation:
    """A task that acted on objects (``objectActedOn``).

    Attributes
    ----------
    task : str
        The task's id.
    context : str or None
        Its ``taskContext`` (``GRASP``, ``PUTDOWN`` …).
    objects : tuple of str
        The identities acted on (see the module docstring), in log order, no repeats.
    start, end : float
        Seconds; ``end`` is ``start`` for a point event.
    source : str
        The task log.
    """

    task: str
    context: str | None
    objects: tuple[str, ...]
    start: float
    end: float
    source: str


@dataclass(frozen=True)
class SightingLog:
    """The sightings and manipulations of one task log.

    Attributes
    ----------
    source : str
        The file.
    sightings : tuple of Sighting
        In time order (ties in document order of the result designators).
    manipulations : tuple of Manipulation
        In document order.
    results : int
        Perception results named in the log (distinct designators), with a pose or not.
    without_pose : int
        Those of them that have no pose (``results - without_pose`` is the number of
        sightings plus those skipped).
    skipped : dict of str to (int, str)
        Reason → (count, first location) of records dropped with ``on_error="skip"``.
    """

    source: str
    sightings: tuple[Sighting, ...]
    manipulations: tuple[Manipulation, ...]
    results: int
    without_pose: int
    skipped: dict[str, tuple[int, str]] = field(default_factory=dict)

    def describe(self) -> str:
        """What the log holds, in words: ``"13 perception results, none with a pose"``.

        Returns
        -------
        str
        """
        if self.results == 0:
            return "no perception results"
        noun = "result" if self.results == 1 else "results"
        with_pose = self.results - self.without_pose
        if with_pose == 0:
            tail = "none with a pose" if self.results > 1 else "without a pose"
        elif self.without_pose == 0:
            tail = "all with a pose" if self.results > 1 else "with a pose"
        else:
            tail = f"{with_pose} with a pose"
        text = f"{self.results} perception {noun}, {tail}"
        dropped = sum(count for count, _ in self.skipped.values())
        if dropped:
            text += f" ({dropped} skipped as invalid)"
        return text


# An individual as read: id, line, its properties (values are local names or text).
_Individual = _Raw


def read_sightings(
    path: str | Path, *, on_error: str = "raise", tolerance: float = 1e-5
) -> SightingLog:
    """Read the object sightings and the manipulations of a KnowRob / CRAM task log.

    The rules (what a sighting is, its time, pose and identity, what a manipulation
    is) are in the module docstring.

    Parameters
    ----------
    path : str or Path
        A ``cram_log.owl`` file (RDF/XML).
    on_error : {"raise", "skip"}
        Raise :class:`~robomem.errors.RecordError` at the first invalid sighting or
        manipulation, or drop it and count it in :attr:`SightingLog.skipped`.
        Malformed XML always raises.
    tolerance : float
        The largest deviation of a pose matrix from a rigid transform (per entry of
        ``RᵀR - I`` and of the bottom row).

    Returns
    -------
    SightingLog

    Raises
    ------
    SourceNotFoundError
        If ``path`` does not exist.
    FormatError
        If the file is not well-formed XML or not an ``rdf:RDF`` document.
    RecordError
        With ``on_error="raise"``, for the first invalid record, naming its line and
        individual.
    UsageError
        If ``on_error`` is neither ``"raise"`` nor ``"skip"``, or ``tolerance`` is
        not a positive number.
    """
    check_on_error(on_error)
    if not (isinstance(tolerance, (int, float)) and math.isfinite(tolerance) and tolerance > 0):
        raise UsageError(f"tolerance must be a positive number, got {tolerance!r}")
    file = Path(path)
    source = str(path)
    if not file.exists():
        raise SourceNotFoundError("no such file", source=source)
    if file.is_dir():
        raise FormatError("expected an OWL file, got a directory", source=source)
    individuals = _stream(file, source)
    return _build(individuals, source, on_error, float(tolerance))


def _stream(file: Path, source: str) -> dict[str, _Individual]:
    """The individuals that carry any property read here, in document order."""
    kept: dict[str, _Individual] = {}
    for ident, element in iter_individuals(file, source):
        _collect(element, ident, kept)
    return kept


def _collect(element: etree._Element, ident: str, kept: dict[str, _Individual]) -> None:
    props = read_properties(element, _PROPERTIES)
    known = kept.get(ident)
    if known is not None:  # RDF merges repeated descriptions of one individual
        for name, values in props.items():
            known.props.setdefault(name, []).extend(values)
    elif _KEEP.intersection(props):
        kept[ident] = _Individual(ident, _line(element) or 0, props)


def _pose(ind: _Individual, tolerance: float) -> tuple[Vector3, Quaternion, str]:
    """Position, quaternion (x, y, z, w) and frame of a RotationMatrix3D individual."""
    entries: list[float] = []
    for key in _MATRIX_KEYS:
        text = _single(ind, key)
        if text is None:
            raise _ProblemError(
                "incomplete pose matrix",
                f"expected the 16 entries m00 … m33 of a pose matrix, {key} is missing",
                ind.location,
            )
        try:
            value = float(text)
        except ValueError:
            raise _ProblemError(
                "bad pose matrix", f"{key} {text!r}: expected a number", ind.location
            ) from None
        if not math.isfinite(value):
            raise _ProblemError(
                "bad pose matrix", f"{key} is {text!r}: expected a finite number", ind.location
            )
        entries.append(value)
    frame = _single(ind, "relativeTo")
    if frame is None or not frame.lstrip("/"):
        raise _ProblemError(
            "pose without a frame",
            "expected a knowrob:relativeTo naming the pose's frame, found none",
            ind.location,
        )
    matrix = np.array(entries, dtype=np.float64).reshape(4, 4)
    bottom = float(np.max(np.abs(matrix[3] - (0.0, 0.0, 0.0, 1.0))))
    rot = matrix[:3, :3]
    orthogonal = float(np.max(np.abs(rot.T @ rot - np.eye(3))))
    if bottom > tolerance or orthogonal > tolerance or float(np.linalg.det(rot)) <= 0:
        what = (
            f"its bottom row is {matrix[3].tolist()}, not [0, 0, 0, 1]"
            if bottom > tolerance
            else f"its rotation part is off orthonormal by {orthogonal:.3g}"
            if orthogonal > tolerance
            else "its rotation part is a reflection (det < 0)"
        )
        raise _ProblemError(
            "pose not rigid",
            f"the pose matrix is not a rigid transform within {tolerance:g}: {what}",
            ind.location,
        )
    quat = Rotation.from_matrix(rot).as_quat()
    if quat[3] < 0:
        quat = -quat
    quat = quat / np.linalg.norm(quat)
    x, y, z = (float(v) for v in matrix[:3, 3])
    qx, qy, qz, qw = (float(v) for v in quat)
    return (x, y, z), (qx, qy, qz, qw), frame.lstrip("/")


class _Identities:
    """Designator → object individual, along successorDesignator chains."""

    def __init__(self, individuals: dict[str, _Individual]) -> None:
        self.owner: dict[str, str] = {}  # designator → the first object that links it
        self.objects: dict[str, _Individual] = {}
        self.successors: dict[str, list[str]] = {}
        self.predecessors: dict[str, list[str]] = {}
        for ind in individuals.values():
            links = ind.values("designator")
            if links:
                self.objects[ind.id] = ind
                for designator in links:
                    self.owner.setdefault(designator, ind.id)
            for nxt in ind.values("successorDesignator"):
                self.successors.setdefault(ind.id, []).append(nxt)
                self.predecessors.setdefault(nxt, []).append(ind.id)

    def _walk(self, start: str, links: dict[str, list[str]]) -> str | None:
        # Breadth first: the nearest linked designator along the chain wins.
        seen = {start}
        frontier = [start]
        while frontier:
            following: list[str] = []
            for designator in frontier:
                for nxt in links.get(designator, ()):
                    if nxt in seen:
                        continue
                    owner = self.owner.get(nxt)
                    if owner is not None:
                        return owner
                    seen.add(nxt)
                    following.append(nxt)
            frontier = following
        return None

    def object_of(self, designator: str) -> str | None:
        """The object individual of a designator, or None."""
        owner = self.owner.get(designator)
        if owner is None:
            owner = self._walk(designator, self.successors)
        if owner is None:
            owner = self._walk(designator, self.predecessors)
        return owner

    def identity(self, name: str) -> str:
        """An ``objectActedOn`` value as an identity."""
        if name in self.objects:
            return name
        return self.object_of(name) or name

    def kind_of(self, obj: str) -> str:
        ind = self.objects.get(obj)
        types = ind.values("type") if ind is not None else []
        return types[0] if types else ""


def _build(
    individuals: dict[str, _Individual], source: str, on_error: str, tolerance: float
) -> SightingLog:
    skips = SkipCounter()

    def problem(issue: _ProblemError) -> None:
        if on_error == "raise":
            raise RecordError(issue.message, source=source, location=issue.location) from None
        skips.add(issue.reason, issue.location)

    identities = _Identities(individuals)

    # Perception results, in document order of the tasks naming them; first lister wins.
    result_task: dict[str, _Individual] = {}
    for ind in individuals.values():
        for designator in ind.values("perceptionResult"):
            result_task.setdefault(designator, ind)

    sightings: list[tuple[float, int, Sighting]] = []
    without_pose = 0
    for designator, task in result_task.items():
        result = individuals.get(designator)
        if result is None or not result.values("eventOccursAt"):
            without_pose += 1
            continue
        try:
            pose_id = _single(result, "eventOccursAt") or ""
            pose_ind = individuals.get(pose_id)
            if pose_ind is None:
                raise _ProblemError(
                    "pose not in the file",
                    f"eventOccursAt {pose_id!r}: no such pose individual in this file",
                    result.location,
                )
            position, orientation, frame = _pose(pose_ind, tolerance)
            time = _timepoint(result, "equationTime")
            if time is None:
                time = _timepoint(task, "endTime")
            if time is None:
                raise _ProblemError(
                    "missing time",
                    "expected an equationTime on this perception result (or an endTime on "
                    f"its perception task {task.id!r}), found neither",
                    result.location,
                )
            kind = _single_text(result, "designatorObjectType")
        except _ProblemError as issue:
            problem(issue)
            continue
        obj = identities.object_of(designator)
        if not kind:
            kind = identities.kind_of(obj) if obj is not None else ""
        sightings.append(
            (
                time,
                result.line,
                Sighting(
                    object=obj if obj is not None else designator,
                    kind=kind,
                    time=time,
                    position=position,
                    orientation=orientation,
                    frame=frame,
                    designator=designator,
                    task=task.id,
                    source=source,
                ),
            )
        )
    sightings.sort(key=lambda item: (item[0], item[1]))

    manipulations: list[Manipulation] = []
    for ind in individuals.values():
        acted = ind.values("objectActedOn")
        if not acted:
            continue
        try:
            start = _timepoint(ind, "startTime")
            if start is None:
                raise _ProblemError(
                    "missing startTime",
                    "expected a startTime on this task (it has an objectActedOn), found none",
                    ind.location,
                )
            end = _timepoint(ind, "endTime")
            end = start if end is None else end
            if end < start:
                raise _ProblemError(
                    "end before start",
                    f"task ends before it starts: endTime {end!r} < startTime {start!r}",
                    ind.location,
                )
            context = _single(ind, "taskContext")
        except _ProblemError as issue:
            problem(issue)
            continue
        objects = tuple(dict.fromkeys(identities.identity(name) for name in acted))
        manipulations.append(Manipulation(ind.id, context, objects, start, end, source))

    return SightingLog(
        source=source,
        sightings=tuple(s for _, _, s in sightings),
        manipulations=tuple(manipulations),
        results=len(result_task),
        without_pose=without_pose,
        skipped=skips.as_dict(),
    )


def _single_text(ind: _Individual, name: str) -> str | None:
    """A single-valued text property where a repeat is harmless if it agrees."""
    values = list(dict.fromkeys(ind.values(name)))
    if len(values) > 1:
        raise _ProblemError(
            f"repeated {name}", f"expected one {name}, found {values!r}", ind.location
        )
    return values[0] if values else None
