"""Post-processing shared by every planner: shortcutting, smoothing, time-optimal timing.

A planner (OMPL's RRTConnect, the memory planner) gives a piecewise-linear joint path: its
waypoints are joined by straight joint-space segments that were checked for collisions.
Executing it as it is means stopping at every waypoint. Three steps make it fast:

1. :func:`shortcut` joins random pairs of points of the path by a straight segment when
   that segment is collision free (checked densely through an :class:`IsFree` callable),
   so detours and zig-zags go.
2. :func:`time_parameterize` smooths the corners: a cubic spline through points on the
   segments, ``blend`` rad before and after each corner (the corner itself is left out),
   so the motion rounds each corner within about ``blend`` of it instead of stopping.
3. It times the spline time-optimally under the joint velocity and acceleration limits
   with TOPP-RA (the ``toppra`` package: reachability analysis on a grid of the path
   parameter, constant acceleration between grid points) and samples it at a fixed
   control rate.

The spline leaves the checked segments near the corners, so it is checked corner by
corner: its samples (at most ``resolution`` apart in joint space) near each corner must
stay within ``max_deviation`` of the path's segments, within the joint limits and, when
``is_free`` is given, be free. Where they are not, that corner's blend is halved
(``retries`` times), and then the motion stops at that corner: the path is split there
and each piece is timed from rest to rest, a straight segment exactly on the path. When
every corner is a stop, ``interpolation == "linear"``: never a corner cut unchecked.

:func:`post_process` does all three and checks the result whole: a shortcut or a rounded
corner that passed its own discrete checks can still graze an obstacle between them, and
then the planned path itself is timed, at rest at every waypoint.

Why TOPP-RA and not ruckig: ruckig's open-source version times a motion between two
states (intermediate waypoints are in its commercial version or its cloud service only),
and without waypoints it does not follow the path: a collision-checked path can only be
kept by stopping at every waypoint, the very thing to avoid. TOPP-RA times a given path
geometry, so the spline (checked as above) is followed as it is. It bounds velocity and
acceleration, not jerk: :attr:`JointLimits.jerk` is kept for tools that do.

The modules, bottom to top, each importing only those before it:

- :mod:`~robomem.plan.timing.free`: :class:`IsFree`, :func:`is_free_from`.
- :mod:`~robomem.plan.timing.limits`: :class:`JointLimits` (URDF + datasheet
  accelerations), :data:`PANDA_ACCELERATION`, :data:`PANDA_JERK`.
- :mod:`~robomem.plan.timing.paths`: joint paths checked, without repeats, densified
  (:func:`densify`), their lengths and distances to them.
- :mod:`~robomem.plan.timing.shortcut`: :func:`shortcut`, :class:`Shortcut`.
- :mod:`~robomem.plan.timing.trajectory`: :class:`JointTrajectory`.
- :mod:`~robomem.plan.timing.topp`: TOPP-RA timing with rounded corners,
  :func:`time_parameterize`.
- :mod:`~robomem.plan.timing.post`: :func:`post_process`.

>>> import numpy as np
>>> limits = JointLimits(
...     lower=[-3.0, -3.0], upper=[3.0, 3.0], velocity=[1.0, 1.0], acceleration=[2.0, 2.0]
... )
>>> trajectory = time_parameterize([[0.0, 0.0], [2.0, 0.0]], limits)
>>> round(trajectory.duration, 2)  # 0.5 s up to 1 rad/s, 1.5 s cruise, 0.5 s down
2.5
"""

from __future__ import annotations

from robomem.plan.timing.free import IsFree, is_free_from
from robomem.plan.timing.limits import PANDA_ACCELERATION, PANDA_JERK, JointLimits
from robomem.plan.timing.paths import densify
from robomem.plan.timing.post import post_process
from robomem.plan.timing.shortcut import Shortcut, shortcut
from robomem.plan.timing.topp import _import_toppra as _import_toppra
from robomem.plan.timing.topp import time_parameterize
from robomem.plan.timing.trajectory import JointTrajectory

__all__ = [
    "PANDA_ACCELERATION",
    "PANDA_JERK",
    "IsFree",
    "JointLimits",
    "JointTrajectory",
    "Shortcut",
    "densify",
    "is_free_from",
    "post_process",
    "shortcut",
    "time_parameterize",
]
