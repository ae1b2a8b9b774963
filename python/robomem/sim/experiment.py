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

import json
import math
import multiprocessing
import os
import queue
import string
import zlib
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from robomem._quaternion import quat_mul
from robomem.errors import UsageError
from robomem.io.writers import (
    TASK_LOG,
    LoggedFailure,
    LoggedTask,
    MotionLog,
    Perception,
    TransformSample,
    write_bag,
    write_owl,
    write_tfjson,
    write_truth,
)
from robomem.sim.episode import (
    FINGERS_OPEN,
    HOME,
    EpisodeConfig,
    Phase,
    SimulatedEpisode,
    run_episode,
)
from robomem.sim.household import (
    HouseholdStep,
    Observation,
    Sighting,
    Timeline,
    base_spot,
    make_timeline,
    observe,
)
from robomem.sim.world import (
    OBJECT_TYPES,
    SCENE_KINDS,
    Pose,
    Scene,
    World,
    make_scene,
    make_table,
)

__all__ = ["ExperimentResult", "simulate", "simulate_experiment"]

FloatArray = npt.NDArray[np.float64]
NS = 1_000_000_000
#: Unix time of the first experiment's start (2026-01-01T00:00:00Z); each experiment
#: starts an hour after the previous one.
EPOCH_S = 1_767_225_600
WORLD_FRAME = "map"
#: pybullet computes kinematics in float32: differences below this are rounding.
FIXED_TOLERANCE = 1e-6
BASE_FRAME = "panda_link0"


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


# --- quaternion arithmetic on arrays (x, y, z, w) -----------------------------------------


def _qconj(q: FloatArray) -> FloatArray:
    out: FloatArray = q * np.array([-1.0, -1.0, -1.0, 1.0])
    return out


def _rotate(q: FloatArray, v: FloatArray) -> FloatArray:
    u, w = q[..., :3], q[..., 3:]
    c = np.cross(u, v)
    out: FloatArray = v + 2.0 * (w * c + np.cross(u, c))
    return out


def _unit(q: FloatArray) -> FloatArray:
    out: FloatArray = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return out


