"""Does it pay? Time to a collision-free grasp approach: robomem's recall against OMPL.

**Training.** The bench simulates GRASP episodes with ``robomem.sim`` into a temporary
folder (``simulate(…, scene=KIND, seed=TRAIN_SEED, per_experiment=10)``, 150 episodes a
scene, on every CPU, before the timed part; every strategy slips at ``TRAIN_P_DROP``: a
slip comes after the reach the bench learns, and the figures in docs/benchmarks.md were
measured at this rate, before the simulator's side grasp became failure-prone by
default), ingests them as ``robomem ingest`` does (``read_tasks`` → the succeeded GRASPs
→ ``load_buffer`` → ``extract_trajectories`` of ``panda_hand`` in ``panda_link0`` →
``write_episodes``) and learns one MotionKB a scene
kind (``learn``, task GRASP, HDBSCAN with ``min_cluster_size=2``, ``warp`` averaging):
what the robot remembers of working at an open table, among clutter, at a shelf. (One KB
of all three scenes was tried: at the shelf its best-ranked candidates were often
open-table motions, rejected at a cost.) Each GRASP is ingested up to the end of its
first arm movement: the reach from home to the pre-grasp pose that the episode planned
(perception, the reach; the straight-in grasp and the lift that follow are the same for
every method and not part of the problem).

**Problems.** Per scene kind, one fixed workcell (base, table, obstacles):
``make_scene(KIND, default_rng([PROBLEM_SEED, s]))`` with ``s`` the scene's index in
``open, cluttered, shelf``; problem ``j`` puts new objects on it
(``resample_objects(workcell, rng)``, ``rng = default_rng([PROBLEM_SEED, s, j])``), then
draws the object and the strategy from ``rng`` and takes the first of the episodes' grasp
candidates (``episode.GRASP_CANDIDATES``) whose pre-grasp has a collision-free IK
solution and a free straight-in motion, exactly as an episode does (pybullet IK seeded
``ik_seed + k``, ``ik_seed = rng.integers(2**31 − 1)``). A draw with no such candidate
is no problem and is skipped (counted). The problem: move from the home configuration to
the pre-grasp pose of ``panda_hand`` (position and orientation). The first
``WARMUPS`` problems of each scene are warm-ups (every method runs them, nothing is
timed); then ``--problems`` problems (100) are timed. Nothing of the training is in
them (other seed, other workcells, other objects). The output lists every problem.

**Methods**, each timed from its first call to a path (wall clock, one core):

(a) *RRTConnect from scratch*: ``World.inverse_kinematics`` of the goal pose
    (collision-checked, 20 restarts, seeded), ``plan_rrt_connect`` (time limit
    ``TIME_LIMIT``), simplified;
(b) *PRM, roadmap kept*: one ``RoadmapPlanner`` per scene, its roadmap kept and grown
    across the warm-ups and the timed queries (``TIME_LIMIT`` a query), the goal IK as
    (a), simplified. Between problems only the objects move; edges of the roadmap
    checked against earlier objects are not checked again by OMPL (the referee below
    catches paths through an object);
(c) *robomem*: :class:`robomem.plan.MemoryPlanner` (the library's memory planner, whose
    settings are the constants below; its module docstring says the same in short):
    what ``recall`` does, ``MotionKB.query`` (``eps_delta``
    ``EPS_DELTA``, ``limit`` ``LIMIT``) from the hand's start to the goal, both in
    ``panda_link0``, then ``adapt`` of each candidate when it is first needed, in the
    order of how far its last orientation is from the goal's: the orientations blended
    onto the goal's (the rotation taking the last orientation to the goal's, applied in
    proportion to the path's progress, as ``adapt`` blends positions), points taken
    every ``SPACING`` m of arc length, IK along them with robomem's Rust
    ``SerialChain`` (pybullet_data's ``panda.urdf``, ``panda_link0`` → ``panda_hand``,
    full pose). The arm is redundant, and on the shelf it is mostly the arm's posture,
    not the hand's path, that meets the shelf; so each candidate gives several joint
    paths: IK forward from home, and IK backward from each of ``POSTURES`` collision-free
    goal configurations, entered at the point of the path's first half that makes the
    joint path shortest, by a straight joint motion from home or from the forward
    solution there. The goal configurations are found by Rust IK seeded first with the
    goal postures of the paths (c) found before in this workcell (a posture is
    remembered when it is 0.3 rad from all remembered; the latest ``POSTURES`` are the
    seeds), then with random configurations. First pass: the first candidate forward
    from home; then, in batches of ``BATCH`` candidates, their joint paths shortest
    first; then the same with ``EXTRA`` more goal postures. Per path, the
    configurations of its last quarter from the goal back (where a grasp approach meets
    the shelf or the clutter: a path that collides costs a few checks), then the path
    thinned (Douglas–Peucker, ``THIN_TOLERANCE`` rad) and its motions checked by the
    same checker, every ``COARSE``-th configuration first (the motion out of home, where
    most of them collide, before the others), then the rest; the first path free to its
    end is the answer. Second pass, when none is: per candidate,
    ``validate_path`` with ``collision=`` the checker (every point's configuration), the
    thinned motions, and where it stops short it is validated again
    from the goal back (IK warm-started from a collision-free goal configuration: the
    forward solution if free, else Rust IK from up to ``GOAL_RESTARTS`` random seeds)
    and the two are joined where a straight joint motion between the forward and the
    backward solution of one point is free (the arm's posture is what differs). When no
    candidate works, the longest free start and end are kept and RRTConnect
    (``TIME_LIMIT``, simplified) plans the rest between them (to a goal configuration by
    the Rust chain, or pybullet's as in (a), when there is no free end).

All three use one ``robomem.sim.checker.WorldChecker`` per scene (``World.in_collision``,
fingers open, nothing ignored; the planners check their states through it, and motions
at the same resolution as :meth:`WorldChecker.motion_free`). A *referee*, after the
clock stops, checks every method's path the same way: it starts at home, ends within
1 mm and 0.01 rad of the goal pose (pybullet's forward kinematics), and
``WorldChecker.path_free`` holds (every waypoint and the motions between them, at most
0.065 rad apart). A path the referee rejects is a failure.

**Post-processing** (issue 18), the same for every method and timed as part of it, after
the referee accepted the path: ``robomem.plan.timing.post_process`` (the waypoints whose
neighbours see each other dropped, ``POST_ATTEMPTS`` = 10 shortcut attempts: the number
that gave RRTConnect's own paths the shortest time to the task done, corners rounded and
checked, TOPP-RA at the URDF's velocities and Franka's datasheet accelerations, the whole
trajectory checked again). ``--half-speed``: at issue 7's execution limits;
``--no-post-process``: the issue-7 figures (the trapezoidal profile, no shortcutting).

**Experience** (issue 18; ``--experience SCENE…``, the shelf by default,
``--no-experience``): after the timed batch, every problem (c) solved is remembered
(``MemoryPlanner.remember``: its trajectory as a motion of a copy of the KB, its joint
path shortened offline into the path memory; not timed, its seconds reported), then
``--problems`` new problems of seed ``EXPERIENCE_SEED`` in the same workcell are run by
(a), by (c), and by (c) without what was remembered (the control).

**Figures** per method and scene: median and 95th percentile of the time to a path the
referee accepts, over all problems with a failure counted as never (∞; the percentile
is then "> budget"); success rate; over the successes: mean path length in joint space
(rad) and of the hand in Cartesian space (m, Rust FK along the time-parameterised
path), execution time and smoothness, the summed squared jerk ``Σ |d³q/dt³|² Δt`` of the
timed trajectory differenced at 50 Hz; with post-processing, the medians of the time to
the task done (planning + post-processing + execution, failures as never), of the time
to a post-processed trajectory, and of execution, jerk and joint length.

**Targets** of issue 18 (with post-processing): time to the task done below (a)'s on
every scene, ≥ 1.3× on the shelf; execution and jerk no worse than (a)'s, joint length
within 10 % (medians); planning to a post-processed trajectory ≥ 8× (open) and ≥ 10×
(shelf); the experience batch with a lower fallback rate and median than the first.
Of issue 7 (planning alone): on the shelf (c) ≥ 10× faster than (a) at the median and
≥ 30× at the 95th percentile with a success rate at least as high; on the open table
≥ 2× (median); (c) faster than (b) on every scene (median). Exit status 1 when one is
missed. ``--quick``: 90 training episodes a scene, 20 problems; ``--problems N``: N
problems a scene; ``--training DIR`` keeps the training there and reuses it on the next
run; ``--problem-seed S``: other workcells and problems (the settings were tuned on
2026).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from _common import machine, pin_to_one_core

SCENES = ("open", "cluttered", "shelf")
TRAIN_SEED = 0
#: The slip rate of every strategy in the training episodes (the simulator's default before
#: issue 8 made the side grasp failure-prone; slips do not change the reaches learned).
TRAIN_P_DROP = 0.04
TRAIN_EPISODES = 150
QUICK_TRAIN_EPISODES = 90
MIN_CLUSTER_SIZE = 2
PROBLEM_SEED = 2026
#: The problems of the experience batch (--experience): the same workcells, new objects.
EXPERIENCE_SEED = 3026
#: Where the experience batch runs by default (issue 18's target: the shelf).
EXPERIENCE_SCENES = ("shelf",)
PROBLEMS = 100
QUICK_PROBLEMS = 20
WARMUPS = 2
TIME_LIMIT = 5.0
EPS_DELTA = 0.15
LIMIT = 10
SPACING = 0.06
THIN_TOLERANCE = 0.2
POSITION_TOLERANCE = 1e-3
ANGLE_TOLERANCE = 1e-2
IK_RESTARTS = 20
GOAL_RESTARTS = 20
POSTURES = 2
BATCH = 2
COARSE = 4
EXTRA = 3

#: The post-processing shared by every method (robomem.plan.timing.post_process): on by
#: default, --no-post-process gives the figures of issue 7 (the trapezoidal profile, no
#: shortcutting) instead.
POST_PROCESS = True
#: Shortcut attempts: 10 gave RRTConnect's paths their shortest median time to the task
#: done on the shelf and among clutter (0, 10, 25, 50 tried, 20 problems a scene, problem
#: seed 2026; docs/benchmarks.md): the baseline's own best, the same for every method.
POST_ATTEMPTS = 10
#: Shortcutting stops after this many attempts in a row that shortened nothing (OMPL's
#: maxEmptySteps); None: every attempt (--max-empty).
POST_MAX_EMPTY: int | None = None
#: The robot's own limits (the URDF's velocities, Franka's datasheet accelerations) by
#: default; --half-speed: those of issue 7's execution figures (the simulator's
#: trapezoidal profile: half the URDF's velocities, 3 rad/s²).
HALF_SPEED = False

TARGET_SHELF_MEDIAN = 10.0
TARGET_SHELF_P95 = 30.0
TARGET_OPEN_MEDIAN = 2.0

METHODS = ("rrt", "prm", "robomem")
NAMES = {
    "rrt": "(a) RRTConnect from scratch",
    "prm": "(b) PRM, roadmap kept",
    "robomem": "(c) robomem recall (+ RRTConnect)",
}
KEY = {"task": "GRASP", "frame": "panda_hand", "reference": "panda_link0"}


# --- training ---------------------------------------------------------------------------


def train(folder: Path, episodes: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """Simulate, ingest and learn, one KB a scene kind; return the KBs and what happened."""
    from robomem.extract import extract_trajectories
    from robomem.io.knowrob import read_tasks
    from robomem.io.motion import load_buffer
    from robomem.io.store import write_episodes
    from robomem.kb import MotionKB
    from robomem.learn import learn
    from robomem.sim.episode import STRATEGIES, EpisodeConfig
    from robomem.sim.experiment import simulate

    saved = folder / "training.json"
    if saved.exists():
        info = json.loads(saved.read_text())
        return {k: MotionKB(folder / f"motions-{k}.sqlite") for k in info["scenes"]}, info
    info: dict[str, Any] = {"scenes": {}}
    kbs = {}
    begin = time.perf_counter()
    for kind in SCENES:
        simulate(
            folder / kind,
            episodes=episodes,
            scene=kind,
            seed=TRAIN_SEED,
            per_experiment=10,
            bags=False,
            config=EpisodeConfig(p_drop=dict.fromkeys(STRATEGIES, TRAIN_P_DROP)),
        )
        trajectories = []
        for exp in sorted((folder / kind).glob("experiment-*")):
            log = read_tasks(exp / "task_log.owl")
            ids = log.by_id()
            reaches = []
            for grasp in log.select(context="GRASP", outcome="succeeded"):
                moves = [
                    ids[s] for s in grasp.subtasks if ids[s].context == "WITH-FAILURE-HANDLING"
                ]
                reaches.append(replace(grasp, end=moves[0].end))
            buffer, _ = load_buffer(sorted(exp.glob("tf.json*")))
            found = extract_trajectories(
                reaches,
                buffer,
                frame=KEY["frame"],
                reference=KEY["reference"],
                sources=[str(exp / "tf.json.gz")],
            )
            trajectories += found.trajectories
        write_episodes(folder / f"episodes-{kind}", trajectories)
        kb = MotionKB(folder / f"motions-{kind}.sqlite")
        report = learn(
            folder / f"episodes-{kind}",
            kb,
            task="GRASP",
            frame=KEY["frame"],
            reference=KEY["reference"],
            min_cluster_size=MIN_CLUSTER_SIZE,
            # The settings docs/benchmarks.md's figures were measured with: HDBSCAN's
            # clusters only (storing its noise as one-member motions made planning slower).
            tolerance=0.0,
            noise="drop",
        )
        kbs[kind] = kb
        info["scenes"][kind] = {
            "episodes": len(trajectories),
            "stored": len(report.stored),
            "noise": sum(g.noise for g in report.groups),
        }
    info["seconds"] = time.perf_counter() - begin
    saved.write_text(json.dumps(info))
    return kbs, info


# --- problems ---------------------------------------------------------------------------


@dataclass
class Problem:
    """One grasp approach: the objects, the target, and the goal pose of the hand."""

    scene: str
    index: int
    seed: tuple[int, int, int]
    objects: tuple[Any, ...]
    target: str
    strategy: str
    candidate: int
    goal_map: Any  # Pose of panda_hand in map
    goal_position: np.ndarray  # in panda_link0
    goal_orientation: np.ndarray  # (x, y, z, w) in panda_link0
    warmup: bool = False

    def row(self) -> str:
        obj = next(o for o in self.objects if o.name == self.target)
        x, y, z = obj.pose.position
        qz, qw = obj.pose.orientation[2], obj.pose.orientation[3]
        gp = " ".join(f"{v:.4f}" for v in self.goal_position)
        gq = " ".join(f"{v:.4f}" for v in self.goal_orientation)
        kind = "warm-up" if self.warmup else str(self.index)
        return (
            f"| {self.scene} | {kind} | {list(self.seed)} | {self.target} | "
            f"{x:.4f} {y:.4f} {z:.4f} {2 * math.atan2(qz, qw):.4f} | {self.strategy} | "
            f"{self.candidate} | {gp} | {gq} |"
        )


def relative(base: Any, pose: Any) -> tuple[np.ndarray, np.ndarray]:
    """``pose`` (in map) in the frame of ``base`` (in map): position and (x, y, z, w)."""
    from scipy.spatial.transform import Rotation

    r = Rotation.from_quat(base.orientation)
    p = r.inv().apply(np.subtract(pose.position, base.position))
    q = (r.inv() * Rotation.from_quat(pose.orientation)).as_quat()
    return p, q if q[3] >= 0 else -q


def make_problems(
    world: Any, s: int, count: int, seed0: int | None = None
) -> tuple[list[Problem], int]:
    """``WARMUPS + count`` problems in ``world``'s workcell, drawn from ``seed0``
    (``PROBLEM_SEED`` by default); and how many draws had none."""
    from robomem.sim import Pose, cartesian_path, resample_objects
    from robomem.sim.episode import (
        GRASP_CANDIDATES,
        HOME,
        EpisodeConfig,
        grasp_frames,
        strategies_for,
    )

    cfg = EpisodeConfig()
    workcell = world.scene
    problems: list[Problem] = []
    skipped = 0
    j = 0
    while len(problems) < WARMUPS + count:
        seed = (PROBLEM_SEED if seed0 is None else seed0, s, j)
        j += 1
        rng = np.random.default_rng(list(seed))
        scene = resample_objects(workcell, rng)
        world.replace_objects(scene.objects)
        obj = scene.objects[int(rng.integers(len(scene.objects)))]
        choices = strategies_for(scene.kind)
        strategy = choices[int(rng.integers(len(choices)))]
        ik_seed = int(rng.integers(0, 2**31 - 1))
        rotation, approach = grasp_frames(strategy, obj.pose, scene.base)
        quat = tuple(float(v) for v in rotation.as_quat())
        found = None
        for k, (height, offset) in enumerate(GRASP_CANDIDATES):
            grasp = np.asarray(obj.pose.position) + np.array([0.0, 0.0, height])
            pre = grasp - offset * cfg.pregrasp_offset * approach
            q_pre = world.inverse_kinematics(
                tuple(pre), quat, np.asarray(HOME), check_collision=True, seed=ik_seed + k
            )
            if q_pre is None:
                continue
            straight = cartesian_path(
                world, q_pre, Pose.of(grasp, quat), steps=25, ignore=(obj.name,)
            )
            if straight is not None:
                found = (k, q_pre)
                break
        if found is None:
            skipped += 1
            continue
        goal = world.forward_kinematics(found[1], "panda_hand")
        gp, gq = relative(scene.base, goal)
        n = len(problems)
        problems.append(
            Problem(
                scene=scene.kind,
                index=n - WARMUPS,
                seed=seed,
                objects=scene.objects,
                target=obj.name,
                strategy=strategy,
                candidate=found[0],
                goal_map=goal,
                goal_position=gp,
                goal_orientation=gq,
                warmup=n < WARMUPS,
            )
        )
    return problems, skipped


# --- the methods ------------------------------------------------------------------------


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


def goal_ik(world: Any, problem: Problem, seed: int) -> np.ndarray | None:
    from robomem.sim.episode import HOME

    q: np.ndarray | None = world.inverse_kinematics(
        problem.goal_map.position,
        problem.goal_map.orientation,
        np.asarray(HOME),
        link="panda_hand",
        check_collision=True,
        max_restarts=IK_RESTARTS,
        seed=seed,
    )
    return q


def run_rrt(world: Any, checker: Any, problem: Problem, seed: int) -> Outcome:
    from robomem.sim import plan_rrt_connect
    from robomem.sim.episode import HOME

    begin = time.perf_counter()
    q_goal = goal_ik(world, problem, seed)
    if q_goal is None:
        return Outcome(time.perf_counter() - begin, None, "no goal IK")
    path = plan_rrt_connect(
        world, np.asarray(HOME), q_goal, time_limit=TIME_LIMIT, seed=seed, checker=checker
    )
    seconds = time.perf_counter() - begin
    if path is None:
        return Outcome(seconds, None, "no plan within the time limit")
    return Outcome(seconds, path.configurations)


def run_prm(world: Any, prm: Any, problem: Problem, seed: int) -> Outcome:
    from robomem.sim.episode import HOME

    begin = time.perf_counter()
    q_goal = goal_ik(world, problem, seed)
    if q_goal is None:
        return Outcome(time.perf_counter() - begin, None, "no goal IK")
    path = prm.plan(np.asarray(HOME), q_goal, time_limit=TIME_LIMIT)
    seconds = time.perf_counter() - begin
    if path is None:
        return Outcome(seconds, None, "no plan within the time limit")
    return Outcome(seconds, path.configurations, extra={"milestones": prm.milestones})


class Robomem:
    """Method (c): the library's memory planner (:class:`robomem.plan.MemoryPlanner`),
    with RRTConnect as its fallback and the simulator's IK as its last goal solver."""

    def __init__(self, kb: Any, chain: Any, world: Any, checker: Any) -> None:
        from robomem.plan.memory import MemoryPlanner, PlannerSettings, rrt_connect_fallback
        from robomem.sim.episode import HOME

        self.world = world
        self.home = np.asarray(HOME, dtype=np.float64)
        self.problem: Problem | None = None
        settings = PlannerSettings(
            eps_delta=EPS_DELTA,
            limit=LIMIT,
            spacing=SPACING,
            thin_tolerance=THIN_TOLERANCE,
            goal_restarts=GOAL_RESTARTS,
            postures=POSTURES,
            extra_postures=EXTRA,
            batch=BATCH,
            coarse=COARSE,
        )
        self.planner = MemoryPlanner(
            kb,
            chain,
            checker,
            fallback=rrt_connect_fallback(world, checker, time_limit=TIME_LIMIT),
            goal_solver=self.goal,
            settings=settings,
        )

    def goal(self, position: np.ndarray, orientation: np.ndarray, seed: int) -> Any:
        """The simulator's IK of the current problem's goal (in the map frame)."""
        assert self.problem is not None
        return goal_ik(self.world, self.problem, seed)

    def __call__(self, problem: Problem, seed: int) -> Outcome:
        self.problem = problem
        begin = time.perf_counter()
        found = self.planner.plan(
            self.home, problem.goal_position, problem.goal_orientation, seed=seed, **KEY
        )
        seconds = time.perf_counter() - begin
        extra = {"how": found.how, "tried": found.tried, "source": found.source, "result": found}
        note = "" if found.path is not None else found.how
        return Outcome(seconds, found.path, note, fallback=found.fallback, extra=extra)


