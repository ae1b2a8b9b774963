"""Successful and failed actions: outcomes by task kind, motion clusters and their success.

Two analyses, one on task logs alone and one on the trajectories of an episode store.

Outcome groups (:func:`group_outcomes`)
    Every task (or episode) is put in one group of its *task kind* (the
    ``taskContext``, e.g. ``GRASP``, else the ``rdf:type``; for trajectories
    :func:`robomem.learn.task_kind`):

    * ``succeeded``: succeeded, and no failure was raised or caught inside it;
    * ``recovered``: succeeded after recovering, with the classes of the failures
      caught inside it (:attr:`robomem.model.Outcome.recovered`);
    * ``failed``: failed, with the classes of the failures that escaped it
      (:attr:`robomem.model.Outcome.escaped`, the reason it failed). A failed task with
      no escaped class (``taskSuccess false`` in the log) is ``failed`` with no class.

    Groups are keyed by (kind, status, the set of classes), classes sorted by name.
    An episode's outcome comes from its ``meta``: ``"outcome"`` (``"succeeded"`` /
    ``"failed"``, a boolean, or a mapping with a boolean ``"succeeded"``),
    ``"failures"`` and ``"escaped"``. Stores written before ``"escaped"`` existed lack
    it: a failed episode then counts all its ``failures`` as escaped (an upper
    bound), a succeeded one all as recovered. Episodes without an outcome are counted
    in :attr:`OutcomeTable.ignored`, never dropped silently.

Motions and their outcomes (:func:`motion_outcomes`)
    The episodes of one task kind, moving frame and reference frame:

    1. *Did not move.* The *reach* of a trajectory is the largest distance of any of
       its points from its first point, ``max_i |p_i − p_0|``. An episode whose reach
       is below ``min_reach`` (default :data:`MIN_REACH` = 2 cm) did not move: a
       failure before any motion (``ObjectNotFound`` at perception), or a task whose
       arm stood still. These episodes form the group ``"none"``: their outcomes are
       reported, they are not clustered (their shape is a point, which would make a
       cluster of its own and say nothing about any motion). The reach is used rather
       than the path length because noise on a standing arm adds up along the path
       but not in the reach.
    2. *Motion clusters.* All the episodes that moved, succeeded or failed, are
       clustered by their DTW distances with the clusterer :func:`robomem.learn.learn`
       uses: :class:`~robomem.cluster.TrajectoryHDBSCAN` with ``min_cluster_size``
       (``clusterer="hdbscan"``, the default) or
       :class:`~robomem.cluster.TrajectoryDBSCAN` at
       :func:`~robomem.cluster.suggest_eps`. Clusters are labelled ``"1"``, ``"2"``
       … (counted from 1, as the KB's motions are, but they are other clusters: of
       every attempt that moved, not of the succeeded ones :func:`robomem.learn.learn`
       stores); HDBSCAN's noise is the group ``"noise"``. Each cluster gets its members'
       success rate with a Wilson interval, the escaped failure classes of its failed
       members, and its stereotype (:func:`robomem.average.stereotype`, ``method``)
       with its *radius*, the largest DTW distance of a member to the stereotype.
    3. *Shape.* ``shape="positions"`` compares the positions alone, as
       :func:`robomem.learn.learn` does. ``shape="pose"`` (the default when every moving
       episode has orientations) compares poses: each point is the 12 numbers
       ``(p, ℓ·vec(R))``, the position and the rotation matrix of the orientation
       (row by row, so ``q`` and ``−q`` agree) scaled by ``ℓ =
       orientation_scale`` (default :data:`ORIENTATION_SCALE` = 0.5 m). The local cost
       of DTW is then ``|Δp|² + ℓ² ‖R₁ − R₂‖²_F`` with ``‖R₁ − R₂‖²_F = 4 (1 − cos θ)``
       for a rotation ``θ`` between them: a rotation by ``θ`` weighs like a
       displacement of ``2√2 ℓ sin(θ/2) ≈ 0.71 θ`` metres. Why poses: how a gripper
       approaches an object shows in how it is turned more than in where it passes,
       which the object's place dominates. On 65 simulated GRASPs that moved (open
       scene, approaches ``above`` and ``side``), HDBSCAN's clusters against the
       strategies: positions ARI 0.03 (one cluster held 31 ``above`` and 19 ``side``),
       poses ARI 0.83 at ℓ = 0.5 and 1 m (every cluster of one strategy), 0.73 at
       0.25 m, 0.41 at 0.1 m.
    4. *Stereotypical bad motions.* The failed episodes that moved are clustered on
       their own, the same way except that HDBSCAN may find a single cluster
       (``allow_single_cluster``: failures are few and often of one shape, and without
       it HDBSCAN must split them or call them all noise), and each cluster is
       averaged into a stereotype
       (labelled ``"F1"``, ``"F2"`` …). Each is compared with the clusters of step 2
       by the DTW distance between stereotypes; the nearest one is named.
    5. *Comparison.* The overall rate is the success rate of the episodes that moved.
       A cluster is ``"below"`` when its whole interval lies below the overall rate
       (failure-prone), ``"above"`` when it lies wholly above it (reliable), and
       ``"within"`` otherwise (not distinguishable at this confidence).

    A new trajectory is assigned to a cluster (:meth:`MotionOutcomes.assign`): ``"none"``
    if its reach is below ``min_reach``; else, while the clustered episodes are at hand
    (the :class:`MotionOutcomes` that clustered them), the label of the nearest of them by
    DTW (of the same shape; ``"noise"`` when that is a noise episode or farther than
    :data:`ASSIGN_REACH` times its cluster's radius), which follows a
    cluster's extent where its average cannot (on 18 new simulated GRASPs, 4 of the 7
    ``above`` ones were nearer to a ``side`` stereotype than to their own, none to a
    ``side`` episode); from a saved model, which keeps the stereotypes alone
    (:func:`robomem.analysis.predict.evaluate`), the cluster whose stereotype is nearest,
    or ``"noise"`` when that distance is beyond
    :data:`ASSIGN_REACH` (2) times the cluster's radius. The radius is the farthest
    *member*; new motions of the same shape land a little beyond it (on 35 new simulated
    GRASPs, 6 of 17 ``above`` ones were beyond their cluster's radius, none beyond twice
    it), and a motion called noise loses its approach for the success model.

Wilson score interval (:func:`wilson_interval`)
    For ``k`` successes in ``n`` trials, ``p̂ = k / n`` and ``z`` the standard normal
    quantile ``Φ⁻¹(1 − α/2)`` of the confidence ``1 − α`` (1.959964 for 95 %)::

        centre = (p̂ + z² / (2n)) / (1 + z² / n)
        half   = z / (1 + z² / n) · sqrt(p̂ (1 − p̂) / n + z² / (4 n²))
        interval = [centre − half, centre + half]

    It stays inside ``[0, 1]`` and is not empty at ``k = 0`` or ``k = n``, unlike the
    normal (Wald) interval; for ``k = 0`` the lower bound is exactly 0, for ``k = n``
    the upper bound exactly 1.
"""

