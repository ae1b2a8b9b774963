"""Tests of the OMPL planners, the time parameterisation and Cartesian paths."""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

pytest.importorskip("pybullet")
pytest.importorskip("ompl")

from robomem.errors import UsageError
from robomem.sim import (
    HOME_CONFIGURATION,
    JointPath,
    Pose,
    RoadmapPlanner,
    World,
    WorldChecker,
    cartesian_path,
    make_scene,
    plan_rrt_connect,
    rrt_connect,
    time_parameterize,
)
from robomem.sim.planning import PANDA_MAX_VELOCITY

HOME = np.array(HOME_CONFIGURATION)


def _yaw(w: World) -> float:
    o = w.scene.base.orientation
    return 2 * math.atan2(o[2], o[3])


def _quat(yaw: float, pitch: float) -> tuple[float, float, float, float]:
    """Rotation yaw about z after pitch about y, as (x, y, z, w)."""
    cy, sy, cp, sp = math.cos(yaw / 2), math.sin(yaw / 2), math.cos(pitch / 2), math.sin(pitch / 2)
    return (-sy * sp, cy * sp, sy * cp, cy * cp)


@pytest.fixture(scope="module")
def shelf() -> Iterator[tuple[World, np.ndarray]]:
    """A shelf world and a collision-free pregrasp in front of one of its objects."""
    for s in range(20):
        w = World(make_scene("shelf", np.random.default_rng(s)))
        yaw = _yaw(w)
        fwd = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        for o in w.scene.objects:
            target = np.asarray(o.pose.position) - 0.1 * fwd + np.array([0, 0, 0.03])
            q = w.inverse_kinematics(target, _quat(yaw, math.pi / 2), HOME, check_collision=True)
            if q is not None:
                yield w, q
                w.close()
                return
        w.close()
    pytest.fail("no shelf scene with a reachable pregrasp")


def _dense_free(w: World, path: JointPath, step: float = 0.01) -> None:
    c = path.configurations
    for a, b in itertools.pairwise(c):
        n = max(2, math.ceil(np.max(np.abs(b - a)) / step) + 1)
        for u in np.linspace(0, 1, n):
            assert not w.in_collision(a + u * (b - a))


def test_rrt_connect_shelf_is_collision_free(shelf: tuple[World, np.ndarray]) -> None:
    w, goal = shelf
    path = plan_rrt_connect(w, HOME, goal, time_limit=5.0, seed=1)
    assert path is not None
    assert path.planner == "RRTConnect" and path.planning_time > 0
    np.testing.assert_array_equal(path.configurations[0], HOME)
    np.testing.assert_array_equal(path.configurations[-1], goal)
    _dense_free(w, path)


def test_rrt_connect_same_seed_same_path(shelf: tuple[World, np.ndarray]) -> None:
    w, goal = shelf
    a = plan_rrt_connect(w, HOME, goal, time_limit=5.0, seed=5)
    b = plan_rrt_connect(w, HOME, goal, time_limit=5.0, seed=5)
    assert a is not None and b is not None
    np.testing.assert_array_equal(a.configurations, b.configurations)


def test_rrt_connect_rejects_colliding_goal(shelf: tuple[World, np.ndarray]) -> None:
    w, _ = shelf
    assert plan_rrt_connect(w, HOME, np.array([0.0, 1.6, 0.0, -0.3, 0.0, 1.5, 0.8])) is None


def test_rrt_connect_for_any_checker_is_the_worlds_planner(
    shelf: tuple[World, np.ndarray],
) -> None:
    from robomem.sim import WorldChecker

    w, goal = shelf
    checker = WorldChecker(w)
    limits = np.asarray(w.joint_limits)
    ours = rrt_connect(limits[:, 0], limits[:, 1], checker, HOME, goal, time_limit=5.0, seed=5)
    theirs = plan_rrt_connect(w, HOME, goal, time_limit=5.0, seed=5, checker=checker)
    assert ours is not None and theirs is not None
    np.testing.assert_array_equal(ours, theirs.configurations)
    assert checker.path_free(ours)
    # Ends in collision: no path; limits and widths that do not fit: an error.
    down = np.array([0.0, 1.6, 0.0, -0.3, 0.0, 1.5, 0.8])
    assert rrt_connect(limits[:, 0], limits[:, 1], checker, HOME, down) is None
    with pytest.raises(UsageError, match="one value a joint"):
        rrt_connect(limits[:, 0], limits[:, 1], checker, HOME[:6], goal)
    with pytest.raises(UsageError, match="lower < upper"):
        rrt_connect(limits[:, 1], limits[:, 0], checker, HOME, goal)


