"""Motion clusters by shape alone, their outcomes unknown: :func:`motion_clusters`.

Steps 1 to 3 of ``docs/outcomes.md`` on every episode of a group, its outcome known or
not (e.g. cut from a motion log by time windows): a :class:`ShapeCluster` per cluster,
in a :class:`MotionShapes`.
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from robomem.analysis.outcomes.clustering import _check_shape_params, _shape_clusters
from robomem.analysis.outcomes.episodes import _select, episode_id
from robomem.analysis.outcomes.series import describe_motion
from robomem.analysis.outcomes.terms import (
    MIN_REACH,
    NOISE,
    NONE,
    ORIENTATION_SCALE,
    Clusterer,
    Shape,
)
from robomem.errors import UsageError
from robomem.model import Trajectory

if TYPE_CHECKING:
    from robomem.model import Stereotype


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

    Steps 1 to 3 of ``docs/outcomes.md`` (did not move, clusters, shape) on every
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
