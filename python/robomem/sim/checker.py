"""The simulator's collision checks as a :class:`robomem.kinematics.CollisionChecker`.

:class:`WorldChecker` answers ``in_collision(joints)`` for a :class:`~robomem.sim.World`
with a fixed finger opening and a fixed set of ignored bodies: exactly
:meth:`World.in_collision` (self-collision, the table, the obstacles, the objects; a
configuration outside the joint limits counts as a collision). The OMPL planners of
:mod:`robomem.sim.planning` check their states through it too, so that a path found by
:func:`robomem.recall.recall` and a planned one are judged by one and the same function.

Between configurations it checks motions as OMPL's discrete motion validator does for
the planners: a straight joint-space segment ``a → b`` of Euclidean length ``d`` is
split into ``n = ceil(d / step)`` equal parts and the ``n`` configurations after ``a``
(``b`` included) are checked, where ``step`` is :data:`VALIDITY_RESOLUTION` (0.5 %) of
the diagonal of the joint-limit box (about 0.065 rad for the Panda).

>>> import numpy as np
>>> from robomem.kinematics import CollisionChecker
>>> from robomem.sim import HOME_CONFIGURATION, World, make_scene
>>> with World(make_scene("open", np.random.default_rng(0))) as world:
...     checker = WorldChecker(world)
...     home = np.array(HOME_CONFIGURATION)
...     (isinstance(checker, CollisionChecker), checker.in_collision(home),
...      checker.path_free([home, home + 0.2]))
(True, False, True)
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
import numpy.typing as npt

from robomem.errors import UsageError
from robomem.kinematics import MotionChecks
from robomem.sim.world import World

__all__ = ["VALIDITY_RESOLUTION", "WorldChecker"]

FloatArray = npt.NDArray[np.float64]

#: The longest unchecked joint-space step, as a fraction of the diagonal of the box of
#: the joint limits (the planners' ``setStateValidityCheckingResolution``).
VALIDITY_RESOLUTION = 0.005


class WorldChecker(MotionChecks):
    """Collision checks of arm configurations in a simulated world.

    Parameters
    ----------
    world : World
        The world to check in; its current configuration is not changed.
    fingers : float
        Finger opening (m per finger) assumed for every configuration.
    ignore : iterable of str
        Bodies (objects, obstacles or ``"table"``) never checked.
    resolution : float
        The longest unchecked step of a motion, as a fraction of the diagonal of the box
        of the joint limits, in (0, 1].

    Attributes
    ----------
    checks : int
        Configurations checked so far (every call of :meth:`in_collision`, also those
        made by the motion checks); reset it freely.
    """

    def __init__(
        self,
        world: World,
        *,
        fingers: float = 0.04,
        ignore: Iterable[str] = (),
        resolution: float = VALIDITY_RESOLUTION,
    ) -> None:
        if not (math.isfinite(resolution) and 0.0 < resolution <= 1.0):
            raise UsageError(f"resolution must be in (0, 1], got {resolution}")
        self.world = world
        self.fingers = float(fingers)
        self.ignore = tuple(ignore)
        limits = world.joint_limits
        self.step = float(resolution * np.linalg.norm(limits[:, 1] - limits[:, 0]))
        """The longest unchecked joint-space step of a motion (rad, Euclidean)."""
        self.checks = 0

    @property
    def dof(self) -> int:
        """The number of joints of a configuration (the arm's: 7)."""
        return len(self.world.arm_joints)

    def in_collision(self, joints: npt.ArrayLike) -> bool:
        """True when the arm at ``joints`` (shape (7,), rad) collides or is out of limits."""
        self.checks += 1
        return self.world.in_collision(joints, self.fingers, ignore=self.ignore)

    def __repr__(self) -> str:
        return (
            f"WorldChecker({self.world!r}, fingers={self.fingers}, ignore={list(self.ignore)}, "
            f"step={self.step:.4f})"
        )
