"""The timed result: :class:`JointTrajectory`, sampled at a fixed control rate."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from robomem.plan.timing.paths import _length

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class JointTrajectory:
    """A joint trajectory sampled at a fixed control rate.

    Attributes
    ----------
    times : ndarray of shape (m,)
        Seconds from 0, a fixed step apart; the last step may be shorter.
    positions, velocities, accelerations : ndarray of shape (m, n_joints)
        rad, rad/s, rad/s² at those times; the first and last velocities are zero.
    interpolation : {"spline", "linear"}
        ``"spline"``: some corners were rounded (and the rounding checked), the motion
        stops at the others; ``"linear"``: along the segments, at rest at every waypoint.
    deviation : float
        The largest distance (rad, Euclidean) of the trajectory from the input path's
        segments, over samples at most ``resolution`` apart; 0 for ``"linear"``.
    checks : int
        Configurations given to ``is_free`` to validate the rounded corners.
    """

    times: FloatArray
    positions: FloatArray
    velocities: FloatArray
    accelerations: FloatArray
    interpolation: str = "linear"
    deviation: float = 0.0
    checks: int = 0

    @property
    def duration(self) -> float:
        """Seconds from the first sample to the last."""
        return float(self.times[-1] - self.times[0])

    @property
    def dt(self) -> float:
        """The sampling step (s); 0 for a single sample."""
        return float(self.times[1] - self.times[0]) if len(self.times) > 1 else 0.0

    def jerk_squared_sum(self) -> float:
        """The summed squared jerk ``Σ |Δ³q/Δt³|² Δt`` (rad²/s⁵) of the samples.

        Third differences of the positions over the samples a full step apart (a shorter
        last step is left out), as ``benches/bench_planning.py`` measures every method.
        """
        q = self.positions
        dt = self.dt
        if len(q) > 1 and self.times[-1] - self.times[-2] < dt - 1e-9:
            q = q[:-1]
        if len(q) < 4:
            return 0.0
        jerk = np.diff(q, n=3, axis=0) / dt**3
        return float(np.sum(jerk**2) * dt)

    def path_length(self) -> float:
        """The joint-space length (rad) of the sampled positions, summed Euclidean steps."""
        return _length(self.positions)
