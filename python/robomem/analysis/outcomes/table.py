"""Tasks by outcome: :func:`group_outcomes` and its :class:`OutcomeTable`.

Every task of a task log (or episode of a store) is put in one group of its kind and
outcome, succeeded, recovered (with the classes caught) or failed (with the classes
that escaped); the groups are defined in ``docs/outcomes.md`` ("Outcome groups").
"""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

from robomem.analysis.outcomes.episodes import _no_outcome, episode_id, episode_outcome
from robomem.errors import UsageError
from robomem.model import Task, Trajectory

if TYPE_CHECKING:
    from robomem.io.knowrob import TaskLog

Status = Literal["succeeded", "recovered", "failed"]
_STATUSES: tuple[Status, ...] = ("succeeded", "recovered", "failed")


@dataclass(frozen=True)
class OutcomeGroup:
    """The tasks of one kind that ended one way.

    Attributes
    ----------
    kind : str
        The task kind (``taskContext``, else ``rdf:type``).
    status : {"succeeded", "recovered", "failed"}
        See ``docs/outcomes.md``.
    classes : tuple of str
        ``recovered``: the classes caught inside; ``failed``: the classes that escaped
        (empty when the log does not name one); ``succeeded``: empty. Sorted by name.
    task_ids : tuple of str
        In input order.
    """

    kind: str
    status: Status
    classes: tuple[str, ...]
    task_ids: tuple[str, ...]

    @property
    def count(self) -> int:
        """The number of tasks."""
        return len(self.task_ids)

    @property
    def description(self) -> str:
        """E.g. ``"failed: ObjectLost"``, ``"succeeded after recovering from X, Y"``."""
        names = ", ".join(self.classes)
        if self.status == "succeeded":
            return "succeeded"
        if self.status == "recovered":
            return f"succeeded after recovering from {names}"
        return f"failed: {names}" if names else "failed (no failure class logged)"

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values."""
        return {
            "kind": self.kind,
            "status": self.status,
            "classes": list(self.classes),
            "count": self.count,
            "task_ids": list(self.task_ids),
        }


@dataclass(frozen=True)
class OutcomeTable:
    """Tasks grouped by kind and outcome (:func:`group_outcomes`).

    Attributes
    ----------
    groups : tuple of OutcomeGroup
        Kinds by decreasing number of tasks (then by name); within a kind succeeded,
        recovered, failed, each by decreasing count, then by classes.
    ignored : mapping of str to int
        Episodes left out, by reason (trajectories without an outcome).
    """

    groups: tuple[OutcomeGroup, ...]
    ignored: Mapping[str, int] = field(default_factory=dict)

    def kinds(self) -> dict[str, dict[str, int]]:
        """Per kind, the number of tasks of each status and in all (``"tasks"``)."""
        out: dict[str, dict[str, int]] = {}
        for g in self.groups:
            counts = out.setdefault(g.kind, {"tasks": 0, **dict.fromkeys(_STATUSES, 0)})
            counts[g.status] += g.count
            counts["tasks"] += g.count
        return out

    def of(self, kind: str) -> list[OutcomeGroup]:
        """The groups of one kind (possibly none)."""
        return [g for g in self.groups if g.kind == kind]

    def failure_classes(self, kind: str | None = None) -> dict[str, dict[str, int]]:
        """Per failure class, how many tasks it failed (escaped) and how many recovered.

        A task with two classes counts for each. ``kind`` limits it to one kind.
        """
        out: dict[str, dict[str, int]] = {}
        for g in self.groups:
            if (kind is not None and g.kind != kind) or g.status == "succeeded":
                continue
            for name in g.classes:
                counts = out.setdefault(name, {"failed": 0, "recovered": 0})
                counts[g.status] += g.count
        return dict(sorted(out.items()))

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values: the groups, per-kind totals and the ignored counts."""
        return {
            "groups": [g.to_dict() for g in self.groups],
            "kinds": self.kinds(),
            "ignored": dict(self.ignored),
        }

    def render(self) -> str:
        """The table as plain text, one line a group."""
        if not self.groups:
            lines = ["no tasks"]
        else:
            width = max(9, *(len(g.kind) for g in self.groups))
            totals = self.kinds()
            lines = [f"{'task kind':<{width}}  {'tasks':>5}  outcome"]
            last = None
            for g in self.groups:
                if g.kind != last:
                    total = totals[g.kind]["tasks"]
                    lines.append(f"{g.kind:<{width}}  {total:>5}  (all)")
                    last = g.kind
                share = 100.0 * g.count / totals[g.kind]["tasks"]
                lines.append(f"{'':<{width}}  {g.count:>5}  {g.description} ({share:.0f} %)")
        for reason, count in sorted(self.ignored.items()):
            lines.append(f"ignored: {count} ({reason})")
        return "\n".join(lines)