class _Stalling:
    """``checker``'s answers, with one pause of ``seconds`` before its ``at``-th check: a
    machine that another process holds up for a moment while the search runs."""

    def __init__(self, checker: Any, seconds: float, at: int = 10) -> None:
        self.checker, self.seconds, self.at = checker, seconds, at
        self.checks = 0

    def in_collision(self, q: Any) -> bool:
        self.checks += 1
        if self.checks == self.at:
            time.sleep(self.seconds)
        return bool(self.checker.in_collision(q))


def test_rrt_connect_with_a_budget_of_checks_does_not_depend_on_the_machines_speed(
    shelf: tuple[World, np.ndarray],
) -> None:
    w, goal = shelf
    lo, hi = w.joint_limits[:, 0], w.joint_limits[:, 1]
    # The same seeded search, given all the time it needs: the path to expect.
    plenty = rrt_connect(lo, hi, WorldChecker(w), HOME, goal, time_limit=60.0, seed=5)
    assert plenty is not None
    fast = WorldChecker(w)
    found = rrt_connect(lo, hi, fast, HOME, goal, seed=5, max_checks=5000)
    # Held up for longer than the default time limit (2 s): a budget of checks has no
    # clock to run out.
    slow = _Stalling(WorldChecker(w), seconds=2.5)
    held_up = rrt_connect(lo, hi, slow, HOME, goal, seed=5, max_checks=5000)
    assert found is not None and held_up is not None
    np.testing.assert_array_equal(found, plenty)
    np.testing.assert_array_equal(held_up, plenty)
    assert slow.checks == fast.checks
    # A budget too small for this search: no path, after the budget was spent.
    small = WorldChecker(w)
    assert rrt_connect(lo, hi, small, HOME, goal, seed=5, max_checks=100) is None
    assert small.checks >= 100
    small.checks = 0
    assert plan_rrt_connect(w, HOME, goal, seed=5, max_checks=100, checker=small) is None
    assert small.checks >= 100
    for bad in (0, -3, 2.5, True):
        with pytest.raises(UsageError, match="max_checks must be a positive integer"):
            plan_rrt_connect(w, HOME, goal, max_checks=bad)


def test_roadmap_planner_reuses_roadmap(shelf: tuple[World, np.ndarray]) -> None:
    w, goal = shelf
    with RoadmapPlanner(w, seed=0) as rp:
        p1 = rp.plan(HOME, goal, time_limit=5.0)
        assert p1 is not None and p1.planner == "PRM"
        n = rp.milestones
        p2 = rp.plan(goal, HOME, time_limit=5.0)
        assert p2 is not None
        assert rp.milestones >= n
        np.testing.assert_array_equal(p2.configurations[0], goal)
        _dense_free(w, p2, step=0.02)


def test_time_parameterize() -> None:
    path = np.array(
        [HOME, HOME + 0.4, HOME + np.array([0.5, -0.2, 0, 0, 0, 0, 1.0]), HOME + 0.4 + 1e-3]
    )
    t, q = time_parameterize(path, dt=0.02)
    assert t[0] == 0.0
    np.testing.assert_allclose(np.diff(t)[:-1], 0.02, atol=1e-12)
    assert 0 < t[-1] - t[-2] <= 0.02 + 1e-12
    np.testing.assert_array_equal(q[0], path[0])
    np.testing.assert_array_equal(q[-1], path[-1])
    vel = np.abs(np.diff(q, axis=0)) / np.diff(t)[:, None]
    assert np.all(vel <= 0.5 * np.array(PANDA_MAX_VELOCITY) + 1e-9)
    # every waypoint is reached (at rest, so a sample lies within a tiny distance of it)
    for wp in path:
        assert np.min(np.max(np.abs(q - wp), axis=1)) < 0.02 * 3.0 * 0.02
    # a single-waypoint path is a single sample
    t1, q1 = time_parameterize(path[:1])
    assert t1.tolist() == [0.0] and q1.shape == (1, 7)


def test_cartesian_path_straight_descent() -> None:
    with World(make_scene("open", np.random.default_rng(11))) as w:
        obj = w.scene.objects[0]
        yaw = _yaw(w)
        down = _quat(yaw, math.pi)
        above = np.asarray(obj.pose.position) + np.array([0, 0, 0.15])
        q0 = w.inverse_kinematics(above, down, HOME)
        assert q0 is not None
        target = Pose.of(np.asarray(obj.pose.position) + np.array([0, 0, 0.01]), down)
        qs = cartesian_path(w, q0, target, steps=10, ignore=(obj.name,))
        assert qs is not None and qs.shape == (11, 7)
        pts = np.array([w.forward_kinematics(q).position for q in qs])
        line = np.linspace(pts[0], np.asarray(target.position), 11)
        np.testing.assert_allclose(pts, line, atol=2e-3)
        # without ignoring the object the fingers collide with it at the bottom
        assert cartesian_path(w, q0, target, steps=10) is None
