"""Success prediction: features of an episode's situation → a decision tree, kept as JSON.

Features
    Per episode (:func:`episode_features`), in groups; the model's columns
    (:class:`Column`) are named after them:

    ``object_pose`` (columns ``object_distance``, ``object_angle``, ``object_height``)
        From ``meta["object"]["position"] = [x, y, z]``, the object's position in the
        trajectory's reference frame (e.g. ``panda_link0``, the robot's base):
        ``object_distance = sqrt(x² + y²)`` in metres (horizontal),
        ``object_angle = atan2(y, x)`` in degrees, in ``(−180, 180]`` (0 straight ahead
        along the base's x axis, positive to its left), ``object_height = z`` in
        metres. Missing when the episode has no ``meta["object"]``, no position, or a
        position whose ``frame`` is not the trajectory's reference frame.
    ``object_kind`` (columns ``kind=<kind>``, one-hot)
        ``meta["object"]["kind"]``; one column per kind seen in training, 1 for the
        episode's kind. At prediction an unknown kind is an error.
    ``approach`` (columns ``approach=<label>``, one-hot)
        The motion cluster of the episode (:func:`robomem.analysis.outcomes.motion_outcomes`:
        ``"1"``, ``"2"`` … or ``"noise"``). New episodes are assigned by their nearest
        cluster stereotype (:meth:`~robomem.analysis.outcomes.MotionOutcomes.assign`).
    ``start`` (columns ``start_x``, ``start_y``, ``start_z``)
        The trajectory's first position, metres, in the reference frame.

Leakage rule
    When the approach is a feature, episodes that did not move (cluster ``"none"``:
    reach below ``min_reach``, e.g. an ``ObjectNotFound`` or an unreachable pose before
    any motion) are **not** used for training or evaluation, and ``"none"`` is no
    approach column. Such a failure says nothing about the approach, yet its cluster
    would predict it perfectly: a model that learnt "no motion → failure" would look
    accurate while telling the robot nothing about which approach to choose. That
    model predicts the outcome of an attempt that moves; the excluded episodes are
    counted in :attr:`OutcomeModel.training`. A model without the approach
    (``features=`` without ``"approach"``, or no motion cluster found) keeps them: it
    predicts from the situation alone, where a failure before any motion (an object
    out of reach) is part of what it should foresee, and nothing in its features tells
    whether the arm moved. The clusters are found without the outcomes (unsupervised,
    on all the episodes), so the cluster columns carry no outcome into
    cross-validation; the held-out evaluation (:func:`evaluate`) instead assigns the
    new episodes to the training clusters. A motion cut short by its failure could
    still stand apart by its shape; in the simulator the GRASP window is the same
    whether or not the object slips.

Missing features
    Real KnowRob logs have no object poses. Without ``features=``, a group is used
    when every training episode has it (``approach`` when there is at least one motion
    cluster); a group some or all episodes lack is not used, and
    :attr:`OutcomeModel.unused` says why (e.g. ``"object_pose": "12 of 40 episodes lack
    it (no meta['object'] position)"``). With ``features=`` the named groups are used
    and the episodes lacking one are excluded, counted by reason. No value is ever
    imputed. :func:`predict` asks only for the features the tree splits on.

The tree and its evaluation
    :class:`sklearn.tree.DecisionTreeClassifier` (``max_depth`` 3, ``min_samples_leaf``
    5, ``class_weight`` None by default, so that a leaf's probability is the success
    rate of its training episodes). It is measured by stratified k-fold
    cross-validation (``folds``, fewer when the rarer outcome has fewer episodes),
    against :class:`sklearn.dummy.DummyClassifier` (``"prior"``: it predicts the
    majority class, with the training success rate as its probability) on the same
    folds, by three scores: accuracy; balanced accuracy (the mean of the recalls of
    success and failure: 0.5 for any constant guess); and the Brier score, the mean of
    ``(p(success) − succeeded)²`` (lower is better). Accuracy alone cannot show what a
    model knows when every situation more likely succeeds than fails: a strategy that
    fails 25 % of the time is still predicted to succeed, as the majority class is,
    and only the probability (Brier) and the balanced accuracy tell the difference.
    :func:`evaluate` measures a trained model on other episodes against the training
    majority class and success rate.

Model file
    JSON only, never pickle (a model is data a user may be handed). The document
    (:meth:`OutcomeModel.to_dict`) holds ``format`` (:data:`MODEL_FORMAT`),
    ``version`` (:data:`MODEL_VERSION`), the group key, the columns, the tree's arrays
    (``feature``, ``threshold``, ``left``, ``right``, ``value`` as scikit-learn's
    ``tree_`` holds them, plus ``n_samples`` and ``n_succeeded`` of the training
    episodes at each node), the clusters (label, success rate, description,
    stereotype positions and radius), the parameters and the evaluation.
    :func:`load` validates every element and names its JSON path in errors. A loaded
    model predicts by walking the tree itself, as scikit-learn does: a sample goes
    left when its value, rounded to float32, is at most the node's threshold, and the
    probability of success at a leaf is ``value[1] / (value[0] + value[1])``.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from decimal import ROUND_FLOOR, Decimal
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from robomem.analysis.outcomes import (
    MIN_REACH,
    NOISE,
    NONE,
    Clusterer,
    EpisodeGroup,
    MotionOutcomes,
    Shape,
    assign_clusters,
    collect_episodes,
    motion_outcomes,
    pose_series,
)
from robomem.errors import FormatError, RecordError, SourceNotFoundError, UsageError
from robomem.model import Trajectory

__all__ = [
    "FEATURE_GROUPS",
    "MODEL_FORMAT",
    "MODEL_VERSION",
    "ClusterSummary",
    "Column",
    "CrossValidation",
    "EpisodeFeatures",
    "Evaluation",
    "OutcomeModel",
    "Prediction",
    "Predictions",
    "Rule",
    "TreeArrays",
    "episode_features",
    "evaluate",
    "from_dict",
    "load",
    "predict",
    "train",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

MODEL_FORMAT = "robomem-outcome-model"
MODEL_VERSION = 1

#: The feature groups, in column order.
FEATURE_GROUPS = ("object_pose", "object_kind", "approach", "start")
_POSE_COLUMNS = ("object_distance", "object_angle", "object_height")
_START_COLUMNS = ("start_x", "start_y", "start_z")
_ONE_HOT = {"object_kind": "kind", "approach": "approach"}

#: A leaf of scikit-learn's tree: no feature, no children.
_LEAF_FEATURE = -2
_NO_CHILD = -1


# --- features ------------------------------------------------------------------------------


@dataclass(frozen=True)
class EpisodeFeatures:
    """The features of one episode (module docstring), None where missing.

    Attributes
    ----------
    id : str
    succeeded : bool or None
        None for a situation to predict.
    approach : str
        The motion cluster label, ``"none"`` if it did not move.
    object_distance, object_angle, object_height : float or None
        Metres, degrees, metres.
    object_kind : str or None
    start : tuple of 3 float or None
    missing : str or None
        Why the object pose is missing, if it is.
    """

    id: str
    succeeded: bool | None
    approach: str
    object_distance: float | None = None
    object_angle: float | None = None
    object_height: float | None = None
    object_kind: str | None = None
    start: tuple[float, float, float] | None = None
    missing: str | None = None

    def has(self, group: str) -> bool:
        """Whether the episode has the feature group."""
        if group == "object_pose":
            return self.object_distance is not None
        if group == "object_kind":
            return self.object_kind is not None
        if group == "approach":
            return self.approach != NONE
        return self.start is not None


def _finite(value: Any) -> bool:
    return (
        not isinstance(value, bool)
        and isinstance(value, int | float | np.integer | np.floating)
        and math.isfinite(float(value))
    )


def episode_features(
    trajectory: Trajectory,
    approach: str,
    *,
    id: str = "",
    succeeded: bool | None = None,
) -> EpisodeFeatures:
    """Read the features of one episode from its trajectory and meta.

    Parameters
    ----------
    trajectory : Trajectory
        ``meta["object"]`` (optional) is ``{"kind", "position": [x, y, z], "frame", …}``.
    approach : str
        Its motion cluster label.
    id : str
    succeeded : bool, optional

    Returns
    -------
    EpisodeFeatures

    Raises
    ------
    UsageError
        ``meta["object"]`` is not a mapping, or its position is not three finite
        numbers (the message names the episode).

    Examples
    --------
    >>> from robomem.model import Trajectory
    >>> t = Trajectory([0.0, 1.0], [[0.3, 0.0, 0.5], [0.5, 0.5, 0.1]], reference="base",
    ...                meta={"object": {"kind": "cup", "position": [0.5, 0.5, 0.1],
    ...                                 "frame": "base"}})
    >>> f = episode_features(t, "0")
    >>> round(f.object_distance, 4), round(f.object_angle, 1), f.object_height, f.object_kind
    (0.7071, 45.0, 0.1, 'cup')
    """
    obj = trajectory.meta.get("object")
    start = tuple(float(v) for v in trajectory.positions[0]) if len(trajectory) else None
    where = f"episode {id!r}" if id else "the episode"
    if obj is None:
        return EpisodeFeatures(
            id, succeeded, approach, start=_xyz(start), missing="no meta['object']"
        )
    if not isinstance(obj, Mapping):
        raise UsageError(f"{where}: meta['object'] must be a mapping, not {type(obj).__name__}")
    kind = obj.get("kind")
    kind = kind if isinstance(kind, str) and kind else None
    position = obj.get("position")
    missing: str | None = None
    distance = angle = height = None
    if position is None:
        missing = "no meta['object'] position"
    elif not (
        isinstance(position, list | tuple) and len(position) == 3 and all(map(_finite, position))
    ):
        raise UsageError(
            f"{where}: meta['object']['position'] must be three finite numbers [x, y, z], "
            f"not {position!r:.80}"
        )
    else:
        frame = obj.get("frame")
        if (
            isinstance(frame, str)
            and frame
            and trajectory.reference
            and (frame.lstrip("/") != trajectory.reference.lstrip("/"))
        ):
            missing = f"object position in {frame!r}, not the reference {trajectory.reference!r}"
        else:
            x, y, z = (float(v) for v in position)
            distance = math.hypot(x, y)
            angle = math.degrees(math.atan2(y, x))
            if angle == -180.0:
                angle = 180.0
            height = z
    return EpisodeFeatures(
        id, succeeded, approach, distance, angle, height, kind, _xyz(start), missing
    )


def _xyz(values: tuple[float, ...] | None) -> tuple[float, float, float] | None:
    if values is None or len(values) != 3:
        return None
    return (values[0], values[1], values[2])


@dataclass(frozen=True)
class Column:
    """One column of the model's feature matrix.

    Attributes
    ----------
    name : str
        ``object_distance``, ``kind=cup``, ``approach=2``, ``start_x`` ….
    group : str
        One of :data:`FEATURE_GROUPS`.
    value : str or None
        The one-hot value (kind or cluster label), None for numbers.
    """

    name: str
    group: str
    value: str | None = None

    def of(self, f: EpisodeFeatures) -> float:
        """The column's value for an episode (0 where the group is missing)."""
        if self.group == "object_pose":
            v = getattr(f, self.name)
            return float(v) if v is not None else 0.0
        if self.group == "start":
            return f.start[_START_COLUMNS.index(self.name)] if f.start else 0.0
        if self.group == "object_kind":
            return 1.0 if f.object_kind == self.value else 0.0
        return 1.0 if f.approach == self.value else 0.0


