r"""Can the robot follow it? Reachability of Cartesian paths by inverse kinematics.

A learned motion is a path of tool poses in the robot's base frame. Before a robot is
asked to follow it, each pose must be *reachable*: some joint configuration within the
joint limits puts the tool there (and, optionally, is free of collisions).
:func:`validate_path` answers that for a whole path, with any solver of the
:class:`Reachability` protocol; :class:`SerialChain` is one, built from a URDF file.

The protocol
------------
A :class:`Reachability` solver has ``dof`` (the number of joints it solves for) and
``solve(position, orientation=None, seed=None)``, which returns a joint configuration
of shape ``(dof,)`` putting the tool at ``position`` (m, base frame) and, if given, at
``orientation`` (a quaternion ``(x, y, z, w)``), or None when it found none. ``seed`` is
the configuration to start from. A solver may also have
``solve_path(positions, orientations, seed)`` returning ``(joints (n, dof), reachable
(n,))``; :func:`validate_path` then uses it instead of calling ``solve`` point by point.
A :class:`CollisionChecker` has ``in_collision(joints) -> bool``; :class:`MotionChecks`
adds the checks of motions and paths between configurations to one.

Serial chains and damped least squares
--------------------------------------
:meth:`SerialChain.from_urdf` takes the joints on the path from a base link to a tip
link of a URDF file (revolute, continuous, prismatic and fixed joints; each with its
``origin`` ``xyz``/``rpy``, ``axis`` and ``limit``), and an optional constant tool offset
past the tip. Forward kinematics, the geometric Jacobian and inverse kinematics run in
Rust (``robomem._core.KinematicChain``; ``crates/robomem-core/src/kinematics.rs`` has the
details).

Inverse kinematics is by damped least squares (DLS). With the task error
:math:`e = [p^* - p(q);\ w\,\theta]`, where :math:`\theta` is the rotation vector of
:math:`R^* R(q)^\top` and :math:`w` the ``orientation_weight`` (metres per radian; the
orientation rows are left out for a position-only target), and the Jacobian :math:`J`
with its angular rows scaled by :math:`w` alike, each step is

.. math:: \Delta q = J^\top (J J^\top + \lambda^2 I)^{-1} e,

which stays bounded near singularities where the plain pseudo-inverse does not. The
damping :math:`\lambda` starts at ``damping`` and adapts (Levenberg--Marquardt): a step
that lowers :math:`|e|^2` is taken and :math:`\lambda` shrinks (to at least
``damping / 1000``, for fast final convergence), a step that does not is refused and
:math:`\lambda` grows. No joint moves more than 0.5 rad (or m) per step. A solution has
a position error of at most ``tolerance`` (m) and, with an orientation, an orientation
error of at most ``orientation_tolerance`` (rad); at most ``max_iter`` steps are taken
per attempt.

Joint limits
------------
After each step the configuration is clamped into the limits (continuous joints have
none). A joint at a limit whose step points outwards is frozen for that step and the
step is solved again for the other joints, so the rest of the chain makes up for it; it
is free again as soon as a step would move it back inside. If an attempt still ends
without a solution (stuck in a local minimum, or against the limits on the wrong side),
up to ``restarts`` more attempts start from configurations drawn uniformly within the
limits (seeded by ``rng_seed``: the results are deterministic). Solutions are always
within the limits.

Warm start
----------
:meth:`SerialChain.solve_path` solves the targets in order: the first from ``seed``,
each later one from the solution of the last target that was solved (the seed while
none was). Neighbouring targets close in space thus get configurations close in joint
space: the path stays on one branch of the inverse kinematics and each solve takes a
few steps. :func:`validate_path` warm-starts a plain ``solve`` the same way.

What "unreachable" means
------------------------
A point is unreachable when the solver found no configuration within the limits that
meets the tolerances from the warm start (and the restarts), or when the configuration
it found is in collision according to the ``collision`` checker. Points beyond the
chain's reach are unreachable; so, possibly, are reachable points that the local search
did not find (a point reachable only on another branch of the inverse kinematics than
the one the path follows). A path is *accepted* when at most ``max_unreachable`` of its
points (a fraction, 25 % by default) are unreachable; the unreachable points get joint
values interpolated linearly between their reachable neighbours, so that the path can
still be replayed.

>>> chain = SerialChain(
...     [
...         Joint("shoulder", "revolute", axis=(0, 0, 1), lower=-3.0, upper=3.0),
...         Joint("elbow", "revolute", xyz=(1, 0, 0), axis=(0, 0, 1), lower=-3.0, upper=3.0),
...     ],
...     tool_offset=(0.5, 0.0, 0.0),
... )
>>> position, _ = chain.fk([0.0, 0.0])
>>> position.round(3).tolist()
[1.5, 0.0, 0.0]
>>> check = validate_path([[1.0, 0.5, 0.0], [3.0, 0.0, 0.0], [0.0, 1.2, 0.0]], chain)
>>> check.reachable.tolist(), check.accepted
([True, False, True], False)
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Protocol, TypeAlias, TypedDict, cast, runtime_checkable

import numpy as np
import numpy.typing as npt
from lxml import etree

from robomem import _core
from robomem.errors import FormatError, InputError, SourceNotFoundError, UsageError

__all__ = [
    "CollisionChecker",
    "Joint",
    "JointKind",
    "MotionChecks",
    "PathCheck",
    "Reachability",
    "SerialChain",
    "validate_path",
]

FloatArray: TypeAlias = npt.NDArray[np.float64]
JointKind: TypeAlias = Literal["revolute", "continuous", "prismatic", "fixed"]
"""The joint types a :class:`SerialChain` supports."""

_KINDS: tuple[str, ...] = ("revolute", "continuous", "prismatic", "fixed")


@runtime_checkable
class Reachability(Protocol):
    """A solver that says whether, and how, the robot reaches a tool pose."""

    @property
    def dof(self) -> int:
        """The number of joints of a configuration."""
        ...

    def solve(
        self,
        position: npt.ArrayLike,
        orientation: npt.ArrayLike | None = None,
        seed: npt.ArrayLike | None = None,
    ) -> FloatArray | None:
        """A joint configuration ``(dof,)`` reaching the pose, or None.

        Parameters
        ----------
        position : array_like of shape (3,)
            Tool position in the base frame (m).
        orientation : array_like of shape (4,), optional
            Tool orientation, a quaternion ``(x, y, z, w)``; None for position only.
        seed : array_like of shape (dof,), optional
            The configuration to start the search from.
        """
        ...


@runtime_checkable
class CollisionChecker(Protocol):
    """Something that says whether a joint configuration collides."""

    def in_collision(self, joints: npt.ArrayLike) -> bool:
        """True when the robot at ``joints`` (shape ``(dof,)``) is in collision."""
        ...


class MotionChecks:
    """The motion and path checks of a collision checker, built on its ``in_collision``.

    A checker that has ``in_collision(joints)``, ``dof`` and ``step`` (the longest
    unchecked joint-space step of a motion, rad, Euclidean) gets :meth:`motion_free`,
    :meth:`free_prefix` and :meth:`path_free` from this class, checked as OMPL's
    discrete motion validator checks them for the planners. It may override
    ``_motion_end(joints)``, which turns each end of a motion into a flat float array
    (and may refuse it).
    """

    step: float

    @property
    def dof(self) -> int:
        """The number of joints of a configuration."""
        raise NotImplementedError

    def in_collision(self, joints: npt.ArrayLike) -> bool:
        """True when the robot at ``joints`` (shape ``(dof,)``) is in collision."""
        raise NotImplementedError

    def _motion_end(self, joints: npt.ArrayLike) -> FloatArray:
        return np.asarray(joints, dtype=np.float64).reshape(-1)

    def motion_free(self, a: npt.ArrayLike, b: npt.ArrayLike, *, include_end: bool = True) -> bool:
        """Whether the straight joint-space motion ``a → b`` is free, ``a`` itself unchecked.

        A motion of Euclidean length ``d`` is cut into ``n = ceil(d / step)`` equal parts
        and the ``n`` configurations after ``a``, at most :attr:`step` apart, are checked
        in order, ``b`` included unless ``include_end`` is false (``b`` is known to be
        free); the first collision ends the check.
        """
        qa = self._motion_end(a)
        qb = self._motion_end(b)
        n = max(1, math.ceil(float(np.linalg.norm(qb - qa)) / self.step))
        for k in range(1, n + 1 if include_end else n):
            q = qb if k == n else qa + (k / n) * (qb - qa)
            if self.in_collision(q):
                return False
        return True

    def free_prefix(self, path: npt.ArrayLike) -> int:
        """How many waypoints from the start a path keeps before its first collision.

        ``k`` means: the waypoints ``0 … k−1`` and the motions between them are free,
        and the motion into waypoint ``k`` (or waypoint 0 itself) is not; ``len(path)``
        when the whole path is free.

        Parameters
        ----------
        path : array_like of shape (n, dof)
            Waypoints joined by straight joint-space motions.

        Raises
        ------
        UsageError
            ``path`` is not a non-empty 2-D array.
        """
        qs = np.asarray(path, dtype=np.float64)
        if qs.ndim != 2 or qs.shape[0] == 0:
            raise UsageError(f"expected a path of shape (n_waypoints, {self.dof}), got {qs.shape}")
        if self.in_collision(qs[0]):
            return 0
        for k in range(1, qs.shape[0]):
            if not self.motion_free(qs[k - 1], qs[k]):
                return k
        return int(qs.shape[0])

    def path_free(self, path: npt.ArrayLike) -> bool:
        """Whether every waypoint and every motion between them is free (densely checked)."""
        qs = np.asarray(path, dtype=np.float64)
        return self.free_prefix(qs) == int(qs.shape[0])


@dataclass(frozen=True)
class Joint:
    """One joint of a serial chain, as URDF describes it.

    Attributes
    ----------
    name : str
        The joint's name.
    kind : {"revolute", "continuous", "prismatic", "fixed"}
        What it does: rotate about ``axis`` within limits, rotate without limits,
        translate along ``axis`` within limits, or nothing.
    xyz, rpy : tuple of 3 floats
        Its origin: the child frame in the parent frame at zero displacement,
        translation (m) and URDF roll-pitch-yaw (rad, about the fixed x, y, z axes).
    axis : tuple of 3 floats
        The axis in the joint frame (any non-zero length); unused for fixed joints.
    lower, upper : float
        Limits (rad, or m for prismatic joints); unused for continuous and fixed joints.
    """

    name: str
    kind: JointKind
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    lower: float = 0.0
    upper: float = 0.0


def _vector(value: npt.ArrayLike, size: int, what: str) -> FloatArray:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise UsageError(f"{what} must be {size} numbers: {err}") from None
    if array.shape != (size,):
        raise UsageError(f"{what} must have shape ({size},), got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise UsageError(f"{what} must be finite, got {array.tolist()}")
    return np.ascontiguousarray(array)


def _points(value: npt.ArrayLike, width: int, what: str, count: int | None = None) -> FloatArray:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise UsageError(f"{what} must be numbers: {err}") from None
    if array.ndim == 1 and array.shape[0] == width and count in (None, 1):
        array = array.reshape(1, width)
    if array.ndim != 2 or array.shape[1] != width:
        raise UsageError(f"{what} must have shape (n, {width}), got {array.shape}")
    if count is not None and array.shape[0] != count:
        raise UsageError(f"{what}: {array.shape[0]} rows for {count} points")
    if not np.all(np.isfinite(array)):
        row = int(np.flatnonzero(~np.all(np.isfinite(array), axis=1))[0])
        raise UsageError(f"{what}[{row}] must be finite, got {array[row].tolist()}")
    return np.ascontiguousarray(array)


def _tool_offset(value: npt.ArrayLike | None) -> FloatArray:
    if value is None:
        return np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    array = np.asarray(value, dtype=np.float64)
    if array.shape == (3,):
        array = np.concatenate([array, [0.0, 0.0, 0.0, 1.0]])
    if array.shape != (7,):
        raise UsageError(
            f"tool_offset must be (x, y, z) or (x, y, z, qx, qy, qz, qw), got shape {array.shape}"
        )
    if not np.all(np.isfinite(array)) or np.linalg.norm(array[3:]) < 1e-9:
        raise UsageError(f"tool_offset must be finite with a non-zero quaternion: {array}")
    return array


class SerialChain:
    """A serial kinematic chain from a base link to a tip link (and a tool offset).

    Implements :class:`Reachability`, with ``solve_path`` for whole paths. Build it from
    a URDF file with :meth:`from_urdf`, or from :class:`Joint` values (base to tip).

    Parameters
    ----------
    joints : sequence of Joint
        The joints from the base to the tip, movable and fixed.
    tool_offset : array_like of shape (3,) or (7,), optional
        The tool frame in the tip frame: ``(x, y, z)`` or ``(x, y, z, qx, qy, qz, qw)``.
    base_link, tip_link : str
        Names of the base and tip frames, for messages.

    Raises
    ------
    UsageError
        An unknown joint kind, a zero axis, limits with ``lower > upper`` or not finite,
        a bad tool offset, or no movable joint.
    """

    def __init__(
        self,
        joints: Sequence[Joint],
        *,
        tool_offset: npt.ArrayLike | None = None,
        base_link: str = "base",
        tip_link: str = "tip",
    ) -> None:
        joints = tuple(joints)
        for j in joints:
            if j.kind not in _KINDS:
                raise UsageError(
                    f"joint {j.name!r}: kind must be one of {', '.join(_KINDS)}, got {j.kind!r}"
                )
        if not any(j.kind != "fixed" for j in joints):
            raise UsageError(f"no movable joint between {base_link!r} and {tip_link!r}")
        n = len(joints)
        try:
            origins = np.array([[*j.xyz, *j.rpy] for j in joints], dtype=np.float64).reshape(n, 6)
            axes = np.array([j.axis for j in joints], dtype=np.float64).reshape(n, 3)
            limits = np.array([[j.lower, j.upper] for j in joints], dtype=np.float64).reshape(n, 2)
        except (TypeError, ValueError) as err:
            raise UsageError(f"joints: xyz, rpy and axis must be 3 numbers each: {err}") from None
        self._core = _core.KinematicChain(
            [j.name for j in joints],
            [j.kind for j in joints],
            origins,
            axes,
            limits,
            _tool_offset(tool_offset),
        )
        self._joints = joints
        self._base_link = base_link
        self._tip_link = tip_link
        # The triangle inequality over the chain's rigid offsets (rotations keep lengths):
        # no configuration puts the tool farther from the base's origin than this.
        prismatic = sum(
            float(max(abs(j.lower), abs(j.upper))) for j in joints if j.kind == "prismatic"
        )
        offsets = sum(float(np.linalg.norm(j.xyz)) for j in joints)
        self._reach = offsets + prismatic + float(np.linalg.norm(_tool_offset(tool_offset)[:3]))
        self._lower = self._core.lower
        self._upper = self._core.upper
        self._lower.setflags(write=False)
        self._upper.setflags(write=False)
        self._names = tuple(self._core.joint_names)

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        base_link: str,
        tip_link: str,
        *,
        tool_offset: npt.ArrayLike | None = None,
    ) -> SerialChain:
        """The chain of the joints from ``base_link`` to ``tip_link`` in a URDF file.

        The file is read as data (lxml, no entities, no network): only ``<link>`` and
        ``<joint>`` elements (their ``type``, ``parent``, ``child``, ``origin``, ``axis``,
        ``limit`` and ``mimic``) are looked at; meshes, inertia and the rest are ignored.

        Parameters
        ----------
        path : str or Path
            The URDF file.
        base_link : str
            The link the chain starts at: poses are in its frame.
        tip_link : str
            The link the chain ends at; it must lie below ``base_link`` in the tree.
        tool_offset : array_like of shape (3,) or (7,), optional
            The tool frame in the tip frame: ``(x, y, z)`` or
            ``(x, y, z, qx, qy, qz, qw)``.

        Returns
        -------
        SerialChain

        Raises
        ------
        SourceNotFoundError
            No such file.
        FormatError
            Malformed XML, no ``<robot>`` root, a joint or link without a name, a joint
            naming links that do not exist, a link that is the child of two joints, or,
            on the chain, a joint of an unsupported type (``floating``, ``planar``), a
            mimic joint, a missing ``<limit>`` on a revolute or prismatic joint, a
            non-numeric or zero axis, or limits with ``lower > upper``. The error names
            the file and the element.
        UsageError
            ``base_link`` or ``tip_link`` is not a link of the file, or ``tip_link`` is
            not below ``base_link`` (the links between them are not a serial chain), or
            no joint between them moves.
        """
        file = Path(path)
        source = str(file)
        urdf = _Urdf.parse(file)
        for role, link in (("base_link", base_link), ("tip_link", tip_link)):
            if link not in urdf.links:
                known = ", ".join(sorted(urdf.links))
                raise UsageError(f"{source}: no link {link!r} ({role}); the links are: {known}")
        if base_link == tip_link:
            raise UsageError(f"{source}: base_link and tip_link are the same link {base_link!r}")
        chain: list[etree._Element] = []
        link = tip_link
        while link != base_link:
            element = urdf.parent_joint.get(link)
            if element is None:
                raise UsageError(
                    f"{source}: {tip_link!r} is not below {base_link!r} in the link tree, so "
                    f"the links between them are not a serial chain (going up from "
                    f"{tip_link!r}, the tree ends at {link!r})"
                )
            chain.append(element)
            link = _link_of(element, "parent", source)
            if len(chain) > len(urdf.parent_joint):
                raise FormatError("the joints form a loop", source=source, location=_where(element))
        joints = [_joint(element, source) for element in reversed(chain)]
        if not any(j.kind != "fixed" for j in joints):
            raise UsageError(f"{source}: no movable joint between {base_link!r} and {tip_link!r}")
        return cls(joints, tool_offset=tool_offset, base_link=base_link, tip_link=tip_link)

    @property
    def dof(self) -> int:
        """The number of movable joints."""
        return len(self._names)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The movable joints, base to tip."""
        return self._names

    @property
    def joints(self) -> tuple[Joint, ...]:
        """Every joint from the base to the tip, fixed ones included."""
        return self._joints

    @property
    def lower(self) -> FloatArray:
        """Lower joint limits, shape ``(dof,)``; ``-inf`` for continuous joints."""
        return self._lower

    @property
    def upper(self) -> FloatArray:
        """Upper joint limits, shape ``(dof,)``; ``inf`` for continuous joints."""
        return self._upper

    @property
    def reach(self) -> float:
        """An upper bound (m) on the tool's distance from the base frame's origin: the
        lengths of the joints' origin offsets, the prismatic joints' longest travel and
        the tool offset, summed. A goal farther than this is out of reach."""
        return self._reach

    @property
    def base_link(self) -> str:
        """The frame poses are given in."""
        return self._base_link

    @property
    def tip_link(self) -> str:
        """The link the chain ends at (the tool offset is past it)."""
        return self._tip_link

    def _joints_vector(self, joints: npt.ArrayLike, what: str = "joints") -> FloatArray:
        return _vector(joints, self.dof, what)

    def _seed(self, seed: npt.ArrayLike | None) -> FloatArray:
        if seed is None:
            middle = np.zeros(self.dof)
            limited = np.isfinite(self._lower)
            middle[limited] = (self._lower[limited] + self._upper[limited]) / 2
            return middle
        return self._joints_vector(seed, "seed")

    def fk(self, joints: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The tool pose at a configuration.

        Parameters
        ----------
        joints : array_like of shape (dof,)

        Returns
        -------
        position : ndarray of shape (3,)
            In the base frame (m).
        orientation : ndarray of shape (4,)
            Unit quaternion ``(x, y, z, w)``.
        """
        pose = self._core.fk(self._joints_vector(joints))
        return pose[:3].copy(), pose[3:].copy()

    def jacobian(self, joints: npt.ArrayLike) -> FloatArray:
        """The geometric Jacobian at a configuration, shape ``(6, dof)``.

        Rows 0--2 map joint velocities to the tool's linear velocity, rows 3--5 to its
        angular velocity, both in the base frame.
        """
        return self._core.jacobian(self._joints_vector(joints))

    def solve(
        self,
        position: npt.ArrayLike,
        orientation: npt.ArrayLike | None = None,
        seed: npt.ArrayLike | None = None,
        *,
        tolerance: float = 1e-4,
        orientation_tolerance: float = 1e-3,
        orientation_weight: float = 0.5,
        damping: float = 1e-2,
        max_iter: int = 100,
        restarts: int = 10,
        rng_seed: int = 0,
    ) -> FloatArray | None:
        """A configuration within the limits putting the tool at a pose, or None.

        Parameters
        ----------
        position : array_like of shape (3,)
            Tool position in the base frame (m).
        orientation : array_like of shape (4,), optional
            Tool orientation ``(x, y, z, w)`` (normalised here); None for position only.
        seed : array_like of shape (dof,), optional
            Where the search starts (clamped into the limits); default: the middle of
            the limits (0 for continuous joints).
        tolerance : float
            Largest position error of a solution (m).
        orientation_tolerance : float
            Largest orientation error of a solution (rad).
        orientation_weight : float
            Metres per radian of orientation error in the least-squares task.
        damping : float
            The damping λ of the least-squares step (m), > 0.
        max_iter : int
            Steps per attempt.
        restarts : int
            Attempts from random configurations after the seeded one fails.
        rng_seed : int
            Seed of the restarts.

        Returns
        -------
        ndarray of shape (dof,) or None
            None when no attempt met the tolerances.
        """
        target_o = None if orientation is None else _vector(orientation, 4, "orientation")
        q, ok, _, _, _ = self._core.solve(
            _vector(position, 3, "position"),
            target_o,
            self._seed(seed),
            **_settings(
                tolerance,
                orientation_tolerance,
                orientation_weight,
                damping,
                max_iter,
                restarts,
                rng_seed,
            ),
        )
        return q if ok else None

    def solve_path(
        self,
        positions: npt.ArrayLike,
        orientations: npt.ArrayLike | None = None,
        seed: npt.ArrayLike | None = None,
        *,
        tolerance: float = 1e-4,
        orientation_tolerance: float = 1e-3,
        orientation_weight: float = 0.5,
        damping: float = 1e-2,
        max_iter: int = 100,
        restarts: int = 10,
        rng_seed: int = 0,
    ) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
        """Solve a path of targets in order, each warm-started from the previous solution.

        The first target starts from ``seed``; each later one from the solution of the
        last target that was solved (see the module documentation). The GIL is released
        while the path is solved.

        Parameters
        ----------
        positions : array_like of shape (n, 3)
            Tool positions in the base frame (m).
        orientations : array_like of shape (n, 4), optional
            Tool orientations ``(x, y, z, w)``; None for positions only.
        seed : array_like of shape (dof,), optional
            Where the first search starts; default: the middle of the limits.
        tolerance, orientation_tolerance, orientation_weight, damping, max_iter, restarts, rng_seed
            As for :meth:`solve`.

        Returns
        -------
        joints : ndarray of shape (n, dof)
            A configuration per target, within the limits; for a target not solved, the
            closest the search came.
        success : ndarray of bool, shape (n,)
            Whether each target was solved within the tolerances.
        """
        p = _points(positions, 3, "positions")
        o = None if orientations is None else _points(orientations, 4, "orientations", len(p))
        if o is not None and np.any(np.linalg.norm(o, axis=1) < 1e-9):
            row = int(np.flatnonzero(np.linalg.norm(o, axis=1) < 1e-9)[0])
            raise UsageError(f"orientations[{row}] is a zero quaternion")
        joints, ok, _, _ = self._core.solve_path(
            p,
            o,
            self._seed(seed),
            **_settings(
                tolerance,
                orientation_tolerance,
                orientation_weight,
                damping,
                max_iter,
                restarts,
                rng_seed,
            ),
        )
        return joints, ok

    def __repr__(self) -> str:
        return (
            f"SerialChain({self._base_link!r} -> {self._tip_link!r}, dof={self.dof}, "
            f"joints={list(self._names)})"
        )


class _IkSettings(TypedDict):
    tolerance: float
    orientation_tolerance: float
    orientation_weight: float
    damping: float
    max_iter: int
    restarts: int
    rng_seed: int


def _settings(
    tolerance: float,
    orientation_tolerance: float,
    orientation_weight: float,
    damping: float,
    max_iter: int,
    restarts: int,
    rng_seed: int,
) -> _IkSettings:
    for name, value in (
        ("tolerance", tolerance),
        ("orientation_tolerance", orientation_tolerance),
        ("orientation_weight", orientation_weight),
        ("damping", damping),
    ):
        if not (math.isfinite(value) and value > 0):
            raise UsageError(f"{name} must be finite and > 0, got {value}")
    for name, count in (("max_iter", max_iter), ("restarts", restarts), ("rng_seed", rng_seed)):
        if isinstance(count, bool) or not isinstance(count, int | np.integer) or count < 0:
            raise UsageError(f"{name} must be an integer >= 0, got {count!r}")
    return {
        "tolerance": float(tolerance),
        "orientation_tolerance": float(orientation_tolerance),
        "orientation_weight": float(orientation_weight),
        "damping": float(damping),
        "max_iter": int(max_iter),
        "restarts": int(restarts),
        "rng_seed": int(rng_seed),
    }


# --- URDF -----------------------------------------------------------------------------


def _line(element: etree._Element) -> int | None:
    # lxml-stubs leave sourceline untyped.
    return cast("int | None", element.sourceline)


def _where(element: etree._Element) -> str:
    """``line 12, <joint name="x">``: where an element is, for messages."""
    tag = element.tag if isinstance(element.tag, str) else "?"
    name = element.get("name")
    described = f'<{tag} name="{name}">' if name is not None else f"<{tag}>"
    line = _line(element)
    return f"line {line}, {described}" if line else described


def _attribute(element: etree._Element, name: str, source: str) -> str:
    value = element.get(name)
    if value is None or not value.strip():
        raise FormatError(
            f"<{element.tag}> has no {name!r} attribute", source=source, location=_where(element)
        )
    return value.strip()


def _link_of(joint: etree._Element, role: str, source: str) -> str:
    """The ``link`` of a joint's ``<parent>`` or ``<child>`` element."""
    element = joint.find(role)
    value = None if element is None else element.get("link")
    if value is None or not value.strip():
        raise FormatError(
            f'the joint has no <{role} link="..."/>', source=source, location=_where(joint)
        )
    return value.strip()


def _floats(
    element: etree._Element | None,
    name: str,
    default: tuple[float, float, float],
    joint: etree._Element,
    source: str,
) -> tuple[float, float, float]:
    if element is None:
        return default
    text = element.get(name)
    if text is None:
        return default
    parts = text.split()
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise FormatError(
            f"<{element.tag} {name}> must be 3 finite numbers, got {text!r}",
            source=source,
            location=_where(joint),
        )
    return values[0], values[1], values[2]


def _limit(element: etree._Element, name: str, joint: etree._Element, source: str) -> float:
    text = element.get(name)
    if text is None:
        return 0.0  # the URDF default
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise FormatError(
            f"<limit {name}> must be a finite number, got {text!r}",
            source=source,
            location=_where(joint),
        )
    return value


def _joint(element: etree._Element, source: str) -> Joint:
    """The :class:`Joint` of a ``<joint>`` element on the chain."""
    name = element.get("name", "")
    kind = element.get("type", "")
    where = _where(element)
    if kind not in _KINDS:
        raise FormatError(
            f"joint type {kind!r} is not supported on a serial chain "
            f"(supported: {', '.join(_KINDS)})",
            source=source,
            location=where,
        )
    if element.find("mimic") is not None:
        raise FormatError(
            "mimic joints are not supported on a serial chain", source=source, location=where
        )
    origin = element.find("origin")
    xyz = _floats(origin, "xyz", (0.0, 0.0, 0.0), element, source)
    rpy = _floats(origin, "rpy", (0.0, 0.0, 0.0), element, source)
    axis = _floats(element.find("axis"), "xyz", (1.0, 0.0, 0.0), element, source)
    lower = upper = 0.0
    if kind != "fixed" and math.sqrt(sum(a * a for a in axis)) < 1e-9:
        raise FormatError(
            f"the axis of a {kind} joint must not be zero, got {axis}",
            source=source,
            location=where,
        )
    if kind in ("revolute", "prismatic"):
        limit = element.find("limit")
        if limit is None:
            raise FormatError(
                f"a {kind} joint needs a <limit> element", source=source, location=where
            )
        lower = _limit(limit, "lower", element, source)
        upper = _limit(limit, "upper", element, source)
        if lower > upper:
            raise FormatError(
                f"<limit> lower {lower} is above upper {upper}", source=source, location=where
            )
    return Joint(name, cast(JointKind, kind), xyz, rpy, axis, lower, upper)


@dataclass
class _Urdf:
    links: set[str]
    parent_joint: dict[str, etree._Element]
    """Child link → the joint above it."""

    @classmethod
    def parse(cls, file: Path) -> _Urdf:
        source = str(file)
        if not file.exists():
            raise SourceNotFoundError("no such file", source=source)
        if not file.is_file():
            raise InputError("not a file", source=source)
        parser = etree.XMLParser(
            resolve_entities=False,
            no_network=True,
            load_dtd=False,
            huge_tree=False,
            remove_comments=True,
            remove_pis=True,
        )
        try:
            root = etree.parse(source, parser).getroot()
        except etree.XMLSyntaxError as err:
            line = err.lineno if err.lineno else None
            message = err.msg if getattr(err, "msg", None) else str(err)
            raise FormatError(
                f"malformed XML: {message}",
                source=source,
                location=f"line {line}" if line else None,
            ) from None
        except OSError as err:
            raise InputError(f"cannot read: {err}", source=source) from None
        if root.tag != "robot":
            raise FormatError(
                f"expected a URDF <robot> root element, found <{root.tag}>",
                source=source,
                location=_where(root),
            )
        links: set[str] = set()
        for link in root.iterfind("link"):
            links.add(_attribute(link, "name", source))
        parent_joint: dict[str, etree._Element] = {}
        names: set[str] = set()
        for joint in root.iterfind("joint"):
            name = _attribute(joint, "name", source)
            if name in names:
                raise FormatError(
                    f"a second joint named {name!r}", source=source, location=_where(joint)
                )
            names.add(name)
            parent = _link_of(joint, "parent", source)
            child = _link_of(joint, "child", source)
            for role, link_name in (("parent", parent), ("child", child)):
                if link_name not in links:
                    raise FormatError(
                        f"the {role} link {link_name!r} is not defined by a <link>",
                        source=source,
                        location=_where(joint),
                    )
            if child in parent_joint:
                first = parent_joint[child].get("name")
                raise FormatError(
                    f"link {child!r} is the child of two joints ({first!r} and {name!r}): "
                    "the links do not form a tree",
                    source=source,
                    location=_where(joint),
                )
            parent_joint[child] = joint
        return cls(links, parent_joint)


# --- validation -----------------------------------------------------------------------


@dataclass(frozen=True)
class PathCheck:
    """What :func:`validate_path` found.

    Attributes
    ----------
    joints : ndarray of shape (n, dof)
        A configuration per point. Unreachable points are filled by linear
        interpolation (in the point index) between the nearest reachable points before
        and after them, and held at the first / last reachable configuration at the
        ends of the path; all NaN when no point is reachable.
    reachable : ndarray of bool, shape (n,)
        Whether each point was solved, and its configuration is free of collisions.
    unreachable_fraction : float
        The fraction of points not reachable, in ``[0, 1]``.
    accepted : bool
        ``unreachable_fraction <= max_unreachable``.
    seconds : float
        Wall-clock time of the validation (solving and collision checks).
    in_collision : int
        Points whose configuration was in collision (counted as unreachable too).
    """

    joints: FloatArray
    reachable: npt.NDArray[np.bool_]
    unreachable_fraction: float
    accepted: bool
    seconds: float
    in_collision: int


def validate_path(
    positions: npt.ArrayLike,
    solver: Reachability,
    *,
    orientations: npt.ArrayLike | None = None,
    seed: npt.ArrayLike | None = None,
    max_unreachable: float = 0.25,
    collision: CollisionChecker | None = None,
) -> PathCheck:
    """Check whether a robot can follow a Cartesian path.

    Parameters
    ----------
    positions : array_like of shape (n, 3)
        Tool positions in the solver's base frame (m), in path order.
    solver : Reachability
        The inverse kinematics. If it has a ``solve_path`` method, it is called once as
        ``solver.solve_path(positions, orientations, seed)`` and must return
        ``(joints (n, dof), reachable (n,))``; otherwise ``solver.solve`` is called point
        by point, each warm-started (``seed=``) from the last solution found (the first
        from ``seed``).
    orientations : array_like of shape (n, 4), optional
        Tool orientations ``(x, y, z, w)``; None checks positions only.
    seed : array_like of shape (dof,), optional
        The configuration to start the first point from.
    max_unreachable : float
        The largest fraction of unreachable points of an accepted path, in ``[0, 1]``.
    collision : CollisionChecker, optional
        When given, every configuration found is checked; those in collision count as
        unreachable.

    Returns
    -------
    PathCheck

    Raises
    ------
    UsageError
        Bad shapes or values, ``max_unreachable`` out of ``[0, 1]``, an empty path, or
        a solver returning configurations of the wrong shape.
    """
    start = time.perf_counter()
    p = _points(positions, 3, "positions")
    n = len(p)
    if n == 0:
        raise UsageError("positions: an empty path")
    o = None if orientations is None else _points(orientations, 4, "orientations", n)
    if not (isinstance(max_unreachable, int | float) and 0.0 <= max_unreachable <= 1.0):
        raise UsageError(f"max_unreachable must be in [0, 1], got {max_unreachable!r}")
    dof = int(solver.dof)
    seed_q = None if seed is None else _vector(seed, dof, "seed")

    solve_path = getattr(solver, "solve_path", None)
    if callable(solve_path):
        raw_joints, raw_ok = solve_path(p, o, seed_q)
        joints = np.array(raw_joints, dtype=np.float64)
        reachable = np.array(raw_ok, dtype=bool)
        if joints.shape != (n, dof) or reachable.shape != (n,):
            raise UsageError(
                f"solver.solve_path returned joints of shape {joints.shape} and reachable "
                f"of shape {reachable.shape}, want ({n}, {dof}) and ({n},)"
            )
    else:
        joints = np.full((n, dof), np.nan)
        reachable = np.zeros(n, dtype=bool)
        warm: FloatArray | None = seed_q
        for k in range(n):
            q = solver.solve(p[k], None if o is None else o[k], warm)
            if q is None:
                continue
            found = np.asarray(q, dtype=np.float64)
            if found.shape != (dof,):
                raise UsageError(
                    f"solver.solve returned shape {found.shape} at point {k}, want ({dof},)"
                )
            joints[k] = found
            reachable[k] = True
            warm = found

    collided = 0
    if collision is not None:
        for k in np.flatnonzero(reachable).tolist():
            if collision.in_collision(joints[k]):
                reachable[k] = False
                collided += 1

    filled = _interpolate(joints, reachable)
    fraction = float(n - int(np.count_nonzero(reachable))) / n
    return PathCheck(
        joints=filled,
        reachable=reachable,
        unreachable_fraction=fraction,
        accepted=fraction <= max_unreachable,
        seconds=time.perf_counter() - start,
        in_collision=collided,
    )


def _interpolate(joints: FloatArray, reachable: npt.NDArray[np.bool_]) -> FloatArray:
    """Fill the unreachable rows linearly between reachable ones, held at the ends."""
    out = np.array(joints, dtype=np.float64)
    known = np.flatnonzero(reachable)
    if len(known) == 0:
        out[:] = np.nan
        return out
    index = np.arange(len(out), dtype=np.float64)
    for d in range(out.shape[1]):
        out[:, d] = np.interp(index, known.astype(np.float64), joints[known, d])
    return out