# --- referee and figures ------------------------------------------------------------------


def referee(world: Any, checker: Any, problem: Problem, path: np.ndarray) -> str:
    """Empty when the path is executable and collision-free, else why not."""
    from robomem.sim.episode import HOME

    if not np.allclose(path[0], HOME, atol=1e-9):
        return "does not start at home"
    end = world.forward_kinematics(path[-1], "panda_hand")
    err = float(np.linalg.norm(np.subtract(end.position, problem.goal_map.position)))
    dot = abs(float(np.dot(end.orientation, problem.goal_map.orientation)))
    angle = 2.0 * math.acos(min(1.0, dot))
    if err > POSITION_TOLERANCE or angle > ANGLE_TOLERANCE:
        return f"ends {1e3 * err:.2f} mm, {angle:.4f} rad off the goal"
    if not checker.path_free(path):
        return "collides (dense check)"
    return ""


def post_processed(
    chain: Any, checker: Any, limits: Any, path: np.ndarray, seed: int
) -> tuple[float, dict[str, float], Any]:
    """The shared post-processing of every method's path (``robomem.plan.timing``): its
    seconds, the figures of the trajectory it gives, and the trajectory."""
    from robomem.plan.timing import is_free_from, post_process

    begin = time.perf_counter()
    tr = post_process(
        path,
        limits,
        is_free_from(checker),
        seed=seed,
        attempts=POST_ATTEMPTS,
        resolution=checker.step,
        max_empty=POST_MAX_EMPTY,
    )
    seconds = time.perf_counter() - begin
    hand = np.array([chain.fk(v)[0] for v in tr.positions])
    return (
        seconds,
        {
            "joint_length": tr.path_length(),
            "hand_length": float(np.sum(np.linalg.norm(np.diff(hand, axis=0), axis=1))),
            "duration": tr.duration,
            "jerk": tr.jerk_squared_sum(),
            "waypoints": float(len(path)),
        },
        tr,
    )


