"""The episode simulator: a kinematic pybullet world of a Franka Panda at a table, OMPL
joint-space planners collision-checked in it, and households whose objects someone else
moves between episodes (optional extra: needs pybullet, ompl)."""

from robomem.sim.checker import WorldChecker
from robomem.sim.household import Area, Arrangement, Household, Timeline, make_timeline
from robomem.sim.planning import (
    JointPath,
    RoadmapPlanner,
    cartesian_path,
    plan_rrt_connect,
    rrt_connect,
    time_parameterize,
)
from robomem.sim.poses import Pose
from robomem.sim.scenes import (
    SCENE_KINDS,
    TABLE_TOP,
    Obstacle,
    Scene,
    SceneObject,
    make_scene,
    resample_objects,
)
from robomem.sim.world import HOME_CONFIGURATION, World

__all__ = [
    "HOME_CONFIGURATION",
    "SCENE_KINDS",
    "TABLE_TOP",
    "Area",
    "Arrangement",
    "Household",
    "JointPath",
    "Obstacle",
    "Pose",
    "RoadmapPlanner",
    "Scene",
    "SceneObject",
    "Timeline",
    "World",
    "WorldChecker",
    "cartesian_path",
    "make_scene",
    "make_timeline",
    "plan_rrt_connect",
    "resample_objects",
    "rrt_connect",
    "time_parameterize",
]
