"""The task log the OWL writer takes: tasks, their failures and perceptions; CRAM's names."""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Iterator
from dataclasses import dataclass

from robomem.io.writers.values import Quaternion, Vector3, _floats


@dataclass(frozen=True, slots=True)
class LoggedFailure:
    """A failure a task raised, as CRAM logs it.

    Attributes
    ----------
    id : str
        The individual's local name, e.g. ``ArmMovement_x1_failure_0``.
    cls : str
        The failure class, e.g. ``ManipulationPoseUnreachable``.
    time : float
        When it was raised, seconds.
    """

    id: str
    cls: str
    time: float


@dataclass(frozen=True, slots=True)
class Perception:
    """What a perception task saw: a designator with the object's type and pose.

    Attributes
    ----------
    designator_id : str
        The result designator (``perceptionResult``).
    object_name : str
        The object individual, linked to the designator with ``knowrob:designator``.
        Perceptions of one physical object share it (one individual, a designator each).
    object_type : str
        Its class, e.g. ``Cup``.
    position : tuple of 3 float
        Metres, in ``frame``.
    orientation : tuple of 4 float
        Unit quaternion ``(x, y, z, w)``, in ``frame``.
    time : float
        When the object was seen (the designator's ``equationTime``), seconds.
    frame : str, default "map"
        The frame of the pose (``knowrob:relativeTo``).
    """

    designator_id: str
    object_name: str
    object_type: str
    position: Vector3
    orientation: Quaternion
    time: float
    frame: str = "map"

    def __post_init__(self) -> None:
        where = f"perception {self.designator_id!r}"
        object.__setattr__(self, "position", _floats(self.position, 3, "position", where))
        object.__setattr__(self, "orientation", _floats(self.orientation, 4, "orientation", where))

    @property
    def request_id(self) -> str:
        """The id of the request designator (``perceptionRequest``)."""
        return f"{self.designator_id}_request"

    @property
    def pose_id(self) -> str:
        """The id of the pose individual (``RotationMatrix3D_<designator_id>``)."""
        return f"RotationMatrix3D_{self.designator_id}"

    def matrix(self) -> tuple[tuple[float, float, float, float], ...]:
        """The pose as the row-major 4x4 homogeneous matrix ``T(frame ← object)``."""
        x, y, z, w = self.orientation
        px, py, pz = self.position
        return (
            (1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w), px),
            (2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w), py),
            (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y), pz),
            (0.0, 0.0, 0.0, 1.0),
        )


@dataclass(frozen=True, slots=True)
class LoggedTask:
    """One task of a CRAM task log, with its subtasks.

    Attributes
    ----------
    id : str
        The individual's local name, e.g. ``CRAMAction_k3Jd9aQx``.
    type : str
        Its ``rdf:type`` local name (``CRAMAction``, ``ArmMovement`` …).
    context : str
        Its ``taskContext`` (``GRASP`` …).
    start, end : float
        Seconds (unix, or relative in simulation), rounded to the millisecond on output.
    subtasks : tuple of LoggedTask
        In order (``subAction``; siblings are chained with previous/nextAction).
    objects : tuple of str
        ``objectActedOn`` ids (designators or object individuals).
    goal_context : str or None
        Its ``goalContext``.
    failures_raised : tuple of LoggedFailure
        Raised by this task (``eventFailure``).
    failures_caught : tuple of str
        Ids of failures raised by this task or below it that it caught
        (``caughtFailure``), e.g. on a ``WithFailureHandling``.
    perception : Perception or None
        What this (``UIMAPerception``) task perceived.
    """

    id: str
    type: str
    context: str
    start: float
    end: float
    subtasks: tuple[LoggedTask, ...] = ()
    objects: tuple[str, ...] = ()
    goal_context: str | None = None
    failures_raised: tuple[LoggedFailure, ...] = ()
    failures_caught: tuple[str, ...] = ()
    perception: Perception | None = None

    def walk(self) -> Iterator[LoggedTask]:
        """This task and all below it, parents before children, in order."""
        stack: list[LoggedTask] = [self]
        while stack:
            task = stack.pop()
            yield task
            stack.extend(reversed(task.subtasks))


def failure_label(cls: str) -> str:
    """CRAM's label of a failure class: ``CRAM-PLAN-FAILURES:<UPPER-KEBAB>``.

    Examples
    --------
    >>> failure_label("ManipulationPoseUnreachable")
    'CRAM-PLAN-FAILURES:MANIPULATION-POSE-UNREACHABLE'
    >>> failure_label("IKFailed")
    'CRAM-PLAN-FAILURES:IK-FAILED'
    """
    kebab = re.sub(r"(?<=[a-z0-9])(?=[A-Z])|(?<=[A-Z])(?=[A-Z][a-z])", "-", cls)
    return f"CRAM-PLAN-FAILURES:{kebab.upper()}"


def _milliseconds(seconds: float, what: str) -> int:
    if isinstance(seconds, bool) or not isinstance(seconds, numbers.Real):
        raise ValueError(f"{what}: expected seconds as a number, got {seconds!r}")
    if not math.isfinite(seconds) or seconds < 0:
        raise ValueError(f"{what}: expected finite non-negative seconds, got {seconds!r}")
    return round(float(seconds) * 1000)


def _timepoint_ms(ms: int) -> str:
    whole, fraction = divmod(ms, 1000)
    if not fraction:
        return f"timepoint_{whole}"
    return f"timepoint_{whole}.{fraction:03d}".rstrip("0")


def timepoint_name(seconds: float) -> str:
    """The timepoint individual naming ``seconds``, rounded to the millisecond.

    Raises
    ------
    ValueError
        If ``seconds`` is negative or not finite.

    Examples
    --------
    >>> timepoint_name(1396512489.0), timepoint_name(1396512489.12), timepoint_name(11.604)
    ('timepoint_1396512489', 'timepoint_1396512489.12', 'timepoint_11.604')
    """
    return _timepoint_ms(_milliseconds(seconds, "time"))