def _task_verdict(task: Task) -> tuple[bool, tuple[str, ...], tuple[str, ...]] | None:
    outcome = task.outcome
    if outcome.succeeded is None:
        return None
    return outcome.succeeded, outcome.failures, outcome.escaped


def _task_kind(item: Task | Trajectory) -> str:
    if isinstance(item, Task):
        return item.context or item.type
    from robomem.learn import task_kind

    return task_kind(item) or "(no task kind)"


def group_outcomes(
    tasks: TaskLog | Task | Trajectory | Iterable[TaskLog | Task | Trajectory],
    *,
    kind: str | None = None,
) -> OutcomeTable:
    """Group tasks (or episodes) by kind and outcome; see ``docs/outcomes.md``.

    Parameters
    ----------
    tasks : TaskLog, Task, Trajectory or an iterable of them
        Task logs (:func:`robomem.io.knowrob.read_tasks`), tasks, or trajectories of an
        episode store (their ``meta``), mixed as you like.
    kind : str, optional
        Only tasks of this kind.

    Returns
    -------
    OutcomeTable

    Raises
    ------
    UsageError
        An item is none of these.

    Examples
    --------
    >>> from robomem.model import Outcome, Task
    >>> ok = Task("a", "CRAMAction", "GRASP", 0.0, 1.0, Outcome(True))
    >>> lost = Outcome(False, ("ObjectLost",), ("ObjectLost",))
    >>> bad = Task("b", "CRAMAction", "GRASP", 1.0, 2.0, lost)
    >>> print(group_outcomes([ok, bad]).render())
    task kind  tasks  outcome
    GRASP          2  (all)
                   1  succeeded (50 %)
                   1  failed: ObjectLost (50 %)
    """
    from robomem.io.knowrob import TaskLog

    items: Iterable[Any]
    items = [tasks] if isinstance(tasks, TaskLog | Task | Trajectory) else tasks
    buckets: dict[tuple[str, Status, tuple[str, ...]], list[str]] = defaultdict(list)
    ignored: Counter[str] = Counter()
    index = 0

    def add(item: Task | Trajectory) -> None:
        nonlocal index
        index += 1
        this_kind = _task_kind(item)
        if kind is not None and this_kind != kind:
            return
        if isinstance(item, Task):
            verdict: tuple[bool, tuple[str, ...], tuple[str, ...]] | None = _task_verdict(item)
            ident = item.id
        else:
            verdict = episode_outcome(item)
            ident = episode_id(item, index - 1)
        if verdict is None:
            ignored[_no_outcome(item)] += 1
            return
        succeeded, failures, escaped = verdict
        status: Status
        if not succeeded:
            status, classes = "failed", escaped
        elif failures:
            status, classes = "recovered", tuple(n for n in failures if n not in escaped)
        else:
            status, classes = "succeeded", ()
        buckets[(this_kind, status, tuple(sorted(classes)))].append(ident)

    for i, item in enumerate(items):
        if isinstance(item, TaskLog):
            for task in item.tasks:
                add(task)
        elif isinstance(item, Task | Trajectory):
            add(item)
        else:
            raise UsageError(
                f"item {i} is a {type(item).__name__}: expected a TaskLog, Task or Trajectory"
            )
    totals: Counter[str] = Counter()
    for (k, _, _), ids in buckets.items():
        totals[k] += len(ids)

    def order(entry: tuple[tuple[str, Status, tuple[str, ...]], list[str]]) -> tuple[Any, ...]:
        (k, status, classes), ids = entry
        return (-totals[k], k, _STATUSES.index(status), -len(ids), classes)

    groups = tuple(
        OutcomeGroup(k, status, classes, tuple(ids))
        for (k, status, classes), ids in sorted(buckets.items(), key=order)
    )
    return OutcomeTable(groups, dict(ignored))
