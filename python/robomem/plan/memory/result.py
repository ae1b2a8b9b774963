"""What a plan of the memory planner found: :class:`PlanResult` and its :data:`Source`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from robomem.plan.timing import JointTrajectory

FloatArray = npt.NDArray[np.float64]
Source = Literal["memory", "memory+planner", "planner", "none"]


@dataclass
class PlanResult:
    """What :meth:`MemoryPlanner.plan` found.

    Attributes
    ----------
    path : ndarray of shape (m, n_joints) or None
        Joint waypoints from the start configuration to a goal configuration, every
        straight motion between them collision-free; None when nothing was found.
    source : {"memory", "memory+planner", "planner", "none"}
        Where it came from: a remembered motion alone (followed whole, or its free start
        and end joined), a remembered motion repaired by the fallback, the fallback
        alone (no candidate had a free start), or nothing.
    how : str
        ``"remembered"`` (a remembered joint path, step 0), ``"direct"`` (a straight
        joint motion to the goal, tried once memory recalled a motion for it: to the
        first candidate's end or to the IK solution from the start), ``"whole"``,
        ``"joined"``, ``"planned"`` or why nothing was found.
    tried : list of str
        Each candidate tried and what became of it, in order.
    seconds : float
        Planning time.
    stages : dict of str to float
        Seconds by stage (recall, IK and checks, fallback, post-processing).
    trajectory : JointTrajectory or None
        With the planner's ``limits``: the path shortcut, smoothed and timed
        (:func:`robomem.plan.timing.post_process`): times, positions, velocities,
        accelerations. None without limits or without a path.
    """

    path: FloatArray | None
    source: Source
    how: str
    tried: list[str] = field(default_factory=list)
    seconds: float = 0.0
    stages: dict[str, float] = field(default_factory=dict)
    trajectory: JointTrajectory | None = None

    @property
    def fallback(self) -> bool:
        """Whether memory alone found no path (the fallback planned, or nothing did)."""
        return self.how not in ("remembered", "direct", "whole", "joined")