from __future__ import annotations

import math
import os
from collections import Counter, defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from statistics import NormalDist
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import numpy.typing as npt

from robomem.errors import UsageError
from robomem.model import Task, Trajectory

if TYPE_CHECKING:
    from robomem.average import Stereotype
    from robomem.io.knowrob import TaskLog

__all__ = [
    "MIN_REACH",
    "ORIENTATION_SCALE",
    "Episode",
    "EpisodeGroup",
    "FailureMotion",
    "MotionCluster",
    "MotionOutcomes",
    "MotionShapes",
    "OutcomeGroup",
    "OutcomeTable",
    "ShapeCluster",
    "SuccessRate",
    "assign_clusters",
    "collect_episodes",
    "describe_motion",
    "episode_id",
    "episode_outcome",
    "group_outcomes",
    "motion_clusters",
    "motion_outcomes",
    "pose_series",
    "reach",
    "success_rate",
    "wilson_interval",
]

FloatArray = npt.NDArray[np.float64]

#: Metres: an episode whose reach (largest distance from its first point) is below this
#: did not move.
MIN_REACH = 0.02

#: Metres: how much a rotation weighs against a displacement in ``shape="pose"``.
ORIENTATION_SCALE = 0.5

#: The label of the episodes that did not move, and of HDBSCAN's noise.
NONE = "none"
NOISE = "noise"

Status = Literal["succeeded", "recovered", "failed"]
Shape = Literal["pose", "positions"]
Clusterer = Literal["hdbscan", "dbscan"]
Verdict = Literal["below", "above", "within"]
_STATUSES: tuple[Status, ...] = ("succeeded", "recovered", "failed")


# --- the Wilson score interval -----------------------------------------------------------


def _check_count(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise UsageError(f"{name} must be an integer, not {value!r}")
    return int(value)


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of a success rate (formula in the module docstring).

    Parameters
    ----------
    successes : int
        ``0 ≤ successes ≤ n``.
    n : int
        Trials, at least 1.
    confidence : float
        In ``(0, 1)``; 0.95 by default.

    Returns
    -------
    (float, float)
        The lower and upper bound, ``0 ≤ low ≤ successes / n ≤ high ≤ 1``.

    Raises
    ------
    UsageError
        ``n < 1``, ``successes`` outside ``[0, n]``, or a confidence outside ``(0, 1)``.

    Examples
    --------
    >>> low, high = wilson_interval(8, 10)
    >>> round(low, 4), round(high, 4)
    (0.4902, 0.9433)
    """
    k = _check_count(successes, "successes")
    n = _check_count(n, "n")
    if n < 1:
        raise UsageError(f"a success rate needs at least one trial, got n = {n}")
    if not 0 <= k <= n:
        raise UsageError(f"successes must be in [0, n = {n}], got {k}")
    if isinstance(confidence, bool) or not (
        isinstance(confidence, float | int) and 0.0 < confidence < 1.0
    ):
        raise UsageError(f"confidence must be a number in (0, 1), not {confidence!r}")
    z = NormalDist().inv_cdf(1.0 - (1.0 - float(confidence)) / 2.0)
    p = k / n
    z2 = z * z
    denominator = 1.0 + z2 / n
    centre = (p + z2 / (2.0 * n)) / denominator
    half = z / denominator * math.sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n))
    low = 0.0 if k == 0 else max(0.0, centre - half)
    high = 1.0 if k == n else min(1.0, centre + half)
    return low, high


@dataclass(frozen=True)
class SuccessRate:
    """A success rate with its Wilson score interval.

    Attributes
    ----------
    successes, n : int
        Successes among ``n`` episodes (``n ≥ 1``).
    rate : float
        ``successes / n``.
    low, high : float
        The Wilson interval at ``confidence``.
    confidence : float
    """

    successes: int
    n: int
    rate: float
    low: float
    high: float
    confidence: float = 0.95

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values: every attribute."""
        return {
            "successes": self.successes,
            "n": self.n,
            "rate": self.rate,
            "low": self.low,
            "high": self.high,
            "confidence": self.confidence,
        }

    def __str__(self) -> str:
        percent = round(100 * self.confidence)
        return (
            f"{self.successes}/{self.n} = {self.rate:.2f} "
            f"[{self.low:.2f}, {self.high:.2f}] ({percent} %)"
        )


def success_rate(successes: int, n: int, confidence: float = 0.95) -> SuccessRate:
    """The :class:`SuccessRate` of ``successes`` in ``n`` (see :func:`wilson_interval`).

    Examples
    --------
    >>> str(success_rate(8, 10))
    '8/10 = 0.80 [0.49, 0.94] (95 %)'
    """
    low, high = wilson_interval(successes, n, confidence)
    return SuccessRate(int(successes), int(n), int(successes) / int(n), low, high, confidence)


# --- outcomes of episodes ----------------------------------------------------------------


def episode_id(trajectory: Trajectory, index: int) -> str:
    """``meta["task_id"]`` when it is a non-empty string, else ``"#<index>"``."""
    value = trajectory.meta.get("task_id")
    return value if isinstance(value, str) and value else f"#{index}"


def _strings(value: Any) -> tuple[str, ...] | None:
    if isinstance(value, list | tuple) and all(isinstance(v, str) for v in value):
        return tuple(dict.fromkeys(value))
    return None


def episode_outcome(
    trajectory: Trajectory,
) -> tuple[bool, tuple[str, ...], tuple[str, ...]] | None:
    """The outcome an episode's ``meta`` records, as the module docstring reads it.

    Returns
    -------
    (succeeded, failures, escaped) or None
        None when the meta records no outcome. ``escaped`` is empty for a success.
    """
    meta = trajectory.meta
    raw = meta.get("outcome")
    inner: Mapping[str, Any] = raw if isinstance(raw, Mapping) else {}
    if raw == "succeeded" or raw is True:
        succeeded = True
    elif raw == "failed" or raw is False:
        succeeded = False
    elif isinstance(inner.get("succeeded"), bool):
        succeeded = bool(inner["succeeded"])
    else:
        return None
    failures = _strings(meta.get("failures", inner.get("failures", ()))) or ()
    escaped_raw = meta.get("escaped", inner.get("escaped"))
    escaped = _strings(escaped_raw)
    if succeeded:
        return True, failures, ()
    if escaped is None:  # a store from before "escaped": an upper bound
        escaped = failures
    return False, tuple(dict.fromkeys((*failures, *escaped))), escaped


@dataclass(frozen=True)
class OutcomeGroup:
    """The tasks of one kind that ended one way.

    Attributes
    ----------
    kind : str
        The task kind (``taskContext``, else ``rdf:type``).
    status : {"succeeded", "recovered", "failed"}
        See the module docstring.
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


def _no_outcome(item: Task | Trajectory) -> str:
    """Why an item without a known outcome is left out."""
    if isinstance(item, Task) or item.meta.get("outcome") == "unknown":
        return "outcome unknown"
    return "no outcome in meta"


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
    """Group tasks (or episodes) by kind and outcome; see the module docstring.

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


# --- motion clusters with outcomes -------------------------------------------------------


def reach(trajectory: Trajectory) -> float:
    """The largest distance (m) of a point from the first point: ``max_i |p_i − p_0|``."""
    if len(trajectory) < 2:
        return 0.0
    p = trajectory.positions
    return float(np.max(np.linalg.norm(p - p[0], axis=1)))


def pose_series(
    positions: npt.ArrayLike,
    orientations: npt.ArrayLike | None,
    shape: Shape = "pose",
    orientation_scale: float = ORIENTATION_SCALE,
) -> FloatArray:
    """The series DTW compares for a motion (``shape`` in the module docstring).

    Parameters
    ----------
    positions : array_like of shape (n, 3)
    orientations : array_like of shape (n, 4) or None
        Unit quaternions ``(x, y, z, w)``; needed for ``shape="pose"``.
    shape : {"pose", "positions"}
    orientation_scale : float
        ``ℓ`` in metres.

    Returns
    -------
    ndarray of shape (n, 12) for "pose", (n, 3) for "positions"
        Positions first, then ``ℓ`` times the rotation matrices row by row.

    Examples
    --------
    >>> pose_series([[1.0, 2.0, 3.0]], [[0.0, 0.0, 0.0, 1.0]], "pose", 0.5).tolist()
    [[1.0, 2.0, 3.0, 0.5, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.5]]
    """
    p = np.asarray(positions, dtype=np.float64)
    if shape == "positions":
        return p
    if orientations is None:
        raise UsageError("shape='pose' needs orientations; use shape='positions'")
    q = np.asarray(orientations, dtype=np.float64)
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    rot = np.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
            2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
            2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
        ],
        axis=1,
    )  # fmt: skip
    return np.hstack([p, orientation_scale * rot])


