"""What :func:`motion_outcomes` finds: motion clusters with their success rates.

A :class:`MotionCluster` is a cluster (or the noise, or the episodes that did not move)
with its success rate and stereotype, a :class:`FailureMotion` a stereotypical bad
motion; :class:`MotionOutcomes` holds them for one task kind, compares them, assigns new
trajectories to them and renders them. The definitions are in ``docs/outcomes.md``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from robomem.analysis.outcomes.assign import ASSIGN_REACH, assign_clusters
from robomem.analysis.outcomes.rates import SuccessRate
from robomem.analysis.outcomes.series import _series_of, describe_motion, reach
from robomem.analysis.outcomes.terms import (
    NOISE,
    NONE,
    ORIENTATION_SCALE,
    FloatArray,
    Shape,
    Verdict,
)
from robomem.errors import UsageError
from robomem.model import Trajectory

if TYPE_CHECKING:
    from robomem.model import Stereotype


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
        Its interval against the overall rate (``docs/outcomes.md``). ``"within"`` for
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
        """The cluster label of each new trajectory (rule in ``docs/outcomes.md``)."""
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
        from robomem.shapes.metrics import cdist_dtw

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
