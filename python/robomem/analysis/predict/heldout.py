"""A trained success model measured on other episodes: :func:`evaluate`.

``evaluate(model, store_or_trajectories)`` assigns each episode to the model's motion
clusters, applies the leakage rule and the model's feature groups, and scores the tree
against the training majority class and success rate (an :class:`Evaluation`).
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Iterable

import numpy as np

from robomem.analysis.outcomes import (
    NONE,
    MotionOutcomes,
    Shape,
    assign_clusters,
    collect_episodes,
    pose_series,
)
from robomem.analysis.predict.features import _LEAKAGE, EpisodeFeatures, episode_features
from robomem.analysis.predict.model import OutcomeModel
from robomem.analysis.predict.scores import Evaluation, _balanced, _brier
from robomem.errors import UsageError
from robomem.model import Trajectory


def evaluate(
    model: OutcomeModel,
    episodes: str | os.PathLike[str] | Iterable[Trajectory],
    *,
    motions: MotionOutcomes | None = None,
) -> Evaluation:
    """Measure a model on other episodes (of its task kind, frame and reference).

    Each episode is assigned to the model's clusters by its stereotypes, or, given the
    ``motions`` the model was trained with, by the nearest of their clustered episodes
    (:meth:`~robomem.analysis.outcomes.MotionOutcomes.assign`); ``"none"`` if it did not
    move: not evaluated, by the leakage rule. Episodes lacking a feature
    group the model uses are not evaluated; all are counted in ``excluded``. The
    baseline predicts the training majority outcome for every episode.

    Returns
    -------
    Evaluation

    Raises
    ------
    UsageError
        No episode of the model's group, or none left to evaluate.
    """
    group = collect_episodes(
        episodes, task=model.task, frame=model.frame, reference=model.reference
    )
    excluded: Counter[str] = Counter(group.ignored)
    episodes_kept = list(group.episodes)
    if model.shape == "pose":
        episodes_kept = [e for e in group.episodes if e.trajectory.orientations is not None]
        if len(episodes_kept) < len(group.episodes):
            excluded["no orientations (the model compares poses)"] += len(group.episodes) - len(
                episodes_kept
            )
    shape: Shape = "pose" if model.shape == "pose" else "positions"
    refs = [
        (
            c.label,
            pose_series(c.positions, c.orientations, shape, model.orientation_scale),
            c.radius,
        )
        for c in model.clusters
        if c.positions is not None
    ]
    series = [
        pose_series(
            e.trajectory.positions, e.trajectory.orientations, shape, model.orientation_scale
        )
        for e in episodes_kept
    ]
    if motions is not None and motions.members:
        labels = motions.assign([e.trajectory for e in episodes_kept])
    else:
        labels = assign_clusters(series, refs, min_reach=model.min_reach)
    notes: Counter[str] = Counter()
    feats: list[EpisodeFeatures] = []
    known_kinds = set(model.kinds)
    known_labels = set(model.approaches)
    for e, label in zip(episodes_kept, labels, strict=True):
        if label == NONE and "approach" in model.groups:
            excluded[_LEAKAGE] += 1
            continue
        f = episode_features(e.trajectory, label, id=e.id, succeeded=e.succeeded)
        lacking = [g for g in model.groups if not f.has(g)]
        if lacking:
            excluded[f"no {lacking[0]}"] += 1
            continue
        if "object_kind" in model.groups and f.object_kind not in known_kinds:
            notes[f"object kind {f.object_kind!r} unknown to the model"] += 1
        if "approach" in model.groups and label not in known_labels:
            notes[f"approach {label!r} unknown to the model"] += 1
        feats.append(f)
    if not feats:
        raise UsageError(f"no episode left to evaluate (excluded: {dict(excluded)})")
    leaves = model.tree.leaves(model.encode(feats))
    p = model.tree.p_success(leaves)
    value = model.tree.value[leaves]
    guess = value[:, 1] > value[:, 0]
    truth = np.array([bool(f.succeeded) for f in feats])
    base = np.full(len(feats), model.majority)
    rate = int(model.training["succeeded"]) / int(model.training["episodes"])
    return Evaluation(
        n=len(feats),
        accuracy=float(np.mean(guess == truth)),
        baseline=float(np.mean(base == truth)),
        balanced_accuracy=_balanced(truth, guess),
        baseline_balanced=_balanced(truth, base),
        brier=_brier(truth, p),
        baseline_brier=_brier(truth, np.full(len(feats), rate)),
        ids=tuple(f.id for f in feats),
        p_success=tuple(float(v) for v in p),
        succeeded=tuple(bool(v) for v in truth),
        excluded=dict(sorted(excluded.items())),
        notes=dict(sorted(notes.items())),
    )