def path_figures(chain: Any, path: np.ndarray) -> dict[str, float]:
    from robomem.sim import time_parameterize

    dt = 0.02
    times, q = time_parameterize(path, dt=dt)
    uniform = q if len(times) < 2 or times[-1] - times[-2] > dt - 1e-9 else q[:-1]
    jerk = np.diff(uniform, n=3, axis=0) / dt**3 if len(uniform) > 3 else np.zeros((0, 7))
    hand = np.array([chain.fk(v)[0] for v in q])
    return {
        "joint_length": float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1))),
        "hand_length": float(np.sum(np.linalg.norm(np.diff(hand, axis=0), axis=1))),
        "duration": float(times[-1]),
        "jerk": float(np.sum(jerk**2) * dt),
        "waypoints": float(len(path)),
    }


def percentile(seconds: Sequence[float], ok: Sequence[bool], p: float) -> float:
    """Nearest-rank percentile with failures as infinity."""
    values = np.sort([s if good else math.inf for s, good in zip(seconds, ok, strict=True)])
    rank = max(1, math.ceil(p / 100.0 * len(values)))
    return float(values[rank - 1])


def ms(value: float) -> str:
    return f"> {1e3 * TIME_LIMIT:,.0f} (∞)" if math.isinf(value) else f"{1e3 * value:,.1f}"


