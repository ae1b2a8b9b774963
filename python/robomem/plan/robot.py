"""A URDF arm in a scene, ready to plan for: what ``robomem plan``, the service's
``POST /v1/plan`` and the ROS node's joint trajectories build their planners from.

:class:`PlanningRobot` holds what is loaded once (the kinematic chain, the collision
checker of the scene, the joint limits that time a path) and makes a
:class:`~robomem.plan.memory.MemoryPlanner` on a knowledge base from them, with OMPL's
RRTConnect as the fallback where memory falls short.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence, Sized
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from robomem.errors import UsageError

if TYPE_CHECKING:
    from robomem.kb import MotionKB
    from robomem.kinematics import SerialChain
    from robomem.plan.memory import Fallback, MemoryPlanner
    from robomem.plan.scene import Scene, SceneChecker
    from robomem.plan.timing import JointLimits

__all__ = ["FallbackName", "PlanningRobot", "parse_fixed_joints", "plan_record"]

FallbackName = Literal["rrtconnect", "none"]


@dataclass
class PlanningRobot:
    """The arm from ``chain.base_link`` to its tip link among a scene's obstacles.

    Attributes
    ----------
    chain : SerialChain
        IK of goals, FK of starts.
    checker : SceneChecker
        Collision checks of configurations and joint motions.
    limits : JointLimits or None
        With them, plans are post-processed into timed trajectories.
    """

    chain: SerialChain
    checker: SceneChecker
    limits: JointLimits | None

    @classmethod
    def from_urdf(
        cls,
        urdf: str | Path,
        base_link: str,
        tip_link: str,
        scene: Scene | str | Path,
        *,
        fixed_joints: Mapping[str, float] | None = None,
        padding: float = 0.0,
        timing: bool = True,
        max_acceleration: float | None = None,
    ) -> PlanningRobot:
        """Load the chain, the scene's checker and, with ``timing``, the URDF's limits.

        Raises
        ------
        UsageError
            pybullet is not installed (the ``sim`` extra).
        UsageError, SourceNotFoundError, FormatError
            As :class:`~robomem.kinematics.SerialChain`, :class:`SceneChecker` and
            :meth:`JointLimits.from_urdf <robomem.plan.timing.JointLimits.from_urdf>` raise
            them (limits are read first: a robot that cannot be timed fails before the
            scene is loaded).
        """
        from robomem.kinematics import SerialChain
        from robomem.plan.scene import SceneChecker
        from robomem.plan.timing import JointLimits

        try:
            import pybullet  # noqa: F401
        except ImportError:
            raise UsageError(
                "plans check collisions with pybullet: pip install 'robomem[sim]'"
            ) from None
        chain = SerialChain.from_urdf(urdf, base_link, tip_link)
        limits = (
            JointLimits.from_urdf(urdf, base_link, tip_link, acceleration=max_acceleration)
            if timing
            else None
        )
        checker = SceneChecker(
            urdf, base_link, tip_link, scene, fixed_joints=fixed_joints, padding=padding
        )
        return cls(chain, checker, limits)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The chain's movable joints, the order of a configuration."""
        return tuple(self.checker.joint_names)

    def check_start(self, start_joints: Sized, what: str = "start_joints") -> None:
        """Raise UsageError unless ``start_joints`` has one value a joint of the chain."""
        n, width = len(self.chain.lower), len(start_joints)
        if width != n:
            raise UsageError(
                f"{what} gives {width} values; the chain {self.chain.base_link} → "
                f"{self.chain.tip_link} has {n} joints"
            )

    def fallback(self, name: FallbackName, *, time_limit: float = 5.0) -> Fallback | None:
        """OMPL's RRTConnect (``"rrtconnect"``) on the checker, or None (``"none"``).

        Raises
        ------
        UsageError
            ``"rrtconnect"`` without OMPL installed (the ``sim`` extra).
        """
        from robomem.plan.memory import ompl_fallback

        if name == "none":
            return None
        if name != "rrtconnect":
            raise UsageError(f"fallback {name!r}: expected 'rrtconnect' or 'none'")
        try:
            import ompl  # noqa: F401
        except ImportError:
            raise UsageError(
                "the fallback 'rrtconnect' needs OMPL: pip install 'robomem[sim]', or use "
                "the fallback 'none'"
            ) from None
        chain = self.chain
        return ompl_fallback(chain.lower, chain.upper, self.checker, time_limit=time_limit)

    def planner(
        self,
        kb: MotionKB,
        *,
        fallback: FallbackName = "rrtconnect",
        time_limit: float = 5.0,
        workcell: str | None = None,
        robot: str = "",
    ) -> MemoryPlanner:
        """A memory planner on ``kb`` for this arm (:class:`MemoryPlanner`'s arguments)."""
        from robomem.plan.memory import MemoryPlanner

        return MemoryPlanner(
            kb,
            self.chain,
            self.checker,
            fallback=self.fallback(fallback, time_limit=time_limit),
            workcell=workcell,
            robot=robot,
            limits=self.limits,
        )

    def close(self) -> None:
        """Let go of the checker's simulator (idempotent)."""
        self.checker.close()


def parse_fixed_joints(items: Iterable[str], what: str = "--fixed-joint") -> dict[str, float]:
    """``NAME=VALUE`` items (joints off the chain held at a value) as a mapping.

    Raises
    ------
    UsageError
        An item that is not a name, ``=`` and a finite number.
    """
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            number = float(value)
        except ValueError:
            number = math.nan
        if not sep or not name.strip() or not math.isfinite(number):
            raise UsageError(f"{what} {item!r}: expected NAME=VALUE, e.g. panda_finger_joint1=0.04")
        out[name.strip()] = number
    return out


def plan_record(found: Any, joint_names: Sequence[str], kept: int | None) -> dict[str, Any]:
    """What ``robomem plan --json`` prints of a PlanResult (and ``POST /v1/plan`` answers)."""
    import numpy as np

    path = None if found.path is None else np.asarray(found.path)
    return {
        "source": found.source,
        "how": found.how,
        "tried": found.tried,
        "seconds": found.seconds,
        "stages": found.stages,
        "joints": list(joint_names),
        "path": None if path is None else path.tolist(),
        "trajectory": None
        if found.trajectory is None
        else {
            "times": found.trajectory.times.tolist(),
            "positions": found.trajectory.positions.tolist(),
            "velocities": found.trajectory.velocities.tolist(),
            "accelerations": found.trajectory.accelerations.tolist(),
            "duration": found.trajectory.duration,
            "interpolation": found.trajectory.interpolation,
        },
        "remembered": kept,
    }