def _columns(groups: Sequence[str], kinds: Sequence[str], labels: Sequence[str]) -> list[Column]:
    out: list[Column] = []
    for group in FEATURE_GROUPS:
        if group not in groups:
            continue
        if group == "object_pose":
            out += [Column(name, group) for name in _POSE_COLUMNS]
        elif group == "start":
            out += [Column(name, group) for name in _START_COLUMNS]
        elif group == "object_kind":
            out += [Column(f"kind={k}", group, k) for k in kinds]
        else:
            out += [Column(f"approach={c}", group, c) for c in labels]
    return out


def _label_order(label: str) -> tuple[int, int, str]:
    if label.isdigit():
        return (0, int(label), label)
    return (1, 0, label)


# --- the tree ------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class TreeArrays:
    """A fitted binary decision tree as plain arrays (scikit-learn's ``tree_``).

    Attributes
    ----------
    feature : ndarray of int, shape (n_nodes,)
        The column split on, ``-2`` at leaves.
    threshold : ndarray of float, shape (n_nodes,)
        Go left when the value (as float32) is at most this; ``-2`` at leaves.
    left, right : ndarray of int, shape (n_nodes,)
        Child node indices (always greater than the node's), ``-1`` at leaves.
    value : ndarray of float, shape (n_nodes, 2)
        scikit-learn's ``tree_.value`` (per class: failed, succeeded).
    n_samples, n_succeeded : ndarray of int, shape (n_nodes,)
        Training episodes reaching the node, and how many of them succeeded.
    """

    feature: IntArray
    threshold: FloatArray
    left: IntArray
    right: IntArray
    value: FloatArray
    n_samples: IntArray
    n_succeeded: IntArray

    def __len__(self) -> int:
        return int(self.feature.shape[0])

    def leaves(self, X: npt.ArrayLike) -> IntArray:  # noqa: N803 (scikit-learn's name)
        """The leaf each row of ``X`` (shape (n, n_columns)) ends in."""
        x32 = np.asarray(X, dtype=np.float64).astype(np.float32).astype(np.float64)
        if x32.ndim != 2:
            raise UsageError(f"X must have shape (n, n_columns), got {x32.shape}")
        out = np.zeros(x32.shape[0], dtype=np.int64)
        for i, row in enumerate(x32):
            node = 0
            while self.left[node] != _NO_CHILD:
                go_left = row[self.feature[node]] <= self.threshold[node]
                node = int(self.left[node] if go_left else self.right[node])
            out[i] = node
        return out

    def p_success(self, nodes: npt.ArrayLike) -> FloatArray:
        """The probability of success at nodes: ``value[1] / (value[0] + value[1])``."""
        v = self.value[np.asarray(nodes, dtype=np.int64)]
        total = v[:, 0] + v[:, 1]
        total = np.where(total == 0.0, 1.0, total)
        return np.asarray(v[:, 1] / total, dtype=np.float64)

    def split_columns(self) -> set[int]:
        """The columns some node splits on."""
        return {int(f) for f, c in zip(self.feature, self.left, strict=True) if c != _NO_CHILD}

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values."""
        return {
            "feature": [int(v) for v in self.feature],
            "threshold": [float(v) for v in self.threshold],
            "left": [int(v) for v in self.left],
            "right": [int(v) for v in self.right],
            "value": [[float(a), float(b)] for a, b in self.value],
            "n_samples": [int(v) for v in self.n_samples],
            "n_succeeded": [int(v) for v in self.n_succeeded],
        }


def _tree_arrays(estimator: Any, X: FloatArray, y: IntArray) -> TreeArrays:  # noqa: N803
    tree = estimator.tree_
    classes = [int(c) for c in estimator.classes_]
    raw = np.asarray(tree.value, dtype=np.float64)[:, 0, :]
    value = np.zeros((raw.shape[0], 2), dtype=np.float64)
    for j, c in enumerate(classes):
        value[:, c] = raw[:, j]
    paths = estimator.decision_path(X)
    n_samples = np.asarray(paths.sum(axis=0), dtype=np.int64).ravel()
    n_succeeded = np.asarray(paths.T @ y, dtype=np.int64).ravel()
    feature = np.asarray(tree.feature, dtype=np.int64)
    left = np.asarray(tree.children_left, dtype=np.int64)
    feature[left == _NO_CHILD] = _LEAF_FEATURE
    return TreeArrays(
        feature=feature,
        threshold=np.asarray(tree.threshold, dtype=np.float64),
        left=left,
        right=np.asarray(tree.children_right, dtype=np.int64),
        value=value,
        n_samples=n_samples,
        n_succeeded=n_succeeded,
    )


# --- clusters, evaluations -----------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ClusterSummary:
    """What the model keeps of a motion cluster.

    Attributes
    ----------
    label : str
    members, successes : int
        Of the whole analysis (moving episodes in the cluster, and those that succeeded).
    low, high : float
        The Wilson interval of its success rate.
    description : str
        Its shape in words.
    positions : ndarray of shape (n, 3) or None
        Its stereotype's positions (None for ``"noise"``), for assigning new episodes.
    orientations : ndarray of shape (n, 4) or None
        Its stereotype's orientations, where the model compares poses.
    radius : float
        The largest DTW distance of a member to the stereotype.
    """

    label: str
    members: int
    successes: int
    low: float
    high: float
    description: str
    positions: FloatArray | None
    orientations: FloatArray | None
    radius: float

    @property
    def rate(self) -> float:
        """``successes / members``."""
        return self.successes / self.members if self.members else 0.0

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values."""
        return {
            "label": self.label,
            "members": self.members,
            "successes": self.successes,
            "low": self.low,
            "high": self.high,
            "description": self.description,
            "positions": None if self.positions is None else self.positions.tolist(),
            "orientations": None if self.orientations is None else self.orientations.tolist(),
            "radius": self.radius,
        }