@dataclass
class SceneResult:
    scene: str
    outcomes: dict[str, list[Outcome]]
    verdicts: dict[str, list[str]]
    figures: dict[str, list[dict[str, float]]]
    skipped: int
    milestones: int
    problems: list[Problem]
    #: the experience batch (--experience), and what was remembered before it
    second: SceneResult | None = None
    remembered: int = 0
    remember_seconds: float = 0.0


def summarize(r: SceneResult) -> dict[str, dict[str, float]]:
    out = {}
    for m in r.outcomes:
        secs = [o.seconds for o in r.outcomes[m]]
        ok = [
            v == "" and o.path is not None
            for o, v in zip(r.outcomes[m], r.verdicts[m], strict=True)
        ]
        figs = [f for f, good in zip(r.figures[m], ok, strict=True) if good]
        solved = [s for s, good in zip(secs, ok, strict=True) if good]

        def mean(key: str, figs: list[dict[str, float]] = figs) -> float:
            return float(np.mean([f[key] for f in figs])) if figs else math.nan

        def median(key: str, figs: list[dict[str, float]] = figs) -> float:
            return float(np.median([f[key] for f in figs])) if figs else math.nan

        post = [o.post_seconds for o in r.outcomes[m]]
        done = [
            o.seconds + o.post_seconds + f.get("duration", 0.0)
            for o, f in zip(r.outcomes[m], r.figures[m], strict=True)
        ]
        ready = [o.seconds + o.post_seconds for o in r.outcomes[m]]
        out[m] = {
            "done_median": percentile(done, ok, 50),
            "ready_median": percentile(ready, ok, 50),
            "post_median": float(np.median([p for p, good in zip(post, ok, strict=True) if good]))
            if any(ok)
            else math.nan,
            "median": percentile(secs, ok, 50),
            "p95": percentile(secs, ok, 95),
            "success": float(np.mean(ok)),
            "solved_median": float(np.median(solved)) if solved else math.nan,
            "mean_time": float(np.mean(secs)),
            "joint_length": mean("joint_length"),
            "hand_length": mean("hand_length"),
            "duration": mean("duration"),
            "jerk": mean("jerk"),
            "duration_median": median("duration") if POST_PROCESS else math.nan,
            "jerk_median": median("jerk") if POST_PROCESS else math.nan,
            "joint_length_median": median("joint_length") if POST_PROCESS else math.nan,
            "waypoints": mean("waypoints"),
            "checks": float(np.mean([o.checks for o in r.outcomes[m]])),
            "fallback": float(np.mean([o.fallback for o in r.outcomes[m]])),
            "rejected": float(
                sum(
                    1
                    for o, v in zip(r.outcomes[m], r.verdicts[m], strict=True)
                    if o.path is not None and v
                )
            ),
        }
    return out


