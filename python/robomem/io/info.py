"""What a log holds, without asking for a frame that is not in it.

:func:`describe` reads one log and says what is in it:

- a motion log (tf.json, ROS 1 ``.bag``, ROS 2 bag folder, ``.db3`` or ``.mcap``;
  :class:`MotionLogInfo`): its frames and their tree (parent → child, static or moving),
  per edge the number of transforms, first and last stamp and mean rate, the log's
  time span, the number of tf messages, and for bags every topic with its type and
  message count;
- a task log (KnowRob/CRAM OWL; :class:`TaskLogInfo`): the number of tasks by context
  and type and by outcome, the failure classes that escaped tasks, and the time span
  of the tasks.

The kind is told from the content (XML is a task log; see
:func:`robomem.io.motion.detect_motion_kind` for motion logs), never from the name.
``robomem info LOG...`` prints the same, or one JSON object a log with ``--json``
(:meth:`MotionLogInfo.to_json`, :meth:`TaskLogInfo.to_json`).
"""

from __future__ import annotations

import gzip
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any, Literal

import numpy as np

from robomem._core import TransformBuffer
from robomem._skips import SkipCounter, check_on_error
from robomem.errors import FormatError, SourceNotFoundError
from robomem.io.motion import detect_motion_kind, read_motion

__all__ = [
    "EdgeInfo",
    "MotionLogInfo",
    "TaskGroup",
    "TaskLogInfo",
    "TopicInfo",
    "describe",
    "describe_motion",
    "describe_tasks",
]

_NS = 1_000_000_000
_FAR = 2**62


@dataclass(frozen=True)
class EdgeInfo:
    """One edge of the transform tree: ``parent → child``.

    Attributes
    ----------
    parent, child : str
        The frames (without a leading '/').
    static : bool
        True for an edge from ``/tf_static`` (it holds at all times).
    transforms : int
        How many transforms the log has for the edge: its stamps for a moving edge, the
        times it was published for a static one.
    first, last : float or None
        The first and last stamp of a moving edge, seconds; None for a static edge.
    """

    parent: str
    child: str
    static: bool
    transforms: int
    first: float | None = None
    last: float | None = None

    @property
    def rate(self) -> float | None:
        """The mean rate in Hz, ``(transforms - 1) / (last - first)``; None when undefined
        (a static edge, or a moving edge with a single stamp)."""
        if self.static or self.first is None or self.last is None or self.last <= self.first:
            return None
        return (self.transforms - 1) / (self.last - self.first)

    def to_json(self) -> dict[str, Any]:
        """The edge as plain JSON values (``rate`` included)."""
        return {
            "parent": self.parent,
            "child": self.child,
            "static": self.static,
            "transforms": self.transforms,
            "first": self.first,
            "last": self.last,
            "rate": self.rate,
        }


@dataclass(frozen=True)
class TopicInfo:
    """A topic of a bag, with its message type and how many messages it has."""

    topic: str
    type: str
    messages: int

    def to_json(self) -> dict[str, Any]:
        """The topic as plain JSON values."""
        return {"topic": self.topic, "type": self.type, "messages": self.messages}


