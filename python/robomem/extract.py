"""Per-task trajectories: task windows from a task log, cut out of a transform buffer.

For a task with window ``[start, end]`` the trajectory of frame F in reference R is
sampled at

- ``start`` itself: the state in force when the task began;
- every stamp in ``(start, end)`` at which an edge of F's chain to R changed
  (or, with ``rate``, at ``start + k / rate``);
- ``end`` itself.

Each sample is a lookup in the buffer (interpolated between the bracketing stamps of
each edge). CRAM logs only what changed, plus its complete state once a second, so an
edge's latest transform may be up to a second old; the ``lookback`` (default 1 s) is
how old the latest transform of an edge may be at a sample time and still count as the
state in force (before it, the lookup is an extrapolation and an error). Task times in
CRAM logs are whole seconds, which is why a task's first sample usually falls between
two logged stamps.

The task's object (:func:`task_object`, :func:`attach_objects`): the sighting whose
designator the task names as ``objectActedOn`` (else the latest sighting of an object
individual it names, else the latest perception result in its subtree), with its
pose moved into the trajectory's reference at the sighting time. It goes into
``meta["object"]``; a sighting whose frame is not connected to the reference or whose
time the motion log does not cover is counted, and the trajectory has no object.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from robomem._core import TransformBuffer
from robomem._skips import SkipCounter, check_on_error
from robomem.errors import (
    ConnectivityError,
    ExtrapolationError,
    TransformError,
    UnknownFrameError,
    UsageError,
)
from robomem.io.sightings import Sighting, SightingLog
from robomem.model import Task, Trajectory

__all__ = [
    "Extraction",
    "attach_objects",
    "check_frames",
    "extract_trajectories",
    "sample_stamps",
    "sample_stamps_ns",
    "task_meta",
    "task_object",
    "task_sighting",
]

_NS = 1_000_000_000

FRAMES_SHOWN = 60
"""The most frame names an unknown-frame error lists (``robomem info`` lists them all)."""


def _ns(seconds: float) -> int:
    """Nanoseconds from float seconds, rounded to whole microseconds: a unix time in a
    float64 is only good to about 0.2 µs, and task logs give milliseconds at most."""
    return round(seconds * 1e6) * 1000


@dataclass(frozen=True)
class Extraction:
    """What an extraction produced.

    Attributes
    ----------
    trajectories : list of Trajectory
        One per task that could be extracted, in task order.
    skipped : dict
        Tasks skipped with ``on_error="skip"``: reason → (count, first task id).
    """

    trajectories: list[Trajectory]
    skipped: dict[str, tuple[int, str]] = field(default_factory=dict)


def check_frames(buffer: TransformBuffer, *frames: str) -> None:
    """Raise UnknownFrameError naming every frame of the tree if one of ``frames`` is not in it.

    The buffer's own lookups name a dozen frames at most; this names the closest ones
    (when some are close) and lists them all, sorted (up to :data:`FRAMES_SHOWN`, then
    says how many more there are and where to see them).

    Parameters
    ----------
    buffer : TransformBuffer
    *frames : str
        Frame names; a leading '/' is ignored, as the buffer ignores it.

    Raises
    ------
    UnknownFrameError
        A frame the buffer has never seen.
    """
    known = buffer.frames
    have = set(known)
    for frame in frames:
        name = frame.lstrip("/")
        if name in have:
            continue
        names = sorted(known)
        if not names:
            raise UnknownFrameError(f"unknown frame '{name}': the transform tree is empty")
        close = difflib.get_close_matches(name, names, n=3, cutoff=0.6)
        hint = f"did you mean {' or '.join(repr(c) for c in close)}? " if close else ""
        shown = ", ".join(names[:FRAMES_SHOWN])
        if len(names) > FRAMES_SHOWN:
            shown += f", and {len(names) - FRAMES_SHOWN} more (`robomem info LOG` lists them all)"
        raise UnknownFrameError(
            f"unknown frame '{name}': {hint}the transform tree has {len(names)} frames: {shown}"
        )


def sample_stamps(
    buffer: TransformBuffer,
    frame: str,
    reference: str,
    start: float,
    end: float,
    *,
    rate: float | None = None,
) -> np.ndarray[Any, np.dtype[np.int64]]:
    """The stamps (int64 nanoseconds) at which a window is sampled; see the module doc.

    ``start`` and ``end`` are float seconds, rounded to whole microseconds.

    Returns
    -------
    ndarray of shape (n_samples,)
        Strictly increasing, from ``start`` to ``end`` inclusive, and strictly
        increasing also once divided into float seconds.
    """
    if not end >= start:
        raise UsageError(f"a window must not end before it starts ({start} > {end})")
    return sample_stamps_ns(buffer, frame, reference, _ns(start), _ns(end), rate=rate)


def sample_stamps_ns(
    buffer: TransformBuffer,
    frame: str,
    reference: str,
    start_ns: int,
    end_ns: int,
    *,
    rate: float | None = None,
) -> np.ndarray[Any, np.dtype[np.int64]]:
    """:func:`sample_stamps` for a window given in integer nanoseconds."""
    if end_ns < start_ns:
        raise UsageError(f"a window must not end before it starts ({start_ns} > {end_ns} ns)")
    if rate is not None:
        if not rate > 0:
            raise UsageError(f"rate must be positive Hz, got {rate}")
        step = _NS / rate
        offsets = np.round(np.arange(1, (end_ns - start_ns) / step) * step)
        inner = start_ns + offsets.astype(np.int64)
    else:
        inner = buffer.chain_stamps(frame, reference, start_ns, end_ns)
        inner = inner[(inner > start_ns) & (inner < end_ns)]
    bounds = [start_ns] if end_ns == start_ns else [start_ns, end_ns]
    stamps = np.unique(np.concatenate([np.asarray(bounds, dtype=np.int64), inner]))
    # Trajectory times are float seconds: stamps closer than a float can tell apart
    # (about 0.2 µs for unix times) would collide, so the later one is merged away.
    distinct = np.concatenate([[True], np.diff(stamps / _NS) > 0])
    out: np.ndarray[Any, np.dtype[np.int64]] = stamps[distinct]
    return out


def task_meta(task: Task, sources: Sequence[str] = ()) -> dict[str, Any]:
    """The metadata a trajectory carries for its task (JSON-compatible values)."""
    return {
        "task_id": task.id,
        "task_type": task.type,
        "context": task.context,
        "goal_context": task.goal_context,
        "start": task.start,
        "end": task.end,
        "outcome": task.outcome.label,
        "failures": list(task.outcome.failures),
        "escaped": list(task.outcome.escaped),
        "objects": list(task.objects),
        "parent": task.parent,
        "sources": [*([task.source] if task.source else []), *sources],
    }


def extract_trajectories(
    tasks: Iterable[Task],
    buffer: TransformBuffer,
    *,
    frame: str,
    reference: str,
    lookback: float = 1.0,
    rate: float | None = None,
    sources: Sequence[str] = (),
    on_error: str = "raise",
) -> Extraction:
    """Cut the trajectory of ``frame`` in ``reference`` out of the buffer for each task.

    Parameters
    ----------
    tasks : iterable of Task
        The tasks whose windows to extract, e.g. ``log.select(context="GRASP")``.
    buffer : TransformBuffer
        The transform tree over time, from the motion logs of the same run.
    frame, reference : str
        The moving frame and the frame to express it in (a leading '/' is ignored).
    lookback : float
        Seconds an edge's latest transform stays in force (see the module doc).
    rate : float, optional
        Resample at this many Hz instead of at the stamps where the chain changed.
    sources : sequence of str
        Motion files, recorded in each trajectory's ``meta["sources"]``.
    on_error : {"raise", "skip"}
        With ``"skip"``, a task whose window the motion log does not cover is
        skipped and counted instead of raising.

    Returns
    -------
    Extraction

    Raises
    ------
    UnknownFrameError, ConnectivityError, CycleError
        The frames are not in one tree (never skipped: no task could succeed).
    ExtrapolationError
        The motion log does not cover a task's window (unless skipped).
    """
    check_on_error(on_error)
    if not (np.isfinite(lookback) and lookback >= 0):
        raise UsageError(f"lookback must be finite seconds >= 0, got {lookback}")
    check_frames(buffer, frame, reference)  # unknown or unconnected frames fail every task:
    buffer.chain(frame, reference)  # fail at once
    out: list[Trajectory] = []
    skipped = SkipCounter()
    for task in tasks:
        if task.end < task.start:
            raise UsageError(f"task {task.id} ends ({task.end}) before it starts ({task.start})")
        stamps = sample_stamps(buffer, frame, reference, task.start, task.end, rate=rate)
        try:
            poses = buffer.lookup_many_ns(frame, reference, stamps, hold=lookback)
        except TransformError as err:
            if on_error == "raise":
                raise type(err)(f"task {task.id} ({task.start} to {task.end}): {err}") from err
            skipped.add("window not covered by the motion log", task.id)
            continue
        out.append(
            Trajectory(
                times=stamps / _NS,
                positions=poses[:, :3],
                orientations=poses[:, 3:],
                frame=frame.lstrip("/"),
                reference=reference.lstrip("/"),
                meta=task_meta(task, sources),
            )
        )
    return Extraction(out, skipped.as_dict())


# --- the task's object ------------------------------------------------------------------


def _subtree(task: Task, tasks: Mapping[str, Task]) -> set[str]:
    ids = {task.id}
    stack = list(task.subtasks)
    while stack:
        ident = stack.pop()
        if ident in ids:
            continue
        ids.add(ident)
        child = tasks.get(ident)
        if child is not None:
            stack.extend(child.subtasks)
    return ids


def task_sighting(
    task: Task, sightings: SightingLog | Sequence[Sighting], tasks: Mapping[str, Task]
) -> Sighting | None:
    """The sighting of the object a task acted on.

    In this order: the latest sighting whose designator the task names as
    ``objectActedOn``; else the latest sighting, up to the task's end, of an object
    individual it names so; else the latest perception result (by time) of a
    perception task in its subtree (the task and every task below it).

    Parameters
    ----------
    task : Task
    sightings : SightingLog or sequence of Sighting
        The sightings of the task's log (:func:`robomem.io.sightings.read_sightings`).
    tasks : mapping of str to Task
        The log's tasks by id (:meth:`robomem.io.knowrob.TaskLog.by_id`), for the
        subtree.

    Returns
    -------
    Sighting or None
        None when the task has no sighting of its object.
    """
    seen = sightings.sightings if isinstance(sightings, SightingLog) else tuple(sightings)
    acted = set(task.objects)
    by_designator = [s for s in seen if s.designator in acted]
    if by_designator:
        return max(by_designator, key=lambda s: s.time)
    by_object = [s for s in seen if s.object in acted and s.time <= task.end]
    if by_object:
        return max(by_object, key=lambda s: s.time)
    below = _subtree(task, tasks)
    perceived = [s for s in seen if s.task in below]
    return max(perceived, key=lambda s: s.time) if perceived else None


def task_object(
    task: Task,
    sightings: SightingLog | Sequence[Sighting],
    buffer: TransformBuffer,
    *,
    reference: str,
    tasks: Mapping[str, Task],
    lookback: float = 1.0,
    skipped: SkipCounter | None = None,
) -> dict[str, Any] | None:
    """The object a task acted on, placed in ``reference`` when it was seen.

    The sighting is chosen as :func:`task_sighting` does; its pose is moved from
    its frame into ``reference`` with the buffer's transform at the sighting time
    (held up to ``lookback`` seconds, as extraction does).

    Parameters
    ----------
    task : Task
    sightings : SightingLog or sequence of Sighting
        The sightings of the task's log.
    buffer : TransformBuffer
        The motion of the same run.
    reference : str
        The frame to express the object in (a trajectory's reference).
    tasks : mapping of str to Task
        The log's tasks by id.
    lookback : float
        Seconds an edge's latest transform stays in force.
    skipped : SkipCounter, optional
        Counts, by reason with the task id, a sighting that could not be placed:
        its frame is not connected to ``reference`` in the buffer, or the buffer
        does not cover its time.

    Returns
    -------
    dict or None
        JSON-plain ``{"id", "kind", "designator", "time", "position" [x, y, z],
        "orientation" [x, y, z, w], "frame"}`` with ``frame`` the reference; None
        when the task has no sighting of its object or it could not be placed.
    """
    sighting = task_sighting(task, sightings, tasks)
    if sighting is None:
        return None
    ref = reference.lstrip("/")
    position = np.asarray(sighting.position, dtype=np.float64)
    orientation = np.asarray(sighting.orientation, dtype=np.float64)
    if sighting.frame != ref:
        try:
            pose = buffer.lookup(sighting.frame, ref, sighting.time, hold=lookback)
        except TransformError as err:
            if skipped is not None:
                if isinstance(err, ConnectivityError):
                    reason = "object's frame not connected to the reference in the motion log"
                elif isinstance(err, ExtrapolationError):
                    reason = "object's sighting time not covered by the motion log"
                else:
                    reason = f"object pose not placed ({type(err).__name__})"
                skipped.add(reason, task.id)
            return None
        frame2ref = Rotation.from_quat(pose[3:])
        position = pose[:3] + frame2ref.apply(position)
        orientation = (frame2ref * Rotation.from_quat(orientation)).as_quat(canonical=True)
    return {
        "id": sighting.object,
        "kind": sighting.kind,
        "designator": sighting.designator,
        "time": sighting.time,
        "position": [float(v) for v in position],
        "orientation": [float(v) for v in orientation],
        "frame": ref,
    }


def attach_objects(
    trajectories: Iterable[Trajectory],
    logs: Sequence[tuple[SightingLog, Mapping[str, Task]]],
    buffer: TransformBuffer,
    *,
    lookback: float = 1.0,
) -> tuple[list[Trajectory], dict[str, tuple[int, str]]]:
    """Put each trajectory's object into its ``meta["object"]`` (see :func:`task_object`).

    A trajectory's task is found by ``meta["task_id"]`` among the tasks of the logs
    (the first log that has it); its object is expressed in the trajectory's
    reference. Trajectories without a task or an object are returned unchanged.

    Parameters
    ----------
    trajectories : iterable of Trajectory
    logs : sequence of (SightingLog, mapping of str to Task)
        Per task log: its sightings and its tasks by id.
    buffer : TransformBuffer
    lookback : float

    Returns
    -------
    trajectories : list of Trajectory
        In order.
    unplaced : dict of str to (int, str)
        Reason → (count, first task id) of objects seen but not placed.
    """
    unplaced = SkipCounter()
    out = []
    for traj in trajectories:
        ident = traj.meta.get("task_id")
        found = next(
            ((seen, tasks) for seen, tasks in logs if isinstance(ident, str) and ident in tasks),
            None,
        )
        if found is None:
            out.append(traj)
            continue
        seen, tasks = found
        obj = task_object(
            tasks[str(ident)],
            seen,
            buffer,
            reference=traj.reference,
            tasks=tasks,
            lookback=lookback,
            skipped=unplaced,
        )
        out.append(traj if obj is None else replace(traj, meta={**traj.meta, "object": obj}))
    return out, unplaced.as_dict()
