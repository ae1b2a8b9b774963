"""What the memory planner asks of others: a collision checker, a fallback planner, a
goal solver."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


class CollisionChecker(Protocol):
    """What the planner asks of a collision checker (as :class:`robomem.sim.WorldChecker`
    answers it)."""

    #: Joint-space distance (rad) between the configurations of a dense motion check.
    step: float

    def in_collision(self, q: npt.ArrayLike) -> bool:
        """Whether the configuration ``q`` collides."""
        ...

    def motion_free(self, a: npt.ArrayLike, b: npt.ArrayLike, *, include_end: bool = ...) -> bool:
        """Whether the straight joint motion from ``a`` to ``b`` is free, checked every
        ``step`` (``a`` itself not checked; ``b`` only with ``include_end``)."""
        ...


class Fallback(Protocol):
    """A planner for what memory does not cover: a free joint path from ``q_start`` to
    ``q_goal`` (both ends included), or None when it finds none in its budget."""

    def __call__(self, q_start: FloatArray, q_goal: FloatArray, *, seed: int) -> FloatArray | None:
        """Plan."""
        ...


GoalSolver = Callable[[FloatArray, FloatArray, int], "FloatArray | None"]