def _series_of(t: Trajectory | Stereotype, shape: Shape, scale: float) -> FloatArray:
    return pose_series(t.positions, t.orientations, shape, scale)


@dataclass(frozen=True)
class MotionCluster:
    """A cluster of motions (or the noise, or the episodes that did not move).

    Attributes
    ----------
    label : str
        ``"1"``, ``"2"`` …, ``"noise"`` or ``"none"`` (did not move).
    member_ids : tuple of str
        Its episodes, in input order.
    rate : SuccessRate
        Its members' success rate.
    failures : mapping of str to int
        Per escaped failure class, how many failed members it failed (``""``: a failed
        member with no class logged), by decreasing count.
    verdict : {"below", "above", "within"}
        Its interval against the overall rate (module docstring). ``"within"`` for
        ``"none"``, which is not compared.
    stereotype : Stereotype or None
        The average of its members (None for ``"noise"`` and ``"none"``).
    radius : float
        The largest DTW distance of a member to the stereotype (0 without one).
    reach : float
        The members' median reach in metres.
    """

    label: str
    member_ids: tuple[str, ...]
    rate: SuccessRate
    failures: Mapping[str, int]
    verdict: Verdict
    stereotype: Stereotype | None = None
    radius: float = 0.0
    reach: float = 0.0

    @property
    def description(self) -> str:
        """Its shape in words: path, duration and net motion of the stereotype."""
        if self.label == NONE:
            return f"did not move (reach below the threshold; median {self.reach:.3f} m)"
        if self.stereotype is None:
            return f"no common shape (median reach {self.reach:.2f} m)"
        return describe_motion(self.stereotype.positions, self.stereotype.duration)

    def to_dict(self, *, stereotypes: bool = False) -> dict[str, Any]:
        """Plain JSON values; the full stereotype only with ``stereotypes=True``."""
        out: dict[str, Any] = {
            "label": self.label,
            "members": len(self.member_ids),
            "member_ids": list(self.member_ids),
            "rate": self.rate.to_dict(),
            "failures": dict(self.failures),
            "verdict": self.verdict,
            "description": self.description,
            "radius": self.radius,
            "reach": self.reach,
        }
        if stereotypes:
            out["stereotype"] = None if self.stereotype is None else self.stereotype.to_dict()
        return out


@dataclass(frozen=True)
class FailureMotion:
    """A stereotypical bad motion: a cluster of failed attempts, averaged.

    Attributes
    ----------
    label : str
        ``"F1"``, ``"F2"`` ….
    member_ids : tuple of str
    failures : mapping of str to int
        Per escaped class, how many of its members it failed.
    stereotype : Stereotype
    distances : mapping of str to float
        DTW distance from its stereotype to each motion cluster's stereotype.
    """

    label: str
    member_ids: tuple[str, ...]
    failures: Mapping[str, int]
    stereotype: Stereotype
    distances: Mapping[str, float]

    @property
    def nearest(self) -> str | None:
        """The label of the motion cluster whose stereotype is nearest, or None."""
        if not self.distances:
            return None
        return min(self.distances, key=lambda k: (self.distances[k], k))

    @property
    def description(self) -> str:
        """Its shape in words."""
        return describe_motion(self.stereotype.positions, self.stereotype.duration)

    def to_dict(self, *, stereotypes: bool = False) -> dict[str, Any]:
        """Plain JSON values; the full stereotype only with ``stereotypes=True``."""
        out: dict[str, Any] = {
            "label": self.label,
            "members": len(self.member_ids),
            "member_ids": list(self.member_ids),
            "failures": dict(self.failures),
            "description": self.description,
            "nearest": self.nearest,
            "distances": dict(self.distances),
        }
        if stereotypes:
            out["stereotype"] = self.stereotype.to_dict()
        return out


def describe_motion(positions: FloatArray, duration: float) -> str:
    """A motion in words: ``"path 0.52 m in 3.1 s, net (+0.31, −0.05, −0.20) m"``.

    Parameters
    ----------
    positions : ndarray of shape (n, 3)
    duration : float
        Seconds.
    """
    p = np.asarray(positions, dtype=np.float64)
    path = float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(p) > 1 else 0.0
    net = p[-1] - p[0]
    parts = ", ".join(f"{v:+.2f}" for v in net)
    return f"path {path:.2f} m in {duration:.1f} s, net ({parts}) m"


