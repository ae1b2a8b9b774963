"""Joint limits: :class:`JointLimits` (from a URDF, accelerations from the datasheet)."""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from robomem.errors import FormatError, UsageError

FloatArray = npt.NDArray[np.float64]

#: Franka Emika Panda joint acceleration limits (rad/s², joints 1–7): the "q̈_max" row of
#: the limits table in the Franka Control Interface documentation ("Robot and interface
#: specifications"). The URDF has velocity limits only.
PANDA_ACCELERATION: tuple[float, ...] = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
#: Franka Emika Panda joint jerk limits (rad/s³, joints 1–7): the "q⃛_max" row of the same
#: table.
PANDA_JERK: tuple[float, ...] = (7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0)
_PANDA_JOINT = re.compile(r"panda_joint([1-7])$")


def _per_joint(value: npt.ArrayLike, n: int, what: str, *, positive: bool) -> FloatArray:
    try:
        array = np.array(np.broadcast_to(np.asarray(value, dtype=np.float64), (n,)))
    except (TypeError, ValueError) as err:
        raise UsageError(f"{what} must be one number or {n} numbers: {err}") from None
    if positive and not np.all(np.isfinite(array) & (array > 0)):
        raise UsageError(f"{what} must be finite and positive, got {array.tolist()}")
    return array


@dataclass(frozen=True)
class JointLimits:
    """Position, velocity, acceleration (and optionally jerk) limits of each joint.

    Parameters
    ----------
    lower, upper : array_like of shape (n,)
        Position limits (rad, or m for prismatic joints); ``-inf``/``inf`` for continuous
        joints.
    velocity, acceleration : float or array_like of shape (n,)
        Speed limits (rad/s) and acceleration limits (rad/s²), finite and positive.
    jerk : float or array_like of shape (n,), optional
        Jerk limits (rad/s³); :func:`time_parameterize` does not bound jerk.
    names : sequence of str, optional
        The joints' names, for messages.

    Raises
    ------
    UsageError
        Shapes that disagree, a limit that is not positive and finite, or ``lower >
        upper``.
    """

    lower: FloatArray
    upper: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    jerk: FloatArray | None = None
    names: tuple[str, ...] = field(default=())

    def __init__(
        self,
        lower: npt.ArrayLike,
        upper: npt.ArrayLike,
        velocity: npt.ArrayLike,
        acceleration: npt.ArrayLike,
        jerk: npt.ArrayLike | None = None,
        names: Sequence[str] = (),
    ) -> None:
        lo = np.array(lower, dtype=np.float64).reshape(-1)
        hi = np.array(upper, dtype=np.float64).reshape(-1)
        n = lo.size
        if n == 0 or hi.shape != (n,):
            raise UsageError(
                f"lower and upper must have one value per joint, got shapes {np.shape(lower)} "
                f"and {np.shape(upper)}"
            )
        if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo > hi):
            raise UsageError(f"joint limits must have lower <= upper, got {lo} and {hi}")
        if names and len(names) != n:
            raise UsageError(f"{len(names)} joint names for {n} joints")
        values = {
            "lower": lo,
            "upper": hi,
            "velocity": _per_joint(velocity, n, "velocity limits", positive=True),
            "acceleration": _per_joint(acceleration, n, "acceleration limits", positive=True),
            "jerk": None if jerk is None else _per_joint(jerk, n, "jerk limits", positive=True),
            "names": tuple(names),
        }
        for key, value in values.items():
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
            object.__setattr__(self, key, value)

    @property
    def dof(self) -> int:
        """The number of joints."""
        return int(self.lower.size)

    def scaled(self, velocity: float = 1.0, acceleration: float = 1.0) -> JointLimits:
        """The same limits with velocity and acceleration (and jerk) scaled, in (0, 1]."""
        for what, factor in (("velocity", velocity), ("acceleration", acceleration)):
            if not (math.isfinite(factor) and 0.0 < factor <= 1.0):
                raise UsageError(f"{what} scale must be in (0, 1], got {factor}")
        return JointLimits(
            self.lower,
            self.upper,
            self.velocity * velocity,
            self.acceleration * acceleration,
            None if self.jerk is None else self.jerk * acceleration,
            self.names,
        )

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        base_link: str,
        tip_link: str,
        *,
        acceleration: npt.ArrayLike | None = None,
        jerk: npt.ArrayLike | None = None,
    ) -> JointLimits:
        """The limits of the movable joints from ``base_link`` to ``tip_link`` in a URDF.

        The chain is found and its positions limits are read as
        :meth:`robomem.kinematics.SerialChain.from_urdf` reads them (same errors); the
        speed limits are each joint's ``<limit velocity>``. URDF has no acceleration or
        jerk limits: they are arguments.

        Parameters
        ----------
        path : str or Path
            The URDF file.
        base_link, tip_link : str
            The ends of the chain.
        acceleration : float or array_like of shape (n,), optional
            Acceleration limits (rad/s²). Default: for a chain of the Panda's joints
            ``panda_joint1`` … ``panda_joint7``, :data:`PANDA_ACCELERATION` (Franka's
            datasheet); for any other robot it must be given.
        jerk : float or array_like of shape (n,), optional
            Jerk limits (rad/s³). Default: :data:`PANDA_JERK` for the Panda, else none.

        Raises
        ------
        FormatError
            As :meth:`SerialChain.from_urdf`, and a movable joint of the chain without a
            positive, finite ``<limit velocity>``.
        UsageError
            As :meth:`SerialChain.from_urdf`; no ``acceleration`` for a robot other than
            the Panda.
        """
        # The chain's parsing, errors included, is SerialChain's; only velocity is new.
        from robomem.kinematics import SerialChain, _limit, _Urdf, _where

        chain = SerialChain.from_urdf(path, base_link, tip_link)
        source = str(Path(path))
        elements = {e.get("name"): e for e in _Urdf.parse(Path(path)).parent_joint.values()}
        velocity = []
        for name in chain.joint_names:
            element = elements[name]
            limit = element.find("limit")
            value = math.nan if limit is None else _limit(limit, "velocity", element, source)
            if not value > 0:
                raise FormatError(
                    "a movable joint needs a positive <limit velocity>, got "
                    + ("no <limit>" if limit is None else repr(limit.get("velocity"))),
                    source=source,
                    location=_where(element),
                )
            velocity.append(value)
        panda = [m for m in map(_PANDA_JOINT.match, chain.joint_names) if m]
        is_panda = [int(m.group(1)) for m in panda] == list(range(1, 8))
        if acceleration is None:
            if not is_panda:
                raise UsageError(
                    f"{source}: URDF has no acceleration limits: pass acceleration= for the "
                    f"joints {', '.join(chain.joint_names)} (the default is the Panda's, "
                    "for panda_joint1 … panda_joint7 only)"
                )
            acceleration = PANDA_ACCELERATION
        if jerk is None and is_panda:
            jerk = PANDA_JERK
        return cls(chain.lower, chain.upper, velocity, acceleration, jerk, chain.joint_names)