@dataclass(frozen=True)
class CrossValidation:
    """Stratified k-fold scores of the tree and the baseline (module docstring).

    Attributes
    ----------
    folds : int
    tree, baseline : tuple of float
        Accuracy on each fold.
    tree_balanced, baseline_balanced : tuple of float
        Balanced accuracy on each fold.
    tree_brier, baseline_brier : tuple of float
        Brier score on each fold (lower is better).
    """

    folds: int
    tree: tuple[float, ...]
    baseline: tuple[float, ...]
    tree_balanced: tuple[float, ...]
    baseline_balanced: tuple[float, ...]
    tree_brier: tuple[float, ...]
    baseline_brier: tuple[float, ...]

    @property
    def accuracy(self) -> float:
        """The tree's mean accuracy over the folds."""
        return float(np.mean(self.tree))

    @property
    def baseline_accuracy(self) -> float:
        """The baseline's mean accuracy over the folds."""
        return float(np.mean(self.baseline))

    @property
    def balanced_accuracy(self) -> float:
        """The tree's mean balanced accuracy."""
        return float(np.mean(self.tree_balanced))

    @property
    def baseline_balanced_accuracy(self) -> float:
        """The baseline's mean balanced accuracy (0.5)."""
        return float(np.mean(self.baseline_balanced))

    @property
    def brier(self) -> float:
        """The tree's mean Brier score."""
        return float(np.mean(self.tree_brier))

    @property
    def baseline_brier_score(self) -> float:
        """The baseline's mean Brier score."""
        return float(np.mean(self.baseline_brier))

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values, means included."""
        return {
            "folds": self.folds,
            "accuracy": self.accuracy,
            "baseline_accuracy": self.baseline_accuracy,
            "balanced_accuracy": self.balanced_accuracy,
            "baseline_balanced_accuracy": self.baseline_balanced_accuracy,
            "brier": self.brier,
            "baseline_brier_score": self.baseline_brier_score,
            "tree": list(self.tree),
            "baseline": list(self.baseline),
            "tree_balanced": list(self.tree_balanced),
            "baseline_balanced": list(self.baseline_balanced),
            "tree_brier": list(self.tree_brier),
            "baseline_brier": list(self.baseline_brier),
        }

    def __str__(self) -> str:
        return (
            f"{self.folds}-fold cross-validation: accuracy {self.accuracy:.3f} "
            f"(± {float(np.std(self.tree)):.3f}) against {self.baseline_accuracy:.3f} for "
            f"the majority class; balanced accuracy {self.balanced_accuracy:.3f} against "
            f"{self.baseline_balanced_accuracy:.3f}; Brier score {self.brier:.3f} against "
            f"{self.baseline_brier_score:.3f} for the success rate"
        )


@dataclass(frozen=True)
class Evaluation:
    """A trained model measured on other episodes (:func:`evaluate`).

    Attributes
    ----------
    n : int
        Episodes evaluated.
    accuracy, baseline : float
        The tree's accuracy, and that of always predicting the training majority
        outcome.
    balanced_accuracy, baseline_balanced : float
    brier, baseline_brier : float
        Brier scores of the tree and of the training success rate.
    ids : tuple of str
    p_success : tuple of float
        The model's probability of success for each.
    succeeded : tuple of bool
        What happened.
    excluded : mapping of str to int
        Episodes not evaluated, by reason (did not move, a feature missing, no outcome).
    notes : mapping of str to int
        Evaluated episodes with something to say (an object kind unknown to the model
        is encoded as none of the known kinds).
    """

    n: int
    accuracy: float
    baseline: float
    balanced_accuracy: float
    baseline_balanced: float
    brier: float
    baseline_brier: float
    ids: tuple[str, ...]
    p_success: tuple[float, ...]
    succeeded: tuple[bool, ...]
    excluded: Mapping[str, int] = field(default_factory=dict)
    notes: Mapping[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values."""
        return {
            "n": self.n,
            "accuracy": self.accuracy,
            "baseline": self.baseline,
            "balanced_accuracy": self.balanced_accuracy,
            "baseline_balanced": self.baseline_balanced,
            "brier": self.brier,
            "baseline_brier": self.baseline_brier,
            "ids": list(self.ids),
            "p_success": list(self.p_success),
            "succeeded": list(self.succeeded),
            "excluded": dict(self.excluded),
            "notes": dict(self.notes),
        }

    def __str__(self) -> str:
        return (
            f"held out ({self.n} episodes): accuracy {self.accuracy:.3f} against "
            f"{self.baseline:.3f} for the training majority class; balanced accuracy "
            f"{self.balanced_accuracy:.3f} against {self.baseline_balanced:.3f}; Brier score "
            f"{self.brier:.3f} against {self.baseline_brier:.3f} for the training success rate"
        )


def _brier(y: npt.ArrayLike, p: npt.ArrayLike) -> float:
    return float(np.mean((np.asarray(p, dtype=np.float64) - np.asarray(y, dtype=np.float64)) ** 2))


def _balanced(
    y: Sequence[bool] | npt.NDArray[Any], pred: Sequence[bool] | npt.NDArray[Any]
) -> float:
    truth = np.asarray(y, dtype=bool)
    guess = np.asarray(pred, dtype=bool)
    recalls = [float(np.mean(guess[truth == c] == c)) for c in (False, True) if np.any(truth == c)]
    return float(np.mean(recalls)) if recalls else 0.0


# --- rules in words ------------------------------------------------------------------------


@dataclass(frozen=True)
class Rule:
    """One leaf of the tree in words.

    Attributes
    ----------
    conditions : tuple of str
        What holds on the way to the leaf, one phrase per feature.
    succeeds : bool
        The leaf's prediction.
    p_success : float
        Its probability of success.
    episodes, succeeded : int
        Training episodes in the leaf, and how many succeeded.
    leaf : int
        The node index.
    """

    conditions: tuple[str, ...]
    succeeds: bool
    p_success: float
    episodes: int
    succeeded: int
    leaf: int

    @property
    def text(self) -> str:
        """E.g. ``"if the object is farther than 0.699 m then fails, p(success) = 0.10,
        20 episodes (2 succeeded)"``."""
        verdict = "succeeds" if self.succeeds else "fails"
        body = (
            f"{verdict}, p(success) = {self.p_success:.2f}, {self.episodes} "
            f"episode{'' if self.episodes == 1 else 's'} "
            f"({self.succeeded} succeeded)"
        )
        if not self.conditions:
            return f"always {body}"
        return f"if {' and '.join(self.conditions)} then {body}"


