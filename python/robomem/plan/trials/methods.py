"""The methods a trial compares: OMPL's RRTConnect and PRM, and the memory planner."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from robomem.plan.trials.problems import Problem, goal_ik
from robomem.plan.trials.settings import KEY, TrialSettings

if TYPE_CHECKING:
    from robomem.plan.memory import PlannerSettings


@dataclass
class Outcome:
    """What one method did on one problem."""

    seconds: float
    path: np.ndarray | None
    note: str = ""
    fallback: bool = False
    checks: int = 0
    extra: dict[str, Any] = field(default_factory=dict)
    #: seconds of the shared post-processing (shortcut, smoothing, timing), 0 without
    post_seconds: float = 0.0
    #: the post-processed trajectory (robomem.plan.timing.JointTrajectory), if any
    trajectory: Any = None


def run_rrt(
    world: Any, checker: Any, problem: Problem, seed: int, settings: TrialSettings
) -> Outcome:
    """(a) RRTConnect from scratch: the goal IK, then ``plan_rrt_connect``, simplified."""
    from robomem.sim import plan_rrt_connect
    from robomem.sim.episode import HOME

    begin = time.perf_counter()
    q_goal = goal_ik(world, problem, seed, settings.ik_restarts)
    if q_goal is None:
        return Outcome(time.perf_counter() - begin, None, "no goal IK")
    path = plan_rrt_connect(
        world,
        np.asarray(HOME),
        q_goal,
        time_limit=settings.time_limit,
        seed=seed,
        checker=checker,
    )
    seconds = time.perf_counter() - begin
    if path is None:
        return Outcome(seconds, None, "no plan within the time limit")
    return Outcome(seconds, path.configurations)


def run_prm(world: Any, prm: Any, problem: Problem, seed: int, settings: TrialSettings) -> Outcome:
    """(b) PRM, its roadmap kept across the problems: the goal IK, then a query."""
    from robomem.sim.episode import HOME

    begin = time.perf_counter()
    q_goal = goal_ik(world, problem, seed, settings.ik_restarts)
    if q_goal is None:
        return Outcome(time.perf_counter() - begin, None, "no goal IK")
    path = prm.plan(np.asarray(HOME), q_goal, time_limit=settings.time_limit)
    seconds = time.perf_counter() - begin
    if path is None:
        return Outcome(seconds, None, "no plan within the time limit")
    return Outcome(seconds, path.configurations, extra={"milestones": prm.milestones})


class MemoryMethod:
    """Method (c): the library's memory planner (:class:`robomem.plan.MemoryPlanner`),
    with RRTConnect as its fallback and the simulator's IK as its last goal solver."""

    def __init__(
        self,
        kb: Any,
        chain: Any,
        world: Any,
        checker: Any,
        planner_settings: PlannerSettings,
        settings: TrialSettings,
    ) -> None:
        from robomem.plan.memory import MemoryPlanner, rrt_connect_fallback
        from robomem.sim.episode import HOME

        self.world = world
        self.settings = settings
        self.home = np.asarray(HOME, dtype=np.float64)
        self.problem: Problem | None = None
        self.planner = MemoryPlanner(
            kb,
            chain,
            checker,
            fallback=rrt_connect_fallback(world, checker, time_limit=settings.time_limit),
            goal_solver=self.goal,
            settings=planner_settings,
        )

    def goal(self, position: np.ndarray, orientation: np.ndarray, seed: int) -> Any:
        """The simulator's IK of the current problem's goal (in the map frame)."""
        assert self.problem is not None
        return goal_ik(self.world, self.problem, seed, self.settings.ik_restarts)

    def __call__(self, problem: Problem, seed: int) -> Outcome:
        self.problem = problem
        begin = time.perf_counter()
        found = self.planner.plan(
            self.home,
            problem.goal_position,
            problem.goal_orientation,
            seed=seed,
            task=KEY["task"],
            frame=KEY["frame"],
            reference=KEY["reference"],
        )
        seconds = time.perf_counter() - begin
        extra = {"how": found.how, "tried": found.tried, "source": found.source, "result": found}
        note = "" if found.path is not None else found.how
        return Outcome(seconds, found.path, note, fallback=found.fallback, extra=extra)
