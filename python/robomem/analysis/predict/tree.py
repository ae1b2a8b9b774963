"""The fitted decision tree as plain arrays: :class:`TreeArrays`, and how a sample walks it.

A model keeps scikit-learn's ``tree_`` as arrays (plus the training episodes at each
node), so that a tree read back from JSON predicts by walking them, as scikit-learn does:
a sample goes left when its value, rounded to float32, is at most the node's threshold.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from robomem.errors import UsageError

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: A leaf of scikit-learn's tree: no feature, no children.
_LEAF_FEATURE = -2
_NO_CHILD = -1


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
