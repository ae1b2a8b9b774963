"""The scene model and scene making: the table, the robot's base pose in front of it, the
objects on it and (per kind) obstacles, as plain data (no pybullet).

Scene layout
------------
The table is fixed in ``map``: its top is at :data:`TABLE_TOP` m, its near edge at
``x = 0.5``. The robot base stops in front of it at a sampled ``(x, y, yaw)``, on a mobile
platform that puts ``panda_link0`` at table-top height. Objects are sampled 0.35--0.75 m
(horizontal distance) in front of the base, on the table top. ``"cluttered"`` adds posts and
an overhead bar (a gate across the table), ``"shelf"`` a box-shaped shelf (roof, two side
boards, a back board) open towards the robot, with the objects inside it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Literal

import numpy as np

from robomem.errors import UsageError
from robomem.sim.poses import Pose, _pose, _quat_from_yaw

__all__ = [
    "OBJECT_SIZES",
    "OBJECT_TYPES",
    "SCENE_KINDS",
    "TABLE_TOP",
    "Obstacle",
    "Scene",
    "SceneObject",
    "make_scene",
    "make_table",
    "resample_objects",
]

SceneKind = Literal["open", "cluttered", "shelf"]
SCENE_KINDS: tuple[SceneKind, ...] = ("open", "cluttered", "shelf")

#: Height of the table top in ``map`` (m); ``panda_link0`` is mounted at this height.
TABLE_TOP = 0.75

_TABLE_CENTER_XY = (0.9, 0.0)
_TABLE_HALF = (0.4, 0.7, TABLE_TOP / 2.0)
_OBJECT_SIZES: dict[str, tuple[float, float, float]] = {
    # full extents (m); for the cup (a cylinder) x = y = diameter, z = height
    "cube": (0.05, 0.05, 0.05),
    "cup": (0.06, 0.06, 0.09),
    "box": (0.05, 0.07, 0.12),
}
#: Full extents (m) of each object kind along its x, y, z (the cup: diameter, diameter,
#: height).
OBJECT_SIZES: Mapping[str, tuple[float, float, float]] = MappingProxyType(_OBJECT_SIZES)
#: The KnowRob class of each object kind, as the task logs type perceived objects.
OBJECT_TYPES: Mapping[str, str] = MappingProxyType({"cube": "Cube", "cup": "Cup", "box": "Box"})


# --------------------------------------------------------------------------- values


@dataclass(frozen=True)
class SceneObject:
    """A graspable object: ``kind`` is ``"cube"``, ``"cup"`` (a cylinder) or ``"box"``.

    ``size`` holds the full extents (m) along the object's x, y, z; for the cup x = y is
    the diameter. ``pose`` is the pose of the object's centre.
    """

    name: str
    kind: str
    pose: Pose
    size: tuple[float, float, float]

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-friendly dict."""
        return {
            "name": self.name,
            "kind": self.kind,
            "pose": self.pose.to_dict(),
            "size": list(self.size),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SceneObject:
        """Inverse of :meth:`to_dict`."""
        s = [float(v) for v in d["size"]]
        return cls(str(d["name"]), str(d["kind"]), Pose.from_dict(d["pose"]), (s[0], s[1], s[2]))


@dataclass(frozen=True)
class Obstacle:
    """A static box: ``half_extents`` (m) along its own axes, centred at ``pose``."""

    name: str
    half_extents: tuple[float, float, float]
    pose: Pose

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-friendly dict."""
        return {
            "name": self.name,
            "half_extents": list(self.half_extents),
            "pose": self.pose.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Obstacle:
        """Inverse of :meth:`to_dict`."""
        h = [float(v) for v in d["half_extents"]]
        return cls(str(d["name"]), (h[0], h[1], h[2]), Pose.from_dict(d["pose"]))


@dataclass(frozen=True)
class Scene:
    """Everything needed to rebuild a world: robot base pose, table, objects, obstacles."""

    kind: str
    base: Pose
    table: Obstacle
    objects: tuple[SceneObject, ...]
    obstacles: tuple[Obstacle, ...]

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-friendly dict."""
        return {
            "kind": self.kind,
            "base": self.base.to_dict(),
            "table": self.table.to_dict(),
            "objects": [o.to_dict() for o in self.objects],
            "obstacles": [o.to_dict() for o in self.obstacles],
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Scene:
        """Inverse of :meth:`to_dict`."""
        return cls(
            kind=str(d["kind"]),
            base=Pose.from_dict(d["base"]),
            table=Obstacle.from_dict(d["table"]),
            objects=tuple(SceneObject.from_dict(o) for o in d["objects"]),
            obstacles=tuple(Obstacle.from_dict(o) for o in d["obstacles"]),
        )

    def to_json(self) -> str:
        """Serialise to a JSON string (floats round-trip exactly)."""
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> Scene:
        """Inverse of :meth:`to_json`."""
        return cls.from_dict(json.loads(text))

    def object(self, name: str) -> SceneObject:
        """Return the object called ``name``; raise KeyError if there is none."""
        for o in self.objects:
            if o.name == name:
                return o
        raise KeyError(f"scene has no object {name!r}; objects: {[o.name for o in self.objects]}")


# --------------------------------------------------------------------------- scenes


def _box(name: str, half: Sequence[float], xyz: Sequence[float], yaw: float = 0.0) -> Obstacle:
    return Obstacle(name, (half[0], half[1], half[2]), _pose(xyz, _quat_from_yaw(yaw)))


def _in_base(
    base_xy: tuple[float, float], yaw: float, fwd: float, left: float
) -> tuple[float, float]:
    c, s = math.cos(yaw), math.sin(yaw)
    return (base_xy[0] + c * fwd - s * left, base_xy[1] + s * fwd + c * left)


def _footprint_clear(
    xy: tuple[float, float], r: float, taken: list[tuple[float, float, float]]
) -> bool:
    return all(math.hypot(xy[0] - x, xy[1] - y) > r + rr for x, y, rr in taken)


def _on_table(xy: tuple[float, float], margin: float) -> bool:
    return (
        abs(xy[0] - _TABLE_CENTER_XY[0]) < _TABLE_HALF[0] - margin
        and abs(xy[1] - _TABLE_CENTER_XY[1]) < _TABLE_HALF[1] - margin
    )


def make_table() -> Obstacle:
    """The table, fixed in ``map``: top at :data:`TABLE_TOP`, x 0.5 to 1.3, y -0.7 to 0.7 m."""
    return _box("table", _TABLE_HALF, (*_TABLE_CENTER_XY, TABLE_TOP / 2.0))


def make_scene(kind: str, rng: np.random.Generator, *, n_objects: int = 3) -> Scene:
    """Sample a scene: robot base pose, table, objects and (per kind) obstacles.

    Parameters
    ----------
    kind : {"open", "cluttered", "shelf"}
        ``"open"``: an open table. ``"cluttered"``: posts and an overhead bar on the table.
        ``"shelf"``: the objects stand in a box-shaped shelf open towards the robot.
    rng : numpy.random.Generator
        The only source of randomness: the same generator state gives the same scene.
    n_objects : int
        Number of objects, named ``"<kind><i>"`` (e.g. ``"cube0"``), kinds cycling through
        cube, cup and box in a sampled order.

    Returns
    -------
    Scene
    """
    if kind not in SCENE_KINDS:
        raise UsageError(f"unknown scene kind {kind!r}; expected one of {SCENE_KINDS}")
    table = make_table()
    obstacles: list[Obstacle] = []
    taken: list[tuple[float, float, float]] = []  # (x, y, radius) footprints on the table

    if kind == "shelf":
        # The shelf stands on the table; the robot stops in front of its opening.
        sy = float(rng.uniform(-0.15, 0.15))
        s_yaw = float(rng.uniform(-0.2, 0.2))
        depth, width, height, t = 0.30, 0.56, 0.34, 0.02
        # shelf centre 0.6 m in front of the base, the base 0.45 m before the table edge line
        yaw = s_yaw + float(rng.uniform(-0.1, 0.1))
        base_xy = (0.5 - 0.28 + float(rng.uniform(-0.03, 0.03)), sy + float(rng.uniform(-0.1, 0.1)))
        centre = _in_base(base_xy, s_yaw, 0.62, 0.0)
        # keep the shelf on the table: push it forward if needed
        centre = (max(centre[0], 0.5 + depth / 2 + 0.03), centre[1])
        z0 = TABLE_TOP
        parts = {
            "shelf_roof": ((depth / 2, width / 2, t / 2), (0.0, 0.0, height + t / 2)),
            "shelf_left": ((depth / 2, t / 2, height / 2), (0.0, width / 2 - t / 2, height / 2)),
            "shelf_right": ((depth / 2, t / 2, height / 2), (0.0, -width / 2 + t / 2, height / 2)),
            "shelf_back": ((t / 2, width / 2, height / 2), (depth / 2 - t / 2, 0.0, height / 2)),
        }
        for name, (half, (dx, dy, dz)) in parts.items():
            xy = _in_base(centre, s_yaw, dx, dy)
            obstacles.append(_box(name, half, (xy[0], xy[1], z0 + dz), s_yaw))
    else:
        base_xy = (0.5 - float(rng.uniform(0.17, 0.25)), float(rng.uniform(-0.3, 0.3)))
        yaw = float(rng.uniform(-0.35, 0.35))
        if kind == "cluttered":
            # A gate across the table in front of the robot: two posts and a bar on them.
            gate_fwd = float(rng.uniform(0.42, 0.5))
            bar_h = float(rng.uniform(0.42, 0.5))
            half_span = 0.42
            for side, sgn in (("left", 1.0), ("right", -1.0)):
                xy = _in_base(base_xy, yaw, gate_fwd, sgn * half_span)
                obstacles.append(
                    _box(
                        f"post_{side}",
                        (0.02, 0.02, bar_h / 2),
                        (xy[0], xy[1], TABLE_TOP + bar_h / 2),
                        yaw,
                    )
                )
                taken.append((xy[0], xy[1], 0.03))
            xy = _in_base(base_xy, yaw, gate_fwd, 0.0)
            obstacles.append(
                _box(
                    "bar",
                    (0.02, half_span + 0.02, 0.02),
                    (xy[0], xy[1], TABLE_TOP + bar_h + 0.02),
                    yaw,
                )
            )
            # free-standing posts among the objects
            for i in range(2):
                for _ in range(100):
                    fwd = float(rng.uniform(0.4, 0.75))
                    left = float(rng.uniform(-0.35, 0.35))
                    xy = _in_base(base_xy, yaw, fwd, left)
                    if _on_table(xy, 0.05) and _footprint_clear(xy, 0.08, taken):
                        h = float(rng.uniform(0.2, 0.35))
                        obstacles.append(
                            _box(f"post{i}", (0.02, 0.02, h / 2), (xy[0], xy[1], TABLE_TOP + h / 2))
                        )
                        taken.append((xy[0], xy[1], 0.03))
                        break
        centre, s_yaw = base_xy, 0.0  # only used for the shelf

    base = _pose((base_xy[0], base_xy[1], TABLE_TOP), _quat_from_yaw(yaw))
    objects = _place_objects(kind, rng, base_xy, yaw, centre, s_yaw, taken, n_objects)
    return Scene(kind, base, table, objects, tuple(obstacles))


def _place_objects(
    kind: str,
    rng: np.random.Generator,
    base_xy: tuple[float, float],
    yaw: float,
    centre: tuple[float, float],
    s_yaw: float,
    taken: list[tuple[float, float, float]],
    n_objects: int,
) -> tuple[SceneObject, ...]:
    """Objects on the table (in the shelf around ``centre``), clear of ``taken``."""
    taken = list(taken)
    kinds = [str(k) for k in rng.permutation(list(_OBJECT_SIZES))]
    objects: list[SceneObject] = []
    for i in range(n_objects):
        k = kinds[i % len(kinds)]
        size = _OBJECT_SIZES[k]
        radius = 0.5 * math.hypot(size[0], size[1])
        for _attempt in range(1000):
            if kind == "shelf":
                xy = _in_base(
                    centre, s_yaw, float(rng.uniform(-0.06, 0.08)), float(rng.uniform(-0.2, 0.2))
                )
            else:
                dist = float(rng.uniform(0.35, 0.75))
                bearing = yaw + float(rng.uniform(-0.7, 0.7))
                xy = (base_xy[0] + dist * math.cos(bearing), base_xy[1] + dist * math.sin(bearing))
            d = math.hypot(xy[0] - base_xy[0], xy[1] - base_xy[1])
            if not 0.35 <= d <= 0.75 or not _on_table(xy, 0.06):
                continue
            if not _footprint_clear(xy, radius + 0.02, taken):
                continue
            break
        else:
            raise RuntimeError(f"could not place object {i} in a {kind!r} scene")
        obj_yaw = float(rng.uniform(-math.pi, math.pi))
        taken.append((xy[0], xy[1], radius))
        pose = _pose((xy[0], xy[1], TABLE_TOP + size[2] / 2), _quat_from_yaw(obj_yaw))
        objects.append(SceneObject(f"{k}{i}", k, pose, size))
    return tuple(objects)


def resample_objects(scene: Scene, rng: np.random.Generator, *, n_objects: int = 3) -> Scene:
    """The same scene with new objects: the robot's base, the table and the obstacles stay.

    The objects are sampled as :func:`make_scene` samples them (in a ``"shelf"`` scene
    inside the shelf, in a ``"cluttered"`` one clear of the posts), from ``rng`` alone.

    Parameters
    ----------
    scene : Scene
        A scene made by :func:`make_scene` (its kind and obstacles tell where objects go).
    rng : numpy.random.Generator
        The only source of randomness.
    n_objects : int
        Number of objects, named as :func:`make_scene` names them.

    Returns
    -------
    Scene
    """
    if scene.kind not in SCENE_KINDS:
        raise UsageError(f"unknown scene kind {scene.kind!r}; expected one of {SCENE_KINDS}")
    base_xy = (scene.base.position[0], scene.base.position[1])
    o = scene.base.orientation
    yaw = 2.0 * math.atan2(o[2], o[3])
    centre, s_yaw = base_xy, 0.0
    taken: list[tuple[float, float, float]] = []
    for ob in scene.obstacles:
        if ob.name == "shelf_roof":
            centre = (ob.pose.position[0], ob.pose.position[1])
            s_yaw = 2.0 * math.atan2(ob.pose.orientation[2], ob.pose.orientation[3])
        elif ob.name.startswith("post"):
            taken.append((ob.pose.position[0], ob.pose.position[1], 0.03))
    if scene.kind == "shelf" and not any(ob.name == "shelf_roof" for ob in scene.obstacles):
        raise UsageError("a shelf scene without its shelf_roof obstacle")
    objects = _place_objects(scene.kind, rng, base_xy, yaw, centre, s_yaw, taken, n_objects)
    return Scene(scene.kind, scene.base, scene.table, objects, scene.obstacles)
