"""Does it pay? Time to a collision-free grasp approach: robomem's recall against OMPL.

The trial itself (training, problems, methods, referee, figures) is library code,
``robomem.plan.trials``; this bench sets it up as below, runs it and prints the tables.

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
from pathlib import Path
from typing import Any

import numpy as np

from _common import machine, pin_to_one_core
from robomem.plan.memory import PlannerSettings
from robomem.plan.trials import (
    METHODS,
    SceneResult,
    TrialSettings,
    percentile,
    run_scene,
    runs_json,
    summarize,
    train,
)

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

NAMES = {
    "rrt": "(a) RRTConnect from scratch",
    "prm": "(b) PRM, roadmap kept",
    "robomem": "(c) robomem recall (+ RRTConnect)",
}


def trial_settings() -> TrialSettings:
    """The settings above, as the library's trials take them."""
    return TrialSettings(
        time_limit=TIME_LIMIT,
        ik_restarts=IK_RESTARTS,
        position_tolerance=POSITION_TOLERANCE,
        angle_tolerance=ANGLE_TOLERANCE,
        warmups=WARMUPS,
        post_process=POST_PROCESS,
        post_attempts=POST_ATTEMPTS,
        post_max_empty=POST_MAX_EMPTY,
        half_speed=HALF_SPEED,
    )


def planner_settings() -> PlannerSettings:
    """The memory planner's settings above."""
    return PlannerSettings(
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


def ms(value: float) -> str:
    return f"> {1e3 * TIME_LIMIT:,.0f} (∞)" if math.isinf(value) else f"{1e3 * value:,.1f}"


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
            two = summarize(r.second, POST_PROCESS)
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
    kbs, trained = train(
        folder,
        episodes,
        SCENES,
        seed=TRAIN_SEED,
        p_drop=TRAIN_P_DROP,
        min_cluster_size=MIN_CLUSTER_SIZE,
    )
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
        result = run_scene(
            kbs[kind],
            s,
            kind,
            count,
            log,
            problem_seed=PROBLEM_SEED,
            planner_settings=planner_settings(),
            settings=trial_settings(),
            experience_seed=EXPERIENCE_SEED if kind in args.experience else None,
        )
        results.append(result)

    failures: list[str] = []
    summaries = {r.scene: summarize(r, POST_PROCESS) for r in results}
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
                    "summary": summarize(r.second, POST_PROCESS),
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
