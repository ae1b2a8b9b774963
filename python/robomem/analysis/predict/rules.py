"""A tree's leaves in words: :class:`Rule`, one per leaf, its conditions merged per feature.

Thresholds are written to three significant digits, rounded so that every number
written to the printed precision goes the way the rule says (:func:`_fmt`); one-hot
splits become "the object is a cup", "the approach is not cluster 2".
:meth:`OutcomeModel.rules <robomem.analysis.predict.OutcomeModel.rules>` and
:func:`~robomem.analysis.predict.predict` give them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from decimal import ROUND_FLOOR, Decimal

import numpy as np

from robomem.analysis.outcomes import NOISE
from robomem.analysis.predict.clusters import ClusterSummary
from robomem.analysis.predict.features import Column, _label_order
from robomem.analysis.predict.tree import _NO_CHILD, TreeArrays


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


def _rules(
    tree: TreeArrays, columns: Sequence[Column], summaries: Sequence[ClusterSummary]
) -> list[Rule]:
    """Every leaf of ``tree`` as a rule in words, in the tree's order (left first)."""
    clusters = {c.label: c for c in summaries}
    out: list[Rule] = []
    stack: list[tuple[int, tuple[tuple[int, bool], ...]]] = [(0, ())]
    while stack:
        node, path = stack.pop()
        if tree.left[node] != _NO_CHILD:
            stack.append((int(tree.right[node]), (*path, (node, False))))
            stack.append((int(tree.left[node]), (*path, (node, True))))
            continue
        p = float(tree.p_success([node])[0])
        v = tree.value[node]
        out.append(
            Rule(
                _phrases(path, columns, tree, clusters),
                bool(v[1] > v[0]),
                p,
                int(tree.n_samples[node]),
                int(tree.n_succeeded[node]),
                node,
            )
        )
    return out
