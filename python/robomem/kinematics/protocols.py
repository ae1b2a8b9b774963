"""The protocols of a reachability solver and a collision checker, and MotionChecks.

A :class:`Reachability` solver says whether, and how, the robot reaches a tool pose; a
:class:`CollisionChecker` whether a joint configuration collides; :class:`MotionChecks`
adds the checks of motions and paths between configurations to one
(``docs/kinematics.md``, "The protocol").
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from robomem.errors import UsageError
from robomem.kinematics.arrays import FloatArray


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
