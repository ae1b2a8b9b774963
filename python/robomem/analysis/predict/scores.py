"""How a success model is scored: accuracy, balanced accuracy, Brier, against a baseline.

:class:`CrossValidation` holds the stratified k-fold scores of the tree and of the
majority-class baseline on the same folds (:func:`_cross_validate`, run by
:func:`~robomem.analysis.predict.train`); :class:`Evaluation` a trained model measured on
other episodes (:func:`~robomem.analysis.predict.evaluate`). The scores and why there are
three are defined in ``docs/prediction.md`` ("The tree and its evaluation").
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True)
class CrossValidation:
    """Stratified k-fold scores of the tree and the baseline (``docs/prediction.md``).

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
    """A trained model measured on other episodes (:func:`~robomem.analysis.predict.evaluate`).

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


def _cross_validate(
    make: Callable[[], Any],
    x_all: FloatArray,
    y: IntArray,
    k: int,
    random_state: int,
) -> CrossValidation:
    """Stratified ``k``-fold scores of the trees ``make`` builds and of the baseline
    (scikit-learn's ``DummyClassifier("prior")``) on the same folds."""
    from sklearn.dummy import DummyClassifier
    from sklearn.model_selection import StratifiedKFold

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
    return CrossValidation(k, *(tuple(scores[key]) for key in ("t", "b", "tb", "bb", "tp", "bp")))