def _fmt(name: str, value: float) -> str:
    """A threshold in words, to three significant digits (at least two decimals in
    metres, one in degrees): the largest number of that precision that the tree sends
    left (its float32 at most the threshold). So every number written to the printed
    precision goes the way the rule says, those at most the printed value left (``≤``)
    and the rest right: 0.0466 is ``0.0466 m``, not ``0.05 m``, which the tree sends
    right."""
    least = 1 if name == "object_angle" else 2
    digits = 3 - 1 - math.floor(math.log10(abs(value))) if value != 0 else least
    step = Decimal(1).scaleb(-max(least, digits))
    shown = Decimal(repr(value)).quantize(step, rounding=ROUND_FLOOR)

    def left(d: Decimal) -> bool:
        return float(np.float32(float(d))) <= value

    while not left(shown):
        shown -= step
    while left(shown + step):
        shown += step
    text = f"{shown:f}"
    while len(text.partition(".")[2]) > least and text.endswith("0"):
        text = text[:-1]  # the same number: 0.500 is 0.50
    return f"{text}°" if name == "object_angle" else f"{text} m"


# Per numeric column: the phrase for "> t", for "≤ t", and for "> a and ≤ b".
_NUMBER_WORDS = {
    "object_distance": (
        "the object is farther than {}",
        "the object is at most {} away",
        "the object is farther than {} and at most {} away",
    ),
    "object_angle": (
        "the object's bearing is more than {}",
        "the object's bearing is at most {}",
        "the object's bearing is more than {} and at most {}",
    ),
    "object_height": (
        "the object is higher than {}",
        "the object is at most {} high",
        "the object is higher than {} and at most {} high",
    ),
    **{
        f"start_{axis}": (
            f"the motion starts at {axis} > {{}}",
            f"the motion starts at {axis} ≤ {{}}",
            f"the motion starts at {axis} > {{}} and ≤ {{}}",
        )
        for axis in "xyz"
    },
}


def _phrases(
    path: Sequence[tuple[int, bool]],
    columns: Sequence[Column],
    tree: TreeArrays,
    clusters: Mapping[str, ClusterSummary],
) -> tuple[str, ...]:
    """Merge the splits on the way to a leaf into one phrase per feature."""
    lower: dict[str, float] = {}
    upper: dict[str, float] = {}
    yes: dict[str, str] = {}
    no: dict[str, list[str]] = {}
    order: list[str] = []
    for node, went_left in path:
        col = columns[int(tree.feature[node])]
        t = float(tree.threshold[node])
        key = col.group if col.value is not None else col.name
        if key not in order:
            order.append(key)
        if col.value is None:
            if went_left:
                upper[key] = min(upper.get(key, math.inf), t)
            else:
                lower[key] = max(lower.get(key, -math.inf), t)
        elif went_left:  # the one-hot column is 0: not this value
            no.setdefault(key, []).append(col.value)
        else:
            yes[key] = col.value
    out: list[str] = []
    for key in order:
        if key in ("object_kind", "approach"):
            if key in yes:
                value = yes[key]
                if key == "object_kind":
                    out.append(f"the object is a {value}")
                else:
                    out.append(f"the approach is {_cluster_words(value, clusters)}")
            else:
                values = sorted(set(no[key]), key=_label_order)
                listed = ", ".join(values)
                if key == "object_kind":
                    out.append(
                        f"the object is not a {listed}"
                        if len(values) == 1
                        else f"the object is none of {listed}"
                    )
                else:
                    out.append(
                        f"the approach is not cluster {listed}"
                        if len(values) == 1
                        else f"the approach is none of clusters {listed}"
                    )
            continue
        above, below, both = _NUMBER_WORDS[key]
        if key in lower and key in upper:
            out.append(both.format(_fmt(key, lower[key]), _fmt(key, upper[key])))
        elif key in lower:
            out.append(above.format(_fmt(key, lower[key])))
        else:
            out.append(below.format(_fmt(key, upper[key])))
    return tuple(out)


def _cluster_words(label: str, clusters: Mapping[str, ClusterSummary]) -> str:
    if label == NOISE:
        return "in no cluster (noise)"
    c = clusters.get(label)
    return f"cluster {label} ({c.description})" if c else f"cluster {label}"


