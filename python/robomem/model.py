"""The nouns of robomem: tasks from task logs, trajectories from motion logs.

All values are immutable. Times are float64 seconds (unix seconds for real logs,
relative seconds where a simulation log has them); positions are metres; orientations
are unit quaternions in ROS order ``(x, y, z, w)``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
import numpy.typing as npt

from robomem.errors import UsageError

__all__ = ["Outcome", "Task", "Trajectory", "outcome_label"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Outcome:
    """How a task ended.

    Attributes
    ----------
    succeeded : bool or None
        False when a failure was raised inside the task and not recovered, as
        CRAM logs it (``eventFailure``), or when the log says ``taskSuccess false``.
        None when nothing says how it ended (an episode cut from a motion log by a
        time window): the outcome is unknown, :attr:`label` ``"unknown"``.
    failures : tuple of str
        The failure classes seen inside the task, raised or caught
        (``ManipulationPoseUnreachable``, ``ObjectNotFound`` …), in log order,
        without repeats.
    escaped : tuple of str
        The failure classes that escaped the task, i.e. why it failed: raised in it
        or below and caught neither by it nor on the way up to it (the outcome rule
        of :mod:`robomem.io.knowrob`), in the order of ``failures``. A subset of
        ``failures``; always empty when the task succeeded. A failed task with no
        escaped class failed for a reason the log does not name (``taskSuccess
        false``, or an outcome made by hand).

    Raises
    ------
    UsageError
        ``escaped`` names a class that is not in ``failures``, or is not empty
        although the task did not fail.
    """

    succeeded: bool | None
    failures: tuple[str, ...] = ()
    escaped: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        stray = [name for name in self.escaped if name not in self.failures]
        if stray:
            raise UsageError(
                f"escaped failure classes {stray} are not among the failures {list(self.failures)}"
            )
        if self.succeeded is not False and self.escaped:
            what = "succeeded" if self.succeeded else "has an unknown outcome"
            raise UsageError(
                f"a task that {what} has no escaped failures, got {list(self.escaped)}"
            )

    @classmethod
    def unknown(cls) -> Outcome:
        """The outcome of a task nothing says the end of: ``Outcome(succeeded=None)``."""
        return cls(succeeded=None)

    @property
    def known(self) -> bool:
        """Whether the outcome is known (``succeeded`` is True or False)."""
        return self.succeeded is not None

    @property
    def label(self) -> str:
        """``"succeeded"``, ``"failed"`` or ``"unknown"``."""
        if self.succeeded is None:
            return "unknown"
        return "succeeded" if self.succeeded else "failed"

    @property
    def recovered(self) -> tuple[str, ...]:
        """The failure classes caught inside the task: ``failures`` not in ``escaped``.

        A class both caught once and escaping another time counts as escaped only.
        """
        return tuple(name for name in self.failures if name not in self.escaped)


@dataclass(frozen=True, slots=True)
class Task:
    """One task (an action) from a task log.

    Attributes
    ----------
    id : str
        The individual's local name, e.g. ``CRAMAction_487HDNIf``.
    type : str
        Its ``rdf:type`` local name, e.g. ``CRAMAction``.
    context : str or None
        ``taskContext``, e.g. ``GRASP``.
    start, end : float
        Seconds (unix seconds, or relative seconds in simulation logs).
    goal_context : str or None
        ``goalContext`` where the log has one.
    parent : str or None
        The id of the task that lists this one as a ``subAction``.
    subtasks : tuple of str
        Ids of the ``subAction`` children, in log order.
    previous, next : str or None
        ``previousAction`` / ``nextAction``.
    objects : tuple of str
        ``objectActedOn`` designator ids.
    perception_requests, perception_results : tuple of str
        Designator ids of ``perceptionRequest`` / ``perceptionResult``.
    outcome : Outcome
        Succeeded, or failed with the failure classes seen inside the task.
    source : str
        The log file it came from.
    """

    id: str
    type: str
    context: str | None
    start: float
    end: float
    outcome: Outcome
    source: str = ""
    goal_context: str | None = None
    parent: str | None = None
    subtasks: tuple[str, ...] = ()
    previous: str | None = None
    next: str | None = None
    objects: tuple[str, ...] = ()
    perception_requests: tuple[str, ...] = ()
    perception_results: tuple[str, ...] = ()

    @property
    def duration(self) -> float:
        """``end - start`` in seconds."""
        return self.end - self.start


def outcome_label(meta: Mapping[str, Any]) -> str:
    """The outcome an episode's ``meta["outcome"]`` records, as one string.

    ``"succeeded"`` or ``"failed"`` from those strings, a boolean, or a mapping with a
    boolean ``"succeeded"`` entry; ``"unknown"`` when the entry is missing, None,
    ``"unknown"`` or a mapping without that boolean; any other string as it is.

    Examples
    --------
    >>> outcome_label({"outcome": True}), outcome_label({}), outcome_label({"outcome": "failed"})
    ('succeeded', 'unknown', 'failed')
    """
    value = meta.get("outcome")
    if isinstance(value, str):
        return value
    if isinstance(value, Mapping):
        value = value.get("succeeded")
    if isinstance(value, bool):
        return "succeeded" if value else "failed"
    return "unknown"


def _readonly(array: npt.ArrayLike, name: str, width: int | None) -> FloatArray:
    out = np.array(array, dtype=np.float64, copy=True)
    if width is None:
        if out.ndim != 1:
            raise UsageError(f"{name} must have shape (n_points,), got {out.shape}")
    elif out.ndim != 2 or out.shape[1] != width:
        raise UsageError(f"{name} must have shape (n_points, {width}), got {out.shape}")
    if not np.all(np.isfinite(out)):
        raise UsageError(f"{name} contains NaN or infinity")
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)
class Trajectory:
    """The motion of one frame, expressed in a reference frame, over time.

    Parameters
    ----------
    times : array_like of shape (n_points,)
        Seconds, strictly increasing.
    positions : array_like of shape (n_points, 3)
        Metres.
    orientations : array_like of shape (n_points, 4), optional
        Unit quaternions ``(x, y, z, w)``.
    frame : str
        The moving frame, e.g. ``r_wrist_roll_link``.
    reference : str
        The frame the positions are expressed in, e.g. ``base_link``.
    meta : mapping
        What is known of the episode: task id, type, context, start, end, outcome,
        objects, source files. Values are JSON-compatible.
    """

    times: FloatArray
    positions: FloatArray
    orientations: FloatArray | None = None
    frame: str = ""
    reference: str = ""
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        times = _readonly(self.times, "times", None)
        positions = _readonly(self.positions, "positions", 3)
        if positions.shape[0] != times.shape[0]:
            raise UsageError(
                f"positions has {positions.shape[0]} points but times has {times.shape[0]}"
            )
        if times.size > 1 and not np.all(np.diff(times) > 0):
            raise UsageError("times must be strictly increasing")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "positions", positions)
        if self.orientations is not None:
            quats = _readonly(self.orientations, "orientations", 4)
            if quats.shape[0] != times.shape[0]:
                raise UsageError(
                    f"orientations has {quats.shape[0]} points but times has {times.shape[0]}"
                )
            norms = np.linalg.norm(quats, axis=1)
            if norms.size and not np.allclose(norms, 1.0, atol=1e-6):
                worst = float(norms[np.argmax(np.abs(norms - 1.0))])
                raise UsageError(f"orientations must be unit quaternions (a norm is {worst:.6g})")
            object.__setattr__(self, "orientations", quats)
        object.__setattr__(self, "meta", MappingProxyType(dict(self.meta)))

    def __len__(self) -> int:
        return int(self.times.shape[0])

    @property
    def duration(self) -> float:
        """Seconds from the first point to the last (0 for fewer than two points)."""
        return float(self.times[-1] - self.times[0]) if len(self) > 1 else 0.0

    @property
    def length(self) -> float:
        """Path length in metres."""
        if len(self) < 2:
            return 0.0
        return float(np.sum(np.linalg.norm(np.diff(self.positions, axis=0), axis=1)))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Trajectory):
            return NotImplemented
        same_quats = (self.orientations is None and other.orientations is None) or (
            self.orientations is not None
            and other.orientations is not None
            and np.array_equal(self.orientations, other.orientations)
        )
        return (
            self.frame == other.frame
            and self.reference == other.reference
            and np.array_equal(self.times, other.times)
            and np.array_equal(self.positions, other.positions)
            and same_quats
            and _meta_equal(self.meta, other.meta)
        )

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        task = self.meta.get("task_id", "")
        return (
            f"Trajectory({self.frame!r} in {self.reference!r}, {len(self)} points, "
            f"{self.duration:.3f} s{', task ' + str(task) if task else ''})"
        )


def _meta_equal(a: Mapping[str, Any], b: Mapping[str, Any]) -> bool:
    if a.keys() != b.keys():
        return False
    for key in a:
        x, y = a[key], b[key]
        if isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y):
            continue
        if x != y:
            return False
    return True
