"""The referee of a trial's paths and the figures of its results.

The referee checks every method's path the same way after the clock stops; the figures
are the medians and percentiles of the times (a failure counted as never) and the means
and medians of the trajectories over the successes.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from robomem.plan.trials.methods import Outcome
from robomem.plan.trials.problems import Problem
from robomem.plan.trials.settings import TrialSettings


def referee(
    world: Any, checker: Any, problem: Problem, path: np.ndarray, settings: TrialSettings
) -> str:
    """Empty when the path is executable and collision-free, else why not: it starts at
    home, ends within the settings' tolerances of the goal pose (pybullet's forward
    kinematics), and ``checker.path_free`` holds."""
    from robomem.sim.episode import HOME

    if not np.allclose(path[0], HOME, atol=1e-9):
        return "does not start at home"
    end = world.forward_kinematics(path[-1], "panda_hand")
    err = float(np.linalg.norm(np.subtract(end.position, problem.goal_map.position)))
    dot = abs(float(np.dot(end.orientation, problem.goal_map.orientation)))
    angle = 2.0 * math.acos(min(1.0, dot))
    if err > settings.position_tolerance or angle > settings.angle_tolerance:
        return f"ends {1e3 * err:.2f} mm, {angle:.4f} rad off the goal"
    if not checker.path_free(path):
        return "collides (dense check)"
    return ""


def post_processed(
    chain: Any, checker: Any, limits: Any, path: np.ndarray, seed: int, settings: TrialSettings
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
        attempts=settings.post_attempts,
        resolution=checker.step,
        max_empty=settings.post_max_empty,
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
    """The figures of ``path`` timed by the simulator's trapezoidal profile (at rest at
    every waypoint), differenced at 50 Hz: joint and hand length, duration, summed
    squared jerk, waypoints."""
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


@dataclass
class SceneResult:
    """Every method's outcomes, verdicts and figures on one scene's problems."""

    scene: str
    outcomes: dict[str, list[Outcome]]
    verdicts: dict[str, list[str]]
    figures: dict[str, list[dict[str, float]]]
    skipped: int
    milestones: int
    problems: list[Problem]
    #: the experience batch, and what was remembered before it
    second: SceneResult | None = None
    remembered: int = 0
    remember_seconds: float = 0.0


def summarize(r: SceneResult, post_process: bool = True) -> dict[str, dict[str, float]]:
    """Per method: the medians and percentiles of the times (failures as never), the
    success rate, the means over the successes, and (``post_process``) the medians of
    the post-processed trajectories."""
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
            "duration_median": median("duration") if post_process else math.nan,
            "jerk_median": median("jerk") if post_process else math.nan,
            "joint_length_median": median("joint_length") if post_process else math.nan,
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


def runs_json(r: SceneResult) -> dict[str, list[dict[str, Any]]]:
    """Every run of every method of ``r``, for ``json.dumps(…, default=str)``."""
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
