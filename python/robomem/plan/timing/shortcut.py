"""Randomised, collision-checked shortcutting of a joint path: :func:`shortcut`."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from robomem.errors import UsageError
from robomem.plan.timing.free import IsFree
from robomem.plan.timing.paths import _distinct, _path, _resolution, _segment

FloatArray = npt.NDArray[np.float64]


class Shortcut(NamedTuple):
    """What :func:`shortcut` did: the new path and the configurations it checked."""

    path: FloatArray
    checks: int


def shortcut(
    path: npt.ArrayLike,
    is_free: IsFree,
    *,
    seed: int | None = 0,
    rng: np.random.Generator | None = None,
    attempts: int = 100,
    resolution: float = 0.05,
    max_empty: int | None = None,
) -> Shortcut:
    """Randomised, collision-checked shortcutting of a piecewise-linear joint path.

    Each attempt draws two points of the path uniformly by arc length; when they lie on
    different segments, the straight segment between them replaces the part of the path
    between them if every configuration on it, at most ``resolution`` apart and both
    ends included, is free. The path only ever gets shorter, keeps its ends, and every
    new segment was checked (each of its points is within ``resolution / 2`` of a free
    configuration); the kept parts are the input's (assumed checked). Before the draws
    and after them, from the start, each waypoint whose neighbours are joined by a free
    straight segment (checked alike) is removed; waypoints in a straight line are merged.

    Parameters
    ----------
    path : array_like of shape (n_waypoints, n_joints)
        The path; its first and last waypoints are kept.
    is_free : IsFree
        Whether an ``(m, n_joints)`` array of configurations is free; see
        :func:`is_free_from` for a :class:`robomem.kinematics.CollisionChecker`.
    seed : int, optional
        Seed of the random draws (same seed, same inputs → same path); ignored when
        ``rng`` is given.
    rng : numpy.random.Generator, optional
        The generator to draw from.
    attempts : int
        Number of draws (≥ 0).
    resolution : float
        The longest unchecked joint-space step of a new segment (rad, Euclidean).
    max_empty : int, optional
        Stop after this many draws in a row that did not shorten the path (≥ 1), as
        OMPL's ``PathSimplifier::shortcutPath`` does with ``maxEmptySteps``: a path that
        is already short stops costing checks. None: all ``attempts`` draws.

    Returns
    -------
    Shortcut
        ``(path, checks)``: the new waypoints, and the number of configurations given to
        ``is_free``.

    Raises
    ------
    UsageError
        A path that is not a finite ``(n, n_joints)`` array, ``attempts < 0`` or a
        resolution that is not positive.
    """
    qs = _distinct(_path(path))
    step = _resolution(resolution)
    if attempts < 0:
        raise UsageError(f"attempts must be >= 0, got {attempts}")
    if max_empty is not None and max_empty < 1:
        raise UsageError(f"max_empty must be >= 1 or None, got {max_empty}")
    generator = rng if rng is not None else np.random.default_rng(seed)
    # Waypoints whose neighbours see each other go first: a path that a few straight
    # motions can replace (a remembered motion's waypoints, often) needs no random draws.
    qs, checks = _drop_seen(qs, is_free, step)
    empty = 0
    for _ in range(attempts):
        if len(qs) < 3 or (max_empty is not None and empty >= max_empty):
            break
        empty += 1
        lengths = np.linalg.norm(np.diff(qs, axis=0), axis=1)
        ends = np.cumsum(lengths)
        total = float(ends[-1])
        u, v = np.sort(generator.uniform(0.0, total, size=2))
        i = min(int(np.searchsorted(ends, u, side="right")), len(lengths) - 1)
        j = min(int(np.searchsorted(ends, v, side="right")), len(lengths) - 1)
        if i == j:
            continue
        a = qs[i] + (u - (ends[i] - lengths[i])) / lengths[i] * (qs[i + 1] - qs[i])
        b = qs[j] + (v - (ends[j] - lengths[j])) / lengths[j] * (qs[j + 1] - qs[j])
        old = float(np.linalg.norm(qs[i + 1] - a) + np.sum(lengths[i + 1 : j]))
        old += float(np.linalg.norm(b - qs[j]))
        if float(np.linalg.norm(b - a)) >= old - 1e-9:
            continue
        candidates = np.concatenate([a[None], _segment(a, b, step)])
        checks += len(candidates)
        if not is_free(candidates):
            continue
        qs = _distinct(np.concatenate([qs[: i + 1], a[None], b[None], qs[j + 1 :]]))
        empty = 0
    # Each shortcut adds two corners; a waypoint whose neighbours see each other goes.
    qs, more = _drop_seen(qs, is_free, step)
    return Shortcut(_merge_collinear(qs), checks + more)


def _drop_seen(qs: FloatArray, is_free: IsFree, step: float) -> tuple[FloatArray, int]:
    """From the start, each waypoint whose neighbours are joined by a free straight
    segment (checked at most ``step`` apart, both ends included) removed; the path and
    the configurations checked."""
    checks = 0
    k = 1
    while k < len(qs) - 1:
        candidates = np.concatenate([qs[k - 1][None], _segment(qs[k - 1], qs[k + 1], step)])
        checks += len(candidates)
        if is_free(candidates):
            qs = np.delete(qs, k, axis=0)
        else:
            k += 1
    return qs, checks


def _merge_collinear(qs: FloatArray, tolerance: float = 1e-9) -> FloatArray:
    keep = [0]
    for k in range(1, len(qs) - 1):
        a, b, c = qs[keep[-1]], qs[k], qs[k + 1]
        ab, ac = b - a, c - a
        t = float(np.dot(ab, ac) / np.dot(ac, ac))
        if not (0.0 <= t <= 1.0 and np.linalg.norm(ab - t * ac) <= tolerance):
            keep.append(k)
    keep.append(len(qs) - 1)
    return qs[keep] if len(qs) > 1 else qs
