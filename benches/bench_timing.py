"""Post-processing of RRTConnect paths: robomem.plan.timing against the trapezoidal profile.

**Problems**: in each of the simulator's scenes (``open``, ``cluttered``, ``shelf``, one
workcell each from the seed 2026), goals are random arm configurations, uniform in the
joint-limit box and collision free (``WorldChecker``, fingers 0.04 m), drawn from the seed,
that the straight joint motion from the home configuration (the start) does not reach: it
collides, so the planner has to go around. ``plan_rrt_connect`` (OMPL RRTConnect with its own
simplification, 5 s, seeded) plans each; a problem it does not solve is replaced by the
next draw. Default 7 problems a scene (21 in all).

**Methods**, on the same planned path:

baseline  ``robomem.sim.planning.time_parameterize`` (what ``bench_planning.py`` times
          every method with today): a synchronised trapezoid per segment, at rest at every
          waypoint, half the URDF's velocity limits, 3 rad/s², 50 Hz.
timing    ``robomem.plan.timing.post_process``: ``shortcut`` (50 attempts, seeded,
          checked at half the checker's step, 0.033 rad), ``time_parameterize``
          (corners rounded with blend 0.15 rad and checked free at that resolution,
          TOPP-RA, 50 Hz), the whole checked at the checker's step (else the planned
          path timed at rest at its waypoints), under two sets
          of limits: ``same`` (the baseline's: half the URDF velocity, 3 rad/s²) so that
          the gain of the shortcuts and rounded corners shows alone, and ``full`` (the
          URDF velocity, Franka's datasheet accelerations).

**Figures** per scene and overall, as medians over the problems: execution time (s),
summed squared jerk ``Σ |Δ³q/Δt³|² Δt`` at 50 Hz (rad²/s⁵, as ``bench_planning.py``
measures it), joint path length (rad), the post-processing time (ms, wall clock,
shortcut + timing, one core) and its collision checks, and the ratio baseline / timing
of each median. The referee: ``WorldChecker.path_free`` of the 50 Hz samples (motions
between them checked at the checker's step) must pass for every trajectory of timing; the
exit status is 1 when one fails. The baseline's samples are refereed alike, for
comparison. (A discrete check at one resolution can pass a motion that grazes an
obstacle between its samples; checked again at other points it may not:
hence the finer resolution of the post-processing's own checks.)
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from _common import machine, pin_to_one_core

SCENES = ("open", "cluttered", "shelf")
SEED = 2026
PROBLEMS = 7
TIME_LIMIT = 5.0
DT = 0.02
ATTEMPTS = 50


def jerk_squared_sum(times: np.ndarray, q: np.ndarray, dt: float = DT) -> float:
    """``Σ |Δ³q/Δt³|² Δt`` of samples ``dt`` apart (a shorter last step left out)."""
    if len(times) > 1 and times[-1] - times[-2] < dt - 1e-9:
        q = q[:-1]
    if len(q) < 4:
        return 0.0
    jerk = np.diff(q, n=3, axis=0) / dt**3
    return float(np.sum(jerk**2) * dt)


def length(q: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(q, axis=0), axis=1)))


def goals(world: Any, checker: Any, home: np.ndarray, rng: np.random.Generator) -> Any:
    """Free configurations the straight motion from ``home`` does not reach (it collides)."""
    limits = world.joint_limits
    while True:
        q = rng.uniform(limits[:, 0], limits[:, 1])
        if not checker.in_collision(q) and not checker.motion_free(home, q):
            yield q


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problems", type=int, default=PROBLEMS, help="problems a scene")
    args = parser.parse_args(argv)
    pinned = pin_to_one_core()

    import pybullet_data

    from robomem.plan.timing import JointLimits, is_free_from, post_process, time_parameterize
    from robomem.sim import HOME_CONFIGURATION, World, WorldChecker, make_scene
    from robomem.sim.planning import plan_rrt_connect
    from robomem.sim.planning import time_parameterize as trapezoid

    urdf = Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"
    full = JointLimits.from_urdf(urdf, "panda_link0", "panda_hand")
    same = JointLimits(full.lower, full.upper, full.velocity * 0.5, 3.0, names=full.names)
    print(f"# bench_timing: {args.problems} problems a scene; {pinned}")
    print(f"# {machine()}")
    home = np.asarray(HOME_CONFIGURATION)
    rows: dict[str, list[dict[str, float]]] = {}
    failures = 0
    baseline_failures = 0
    time_parameterize([home, home + 0.1], full)  # toppra's import, not timed
    for s, kind in enumerate(SCENES):
        world = World(make_scene(kind, np.random.default_rng([SEED, s])))
        checker = WorldChecker(world)
        is_free = is_free_from(checker)
        draws = goals(world, checker, home, np.random.default_rng([SEED, s, 1]))
        rows[kind] = []
        k = 0
        while len(rows[kind]) < args.problems:
            k += 1
            path = plan_rrt_connect(world, home, next(draws), time_limit=TIME_LIMIT, seed=k)
            if path is None:
                continue
            qs = path.configurations
            times, q = trapezoid(qs, dt=DT)
            if not checker.path_free(q):
                baseline_failures += 1
            row = {
                "baseline_duration": float(times[-1]),
                "baseline_jerk": jerk_squared_sum(times, q),
                "baseline_length": length(qs),
                "waypoints": float(len(qs)),
            }
            for name, limits in (("same", same), ("full", full)):
                checker.checks = 0
                begin = time.perf_counter()
                trajectory = post_process(
                    qs, limits, is_free, seed=k, attempts=ATTEMPTS, resolution=checker.step, dt=DT
                )
                seconds = time.perf_counter() - begin
                checks = checker.checks
                if not checker.path_free(trajectory.positions):
                    failures += 1
                    print(f"  {kind} problem {k} ({name}): the trajectory collides")
                row |= {
                    f"{name}_duration": trajectory.duration,
                    f"{name}_jerk": trajectory.jerk_squared_sum(),
                    f"{name}_length": trajectory.path_length(),
                    f"{name}_ms": 1e3 * seconds,
                    f"{name}_checks": float(checks),
                    f"{name}_spline": float(trajectory.interpolation == "spline"),
                }
            rows[kind].append(row)
        world.close()

    def median(items: list[dict[str, float]], key: str) -> float:
        return float(np.median([r[key] for r in items]))

    print()
    print(
        "| scene | limits | execution s, baseline / timing (×) | jerk, baseline / timing (×) "
        "| joint path rad, baseline / timing | post-processing ms | checks | rounded | "
        "waypoints |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    everything = [r for items in rows.values() for r in items]
    for kind, items in [*rows.items(), ("all", everything)]:
        for name in ("same", "full"):
            bd, td = median(items, "baseline_duration"), median(items, f"{name}_duration")
            bj, tj = median(items, "baseline_jerk"), median(items, f"{name}_jerk")
            print(
                f"| {kind} | {name} | {bd:.2f} / {td:.2f} ({bd / td:.1f}×) | "
                f"{bj:,.0f} / {tj:,.0f} ({bj / tj:.1f}×) | "
                f"{median(items, 'baseline_length'):.2f} / {median(items, f'{name}_length'):.2f} | "
                f"{median(items, f'{name}_ms'):.0f} | {median(items, f'{name}_checks'):.0f} | "
                f"{np.mean([r[f'{name}_spline'] for r in items]):.0%} | "
                f"{median(items, 'waypoints'):.0f} |"
            )
    print(
        f"\ncolliding trajectories (referee on the 50 Hz samples): timing {failures} of "
        f"{2 * len(everything)}, baseline {baseline_failures} of {len(everything)}"
    )
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
