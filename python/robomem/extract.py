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
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robomem._core import TransformBuffer
from robomem._skips import SkipCounter, check_on_error
from robomem.errors import TransformError, UsageError
from robomem.model import Task, Trajectory

__all__ = [
    "Extraction",
    "extract_trajectories",
    "sample_stamps",
    "sample_stamps_ns",
    "task_meta",
]

_NS = 1_000_000_000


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
    buffer.chain(frame, reference)  # unknown or unconnected frames fail for every task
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