# --- the run ------------------------------------------------------------------------------


def run_batch(
    problems: list[Problem],
    methods: Sequence[str],
    runs: dict[str, Callable[[Problem, int], Outcome]],
    world: Any,
    checker: Any,
    chain: Any,
    limits: Any,
    log: Callable[[str], None],
) -> tuple[dict[str, list[Outcome]], dict[str, list[str]], dict[str, list[dict[str, float]]]]:
    """Every method on every problem: its outcome, the referee's verdict, and the figures
    of its post-processed trajectory (kept in ``outcome.extra["trajectory"]``)."""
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
                referee(world, checker, problem, outcome.path)
                if outcome.path is not None
                else outcome.note
            )
            fig: dict[str, float] = {}
            if not verdict and outcome.path is not None:
                if POST_PROCESS:  # the warm-ups too: the first call imports toppra
                    outcome.post_seconds, fig, trajectory = post_processed(
                        chain, checker, limits, outcome.path, seed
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
    kb: Any, s: int, kind: str, count: int, log: Callable[[str], None], experience: bool = False
) -> SceneResult:
    """The problems of one scene kind, every method; with ``experience``, then (c)'s
    solutions remembered and a second batch of problems (seed ``EXPERIENCE_SEED``, the same
    workcell) run by (a) and (c)."""
    import pybullet_data

    from robomem.kinematics import SerialChain
    from robomem.plan.timing import JointLimits
    from robomem.sim import RoadmapPlanner, World, WorldChecker, make_scene

    urdf = Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"
    chain = SerialChain.from_urdf(urdf, "panda_link0", "panda_hand")
    workcell = make_scene(kind, np.random.default_rng([PROBLEM_SEED, s]))
    world = World(workcell)
    checker = WorldChecker(world)
    problems, skipped = make_problems(world, s, count)
    world.replace_objects(workcell.objects)
    prm = RoadmapPlanner(world, seed=PROBLEM_SEED + s, checker=checker)
    ours = Robomem(kb, chain, world, checker)
    limits = JointLimits.from_urdf(urdf, "panda_link0", "panda_hand")
    if HALF_SPEED:
        limits = JointLimits(limits.lower, limits.upper, limits.velocity * 0.5, 3.0)
    runs: dict[str, Callable[[Problem, int], Outcome]] = {
        "rrt": lambda p, seed: run_rrt(world, checker, p, seed),
        "prm": lambda p, seed: run_prm(world, prm, p, seed),
        "robomem": ours,
    }
    outcomes, verdicts, figures = run_batch(
        problems, METHODS, runs, world, checker, chain, limits, log
    )
    milestones = prm.milestones
    prm.close()
    result = SceneResult(kind, outcomes, verdicts, figures, skipped, milestones, problems)
    if experience:
        result.second = second_batch(result, ours, kb, s, count, world, checker, chain, limits, log)
    world.close()
    return result


