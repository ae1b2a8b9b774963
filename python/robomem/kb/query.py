"""The query of a motion KB: which stored motions fit a move, in which order.

**The query** (:meth:`~robomem.kb.MotionKB.query`): given a start ``s`` and a goal
``g``, with ``Δ = |g − s|``, the *candidates* are the stereotypes under the key whose own
``Δ' = |e' − s'|`` satisfies ``|Δ − Δ'| ≤ eps_delta`` (the seed's first step: motions
that cover about the same distance), ranked by the score

    ``score = |s' − s| + |e' − g|``   (Euclidean, metres; lower is better)

of how well their start and end match the given ones; ties go to the smaller
``|Δ − Δ'|``, then to the smaller id (the motion stored first). At most ``limit`` come
back. For the query the KB keeps, per ``(task, frame)``, the ``Δ'`` of every stereotype
sorted (with their ids, starts and ends) in memory, loaded on the first query and again
only after the file changed (``PRAGMA data_version``, or a write through this object);
the candidates are a bisected slice of it, so a query costs ``O(log N + C)`` for ``N``
stored and ``C`` candidates, and only the arrays of the ``limit`` returned are read from
the file (and kept, decoded, until it changes: up to 1,024 motions). Lengths are
computed as ``sqrt((x² + y²) + z²)`` in that order, so that any implementation doing
the same gets the same ranking bit for bit.

This module holds the index of one key (``_KeyIndex``), the length (``_norm3``), the
ranking of the candidates (``_rank``: one pass in Rust a key, then merged), the check of
a point (:func:`check_point`) and the error of a key under which nothing is stored
(:class:`UnknownKeyError`); :class:`~robomem.kb.MotionKB` keeps the indices and reads
the motions.
"""

from __future__ import annotations

import builtins
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from robomem import _core
from robomem.errors import UsageError

__all__ = ["UnknownKeyError", "check_point"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


class UnknownKeyError(UsageError):
    """A query for a task kind, frame, reference or robot under which nothing is stored."""


@dataclass(frozen=True)
class _KeyIndex:
    """The motions of one key, sorted by (delta, id)."""

    delta: FloatArray
    ids: IntArray
    points: FloatArray  # (6, k): the rows start x, y, z and end x, y, z, each contiguous


def _norm3(v: FloatArray) -> FloatArray:
    """``sqrt((x² + y²) + z²)`` along the last axis, in exactly that order."""
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return np.asarray(np.sqrt((x * x + y * y) + z * z), dtype=np.float64)


def check_point(value: npt.ArrayLike, name: str) -> FloatArray:
    """``value`` as a finite float64 point of shape (3,); else a UsageError naming it."""
    # already checked (recall checks, then query and adapt again): no copy, no numpy call
    if (
        type(value) is np.ndarray
        and value.dtype == np.float64
        and value.shape == (3,)
        and math.isfinite(value[0])
        and math.isfinite(value[1])
        and math.isfinite(value[2])
    ):
        return value
    try:
        p = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise UsageError(f"{name} must be 3 numbers (x, y, z), not {value!r}") from None
    if p.shape != (3,):
        raise UsageError(f"{name} must be 3 numbers (x, y, z), got shape {p.shape}")
    if not np.isfinite(p).all():
        raise UsageError(f"{name} must be finite, got {p.tolist()}")
    return p


def _rank(
    groups: Sequence[_KeyIndex],
    s: FloatArray,
    g: FloatArray,
    given: float,
    eps: float,
    limit: int,
) -> builtins.list[tuple[int, float, float, float, float, float]]:
    """The ``limit`` best candidates of ``groups``, best first: ``(id, score, Δ',
    |Δ − Δ'|, start distance, end distance)``.

    Each group's window (bisected a little wider than ``eps``, then the exact test) is
    ranked by the core (``robomem_core::recall::rank``, one pass in Rust); the groups'
    best are then merged by the same order: score, then ``|Δ − Δ'|``, then id.
    """
    start, goal = (float(s[0]), float(s[1]), float(s[2])), (float(g[0]), float(g[1]), float(g[2]))
    found = []
    for index in groups:
        found += _core.recall_rank(
            index.delta, index.ids, index.points, start, goal, given, eps, limit
        )
    if len(groups) > 1:
        found.sort(key=lambda row: (row[1], row[3], row[0]))
    return found[:limit]
