"""One joint of a serial chain, as URDF describes it, and the joint kinds supported."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, TypeAlias

JointKind: TypeAlias = Literal["revolute", "continuous", "prismatic", "fixed"]
"""The joint types a :class:`SerialChain` supports."""

_KINDS: tuple[str, ...] = ("revolute", "continuous", "prismatic", "fixed")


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
