"""Stereotypical motions: one representative trajectory for a cluster of trajectories.

A cluster of similar motions (say the GRASPs of one cluster of
:class:`~robomem.shapes.estimators.TrajectoryDBSCAN`) becomes something a robot can follow once it
is averaged into one motion, its *stereotype*. :func:`stereotype` does it five ways:

``"union"`` (the seed's method)
    Every member's times are taken relative to its own start; the stereotype's times
    are the union of all of them. At each of these times a member without a point there
    is interpolated linearly between its neighbouring points, and past its end it holds
    its last point; the stereotype is the (weighted) mean of the members, point by point.
    All members are averaged at once, not pairwise. Times closer than a nanosecond
    (relative to the duration, for motions longer than a second) count as one.
``"stretch"`` (the seed's improvement)
    First each member's times are scaled to one duration,
    ``t_new = t_first + (t_old − t_first) · L / (t_last − t_first)``, with ``L`` the
    duration of the longest member (``stretch_to="longest"``), the shortest
    (``"shortest"``) or the mean (``"mean"``); then as ``"union"``. Shortening a motion
    asks the robot for higher speeds, which it may not reach: ``"longest"`` is the
    default for that reason.
``"dba"`` (DTW barycenter averaging, Petitjean et al. 2011; the kernel is in the Rust
core)
    Starting from the cluster's medoid (the member of least weighted sum of DTW costs to
    the others), every member is aligned to the current average by DTW and each point of
    the average is replaced by the weighted mean of the member points aligned to it,
    until the objective, the weighted sum of the DTW costs, improves by less than
    ``tol`` (relative) or after ``max_iter`` rounds. It never increases from one round
    to the next. ``length`` chooses the number of points ("medoid", "mean", "longest" or
    a number; the medoid resampled linearly). With ``anchor_ends=True`` (the default)
    the first and last points are held at the weighted means of the members' first and
    last points, where the seed's average puts them: plain DBA lets every member point
    aligned to the first or last point pull it, and its ends drift into the motion. The
    times of a point are the weighted mean of the times of the member points aligned
    to it (relative to each member's start); consecutive points that end up at the same
    time (members that stay on one point for two points of the average) are merged.
    A DBA barycenter is jagged where the members lie apart: neighbouring points average
    different subsets of member points, and the path it traces can be several times
    longer than any member's.
``"warp"`` (DBA's alignment, the seed's averaging)
    DBA as above gives, for every member, its *clock*: at each point of the
    barycenter, the mean time of the member points aligned to it, from 0 to the
    member's duration. The common clock is the weighted mean of the members' clocks.
    Each member is re-timed through its own clock onto the common one (a piecewise
    linear, non-decreasing map of its times), then averaged as ``"union"`` does, at the
    common clock's times: a non-linear ``"stretch"`` chosen by DTW. Every member is
    interpolated along its own path, so the average is as smooth as the members are;
    it starts and ends at the members' mean start and end.
``"curve"`` (the DTW curve; the rounds are in the Rust core)
    The polyline whose ``length`` points, spaced evenly along it, are closest to the
    members: it minimises the weighted mean DTW distance from those points to the
    members, so it judges the path a stereotype traces and not how its points are
    spread along it (members sampled in time crowd their points where the robot moves
    slowly). From the ``"stretch"`` average, each round aligns every member to the
    evenly spaced points by DTW and, with those alignments fixed, solves a least
    squares for the polyline's vertices, each member weighted by the inverse of its
    distance (Weiszfeld's iteration: the sum of distances decreases, not of their
    squares), the first and last vertices held at the members' mean start and end. A
    round is damped towards the previous vertices, and kept no longer than the
    members' mean path: the distance alone would reward zig-zags, which put more
    evenly spaced points where the members linger. The rounds stop when one does not
    lower the lowest distance so far by ``tol``; the best curve is returned. Its times
    follow the members' progress: at a fraction of its path, the members' mean time of
    reaching that fraction of theirs (from 0 to their mean duration, at speeds like
    theirs). Its orientations, spread and tube come from its final alignment, as DBA's.

Which is the default was decided by the evaluation in ``benches/bench_average.py``
(``docs/benchmarks.md``): see :data:`DEFAULT_METHOD`.

Besides positions, a :class:`Stereotype` carries the mean orientation at each point
(the geodesic mean of the members' unit quaternions, aligned as the positions are), the
spread of the members about it, its start, end and ``delta = |end − start|``, the
member ids, the parameters that made it and its members' success rate. (It is defined
in :mod:`robomem.model`, with the other values, so that the motion KB stores it without
this module; ``robomem.average.Stereotype`` is the same class.)

Post-processing, on stereotypes or trajectories: :func:`smooth` (a smoothing spline per
coordinate) and :func:`simplify` (Ramer-Douglas-Peucker in 3-D, or keeping the timing),
each reporting how far it moved the motion.

The modules, each importing only those listed before it: ``members`` (the members read
and checked), ``orientation`` (:func:`quaternion_mean`), ``spread`` (standard deviation
and tube), ``pointwise`` (``"union"``, ``"stretch"``, and ``"warp"``'s averaging),
``alignment`` (what DTW alignments to an average give), ``dba`` (``"dba"``, ``"warp"``),
``curve`` (``"curve"``), ``smooth`` (:func:`smooth`, :func:`simplify`); this package holds
:func:`stereotype` and :data:`DEFAULT_METHOD`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal, TypeAlias

import numpy as np
import numpy.typing as npt

from robomem.average.curve import _curve
from robomem.average.dba import _dba
from robomem.average.members import Member, _members
from robomem.average.orientation import quaternion_mean
from robomem.average.pointwise import _stretched, _union
from robomem.average.smooth import simplify, smooth
from robomem.errors import UsageError
from robomem.model import Stereotype

__all__ = [
    "DEFAULT_METHOD",
    "Member",
    "Stereotype",
    "quaternion_mean",
    "simplify",
    "smooth",
    "stereotype",
]

Method: TypeAlias = Literal["union", "stretch", "dba", "warp", "curve"]

DEFAULT_METHOD: Method = "curve"
"""The method :func:`stereotype` uses unless told otherwise: ``"curve"``.

