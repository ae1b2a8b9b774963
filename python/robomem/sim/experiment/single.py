"""Experiments: many simulated episodes in one run, logged as a CRAM/ROS robot logs them.

An experiment is a folder, as the seed's CRAM logs were kept:

``task_log.owl``
    The task log (not named ``cram_log.owl``, so that it is never taken for a recorded
    one): a top-level ``CRAMAction`` holding, per episode, a ``BaseMovement``
    (driving to the table) and a ``GRASP`` with its perception, failure handling and arm
    movements (see :mod:`robomem.sim.episode`); failures as CRAM logs them.
``tf.json.gz``
    The motion log, one mongoexport document of a /tf message a line: the moving
    links at 50 Hz (every dynamic edge that moves during a phase, at every tick of that
    phase), a complete dump of every dynamic edge once a second, and the fixed links on
    /tf_static. Frames: ``map → panda_link0 → … → panda_hand → …``.
``bags/motion.mcap``, ``bags/motion.bag``
    The same transforms as a ROS 2 MCAP and a ROS 1 bag (rosbags writers). They sit in a
    subfolder so that ``robomem ingest`` of the experiment reads the motion once.
``truth.json``
    Per episode: the strategy, the outcome, the object and base poses, the GRASP's task
    id and window, and the simulator's own record of ``panda_hand`` in ``panda_link0`` at
    every stamp of the GRASP.

Households (``household=True``, see :mod:`robomem.sim.household`) keep the same objects
throughout, moved between episodes by someone else. The task log then has one object
individual per physical object for the whole simulation, a designator for each sighting,
and, besides the target's perception inside the GRASP, a top-level ``UIMAPerception``
(in the perceive window, before the GRASP) for every other object seen. ``truth.json``
adds at the top ``household`` (areas with centres, radii and weights, the objects with
their individuals' ids, arrangements, rates and the view), ``moves`` (the moves into
this experiment's episodes: ``between`` two simulation-wide episode numbers,
``arrangement``, ``objects``, ``from``, ``to``), ``steps`` (the simulation-wide numbers
of its episodes, ``[first, stop)``) and ``area_usage`` (per area, how many (object,
episode) pairs it held); per episode ``step``, ``objects`` (every object's true pose,
area, arrangement and id), ``in_view``, ``seen`` (object names) and ``sightings`` (per
logged perception: object, id, task id, designator and the logged, noisy pose). The
summary ``truth.json`` of :func:`simulate` carries the whole simulation's household,
moves, steps and area usage.

Everything is deterministic for a seed; experiments run in parallel, one a process. The
same seed and settings write the same files, byte for byte, from run to run, in one
process or in several, whatever ``PYTHONHASHSEED`` and however busy or fast the machine
(with the same builds of pybullet, OMPL and numpy): the planners' budgets are numbers of
collision checks, not seconds (:attr:`~robomem.sim.episode.EpisodeConfig.plan_checks`).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robomem.errors import UsageError
from robomem.io.writers import (
    TASK_LOG,
    LoggedTask,
    write_bag,
    write_owl,
    write_tfjson,
    write_truth,
)
from robomem.sim.episode import EpisodeConfig, SimulatedEpisode, run_episode
from robomem.sim.experiment.motion import BASE_FRAME, NS, _edges_of, _MotionLogger
from robomem.sim.experiment.tasks import _episode_tasks, _Ids, _s, _Sightings
from robomem.sim.experiment.truth import _episode_truth, _household_truth
from robomem.sim.household import (
    HouseholdStep,
    Timeline,
    base_spot,
    make_timeline,
    observe,
)
from robomem.sim.poses import Pose
from robomem.sim.scenes import SCENE_KINDS, Scene, make_scene, make_table
from robomem.sim.world import World

__all__ = ["ExperimentResult", "simulate_experiment"]

#: Unix time of the first experiment's start (2026-01-01T00:00:00Z); each experiment
#: starts an hour after the previous one.
EPOCH_S = 1_767_225_600


@dataclass
class ExperimentResult:
    """What one experiment produced.

    Attributes
    ----------
    folder : Path
    episodes : list of SimulatedEpisode
    grasp_ids : list of str
        The GRASP task id of each episode, in order.
    truth : dict
        What ``truth.json`` holds.
    timeline : Timeline or None
        The household's steps and moves of these episodes (household simulations).
    """

    folder: Path
    episodes: list[SimulatedEpisode] = field(default_factory=list)
    grasp_ids: list[str] = field(default_factory=list)
    truth: dict[str, Any] = field(default_factory=dict)
    timeline: Timeline | None = None


# --- one experiment ------------------------------------------------------------------------

#: The one scene kind a household simulation supports: areas along an open table.
HOUSEHOLD_SCENE = "open"


def _timeline_for(
    household: bool | Timeline, scene: str, episodes: int, seed: int
) -> Timeline | None:
    if household is False:
        return None
    if scene != HOUSEHOLD_SCENE:
        raise UsageError(
            f"the household simulation supports the {HOUSEHOLD_SCENE!r} scene only, "
            f"got scene={scene!r}"
        )
    if household is True:
        return make_timeline(episodes, seed=seed)
    if not isinstance(household, Timeline):
        raise UsageError(
            f"household must be True, False or a Timeline, got {type(household).__name__}"
        )
    if len(household) != episodes:
        raise UsageError(
            f"the household timeline has {len(household)} steps for {episodes} episodes; "
            "slice it to the experiment's episodes (Timeline.slice)"
        )
    return household


def simulate_experiment(
    folder: str | os.PathLike[str],
    *,
    scene: str = "open",
    episodes: int = 10,
    seed: int = 0,
    start_s: int = EPOCH_S,
    config: EpisodeConfig | None = None,
    bags: bool = True,
    noise: float = 0.0,
    jitter_ms: int = 0,
    household: bool | Timeline = False,
    on_episode: Callable[[int], None] | None = None,
) -> ExperimentResult:
    """Simulate ``episodes`` episodes in one experiment and write its folder.

    Parameters
    ----------
    folder : path-like
        Created if missing; the files listed in the module docstring are (re)written.
    scene : {"open", "cluttered", "shelf"}
    episodes : int
    seed : int
        Everything random derives from it.
    start_s : int
        Unix seconds of the first stamp.
    config : EpisodeConfig, optional
    bags : bool
        Also write ``bags/motion.mcap`` and ``bags/motion.bag``.
    noise : float
        Standard deviation (m) of Gaussian noise added to every logged translation of a
        moving edge, like a real robot's state estimate; the record stays noise-free.
    jitter_ms : int
        Logged stamps are off their 50 Hz tick by up to this many milliseconds (0–9),
        like a real logger's timing.
    household : bool or Timeline
        Simulate the household (:mod:`robomem.sim.household`; the ``"open"`` scene only):
        True for a timeline of its own drawn from ``seed``, or the slice of a
        simulation's timeline for this experiment's episodes (as :func:`simulate` passes
        it). False (the default): a new scene every episode.
    on_episode : callable, optional
        Called with each episode's index once it is simulated (before the files are
        written), e.g. to show progress.

    Returns
    -------
    ExperimentResult

    Raises
    ------
    UsageError
        An unknown scene, fewer than one episode, a household in a scene other than
        ``"open"``, or a timeline whose length is not ``episodes``.
    """
    if scene not in SCENE_KINDS:
        raise UsageError(f"scene must be one of {', '.join(SCENE_KINDS)}, got {scene!r}")
    if episodes < 1:
        raise UsageError(f"episodes must be at least 1, got {episodes}")
    timeline = _timeline_for(household, scene, episodes, seed)
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    ids = _Ids(seed, scene)
    result = ExperimentResult(out, timeline=timeline)
    logger: _MotionLogger | None = None
    t = start_s * NS
    previous: Pose | None = None
    top_tasks: list[LoggedTask] = []
    truth_episodes: list[dict[str, Any]] = []
    # Household perception draws come from a stream of their own, so that they never
    # shift the episodes' draws.
    seeing = np.random.default_rng([seed, 2])
    object_ids = (
        {name: timeline.object_id(name) for name, _ in timeline.household.objects}
        if timeline is not None
        else {}
    )
    for index in range(episodes):
        target: str | None = None
        step: HouseholdStep | None = None
        if timeline is None:
            sc = make_scene(scene, rng)
        else:
            # The target first: the base stops in front of the target's area.
            step = timeline.steps[index]
            target = step.objects[int(rng.integers(len(step.objects)))].name
            area = timeline.household.area(step.area_of(target))
            sc = Scene(HOUSEHOLD_SCENE, base_spot(area, rng), make_table(), step.objects, ())
        with World(sc) as world:
            if logger is None:
                dynamic, fixed = _edges_of(world)
                logger = _MotionLogger(
                    dynamic,
                    fixed,
                    noise=noise,
                    jitter_ms=jitter_ms,
                    rng=np.random.default_rng([seed, 1]),
                )
            ep = run_episode(
                world,
                index=index,
                start_ns=t,
                previous_base=previous,
                rng=rng,
                config=config,
                target=target,
            )
            for k, phase in enumerate(ep.phases):
                logger.phase(world, phase, sc.base.position[2], dump_all=index == 0 and k == 0)
        t = int(ep.phases[-1].stamps[-1])
        previous = sc.base
        sightings: _Sightings | None = None
        if timeline is not None and step is not None and target is not None:
            observation = observe(
                step,
                sc.base,
                target,
                found=ep.failure != "ObjectNotFound",
                rng=seeing,
                household=timeline.household,
            )
            sightings = _Sightings(observation, object_ids)
        drive, others, grasp = _episode_tasks(ep, ids, sightings)
        top_tasks += [drive, *others, grasp]
        result.episodes.append(ep)
        result.grasp_ids.append(grasp.id)
        truth = _episode_truth(ep, grasp)
        if timeline is not None and step is not None and sightings is not None:
            truth.update(_household_truth(timeline, step, sightings, grasp, others))
        truth_episodes.append(truth)
        if on_episode is not None:
            on_episode(index)
    assert logger is not None
    first = min(task.start for task in top_tasks)
    top = LoggedTask(
        ids("CRAMAction"),
        "CRAMAction",
        "ANONYMOUS-TOP-LEVEL",
        first,
        _s(t),
        subtasks=tuple(top_tasks),
    )
    logger.finish()
    log = logger.log()
    write_tfjson(out / "tf.json.gz", log)
    write_owl(out / TASK_LOG, top)
    if bags:
        write_bag(out / "bags" / "motion.mcap", log, kind="mcap")
        write_bag(out / "bags" / "motion.bag", log, kind="rosbag1")
    result.truth = {
        "scene": scene,
        "seed": seed,
        "gripper_frame": "panda_hand",
        "reference_frame": BASE_FRAME,
        "episodes": truth_episodes,
    }
    if timeline is not None:
        result.truth.update(timeline.to_dict())
    write_truth(out / "truth.json", result.truth)
    return result
