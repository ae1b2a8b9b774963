"""Training a success model: :func:`train`, episodes → features → a cross-validated tree.

``train(store_or_trajectories)`` chooses the feature groups (those every episode has,
or ``features=``), leaves out the episodes the leakage rule excludes, fits a
scikit-learn ``DecisionTreeClassifier``, cross-validates it against the majority class
and, given ``held_out`` episodes, evaluates it on them. The rules and the measured
defaults are in ``docs/prediction.md``.
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, Literal

import numpy as np

from robomem.analysis.outcomes import (
    MIN_REACH,
    NONE,
    Clusterer,
    EpisodeGroup,
    MotionOutcomes,
    collect_episodes,
    motion_outcomes,
)
from robomem.analysis.predict.clusters import _summaries
from robomem.analysis.predict.features import (
    _LEAKAGE,
    FEATURE_GROUPS,
    EpisodeFeatures,
    _columns,
    _label_order,
    episode_features,
)
from robomem.analysis.predict.heldout import evaluate
from robomem.analysis.predict.model import OutcomeModel
from robomem.analysis.predict.scores import CrossValidation, _cross_validate
from robomem.analysis.predict.tree import _tree_arrays
from robomem.errors import UsageError
from robomem.model import Trajectory


def _features_of(
    group: EpisodeGroup, labels: Mapping[str, str]
) -> tuple[list[EpisodeFeatures], Counter[str]]:
    out: list[EpisodeFeatures] = []
    excluded: Counter[str] = Counter()
    for e in group.episodes:
        approach = labels.get(e.id)
        if approach is None:
            excluded["not in the motion analysis"] += 1
            continue
        out.append(episode_features(e.trajectory, approach, id=e.id, succeeded=e.succeeded))
    return out, excluded


def _choose_groups(
    feats: Sequence[EpisodeFeatures], wanted: Sequence[str] | None, motions: MotionOutcomes
) -> tuple[list[str], dict[str, str]]:
    has_clusters = any(c.stereotype is not None for c in motions.clusters)
    if wanted is not None:
        unknown = [g for g in wanted if g not in FEATURE_GROUPS]
        if unknown:
            raise UsageError(
                f"unknown feature groups {unknown}; known: {', '.join(FEATURE_GROUPS)}"
            )
        if "approach" in wanted and not has_clusters:
            raise UsageError("features: 'approach' asked for, but no motion cluster was found")
        asked = [g for g in FEATURE_GROUPS if g in wanted]
        return asked, {g: "not asked for" for g in FEATURE_GROUPS if g not in wanted}
    chosen: list[str] = []
    unused: dict[str, str] = {}
    n = len(feats)
    for g in FEATURE_GROUPS:
        if g == "approach" and not has_clusters:
            unused[g] = "no motion cluster was found"
            continue
        lacking = [f for f in feats if not f.has(g)]
        if not lacking:
            chosen.append(g)
            continue
        why = Counter(f.missing or "missing" for f in lacking) if g == "object_pose" else None
        detail = "; ".join(f"{k} {v}" for k, v in why.most_common()) if why else ""
        unused[g] = f"{len(lacking)} of {n} episodes lack it" + (f" ({detail})" if detail else "")
    return chosen, unused


def train(
    episodes: str | os.PathLike[str] | Iterable[Trajectory],
    *,
    motions: MotionOutcomes | None = None,
    task: str | None = None,
    frame: str | None = None,
    reference: str | None = None,
    features: Sequence[str] | None = None,
    max_depth: int = 2,
    min_samples_leaf: int = 5,
    class_weight: Literal["balanced"] | None = None,
    folds: int = 5,
    random_state: int = 0,
    held_out: str | os.PathLike[str] | Iterable[Trajectory] | None = None,
    min_reach: float = MIN_REACH,
    clusterer: Clusterer = "hdbscan",
    min_cluster_size: int = 3,
) -> OutcomeModel:
    """Train a decision tree that predicts whether an attempt succeeds.

    Features, the leakage rule, missing features and the evaluation are defined in
    ``docs/prediction.md``.

    Parameters
    ----------
    episodes : path-like or iterable of Trajectory
        An episode store folder or trajectories, of one (task kind, frame, reference)
        after the filters.
    motions : MotionOutcomes, optional
        The motion clusters of these episodes; by default computed with
        :func:`~robomem.analysis.outcomes.motion_outcomes` (``min_reach``,
        ``clusterer``, ``min_cluster_size``).
    task, frame, reference : str, optional
        Filters.
    features : sequence of str, optional
        Feature groups (:data:`FEATURE_GROUPS`) to use; by default those every episode
        has.
    max_depth, min_samples_leaf : int
        Of the tree.
    class_weight : {"balanced"} or None
        None (default) keeps leaf probabilities the training success rates.
    folds : int
        Of the stratified cross-validation (at least 2).
    random_state : int
        Seeds the folds' shuffle and the tree.
    held_out : path-like or iterable of Trajectory, optional
        Other episodes to :func:`evaluate` the model on.

    Returns
    -------
    OutcomeModel

    Raises
    ------
    UsageError
        No usable episodes, only one outcome among them, unknown feature groups, bad
        parameters.
    """
    from sklearn.tree import DecisionTreeClassifier

    for name, value, least in (
        ("max_depth", max_depth, 1),
        ("min_samples_leaf", min_samples_leaf, 1),
        ("folds", folds, 2),
    ):
        if isinstance(value, bool) or not isinstance(value, int) or value < least:
            raise UsageError(f"{name} must be an integer >= {least}, not {value!r}")
    if class_weight not in (None, "balanced"):
        raise UsageError(f"class_weight must be None or 'balanced', not {class_weight!r}")
    if isinstance(episodes, str | os.PathLike):
        from robomem.io.store import read_episodes

        episodes = read_episodes(episodes)
    else:
        episodes = list(episodes)
    group = collect_episodes(episodes, task=task, frame=frame, reference=reference)
    if motions is None:
        # the same episodes in the same order, so that "#<index>" ids agree
        motions = motion_outcomes(
            episodes,
            task=task,
            frame=frame,
            reference=reference,
            min_reach=min_reach,
            clusterer=clusterer,
            min_cluster_size=min_cluster_size,
        )
    elif (motions.task, motions.frame, motions.reference) != (
        group.task,
        group.frame,
        group.reference,
    ):
        raise UsageError(
            f"motions are of {motions.task!r} ({motions.frame} in {motions.reference}), the "
            f"episodes of {group.task!r} ({group.frame} in {group.reference})"
        )
    feats, excluded = _features_of(group, motions.labels)
    for reason, count in group.ignored.items():
        excluded[reason] += count
    has_clusters = any(c.stereotype is not None for c in motions.clusters)
    if ("approach" in features) if features is not None else has_clusters:
        still = sum(f.approach == NONE for f in feats)
        if still:
            excluded[_LEAKAGE] += still
        feats = [f for f in feats if f.approach != NONE]
    chosen, unused = _choose_groups(feats, features, motions)
    if features is not None:
        kept = []
        for f in feats:
            lacking = [g for g in chosen if not f.has(g)]
            if lacking:
                excluded[f"no {lacking[0]}"] += 1
            else:
                kept.append(f)
        feats = kept
    if not feats:
        raise UsageError(
            "no episode to train on" + (f" (excluded: {dict(excluded)})" if excluded else "")
        )
    y = np.array([bool(f.succeeded) for f in feats], dtype=np.int64)
    n_ok = int(y.sum())
    if n_ok in (0, len(y)):
        outcome = "succeeded" if n_ok else "failed"
        raise UsageError(f"all {len(y)} episodes {outcome}: a success model needs both outcomes")
    kinds = sorted({f.object_kind for f in feats if f.object_kind is not None})
    labels = sorted({f.approach for f in feats}, key=_label_order)
    columns = _columns(chosen, kinds, labels)
    x_all = np.array([[c.of(f) for c in columns] for f in feats], dtype=np.float64).reshape(
        len(feats), len(columns)
    )

    def make() -> Any:
        return DecisionTreeClassifier(
            max_depth=max_depth,
            min_samples_leaf=min_samples_leaf,
            class_weight=class_weight,
            random_state=random_state,
        )

    rarer = min(n_ok, len(y) - n_ok)
    k = min(folds, rarer)
    cv: CrossValidation | None = None
    cv_skipped: str | None = None
    if not columns:
        cv_skipped = "no feature to learn from"
    elif k < 2:
        cv_skipped = f"the rarer outcome has {rarer} episode(s); cross-validation needs 2"
    else:
        cv = _cross_validate(make, x_all, y, k, random_state)
    fit_x = x_all if columns else np.zeros((len(y), 1))
    estimator = make().fit(fit_x, y)
    arrays = _tree_arrays(estimator, fit_x, y)
    model = OutcomeModel(
        task=group.task,
        frame=group.frame,
        reference=group.reference,
        columns=tuple(columns),
        groups=tuple(chosen),
        unused=unused,
        tree=arrays,
        clusters=_summaries(motions),
        min_reach=motions.min_reach,
        shape=motions.shape,
        orientation_scale=motions.orientation_scale,
        training={
            "episodes": len(y),
            "succeeded": n_ok,
            "failed": len(y) - n_ok,
            "excluded": dict(sorted(excluded.items())),
        },
        params={
            "max_depth": max_depth,
            "min_samples_leaf": min_samples_leaf,
            "class_weight": class_weight,
            "folds": folds,
            "random_state": random_state,
            "clusterer": motions.clusterer,
            "min_cluster_size": motions.min_cluster_size,
            "method": motions.method,
        },
        cross_validation=cv,
        cv_skipped=cv_skipped,
        estimator=estimator if columns else None,
    )
    if held_out is not None:
        from dataclasses import replace

        model = replace(model, held_out=evaluate(model, held_out, motions=motions))
    return model