@dataclass(frozen=True)
class MotionLogInfo:
    """What a motion log holds.

    Attributes
    ----------
    source : str
        The log, as named.
    format : {"tfjson", "rosbag1", "rosbag2", "mcap", "sqlite3"}
        The container, told from the content.
    frames : tuple of str
        Every frame, sorted.
    roots : tuple of str
        The frames without a parent, sorted (one for a connected tree).
    edges : tuple of EdgeInfo
        One per frame with a parent, depth-first from the roots, children sorted: the
        order :meth:`tree_lines` prints them in.
    transforms : int
        Transform rows read (every edge, a static one each time it was published).
    messages : int
        tf messages: documents (lines) of a tf.json file, messages on ``/tf`` and
        ``/tf_static`` of a bag.
    start, end : float or None
        The first and last stamp of any moving edge, seconds (header stamps); None when
        every edge is static.
    topics : tuple of TopicInfo
        Every topic of a bag, sorted by name (not only the tf topics); empty for tf.json.
    skipped : dict of str to (int, str)
        Records skipped with ``on_error="skip"``: reason → (count, first location).
    """

    source: str
    format: str
    frames: tuple[str, ...]
    roots: tuple[str, ...]
    edges: tuple[EdgeInfo, ...]
    transforms: int
    messages: int
    start: float | None
    end: float | None
    topics: tuple[TopicInfo, ...] = ()
    skipped: dict[str, tuple[int, str]] = field(default_factory=dict)
    kind: Literal["motion"] = "motion"

    @property
    def duration(self) -> float | None:
        """Seconds from the first stamp to the last; None when every edge is static."""
        return None if self.start is None or self.end is None else self.end - self.start

    def tree_lines(self) -> list[str]:
        """The tree, one frame a line, children indented under their parent.

        A line is the frame's name drawn in the tree, then for an edge ``static``, or
        ``moving`` with its transforms, mean rate and, where it differs from the log's,
        its span; the names are padded so that the columns align.
        """
        children: dict[str, list[EdgeInfo]] = {}
        for edge in self.edges:
            children.setdefault(edge.parent, []).append(edge)
        rows: list[tuple[str, str]] = []

        def walk(frame: str, prefix: str, last: bool, edge: EdgeInfo | None, top: bool) -> None:
            branch = "" if top else ("└─ " if last else "├─ ")
            words = "" if edge is None else _edge_words(edge, self.start, self.end)
            rows.append((prefix + branch + frame, words))
            below = children.get(frame, [])
            inner = prefix if top else prefix + ("   " if last else "│  ")
            for k, child in enumerate(below):
                walk(child.child, inner, k == len(below) - 1, child, False)

        for root in self.roots:
            walk(root, "", True, None, True)
        width = max((len(name) for name, _ in rows), default=0)
        return [f"{name.ljust(width)}  {words}".rstrip() for name, words in rows]

    def to_json(self) -> dict[str, Any]:
        """The description as one JSON-plain dict (``kind`` is ``"motion"``)."""
        return {
            "source": self.source,
            "kind": self.kind,
            "format": self.format,
            "start": self.start,
            "end": self.end,
            "duration": self.duration,
            "frames": list(self.frames),
            "roots": list(self.roots),
            "edges": [e.to_json() for e in self.edges],
            "transforms": self.transforms,
            "messages": self.messages,
            "topics": [t.to_json() for t in self.topics],
            "skipped": {k: list(v) for k, v in self.skipped.items()},
        }


def _edge_words(edge: EdgeInfo, start: float | None, end: float | None) -> str:
    if edge.static:
        times = "once" if edge.transforms == 1 else f"{edge.transforms} times"
        return f"static (published {times})"
    rate = edge.rate
    words = f"moving: {edge.transforms} transforms" + (f", {rate:.1f} Hz" if rate else "")
    if edge.first is None or edge.last is None:
        return words
    if start is None or end is None or abs(edge.first - start) + abs(edge.last - end) > 1e-3:
        words += f", {edge.first:.3f} to {edge.last:.3f}"  # only where not the log's span
    return words


@dataclass(frozen=True)
class TaskGroup:
    """The tasks of one context and type, counted by outcome."""

    context: str | None
    type: str
    outcomes: dict[str, int]

    @property
    def tasks(self) -> int:
        """How many tasks the group has."""
        return sum(self.outcomes.values())

    def to_json(self) -> dict[str, Any]:
        """The group as plain JSON values."""
        return {
            "context": self.context,
            "type": self.type,
            "tasks": self.tasks,
            "outcomes": dict(self.outcomes),
        }