@dataclass(frozen=True)
class MotionOutcomes:
    """Motion clusters of one task kind with their outcomes (:func:`motion_outcomes`).

    Attributes
    ----------
    task, frame, reference : str
        The group's key.
    clusters : tuple of MotionCluster
        ``"1"``, ``"2"`` … in label order, then ``"noise"`` if any episode is noise.
    did_not_move : MotionCluster or None
        The ``"none"`` group, if any episode did not move.
    overall : SuccessRate or None
        The success rate of the episodes that moved (None if none did).
    total : SuccessRate or None
        The success rate of all the episodes.
    failure_motions : tuple of FailureMotion
        The stereotypical bad motions.
    failure_noise : tuple of str
        Failed episodes that moved but fell in no failure cluster.
    labels : mapping of str to str
        Episode id → its cluster label (``"none"`` for those that did not move).
    skipped : str or None
        Why the moving episodes were not clustered (too few), or None.
    failures_skipped : str or None
        Why the failed attempts were not clustered, or None.
    ignored : mapping of str to int
        Episodes left out, by reason (no outcome, another task kind or frame).
    min_reach, clusterer, min_cluster_size, method, confidence, shape, orientation_scale :
        The parameters.
    """

    task: str
    frame: str
    reference: str
    clusters: tuple[MotionCluster, ...]
    did_not_move: MotionCluster | None
    overall: SuccessRate | None
    total: SuccessRate | None
    failure_motions: tuple[FailureMotion, ...]
    failure_noise: tuple[str, ...]
    labels: Mapping[str, str]
    skipped: str | None
    failures_skipped: str | None
    ignored: Mapping[str, int]
    min_reach: float
    clusterer: str
    min_cluster_size: int
    method: str
    confidence: float
    shape: Shape = "positions"
    orientation_scale: float = ORIENTATION_SCALE
    members: tuple[tuple[str, FloatArray], ...] = field(default=(), repr=False, compare=False)

    def cluster(self, label: str) -> MotionCluster:
        """The cluster (or ``"noise"``, ``"none"``) of that label; UsageError naming the
        known labels otherwise."""
        for c in (*self.clusters, *([self.did_not_move] if self.did_not_move else [])):
            if c.label == label:
                return c
        known = [c.label for c in self.clusters] + ([NONE] if self.did_not_move else [])
        raise UsageError(f"no motion cluster {label!r}; known: {', '.join(known) or 'none'}")

    def by_rate(self) -> list[MotionCluster]:
        """The clusters (noise included), lowest success rate first (ties by label)."""
        return sorted(self.clusters, key=lambda c: (c.rate.rate, c.label))

    def failure_prone(self) -> list[MotionCluster]:
        """The clusters whose interval lies wholly below the overall rate, lowest first."""
        return [c for c in self.by_rate() if c.verdict == "below"]

    def assign(self, trajectories: Sequence[Trajectory]) -> list[str]:
        """The cluster label of each new trajectory (rule in the module docstring)."""
        if self.members:
            return self._nearest_member(trajectories)
        refs = [
            (c.label, _series_of(c.stereotype, self.shape, self.orientation_scale), c.radius)
            for c in self.clusters
            if c.stereotype is not None
        ]
        series = [_series_of(t, self.shape, self.orientation_scale) for t in trajectories]
        return assign_clusters(series, refs, min_reach=self.min_reach)

    def _nearest_member(self, trajectories: Sequence[Trajectory]) -> list[str]:
        from robomem.metrics import cdist_dtw

        series = [_series_of(t, self.shape, self.orientation_scale) for t in trajectories]
        out = [NONE] * len(series)
        moving = [i for i, t in enumerate(trajectories) if reach(t) >= self.min_reach]
        radius = {c.label: c.radius for c in self.clusters if c.stereotype is not None}
        if moving:
            distances = cdist_dtw([series[i] for i in moving], [m[1] for m in self.members])
            for row, i in enumerate(moving):
                j = int(np.argmin(distances[row]))
                label = self.members[j][0]
                near = label in radius and distances[row, j] <= ASSIGN_REACH * radius[label]
                out[i] = label if near else NOISE
        return out

    def comparison(self) -> list[str]:
        """The comparison of failing and succeeding clusters, as sentences."""
        lines: list[str] = []
        if self.overall is None:
            return ["no episode moved: there are no motions to compare"]
        lines.append(f"overall success rate of the motions: {self.overall}")
        for verdict, words in (
            ("below", "failure-prone (interval below the overall rate)"),
            ("above", "reliable (interval above the overall rate)"),
            ("within", "not distinguishable from the overall rate"),
        ):
            chosen = [c for c in self.by_rate() if c.verdict == verdict]
            for c in chosen:
                why = _failure_text(c.failures)
                lines.append(
                    f"{_name(c.label)}: {words}: {c.rate}; {c.description}"
                    + (f"; failures: {why}" if why else "")
                )
        for f in self.failure_motions:
            nearest = f.nearest
            if nearest is None:
                lines.append(f"bad motion {f.label} ({len(f.member_ids)} failures): no cluster")
                continue
            c = self.cluster(nearest)
            lines.append(
                f"bad motion {f.label} ({len(f.member_ids)} failures: "
                f"{_failure_text(f.failures)}) is nearest to cluster {nearest} "
                f"(DTW {f.distances[nearest]:.3g}; success {c.rate.rate:.2f}, {c.verdict})"
            )
        if self.did_not_move is not None:
            d = self.did_not_move
            lines.append(
                f"did not move: {len(d.member_ids)} episodes, {d.rate}"
                + (f"; failures: {_failure_text(d.failures)}" if d.failures else "")
            )
        return lines

    def to_dict(self, *, stereotypes: bool = False) -> dict[str, Any]:
        """Plain JSON values; full stereotypes only with ``stereotypes=True``."""
        return {
            "task": self.task,
            "frame": self.frame,
            "reference": self.reference,
            "overall": None if self.overall is None else self.overall.to_dict(),
            "total": None if self.total is None else self.total.to_dict(),
            "clusters": [c.to_dict(stereotypes=stereotypes) for c in self.clusters],
            "did_not_move": (None if self.did_not_move is None else self.did_not_move.to_dict()),
            "failure_motions": [f.to_dict(stereotypes=stereotypes) for f in self.failure_motions],
            "failure_noise": list(self.failure_noise),
            "labels": dict(self.labels),
            "skipped": self.skipped,
            "failures_skipped": self.failures_skipped,
            "ignored": dict(self.ignored),
            "comparison": self.comparison(),
            "params": {
                "min_reach": self.min_reach,
                "clusterer": self.clusterer,
                "min_cluster_size": self.min_cluster_size,
                "method": self.method,
                "confidence": self.confidence,
                "shape": self.shape,
                "orientation_scale": self.orientation_scale,
            },
        }

    def render(self) -> str:
        """The clusters, the bad motions and the comparison as plain text."""
        head = f"{self.task}: {self.frame} in {self.reference}"
        lines = [head, "=" * len(head)]
        lines.append(
            "motion clusters: every attempt that moved, succeeded or failed, clustered by "
            "shape (numbered from 1; not the KB's motions, which are of the succeeded alone)"
        )
        rows = [*self.clusters, *([self.did_not_move] if self.did_not_move else [])]
        lines.append(f"{'cluster':<8} {'episodes':>8}  {'success [95 % interval]':<24} failures")
        for c in rows:
            interval = f"{c.rate.rate:.2f} [{c.rate.low:.2f}, {c.rate.high:.2f}]"
            lines.append(
                f"{c.label:<8} {len(c.member_ids):>8}  {interval:<24} "
                f"{_failure_text(c.failures) or '-'}"
            )
            lines.append(f"{'':<8} {'':>8}  {c.description}")
        if self.skipped:
            lines.append(f"not clustered: {self.skipped}")
        lines.append("")
        lines.append("stereotypical bad motions")
        if self.failure_motions:
            lines.extend(
                f"{f.label}: {len(f.member_ids)} failures ({_failure_text(f.failures)}); "
                f"{f.description}; nearest cluster {f.nearest}"
                for f in self.failure_motions
            )
        else:
            lines.append(f"none ({self.failures_skipped or 'no failure cluster found'})")
        if self.failure_noise:
            lines.append(f"failed attempts in no failure cluster: {len(self.failure_noise)}")
        lines.append("")
        lines.append("comparison")
        lines.extend(self.comparison())
        for reason, count in sorted(self.ignored.items()):
            lines.append(f"ignored: {count} ({reason})")
        return "\n".join(lines)


