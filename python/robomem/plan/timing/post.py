"""The whole post-processing of a planner's path, checked whole: :func:`post_process`."""

from __future__ import annotations

import dataclasses

import numpy.typing as npt

from robomem.plan.timing.free import IsFree
from robomem.plan.timing.limits import JointLimits
from robomem.plan.timing.paths import densify
from robomem.plan.timing.shortcut import shortcut
from robomem.plan.timing.topp import time_parameterize
from robomem.plan.timing.trajectory import JointTrajectory


def post_process(
    path: npt.ArrayLike,
    limits: JointLimits,
    is_free: IsFree,
    *,
    seed: int | None = 0,
    attempts: int = 10,
    resolution: float = 0.05,
    dt: float = 0.02,
    blend: float = 0.15,
    max_empty: int | None = None,
) -> JointTrajectory:
    """:func:`shortcut`, then :func:`time_parameterize`, then the result checked whole.

    The trajectory's samples, joined by straight motions checked at most ``resolution``
    apart, must be free; when they are not (a shortcut or a rounded corner that passed its
    own discrete checks grazes an obstacle between them), the input path itself is timed
    at rest at every waypoint, on its own (assumed checked) segments.

    Parameters
    ----------
    path : array_like of shape (n_waypoints, limits.dof)
        A planner's path, waypoints joined by collision-checked straight segments.
    limits : JointLimits
    is_free : IsFree
    seed, attempts, max_empty
        Of :func:`shortcut`. Ten attempts gave RRTConnect's paths the shortest time to
        the task done (post-processing plus execution) in ``benches/bench_planning.py``:
        more attempts cost more checks than they save in execution (``docs/benchmarks.md``).
    resolution : float
        Of the final check (rad); the shortcuts and the rounded corners are checked at
        half of it, so that a motion that grazes an obstacle between their checks is
        seldom what the final check finds.
    dt, blend
        Of :func:`time_parameterize`.

    Returns
    -------
    JointTrajectory
        Its ``checks`` count every configuration given to ``is_free``.
    """
    fine = resolution / 2
    short = shortcut(
        path, is_free, seed=seed, attempts=attempts, resolution=fine, max_empty=max_empty
    )
    trajectory = time_parameterize(
        short.path, limits, is_free=is_free, dt=dt, blend=blend, resolution=fine
    )
    dense = densify(trajectory.positions, resolution)
    checks = short.checks + trajectory.checks + len(dense)
    if not is_free(dense):
        trajectory = time_parameterize(path, limits, dt=dt, blend=0.0)
    return dataclasses.replace(trajectory, checks=checks)
