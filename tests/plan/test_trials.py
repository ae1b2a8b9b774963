"""robomem.plan.trials: the figures by hand, and problems and the referee in the simulator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robomem.plan.trials import Outcome, Problem, SceneResult, percentile, summarize


def test_percentile_is_nearest_rank_with_failures_as_never() -> None:
    # sorted: 1, 2, 4, ∞ (the failure); ranks ceil(p / 100 · 4)
    seconds, ok = [4.0, 1.0, 3.0, 2.0], [True, True, False, True]
    assert percentile(seconds, ok, 50) == 2.0
    assert percentile(seconds, ok, 75) == 4.0
    assert math.isinf(percentile(seconds, ok, 95))
    assert percentile(seconds, ok, 1) == 1.0


def _problem(index: int) -> Problem:
    return Problem(
        "open", index, (0, 0, index), (), "cup", "front", 0, None, np.zeros(3), np.zeros(4)
    )


def test_summarize_by_hand() -> None:
    # three problems: solved (1 s to plan, 0.5 s post-processing, 2 s execution), rejected by
    # the referee, solved (3 s, 0.5 s, 4 s)
    outcomes = [
        Outcome(1.0, np.zeros((2, 7)), post_seconds=0.5, fallback=True, checks=10),
        Outcome(2.0, np.zeros((2, 7)), checks=20),
        Outcome(3.0, np.zeros((2, 7)), post_seconds=0.5, checks=30),
    ]
    figures = [
        {"duration": 2.0, "jerk": 1.0, "joint_length": 1.0, "hand_length": 0.1, "waypoints": 5},
        {},
        {"duration": 4.0, "jerk": 3.0, "joint_length": 2.0, "hand_length": 0.3, "waypoints": 7},
    ]
    result = SceneResult(
        "open",
        {"m": outcomes},
        {"m": ["", "collides (dense check)", ""]},
        {"m": figures},
        skipped=0,
        milestones=0,
        problems=[_problem(i) for i in range(3)],
    )
    f = summarize(result)["m"]
    assert f["success"] == pytest.approx(2 / 3)
    # times to a path: 1, ∞, 3 → median (rank 2) 3; p95 (rank 3) ∞
    assert f["median"] == 3.0 and math.isinf(f["p95"])
    # done: 1 + 0.5 + 2 = 3.5, ∞, 3 + 0.5 + 4 = 7.5 → rank 2: 7.5
    assert f["done_median"] == 7.5
    assert f["ready_median"] == 3.5
    assert f["post_median"] == 0.5
    assert f["solved_median"] == 2.0
    assert f["mean_time"] == 2.0
    assert f["duration"] == 3.0 and f["duration_median"] == 3.0
    assert f["jerk"] == 2.0 and f["joint_length"] == 1.5 and f["hand_length"] == pytest.approx(0.2)
    assert f["waypoints"] == 6.0 and f["checks"] == 20.0
    assert f["fallback"] == pytest.approx(1 / 3)
    assert f["rejected"] == 1.0
    assert math.isnan(summarize(result, post_process=False)["m"]["jerk_median"])


def test_problems_and_the_referee_in_the_simulator() -> None:
    pytest.importorskip("pybullet")
    pytest.importorskip("ompl")
    from scipy.spatial.transform import Rotation

    from robomem.plan.trials import TrialSettings, make_problems, referee
    from robomem.sim import World, WorldChecker, make_scene
    from robomem.sim.episode import HOME

    world = World(make_scene("open", np.random.default_rng([2026, 0])))
    try:
        checker = WorldChecker(world)
        problems, skipped = make_problems(world, 0, 2, 2026, warmups=1)
        again, skipped_again = make_problems(world, 0, 2, 2026, warmups=1)
        assert [p.warmup for p in problems] == [True, False, False]
        assert [p.index for p in problems] == [-1, 0, 1]
        assert skipped == skipped_again and [p.seed for p in problems] == [p.seed for p in again]
        base = world.scene.base
        for p in problems:
            # the goal in the base frame, by matrices
            to_base = np.eye(4)
            to_base[:3, :3] = Rotation.from_quat(base.orientation).as_matrix()
            to_base[:3, 3] = base.position
            goal = np.eye(4)
            goal[:3, :3] = Rotation.from_quat(p.goal_map.orientation).as_matrix()
            goal[:3, 3] = p.goal_map.position
            rel = np.linalg.inv(to_base) @ goal
            np.testing.assert_allclose(p.goal_position, rel[:3, 3], atol=1e-9)
            got = Rotation.from_quat(p.goal_orientation).as_matrix()
            np.testing.assert_allclose(got, rel[:3, :3], atol=1e-9)
            assert p.goal_orientation[3] >= 0
        problem = problems[1]
        world.replace_objects(problem.objects)
        settings = TrialSettings()
        home = np.asarray(HOME, dtype=np.float64)
        away = home + 0.3
        assert referee(world, checker, problem, np.array([away, home]), settings) == (
            "does not start at home"
        )
        verdict = referee(world, checker, problem, np.array([home, home]), settings)
        assert verdict.startswith("ends ") and verdict.endswith(" rad off the goal")
    finally:
        world.close()