def _relative(
    parent_p: FloatArray, parent_q: FloatArray, child_p: FloatArray, child_q: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``T(parent ← child) = T(map ← parent)⁻¹ T(map ← child)`` for arrays of poses."""
    inv = _qconj(_unit(parent_q))
    product = quat_mul(np.moveaxis(inv, -1, 0), np.moveaxis(_unit(child_q), -1, 0))
    return _rotate(inv, child_p - parent_p), _unit(np.stack(product, axis=-1))


# --- the motion log ------------------------------------------------------------------------


class _MotionLogger:
    """Turns phases into /tf messages: moving edges at every tick, a dump every second."""

    def __init__(
        self,
        edges: Sequence[tuple[str, str]],
        fixed: Sequence[tuple[str, str]],
        *,
        noise: float = 0.0,
        jitter_ms: int = 0,
        rng: np.random.Generator | None = None,
    ):
        if not 0 <= jitter_ms <= 9:
            raise UsageError(f"jitter must be 0 to 9 ms (ticks are 20 ms apart), got {jitter_ms}")
        if not (math.isfinite(noise) and noise >= 0):
            raise UsageError(f"noise must be a standard deviation >= 0 m, got {noise}")
        self.noise = noise
        self.jitter_ms = jitter_ms
        self.rng = rng or np.random.default_rng(0)
        self.edges = list(edges)  # dynamic, (parent, child), the base edge first
        self.fixed = list(fixed)
        self.static: list[TransformSample] = []
        self.messages: list[tuple[int, tuple[TransformSample, ...]]] = []
        self.current: dict[tuple[str, str], tuple[FloatArray, FloatArray]] = {}
        self.last_stamp = 0

    def _sample(self, edge: tuple[str, str], t: FloatArray, q: FloatArray) -> TransformSample:
        return TransformSample(edge[0], edge[1], tuple(t.tolist()), tuple(q.tolist()))

    def phase(self, world: World, phase: Phase, scene_base_z: float, *, dump_all: bool) -> None:
        n = len(phase.stamps)
        values = self._edge_values(world, phase, scene_base_z)
        # An edge moves in a phase when its joint does (the base edge with the base);
        # comparing the transforms instead would mistake pybullet's float32 rounding for
        # motion.
        moving = [e for e in self.edges if _joint_moves(e[1], phase)]
        for k in range(n):
            stamp = int(phase.stamps[k])
            dump = (dump_all and k == 0) or stamp % NS == 0
            chosen = self.edges if dump else moving
            if not chosen:
                continue
            items = tuple(
                self._sample(e, self._noisy(values[e][0][k]), values[e][1][k]) for e in chosen
            )
            self.messages.append((self._jittered(stamp), items))
        self.current = {e: (values[e][0][-1], values[e][1][-1]) for e in self.edges}
        self.last_stamp = int(phase.stamps[-1])

    def _noisy(self, translation: FloatArray) -> FloatArray:
        """A logged translation: the true one, plus sensor-like noise if asked for."""
        if self.noise == 0:
            return translation
        out: FloatArray = translation + self.rng.normal(0.0, self.noise, 3)
        return out

    def _jittered(self, stamp: int) -> int:
        """A logged stamp: the tick's, or up to ``jitter_ms`` off it (whole ms)."""
        if self.jitter_ms == 0:
            return stamp
        return stamp + int(self.rng.integers(-self.jitter_ms, self.jitter_ms + 1)) * 1_000_000

    def finish(self) -> None:
        """Makes the last message a complete dump, so every edge covers the whole log."""
        full = tuple(self._sample(e, *self.current[e]) for e in self.edges)
        if self.messages[-1][0] >= self.last_stamp - self.jitter_ms * 1_000_000:
            self.messages[-1] = (self.messages[-1][0], full)
        else:
            self.messages.append((self.last_stamp, full))

    def _edge_values(
        self, world: World, phase: Phase, base_z: float
    ) -> dict[tuple[str, str], tuple[FloatArray, FloatArray]]:
        links = {child for _, child in self.edges[1:]} | {p for p, _ in self.edges[1:]}
        links |= {c for _, c in self.fixed} | {p for p, _ in self.fixed}
        links.discard(WORLD_FRAME)
        n = len(phase.stamps)
        pos = {name: np.empty((n, 3)) for name in links}
        rot = {name: np.empty((n, 4)) for name in links}
        for k in range(n):
            world.set_configuration(phase.arm[k], fingers=float(phase.fingers[k]))
            poses = world.link_poses()
            for name in links:
                pos[name][k] = poses[name].position
                rot[name][k] = poses[name].orientation
        out: dict[tuple[str, str], tuple[FloatArray, FloatArray]] = {}
        x, y, yaw = phase.base[:, 0], phase.base[:, 1], phase.base[:, 2]
        out[self.edges[0]] = (
            np.column_stack([x, y, np.full(n, base_z)]),
            np.column_stack([np.zeros(n), np.zeros(n), np.sin(yaw / 2), np.cos(yaw / 2)]),
        )
        for parent, child in self.edges[1:]:
            out[(parent, child)] = _relative(pos[parent], rot[parent], pos[child], rot[child])
        if not self.static:
            for parent, child in self.fixed:
                t, q = _relative(pos[parent][:1], rot[parent][:1], pos[child][:1], rot[child][:1])
                self.static.append(self._sample((parent, child), t[0], q[0]))
        return out

    def log(self) -> MotionLog:
        return MotionLog(static=tuple(self.static), messages=tuple(self.messages))


def _joint_moves(child: str, phase: Phase) -> bool:
    """Whether the joint that moves ``child`` changes during the phase."""
    if child == BASE_FRAME:
        column = phase.base
    elif child.startswith("panda_link") and child[len("panda_link") :].isdigit():
        k = int(child[len("panda_link") :])
        column = phase.arm[:, k - 1 : k] if 1 <= k <= phase.arm.shape[1] else phase.arm[:, :0]
    elif child.endswith("finger"):
        column = phase.fingers[:, None]
    else:
        return True  # a joint we do not know: log it whenever anything moves
    return bool(column.size) and bool(np.any(column != column[:1]))


def _edges_of(world: World) -> tuple[list[tuple[str, str]], list[tuple[str, str]]]:
    """The dynamic and the fixed edges of the robot's tree (the base edge first)."""
    dynamic = [(WORLD_FRAME, BASE_FRAME)]
    fixed: list[tuple[str, str]] = []
    tree = [(world.parent_of(link), link) for link in world.link_names]
    edges = [(p, c) for p, c in tree if p is not None]
    world.set_configuration(HOME, fingers=FINGERS_OPEN)
    first = world.link_poses()
    world.set_configuration(np.asarray(HOME) + 0.3, fingers=0.01)
    second = world.link_poses()
    world.set_configuration(HOME, fingers=FINGERS_OPEN)
    for parent, child in edges:
        a = _relative(
            *(
                np.asarray([v])
                for v in (
                    first[parent].position,
                    first[parent].orientation,
                    first[child].position,
                    first[child].orientation,
                )
            )
        )
        b = _relative(
            *(
                np.asarray([v])
                for v in (
                    second[parent].position,
                    second[parent].orientation,
                    second[child].position,
                    second[child].orientation,
                )
            )
        )
        same = np.allclose(a[0], b[0], atol=FIXED_TOLERANCE) and np.allclose(
            np.abs(a[1]), np.abs(b[1]), atol=FIXED_TOLERANCE
        )
        (fixed if same else dynamic).append((parent, child))
    return dynamic, fixed


# --- the task log --------------------------------------------------------------------------


class _Ids:
    """CRAM-style individual ids: the type and eight random letters and digits."""

    def __init__(self, seed: int, scene: str) -> None:
        # The scene is mixed in: experiments of different scenes with one seed (the
        # bundled open and cluttered ones) must not share task ids.
        self.rng = np.random.default_rng([seed, zlib.crc32(scene.encode())])
        self.alphabet = np.array(list(string.ascii_letters + string.digits))

    def __call__(self, kind: str) -> str:
        return f"{kind}_{''.join(self.rng.choice(self.alphabet, 8))}"


def _s(ns: int) -> float:
    return ns / NS


@dataclass(frozen=True)
class _Sightings:
    """A household episode's perception, with the objects' stable individuals."""

    observation: Observation
    object_ids: Mapping[str, str]


def _perception_of(
    ids: _Ids, sighting: Sighting, object_ids: Mapping[str, str], time: float
) -> Perception:
    return Perception(
        ids("designator"),
        object_ids[sighting.object_name],
        OBJECT_TYPES.get(sighting.kind, "Object"),
        sighting.position,
        sighting.orientation,
        time,
    )


def _episode_tasks(
    ep: SimulatedEpisode, ids: _Ids, sightings: _Sightings | None = None
) -> tuple[LoggedTask, tuple[LoggedTask, ...], LoggedTask]:
    """The BaseMovement, the perceptions of other objects (household) and the GRASP.

    Without ``sightings`` the target is logged at its true pose as an object individual
    of its own (``<Type>_object_<8>``), as before households existed; with them, each
    sighting names the object's stable individual and carries the noisy position.
    """
    w = ep.windows
    drive = LoggedTask(
        ids("BaseMovement"),
        "BaseMovement",
        "REPLACEABLE-FUNCTION-NAVIGATE",
        _s(w["drive"][0]),
        _s(w["drive"][1]),
    )
    grasp_id = ids("CRAMAction")
    obj = ep.scene.object(ep.object_name)
    designator = ids("designator")
    object_type = OBJECT_TYPES.get(obj.kind, "Object")
    p0, p1 = w["perceive"]
    failure_cls = ep.failure
    perceived = failure_cls != "ObjectNotFound"
    # Ids are drawn in the order the log has always drawn them (task, object, failure),
    # so the logs of a seed stay the same.
    perception_id = ids("UIMAPerception")
    seen: Perception | None = None
    if sightings is None:
        if perceived:
            seen = Perception(
                designator,
                ids(f"{object_type}_object"),
                object_type,
                obj.pose.position,
                obj.pose.orientation,
                _s(p1),
            )
    elif sightings.observation.target is not None:
        t = sightings.observation.target
        seen = Perception(
            designator,
            sightings.object_ids[t.object_name],
            object_type,
            t.position,
            t.orientation,
            _s(p1),
        )
    perception = LoggedTask(
        perception_id,
        "UIMAPerception",
        "UIMA-PERCEIVE",
        _s(p0),
        _s(p1),
        perception=seen,
        failures_raised=()
        if perceived
        else (LoggedFailure(ids("UIMAPerception") + "_failure_0", "ObjectNotFound", _s(p1)),),
    )
    subtasks = [perception]
    end = p1
    for name in ("approach", "grasp", "lift"):
        if name not in w:
            continue
        a, b = w[name]
        end = b
        raised: list[LoggedFailure] = []
        caught: list[str] = []
        attempts: list[LoggedTask] = []
        if name == "approach" and ep.recovered:
            first = ids("PerformOnProcessModule")
            failure = LoggedFailure(first + "_failure_0", ep.recovered[0], _s(a))
            attempts.append(
                LoggedTask(
                    first,
                    "PerformOnProcessModule",
                    "GOAL-PERFORM-ON-PROCESS-MODULE",
                    _s(a),
                    _s(a),
                    failures_raised=(failure,),
                )
            )
            caught.append(failure.id)
        final = ids("PerformOnProcessModule")
        last_phase = (
            name == "lift"
            or (name == "grasp" and "lift" not in w)
            or (name == "approach" and "grasp" not in w)
        )
        if failure_cls and failure_cls != "ObjectNotFound" and last_phase:
            raised.append(LoggedFailure(final + "_failure_0", failure_cls, _s(b)))
        attempts.append(
            LoggedTask(
                final,
                "PerformOnProcessModule",
                "GOAL-PERFORM-ON-PROCESS-MODULE",
                _s(a),
                _s(b),
                failures_raised=tuple(raised),
            )
        )
        arm = LoggedTask(
            ids("ArmMovement"),
            "ArmMovement",
            "VOLUNTARY-BODY-MOVEMENT-ARMS",
            _s(a),
            _s(b),
            subtasks=tuple(attempts),
        )
        subtasks.append(
            LoggedTask(
                ids("WithFailureHandling"),
                "WithFailureHandling",
                "WITH-FAILURE-HANDLING",
                _s(a),
                _s(b),
                subtasks=(arm,),
                failures_caught=tuple(caught),
            )
        )
    if failure_cls in ("ManipulationPoseUnreachable",) and not any(
        n in w for n in ("approach", "grasp", "lift")
    ):
        # No IK solution or no plan before anything moved: the arm movement fails at once.
        final = ids("PerformOnProcessModule")
        failing = LoggedTask(
            final,
            "PerformOnProcessModule",
            "GOAL-PERFORM-ON-PROCESS-MODULE",
            _s(p1),
            _s(p1),
            failures_raised=(LoggedFailure(final + "_failure_0", failure_cls, _s(p1)),),
        )
        subtasks.append(
            LoggedTask(
                ids("ArmMovement"),
                "ArmMovement",
                "VOLUNTARY-BODY-MOVEMENT-ARMS",
                _s(p1),
                _s(p1),
                subtasks=(failing,),
            )
        )
    grasp = LoggedTask(
        grasp_id,
        "CRAMAction",
        "GRASP",
        _s(p0),
        _s(end),
        subtasks=tuple(subtasks),
        objects=(designator,),
    )
    # The other objects seen: one UIMAPerception each (a request and a result, as CRAM
    # logs a perception), in the perceive window, before the GRASP.
    others: list[LoggedTask] = []
    for other in sightings.observation.others if sightings is not None else ():
        assert sightings is not None
        task_id = ids("UIMAPerception")
        seen_other = _perception_of(ids, other, sightings.object_ids, _s(p1))
        others.append(
            LoggedTask(
                task_id, "UIMAPerception", "UIMA-PERCEIVE", _s(p0), _s(p1), perception=seen_other
            )
        )
    return drive, tuple(others), grasp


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


def _episode_truth(ep: SimulatedEpisode, grasp: LoggedTask) -> dict[str, Any]:
    obj = ep.scene.object(ep.object_name)
    rec = ep.record
    return {
        "index": ep.index,
        "task_id": grasp.id,
        "start": grasp.start,
        "end": grasp.end,
        "strategy": ep.strategy,
        "outcome": "succeeded" if ep.succeeded else "failed",
        "failure": ep.failure,
        "recovered": list(ep.recovered),
        "object": {"name": obj.name, "kind": obj.kind, "pose": obj.pose.to_dict()},
        "base": ep.scene.base.to_dict(),
        "record": {
            "stamps_ns": [int(s) for s in rec["stamps"]],
            "positions": rec["positions"].tolist(),
            "orientations": rec["orientations"].tolist(),
        },
    }


def _household_truth(
    timeline: Timeline,
    step: HouseholdStep,
    sightings: _Sightings,
    grasp: LoggedTask,
    others: Sequence[LoggedTask],
) -> dict[str, Any]:
    """Where everything truly stood, what was in view, what was seen and how it was logged."""
    hh = timeline.household
    logged: list[dict[str, Any]] = []
    perceptions = [t for t in grasp.subtasks if t.perception is not None][:1] + list(others)
    observation = sightings.observation
    seen = ([observation.target] if observation.target is not None else []) + list(
        observation.others
    )
    for task, sighting in zip(perceptions, seen, strict=True):
        assert task.perception is not None
        logged.append(
            {
                "object": sighting.object_name,
                "id": task.perception.object_name,
                "task_id": task.id,
                "designator": task.perception.designator_id,
                "position": list(sighting.position),
                "orientation": list(sighting.orientation),
            }
        )
    return {
        "step": step.step,
        "objects": [
            {
                "name": obj.name,
                "kind": obj.kind,
                "id": sightings.object_ids[obj.name],
                "area": area,
                "arrangement": hh.arrangement_of(obj.name).name,
                "pose": obj.pose.to_dict(),
            }
            for obj, area in zip(step.objects, step.areas, strict=True)
        ],
        "in_view": list(observation.in_view),
        "seen": list(observation.seen),
        "sightings": logged,
    }


# --- many experiments in parallel ----------------------------------------------------------


@dataclass(frozen=True)
class _Job:
    """One experiment of a simulation, as a worker process gets it (picklable)."""

    folder: str
    scene: str
    episodes: int
    seed: int
    start_s: int
    bags: bool
    noise: float
    jitter_ms: int
    config: EpisodeConfig | None
    timeline: Timeline | None


#: In a worker process: where it reports each finished episode (see :func:`simulate`).
_EPISODES_DONE: Any = None


def _report_to(queue: Any) -> None:
    """A worker process's initializer: report finished episodes to ``queue``."""
    global _EPISODES_DONE
    _EPISODES_DONE = queue


def _run_one(
    job: _Job, on_episode: Callable[[int], None] | None = None
) -> tuple[str, int, dict[str, int]]:
    if on_episode is None and _EPISODES_DONE is not None:
        sink = _EPISODES_DONE

        def on_episode(_: int) -> None:
            sink.put(1)

    result = simulate_experiment(
        job.folder,
        scene=job.scene,
        episodes=job.episodes,
        seed=job.seed,
        start_s=job.start_s,
        config=job.config,
        bags=job.bags,
        noise=job.noise,
        jitter_ms=job.jitter_ms,
        household=job.timeline if job.timeline is not None else False,
        on_episode=on_episode,
    )
    counts: dict[str, int] = {}
    for ep in result.episodes:
        key = f"{ep.strategy}/{'succeeded' if ep.succeeded else ep.failure}"
        counts[key] = counts.get(key, 0) + 1
    return job.folder, len(result.episodes), counts


def simulate(
    out: str | os.PathLike[str],
    *,
    episodes: int,
    scene: str = "open",
    seed: int = 0,
    per_experiment: int = 10,
    workers: int | None = None,
    bags: bool = True,
    noise: float = 0.0,
    jitter_ms: int = 0,
    household: bool = False,
    config: EpisodeConfig | None = None,
    progress: Callable[[int], None] | None = None,
) -> list[tuple[str, int, dict[str, int]]]:
    """Simulate ``episodes`` episodes as experiments of ``per_experiment`` each, in parallel.

    Experiment ``k`` is written to ``out/experiment-<k>`` with seed
    ``SeedSequence(seed).spawn`` ``k``, so the result does not depend on ``workers``.
    ``progress`` is called with 1 as each episode is simulated (from worker processes
    too: they report through a queue);
    ``noise``, ``jitter_ms`` and ``config`` are as in :func:`simulate_experiment`.

    With ``household`` (the ``"open"`` scene only) the household's timeline for all
    ``episodes`` is drawn from ``seed`` first (:func:`~robomem.sim.household.make_timeline`)
    and experiment ``k`` gets its slice, so it continues where experiment ``k - 1`` left
    off; the objects keep their identities across experiments.

    Returns
    -------
    list of (folder, episodes, counts)
        ``counts`` maps ``strategy/outcome`` to a number of episodes.

    Raises
    ------
    UsageError
        Fewer than one episode or per experiment, or a household in another scene.
    """
    if episodes < 1 or per_experiment < 1:
        raise UsageError("episodes and per_experiment must be at least 1")
    if scene not in SCENE_KINDS:
        raise UsageError(f"scene must be one of {', '.join(SCENE_KINDS)}, got {scene!r}")
    timeline = _timeline_for(household, scene, episodes, seed)
    root = Path(out)
    n_exp = math.ceil(episodes / per_experiment)
    seeds = [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(n_exp)]
    jobs = []
    for k in range(n_exp):
        first = k * per_experiment
        count = min(per_experiment, episodes - first)
        jobs.append(
            _Job(
                str(root / f"experiment-{k:03d}"),
                scene,
                count,
                seeds[k],
                EPOCH_S + 3600 * k,
                bags,
                noise,
                jitter_ms,
                config,
                timeline.slice(first, first + count) if timeline is not None else None,
            )
        )
    workers = workers or os.cpu_count() or 1
    results: list[tuple[str, int, dict[str, int]]] = []
    if workers == 1 or n_exp == 1:
        tick = (lambda _: progress(1)) if progress else None
        results = [_run_one(job, tick) for job in jobs]
    else:
        results = _run_parallel(jobs, min(workers, n_exp), progress)
    _write_summary(root, scene, seed, [Path(folder) for folder, _, _ in results], timeline)
    return results


def _run_parallel(
    jobs: Sequence[_Job], workers: int, progress: Callable[[int], None] | None
) -> list[tuple[str, int, dict[str, int]]]:
    """The jobs in worker processes, in order; ``progress(1)`` for each episode done."""
    if progress is None:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            return list(pool.map(_run_one, jobs))
    context = multiprocessing.get_context()
    done = context.Queue()
    with ProcessPoolExecutor(
        max_workers=workers, mp_context=context, initializer=_report_to, initargs=(done,)
    ) as pool:
        futures = [pool.submit(_run_one, job) for job in jobs]
        told = 0
        while not all(f.done() for f in futures):
            try:
                progress(done.get(timeout=0.2))
                told += 1
            except queue.Empty:
                pass
        results = [f.result() for f in futures]
        # The last reports may still be on their way through the queue.
        while told < sum(n for _, n, _ in results):
            try:
                progress(done.get(timeout=5))
                told += 1
            except queue.Empty:
                break
    done.close()
    return results


def _write_summary(
    root: Path, scene: str, seed: int, folders: Sequence[Path], timeline: Timeline | None
) -> None:
    """``truth.json`` of a whole simulation: every episode, without the motion records."""
    experiments = []
    for folder in folders:
        truth = json.loads((folder / "truth.json").read_text())
        episodes = [{k: v for k, v in ep.items() if k != "record"} for ep in truth["episodes"]]
        experiments.append({"folder": folder.name, "seed": truth["seed"], "episodes": episodes})
    summary: dict[str, Any] = {"scene": scene, "seed": seed, "experiments": experiments}
    if timeline is not None:
        summary.update(timeline.to_dict())
    write_truth(root / "truth.json", summary)
