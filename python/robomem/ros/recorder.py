"""Episodes recorded live: transforms and task events in, one episode a finished task out.

:class:`LiveRecorder` is the part without ROS (the node, :mod:`robomem.ros.record`,
feeds it from ``/tf``, ``/tf_static`` and a task-event topic). Transforms arrive in
batches, by header stamps (never by the time they were received); a task event is one
JSON object:

``{"event": "start", "id": "…", "type": "…", "context": "GRASP", "time": 12.5}``
    a task began (``time``: seconds, in the clock of the transforms' header stamps;
    ``objects`` and ``parent`` optional);
``{"event": "end", "id": "…", "time": 14.0, "outcome": "succeeded"}``
    it ended; ``outcome`` ``"succeeded"``, ``"failed"`` (``failures``: the classes) or
    absent (unknown). ``type`` and ``context`` may be given here instead.

When a task has ended and the transforms have come in up to ``tail`` seconds past its
end (or ``wait`` seconds of the caller's clock have gone by), its trajectory of
``frame`` in ``reference`` is cut out exactly as :func:`robomem.extract_trajectories`
cuts it from a whole log, from a buffer of the transforms since ``lookback`` before its
start, and written into the episode store at once (one part file an episode, as
``write_episodes`` writes it: a killed recorder loses at most the tasks not yet ended).
A task log written at the end (CRAM's) is a source of tasks too
(:meth:`LiveRecorder.add_tasks`, with ``keep`` seconds of transforms kept for it).
Tasks of kinds other than ``contexts`` are not recorded; events that are not what the
format says, and tasks whose window the transforms do not cover, are counted in
:attr:`LiveRecorder.skipped` with why, never dropped silently. Only the transforms a
task still needs (and the last ``keep`` seconds) are kept: memory stays bounded on a
long run.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from robomem._core import TransformRecords
from robomem._skips import SkipCounter
from robomem.errors import RobomemError
from robomem.model import Outcome, Task, Trajectory

__all__ = ["LiveRecorder", "Recorded", "task_events"]

_NS = 1_000_000_000


@dataclass
class _Ended:
    task: Task
    since: float  # the caller's clock when the end arrived


@dataclass
class Recorded:
    """What one :meth:`LiveRecorder.poll` did: the episodes written, the tasks skipped."""

    written: list[Trajectory] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)  # (task id, why)


class LiveRecorder:
    """Cuts each finished task's trajectory out of live transforms into an episode store.

    Parameters
    ----------
    store : path
        The episode store (created when missing).
    frame, reference : str
        The moving frame and the frame it is expressed in.
    contexts : collection of str, optional
        Record only tasks of these kinds (``context``); all when None.
    lookback : float
        As in :func:`robomem.extract_trajectories`.
    tail : float
        Seconds of transforms past a task's end to wait for before cutting it: every
        edge of the chain then has a stamp after the end to interpolate to, as in the
        whole log (CRAM logs the whole state once a second; the default is 1.5 s).
    wait : float
        Seconds (of ``clock``) after a task's end to cut it even without them.
    keep : float
        Seconds of transforms kept even when no task needs them: the window a task log
        read at the end (:meth:`add_tasks`, CRAM's) can reach back over. 0 keeps only
        what the tasks begun need.
    source : str
        Named in every episode's ``meta["sources"]``.
    clock : callable
        The caller's clock for ``wait`` (``time.monotonic``).
    """

    def __init__(
        self,
        store: str | os.PathLike[str],
        *,
        frame: str,
        reference: str,
        contexts: Sequence[str] | None = None,
        lookback: float = 1.0,
        tail: float = 1.5,
        wait: float = 2.0,
        keep: float = 0.0,
        source: str = "ros:/tf",
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        from robomem.io.store import write_episodes

        self.store = Path(store)
        self.frame, self.reference = frame.lstrip("/"), reference.lstrip("/")
        self.contexts = None if contexts is None else frozenset(contexts)
        self.lookback, self.tail, self.wait = float(lookback), float(tail), float(wait)
        self.keep = float(keep)
        if not (math.isfinite(self.keep) and self.keep >= 0):
            raise RobomemError(f"keep must be a finite number of seconds ≥ 0, not {keep!r}")
        self.source = source
        self.clock = clock
        self.skipped = SkipCounter()
        # Batches as TransformRecords, checked (and their bad rows counted) once, on
        # arrival; a dynamic one with its oldest and newest stamps. Those older than
        # COMPACT_AFTER seconds are merged into _Columns (72 bytes a transform, not ~400).
        self._static: list[TransformRecords] = []
        self._dynamic: list[tuple[TransformRecords | _Columns, int, int]] = []
        self._latest: int | None = None  # the newest dynamic stamp, ns
        self._open: dict[str, dict[str, Any]] = {}
        self._ignored: set[str] = set()  # begun, of a kind not recorded
        self._ended: list[_Ended] = []
        self._seen: set[str] = set()  # ended: cut, queued or skipped
        write_episodes(self.store, [])  # the store exists before the first episode

    # -- input

    def add_transforms(
        self,
        stamps: npt.ArrayLike,
        parents: Sequence[str],
        children: Sequence[str],
        translations: npt.ArrayLike,
        rotations: npt.ArrayLike,
        *,
        static: bool = False,
    ) -> None:
        """A batch of transforms (stamps in integer nanoseconds, header stamps); rows
        that are not transforms (non-finite, not a unit quaternion …) are counted in
        :attr:`skipped`."""
        ns = np.asarray(stamps, dtype=np.int64).reshape(-1)
        if not len(ns):
            return
        topic = "/tf_static" if static else "/tf"
        records = TransformRecords(
            self.source,
            ns,
            list(parents),
            list(children),
            np.asarray(translations, dtype=np.float64).reshape(-1, 3),
            np.asarray(rotations, dtype=np.float64).reshape(-1, 4),
            np.full(len(ns), static),
            [f"{topic} transform {k} of a batch" for k in range(len(ns))],
            on_error="skip",
        )
        self.skipped.merge(records.skipped)
        if static:
            self._static.append(records)
            return
        newest = int(ns.max())
        self._dynamic.append((records, int(ns.min()), newest))
        self._latest = newest if self._latest is None else max(self._latest, newest)

    def event(self, text: str) -> None:
        """One task event (the JSON the module docstring describes)."""
        try:
            said = json.loads(text)
            if not isinstance(said, dict):
                raise ValueError("not a JSON object")
            kind, ident, when = said["event"], str(said["id"]), float(said["time"])
            if kind not in ("start", "end") or not ident or not math.isfinite(when):
                raise ValueError("event must be start or end, with an id and a finite time")
        except (ValueError, KeyError, TypeError) as exc:
            self.skipped.add(f"task event not understood ({exc})", text[:80])
            return
        if kind == "start":
            context = said.get("context")
            if self.contexts is not None and context is not None and context not in self.contexts:
                # not recorded: nor does it hold transforms (a task of the whole run would)
                self._ignored.add(ident)
                return
            self._open[ident] = {**said, "start": when}
            return
        begun = self._open.pop(ident, None)
        if begun is None:
            if ident in self._ignored:
                self._ignored.discard(ident)
            else:
                self.skipped.add("task ended that was not seen to start", ident)
            return
        self._seen.add(ident)
        fields = {**begun, **{k: v for k, v in said.items() if v is not None}}
        context = fields.get("context")
        if self.contexts is not None and context not in self.contexts:
            return
        try:
            task = Task(
                id=ident,
                type=str(fields.get("type") or "Task"),
                context=None if context is None else str(context),
                start=float(begun["start"]),
                end=when,
                outcome=_outcome(fields.get("outcome"), fields.get("failures") or ()),
                source=self.source,
                parent=fields.get("parent"),
                objects=tuple(str(o) for o in fields.get("objects") or ()),
            )
        except (RobomemError, TypeError, ValueError) as exc:
            self.skipped.add(f"task event not understood ({exc})", ident)
            return
        self._ended.append(_Ended(task, self.clock()))

    def add_tasks(self, tasks: Sequence[Task]) -> int:
        """Tasks of a task log written at the end (CRAM's, :func:`robomem.io.knowrob.
        read_tasks`): each of the kinds recorded that no event has ended yet is queued as
        ended, and cut at the next :meth:`poll` from the transforms kept (``keep``);
        one whose window they do not cover is skipped, and counted, as an event's task
        would be. A task the events began is ended by the log. Returns how many were
        queued (a log read again queues none)."""
        queued = 0
        for task in tasks:
            if task.id in self._seen or (
                self.contexts is not None and task.context not in self.contexts
            ):
                continue
            self._seen.add(task.id)
            self._open.pop(task.id, None)
            self._ended.append(_Ended(task, self.clock()))
            queued += 1
        return queued

    # -- output

    def poll(self) -> Recorded:
        """Cut and store every ended task that is ready; drop what no task needs."""
        done = Recorded()
        ready = [e for e in self._ended if self._is_ready(e)]
        for ended in ready:
            self._ended.remove(ended)
            why = self._record(ended.task, done)
            if why is not None:
                self.skipped.add(why, ended.task.id)
                done.skipped.append((ended.task.id, why))
        self._trim()
        return done

    def flush(self) -> Recorded:
        """Cut and store every ended task now (at shutdown)."""
        for ended in self._ended:
            ended.since = -math.inf
        return self.poll()

    @property
    def pending(self) -> int:
        """Tasks begun and not ended, or ended and not yet cut."""
        return len(self._open) + len(self._ended)

    def _is_ready(self, ended: _Ended) -> bool:
        past = self._latest is not None and self._latest >= (ended.task.end + self.tail) * _NS
        return past or self.clock() - ended.since >= self.wait

    def _record(self, task: Task, done: Recorded) -> str | None:
        from robomem._core import TransformBuffer
        from robomem.extract import extract_trajectories
        from robomem.io.store import write_episodes

        # a second more on either side than the cut reaches (the lookback, the tail): a
        # task of a log read late is cut from its window's batches, not from all kept
        lo = int((task.start - self.lookback - 1.0) * _NS)
        hi = int((task.end + self.tail + 1.0) * _NS)
        window = [
            r.records(lo, hi) if isinstance(r, _Columns) else r
            for r, oldest, newest in self._dynamic
            if newest >= lo and oldest <= hi
        ]
        if not window:
            return "no transforms over its window"
        buffer = TransformBuffer()
        for records in [*self._static, *window]:
            for why, (count, _) in buffer.extend(records, on_error="skip").items():
                self.skipped.add(why, task.id, count=count)
        try:
            found = extract_trajectories(
                [task],
                buffer,
                frame=self.frame,
                reference=self.reference,
                lookback=self.lookback,
                sources=[self.source],
                on_error="skip",
            )
        except RobomemError as exc:
            return str(exc)
        if not found.trajectories:
            return "window not covered by the transforms"
        write_episodes(self.store, found.trajectories)
        done.written.extend(found.trajectories)
        return None

    def _trim(self) -> None:
        starts = [float(t["start"]) for t in self._open.values()]
        starts += [e.task.start for e in self._ended]
        if self._latest is None:
            return
        oldest = min(starts) if starts else self._latest / _NS
        oldest = min(oldest, self._latest / _NS - self.keep)
        keep_from = int((oldest - self.lookback - 1.0) * _NS)
        self._dynamic = [batch for batch in self._dynamic if batch[2] >= keep_from]
        # what stays a while is kept compact: the batches past COMPACT_AFTER, merged
        settled = self._latest - int(COMPACT_AFTER * _NS)
        old = [
            (r, oldest, newest)
            for r, oldest, newest in self._dynamic
            if newest < settled and isinstance(r, TransformRecords)
        ]
        if sum(len(r) for r, _, _ in old) >= COMPACT_ROWS:
            merged = _Columns.merge([r for r, _, _ in old], self.source)
            gone = {id(r) for r, _, _ in old}
            at = next(k for k, b in enumerate(self._dynamic) if id(b[0]) in gone)
            span = (min(b[1] for b in old), max(b[2] for b in old))
            # in the place of the first merged (the buffer takes each edge's stamps in
            # the order they came)
            self._dynamic = [
                *self._dynamic[:at],
                (merged, *span),
                *(b for b in self._dynamic[at:] if id(b[0]) not in gone),
            ]


COMPACT_AFTER = 5.0  # seconds behind the newest stamp
COMPACT_ROWS = 4_096  # transforms merged at a time, at least


class _Columns:
    """Dynamic transforms kept compact: numpy columns and the frame names once."""

    def __init__(
        self,
        stamps: npt.NDArray[np.int64],
        parents: npt.NDArray[np.int32],
        children: npt.NDArray[np.int32],
        translations: npt.NDArray[np.float64],
        rotations: npt.NDArray[np.float64],
        names: list[str],
        source: str,
    ) -> None:
        self.stamps, self.parents, self.children = stamps, parents, children
        self.translations, self.rotations, self.names = translations, rotations, names
        self.source = source

    def __len__(self) -> int:
        return len(self.stamps)

    @classmethod
    def merge(cls, batches: Sequence[TransformRecords], source: str) -> _Columns:
        codes: dict[str, int] = {}
        parents, children = [], []
        for b in batches:  # each column of a TransformRecords is read once (a copy)
            parents += [codes.setdefault(n, len(codes)) for n in b.parents]
            children += [codes.setdefault(n, len(codes)) for n in b.children]
        return cls(
            np.concatenate([b.stamps for b in batches]),
            np.array(parents, dtype=np.int32),
            np.array(children, dtype=np.int32),
            np.concatenate([b.translations for b in batches]),
            np.concatenate([b.rotations for b in batches]),
            list(codes),
            source,
        )

    def records(self, lo: int, hi: int) -> TransformRecords:
        """The transforms stamped within [lo, hi] (ns) as TransformRecords again."""
        pick = np.flatnonzero((self.stamps >= lo) & (self.stamps <= hi))
        names = self.names
        return TransformRecords(
            self.source,
            self.stamps[pick],
            [names[k] for k in self.parents[pick]],
            [names[k] for k in self.children[pick]],
            self.translations[pick],
            self.rotations[pick],
            np.zeros(len(pick), dtype=bool),
            [f"kept transform {k}" for k in range(len(pick))],
            on_error="raise",
        )


def task_events(tasks: Sequence[Task]) -> list[tuple[float, str]]:
    """The events a robot would have sent for ``tasks`` (e.g. a task log's): ``(time,
    JSON)`` of every start and end, in time order, a task's start before its end.

    Examples
    --------
    >>> t = Task("t1", "Grasp", "GRASP", 1.0, 2.5, Outcome(True))
    >>> [when for when, _ in task_events([t])]
    [1.0, 2.5]
    >>> json.loads(task_events([t])[1][1])["outcome"]
    'succeeded'
    """
    out: list[tuple[float, int, str]] = []
    for t in tasks:
        label = {True: "succeeded", False: "failed", None: None}[t.outcome.succeeded]
        start = {"event": "start", "id": t.id, "type": t.type, "context": t.context}
        out.append((t.start, 0, json.dumps({**start, "time": t.start})))
        end = {"event": "end", "id": t.id, "time": t.end, "outcome": label}
        out.append((t.end, 1, json.dumps({**end, "failures": list(t.outcome.failures)})))
    return [(when, text) for when, _, text in sorted(out)]


def _outcome(label: Any, failures: Sequence[Any]) -> Outcome:
    names = tuple(str(f) for f in failures)
    if label == "succeeded":
        return Outcome(True, names)
    if label == "failed":
        return Outcome(False, names, names)
    if label is None:
        return Outcome(None, names)
    raise ValueError(f"outcome must be succeeded, failed or absent, not {label!r}")
