"""Tests of robomem.sim.checker: the world's collision query as a CollisionChecker."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

pytest.importorskip("pybullet")
pytest.importorskip("ompl")

from robomem.errors import UsageError
from robomem.kinematics import CollisionChecker
from robomem.sim import (
    HOME_CONFIGURATION,
    RoadmapPlanner,
    World,
    WorldChecker,
    make_scene,
    plan_rrt_connect,
    resample_objects,
)
from robomem.sim.checker import VALIDITY_RESOLUTION

HOME = np.array(HOME_CONFIGURATION)
#: The arm stretched down through the table in front of the robot.
INTO_TABLE = np.array([0.0, 1.6, 0.0, -0.3, 0.0, 1.5, 0.8])


@pytest.fixture(scope="module")
def world() -> Iterator[World]:
    with World(make_scene("shelf", np.random.default_rng(3))) as w:
        yield w


def test_is_a_collision_checker(world: World) -> None:
    checker = WorldChecker(world)
    assert isinstance(checker, CollisionChecker)
    limits = world.joint_limits
    expected = VALIDITY_RESOLUTION * np.linalg.norm(limits[:, 1] - limits[:, 0])
    assert checker.step == pytest.approx(expected)
    assert 0.06 < checker.step < 0.07
    with pytest.raises(UsageError, match="resolution"):
        WorldChecker(world, resolution=0.0)


def test_agrees_with_the_world(world: World) -> None:
    checker = WorldChecker(world)
    assert not checker.in_collision(HOME)
    assert checker.in_collision(INTO_TABLE)
    assert world.in_collision(INTO_TABLE)
    over = HOME.copy()
    over[0] = world.joint_limits[0, 1] + 0.1  # out of the limits counts as a collision
    assert checker.in_collision(over)
    rng = np.random.default_rng(0)
    qs = rng.uniform(world.joint_limits[:, 0], world.joint_limits[:, 1], (200, 7))
    ours = [checker.in_collision(q) for q in qs]
    theirs = [world.in_collision(q) for q in qs]
    assert ours == theirs
    assert 0 < sum(ours) < len(ours)  # both kinds were seen
    assert checker.checks == 3 + len(qs)


def test_fingers_and_ignore_are_passed_on(world: World) -> None:
    obj = world.scene.objects[0]
    # the hand in the object: a collision that ignoring every body takes away
    q = world.inverse_kinematics(obj.pose.position, None, HOME, link="panda_hand", max_restarts=50)
    assert q is not None
    everything = ["table", *(o.name for o in world.scene.obstacles), *world.object_names]
    assert WorldChecker(world).in_collision(q) and world.in_collision(q)
    assert not WorldChecker(world, ignore=everything).in_collision(q)
    assert not world.in_collision(q, ignore=everything)
    for ignore in ([obj.name], everything[:1], everything[1:]):
        for fingers in (0.0, 0.04):
            checker = WorldChecker(world, fingers=fingers, ignore=ignore)
            assert checker.in_collision(q) == world.in_collision(q, fingers, ignore=ignore)


def test_motions_and_paths(world: World) -> None:
    checker = WorldChecker(world)
    assert checker.motion_free(HOME, HOME + 0.1)
    assert not checker.motion_free(HOME, INTO_TABLE)
    # both ends free, the middle not: the motion collides, and free_prefix stops before b
    rng = np.random.default_rng(1)
    lo, hi = world.joint_limits[:, 0], world.joint_limits[:, 1]
    for _ in range(1000):
        a, b = rng.uniform(lo, hi), rng.uniform(lo, hi)
        ends_free = not (checker.in_collision(a) or checker.in_collision(b))
        if ends_free and checker.in_collision((a + b) / 2):
            break
    else:
        pytest.fail("no motion with free ends through an obstacle found")
    assert not checker.motion_free(a, b)
    assert checker.free_prefix(np.array([a, b])) == 1
    # a long free motion is checked every step at most
    checker.checks = 0
    far = HOME + np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5])
    assert checker.motion_free(HOME, far)
    n = int(np.ceil(np.linalg.norm(far - HOME) / checker.step))
    assert checker.checks == n
    checker.checks = 0
    assert checker.motion_free(HOME, far, include_end=False)
    assert checker.checks == n - 1
    path = np.array([HOME, HOME + 0.05, INTO_TABLE, HOME])
    assert checker.free_prefix(path) == 2
    assert not checker.path_free(path)
    assert checker.free_prefix(np.array([INTO_TABLE, HOME])) == 0
    assert checker.path_free(path[:2]) and checker.free_prefix(path[:2]) == 2
    with pytest.raises(UsageError, match="path"):
        checker.free_prefix(np.zeros((0, 7)))


def test_planners_check_through_it(world: World) -> None:
    checker = WorldChecker(world)
    goal = HOME + np.array([0.6, 0.2, 0.0, 0.3, 0.0, -0.2, 0.0])
    assert not checker.in_collision(goal)
    path = plan_rrt_connect(world, HOME, goal, time_limit=2.0, seed=1, checker=checker)
    assert path is not None and checker.checks > 2
    assert checker.path_free(path.configurations)
    other = World(make_scene("open", np.random.default_rng(0)))
    try:
        with pytest.raises(UsageError, match="another world"):
            plan_rrt_connect(world, HOME, goal, checker=WorldChecker(other))
    finally:
        other.close()
    with RoadmapPlanner(world, seed=0, checker=checker) as prm:
        assert prm.checker is checker
        found = prm.plan(HOME, goal, time_limit=2.0)
        assert found is not None and checker.path_free(found.configurations)


def test_new_objects_keep_the_workcell() -> None:
    scene = make_scene("cluttered", np.random.default_rng(4))
    again = resample_objects(scene, np.random.default_rng(5))
    assert again.base == scene.base and again.obstacles == scene.obstacles
    assert again.objects != scene.objects and len(again.objects) == 3
    shelf = make_scene("shelf", np.random.default_rng(4))
    inside = resample_objects(shelf, np.random.default_rng(5))
    roof = next(o for o in shelf.obstacles if o.name == "shelf_roof")
    for o in inside.objects:  # inside the shelf: within its half width of the roof's centre
        d = np.subtract(o.pose.position[:2], roof.pose.position[:2])
        assert np.linalg.norm(d) < 0.3
    with World(scene) as w:
        checker = WorldChecker(w)
        before = {o.name for o in scene.objects}
        w.replace_objects(again.objects)
        assert w.scene.objects == again.objects
        assert set(w.object_names) == {o.name for o in again.objects}
        for o in again.objects:
            assert w.object_pose(o.name) == o.pose
        for name in before - set(w.object_names):
            with pytest.raises(KeyError):
                w.object_pose(name)
        assert not checker.in_collision(HOME)
        with pytest.raises(UsageError, match="unique"):
            w.replace_objects([again.objects[0], again.objects[0]])