def _name(label: str) -> str:
    return "the noise (in no cluster)" if label == NOISE else f"cluster {label}"


def _failure_text(failures: Mapping[str, int]) -> str:
    return ", ".join(f"{name or 'no class logged'} {count}" for name, count in failures.items())


def _count_failures(escaped: Iterable[tuple[str, ...]]) -> dict[str, int]:
    counts: Counter[str] = Counter()
    for classes in escaped:
        for name in classes or ("",):
            counts[name] += 1
    return dict(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


def _labels(
    members: Sequence[FloatArray],
    clusterer: Clusterer,
    min_cluster_size: int,
    *,
    single: bool = False,
) -> npt.NDArray[np.int64]:
    # The clusterers robomem.learn.learn uses; ``single`` lets HDBSCAN find one cluster.
    from robomem.cluster import TrajectoryDBSCAN, TrajectoryHDBSCAN, suggest_eps

    if clusterer == "hdbscan":
        fitted = TrajectoryHDBSCAN(
            min_cluster_size=min_cluster_size, allow_single_cluster=single
        ).fit(members)
    else:
        eps = suggest_eps(members, min_samples=min_cluster_size)
        fitted = TrajectoryDBSCAN(eps=eps, min_samples=min_cluster_size).fit(members)
    return np.asarray(fitted.labels_, dtype=np.int64)


#: A new motion belongs to its nearest cluster within this many times the cluster's radius.
ASSIGN_REACH = 2.0


def assign_clusters(
    series: Sequence[npt.ArrayLike],
    clusters: Sequence[tuple[str, npt.ArrayLike, float]],
    *,
    min_reach: float = MIN_REACH,
) -> list[str]:
    """Assign motions to clusters by their stereotypes (rule in the module docstring).

    Parameters
    ----------
    series : sequence of array_like of shape (n_i, d)
        The motions as :func:`pose_series` makes them (positions in the first three
        columns).
    clusters : sequence of (label, series of shape (m_j, d), radius)
        The clusters' stereotypes, made the same way, and radii.
    min_reach : float
        Metres; a motion of smaller reach is ``"none"``.

    Returns
    -------
    list of str
        A label, ``"noise"`` or ``"none"`` per motion.
    """
    from robomem.metrics import cdist_dtw

    arrays = [np.asarray(s, dtype=np.float64) for s in series]
    out = [NONE] * len(arrays)
    moving = [
        i
        for i, a in enumerate(arrays)
        if len(a) > 1 and float(np.max(np.linalg.norm(a[:, :3] - a[0, :3], axis=1))) >= min_reach
    ]
    if not moving:
        return out
    if not clusters:
        for i in moving:
            out[i] = NOISE
        return out
    distances = cdist_dtw([arrays[i] for i in moving], [np.asarray(c[1]) for c in clusters])
    for row, i in enumerate(moving):
        j = int(np.argmin(distances[row]))
        label, _, radius = clusters[j]
        out[i] = label if distances[row, j] <= ASSIGN_REACH * radius else NOISE
    return out


def _select(
    episodes: str | os.PathLike[str] | Iterable[Trajectory],
    task: str | None,
    frame: str | None,
    reference: str | None,
) -> tuple[tuple[str, str, str], list[Trajectory], Counter[str]]:
    """The one group of (kind, frame, reference) to analyse, and what was left out."""
    from robomem.learn import group_episodes

    groups, left_out = group_episodes(episodes, task=task, frame=frame, reference=reference)
    ignored: Counter[str] = Counter(left_out)
    if not groups:
        wanted = ", ".join(
            f"{name} {value!r}"
            for name, value in (("task", task), ("frame", frame), ("reference", reference))
            if value is not None
        )
        raise UsageError("no episodes" + (f" of {wanted}" if wanted else ""))
    if len(groups) > 1:
        found = "; ".join(
            f"task {k!r}, frame {f!r}, reference {r!r} ({len(v)} episodes)"
            for (k, f, r), v in sorted(groups.items())
        )
        raise UsageError(
            f"the episodes are of {len(groups)} groups ({found}): choose one with task=, "
            "frame= and reference="
        )
    ((key, members),) = groups.items()
    return key, members, ignored


@dataclass(frozen=True)
class Episode:
    """One episode with its outcome, as :func:`collect_episodes` reads it.

    Attributes
    ----------
    id : str
        :func:`episode_id` (``"#<index>"`` counts within the group).
    trajectory : Trajectory
    succeeded : bool
    failures, escaped : tuple of str
        As :func:`episode_outcome` reads them.
    """

    id: str
    trajectory: Trajectory
    succeeded: bool
    failures: tuple[str, ...]
    escaped: tuple[str, ...]


@dataclass(frozen=True)
class EpisodeGroup:
    """The episodes of one (task kind, frame, reference) that record an outcome.

    Attributes
    ----------
    task, frame, reference : str
    episodes : tuple of Episode
        In input order.
    ignored : mapping of str to int
        Episodes left out, by reason.
    """

    task: str
    frame: str
    reference: str
    episodes: tuple[Episode, ...]
    ignored: Mapping[str, int]


def collect_episodes(
    episodes: str | os.PathLike[str] | Iterable[Trajectory],
    *,
    task: str | None = None,
    frame: str | None = None,
    reference: str | None = None,
) -> EpisodeGroup:
    """The episodes of one group, with their outcomes and unique ids.

    Parameters
    ----------
    episodes : path-like or iterable of Trajectory
        An episode store folder, or trajectories; after the filters they must be of
        one (task kind, frame, reference).
    task, frame, reference : str, optional
        Filters.

    Returns
    -------
    EpisodeGroup
        Episodes without an outcome, or of other kinds and frames, are counted in
        ``ignored``.

    Raises
    ------
    UsageError
        No episodes, several groups (named with their sizes), an id seen twice, or
        no episode with an outcome.
    """
    (kind, fr, ref), members, ignored = _select(episodes, task, frame, reference)
    out: list[Episode] = []
    seen: set[str] = set()
    for i, traj in enumerate(members):
        verdict = episode_outcome(traj)
        if verdict is None:
            ignored[_no_outcome(traj)] += 1
            continue
        ident = episode_id(traj, i)
        if ident in seen:
            raise UsageError(
                f"episode id {ident!r} appears twice (was the same log ingested twice?)"
            )
        seen.add(ident)
        out.append(Episode(ident, traj, *verdict))
    if not out:
        left = "; ".join(f"{n} {why}" for why, n in sorted(ignored.items()))
        raise UsageError(
            f"no episode of {kind!r} records an outcome (meta['outcome'])"
            + (f" ({left})" if left else "")
            + ": motion_clusters() clusters them by shape alone"
        )
    return EpisodeGroup(kind, fr, ref, tuple(out), dict(ignored))


def _check_shape_params(
    clusterer: object,
    min_cluster_size: object,
    min_reach: object,
    shape: object,
    orientation_scale: object,
) -> None:
    from robomem.learn import check_clustering

    check_clustering(clusterer, min_cluster_size)
    if not (isinstance(min_reach, float | int) and math.isfinite(min_reach) and min_reach >= 0):
        raise UsageError(f"min_reach must be a number >= 0 (metres), not {min_reach!r}")
    if shape not in (None, "pose", "positions"):
        raise UsageError(f"shape must be 'pose' or 'positions', not {shape!r}")
    if isinstance(orientation_scale, bool) or not (
        isinstance(orientation_scale, float | int)
        and math.isfinite(orientation_scale)
        and orientation_scale > 0
    ):
        raise UsageError(
            f"orientation_scale must be a number > 0 (metres), not {orientation_scale!r}"
        )


@dataclass(frozen=True)
class _Shapes:
    """Steps 1 to 3 of the module docstring, on episodes by index."""

    shape: Shape
    series: dict[int, FloatArray]
    reaches: list[float]
    moved: list[int]
    still: list[int]
    clusters: list[tuple[int, list[int], Stereotype, float]]  # label, members, average, radius
    noise: list[int]
    skipped: str | None


def _shape_clusters(
    kept: Sequence[Trajectory],
    ids: Sequence[str],
    min_reach: float,
    clusterer: Clusterer,
    min_cluster_size: int,
    method: Literal["union", "stretch", "dba", "warp", "curve"],
    shape: Shape | None,
    orientation_scale: float,
) -> _Shapes:
    from robomem.average import stereotype
    from robomem.metrics import dtw

    reaches = [reach(t) for t in kept]
    moved = [i for i, r in enumerate(reaches) if r >= min_reach]
    still = [i for i, r in enumerate(reaches) if r < min_reach]
    use: Shape
    if shape is None:
        use = "pose" if all(kept[i].orientations is not None for i in moved) else "positions"
    else:
        use = shape
        lacking = [ids[i] for i in moved if kept[i].orientations is None]
        if use == "pose" and lacking:
            raise UsageError(
                f"shape='pose' needs orientations; {len(lacking)} episodes have none "
                f"(e.g. {lacking[0]!r}): use shape='positions'"
            )
    series = {i: _series_of(kept[i], use, orientation_scale) for i in moved}
    skipped: str | None = None
    if len(moved) < min_cluster_size:
        skipped = f"{len(moved)} moving episodes, fewer than min_cluster_size {min_cluster_size}"
        raw = np.full(len(moved), -1, dtype=np.int64)
    else:
        raw = _labels([series[i] for i in moved], clusterer, min_cluster_size)
    clusters: list[tuple[int, list[int], Stereotype, float]] = []
    for label in sorted({int(k) for k in raw.tolist() if k >= 0}):
        chosen = [moved[j] for j, k in enumerate(raw.tolist()) if k == label]
        st = stereotype([kept[i] for i in chosen], method)
        centre = _series_of(st, use, orientation_scale)
        radius = max(dtw(series[i], centre) for i in chosen)
        clusters.append((label, chosen, st, float(radius)))
    noise = [moved[j] for j, k in enumerate(raw.tolist()) if k < 0]
    return _Shapes(use, series, reaches, moved, still, clusters, noise, skipped)


def motion_outcomes(
    episodes: str | os.PathLike[str] | Iterable[Trajectory],
    *,
    task: str | None = None,
    frame: str | None = None,
    reference: str | None = None,
    min_reach: float = MIN_REACH,
    clusterer: Clusterer = "hdbscan",
    min_cluster_size: int = 3,
    method: Literal["union", "stretch", "dba", "warp", "curve"] = "warp",
    confidence: float = 0.95,
    shape: Shape | None = None,
    orientation_scale: float = ORIENTATION_SCALE,
) -> MotionOutcomes:
    """Cluster the motions of one task kind and relate the clusters to outcomes.

    The steps and definitions are in the module docstring.

    Parameters
    ----------
    episodes : path-like or iterable of Trajectory
        An episode store folder, or trajectories. After the filters below they must be
        of one (task kind, frame, reference).
    task, frame, reference : str, optional
        Only episodes of this task kind, moving frame, reference frame.
    min_reach : float
        Metres; an episode of smaller reach did not move (default :data:`MIN_REACH`).
    clusterer : {"hdbscan", "dbscan"}
        As :func:`robomem.learn.learn`.
    min_cluster_size : int
        At least 2; fewer episodes than this are not clustered.
    method : {"union", "stretch", "dba", "warp", "curve"}
        How clusters are averaged (:func:`robomem.average.stereotype`). By default
        ``"warp"``, the method the figures of ``docs/benchmarks.md`` for this analysis
        were measured with (the library's default is now ``"curve"``).
    confidence : float
        Of the Wilson intervals.
    shape : {"pose", "positions"}, optional
        What DTW compares (module docstring); by default ``"pose"`` when every
        episode that moved has orientations, else ``"positions"``.
    orientation_scale : float
        ``ℓ`` of ``shape="pose"``, metres (> 0).

    Returns
    -------
    MotionOutcomes

    Raises
    ------
    UsageError
        No episodes, episodes of several groups, repeated episode ids, bad parameters,
        ``shape="pose"`` for episodes without orientations.
    """
    from robomem.average import stereotype
    from robomem.metrics import cdist_dtw

    _check_shape_params(clusterer, min_cluster_size, min_reach, shape, orientation_scale)
    wilson_interval(1, 1, confidence)  # validates the confidence
    group = collect_episodes(episodes, task=task, frame=frame, reference=reference)
    kind, fr, ref = group.task, group.frame, group.reference
    ignored = Counter(group.ignored)
    ids = [e.id for e in group.episodes]
    verdicts = [(e.succeeded, e.failures, e.escaped) for e in group.episodes]
    kept = [e.trajectory for e in group.episodes]

    def rate_of(indices: Sequence[int]) -> SuccessRate:
        return success_rate(sum(verdicts[i][0] for i in indices), len(indices), confidence)

    def failures_of(indices: Sequence[int]) -> dict[str, int]:
        return _count_failures(verdicts[i][2] for i in indices if not verdicts[i][0])

    shapes = _shape_clusters(
        kept, ids, min_reach, clusterer, min_cluster_size, method, shape, orientation_scale
    )
    use, series, reaches, moved, still = (
        shapes.shape,
        shapes.series,
        shapes.reaches,
        shapes.moved,
        shapes.still,
    )
    labels: dict[str, str] = {ids[i]: NONE for i in still}
    overall = rate_of(moved) if moved else None
    total = rate_of(range(len(kept)))

    def verdict_of(rate: SuccessRate) -> Verdict:
        if overall is None:
            return "within"
        if rate.high < overall.rate:
            return "below"
        if rate.low > overall.rate:
            return "above"
        return "within"

    def median_reach(indices: Sequence[int]) -> float:
        return float(np.median([reaches[i] for i in indices])) if indices else 0.0

    skipped = shapes.skipped
    clusters: list[MotionCluster] = []
    for label, chosen, st, radius in shapes.clusters:
        rate = rate_of(chosen)
        name = str(label + 1)  # counted from 1, as the KB's motions
        clusters.append(
            MotionCluster(
                name,
                tuple(ids[i] for i in chosen),
                rate,
                failures_of(chosen),
                verdict_of(rate),
                st,
                radius,
                median_reach(chosen),
            )
        )
        for i in chosen:
            labels[ids[i]] = name
    noise = shapes.noise
    if noise:
        rate = rate_of(noise)
        clusters.append(
            MotionCluster(
                NOISE,
                tuple(ids[i] for i in noise),
                rate,
                failures_of(noise),
                verdict_of(rate),
                reach=median_reach(noise),
            )
        )
        for i in noise:
            labels[ids[i]] = NOISE
    did_not_move = None
    if still:
        did_not_move = MotionCluster(
            NONE,
            tuple(ids[i] for i in still),
            rate_of(still),
            failures_of(still),
            "within",
            reach=median_reach(still),
        )

    # The failed attempts that moved, clustered and averaged on their own.
    failed = [i for i in moved if not verdicts[i][0]]
    failure_motions: list[FailureMotion] = []
    failures_skipped: str | None = None
    failure_noise: list[str] = []
    if len(failed) < min_cluster_size:
        failures_skipped = (
            f"{len(failed)} failed attempts that moved, fewer than min_cluster_size "
            f"{min_cluster_size}"
        )
        failure_noise = [ids[i] for i in failed]
    else:
        flabels = _labels(
            [series[i] for i in failed], clusterer, min_cluster_size, single=True
        ).tolist()
        refs = [c for c in clusters if c.stereotype is not None]
        for n, label in enumerate(sorted({int(k) for k in flabels if k >= 0})):
            chosen = [failed[j] for j, k in enumerate(flabels) if k == label]
            st = stereotype([kept[i] for i in chosen], method)
            distances: dict[str, float] = {}
            if refs:
                row = cdist_dtw(
                    [_series_of(st, use, orientation_scale)],
                    [
                        _series_of(c.stereotype, use, orientation_scale)
                        for c in refs
                        if c.stereotype
                    ],
                )[0]
                distances = {c.label: float(d) for c, d in zip(refs, row, strict=True)}
            failure_motions.append(
                FailureMotion(
                    f"F{n + 1}", tuple(ids[i] for i in chosen), failures_of(chosen), st, distances
                )
            )
        failure_noise = [ids[failed[j]] for j, k in enumerate(flabels) if k < 0]
        if not failure_motions:
            failures_skipped = "the clusterer found no cluster among the failed attempts"

    return MotionOutcomes(
        task=kind,
        frame=fr,
        reference=ref,
        clusters=tuple(clusters),
        did_not_move=did_not_move,
        overall=overall,
        total=total,
        failure_motions=tuple(failure_motions),
        failure_noise=tuple(failure_noise),
        labels={ident: labels[ident] for ident in ids},
        skipped=skipped,
        failures_skipped=failures_skipped,
        ignored=dict(ignored),
        min_reach=float(min_reach),
        clusterer=clusterer,
        min_cluster_size=min_cluster_size,
        method=method,
        confidence=float(confidence),
        shape=use,
        orientation_scale=float(orientation_scale),
        members=tuple((labels[ids[i]], series[i]) for i in moved),
    )


@dataclass(frozen=True)
class ShapeCluster:
    """A cluster of motions by shape alone (:func:`motion_clusters`).

    Attributes
    ----------
    label : str
        ``"0"``, ``"1"`` …, ``"noise"`` or ``"none"`` (did not move).
    member_ids : tuple of str
        Its episodes, in input order.
    stereotype : Stereotype or None
        The average of its members (None for ``"noise"`` and ``"none"``).
    radius : float
        The largest DTW distance of a member to the stereotype (0 without one).
    reach : float
        The members' median reach in metres.
    """

    label: str
    member_ids: tuple[str, ...]
    stereotype: Stereotype | None = None
    radius: float = 0.0
    reach: float = 0.0

    @property
    def description(self) -> str:
        """Its shape in words, as :attr:`MotionCluster.description`."""
        if self.label == NONE:
            return f"did not move (reach below the threshold; median {self.reach:.3f} m)"
        if self.stereotype is None:
            return f"no common shape (median reach {self.reach:.2f} m)"
        return describe_motion(self.stereotype.positions, self.stereotype.duration)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values (the stereotype described, not listed)."""
        return {
            "label": self.label,
            "members": len(self.member_ids),
            "member_ids": list(self.member_ids),
            "description": self.description,
            "radius": self.radius,
            "reach": self.reach,
        }


@dataclass(frozen=True)
class MotionShapes:
    """The motion clusters of one task kind by shape, without outcomes
    (:func:`motion_clusters`).

    Attributes
    ----------
    task, frame, reference : str
        The group's key.
    clusters : tuple of ShapeCluster
        ``"1"``, ``"2"`` … in label order (as :func:`motion_outcomes` numbers them), then
        ``"noise"`` if any episode is noise.
    did_not_move : ShapeCluster or None
        The ``"none"`` group, if any episode did not move.
    labels : mapping of str to str
        Episode id → its cluster label.
    skipped : str or None
        Why the moving episodes were not clustered (too few), or None.
    ignored : mapping of str to int
        Episodes left out, by reason (another task kind or frame).
    outcomes : mapping of str to int
        The episodes clustered by the outcome their meta records
        (:func:`robomem.model.outcome_label`), e.g. ``{"unknown": 12}``.
    min_reach, clusterer, min_cluster_size, method, shape, orientation_scale :
        The parameters.
    """

    task: str
    frame: str
    reference: str
    clusters: tuple[ShapeCluster, ...]
    did_not_move: ShapeCluster | None
    labels: Mapping[str, str]
    skipped: str | None
    ignored: Mapping[str, int]
    outcomes: Mapping[str, int]
    min_reach: float
    clusterer: str
    min_cluster_size: int
    method: str
    shape: Shape
    orientation_scale: float

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values."""
        return {
            "task": self.task,
            "frame": self.frame,
            "reference": self.reference,
            "clusters": [c.to_dict() for c in self.clusters],
            "did_not_move": None if self.did_not_move is None else self.did_not_move.to_dict(),
            "labels": dict(self.labels),
            "skipped": self.skipped,
            "ignored": dict(self.ignored),
            "outcomes": dict(self.outcomes),
            "params": {
                "min_reach": self.min_reach,
                "clusterer": self.clusterer,
                "min_cluster_size": self.min_cluster_size,
                "method": self.method,
                "shape": self.shape,
                "orientation_scale": self.orientation_scale,
            },
        }

    def render(self) -> str:
        """The clusters as plain text."""
        head = f"{self.task}: {self.frame} in {self.reference} (motion clusters by shape)"
        lines = [head, "=" * len(head)]
        lines.append(f"{'cluster':<8} {'episodes':>8}  shape")
        lines.extend(
            f"{c.label:<8} {len(c.member_ids):>8}  {c.description}"
            for c in (*self.clusters, *([self.did_not_move] if self.did_not_move else []))
        )
        if self.skipped:
            lines.append(f"not clustered: {self.skipped}")
        counts = ", ".join(f"{n} {label}" for label, n in sorted(self.outcomes.items()))
        lines.append(f"outcomes of the episodes clustered: {counts or 'none'}")
        for reason, count in sorted(self.ignored.items()):
            lines.append(f"ignored: {count} ({reason})")
        return "\n".join(lines)


def motion_clusters(
    episodes: str | os.PathLike[str] | Iterable[Trajectory],
    *,
    task: str | None = None,
    frame: str | None = None,
    reference: str | None = None,
    min_reach: float = MIN_REACH,
    clusterer: Clusterer = "hdbscan",
    min_cluster_size: int = 3,
    method: Literal["union", "stretch", "dba", "warp", "curve"] = "warp",
    shape: Shape | None = None,
    orientation_scale: float = ORIENTATION_SCALE,
) -> MotionShapes:
    """Cluster the motions of one task kind by shape, whatever their outcomes.

    Steps 1 to 3 of the module docstring (did not move, clusters, shape) on every
    episode of the group, its outcome known or not: what :func:`motion_outcomes` does
    before it relates the clusters to outcomes, for episodes whose outcome is unknown
    (e.g. cut from a motion log by time windows). The parameters are those of
    :func:`motion_outcomes`.

    Returns
    -------
    MotionShapes

    Raises
    ------
    UsageError
        No episodes, episodes of several groups, repeated episode ids, bad parameters,
        ``shape="pose"`` for episodes without orientations.
    """
    from robomem.model import outcome_label

    _check_shape_params(clusterer, min_cluster_size, min_reach, shape, orientation_scale)
    (kind, fr, ref), kept, ignored = _select(episodes, task, frame, reference)
    ids: list[str] = []
    for i, traj in enumerate(kept):
        ident = episode_id(traj, i)
        if ident in ids:
            raise UsageError(
                f"episode id {ident!r} appears twice (was the same log ingested twice?)"
            )
        ids.append(ident)
    shapes = _shape_clusters(
        kept, ids, min_reach, clusterer, min_cluster_size, method, shape, orientation_scale
    )

    def median_reach(indices: Sequence[int]) -> float:
        return float(np.median([shapes.reaches[i] for i in indices])) if indices else 0.0

    labels = {ids[i]: NONE for i in shapes.still}
    clusters: list[ShapeCluster] = []
    for label, chosen, st, radius in shapes.clusters:
        clusters.append(
            ShapeCluster(
                str(label + 1), tuple(ids[i] for i in chosen), st, radius, median_reach(chosen)
            )
        )
        labels.update({ids[i]: str(label + 1) for i in chosen})
    if shapes.noise:
        clusters.append(
            ShapeCluster(
                NOISE, tuple(ids[i] for i in shapes.noise), reach=median_reach(shapes.noise)
            )
        )
        labels.update({ids[i]: NOISE for i in shapes.noise})
    still = None
    if shapes.still:
        still = ShapeCluster(
            NONE, tuple(ids[i] for i in shapes.still), reach=median_reach(shapes.still)
        )
    return MotionShapes(
        task=kind,
        frame=fr,
        reference=ref,
        clusters=tuple(clusters),
        did_not_move=still,
        labels={ident: labels[ident] for ident in ids},
        skipped=shapes.skipped,
        ignored=dict(ignored),
        outcomes=dict(Counter(outcome_label(t.meta) for t in kept)),
        min_reach=float(min_reach),
        clusterer=clusterer,
        min_cluster_size=min_cluster_size,
        method=method,
        shape=shapes.shape,
        orientation_scale=float(orientation_scale),
    )
