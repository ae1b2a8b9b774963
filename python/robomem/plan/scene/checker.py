"""SceneChecker: collision checks of a URDF robot's configurations among a scene's
obstacles (pybullet).

:class:`SceneChecker` checks configurations of the chain from a base link to a tip link
of a URDF robot (the robot's own collision geometry: meshes or primitives) against the
obstacles and, optionally, against itself, with pybullet (the ``sim`` extra). It has
the interface of :class:`robomem.sim.checker.WorldChecker` (``in_collision``,
``motion_free``, ``free_prefix``, ``path_free``, ``step``, ``checks``), so one can
stand in for the other.

Self-collision is checked between pairs of links that the configuration can move
relative to each other and that are not adjacent. Adjacent: one is the other's parent
once links without collision geometry are left out (the Panda's ``panda_link7`` and
``panda_hand``, through the empty ``panda_link8``). Pairs that the configuration
cannot move relative to each other (two fingers held at one opening, the hand and
its fingers) are never checked: whether they touch does not depend on the
configuration.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TypeAlias, cast

import numpy as np
import numpy.typing as npt

from robomem.errors import RecordError, UsageError
from robomem.kinematics import MotionChecks, SerialChain
from robomem.plan.scene.model import Scene
from robomem.plan.scene.obstacle import Obstacle
from robomem.plan.scene.poses import _invert
from robomem.plan.scene.reader import _at
from robomem.plan.scene.urdf import _prepare_urdf, _Tree

FloatArray: TypeAlias = npt.NDArray[np.float64]
#: The longest unchecked joint-space step of a motion, as a fraction of the diagonal of
#: the box of the joint limits (as :data:`robomem.sim.checker.VALIDITY_RESOLUTION`).
VALIDITY_RESOLUTION = 0.005
_LIMIT_TOLERANCE = 1e-9


class SceneChecker(MotionChecks):
    """Collision checks of a URDF robot's configurations among a scene's obstacles.

    Parameters
    ----------
    urdf : str or Path
        The robot. Its links' ``<collision>`` geometry (meshes, boxes, spheres,
        cylinders) is what collides; pybullet takes a collision mesh's convex hull.
    base_link, tip_link : str
        The chain whose movable joints a configuration gives, base to tip. The base
        link's frame is the scene's frame. Links below the tip (a hand's fingers) are
        checked too, with their joints held at ``fixed_joints``.
    scene : Scene or str or Path
        The obstacles, or a scene file (:meth:`Scene.from_file`).
    ignore : iterable of str
        Obstacles never checked (by name).
    padding : float
        Clearance (m, ≥ 0) the robot must keep from the obstacles: closer counts as a
        collision. Self-collision is checked without it.
    self_collision : bool
        Check pairs of links against each other (see the module's description).
    allowed_pairs : iterable of (str, str)
        More link pairs never checked against each other.
    fixed_joints : mapping of str to float
        Values of the movable joints off the chain (a gripper's opening); the others off
        the chain are held at 0 (or the limit nearest to it).
    mesh_dirs : iterable of str or Path
        Folders to look for the URDF's collision meshes in, after the URDF's folder: a
        ``package://pkg/rest`` name is looked for as ``folder/pkg/rest`` and
        ``folder/rest``.
    resolution : float
        The longest unchecked step of a motion, as a fraction of the diagonal of the box
        of the joint limits, in (0, 1] (continuous joints count 2π).

    Attributes
    ----------
    checks : int
        Configurations checked so far (by :meth:`in_collision`, also those of the motion
        checks); reset it freely.
    step : float
        The longest unchecked joint-space step of a motion (rad, Euclidean).
    joint_names : tuple of str
        The chain's movable joints, the order of a configuration.
    joint_limits : ndarray of shape (dof, 2)
        Lower and upper limits.
    obstacle_names : tuple of str
    self_pairs : frozenset of (str, str)
        The link pairs checked against each other (sorted names).

    Raises
    ------
    UsageError
        Unknown links or joints, a chain that does not connect ``base_link`` to
        ``tip_link``, a scene whose ``frame`` is another link, an unknown obstacle in
        ``ignore``, a negative padding or a resolution out of (0, 1].
    SourceNotFoundError, FormatError
        The URDF, or a collision mesh it names, cannot be found or read.
    """

    def __init__(
        self,
        urdf: str | Path,
        base_link: str,
        tip_link: str,
        scene: Scene | str | Path,
        *,
        ignore: Iterable[str] = (),
        padding: float = 0.0,
        self_collision: bool = True,
        allowed_pairs: Iterable[tuple[str, str]] = (),
        fixed_joints: Mapping[str, float] | None = None,
        mesh_dirs: Iterable[str | Path] = (),
        resolution: float = VALIDITY_RESOLUTION,
    ) -> None:
        import pybullet as pb

        self._pb = pb
        if not (math.isfinite(resolution) and 0.0 < resolution <= 1.0):
            raise UsageError(f"resolution must be in (0, 1], got {resolution}")
        if not (math.isfinite(padding) and padding >= 0.0):
            raise UsageError(f"padding must be finite and ≥ 0 m, got {padding}")
        file = Path(urdf)
        self.scene = scene if isinstance(scene, Scene) else Scene.from_file(scene)
        if self.scene.frame is not None and self.scene.frame != base_link:
            raise UsageError(
                f"{self.scene.source or 'scene'}: its obstacles are in {self.scene.frame!r}, "
                f"not in the base link {base_link!r}"
            )
        self.chain = SerialChain.from_urdf(file, base_link, tip_link)
        self.joint_names = self.chain.joint_names
        self.joint_limits = np.stack([self.chain.lower, self.chain.upper], axis=1)
        self.joint_limits.setflags(write=False)
        self.padding = float(padding)
        self.ignore = tuple(ignore)
        unknown = [n for n in self.ignore if n not in self.scene.names]
        if unknown:
            raise UsageError(
                f"ignore: no obstacles {unknown} in the scene; it has {list(self.scene.names)}"
            )
        span = self.joint_limits[:, 1] - self.joint_limits[:, 0]
        span = np.where(np.isfinite(span), span, 2.0 * math.pi)
        self.step = float(resolution * np.linalg.norm(span))
        self.checks = 0
        self._cid: int = pb.connect(pb.DIRECT)
        try:
            self._build(file, base_link, self_collision, allowed_pairs, fixed_joints, mesh_dirs)
        except Exception:
            pb.disconnect(physicsClientId=self._cid)
            self._cid = -1
            raise

    def _build(
        self,
        file: Path,
        base_link: str,
        self_collision: bool,
        allowed_pairs: Iterable[tuple[str, str]],
        fixed_joints: Mapping[str, float] | None,
        mesh_dirs: Iterable[str | Path],
    ) -> None:
        pb = self._pb
        cid = self._cid
        flags = pb.URDF_USE_SELF_COLLISION | pb.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT
        with tempfile.TemporaryDirectory(prefix="robomem-urdf-") as tmp:
            prepared = Path(tmp) / file.name
            tree = _prepare_urdf(file, [Path(d) for d in mesh_dirs], prepared)
            robot = pb.loadURDF(
                str(prepared),
                useFixedBase=True,
                flags=flags if self_collision else 0,
                physicsClientId=cid,
            )
            n = pb.getNumJoints(robot, physicsClientId=cid)
            infos = [pb.getJointInfo(robot, j, physicsClientId=cid) for j in range(n)]
            root = pb.getBodyInfo(robot, physicsClientId=cid)[0].decode()
            link_index = {root: -1, **{i[12].decode(): int(i[0]) for i in infos}}
            joint_index = {i[1].decode(): int(i[0]) for i in infos}
            movable = [i[1].decode() for i in infos if i[2] != pb.JOINT_FIXED]
            values = self._fixed_values(movable, tree, fixed_joints)
            for name, v in values.items():
                pb.resetJointState(robot, joint_index[name], v, physicsClientId=cid)
            if base_link != root:
                # Put the base link at the origin: reload with the root placed so.
                s = pb.getLinkState(
                    robot,
                    link_index[base_link],
                    computeForwardKinematics=True,
                    physicsClientId=cid,
                )
                pos, orn = _invert(s[4], s[5])
                pb.removeBody(robot, physicsClientId=cid)
                robot = pb.loadURDF(
                    str(prepared),
                    basePosition=pos,
                    baseOrientation=orn,
                    useFixedBase=True,
                    flags=flags if self_collision else 0,
                    physicsClientId=cid,
                )
                for name, v in values.items():
                    pb.resetJointState(robot, joint_index[name], v, physicsClientId=cid)
        self._robot: int = robot
        self._arm = [joint_index[name] for name in self.joint_names]
        self._link_index = link_index
        self.self_pairs: frozenset[tuple[str, str]] = frozenset()
        if self_collision:
            self.self_pairs = self._self_pairs(tree, set(link_index), allowed_pairs)
            names = sorted(link_index)
            for a_i, a in enumerate(names):
                for b in names[a_i + 1 :]:
                    if (a, b) not in self.self_pairs:
                        pb.setCollisionFilterPair(
                            robot, robot, link_index[a], link_index[b], 0, physicsClientId=cid
                        )
        self._bodies: dict[str, int] = {}
        for i, ob in enumerate(self.scene.obstacles):
            self._bodies[ob.name] = self._add(ob, i)
        self.obstacle_names = self.scene.names
        self._ignored = frozenset(self._bodies[n] for n in self.ignore)
        self._obstacles = [b for n, b in self._bodies.items() if n not in self.ignore]
        self._applied: tuple[float, ...] | None = None

    def _fixed_values(
        self,
        movable: Sequence[str],
        tree: _Tree,
        fixed_joints: Mapping[str, float] | None,
    ) -> dict[str, float]:
        given = dict(fixed_joints or {})
        for name, v in given.items():
            if name in self.joint_names:
                raise UsageError(f"fixed_joints: {name!r} is a joint of the chain")
            if name not in movable:
                raise UsageError(
                    f"fixed_joints: no movable joint {name!r} off the chain; they are "
                    f"{[m for m in movable if m not in self.joint_names]}"
                )
            lo, hi = tree.limits.get(name, (-math.inf, math.inf))
            if not (math.isfinite(v) and lo <= v <= hi):
                raise UsageError(f"fixed_joints: {name!r} = {v} is outside [{lo}, {hi}]")
        out: dict[str, float] = {}
        for name in movable:
            if name in self.joint_names:
                continue
            lo, hi = tree.limits.get(name, (-math.inf, math.inf))
            out[name] = float(given.get(name, min(max(0.0, lo), hi)))
        return out

    def _self_pairs(
        self, tree: _Tree, links: set[str], allowed: Iterable[tuple[str, str]]
    ) -> frozenset[tuple[str, str]]:
        chain = set(self.joint_names)

        def above(link: str) -> frozenset[str]:
            moving: set[str] = set()
            while link in tree.parent:
                link, joint, _ = tree.parent[link]
                if joint in chain:
                    moving.add(joint)
            return frozenset(moving)

        def solid_parent(link: str) -> str | None:
            # The nearest ancestor with collision geometry.
            while link in tree.parent:
                link = tree.parent[link][0]
                if link in tree.geometry:
                    return link
            return None

        skip = set()
        for a, b in allowed:
            for name in (a, b):
                if name not in links:
                    raise UsageError(f"allowed_pairs: no link {name!r} in the URDF")
            skip.add((min(a, b), max(a, b)))
        solid = sorted(tree.geometry & links)
        moving = {name: above(name) for name in solid}
        pairs = set()
        for i, a in enumerate(solid):
            for b in solid[i + 1 :]:
                if moving[a] == moving[b]:
                    continue  # the configuration cannot move them relative to each other
                if solid_parent(a) == b or solid_parent(b) == a:
                    continue  # adjacent
                if (a, b) in skip:
                    continue
                pairs.add((a, b))
        return frozenset(pairs)

    def _add(self, ob: Obstacle, index: int) -> int:
        pb = self._pb
        cid = self._cid
        if ob.shape == "box":
            assert ob.size is not None
            half = [s / 2.0 for s in ob.size]
            shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=cid)
        elif ob.shape == "sphere":
            shape = pb.createCollisionShape(pb.GEOM_SPHERE, radius=ob.radius, physicsClientId=cid)
        elif ob.shape == "cylinder":
            shape = pb.createCollisionShape(
                pb.GEOM_CYLINDER, radius=ob.radius, height=ob.length, physicsClientId=cid
            )
        else:
            assert ob.path is not None
            try:
                shape = pb.createCollisionShape(
                    pb.GEOM_MESH,
                    fileName=str(ob.path),
                    meshScale=list(ob.scale),
                    flags=0 if ob.convex else pb.GEOM_FORCE_CONCAVE_TRIMESH,
                    physicsClientId=cid,
                )
            except pb.error as err:
                raise RecordError(
                    f"cannot load the mesh {ob.path}: {err}",
                    source=self.scene.source,
                    location=_at(index, ob.name),
                ) from None
        if shape < 0:
            raise RecordError(
                f"pybullet could not make a {ob.shape} of it",
                source=self.scene.source,
                location=_at(index, ob.name),
            )
        return cast(
            int,
            pb.createMultiBody(0.0, shape, -1, ob.position, ob.orientation, physicsClientId=cid),
        )

    # -- checks ---------------------------------------------------------------------

    @property
    def dof(self) -> int:
        """The number of joints of a configuration."""
        return len(self.joint_names)

    def _configuration(self, joints: npt.ArrayLike) -> tuple[float, ...]:
        try:
            q = np.asarray(joints, dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise UsageError(f"a configuration must be {self.dof} numbers: {err}") from None
        if q.shape != (self.dof,):
            raise UsageError(
                f"a configuration of {list(self.joint_names)} has shape ({self.dof},), "
                f"got {q.shape}"
            )
        lim = self.joint_limits
        if not np.all(np.isfinite(q)):
            raise UsageError(f"a configuration must be finite, got {q.tolist()}")
        low = q < lim[:, 0] - _LIMIT_TOLERANCE
        high = q > lim[:, 1] + _LIMIT_TOLERANCE
        if low.any() or high.any():
            k = int(np.flatnonzero(low | high)[0])
            raise UsageError(
                f"joint {self.joint_names[k]!r} = {q[k]:.6g} is outside its limits "
                f"[{lim[k, 0]:.6g}, {lim[k, 1]:.6g}]"
            )
        return tuple(float(v) for v in np.clip(q, lim[:, 0], lim[:, 1]))

    def in_collision(self, joints: npt.ArrayLike) -> bool:
        """Whether the robot at ``joints`` (shape ``(dof,)``) collides.

        Raises
        ------
        UsageError
            ``joints`` is not ``dof`` finite numbers within the joint limits.
        """
        q = self._configuration(joints)
        self.checks += 1
        pb = self._pb
        cid = self._cid
        robot = self._robot
        if self._applied != q:
            pb.resetJointStatesMultiDof(robot, self._arm, [[v] for v in q], physicsClientId=cid)
            self._applied = q
        pb.performCollisionDetection(physicsClientId=cid)
        padding = self.padding
        ignored = self._ignored
        for cp in pb.getContactPoints(bodyA=robot, physicsClientId=cid):
            if cp[8] >= 0.0:
                continue
            if cp[2] == robot or cp[2] not in ignored:
                return True
        if padding > 0.0:
            for body in self._obstacles:
                pts = pb.getClosestPoints(robot, body, padding, physicsClientId=cid)
                if any(p[8] < padding for p in pts):
                    return True
        return False

    def is_free(self, joints: npt.ArrayLike) -> bool:
        """``not in_collision(joints)``."""
        return not self.in_collision(joints)

    def _motion_end(self, joints: npt.ArrayLike) -> FloatArray:
        return np.asarray(self._configuration(joints))

    def close(self) -> None:
        """Disconnect the pybullet client (idempotent)."""
        if self._cid >= 0:
            self._pb.disconnect(physicsClientId=self._cid)
            self._cid = -1

    def __enter__(self) -> SceneChecker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return (
            f"SceneChecker({self.chain.base_link!r} → {self.chain.tip_link!r}, "
            f"{len(self.obstacle_names)} obstacles, ignore={list(self.ignore)}, "
            f"padding={self.padding}, step={self.step:.4f})"
        )