Chosen by ``benches/bench_average.py`` (figures in ``docs/benchmarks.md``): of the
methods here it was the closest to its members everywhere, by the mean DTW distance
after arc-length resampling: 11.0 % closer than ``"union"`` on the simulated GRASPs
(``"warp"`` 6.2 %, DBA and tslearn's DBA 4–5 % farther than ``"union"``), 5.8 % on
ArticularyWordRecognition and 8.7 % on LIBRAS (tslearn's DBA 5.0 % and 5.7 %), at
11–18× tslearn's speed. It starts and ends exactly where ``"union"`` does, at the
members' mean start and end, and its path is no longer than its members' mean path (a
DBA barycenter traced paths 3× longer than its members' on the simulated GRASPs, a
jagged motion no robot should follow).
"""

_METHODS = ("union", "stretch", "dba", "warp", "curve")
# (max_iter, tol): for "dba" and "warp", then for "curve" (whose rounds cost an alignment
# each and settle within a few; see robomem_core::curve).
_ROUNDS = ((30, 1e-5), (8, 3e-3))
_STRETCH = ("longest", "shortest", "mean")


def stereotype(
    members: Sequence[Member],
    method: Method = DEFAULT_METHOD,
    *,
    times: Sequence[npt.ArrayLike] | None = None,
    weights: npt.ArrayLike | None = None,
    stretch_to: Literal["longest", "shortest", "mean"] = "longest",
    length: int | Literal["medoid", "mean", "longest"] | None = None,
    max_iter: int | None = None,
    tol: float | None = None,
    sakoe_chiba_radius: int | None = None,
    dim_weights: Sequence[float] | None = None,
    anchor_ends: bool = True,
    coverage: float = 0.9,
    n_jobs: int | None = None,
) -> Stereotype:
    """The stereotypical motion of ``members``.

    Parameters
    ----------
    members : sequence of Trajectory or array_like of shape (n_points_i, d)
        The motions to average (a cluster). Arrays take their times from ``times``.
    method : {"union", "stretch", "dba", "warp", "curve"}
        See the module docstring; the default is :data:`DEFAULT_METHOD`.
    times : sequence of array_like, optional
        For array members: each member's times (strictly increasing); by default the
        point index ``0, 1, 2, …``.
    weights : array_like of shape (n_members,), optional
        Member weights (``≥ 0``, not all 0); by default all 1.
    stretch_to : {"longest", "shortest", "mean"}
        ``"stretch"`` only: the duration every member is scaled to.
    length : int or {"medoid", "mean", "longest"}, optional
        ``"dba"``, ``"warp"`` and ``"curve"``: the number of points of the barycenter
        or curve (before merging points of equal time); by default ``"medoid"`` for
        ``"dba"`` and ``"warp"``, ``"mean"`` for ``"curve"`` (which has no medoid).
    max_iter, tol : int, float, optional
        ``"dba"``, ``"warp"`` and ``"curve"``: at most ``max_iter`` rounds, stopping
        once the objective improves by at most ``tol`` relative (``"curve"``: improves
        on its lowest so far). By default 30 and ``1e-5``, for ``"curve"`` 8 and
        ``3e-3``.
    sakoe_chiba_radius, dim_weights : int or None, sequence of float or None
        ``"dba"``, ``"warp"`` and ``"curve"``: the DTW Sakoe-Chiba radius and per-dimension weights
        of the alignments (see :func:`robomem.shapes.metrics.dtw`).
    anchor_ends : bool
        ``"dba"`` and ``"warp"``: hold the barycenter's first and last points at the
        members' mean first and last points (the ``"warp"`` average starts and ends
        there in any case).
    coverage : float
        In ``(0, 1]``: the fraction of the members ``tube_radius`` covers.
    n_jobs : int, optional
        Threads for the alignments of ``"dba"``, ``"warp"`` and ``"curve"`` (``None``
        for one per core).

    Returns
    -------
    Stereotype

    Raises
    ------
    UsageError
        No members, members of different dimensions, bad weights or times, an unknown
        method or option.

    Examples
    --------
    Two one-dimensional motions sampled at different times (the seed's example):

    >>> a = np.array([[0.0], [2.0]])
    >>> b = np.array([[0.0], [1.0], [4.0]])
    >>> s = stereotype([a, b], "union", times=[[0.0, 2.0], [0.0, 1.0, 3.0]])
    >>> s.times.tolist(), s.positions[:, 0].tolist()
    ([0.0, 1.0, 2.0, 3.0], [0.0, 1.0, 2.25, 3.0])
    """
    if method not in _METHODS:
        raise UsageError(f"method must be one of {', '.join(_METHODS)}, not {method!r}")
    if stretch_to not in _STRETCH:
        raise UsageError(f"stretch_to must be one of {', '.join(_STRETCH)}, not {stretch_to!r}")
    if not (0.0 < coverage <= 1.0):
        raise UsageError(f"coverage must be in (0, 1], not {coverage!r}")
    max_iter = _ROUNDS[method == "curve"][0] if max_iter is None else max_iter
    tol = _ROUNDS[method == "curve"][1] if tol is None else tol
    if isinstance(max_iter, bool) or not isinstance(max_iter, int) or max_iter < 0:
        raise UsageError(f"max_iter must be an integer >= 0, not {max_iter!r}")
    if not (np.isfinite(tol) and tol >= 0):
        raise UsageError(f"tol must be a number >= 0, not {tol!r}")
    m = _members(members, times, weights)
    params: dict[str, Any] = {"method": method}
    if method in ("dba", "warp", "curve"):
        threads = 0 if n_jobs is None else int(n_jobs)
        if threads < 0:
            raise UsageError(f"n_jobs must be >= 1 or None, not {n_jobs!r}")
        if length is None:
            length = "mean" if method == "curve" else "medoid"
        shared: dict[str, Any] = {
            "length": length,
            "max_iter": max_iter,
            "tol": tol,
            "band": sakoe_chiba_radius,
            "dim_weights": dim_weights,
            "coverage": coverage,
            "n_jobs": threads,
        }
        if method == "curve":
            t, pos, quats, std, radius, info = _curve(m, **shared)
        else:
            t, pos, quats, std, radius, info = _dba(
                m, **shared, anchor_ends=anchor_ends, warp=method == "warp"
            )
            info["anchor_ends"] = anchor_ends
        params.update(
            length=length,
            max_iter=max_iter,
            tol=tol,
            sakoe_chiba_radius=sakoe_chiba_radius,
            dim_weights=None if dim_weights is None else list(dim_weights),
            **info,
        )
    else:
        member_times = m.times if method == "union" else _stretched(m.times, stretch_to)
        if method == "stretch":
            params["stretch_to"] = stretch_to
        t, pos, quats, std, radius = _union(m, member_times, coverage)
    params["coverage"] = coverage
    if weights is not None:
        params["weights"] = [float(v) for v in m.weights]
    return Stereotype(
        times=t,
        positions=pos,
        orientations=quats,
        std=std,
        tube_radius=radius,
        coverage=coverage,
        member_ids=m.ids,
        method=method,
        params=params,
        success_rate=m.success_rate,
        frame=m.frame,
        reference=m.reference,
    )
