"""Fallback planners for what memory does not cover: OMPL's RRTConnect as a
:class:`~robomem.plan.memory.protocols.Fallback`."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from robomem.plan.memory.protocols import Fallback

FloatArray = npt.NDArray[np.float64]


def rrt_connect_fallback(
    world: Any, checker: Any, *, time_limit: float = 5.0, max_checks: int | None = None
) -> Fallback:
    """OMPL's RRTConnect in the simulator's world (the ``sim`` extra) as a :class:`Fallback`.

    ``max_checks``: a budget of collision checks in place of ``time_limit``, so that the
    fallback's answer does not depend on the machine's speed
    (:func:`robomem.sim.plan_rrt_connect`)."""
    from robomem.sim import plan_rrt_connect

    def plan(q_start: FloatArray, q_goal: FloatArray, *, seed: int) -> FloatArray | None:
        found = plan_rrt_connect(
            world,
            q_start,
            q_goal,
            time_limit=time_limit,
            seed=seed,
            checker=checker,
            max_checks=max_checks,
        )
        return None if found is None else np.asarray(found.configurations, dtype=np.float64)

    return plan


def ompl_fallback(
    lower: npt.ArrayLike,
    upper: npt.ArrayLike,
    checker: Any,
    *,
    time_limit: float = 5.0,
    max_checks: int | None = None,
) -> Fallback:
    """OMPL's RRTConnect for any arm (the ``sim`` extra) as a :class:`Fallback`: within the
    joint limits ``lower``/``upper`` (e.g. a :class:`~robomem.kinematics.SerialChain`'s),
    states checked by ``checker`` (e.g. :class:`robomem.plan.scene.SceneChecker`);
    ``max_checks`` as in :func:`rrt_connect_fallback`."""
    from robomem.sim.planning import rrt_connect

    def plan(q_start: FloatArray, q_goal: FloatArray, *, seed: int) -> FloatArray | None:
        return rrt_connect(
            lower,
            upper,
            checker,
            q_start,
            q_goal,
            time_limit=time_limit,
            seed=seed,
            max_checks=max_checks,
        )

    return plan
