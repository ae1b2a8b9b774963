"""The memory planner's settings: :class:`PlannerSettings`."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PlannerSettings:
    """The memory planner's settings, as ``docs/benchmarks.md`` measured them.

    Attributes
    ----------
    eps_delta : float
        Recall tolerance on ``|Δ − Δ'|`` (metres).
    limit : int
        Candidates recalled at most.
    spacing : float
        Metres between the points of a candidate's hand path followed by IK.
    thin_tolerance : float
        Douglas–Peucker tolerance in joint space (rad) when a joint path is thinned.
    goal_restarts : int
        Random IK seeds tried for goal postures (after the remembered ones).
    postures : int
        Goal postures for the backward options.
    extra_postures : int
        More postures tried when those give no free path.
    batch : int
        Candidates whose options are sorted together.
    coarse : int
        Every ``coarse``-th configuration of a motion is checked first.
    posture_separation : float
        Joint-space distance (rad) below which two postures are the same.
    paths : int
        Remembered joint paths tried at most (step 0), the nearest ends first.
    path_radius : float
        Metres: a remembered path whose tip ends farther from the goal is not tried.
    offline_attempts : int
        Shortcut attempts on a path when it is remembered (offline, not timed).
    direct : bool
        Try a straight joint motion from the start to the goal before following any
        candidate (step 2): to where the first candidate's forward IK ends, or to the
        goal configuration IK finds from the start, the quicker first.
    """

    eps_delta: float = 0.15
    limit: int = 10
    spacing: float = 0.06
    thin_tolerance: float = 0.2
    goal_restarts: int = 20
    postures: int = 2
    extra_postures: int = 3
    batch: int = 2
    coarse: int = 4
    posture_separation: float = 0.3
    paths: int = 3
    path_radius: float = 0.15
    offline_attempts: int = 200
    direct: bool = True
