"""The collision predicate of the post-processing: :class:`IsFree`, and one from a checker."""

from __future__ import annotations

from typing import Protocol

import numpy as np
import numpy.typing as npt

from robomem.kinematics import CollisionChecker

FloatArray = npt.NDArray[np.float64]


class IsFree(Protocol):
    """Whether every configuration of an ``(m, n_joints)`` array is collision free."""

    def __call__(self, configurations: FloatArray, /) -> bool: ...


def is_free_from(checker: CollisionChecker) -> IsFree:
    """An :class:`IsFree` asking ``checker.in_collision`` of each configuration in turn.

    The first collision ends the check. Any :class:`robomem.kinematics.CollisionChecker`
    fits, e.g. :class:`robomem.sim.WorldChecker` (whose ``checks`` counter then counts
    these checks too).
    """

    def is_free(configurations: FloatArray) -> bool:
        return not any(checker.in_collision(q) for q in configurations)

    return is_free
