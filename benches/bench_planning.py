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
(c) *robomem*: what ``recall`` does, ``MotionKB.query`` (``eps_delta``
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

**Figures** per method and scene: median and 95th percentile of the time to a path the
referee accepts, over all problems with a failure counted as never (∞; the percentile
is then "> budget"); success rate; over the successes: mean path length in joint space
(rad) and of the hand in Cartesian space (m, Rust FK along the time-parameterised
path), execution time and smoothness, the summed squared jerk ``Σ |d³q/dt³|² Δt`` of the
path time-parameterised by ``planning.time_parameterize`` (defaults: half the velocity
limits, 3 rad/s², 50 Hz) and differenced at 50 Hz.

**Targets** (issue 7): on the shelf (c) ≥ 10× faster than (a) at the median and ≥ 30×
at the 95th percentile with a success rate at least as high; on the open table ≥ 2×
(median); (c) faster than (b) on every scene (median). Exit status 1 when one is missed.
``--quick``: 90 training episodes a scene, 20 problems; ``--problems N``: N problems a
scene; ``--training DIR`` keeps the training there and reuses it on the next run.
"""

from __future__ import annotations

import argparse
import itertools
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
    from robomem.kb import MotionKB, learn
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


def make_problems(world: Any, s: int, count: int) -> tuple[list[Problem], int]:
    """``WARMUPS + count`` problems in ``world``'s workcell; and how many draws had none."""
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
        seed = (PROBLEM_SEED, s, j)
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


def blend_orientations(
    orientations: np.ndarray, positions: np.ndarray, start: np.ndarray, goal: np.ndarray
) -> np.ndarray:
    """Orientations turned onto ``start`` at the first point and ``goal`` at the last.

    The rotation taking the first orientation to ``start`` and the one taking the last to
    ``goal`` are interpolated (slerp) by the path's progress and applied on the left, as
    :func:`robomem.recall.adapt` blends the translations of the ends.
    """
    from robomem.recall import progress

    # numpy quaternion algebra (x, y, z, w): scipy's Rotation and Slerp objects cost a
    # millisecond a candidate here, a tenth of method (c)'s time on the shelf.
    rot = np.asarray(orientations, dtype=np.float64)
    inverse = rot[[0, -1]] * np.array([-1.0, -1.0, -1.0, 1.0])
    e0, e1 = _qmul(np.vstack([start, goal]), inverse)
    if float(e0 @ e1) < 0.0:
        e1 = -e1
    theta = math.acos(min(1.0, float(e0 @ e1)))
    s = progress(positions)[:, np.newaxis]
    if theta < 1e-9:
        blend = e0 + s * (e1 - e0)
    else:
        blend = (np.sin((1.0 - s) * theta) * e0 + np.sin(s * theta) * e1) / math.sin(theta)
    blend /= np.linalg.norm(blend, axis=1, keepdims=True)
    out = _qmul(blend, rot)
    out[-1] = goal
    return out


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise quaternion products ``a b`` of (n, 4) arrays (x, y, z, w)."""
    ax, ay, az, aw = a.T
    bx, by, bz, bw = b.T
    return np.column_stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


def by_arc_length(positions: np.ndarray, spacing: float) -> np.ndarray:
    """Indices of points about ``spacing`` apart along the path, the first and last included."""
    steps = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    along = np.concatenate([[0.0], np.cumsum(steps)])
    total = float(along[-1])
    if total <= 0.0:
        return np.array([0, len(positions) - 1])
    marks = np.linspace(0.0, total, max(2, math.ceil(total / spacing) + 1))
    picked = np.searchsorted(along, marks, side="left").clip(0, len(positions) - 1)
    picked[-1] = len(positions) - 1
    return np.unique(picked)


def coarse_to_fine(checker: Any, path: np.ndarray, every: int) -> bool:
    """Whether the motions between ``path``'s waypoints (the first known free) are free.

    Each motion is cut as :meth:`WorldChecker.motion_free` cuts it; every ``every``-th
    configuration of every motion (and its end) is checked first, then the others: a
    path that collides is found at a fraction of the dense checks. The last motion goes
    first (``path`` runs from the goal back: the straight joint motion out of home,
    where most paths that collide do), then the others in order.
    """
    motions = []
    for a, b in itertools.pairwise(path):
        m = max(1, math.ceil(float(np.linalg.norm(b - a)) / checker.step))
        motions.append((a, b, m))
    motions = motions[-1:] + motions[:-1]
    for coarse in (True, False):
        for a, b, m in motions:
            for t in range(1, m + 1):
                if (t % every == 0 or t == m) != coarse:
                    continue
                if checker.in_collision(b if t == m else a + (t / m) * (b - a)):
                    return False
    return True


def thin(path: np.ndarray, tolerance: float) -> list[int]:
    """Douglas–Peucker in joint space: indices of the waypoints to keep."""
    keep = {0, len(path) - 1}
    stack = [(0, len(path) - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        a, b = path[i], path[j]
        d = b - a
        length = float(d @ d)
        seg = path[i + 1 : j] - a
        if length > 0:
            t = np.clip(seg @ d / length, 0.0, 1.0)
            dist = np.linalg.norm(seg - t[:, None] * d, axis=1)
        else:
            dist = np.linalg.norm(seg, axis=1)
        k = int(np.argmax(dist))
        if dist[k] > tolerance:
            m = i + 1 + k
            keep.add(m)
            stack += [(i, m), (m, j)]
    return sorted(keep)


def thinned(checker: Any, joints: np.ndarray, *, waypoints: bool = False) -> tuple[np.ndarray, int]:
    """The path with fewer waypoints, its motions checked densely.

    The waypoints are free already (checked by ``validate_path``), or, with
    ``waypoints``, checked here too (the end of each motion). Each motion of the
    thinned path is checked between its ends; where one collides, the original waypoints
    of that stretch are kept and their motions checked instead. Returns the path and how
    many of the original waypoints it covers free from the start (``len(joints)``: all).
    """
    keep = thin(joints, THIN_TOLERANCE)
    out = [joints[0]]
    for i, j in itertools.pairwise(keep):
        if checker.motion_free(joints[i], joints[j], include_end=waypoints):
            out.append(joints[j])
            continue
        for k in range(i + 1, j + 1):
            if not checker.motion_free(joints[k - 1], joints[k], include_end=waypoints):
                return np.array(out), k
            out.append(joints[k])
    return np.array(out), len(joints)


class Robomem:
    """Method (c): recall, validate from both ends, and plan only what is left."""

    def __init__(self, kb: Any, chain: Any, world: Any, checker: Any) -> None:
        from robomem.sim.episode import HOME

        self.kb, self.chain, self.world, self.checker = kb, chain, world, checker
        self.home = np.asarray(HOME, dtype=np.float64)
        self.start_p, self.start_q = chain.fk(self.home)
        #: the goal configurations of the paths found, each at least 0.3 rad from those
        #: before it, the latest first: the postures this workcell has let the arm use
        self.worked: list[np.ndarray] = []

    def free_goal(self, goal_p: np.ndarray, goal_q: np.ndarray, first: np.ndarray | None) -> Any:
        """A collision-free IK solution of the goal: ``first`` if free, else restarts."""
        if first is not None and not self.checker.in_collision(first):
            return first
        found = self.goal_postures(goal_p, goal_q, 1, remembered=False)
        return found[0] if found else None

    def goal_postures(
        self, goal_p: np.ndarray, goal_q: np.ndarray, count: int, *, remembered: bool = True
    ) -> list[np.ndarray]:
        """Up to ``count`` distinct collision-free IK solutions of the goal.

        Seeded first (unless not ``remembered``) from the latest ``POSTURES`` postures
        remembered (goal configurations of earlier paths in this workcell), then from up
        to ``GOAL_RESTARTS`` random ones.
        """
        rng = np.random.default_rng(0)
        lo, hi = self.chain.lower, self.chain.upper
        found: list[np.ndarray] = []
        seeds = list(self.worked[:POSTURES]) if remembered else []
        for attempt in range(GOAL_RESTARTS + len(seeds)):
            if len(found) == count:
                break
            seed = seeds[attempt] if attempt < len(seeds) else rng.uniform(lo, hi)
            q = self.chain.solve(goal_p, goal_q, seed, rng_seed=attempt)
            if q is None or any(np.linalg.norm(q - f) < 0.3 for f in found):
                continue
            if not self.checker.in_collision(q):
                found.append(q)
        return found

    def options(
        self,
        item: Any,
        points: np.ndarray,
        orients: np.ndarray,
        fwd: np.ndarray | None,
        postures: list[np.ndarray],
        *,
        forward: bool = True,
    ) -> list[tuple[float, Any, np.ndarray, str]]:
        """The joint paths that follow one candidate's hand path, with their lengths.

        ``fwd``, the IK solution forward from home (None: unreachable), unless not
        ``forward``; and backward from each goal posture, entered at the point
        of the path's first half that makes the whole shortest, either by a straight
        joint motion from home or by one from the forward solution of that point (the
        second half, the approach, is always followed in the goal's posture).
        """
        n = len(points)
        out = []
        if fwd is not None:
            # the forward solution's length from home to each point
            head = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(fwd, axis=0), axis=1))])
            if forward:
                out.append((float(head[-1]), item, fwd, "forward"))
        for g, q in enumerate(postures):
            bj, bok = self.chain.solve_path(points[::-1], orients[::-1], q)
            if not np.all(bok):
                continue
            back = np.array(bj)[::-1]
            back[-1] = q
            seg = np.linalg.norm(np.diff(back, axis=0), axis=1)
            rest = np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]])
            cost = (np.linalg.norm(back - self.home, axis=1) + rest)[: n // 2 + 1]
            i = int(np.argmin(cost))
            path = np.vstack([self.home[np.newaxis, :], back[i:]])
            out.append((float(cost[i]), item, path, f"posture {g} from {i}/{n}"))
            if fwd is not None:
                via = (head + np.linalg.norm(back - fwd, axis=1) + rest)[1 : n // 2 + 1]
                j = 1 + int(np.argmin(via))
                path = np.vstack([fwd[: j + 1], back[j:]])
                out.append((float(via[j - 1]), item, path, f"posture {g} switched at {j}/{n}"))
        return out

    def free(self, path: np.ndarray, *, goal_free: bool) -> np.ndarray | None:
        """The path thinned, if it is free; else None.

        The configurations of its last quarter are checked first, from the goal back
        (the goal's own too unless ``goal_free``): where a grasp approach meets the shelf
        or the clutter, so that a path that collides costs a few checks. Then the
        thinned path's motions, coarse to fine (:func:`coarse_to_fine`).
        """
        n = len(path)
        quarter = max(1, (n - 1) // 4)
        screen = path[n - quarter : n - 1] if goal_free else path[n - quarter :]
        if any(self.checker.in_collision(q) for q in screen[::-1]):
            return None
        kept = path[thin(path, THIN_TOLERANCE)]
        return kept if coarse_to_fine(self.checker, kept[::-1], COARSE) else None

    def validate(self, points: np.ndarray, orients: np.ndarray, seed: np.ndarray) -> Any:
        """IK along the points from ``seed``, every configuration collision-checked."""
        from robomem.kinematics import validate_path

        return validate_path(
            points,
            self.chain,
            orientations=orients,
            seed=seed,
            max_unreachable=1.0,
            collision=self.checker,
        )

    def __call__(self, problem: Problem, seed: int) -> Outcome:
        from robomem.recall import adapt
        from robomem.sim import plan_rrt_connect

        begin = time.perf_counter()
        goal_p, goal_q = problem.goal_position, problem.goal_orientation
        # recall's query, and its adaptation of each candidate when the candidate is first
        # tried: most problems take the first or second of LIMIT.
        found = self.kb.query(self.start_p, goal_p, eps_delta=EPS_DELTA, limit=LIMIT, **KEY)
        # the best partial answer: a free start and a free end (possibly empty)
        best: tuple[int, np.ndarray, np.ndarray] | None = None
        tried = []
        prepared: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray | None]] = {}

        def points_of(k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
            """Candidate k's points, orientations and IK forward from home (None when a
            point is unreachable), computed when first asked for."""
            if k not in prepared:
                motion = adapt(found[k].motion.stereotype, self.start_p, goal_p)
                positions = np.asarray(motion.positions)
                assert motion.orientations is not None
                quats = blend_orientations(
                    np.asarray(motion.orientations), positions, self.start_q, goal_q
                )
                picked = by_arc_length(positions, SPACING)
                points, orients = positions[picked], quats[picked]
                joints, ok = self.chain.solve_path(points, orients, self.home)
                fwd = np.array(joints) if np.all(ok) else None
                if fwd is not None:
                    fwd[0] = self.home
                prepared[k] = (points, orients, fwd)
            return prepared[k]

        # Tried in the order of how far each one's last orientation is from the goal's
        # (the rotation its adaptation must blend in), ties by the query's rank.
        def turn(k: int) -> float:
            last = found[k].motion.stereotype.orientations
            if last is None:
                return math.pi
            return 2.0 * math.acos(min(1.0, abs(float(np.dot(last[-1], goal_q)))))

        candidates = [(found[k], k) for k in sorted(range(len(found)), key=turn)]
        # First pass, for a joint path free as a whole: the first candidate forward from
        # home (most problems of the open table and the clutter end there); then, in
        # batches of BATCH candidates, every joint path that follows one (forward, or
        # backward from a goal posture), shortest first; then the same with EXTRA more
        # postures.
        forwarded: set[int] = set()

        def first_free(group: Sequence[tuple[Any, int]], postures: list[np.ndarray]) -> Any:
            options = []
            for item, k in group:
                options += self.options(item, *points_of(k), postures, forward=k not in forwarded)
                forwarded.add(k)
            options.sort(key=lambda o: o[0])
            for _, item, path, how in options:
                kept = self.free(path, goal_free=how != "forward")
                if kept is not None:
                    tried.append(f"{item.id}: {how}")
                    return kept
            return None

        path = first_free(candidates[:1], [])
        postures = self.goal_postures(goal_p, goal_q, POSTURES) if path is None else []
        for start in range(0, len(candidates), BATCH) if path is None else ():
            path = first_free(candidates[start : start + BATCH], postures)
            if path is not None:
                break
        if path is None and EXTRA:
            more = self.goal_postures(goal_p, goal_q, POSTURES + EXTRA)
            extra = [q for q in more if all(np.linalg.norm(q - f) >= 0.3 for f in postures)]
            for start in range(0, len(candidates), BATCH) if extra else ():
                path = first_free(candidates[start : start + BATCH], extra)
                if path is not None:
                    break
        if path is not None:
            return self.finish(begin, path, tried, "whole")
        # Second pass, none is: the longest free start and end of each, joined if they
        # meet.
        for item, k in candidates:
            points, orients, _ = points_of(k)
            n = len(points)
            # IK and collisions along the path from home (the first point is the hand at
            # home, whose solution from home is home).
            fwd = self.validate(points, orients, self.home)
            joints = fwd.joints.copy()
            joints[0] = self.home
            kf = int(np.argmin(fwd.reachable)) if not fwd.reachable.all() else n
            if kf == n:
                path, covered = thinned(self.checker, joints)
                if covered == n:
                    tried.append(f"{item.id}: whole")
                    return self.finish(begin, path, tried, "whole")
                kf = covered
            # From the goal back, seeded with a free goal configuration.
            q_goal = self.free_goal(goal_p, goal_q, joints[-1] if fwd.reachable[-1] else None)
            back, kb = joints, n
            if q_goal is not None:
                bwd = self.validate(points[::-1], orients[::-1], q_goal)
                back = bwd.joints[::-1].copy()
                back[-1] = q_goal
                ok = bwd.reachable
                kb = n - (int(np.argmin(ok)) if not ok.all() else n)
                joins = ([0] if kb == 0 else []) + list(range(max(kb, 1), kf))
                for i in joins:
                    a = self.home if i == 0 else joints[i]
                    if not self.checker.motion_free(a, back[i], include_end=False):
                        continue
                    head, got = thinned(self.checker, joints[: i + 1]) if i else (a[None], 1)
                    tail, done = thinned(self.checker, back[i:])
                    if got == i + 1 and done == n - i:
                        tried.append(f"{item.id}: joined at {i}/{n}")
                        path = np.vstack([head, tail[int(i == 0) :]] if i else [a[None], tail])
                        return self.finish(begin, path, tried, "joined")
            tried.append(f"{item.id}: start {kf}/{n}, end {n - kb}/{n}")
            if kf > 0 and (best is None or kf + n - kb > len(best[1]) + len(best[2])):
                best = (kf, joints[:kf], back[kb:])
        # The rest by the planner: from the end of the longest free start to its free end.
        prefix = best[1] if best is not None else self.home[np.newaxis, :]
        suffix = best[2] if best is not None else np.zeros((0, 7))
        if len(suffix) == 0:
            q_end = self.free_goal(goal_p, goal_q, self.chain.solve(goal_p, goal_q, prefix[-1]))
            if q_end is None:
                q_end = goal_ik(self.world, problem, seed)
            if q_end is None:
                return Outcome(time.perf_counter() - begin, None, "no goal IK", fallback=True)
            suffix = q_end[np.newaxis, :]
        # Only the points were checked: keep the stretches whose motions are free too
        # (from home forward, from the goal backward).
        head, _ = thinned(self.checker, prefix)
        tail_back, _ = thinned(self.checker, suffix[::-1])
        tail = tail_back[::-1]
        rest = plan_rrt_connect(
            self.world, head[-1], tail[0], time_limit=TIME_LIMIT, seed=seed, checker=self.checker
        )
        if rest is None:
            return Outcome(
                time.perf_counter() - begin, None, "no plan within the time limit", fallback=True
            )
        path = np.vstack([head, rest.configurations[1:-1], tail])
        return self.finish(begin, path, tried, "planned")

    def finish(self, begin: float, path: np.ndarray, tried: list[str], how: str) -> Outcome:
        """Stop the clock; remember the path's goal configuration."""
        seconds = time.perf_counter() - begin
        if not any(np.linalg.norm(path[-1] - w) < 0.3 for w in self.worked):
            self.worked.insert(0, path[-1])
        return Outcome(
            seconds,
            path,
            fallback=how == "planned",
            extra={"how": how, "tried": tried},
        )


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


def summarize(r: SceneResult) -> dict[str, dict[str, float]]:
    out = {}
    for m in METHODS:
        secs = [o.seconds for o in r.outcomes[m]]
        ok = [
            v == "" and o.path is not None
            for o, v in zip(r.outcomes[m], r.verdicts[m], strict=True)
        ]
        figs = [f for f, good in zip(r.figures[m], ok, strict=True) if good]
        solved = [s for s, good in zip(secs, ok, strict=True) if good]

        def mean(key: str, figs: list[dict[str, float]] = figs) -> float:
            return float(np.mean([f[key] for f in figs])) if figs else math.nan

        out[m] = {
            "median": percentile(secs, ok, 50),
            "p95": percentile(secs, ok, 95),
            "success": float(np.mean(ok)),
            "solved_median": float(np.median(solved)) if solved else math.nan,
            "mean_time": float(np.mean(secs)),
            "joint_length": mean("joint_length"),
            "hand_length": mean("hand_length"),
            "duration": mean("duration"),
            "jerk": mean("jerk"),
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


def run_scene(kb: Any, s: int, kind: str, count: int, log: Callable[[str], None]) -> SceneResult:
    import pybullet_data

    from robomem.kinematics import SerialChain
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
    outcomes: dict[str, list[Outcome]] = {m: [] for m in METHODS}
    verdicts: dict[str, list[str]] = {m: [] for m in METHODS}
    figures: dict[str, list[dict[str, float]]] = {m: [] for m in METHODS}
    runs: dict[str, Callable[[Problem, int], Outcome]] = {
        "rrt": lambda p, seed: run_rrt(world, checker, p, seed),
        "prm": lambda p, seed: run_prm(world, prm, p, seed),
        "robomem": ours,
    }
    begin = time.perf_counter()
    for problem in problems:
        world.replace_objects(problem.objects)
        seed = int(np.random.default_rng(list(problem.seed)).integers(1, 2**31 - 1))
        for m in METHODS:
            checker.checks = 0
            outcome = runs[m](problem, seed)
            outcome.checks = checker.checks
            verdict = (
                referee(world, checker, problem, outcome.path)
                if outcome.path is not None
                else outcome.note
            )
            if problem.warmup:
                continue
            outcomes[m].append(outcome)
            verdicts[m].append(verdict)
            figures[m].append(path_figures(chain, outcome.path) if not verdict else {})
        if not problem.warmup and (problem.index + 1) % 20 == 0:
            log(
                f"  {kind}: {problem.index + 1}/{count} problems, "
                f"{time.perf_counter() - begin:.0f} s"
            )
    milestones = prm.milestones
    prm.close()
    world.close()
    return SceneResult(kind, outcomes, verdicts, figures, skipped, milestones, problems)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help=f"{QUICK_PROBLEMS} problems a scene, less training"
    )
    parser.add_argument("--problems", type=int, default=None, metavar="N", help="problems a scene")
    parser.add_argument("--scenes", nargs="+", choices=SCENES, default=list(SCENES))
    parser.add_argument("--json", type=Path, default=None, help="also write every figure here")
    parser.add_argument(
        "--training", type=Path, default=None, help="keep the training here (reused if there)"
    )
    args = parser.parse_args(argv)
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
        results.append(run_scene(kbs[kind], s, kind, count, log))

    failures: list[str] = []
    summaries = {r.scene: summarize(r) for r in results}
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

    print("\nTargets")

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
        args.json.write_text(
            json.dumps(
                {
                    r.scene: {
                        "summary": summaries[r.scene],
                        "runs": {
                            m: [
                                {
                                    "seconds": o.seconds,
                                    "verdict": v,
                                    "fallback": o.fallback,
                                    **o.extra,
                                }
                                for o, v in zip(r.outcomes[m], r.verdicts[m], strict=True)
                            ]
                            for m in METHODS
                        },
                    }
                    for r in results
                },
                default=str,
                indent=1,
            )
        )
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
