"""A trial's run: every method on every problem of a scene, and the experience batch."""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from robomem.plan.trials.figures import SceneResult, path_figures, post_processed, referee
from robomem.plan.trials.methods import MemoryMethod, Outcome, run_prm, run_rrt
from robomem.plan.trials.problems import Problem, make_problems
from robomem.plan.trials.settings import KEY, TrialSettings

if TYPE_CHECKING:
    from robomem.plan.memory import PlannerSettings

#: The methods of a scene's first batch: (a), (b), (c).
METHODS = ("rrt", "prm", "robomem")

Method = Callable[[Problem, int], Outcome]


def run_batch(
    problems: list[Problem],
    methods: Sequence[str],
    runs: dict[str, Method],
    world: Any,
    checker: Any,
    chain: Any,
    limits: Any,
    log: Callable[[str], None],
    settings: TrialSettings,
) -> tuple[dict[str, list[Outcome]], dict[str, list[str]], dict[str, list[dict[str, float]]]]:
    """Every method on every problem: its outcome, the referee's verdict, and the figures
    of its post-processed trajectory (kept in ``outcome.trajectory``)."""
    outcomes: dict[str, list[Outcome]] = {m: [] for m in methods}
    verdicts: dict[str, list[str]] = {m: [] for m in methods}
    figures: dict[str, list[dict[str, float]]] = {m: [] for m in methods}
    count = sum(1 for p in problems if not p.warmup)
    begin = time.perf_counter()
    for problem in problems:
        world.replace_objects(problem.objects)
        seed = int(np.random.default_rng(list(problem.seed)).integers(1, 2**31 - 1))
        for m in methods:
            checker.checks = 0
            outcome = runs[m](problem, seed)
            outcome.checks = checker.checks
            verdict = (
                referee(world, checker, problem, outcome.path, settings)
                if outcome.path is not None
                else outcome.note
            )
            fig: dict[str, float] = {}
            if not verdict and outcome.path is not None:
                if settings.post_process:  # the warm-ups too: the first call imports toppra
                    outcome.post_seconds, fig, trajectory = post_processed(
                        chain, checker, limits, outcome.path, seed, settings
                    )
                    outcome.trajectory = trajectory
                else:
                    fig = path_figures(chain, outcome.path)
            if problem.warmup:
                continue
            outcomes[m].append(outcome)
            verdicts[m].append(verdict)
            figures[m].append(fig)
        if not problem.warmup and (problem.index + 1) % 20 == 0:
            log(
                f"  {problem.scene}: {problem.index + 1}/{count} problems, "
                f"{time.perf_counter() - begin:.0f} s"
            )
    return outcomes, verdicts, figures


def run_scene(
    kb: Any,
    s: int,
    kind: str,
    count: int,
    log: Callable[[str], None],
    *,
    problem_seed: int,
    planner_settings: PlannerSettings,
    settings: TrialSettings,
    experience_seed: int | None = None,
) -> SceneResult:
    """The problems of one scene kind (the workcell ``make_scene(kind,
    default_rng([problem_seed, s]))``), every method of :data:`METHODS`; with
    ``experience_seed``, then (c)'s solutions remembered and a second batch of problems of
    that seed in the same workcell run by (a) and (c) (:func:`second_batch`)."""
    import pybullet_data

    from robomem.kinematics import SerialChain
    from robomem.plan.timing import JointLimits
    from robomem.sim import RoadmapPlanner, World, WorldChecker, make_scene

    urdf = Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"
    chain = SerialChain.from_urdf(urdf, "panda_link0", "panda_hand")
    workcell = make_scene(kind, np.random.default_rng([problem_seed, s]))
    world = World(workcell)
    checker = WorldChecker(world)
    problems, skipped = make_problems(world, s, count, problem_seed, settings.warmups)
    world.replace_objects(workcell.objects)
    prm = RoadmapPlanner(world, seed=problem_seed + s, checker=checker)
    ours = MemoryMethod(kb, chain, world, checker, planner_settings, settings)
    limits = JointLimits.from_urdf(urdf, "panda_link0", "panda_hand")
    if settings.half_speed:
        limits = JointLimits(limits.lower, limits.upper, limits.velocity * 0.5, 3.0)
    runs: dict[str, Method] = {
        "rrt": lambda p, seed: run_rrt(world, checker, p, seed, settings),
        "prm": lambda p, seed: run_prm(world, prm, p, seed, settings),
        "robomem": ours,
    }
    outcomes, verdicts, figures = run_batch(
        problems, METHODS, runs, world, checker, chain, limits, log, settings
    )
    milestones = prm.milestones
    prm.close()
    result = SceneResult(kind, outcomes, verdicts, figures, skipped, milestones, problems)
    if experience_seed is not None:
        result.second = second_batch(
            result,
            ours,
            kb,
            s,
            count,
            world,
            checker,
            chain,
            limits,
            log,
            experience_seed=experience_seed,
        )
    world.close()
    return result


def second_batch(
    first: SceneResult,
    ours: MemoryMethod,
    kb: Any,
    s: int,
    count: int,
    world: Any,
    checker: Any,
    chain: Any,
    limits: Any,
    log: Callable[[str], None],
    *,
    experience_seed: int,
) -> SceneResult:
    """Experience: every problem (c) solved in ``first`` remembered
    (``MemoryPlanner.remember`` of its post-processed trajectory, into a copy of the KB,
    and its joint path shortened offline into the path memory, each with that problem's
    objects in place; its goal posture is in the posture memory already), then ``count``
    new problems of seed ``experience_seed`` in the same workcell, run by (a), by (c) and,
    as the control, by (c) without what was remembered (``fresh``: the first KB, the
    posture memory as it was after the first batch, no remembered paths). The settings
    are those of ``ours``."""
    from robomem.kb import MotionKB

    settings = ours.settings

    scratch = tempfile.TemporaryDirectory(prefix="robomem-trial-experience-")
    copy = Path(scratch.name) / "motions.json"
    kb.export_json(copy)
    grown = MotionKB(Path(scratch.name) / "motions.sqlite")
    grown.import_json(copy)
    fresh = MemoryMethod(kb, chain, world, checker, ours.planner.settings, settings)
    fresh.planner.postures = list(ours.planner.postures)
    before = len(grown.list())
    begin = time.perf_counter()
    planner = ours.planner
    planner.kb = grown
    for problem, outcome, verdict in zip(
        [p for p in first.problems if not p.warmup],
        first.outcomes["robomem"],
        first.verdicts["robomem"],
        strict=True,
    ):
        if verdict or outcome.path is None or outcome.trajectory is None:
            continue
        world.replace_objects(problem.objects)
        found = replace(outcome.extra["result"], trajectory=outcome.trajectory)
        planner.remember(found, task=KEY["task"], frame=KEY["frame"], reference=KEY["reference"])
    remembered = len(grown.list()) - before
    seconds = time.perf_counter() - begin
    log(f"  {first.scene}: {remembered} solutions remembered in {seconds:.1f} s")
    problems, skipped = make_problems(world, s, count, experience_seed, settings.warmups)
    runs: dict[str, Method] = {
        "rrt": lambda p, seed: run_rrt(world, checker, p, seed, settings),
        "robomem": ours,
        "fresh": fresh,
    }
    outcomes, verdicts, figures = run_batch(
        problems, tuple(runs), runs, world, checker, chain, limits, log, settings
    )
    planner.kb = kb
    grown.close()
    scratch.cleanup()
    result = SceneResult(first.scene, outcomes, verdicts, figures, skipped, 0, problems)
    result.remembered, result.remember_seconds = remembered, seconds
    return result