@dataclass(frozen=True)
class TaskLogInfo:
    """What a task log holds.

    Attributes
    ----------
    source : str
        The log, as named.
    tasks : int
        How many tasks it has.
    groups : tuple of TaskGroup
        The tasks by context and type (sorted by context, then type; no context last),
        each counted by outcome.
    outcomes : dict of str to int
        All tasks by outcome label (succeeded first, then failed, then any other).
    failures : dict of str to int
        Failure class → how many tasks it escaped from (why they failed), most first.
    start, end : float or None
        The earliest task start and the latest task end, seconds; None without tasks.
    skipped : dict of str to (int, str)
        Tasks skipped with ``on_error="skip"``: reason → (count, first location).
    incomplete : dict of str to (int, str)
        What the log leaves out, read as unknown (:attr:`robomem.io.knowrob.TaskLog.incomplete`).
    """

    source: str
    tasks: int
    groups: tuple[TaskGroup, ...]
    outcomes: dict[str, int]
    failures: dict[str, int]
    start: float | None
    end: float | None
    skipped: dict[str, tuple[int, str]] = field(default_factory=dict)
    incomplete: dict[str, tuple[int, str]] = field(default_factory=dict)
    kind: Literal["tasks"] = "tasks"

    @property
    def duration(self) -> float | None:
        """Seconds from the first start to the last end; None without tasks."""
        return None if self.start is None or self.end is None else self.end - self.start

    def to_json(self) -> dict[str, Any]:
        """The description as one JSON-plain dict (``kind`` is ``"tasks"``)."""
        return {
            "source": self.source,
            "kind": self.kind,
            "tasks": self.tasks,
            "start": self.start,
            "end": self.end,
            "duration": self.duration,
            "outcomes": dict(self.outcomes),
            "groups": [g.to_json() for g in self.groups],
            "failures": dict(self.failures),
            "skipped": {k: list(v) for k, v in self.skipped.items()},
            "incomplete": {k: list(v) for k, v in self.incomplete.items()},
        }


def _is_xml(path: Path) -> bool:
    with path.open("rb") as stream:
        return stream.read(256).lstrip().startswith(b"<")


def describe(path: str | PathLike[str], *, on_error: str = "raise") -> MotionLogInfo | TaskLogInfo:
    """Say what a log holds: a motion log's frames and times, a task log's tasks.

    Parameters
    ----------
    path : str or path-like
        A motion log (tf.json plain or gzip, ROS 1 bag, ROS 2 bag folder, ``.db3``,
        ``.mcap``) or a KnowRob/CRAM OWL task log; told apart by content.
    on_error : {"raise", "skip"}
        Stop at the first bad record, or skip bad records and count them in the
        result's ``skipped``.

    Returns
    -------
    MotionLogInfo or TaskLogInfo
        By the log's kind (``.kind`` is ``"motion"`` or ``"tasks"``).

    Raises
    ------
    SourceNotFoundError
        Nothing exists at ``path``.
    FormatError
        It is neither kind of log, or it is corrupt.
    RecordError
        A bad record, with ``on_error="raise"``.

    Examples
    --------
    >>> info = describe("examples/data/pr2-grasp/tf.json.gz")  # doctest: +SKIP
    >>> info.roots, len(info.frames), round(info.duration)  # doctest: +SKIP
    (('odom_combined',), 17, 241)
    """
    check_on_error(on_error)
    p = Path(path)
    if not p.exists():
        raise SourceNotFoundError("no such file or folder", source=str(p))
    if p.is_file() and _is_xml(p):
        return describe_tasks(p, on_error=on_error)
    return describe_motion(p, on_error=on_error)


def describe_motion(path: str | PathLike[str], *, on_error: str = "raise") -> MotionLogInfo:
    """Say what a motion log holds (see :class:`MotionLogInfo`).

    The log is read as :func:`robomem.io.motion.load_buffer` reads it, so what is
    described is what extraction would use; the per-edge stamps are the buffer's.

    Raises
    ------
    SourceNotFoundError, FormatError, RecordError
        As :func:`robomem.io.motion.read_motion`.
    """
    check_on_error(on_error)
    source = str(path)
    kind = detect_motion_kind(path)
    records = read_motion(path, on_error=on_error)
    buffer = TransformBuffer()
    skipped = SkipCounter()
    skipped.merge(buffer.extend(records, on_error=on_error))
    topics: tuple[TopicInfo, ...] = ()
    if kind == "tfjson":
        fmt, messages = "tfjson", _count_documents(Path(path))
    else:
        fmt, topics = _bag_topics(path)
        messages = sum(t.messages for t in topics if t.topic in ("/tf", "/tf_static"))
    published = Counter(
        child
        for child, static in zip(records.children, records.is_static.tolist(), strict=True)
        if static
    )
    edges: dict[str, EdgeInfo] = {}
    for child in buffer.frames:
        parent = buffer.parent(child)
        if parent is None:
            continue
        if buffer.is_static(child):
            edges[child] = EdgeInfo(parent, child, True, max(published[child], 1))
        else:
            stamps = buffer.chain_stamps(child, parent, -_FAR, _FAR)
            edges[child] = EdgeInfo(
                parent,
                child,
                False,
                len(stamps),
                int(stamps[0]) / _NS if len(stamps) else None,
                int(stamps[-1]) / _NS if len(stamps) else None,
            )
    roots = tuple(sorted(f for f in buffer.frames if buffer.parent(f) is None))
    span = buffer.time_range()
    return MotionLogInfo(
        source=source,
        format=fmt,
        frames=tuple(sorted(buffer.frames)),
        roots=roots,
        edges=tuple(_depth_first(roots, edges)),
        transforms=len(records),
        messages=messages,
        start=None if span is None else span[0],
        end=None if span is None else span[1],
        topics=topics,
        skipped=skipped.as_dict(),  # the reader's skips and the buffer's
    )