# --- the model -----------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class OutcomeModel:
    """A decision tree that predicts whether an attempt succeeds (:func:`train`).

    Attributes
    ----------
    task, frame, reference : str
        The episodes' group.
    columns : tuple of Column
        The feature matrix's columns, in order.
    groups : tuple of str
        The feature groups used.
    unused : mapping of str to str
        The groups not used, and why.
    tree : TreeArrays
    clusters : tuple of ClusterSummary
        The motion clusters (and the noise) the approach columns refer to.
    min_reach : float
        Metres: episodes of smaller reach did not move (not predicted).
    shape : {"pose", "positions"}
        What DTW compares when new episodes are assigned to the clusters.
    orientation_scale : float
        ``ℓ`` of ``shape="pose"``, metres.
    training : mapping
        ``episodes``, ``succeeded``, ``failed`` of the training set and ``excluded``
        (reason → count).
    params : mapping
        ``max_depth``, ``min_samples_leaf``, ``class_weight``, ``folds``,
        ``random_state``, the clustering's parameters.
    cross_validation : CrossValidation or None
    cv_skipped : str or None
        Why there was no cross-validation.
    held_out : Evaluation or None
        :func:`evaluate` on the ``held_out`` episodes given to :func:`train`.
    estimator : object or None
        The fitted scikit-learn tree (not saved; None after :func:`load`).
    """

    task: str
    frame: str
    reference: str
    columns: tuple[Column, ...]
    groups: tuple[str, ...]
    unused: Mapping[str, str]
    tree: TreeArrays
    clusters: tuple[ClusterSummary, ...]
    min_reach: float
    shape: str
    orientation_scale: float
    training: Mapping[str, Any]
    params: Mapping[str, Any]
    cross_validation: CrossValidation | None = None
    cv_skipped: str | None = None
    held_out: Evaluation | None = None
    estimator: Any = field(default=None, repr=False)

    def __repr__(self) -> str:
        """One line: the group, the training set, the rules and the clusters (the arrays
        are in :meth:`to_dict`, the rules in words in :meth:`render`)."""
        leaves = int(np.sum(np.asarray(self.tree.left) == _NO_CHILD))
        return (
            f"OutcomeModel({self.task}: {self.frame} in {self.reference}; "
            f"{self.training['episodes']} episodes, {self.training['succeeded']} succeeded; "
            f"{leaves} rule{'' if leaves == 1 else 's'} on {', '.join(self.needs()) or 'nothing'}; "
            f"{len(self.clusters)} clusters)"
        )

    @property
    def majority(self) -> bool:
        """The training majority outcome (True: succeeded; a tie counts as failed)."""
        n = int(self.training["episodes"])
        return int(self.training["succeeded"]) * 2 > n

    @property
    def kinds(self) -> tuple[str, ...]:
        """The object kinds the model knows."""
        return tuple(c.value for c in self.columns if c.group == "object_kind" and c.value)

    @property
    def approaches(self) -> tuple[str, ...]:
        """The approach labels the model knows (clusters, then ``"noise"``)."""
        return tuple(c.value for c in self.columns if c.group == "approach" and c.value)

    def needs(self) -> tuple[str, ...]:
        """The columns the tree splits on, by name, in column order."""
        used = self.tree.split_columns()
        return tuple(c.name for i, c in enumerate(self.columns) if i in used)

    def encode(self, features: Sequence[EpisodeFeatures]) -> FloatArray:
        """The feature matrix of shape (n, n_columns) of episodes' features."""
        return np.array(
            [[c.of(f) for c in self.columns] for f in features], dtype=np.float64
        ).reshape(len(features), len(self.columns))

    def probability(self, X: npt.ArrayLike) -> FloatArray:  # noqa: N803
        """The probability of success of each row of ``X``, walking :attr:`tree`."""
        x = np.asarray(X, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != len(self.columns):
            raise UsageError(
                f"X must have shape (n, {len(self.columns)}) (the model's columns), got {x.shape}"
            )
        return self.tree.p_success(self.tree.leaves(x))

    def rules(self) -> list[Rule]:
        """Every leaf as a rule in words, in the tree's order (left first)."""
        clusters = {c.label: c for c in self.clusters}
        out: list[Rule] = []
        stack: list[tuple[int, tuple[tuple[int, bool], ...]]] = [(0, ())]
        while stack:
            node, path = stack.pop()
            if self.tree.left[node] != _NO_CHILD:
                stack.append((int(self.tree.right[node]), (*path, (node, False))))
                stack.append((int(self.tree.left[node]), (*path, (node, True))))
                continue
            p = float(self.tree.p_success([node])[0])
            v = self.tree.value[node]
            out.append(
                Rule(
                    _phrases(path, self.columns, self.tree, clusters),
                    bool(v[1] > v[0]),
                    p,
                    int(self.tree.n_samples[node]),
                    int(self.tree.n_succeeded[node]),
                    node,
                )
            )
        return out

    def render(self) -> str:
        """The model in words: what it was trained on, its accuracy, its rules."""
        t = self.training
        lines = [
            f"success model for {self.task} ({self.frame} in {self.reference}): "
            f"{t['episodes']} episodes, {t['succeeded']} succeeded, {t['failed']} failed",
            f"features used: {', '.join(self.groups) or 'none'}",
        ]
        lines += [f"not used: {group} ({why})" for group, why in self.unused.items()]
        excluded = t.get("excluded") or {}
        lines += [f"excluded: {n} episodes ({why})" for why, n in excluded.items()]
        if self.cross_validation is not None:
            lines.append(str(self.cross_validation))
        else:
            lines.append(f"no cross-validation: {self.cv_skipped}")
        if self.held_out is not None:
            lines.append(str(self.held_out))
        lines.append("rules:")
        lines += [f"  {rule.text}" for rule in self.rules()]
        if any(c.group == "approach" for c in self.columns):
            lines.append("approach clusters:")
            lines += [
                f"  {c.label}: {c.successes}/{c.members} succeeded "
                f"[{c.low:.2f}, {c.high:.2f}]; {c.description}"
                for c in self.clusters
            ]
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """The model as plain JSON values (the model file's document)."""
        return {
            "format": MODEL_FORMAT,
            "version": MODEL_VERSION,
            "task": self.task,
            "frame": self.frame,
            "reference": self.reference,
            "columns": [{"name": c.name, "group": c.group, "value": c.value} for c in self.columns],
            "groups": list(self.groups),
            "unused": dict(self.unused),
            "tree": self.tree.to_dict(),
            "clusters": [c.to_dict() for c in self.clusters],
            "min_reach": self.min_reach,
            "shape": self.shape,
            "orientation_scale": self.orientation_scale,
            "training": _plain(self.training),
            "params": _plain(self.params),
            "cross_validation": (
                None if self.cross_validation is None else self.cross_validation.to_dict()
            ),
            "cv_skipped": self.cv_skipped,
            "held_out": None if self.held_out is None else self.held_out.to_dict(),
            "rules": [r.text for r in self.rules()],
        }

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the model as JSON (atomically: a temporary file renamed into place).

        Returns
        -------
        Path
            The file written.
        """
        target = Path(path)
        text = json.dumps(self.to_dict(), indent=1, allow_nan=False)
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as handle:
                handle.write(text + "\n")
                handle.flush()
                os.fsync(handle.fileno())
            Path(tmp).replace(target)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return target


def _plain(value: Any) -> Any:
    from robomem._json import plain_json

    return plain_json(value, "model")


# --- training ------------------------------------------------------------------------------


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


_LEAKAGE = "did not move (the leakage rule: the approach is a feature)"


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


def _summaries(motions: MotionOutcomes) -> tuple[ClusterSummary, ...]:
    return tuple(
        ClusterSummary(
            c.label,
            c.rate.n,
            c.rate.successes,
            c.rate.low,
            c.rate.high,
            c.description,
            None if c.stereotype is None else np.array(c.stereotype.positions, dtype=np.float64),
            None
            if c.stereotype is None or c.stereotype.orientations is None
            else np.array(c.stereotype.orientations, dtype=np.float64),
            float(c.radius),
        )
        for c in motions.clusters
    )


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
    the module docstring.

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
    from sklearn.dummy import DummyClassifier
    from sklearn.model_selection import StratifiedKFold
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
        scores: dict[str, list[float]] = {key: [] for key in ("t", "b", "tb", "bb", "tp", "bp")}
        splitter = StratifiedKFold(n_splits=k, shuffle=True, random_state=random_state)
        for fit_rows, test_rows in splitter.split(x_all, y):
            tree = make().fit(x_all[fit_rows], y[fit_rows])
            dummy = DummyClassifier(strategy="prior").fit(x_all[fit_rows], y[fit_rows])
            truth, rows = y[test_rows], x_all[test_rows]
            guess, base = tree.predict(rows), dummy.predict(rows)
            success = list(tree.classes_).index(1)
            scores["t"].append(float(np.mean(guess == truth)))
            scores["b"].append(float(np.mean(base == truth)))
            scores["tb"].append(_balanced(truth, guess))
            scores["bb"].append(_balanced(truth, base))
            scores["tp"].append(_brier(truth, tree.predict_proba(rows)[:, success]))
            scores["bp"].append(_brier(truth, dummy.predict_proba(rows)[:, success]))
        cv = CrossValidation(k, *(tuple(scores[key]) for key in ("t", "b", "tb", "bb", "tp", "bp")))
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


# --- evaluation and prediction -------------------------------------------------------------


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


@dataclass(frozen=True)
class Prediction:
    """The model's answer for one approach.

    Attributes
    ----------
    cluster : str or None
        The approach cluster (None when the model does not use the approach).
    p_success : float
    succeeds : bool
        The leaf's verdict.
    rule : Rule
        The rule that decided.
    """

    cluster: str | None
    p_success: float
    succeeds: bool
    rule: Rule

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values."""
        return {
            "cluster": self.cluster,
            "p_success": self.p_success,
            "succeeds": self.succeeds,
            "rule": self.rule.text,
            "leaf_episodes": self.rule.episodes,
            "leaf_succeeded": self.rule.succeeded,
        }


@dataclass(frozen=True)
class Predictions:
    """What :func:`predict` answers.

    Attributes
    ----------
    candidates : tuple of Prediction
        One per approach cluster (not the noise), best first (ties by label); just one
        when the cluster was given, or when the rules do not depend on the approach
        (``cluster`` None: any approach gets this probability).
    inputs : mapping of str to object
        The situation as given.
    ignored : tuple of str
        What the model has no use for, with why (inputs of feature groups it does not
        use; the approach when its rules do not split on it).
    """

    candidates: tuple[Prediction, ...]
    inputs: Mapping[str, Any]
    ignored: tuple[str, ...] = ()

    @property
    def best(self) -> Prediction:
        """The candidate most likely to succeed."""
        return self.candidates[0]

    @property
    def p_success(self) -> float:
        """The best candidate's probability of success."""
        return self.best.p_success

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values."""
        return {
            "inputs": _plain(dict(self.inputs)),
            "candidates": [c.to_dict() for c in self.candidates],
            "ignored": list(self.ignored),
        }

    def render(self) -> str:
        """One line per candidate, with the rule that decided."""
        lines = []
        for c in self.candidates:
            head = "" if c.cluster is None else f"approach {c.cluster}: "
            lines.append(f"{head}p(success) = {c.p_success:.2f} ({c.rule.text})")
        lines += [f"ignored: {why}" for why in self.ignored]
        return "\n".join(lines)


def predict(
    model: OutcomeModel,
    *,
    object_distance: float | None = None,
    object_angle: float | None = None,
    object_height: float | None = None,
    object_kind: str | None = None,
    cluster: str | int | None = None,
    start: Sequence[float] | None = None,
) -> Predictions:
    """The probability that an attempt succeeds in a new situation.

    Only the features the tree splits on (:meth:`OutcomeModel.needs`) must be given.
    Without ``cluster``, every approach cluster of the model is tried (not the noise)
    and the answers come best first: the robot can pick its approach. When the rules
    do not split on the approach, there is one answer, for any approach.

    Parameters
    ----------
    model : OutcomeModel
    object_distance : float, optional
        Metres, horizontal, from the reference frame's origin.
    object_angle : float, optional
        Degrees, ``atan2(y, x)``.
    object_height : float, optional
        Metres (z).
    object_kind : str, optional
    cluster : str or int, optional
        An approach cluster label (``"2"``, or ``"noise"``).
    start : sequence of 3 float, optional
        The motion's start position, metres.

    Returns
    -------
    Predictions

    Raises
    ------
    UsageError
        A feature the tree splits on is not given; an unknown kind or cluster (the
        message lists the known ones); a value that is not a finite number.
    """
    inputs: dict[str, Any] = {}
    for name, value in (
        ("object_distance", object_distance),
        ("object_angle", object_angle),
        ("object_height", object_height),
    ):
        if value is not None:
            if not _finite(value):
                raise UsageError(f"{name} must be a finite number, not {value!r}")
            inputs[name] = float(value)
    if object_kind is not None:
        inputs["object_kind"] = object_kind
    label = None if cluster is None else str(cluster)
    if label is not None:
        inputs["cluster"] = label
    point: tuple[float, float, float] | None = None
    if start is not None:
        values = list(start)
        if len(values) != 3 or not all(map(_finite, values)):
            raise UsageError(f"start must be three finite numbers (x, y, z), not {start!r}")
        point = (float(values[0]), float(values[1]), float(values[2]))
        inputs["start"] = list(point)

    needs = set(model.needs())
    missing = [n for n in _POSE_COLUMNS if n in needs and n not in inputs]
    if any(n.startswith("kind=") for n in needs) and object_kind is None:
        missing.append("object_kind")
    if any(n in needs for n in _START_COLUMNS) and point is None:
        missing.append("start")
    if missing:
        raise UsageError(
            f"the model's rules use {', '.join(missing)}: give "
            + ", ".join(missing)
            + f" (it splits on {', '.join(model.needs())})"
        )
    ignored: list[str] = []
    groups = set(model.groups)
    if "object_pose" not in groups:
        ignored += [
            f"{n} (the model has no object pose: {model.unused.get('object_pose', '')})"
            for n in _POSE_COLUMNS
            if n in inputs
        ]
    if object_kind is not None:
        if "object_kind" not in groups:
            ignored.append("object_kind (the model does not use the object's kind)")
        elif object_kind not in model.kinds:
            raise UsageError(
                f"unknown object kind {object_kind!r}; the model knows: {', '.join(model.kinds)}"
            )
    if point is not None and "start" not in groups:
        ignored.append("start (the model does not use the start pose)")
    candidates: list[str | None]
    if "approach" not in groups:
        if label is not None:
            ignored.append("cluster (the model does not use the approach)")
        candidates = [None]
    elif label is not None:
        if label == NONE:
            raise UsageError(
                "'none' (did not move) is no approach: the model predicts attempts that "
                f"move; known clusters: {', '.join(model.approaches)}"
            )
        if label not in model.approaches:
            raise UsageError(
                f"unknown approach cluster {label!r}; the model knows: "
                f"{', '.join(model.approaches)}"
            )
        candidates = [label]
    elif any(n.startswith("approach=") for n in needs):
        candidates = [a for a in model.approaches if a != NOISE] or list(model.approaches)
    else:
        ignored.append("the approach: the rules do not depend on it")
        candidates = [None]

    rules = {r.leaf: r for r in model.rules()}
    out: list[Prediction] = []
    for candidate in candidates:
        f = EpisodeFeatures(
            "",
            None,
            candidate if candidate is not None else NOISE,
            object_distance=inputs.get("object_distance"),
            object_angle=inputs.get("object_angle"),
            object_height=inputs.get("object_height"),
            object_kind=object_kind,
            start=point,
        )
        leaf = int(model.tree.leaves(model.encode([f]))[0])
        rule = rules[leaf]
        out.append(Prediction(candidate, rule.p_success, rule.succeeds, rule))
    out.sort(key=lambda c: (-c.p_success, _label_order(c.cluster or "")))
    return Predictions(tuple(out), inputs, tuple(ignored))


# --- loading -------------------------------------------------------------------------------


class _Reader:
    """Validation helpers that name the JSON path of what they reject."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, where: str, message: str) -> RecordError:
        return RecordError(message, source=self.source, location=where)

    def obj(
        self, value: Any, where: str, keys: Sequence[str], optional: Sequence[str] = ()
    ) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(where, f"expected a JSON object, got {type(value).__name__}")
        for key in keys:
            if key not in value:
                raise self.fail(where, f"missing key {key!r}")
        unknown = sorted(set(value) - set(keys) - set(optional))
        if unknown:
            raise self.fail(where, f"unknown keys {unknown}")
        return value

    def text(self, value: Any, where: str, *, empty: bool = True) -> str:
        if not isinstance(value, str) or (not empty and not value):
            raise self.fail(
                where, f"expected a{'' if empty else ' non-empty'} string, got {value!r:.60}"
            )
        return value

    def maybe_text(self, value: Any, where: str) -> str | None:
        return None if value is None else self.text(value, where)

    def integer(self, value: Any, where: str, least: int | None = None) -> int:
        if type(value) is not int:
            raise self.fail(where, f"expected an integer, got {value!r:.60}")
        if least is not None and value < least:
            raise self.fail(where, f"expected an integer >= {least}, got {value}")
        return value

    def number(self, value: Any, where: str) -> float:
        if type(value) not in (int, float) or not math.isfinite(value):
            raise self.fail(where, f"expected a finite number, got {value!r:.60}")
        return float(value)

    def unit(self, value: Any, where: str) -> float:
        out = self.number(value, where)
        if not 0.0 <= out <= 1.0:
            raise self.fail(where, f"expected a number in [0, 1], got {out}")
        return out

    def array(self, value: Any, where: str, n: int | None = None) -> list[Any]:
        if not isinstance(value, list):
            raise self.fail(where, f"expected an array, got {type(value).__name__}")
        if n is not None and len(value) != n:
            raise self.fail(where, f"expected {n} elements, got {len(value)}")
        return value

    def counts(self, value: Any, where: str) -> dict[str, int]:
        if not isinstance(value, dict):
            raise self.fail(where, f"expected a JSON object, got {type(value).__name__}")
        return {self.text(k, where): self.integer(v, f"{where}.{k}", 0) for k, v in value.items()}


def _read_tree(r: _Reader, data: Any, n_columns: int) -> TreeArrays:
    at = "$.tree"
    keys = ("feature", "threshold", "left", "right", "value", "n_samples", "n_succeeded")
    d = r.obj(data, at, keys)
    feature = r.array(d["feature"], f"{at}.feature")
    n = len(feature)
    if n < 1:
        raise r.fail(f"{at}.feature", "expected at least one node")
    lists = {k: r.array(d[k], f"{at}.{k}", n) for k in keys}
    f = [r.integer(v, f"{at}.feature[{i}]") for i, v in enumerate(lists["feature"])]
    t = [r.number(v, f"{at}.threshold[{i}]") for i, v in enumerate(lists["threshold"])]
    left = [r.integer(v, f"{at}.left[{i}]") for i, v in enumerate(lists["left"])]
    right = [r.integer(v, f"{at}.right[{i}]") for i, v in enumerate(lists["right"])]
    value = []
    for i, row in enumerate(lists["value"]):
        pair = r.array(row, f"{at}.value[{i}]", 2)
        a, b = (r.number(v, f"{at}.value[{i}][{j}]") for j, v in enumerate(pair))
        if a < 0 or b < 0:
            raise r.fail(f"{at}.value[{i}]", f"expected numbers >= 0, got {pair}")
        value.append([a, b])
    ns = [r.integer(v, f"{at}.n_samples[{i}]", 1) for i, v in enumerate(lists["n_samples"])]
    nk = [r.integer(v, f"{at}.n_succeeded[{i}]", 0) for i, v in enumerate(lists["n_succeeded"])]
    parents = [0] * n
    for i in range(n):
        if nk[i] > ns[i]:
            raise r.fail(f"{at}.n_succeeded[{i}]", f"{nk[i]} is more than n_samples {ns[i]}")
        if (left[i] == _NO_CHILD) != (right[i] == _NO_CHILD):
            raise r.fail(f"{at}.left[{i}]", "a node has both children or none")
        if left[i] == _NO_CHILD:
            if f[i] != _LEAF_FEATURE:
                raise r.fail(
                    f"{at}.feature[{i}]", f"a leaf's feature is {_LEAF_FEATURE}, got {f[i]}"
                )
            continue
        if not 0 <= f[i] < n_columns:
            raise r.fail(
                f"{at}.feature[{i}]", f"expected a column index in [0, {n_columns}), got {f[i]}"
            )
        for name, child in (("left", left[i]), ("right", right[i])):
            if not i < child < n:
                raise r.fail(
                    f"{at}.{name}[{i}]", f"expected a node index in ({i}, {n}), got {child}"
                )
            parents[child] += 1
    for i in range(1, n):
        if parents[i] != 1:
            raise r.fail(f"{at}", f"node {i} has {parents[i]} parents; a tree node has one")
    return TreeArrays(
        feature=np.array(f, dtype=np.int64),
        threshold=np.array(t, dtype=np.float64),
        left=np.array(left, dtype=np.int64),
        right=np.array(right, dtype=np.int64),
        value=np.array(value, dtype=np.float64).reshape(n, 2),
        n_samples=np.array(ns, dtype=np.int64),
        n_succeeded=np.array(nk, dtype=np.int64),
    )


def _read_columns(r: _Reader, data: Any) -> list[Column]:
    out: list[Column] = []
    for i, item in enumerate(r.array(data, "$.columns")):
        at = f"$.columns[{i}]"
        d = r.obj(item, at, ("name", "group", "value"))
        group = r.text(d["group"], f"{at}.group")
        if group not in FEATURE_GROUPS:
            raise r.fail(
                f"{at}.group", f"expected one of {', '.join(FEATURE_GROUPS)}, got {group!r}"
            )
        name = r.text(d["name"], f"{at}.name")
        value = r.maybe_text(d["value"], f"{at}.value")
        if group in _ONE_HOT:
            if not value:
                raise r.fail(f"{at}.value", "a one-hot column needs its value")
            expected = f"{_ONE_HOT[group]}={value}"
        else:
            names = _POSE_COLUMNS if group == "object_pose" else _START_COLUMNS
            if name not in names or value is not None:
                raise r.fail(
                    f"{at}.name",
                    f"expected one of {', '.join(names)} with value null, got {name!r}",
                )
            expected = name
        if name != expected:
            raise r.fail(f"{at}.name", f"expected {expected!r}, got {name!r}")
        out.append(Column(name, group, value))
    seen = [c.name for c in out]
    if len(set(seen)) != len(seen):
        raise r.fail("$.columns", "a column name appears twice")
    return out


def _read_clusters(r: _Reader, data: Any) -> list[ClusterSummary]:
    out: list[ClusterSummary] = []
    keys = (
        "label", "members", "successes", "low", "high", "description", "positions",
        "orientations", "radius",
    )  # fmt: skip
    for i, item in enumerate(r.array(data, "$.clusters")):
        at = f"$.clusters[{i}]"
        d = r.obj(item, at, keys)
        label = r.text(d["label"], f"{at}.label", empty=False)
        members = r.integer(d["members"], f"{at}.members", 1)
        successes = r.integer(d["successes"], f"{at}.successes", 0)
        if successes > members:
            raise r.fail(f"{at}.successes", f"{successes} is more than members {members}")
        low, high = r.unit(d["low"], f"{at}.low"), r.unit(d["high"], f"{at}.high")
        if low > high:
            raise r.fail(f"{at}.low", f"low {low} is above high {high}")
        positions = None
        if d["positions"] is not None:
            rows = r.array(d["positions"], f"{at}.positions")
            if not rows:
                raise r.fail(f"{at}.positions", "expected at least one point")
            points = []
            for j, row in enumerate(rows):
                xyz = r.array(row, f"{at}.positions[{j}]", 3)
                points.append([r.number(v, f"{at}.positions[{j}][{k}]") for k, v in enumerate(xyz)])
            positions = np.array(points, dtype=np.float64)
        orientations = None
        if d["orientations"] is not None:
            if positions is None:
                raise r.fail(f"{at}.orientations", "orientations without positions")
            rows = r.array(d["orientations"], f"{at}.orientations", len(positions))
            quats = []
            for j, row in enumerate(rows):
                xyzw = r.array(row, f"{at}.orientations[{j}]", 4)
                q = [r.number(v, f"{at}.orientations[{j}][{k}]") for k, v in enumerate(xyzw)]
                if abs(math.sqrt(sum(v * v for v in q)) - 1.0) > 1e-6:
                    raise r.fail(f"{at}.orientations[{j}]", f"expected a unit quaternion, got {q}")
                quats.append(q)
            orientations = np.array(quats, dtype=np.float64)
        radius = r.number(d["radius"], f"{at}.radius")
        if radius < 0:
            raise r.fail(f"{at}.radius", f"expected a number >= 0, got {radius}")
        out.append(
            ClusterSummary(
                label,
                members,
                successes,
                low,
                high,
                r.text(d["description"], f"{at}.description"),
                positions,
                orientations,
                radius,
            )
        )
    labels = [c.label for c in out]
    if len(set(labels)) != len(labels):
        raise r.fail("$.clusters", "a cluster label appears twice")
    return out


def _read_cv(r: _Reader, data: Any) -> CrossValidation | None:
    if data is None:
        return None
    at = "$.cross_validation"
    lists = (
        "tree", "baseline", "tree_balanced", "baseline_balanced", "tree_brier", "baseline_brier",
    )  # fmt: skip
    means = (
        "accuracy", "baseline_accuracy", "balanced_accuracy", "baseline_balanced_accuracy",
        "brier", "baseline_brier_score",
    )  # fmt: skip
    d = r.obj(data, at, ("folds", *lists), means)
    folds = r.integer(d["folds"], f"{at}.folds", 2)
    values = {
        k: tuple(
            r.unit(v, f"{at}.{k}[{i}]") for i, v in enumerate(r.array(d[k], f"{at}.{k}", folds))
        )
        for k in lists
    }
    return CrossValidation(folds, *(values[k] for k in lists))


def _read_evaluation(r: _Reader, data: Any) -> Evaluation | None:
    if data is None:
        return None
    at = "$.held_out"
    keys = (
        "n", "accuracy", "baseline", "balanced_accuracy", "baseline_balanced", "brier",
        "baseline_brier", "ids", "p_success", "succeeded", "excluded", "notes",
    )  # fmt: skip
    d = r.obj(data, at, keys)
    n = r.integer(d["n"], f"{at}.n", 1)
    ids = tuple(
        r.text(v, f"{at}.ids[{i}]") for i, v in enumerate(r.array(d["ids"], f"{at}.ids", n))
    )
    p = tuple(
        r.unit(v, f"{at}.p_success[{i}]")
        for i, v in enumerate(r.array(d["p_success"], f"{at}.p_success", n))
    )
    ok = []
    for i, v in enumerate(r.array(d["succeeded"], f"{at}.succeeded", n)):
        if not isinstance(v, bool):
            raise r.fail(f"{at}.succeeded[{i}]", f"expected true or false, got {v!r:.60}")
        ok.append(v)
    return Evaluation(
        n,
        r.unit(d["accuracy"], f"{at}.accuracy"),
        r.unit(d["baseline"], f"{at}.baseline"),
        r.unit(d["balanced_accuracy"], f"{at}.balanced_accuracy"),
        r.unit(d["baseline_balanced"], f"{at}.baseline_balanced"),
        r.unit(d["brier"], f"{at}.brier"),
        r.unit(d["baseline_brier"], f"{at}.baseline_brier"),
        ids,
        p,
        tuple(ok),
        r.counts(d["excluded"], f"{at}.excluded"),
        r.counts(d["notes"], f"{at}.notes"),
    )


def from_dict(data: Any, *, source: str = "") -> OutcomeModel:
    """The model that :meth:`OutcomeModel.to_dict` made ``data`` from, validated.

    Raises
    ------
    RecordError
        A missing or unknown key, a value of the wrong type, a tree that is not a
        tree, a column or cluster that does not fit; ``location`` is the JSON path.
    FormatError
        Not a robomem outcome model, or a version this robomem does not read.
    """
    r = _Reader(source)
    if not isinstance(data, dict):
        raise FormatError(
            f"expected a JSON object (a robomem outcome model), got {type(data).__name__}",
            source=source or None,
        )
    if data.get("format") != MODEL_FORMAT:
        raise FormatError(
            f"not a robomem outcome model: format is {data.get('format')!r}, expected "
            f"{MODEL_FORMAT!r}",
            source=source or None,
            location="$.format",
        )
    if data.get("version") != MODEL_VERSION:
        raise FormatError(
            f"outcome model version {data.get('version')!r}; this robomem reads version "
            f"{MODEL_VERSION}",
            source=source or None,
            location="$.version",
        )
    keys = (
        "format", "version", "task", "frame", "reference", "columns", "groups", "unused",
        "tree", "clusters", "min_reach", "shape", "orientation_scale", "training", "params",
        "cross_validation",
        "cv_skipped", "held_out",
    )  # fmt: skip
    d = r.obj(data, "$", keys, ("rules",))
    columns = _read_columns(r, d["columns"])
    groups = [r.text(g, f"$.groups[{i}]") for i, g in enumerate(r.array(d["groups"], "$.groups"))]
    for i, g in enumerate(groups):
        if g not in FEATURE_GROUPS:
            raise r.fail(
                f"$.groups[{i}]", f"expected one of {', '.join(FEATURE_GROUPS)}, got {g!r}"
            )
    for i, c in enumerate(columns):
        if c.group not in groups:
            raise r.fail(f"$.columns[{i}].group", f"group {c.group!r} is not in $.groups")
    unused = d["unused"]
    if not isinstance(unused, dict):
        raise r.fail("$.unused", f"expected a JSON object, got {type(unused).__name__}")
    unused = {r.text(k, "$.unused"): r.text(v, f"$.unused.{k}") for k, v in unused.items()}
    tree = _read_tree(r, d["tree"], len(columns))
    clusters = _read_clusters(r, d["clusters"])
    labels = {c.label for c in clusters}
    for i, c in enumerate(columns):
        if c.group == "approach" and c.value not in labels:
            raise r.fail(
                f"$.columns[{i}].value", f"approach {c.value!r} is not a cluster in $.clusters"
            )
    min_reach = r.number(d["min_reach"], "$.min_reach")
    if min_reach < 0:
        raise r.fail("$.min_reach", f"expected a number >= 0, got {min_reach}")
    shape = r.text(d["shape"], "$.shape")
    if shape not in ("pose", "positions"):
        raise r.fail("$.shape", f"expected 'pose' or 'positions', got {shape!r}")
    scale = r.number(d["orientation_scale"], "$.orientation_scale")
    if scale <= 0:
        raise r.fail("$.orientation_scale", f"expected a number > 0, got {scale}")
    if shape == "pose":
        for i, summary in enumerate(clusters):
            if summary.positions is not None and summary.orientations is None:
                raise r.fail(f"$.clusters[{i}].orientations", "a pose model needs orientations")
    training = r.obj(d["training"], "$.training", ("episodes", "succeeded", "failed", "excluded"))
    n = r.integer(training["episodes"], "$.training.episodes", 1)
    ok = r.integer(training["succeeded"], "$.training.succeeded", 0)
    bad = r.integer(training["failed"], "$.training.failed", 0)
    if ok + bad != n:
        raise r.fail("$.training", f"succeeded {ok} + failed {bad} is not episodes {n}")
    if int(tree.n_samples[0]) != n:
        raise r.fail("$.tree.n_samples[0]", f"the root holds {tree.n_samples[0]}, not {n}")
    excluded = r.counts(training["excluded"], "$.training.excluded")
    params = d["params"]
    if not isinstance(params, dict):
        raise r.fail("$.params", f"expected a JSON object, got {type(params).__name__}")
    return OutcomeModel(
        task=r.text(d["task"], "$.task"),
        frame=r.text(d["frame"], "$.frame"),
        reference=r.text(d["reference"], "$.reference"),
        columns=tuple(columns),
        groups=tuple(groups),
        unused=unused,
        tree=tree,
        clusters=tuple(clusters),
        min_reach=min_reach,
        shape=shape,
        orientation_scale=scale,
        training={"episodes": n, "succeeded": ok, "failed": bad, "excluded": excluded},
        params=dict(params),
        cross_validation=_read_cv(r, d["cross_validation"]),
        cv_skipped=r.maybe_text(d["cv_skipped"], "$.cv_skipped"),
        held_out=_read_evaluation(r, d["held_out"]),
    )


def load(path: str | os.PathLike[str]) -> OutcomeModel:
    """Read a model file written by :meth:`OutcomeModel.save`, validating everything.

    Raises
    ------
    SourceNotFoundError
        No such file.
    FormatError
        Not JSON, or not a robomem outcome model of a version this robomem reads.
    RecordError
        An invalid element, named by its JSON path (e.g. ``$.tree.threshold[3]``).
    """
    file = Path(path)
    source = str(path)
    if not file.is_file():
        raise SourceNotFoundError("no such model file", source=source)
    try:
        text = file.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise FormatError(f"not UTF-8 text ({exc.reason})", source=source) from None

    def no_constants(name: str) -> Any:
        raise FormatError(f"{name} is not a JSON number", source=source)

    try:
        data = json.loads(text, parse_constant=no_constants)
    except json.JSONDecodeError as exc:
        raise FormatError(
            f"not JSON: {exc.msg}", source=source, location=f"line {exc.lineno} column {exc.colno}"
        ) from None
    return from_dict(data, source=source)
