"""What a success model keeps of the motion clusters its approach columns refer to.

:class:`ClusterSummary`: a cluster's success rate, its shape in words, and its stereotype
(positions, orientations, radius) to assign new episodes to it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from robomem.analysis.outcomes import MotionOutcomes

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class ClusterSummary:
    """What the model keeps of a motion cluster.

    Attributes
    ----------
    label : str
    members, successes : int
        Of the whole analysis (moving episodes in the cluster, and those that succeeded).
    low, high : float
        The Wilson interval of its success rate.
    description : str
        Its shape in words.
    positions : ndarray of shape (n, 3) or None
        Its stereotype's positions (None for ``"noise"``), for assigning new episodes.
    orientations : ndarray of shape (n, 4) or None
        Its stereotype's orientations, where the model compares poses.
    radius : float
        The largest DTW distance of a member to the stereotype.
    """

    label: str
    members: int
    successes: int
    low: float
    high: float
    description: str
    positions: FloatArray | None
    orientations: FloatArray | None
    radius: float

    @property
    def rate(self) -> float:
        """``successes / members``."""
        return self.successes / self.members if self.members else 0.0

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values."""
        return {
            "label": self.label,
            "members": self.members,
            "successes": self.successes,
            "low": self.low,
            "high": self.high,
            "description": self.description,
            "positions": None if self.positions is None else self.positions.tolist(),
            "orientations": None if self.orientations is None else self.orientations.tolist(),
            "radius": self.radius,
        }


def _summaries(motions: MotionOutcomes) -> tuple[ClusterSummary, ...]:
    return tuple(
        ClusterSummary(
            c.label,
            c.rate.n,
            c.rate.successes,
            c.rate.low,
            c.rate.high,
            c.description,
            None if c.stereotype is None else np.array(c.stereotype.positions, dtype=np.float64),
            None
            if c.stereotype is None or c.stereotype.orientations is None
            else np.array(c.stereotype.orientations, dtype=np.float64),
            float(c.radius),
        )
        for c in motions.clusters
    )