def second_batch(
    first: SceneResult,
    ours: Robomem,
    kb: Any,
    s: int,
    count: int,
    world: Any,
    checker: Any,
    chain: Any,
    limits: Any,
    log: Callable[[str], None],
) -> SceneResult:
    """Experience: every problem (c) solved in ``first`` remembered
    (``MemoryPlanner.remember`` of its post-processed trajectory, into a copy of the KB,
    and its joint path shortened offline into the path memory, each with that problem's
    objects in place; its goal posture is in the posture memory already), then ``count``
    new problems of seed ``EXPERIENCE_SEED`` in the same workcell, run by (a), by (c) and,
    as the control, by (c) without what was remembered (``fresh``: the first KB, the
    posture memory as it was after the first batch, no remembered paths)."""
    from robomem.kb import MotionKB

    scratch = tempfile.TemporaryDirectory(prefix="robomem-bench-experience-")
    copy = Path(scratch.name) / "motions.json"
    kb.export_json(copy)
    grown = MotionKB(Path(scratch.name) / "motions.sqlite")
    grown.import_json(copy)
    fresh = Robomem(kb, chain, world, checker)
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
        planner.remember(found, **KEY)
    remembered = len(grown.list()) - before
    seconds = time.perf_counter() - begin
    log(f"  {first.scene}: {remembered} solutions remembered in {seconds:.1f} s")
    problems, skipped = make_problems(world, s, count, EXPERIENCE_SEED)
    runs: dict[str, Callable[[Problem, int], Outcome]] = {
        "rrt": lambda p, seed: run_rrt(world, checker, p, seed),
        "robomem": ours,
        "fresh": fresh,
    }
    outcomes, verdicts, figures = run_batch(
        problems, tuple(runs), runs, world, checker, chain, limits, log
    )
    planner.kb = kb
    grown.close()
    scratch.cleanup()
    result = SceneResult(first.scene, outcomes, verdicts, figures, skipped, 0, problems)
    result.remembered, result.remember_seconds = remembered, seconds
    return result


def runs_json(r: SceneResult) -> dict[str, list[dict[str, Any]]]:
    """Every run of every method of ``r``, for ``--json``."""
    return {
        m: [
            {
                "problem": p.index,
                "seconds": o.seconds,
                "verdict": v,
                "fallback": o.fallback,
                "post_seconds": o.post_seconds,
                **f,
                **{k: x for k, x in o.extra.items() if k != "result"},
            }
            for p, o, v, f in zip(
                [p for p in r.problems if not p.warmup],
                r.outcomes[m],
                r.verdicts[m],
                r.figures[m],
                strict=True,
            )
        ]
        for m in r.outcomes
    }


def issue18_targets(
    results: list[SceneResult], summaries: dict[str, Any], failures: list[str]
) -> None:
    """Print issue 18's targets (time to the task done, the trajectories, planning to a
    post-processed trajectory, experience) and add the missed ones to ``failures``."""
    ready_goal = {"open": 8.0, "shelf": 10.0}

    def check(name: str, ok: bool, text: str) -> None:
        print(f"- {name}: {text}: {'met' if ok else 'MISSED'}")
        if not ok:
            failures.append(name)

    print("\nTargets of issue 18 (medians; a / c is RRTConnect's over robomem's)")
    for r in results:
        a, c = summaries[r.scene]["rrt"], summaries[r.scene]["robomem"]
        done = a["done_median"] / c["done_median"]
        goal = 1.3 if r.scene == "shelf" else 1.0 + 1e-12
        check(f"{r.scene}, time to the task done", done >= goal, f"{done:.2f}× (≥ {goal:.3g}×)")
        check(
            f"{r.scene}, execution",
            c["duration_median"] <= a["duration_median"],
            f"{c['duration_median']:.2f} s vs {a['duration_median']:.2f} s (no worse)",
        )
        check(
            f"{r.scene}, jerk",
            c["jerk_median"] <= a["jerk_median"],
            f"{c['jerk_median']:,.0f} vs {a['jerk_median']:,.0f} rad²/s⁵ (no worse)",
        )
        length = c["joint_length_median"] / a["joint_length_median"] - 1.0
        check(
            f"{r.scene}, joint path length",
            length <= 0.10,
            f"{100 * length:+.1f} % (within 10 %: at most 10 % longer; shorter is better)",
        )
        if r.scene in ready_goal:
            ready = a["ready_median"] / c["ready_median"]
            check(
                f"{r.scene}, planning to a post-processed trajectory",
                ready >= ready_goal[r.scene],
                f"{ready:.1f}× ({1e3 * a['ready_median']:.0f} / {1e3 * c['ready_median']:.0f} ms; "
                f"≥ {ready_goal[r.scene]:g}×; planning alone "
                f"{a['median'] / c['median']:.1f}×)",
            )
        if r.second is not None:
            two = summarize(r.second)
            c2, a2, f2 = two["robomem"], two["rrt"], two["fresh"]
            print(
                f"\nExperience, {r.scene}: {r.second.remembered} solutions of (c) remembered "
                f"in {r.second.remember_seconds:.1f} s (not timed), then "
                f"{len(r.second.outcomes['rrt'])} new problems (seed {EXPERIENCE_SEED}, "
                f"{r.second.skipped} draws skipped)"
            )
            print(
                "| batch | method | fallback | median ms | post-process ms | execution s | "
                "done s | a / this, done |"
            )
            print("|---|---|---:|---:|---:|---:|---:|---:|")
            rows = (
                ("first", "(a)", a, a),
                ("first", "(c)", c, a),
                ("second", "(a)", a2, a2),
                ("second", "(c), remembered the first", c2, a2),
                ("second", "(c), not (the control)", f2, a2),
            )
            for name, method, x, y in rows:
                print(
                    f"| {name} | {method} | {100 * x['fallback']:.0f} % | {ms(x['median'])} | "
                    f"{ms(x['post_median'])} | {x['duration_median']:.2f} | "
                    f"{x['done_median']:.2f} | "
                    f"{y['done_median'] / x['done_median']:.2f}× |"
                )
            hows = [o.extra.get("how", "") for o in r.second.outcomes["robomem"]]
            print(
                f"(c) in the second batch: {hows.count('remembered')} of {len(hows)} answered "
                "by a remembered joint path"
            )
            check(
                f"{r.scene}, experience",
                c2["fallback"] < c["fallback"] and c2["median"] < c["median"],
                f"fallback {100 * c['fallback']:.0f} % → {100 * c2['fallback']:.0f} %, median "
                f"{ms(c['median'])} → {ms(c2['median'])} ms (both lower)",
            )


