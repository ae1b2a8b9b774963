"""A success model asked about a new situation: :func:`predict`.

``predict(model, object_distance=…, object_kind=…, cluster=…, start=…)`` needs only the
features the tree splits on; without ``cluster`` it tries every approach cluster and
answers best first (:class:`Predictions` of :class:`Prediction`), so that the robot can
pick its approach.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from robomem.analysis.outcomes import NOISE, NONE
from robomem.analysis.predict.features import (
    _POSE_COLUMNS,
    _START_COLUMNS,
    EpisodeFeatures,
    _finite,
    _label_order,
)
from robomem.analysis.predict.model import OutcomeModel, _plain
from robomem.analysis.predict.rules import Rule
from robomem.errors import UsageError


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
