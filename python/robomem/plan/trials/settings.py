"""The settings of a planning trial, and the task, hand and base frame its problems are in."""

from __future__ import annotations

from dataclasses import dataclass

#: The task, the frame and the reference of every trial problem (the Panda's grasp
#: approach): what the memory planner recalls and remembers.
KEY = {"task": "GRASP", "frame": "panda_hand", "reference": "panda_link0"}


@dataclass(frozen=True)
class TrialSettings:
    """What every method of a trial shares, as ``docs/benchmarks.md`` measured it.

    Attributes
    ----------
    time_limit : float
        Seconds a query for OMPL's planners (and the memory planner's fallback).
    ik_restarts : int
        Restarts of the simulator's goal IK for (a) and (b).
    position_tolerance, angle_tolerance : float
        How close (m, rad) a path's end must be to the goal pose for the referee.
    warmups : int
        Problems of each batch run by every method before the timed ones (not counted).
    post_process : bool
        Post-process every accepted path (``robomem.plan.timing.post_process``); when
        off, the path is timed by the simulator's trapezoidal profile instead.
    post_attempts : int
        Shortcut attempts of the post-processing.
    post_max_empty : int or None
        Shortcutting stops after this many attempts in a row that shortened nothing
        (OMPL's ``maxEmptySteps``); None: every attempt.
    half_speed : bool
        Post-process at half the URDF's velocities and 3 rad/s² (issue 7's execution
        limits) instead of the URDF's velocities and Franka's datasheet accelerations.
    """

    time_limit: float = 5.0
    ik_restarts: int = 20
    position_tolerance: float = 1e-3
    angle_tolerance: float = 1e-2
    warmups: int = 2
    post_process: bool = True
    post_attempts: int = 10
    post_max_empty: int | None = None
    half_speed: bool = False