def main(argv: list[str] | None = None) -> int:
    global POST_PROCESS, HALF_SPEED, PROBLEM_SEED, POST_MAX_EMPTY
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help=f"{QUICK_PROBLEMS} problems a scene, less training"
    )
    parser.add_argument("--problems", type=int, default=None, metavar="N", help="problems a scene")
    parser.add_argument("--scenes", nargs="+", choices=SCENES, default=list(SCENES))
    parser.add_argument("--json", type=Path, default=None, help="also write every figure here")
    parser.add_argument(
        "--half-speed",
        action="store_true",
        help="post-process at issue 7's execution limits (half the URDF's velocities, 3 rad/s²)",
    )
    parser.add_argument(
        "--no-post-process",
        action="store_true",
        help="time the paths as issue 7 did (trapezoidal, at rest at every waypoint)",
    )
    parser.add_argument(
        "--training", type=Path, default=None, help="keep the training here (reused if there)"
    )
    parser.add_argument(
        "--problem-seed",
        type=int,
        default=PROBLEM_SEED,
        help=f"the workcells' and the problems' seed (default {PROBLEM_SEED}; the settings "
        "were tuned on it)",
    )
    parser.add_argument(
        "--max-empty",
        type=int,
        default=POST_MAX_EMPTY,
        metavar="K",
        help="stop shortcutting after K attempts in a row that shortened nothing",
    )
    parser.add_argument(
        "--experience",
        nargs="*",
        choices=SCENES,
        default=list(EXPERIENCE_SCENES),
        metavar="SCENE",
        help="the scenes where (c)'s solutions are then remembered and a second batch of "
        f"new problems (seed {EXPERIENCE_SEED}) in the same workcell is run by (a) and (c); "
        f"default: {' '.join(EXPERIENCE_SCENES)}; none: --no-experience",
    )
    parser.add_argument(
        "--no-experience", action="store_const", const=[], dest="experience", help="no second batch"
    )
    args = parser.parse_args(argv)
    POST_PROCESS = not args.no_post_process
    HALF_SPEED = args.half_speed
    PROBLEM_SEED = args.problem_seed
    POST_MAX_EMPTY = args.max_empty
    if not POST_PROCESS:
        args.experience = []  # it remembers the post-processed trajectories
    count = args.problems or (QUICK_PROBLEMS if args.quick else PROBLEMS)
    episodes = QUICK_TRAIN_EPISODES if args.quick else TRAIN_EPISODES
    started = time.perf_counter()

    def log(text: str) -> None:
        print(text, file=sys.stderr, flush=True)

    tmp = tempfile.TemporaryDirectory(prefix="robomem-bench-planning-")
    folder = args.training or Path(tmp.name)
    log(f"training: simulating {episodes} episodes a scene …")
    kbs, trained = train(folder, episodes)
    pinning = pin_to_one_core()

    from importlib.metadata import version

    info = machine()
    print("bench_planning: time to a collision-free grasp approach, robomem against OMPL")
    print(
        f"machine: {info.get('Model name', '?')}, {info.get('CPU(s)', '?')} CPUs, "
        f"{info['Memory']}; Python {info['Python']}, numpy {np.__version__}, "
        f"pybullet {version('pybullet')}, ompl {version('ompl')}"
    )
    print(f"one core: {pinning}")
    print(
        f"\ntraining (seed {TRAIN_SEED}, {episodes} episodes a scene simulated on all CPUs, "
        f"ingested and learned in {trained['seconds']:.0f} s; one KB a scene kind, HDBSCAN "
        f"min_cluster_size {MIN_CLUSTER_SIZE}): "
        + "; ".join(
            f"{k} {v['episodes']} succeeded GRASPs → {v['stored']} stereotypes ({v['noise']} noise)"
            for k, v in trained["scenes"].items()
        )
    )
    print(
        f"settings: {count} problems a scene (+{WARMUPS} warm-ups), problem seed "
        f"{PROBLEM_SEED}; planner time limit {TIME_LIMIT:g} s a query for (a), (b) and (c)'s "
        f"fallback; recall eps_delta {EPS_DELTA} m, limit {LIMIT}, points every "
        f"{SPACING} m, thinning {THIN_TOLERANCE} rad, {GOAL_RESTARTS} goal IK restarts, "
        f"{POSTURES} goal postures (+{EXTRA}), candidates in batches of {BATCH}, motions "
        f"checked every {COARSE}th configuration first; "
        f"(a)/(b) goal IK: pybullet, {IK_RESTARTS} restarts; every motion checked at most "
        "0.065 rad apart (OMPL's resolution, 0.5 % of the joint box's diagonal)"
    )

    results = []
    for s, kind in enumerate(SCENES):
        if kind not in args.scenes:
            continue
        log(f"{kind}: problems and runs …")
        results.append(run_scene(kbs[kind], s, kind, count, log, kind in args.experience))

    failures: list[str] = []
    summaries = {r.scene: summarize(r) for r in results}
    if POST_PROCESS:
        print(
            "\nTime to the task done (medians over the problems; done: failures as never; "
            "execution, jerk, joint length: over the successes): planning, "
            "the shared post-processing (shortcut, smoothed, TOPP-RA at "
            + (
                "half the URDF's velocities and 3 rad/s²"
                if HALF_SPEED
                else "the URDF's velocities and the datasheet's accelerations"
            )
            + "), execution."
        )
        print(
            "| scene | method | plan ms | post-process ms | execution s | jerk rad²/s⁵ | "
            "joint length rad | done s | a / this |"
        )
        print("|---|---|---:|---:|---:|---:|---:|---:|---:|")
        for r in results:
            sm = summaries[r.scene]
            for m in METHODS:
                f = sm[m]
                print(
                    f"| {r.scene} | {NAMES[m]} | {ms(f['median'])} | "
                    f"{ms(f['post_median'])} | {f['duration_median']:.2f} | "
                    f"{f['jerk_median']:,.0f} | {f['joint_length_median']:.2f} | "
                    f"{f['done_median']:.2f} | {sm['rrt']['done_median'] / f['done_median']:.2f}× |"
                )
    print(
        "\nTime to a path the referee accepts (ms; failures count as never), success, and "
        "the paths (means over the successes)."
    )
    for r in results:
        sm = summaries[r.scene]
        print(
            f"\n### {r.scene}: {count} problems ({r.skipped} draws without a grasp skipped); "
            f"PRM roadmap at the end: {r.milestones} milestones"
        )
        print(
            "| method | median ms | p95 ms | success | joint length rad | hand length m | "
            "execution s | jerk rad²/s⁵ | waypoints | checks | mean ms | a / this (median) |"
        )
        print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for m in METHODS:
            f = sm[m]
            ratio = sm["rrt"]["median"] / f["median"]
            print(
                f"| {NAMES[m]} | {ms(f['median'])} | {ms(f['p95'])} | "
                f"{100 * f['success']:.0f} % | {f['joint_length']:.2f} | "
                f"{f['hand_length']:.3f} | {f['duration']:.2f} | {f['jerk']:,.0f} | "
                f"{f['waypoints']:.1f} | {f['checks']:,.0f} | {1e3 * f['mean_time']:,.1f} | "
                f"{ratio:.1f}× |"
            )
        fails = {m: sorted({v for v in r.verdicts[m] if v}) for m in METHODS if any(r.verdicts[m])}
        c = sm["robomem"]
        print(
            f"(c) planned the rest with RRTConnect on {100 * c['fallback']:.0f} % of the "
            f"problems; failures: "
            + (
                "; ".join(
                    f"{m}: "
                    + ", ".join(f"{sum(1 for v in r.verdicts[m] if v == w)}× {w}" for w in ws)
                    for m, ws in fails.items()
                )
                or "none"
            )
        )

    if POST_PROCESS:
        issue18_targets(results, summaries, failures)
    print("\nTargets of issue 7 (planning alone, to a path the referee accepts)")

    def target(name: str, value: float, goal: float, ok: bool | None = None) -> None:
        met = value >= goal if ok is None else ok
        print(f"- {name}: {value:.1f}× (target ≥ {goal:g}×): {'met' if met else 'MISSED'}")
        if not met:
            failures.append(name)

    for r in results:
        sm = summaries[r.scene]
        a, b, c = sm["rrt"], sm["prm"], sm["robomem"]
        if r.scene == "shelf":
            target("shelf, median, (c) vs (a)", a["median"] / c["median"], TARGET_SHELF_MEDIAN)
            both = [
                (oa.seconds, oc.seconds)
                for oa, va, oc, vc in zip(
                    r.outcomes["rrt"],
                    r.verdicts["rrt"],
                    r.outcomes["robomem"],
                    r.verdicts["robomem"],
                    strict=True,
                )
                if not va and not vc
            ]
            pa = pc = math.inf
            if both:
                pa, pc = (percentile([x[k] for x in both], [True] * len(both), 95) for k in (0, 1))
            if math.isinf(a["p95"]):
                # (a) failed on more than 5 %: its p95 is "never" and any ratio would pass;
                # judge on the problems both solved instead.
                print(
                    f"- shelf, p95: (a) failed on {100 * (1 - a['success']):.0f} % (p95 never), "
                    f"(c) {ms(c['p95'])} ms; judged on the {len(both)} problems both solved:"
                )
                target("shelf, p95, (c) vs (a), both solved", pa / pc, TARGET_SHELF_P95)
            else:
                target("shelf, p95, (c) vs (a)", a["p95"] / c["p95"], TARGET_SHELF_P95)
            if both:
                print(
                    f"  (on the {len(both)} problems both (a) and (c) solved: p95 (a) {ms(pa)} ms, "
                    f"(c) {ms(pc)} ms; median "
                    f"{np.median([x[0] for x in both]) / np.median([x[1] for x in both]):.1f}×)"
                )
            ok = c["success"] >= a["success"]
            print(
                f"- shelf, success (c) {100 * c['success']:.0f} % vs (a) "
                f"{100 * a['success']:.0f} % (target: at least as high): "
                f"{'met' if ok else 'MISSED'}"
            )
            if not ok:
                failures.append("shelf success")
        if r.scene == "open":
            target("open, median, (c) vs (a)", a["median"] / c["median"], TARGET_OPEN_MEDIAN)
        target(f"{r.scene}, median, (c) vs (b)", b["median"] / c["median"], 1.0 + 1e-12)

    print("\nProblems (object pose: x y z yaw in map; goal: panda_hand in panda_link0)")
    print(
        "| scene | problem | seed | target | object pose | strategy | candidate "
        "| goal position | goal orientation xyzw |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for r in results:
        for p in r.problems:
            print(p.row())
    if args.json:
        everything = {}
        for r in results:
            everything[r.scene] = {"summary": summaries[r.scene], "runs": runs_json(r)}
            if r.second is not None:
                everything[r.scene]["second"] = {
                    "summary": summarize(r.second),
                    "runs": runs_json(r.second),
                }
        args.json.write_text(json.dumps(everything, default=str, indent=1))
    for kb in kbs.values():
        kb.close()
    tmp.cleanup()
    print(f"\nwhole run: {time.perf_counter() - started:.0f} s")
    if failures:
        print("\nmissed: " + "; ".join(failures))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
