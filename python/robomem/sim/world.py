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

The scene model and its making are in :mod:`robomem.sim.scenes`, :class:`Pose` and its
arithmetic in :mod:`robomem.sim.poses`; their names still import from here.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from types import TracebackType

import numpy as np
import numpy.typing as npt
import pybullet as pb
import pybullet_data

from robomem.errors import UsageError
from robomem.sim.poses import Pose, _angle_between, _compose, _inverse, _normalized, _pose
from robomem.sim.scenes import (
    OBJECT_SIZES,
    OBJECT_TYPES,
    SCENE_KINDS,
    TABLE_TOP,
    Obstacle,
    Scene,
    SceneObject,
    make_scene,
    make_table,
    resample_objects,
)
from robomem.sim.scenes import SceneKind as SceneKind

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

#: The Panda's usual "ready" configuration (rad), arm folded above the base.
HOME_CONFIGURATION: tuple[float, ...] = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)
_URDF = "franka_panda/panda.urdf"
_N_ARM = 7
# Link pairs the coarse collision meshes make touch although the real robot cannot collide
# there: link7/hand (adjacent through the massless panda_link8) and the two fingers.
_ALLOWED_SELF = frozenset(
    {("panda_hand", "panda_link7"), ("panda_leftfinger", "panda_rightfinger")}
)
# A grasped object resting on the table touches it at distance ~0; only deeper counts.
_ATTACHED_TOLERANCE = 1e-3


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
