"""The memory planner: a joint path from remembered motions, planned only where they fall short.

What it does, step by step, is the docstring of :mod:`~robomem.plan.memory.planner`. The
modules, each importing only those before it:

- :mod:`~robomem.plan.memory.protocols`: :class:`CollisionChecker`, :class:`Fallback`,
  :data:`GoalSolver` (what the planner asks of others).
- :mod:`~robomem.plan.memory.settings`: :class:`PlannerSettings`.
- :mod:`~robomem.plan.memory.result`: :class:`PlanResult`, :data:`Source`.
- :mod:`~robomem.plan.memory.paths`: :func:`blend_orientations`, :func:`by_arc_length`,
  :func:`coarse_to_fine`, :func:`thin`, :func:`thinned`.
- :mod:`~robomem.plan.memory.planner`: :class:`MemoryPlanner` (recall, joint paths, checks,
  repair, the posture and path memories, remembering).
- :mod:`~robomem.plan.memory.fallbacks`: :func:`rrt_connect_fallback`,
  :func:`ompl_fallback` (OMPL's RRTConnect).
"""

from __future__ import annotations

from robomem.plan.memory.fallbacks import ompl_fallback, rrt_connect_fallback
from robomem.plan.memory.paths import (
    blend_orientations,
    by_arc_length,
    coarse_to_fine,
    thin,
    thinned,
)
from robomem.plan.memory.planner import MemoryPlanner
from robomem.plan.memory.protocols import CollisionChecker, Fallback
from robomem.plan.memory.protocols import GoalSolver as GoalSolver
from robomem.plan.memory.result import PlanResult
from robomem.plan.memory.result import Source as Source
from robomem.plan.memory.settings import PlannerSettings

__all__ = [
    "CollisionChecker",
    "Fallback",
    "MemoryPlanner",
    "PlanResult",
    "PlannerSettings",
    "blend_orientations",
    "by_arc_length",
    "coarse_to_fine",
    "ompl_fallback",
    "rrt_connect_fallback",
    "thin",
    "thinned",
]
