"""Collision checks of any URDF robot among obstacles of a scene file.

The package, bottom to top:

``poses``
    positions and unit quaternions: rotate, compose, invert.
``obstacle``
    :class:`Obstacle` (a box, sphere, cylinder or mesh with its pose), ``SHAPES``.
``reader``
    the strict JSON and YAML scene-file reader (keys given twice, lines for messages,
    each obstacle checked from plain data).
``model``
    :class:`Scene` (the obstacles in the base frame; from a file, from plain data, from
    the simulator, to JSON) and the scene file's description.
``urdf``
    a URDF prepared for pybullet (collision meshes found, visuals dropped) and its tree.
``checker``
    :class:`SceneChecker` (pybullet: the robot among the obstacles, self-collision).
"""

from __future__ import annotations

from robomem.plan.scene.checker import VALIDITY_RESOLUTION as VALIDITY_RESOLUTION
from robomem.plan.scene.checker import SceneChecker
from robomem.plan.scene.model import Scene
from robomem.plan.scene.obstacle import SHAPES, Obstacle
from robomem.plan.scene.obstacle import Shape as Shape

__all__ = ["SHAPES", "Obstacle", "Scene", "SceneChecker"]