def _depth_first(roots: tuple[str, ...], edges: dict[str, EdgeInfo]) -> Iterator[EdgeInfo]:
    below: dict[str, list[str]] = {}
    for child, edge in sorted(edges.items()):
        below.setdefault(edge.parent, []).append(child)
    stack = list(reversed(roots))
    seen: set[str] = set()
    while stack:
        frame = stack.pop()
        if frame in seen:
            continue
        seen.add(frame)
        if frame in edges:
            yield edges[frame]
        stack.extend(reversed(below.get(frame, [])))
    # Frames in a parent loop have no root above them: listed after the tree.
    yield from (edges[c] for c in sorted(edges) if c not in seen)


def _count_documents(path: Path) -> int:
    """The non-blank lines of a tf.json file (plain or gzip): its documents."""
    with path.open("rb") as raw:
        gz = raw.read(2) == b"\x1f\x8b"
    try:
        with gzip.open(path, "rb") if gz else path.open("rb") as stream:
            return sum(1 for line in stream if line.strip())
    except (OSError, EOFError) as err:  # read_motion has read it already; a race at most
        raise FormatError(f"cannot read: {err}", source=str(path)) from err


def _bag_topics(path: str | PathLike[str]) -> tuple[str, tuple[TopicInfo, ...]]:
    """The bag's container and every topic with its type and message count."""
    from robomem.io.bags import bag_topics, detect_bag_format

    fmt, _ = detect_bag_format(path)
    return fmt, tuple(TopicInfo(t, m, n) for t, m, n in bag_topics(path))


def _by_outcome(counts: Counter[str]) -> dict[str, int]:
    """Counts by outcome label: succeeded, failed, then any other label by name."""
    order = {"succeeded": 0, "failed": 1}
    return dict(sorted(counts.items(), key=lambda kv: (order.get(kv[0], 2), kv[0])))


def describe_tasks(path: str | PathLike[str], *, on_error: str = "raise") -> TaskLogInfo:
    """Say what a KnowRob/CRAM task log holds (see :class:`TaskLogInfo`).

    Raises
    ------
    SourceNotFoundError, FormatError, RecordError
        As :func:`robomem.io.knowrob.read_tasks`.
    """
    from robomem.io.knowrob import read_tasks

    log = read_tasks(Path(path), on_error=on_error)
    by_group: dict[tuple[str | None, str], Counter[str]] = {}
    outcomes: Counter[str] = Counter()
    failures: Counter[str] = Counter()
    for task in log.tasks:
        label = task.outcome.label
        by_group.setdefault((task.context, task.type), Counter())[label] += 1
        outcomes[label] += 1
        failures.update(task.outcome.escaped)
    groups = tuple(
        TaskGroup(context, type_, _by_outcome(counts))
        for (context, type_), counts in sorted(
            by_group.items(), key=lambda kv: (kv[0][0] is None, kv[0][0] or "", kv[0][1])
        )
    )
    starts = np.array([t.start for t in log.tasks], dtype=np.float64)
    ends = np.array([t.end for t in log.tasks], dtype=np.float64)
    return TaskLogInfo(
        source=str(path),
        tasks=len(log.tasks),
        groups=groups,
        outcomes=_by_outcome(outcomes),
        failures=dict(sorted(failures.items(), key=lambda kv: (-kv[1], kv[0]))),
        start=float(starts.min()) if len(starts) else None,
        end=float(ends.max()) if len(ends) else None,
        skipped=dict(log.skipped),
        incomplete=dict(log.incomplete),
    )
