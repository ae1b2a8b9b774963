"""A kinematic pybullet world: a Franka Panda in front of a table with objects on it.

Conventions
-----------
* One world frame, ``map`` (z up, metres). Every pose returned here is expressed in it.
* Quaternions are ROS order ``(x, y, z, w)``, unit norm.
* Joint values are radians (revolute arm joints) and metres (prismatic finger joints).
* Link poses are the URDF link frames (pybullet ``worldLinkFrame``), never the centres of
  mass; ``panda_link0`` is the URDF base frame, which equals :attr:`Scene.base`.
* The simulation is purely kinematic: joints are set with ``resetJointState``, physics is
  never stepped, nothing depends on wall time, and every random choice comes from a
  :class:`numpy.random.Generator` or an integer seed passed in.

Each :class:`World` owns its own pybullet ``DIRECT`` client, so several worlds (and
processes) coexist; the shared default client is never used.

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
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType, TracebackType
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
import pybullet as pb
import pybullet_data

from robomem._quaternion import quat_mul
from robomem.errors import UsageError

__all__ = [
    "HOME_CONFIGURATION",
    "OBJECT_SIZES",
    "OBJECT_TYPES",
    "SCENE_KINDS",
    "TABLE_TOP",
    "Obstacle",
    "Pose",
    "Scene",
    "SceneObject",
    "World",
    "make_scene",
    "make_table",
    "resample_objects",
]

FloatArray = npt.NDArray[np.float64]
SceneKind = Literal["open", "cluttered", "shelf"]
SCENE_KINDS: tuple[SceneKind, ...] = ("open", "cluttered", "shelf")

#: Height of the table top in ``map`` (m); ``panda_link0`` is mounted at this height.
TABLE_TOP = 0.75
#: The Panda's usual "ready" configuration (rad), arm folded above the base.
HOME_CONFIGURATION: tuple[float, ...] = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)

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
_URDF = "franka_panda/panda.urdf"
_N_ARM = 7
# Link pairs the coarse collision meshes make touch although the real robot cannot collide
# there: link7/hand (adjacent through the massless panda_link8) and the two fingers.
_ALLOWED_SELF = frozenset(
    {("panda_hand", "panda_link7"), ("panda_leftfinger", "panda_rightfinger")}
)
# A grasped object resting on the table touches it at distance ~0; only deeper counts.
_ATTACHED_TOLERANCE = 1e-3


# --------------------------------------------------------------------------- values


@dataclass(frozen=True)
class Pose:
    """A rigid pose in ``map``.

    Parameters
    ----------
    position : tuple of 3 float
        Metres.
    orientation : tuple of 4 float
        Unit quaternion ``(x, y, z, w)``.
    """

    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

    def to_dict(self) -> dict[str, list[float]]:
        """Return a JSON-friendly dict ``{"position": [...], "orientation": [...]}``."""
        return {"position": list(self.position), "orientation": list(self.orientation)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Pose:
        """Inverse of :meth:`to_dict`."""
        p = [float(v) for v in d["position"]]
        o = [float(v) for v in d["orientation"]]
        return cls((p[0], p[1], p[2]), (o[0], o[1], o[2], o[3]))

    @classmethod
    def of(cls, position: npt.ArrayLike, orientation: npt.ArrayLike = (0.0, 0.0, 0.0, 1.0)) -> Pose:
        """Build a pose from array-likes of shape (3,) and (4,) (``x, y, z, w``)."""
        p = np.asarray(position, dtype=np.float64).reshape(3)
        o = np.asarray(orientation, dtype=np.float64).reshape(4)
        return _pose(p.tolist(), o.tolist())

    def matrix(self) -> FloatArray:
        """Return the homogeneous transform, ndarray of shape (4, 4)."""
        m = np.eye(4)
        m[:3, :3] = _matrix_from_quat(self.orientation)
        m[:3, 3] = self.position
        return m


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


# --------------------------------------------------------------------------- maths


def _quat_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def _matrix_from_quat(q: Sequence[float]) -> FloatArray:
    x, y, z, w = (float(v) for v in q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _quat_conj(q: Sequence[float]) -> tuple[float, float, float, float]:
    return (-q[0], -q[1], -q[2], q[3])


def _rotate(q: Sequence[float], v: Sequence[float]) -> tuple[float, float, float]:
    r = quat_mul(quat_mul(q, (v[0], v[1], v[2], 0.0)), _quat_conj(q))
    return (r[0], r[1], r[2])


def _compose(a: Pose, b: Pose) -> Pose:
    """Return ``a * b`` (b expressed in a's frame, mapped to a's parent)."""
    r = _rotate(a.orientation, b.position)
    p = (a.position[0] + r[0], a.position[1] + r[1], a.position[2] + r[2])
    return Pose(p, _normalized(quat_mul(a.orientation, b.orientation)))


def _inverse(a: Pose) -> Pose:
    qi = _quat_conj(a.orientation)
    r = _rotate(qi, a.position)
    return Pose((-r[0], -r[1], -r[2]), qi)


def _normalized(q: Sequence[float]) -> tuple[float, float, float, float]:
    n = math.sqrt(sum(v * v for v in q))
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def _angle_between(a: Sequence[float], b: Sequence[float]) -> float:
    """Rotation angle (rad) between two unit quaternions."""
    d = abs(sum(x * y for x, y in zip(a, b, strict=True)))
    return 2.0 * math.acos(min(1.0, d))


def _pose(position: Sequence[float], orientation: Sequence[float]) -> Pose:
    p = [float(v) for v in position]
    o = [float(v) for v in orientation]
    return Pose((p[0], p[1], p[2]), (o[0], o[1], o[2], o[3]))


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


# --------------------------------------------------------------------------- world


class World:
    """A pybullet ``DIRECT`` world built from a :class:`Scene` (kinematic, deterministic).

    The world keeps a *current* configuration (set with :meth:`set_configuration`); the
    queries :meth:`in_collision`, :meth:`forward_kinematics` and
    :meth:`inverse_kinematics` move the robot internally but never change the current
    configuration that :meth:`link_poses` and :meth:`object_pose` report.

    Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self._cid: int = pb.connect(pb.DIRECT)
        cid = self._cid
        try:
            urdf = str(Path(pybullet_data.getDataPath()) / _URDF)
            flags = pb.URDF_USE_SELF_COLLISION | pb.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT
            self._robot: int = pb.loadURDF(
                urdf,
                basePosition=scene.base.position,
                baseOrientation=scene.base.orientation,
                useFixedBase=True,
                flags=flags,
                physicsClientId=cid,
            )
            n = pb.getNumJoints(self._robot, physicsClientId=cid)
            infos = [pb.getJointInfo(self._robot, j, physicsClientId=cid) for j in range(n)]
            base_name = pb.getBodyInfo(self._robot, physicsClientId=cid)[0].decode()
            self._link_names: tuple[str, ...] = (base_name, *(i[12].decode() for i in infos))
            self._link_index = {name: k - 1 for k, name in enumerate(self._link_names)}
            self._parent: dict[str, str | None] = {base_name: None}
            for i in infos:
                self._parent[i[12].decode()] = self._link_names[i[16] + 1]
            revolute = [i for i in infos if i[2] == pb.JOINT_REVOLUTE]
            prismatic = [i for i in infos if i[2] == pb.JOINT_PRISMATIC]
            self._arm_idx = [int(i[0]) for i in revolute]
            self._finger_idx = [int(i[0]) for i in prismatic]
            self._arm_names = tuple(i[1].decode() for i in revolute)
            self._finger_names = tuple(i[1].decode() for i in prismatic)
            self._limits = np.array([[i[8], i[9]] for i in revolute], dtype=np.float64)
            self._limits.setflags(write=False)
            # getBasePositionAndOrientation reports the base's inertial frame; keep the
            # offset to recover the URDF frame of panda_link0.
            dyn = pb.getDynamicsInfo(self._robot, -1, physicsClientId=cid)
            self._base_inertial = _pose(dyn[3], dyn[4])
            allowed = {tuple(sorted(p)) for p in _ALLOWED_SELF}
            self._allowed_self = {
                tuple(sorted((self._link_index[a], self._link_index[b]))) for a, b in allowed
            }
            self._bodies: dict[str, int] = {}
            self._env_bodies: list[int] = []
            self._add_box(scene.table)
            for ob in scene.obstacles:
                self._add_box(ob)
            self._object_poses: dict[str, Pose] = {}
            for o in scene.objects:
                self._add_object(o)
            self._body_names = {v: k for k, v in self._bodies.items()}
        except Exception:
            pb.disconnect(physicsClientId=cid)
            raise
        self._attached: str | None = None
        self._attach_rel = Pose((0.0, 0.0, 0.0))
        self._current: tuple[tuple[float, ...], float] = (HOME_CONFIGURATION, 0.04)
        self._applied: tuple[tuple[float, ...], float] | None = None
        self._apply(*self._current)

    # -- construction ---------------------------------------------------------------

    def _add_box(self, ob: Obstacle) -> None:
        shape = pb.createCollisionShape(
            pb.GEOM_BOX, halfExtents=ob.half_extents, physicsClientId=self._cid
        )
        body = pb.createMultiBody(
            0.0, shape, -1, ob.pose.position, ob.pose.orientation, physicsClientId=self._cid
        )
        self._bodies[ob.name] = body
        self._env_bodies.append(body)

    def _add_object(self, o: SceneObject) -> None:
        if o.name in self._bodies:
            raise UsageError(f"duplicate object name {o.name!r}")
        if o.kind == "cup":
            shape = pb.createCollisionShape(
                pb.GEOM_CYLINDER, radius=o.size[0] / 2, height=o.size[2], physicsClientId=self._cid
            )
        else:
            half = [s / 2 for s in o.size]
            shape = pb.createCollisionShape(
                pb.GEOM_BOX, halfExtents=half, physicsClientId=self._cid
            )
        body = pb.createMultiBody(
            0.0, shape, -1, o.pose.position, o.pose.orientation, physicsClientId=self._cid
        )
        self._bodies[o.name] = body
        self._env_bodies.append(body)
        self._object_poses[o.name] = o.pose

    def replace_objects(self, objects: Iterable[SceneObject]) -> None:
        """Take the scene's objects off the table and put ``objects`` there instead.

        The robot, its configuration, the table and the obstacles stay (so does anything
        built on them, such as a planner's roadmap); :attr:`scene` gets the new objects
        (e.g. from :func:`resample_objects`). Nothing may be attached.

        Raises
        ------
        UsageError
            An object is attached, or a new name is taken twice or by an obstacle.
        """
        if self._attached is not None:
            raise UsageError(f"{self._attached!r} is attached; detach it first")
        new = tuple(objects)
        names = [o.name for o in new]
        fixed = {self.scene.table.name, *(ob.name for ob in self.scene.obstacles)}
        if len(set(names)) != len(names) or fixed & set(names):
            raise UsageError(f"object names must be unique and not an obstacle's: {names}")
        for o in self.scene.objects:
            body = self._bodies.pop(o.name)
            self._env_bodies.remove(body)
            del self._object_poses[o.name]
            pb.removeBody(body, physicsClientId=self._cid)
        for o in new:
            self._add_object(o)
        self._body_names = {v: k for k, v in self._bodies.items()}
        self.scene = Scene(
            self.scene.kind, self.scene.base, self.scene.table, new, self.scene.obstacles
        )

    def close(self) -> None:
        """Disconnect the pybullet client (idempotent)."""
        if self._cid >= 0:
            pb.disconnect(physicsClientId=self._cid)
            self._cid = -1

    def __enter__(self) -> World:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # -- description ----------------------------------------------------------------

    @property
    def client_id(self) -> int:
        """The pybullet physics client id of this world."""
        return self._cid

    @property
    def arm_joints(self) -> tuple[str, ...]:
        """Names of the 7 revolute arm joints, base to wrist."""
        return self._arm_names

    @property
    def finger_joints(self) -> tuple[str, ...]:
        """Names of the 2 prismatic finger joints (both set to the same opening)."""
        return self._finger_names

    @property
    def joint_limits(self) -> FloatArray:
        """Arm joint limits (rad), read-only ndarray of shape (7, 2): lower, upper."""
        return self._limits

    @property
    def link_names(self) -> tuple[str, ...]:
        """Every link in URDF order; ``"panda_link0"`` (the base) first."""
        return self._link_names

    @property
    def object_names(self) -> tuple[str, ...]:
        """Names of the scene's objects."""
        return tuple(o.name for o in self.scene.objects)

    def parent_of(self, link: str) -> str | None:
        """Parent link of ``link`` in the URDF tree (``None`` for ``panda_link0``)."""
        try:
            return self._parent[link]
        except KeyError:
            raise KeyError(f"unknown link {link!r}; links: {self._link_names}") from None

    # -- state ----------------------------------------------------------------------

    @property
    def configuration(self) -> FloatArray:
        """The current arm configuration (rad), ndarray of shape (7,)."""
        return np.array(self._current[0], dtype=np.float64)

    @property
    def fingers(self) -> float:
        """The current finger opening (m, per finger)."""
        return self._current[1]

    @property
    def attached(self) -> str | None:
        """Name of the object attached to the hand, if any."""
        return self._attached

    def set_configuration(self, q7: npt.ArrayLike, fingers: float = 0.04) -> None:
        """Set the current arm configuration (ndarray of shape (7,), rad) and fingers (m).

        An attached object moves with the hand.
        """
        q = self._check_q(q7)
        self._current = (q, float(fingers))
        self._apply(*self._current)
        if self._attached is not None:
            self._object_poses[self._attached] = self._attached_world_pose()

    def _check_q(self, q7: npt.ArrayLike) -> tuple[float, ...]:
        q = np.asarray(q7, dtype=np.float64).reshape(-1)
        if q.shape != (_N_ARM,):
            raise UsageError(f"expected 7 joint values, got shape {np.shape(q7)}")
        return tuple(float(v) for v in q)

    def _apply(self, q: tuple[float, ...], fingers: float) -> None:
        if self._applied is not None and self._applied == (q, fingers):
            return
        cid = self._cid
        if self._applied is None or self._applied[0] != q:
            pb.resetJointStatesMultiDof(
                self._robot, self._arm_idx, [[v] for v in q], physicsClientId=cid
            )
        if self._applied is None or self._applied[1] != fingers:
            pb.resetJointStatesMultiDof(
                self._robot,
                self._finger_idx,
                [[fingers]] * len(self._finger_idx),
                physicsClientId=cid,
            )
        self._applied = (q, fingers)
        if self._attached is not None:
            p = self._attached_world_pose()
            pb.resetBasePositionAndOrientation(
                self._bodies[self._attached], p.position, p.orientation, physicsClientId=cid
            )

    def _sync(self) -> None:
        self._apply(*self._current)

    def _link_pose_applied(self, index: int) -> Pose:
        if index < 0:
            pos, orn = pb.getBasePositionAndOrientation(self._robot, physicsClientId=self._cid)
            return _compose(_pose(pos, orn), _inverse(self._base_inertial))
        s = pb.getLinkState(
            self._robot, index, computeForwardKinematics=True, physicsClientId=self._cid
        )
        return _pose(s[4], s[5])

    def _index(self, link: str) -> int:
        try:
            return self._link_index[link]
        except KeyError:
            raise KeyError(f"unknown link {link!r}; links: {self._link_names}") from None

    def link_poses(self) -> dict[str, Pose]:
        """URDF frame of every link at the current configuration, in ``map``."""
        self._sync()
        idx = list(range(len(self._link_names) - 1))
        states = pb.getLinkStates(
            self._robot, idx, computeForwardKinematics=True, physicsClientId=self._cid
        )
        out = {self._link_names[0]: self._link_pose_applied(-1)}
        for k, s in zip(idx, states, strict=True):
            out[self._link_names[k + 1]] = _pose(s[4], s[5])
        return out

    def forward_kinematics(
        self, q7: npt.ArrayLike, link: str = "panda_grasptarget", fingers: float | None = None
    ) -> Pose:
        """Pose of ``link``'s URDF frame in ``map`` at arm configuration ``q7`` (shape (7,))."""
        f = self._current[1] if fingers is None else float(fingers)
        self._apply(self._check_q(q7), f)
        return self._link_pose_applied(self._index(link))

    # -- objects --------------------------------------------------------------------

    def object_pose(self, name: str) -> Pose:
        """Current pose of object ``name`` (moves with the hand while attached)."""
        if name not in self._object_poses:
            raise KeyError(f"unknown object {name!r}; objects: {self.object_names}")
        return self._object_poses[name]

    def attach(self, object_name: str, link: str = "panda_hand") -> None:
        """Attach an object to ``link``, keeping its current relative pose."""
        if object_name not in self._object_poses:
            raise KeyError(f"unknown object {object_name!r}; objects: {self.object_names}")
        if self._attached is not None:
            raise UsageError(f"{self._attached!r} is already attached; detach it first")
        self._sync()
        self._attach_link = self._index(link)
        hand = self._link_pose_applied(self._attach_link)
        self._attach_rel = _compose(_inverse(hand), self._object_poses[object_name])
        self._attached = object_name

    def detach(self) -> str | None:
        """Release the attached object where it is now; return its name (or None)."""
        name = self._attached
        if name is not None:
            self._object_poses[name] = self._attached_world_pose_current()
            self._attached = None
            pb.resetBasePositionAndOrientation(
                self._bodies[name],
                self._object_poses[name].position,
                self._object_poses[name].orientation,
                physicsClientId=self._cid,
            )
        return name

    def _attached_world_pose(self) -> Pose:
        return _compose(self._link_pose_applied(self._attach_link), self._attach_rel)

    def _attached_world_pose_current(self) -> Pose:
        self._sync()
        return self._attached_world_pose()

    # -- collision ------------------------------------------------------------------

    def in_collision(
        self, q7: npt.ArrayLike, fingers: float = 0.04, *, ignore: Iterable[str] = ()
    ) -> bool:
        """Whether arm configuration ``q7`` (shape (7,), rad) is in collision.

        Checks self-collision between non-adjacent links (except the pairs the coarse
        meshes always make touch: link7/hand and the two fingers), the robot against the
        table, the obstacles and the objects, and an attached object against everything but
        the robot. Bodies named in ``ignore`` (objects, obstacles or ``"table"``) are not
        checked. A configuration outside the joint limits counts as a collision.
        """
        q = self._check_q(q7)
        lim = self._limits
        for v, (lo, hi) in zip(q, lim, strict=True):
            if not lo <= v <= hi:
                return True
        self._apply(q, float(fingers))
        ignored = {self._bodies[n] for n in ignore if n in self._bodies}
        cid = self._cid
        robot = self._robot
        pb.performCollisionDetection(physicsClientId=cid)
        attached = self._bodies[self._attached] if self._attached is not None else -1
        for cp in pb.getContactPoints(bodyA=robot, physicsClientId=cid):
            if cp[8] >= 0.0:
                continue
            other = cp[2]
            if other == robot:
                a, b = cp[3], cp[4]
                if ((a, b) if a < b else (b, a)) in self._allowed_self:
                    continue
                return True
            if other == attached or other in ignored:
                continue
            return True
        if attached >= 0:
            for body in self._env_bodies:
                if body == attached or body in ignored:
                    continue
                pts = pb.getClosestPoints(attached, body, 0.0, physicsClientId=cid)
                if any(p[8] < -_ATTACHED_TOLERANCE for p in pts):
                    return True
        return False

    # -- inverse kinematics ---------------------------------------------------------

    def inverse_kinematics(
        self,
        position: npt.ArrayLike,
        orientation_xyzw: npt.ArrayLike | None,
        seed_q7: npt.ArrayLike | None = None,
        *,
        link: str = "panda_grasptarget",
        tolerance: float = 1e-3,
        orientation_tolerance: float = 1e-2,
        max_restarts: int = 20,
        max_iterations: int = 30,
        check_collision: bool = False,
        ignore: Iterable[str] = (),
        seed: int = 0,
    ) -> FloatArray | None:
        """Solve for an arm configuration putting ``link`` at a pose in ``map``.

        pybullet's damped-least-squares ``calculateInverseKinematics`` is applied
        repeatedly from the previous answer (each call linearises around the configuration
        it is given) until the forward-kinematics error is within tolerance. The first
        attempt starts at ``seed_q7`` (default: the current configuration); restarts start
        at configurations drawn uniformly within the joint limits from
        ``numpy.random.default_rng(seed)``. Angles are wrapped by 2π into the limits where
        possible.

        Parameters
        ----------
        position : array_like of shape (3,)
            Target position of the link frame (m, ``map``).
        orientation_xyzw : array_like of shape (4,) or None
            Target orientation; None constrains the position only.
        seed_q7 : array_like of shape (7,), optional
        tolerance : float
            Position error bound (m).
        orientation_tolerance : float
            Orientation error bound (rad).
        max_restarts : int
            Random restarts after the seeded attempt.
        max_iterations : int
            Re-solves per attempt.
        check_collision : bool
            Also require ``not in_collision(q, ignore=ignore)``.
        seed : int
            Seed of the restarts.

        Returns
        -------
        ndarray of shape (7,) or None
            None when no attempt reached the target within the limits.
        """
        index = self._index(link)
        if index < 0:
            raise UsageError("cannot solve IK for the base link")
        target_p = np.asarray(position, dtype=np.float64).reshape(3)
        target_o = (
            None
            if orientation_xyzw is None
            else _normalized(np.asarray(orientation_xyzw, dtype=np.float64).reshape(4).tolist())
        )
        fingers = self._current[1]
        start = self._current[0] if seed_q7 is None else self._check_q(seed_q7)
        rng = np.random.default_rng(seed)
        lo, hi = self._limits[:, 0], self._limits[:, 1]
        for attempt in range(max_restarts + 1):
            q: tuple[float, ...] = (
                start if attempt == 0 else tuple(float(v) for v in rng.uniform(lo, hi))
            )
            for _ in range(max_iterations):
                self._apply(q, fingers)
                if target_o is None:
                    sol = pb.calculateInverseKinematics(
                        self._robot,
                        index,
                        target_p.tolist(),
                        maxNumIterations=50,
                        residualThreshold=1e-6,
                        physicsClientId=self._cid,
                    )
                else:
                    sol = pb.calculateInverseKinematics(
                        self._robot,
                        index,
                        target_p.tolist(),
                        list(target_o),
                        maxNumIterations=50,
                        residualThreshold=1e-6,
                        physicsClientId=self._cid,
                    )
                q = self._wrap(sol[:_N_ARM])
                self._apply(q, fingers)
                got = self._link_pose_applied(index)
                err = float(np.linalg.norm(np.asarray(got.position) - target_p))
                ang = 0.0 if target_o is None else _angle_between(got.orientation, target_o)
                if err <= tolerance and ang <= orientation_tolerance:
                    break
            else:
                continue
            if any(not lo_ <= v <= hi_ for v, lo_, hi_ in zip(q, lo, hi, strict=True)):
                continue
            if check_collision and self.in_collision(q, fingers, ignore=ignore):
                continue
            return np.array(q, dtype=np.float64)
        return None

    def _wrap(self, q: Sequence[float]) -> tuple[float, ...]:
        out = []
        for v, (lo, hi) in zip(q, self._limits, strict=True):
            x = float(v)
            while x > hi and x - 2 * math.pi >= lo:
                x -= 2 * math.pi
            while x < lo and x + 2 * math.pi <= hi:
                x += 2 * math.pi
            out.append(x)
        return tuple(out)

    def __repr__(self) -> str:
        names = list(self.object_names)
        return f"World(kind={self.scene.kind!r}, objects={names}, client={self._cid})"
