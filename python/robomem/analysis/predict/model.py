"""The success model: :class:`OutcomeModel`, a decision tree over an episode's features.

A model is made by :func:`~robomem.analysis.predict.train` or read back by
:func:`~robomem.analysis.predict.load`. It encodes features into its columns
(:meth:`~OutcomeModel.encode`), gives the probability of success of each row
(:meth:`~OutcomeModel.probability`, walking its :class:`TreeArrays`), its rules in words
(:meth:`~OutcomeModel.rules`, :meth:`~OutcomeModel.render`), and writes itself as JSON
(:meth:`~OutcomeModel.to_dict`, :meth:`~OutcomeModel.save`: the model file, defined in
``docs/prediction.md``).
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from robomem.analysis.predict.clusters import ClusterSummary
from robomem.analysis.predict.features import Column, EpisodeFeatures
from robomem.analysis.predict.rules import Rule, _rules
from robomem.analysis.predict.scores import CrossValidation, Evaluation
from robomem.analysis.predict.tree import _NO_CHILD, TreeArrays
from robomem.errors import UsageError

FloatArray = npt.NDArray[np.float64]

MODEL_FORMAT = "robomem-outcome-model"
MODEL_VERSION = 1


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
        return _rules(self.tree, self.columns, self.clusters)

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
