"""A serial kinematic chain (the Rust ``KinematicChain``): FK, the Jacobian and IK.

:class:`SerialChain` takes its joints from a URDF file (:meth:`SerialChain.from_urdf`)
or from :class:`Joint` values; forward kinematics, the geometric Jacobian and inverse
kinematics (damped least squares within the joint limits, restarts, warm-started paths)
run in Rust. The method and its settings are described in ``docs/kinematics.md``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TypedDict

import numpy as np
import numpy.typing as npt
from lxml import etree

from robomem import _core
from robomem.errors import FormatError, UsageError
from robomem.kinematics.arrays import FloatArray, _points, _vector
from robomem.kinematics.joint import _KINDS, Joint
from robomem.kinematics.urdf import _joint, _link_of, _Urdf, _where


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
