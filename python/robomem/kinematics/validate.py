"""Can the robot follow a Cartesian path? validate_path and what it found, PathCheck.

Points not reached (or in collision) are interpolated between their reachable
neighbours; a path is accepted when at most ``max_unreachable`` of its points are not
reached (``docs/kinematics.md``, What "unreachable" means).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from robomem.errors import UsageError
from robomem.kinematics.arrays import FloatArray, _points, _vector
from robomem.kinematics.protocols import CollisionChecker, Reachability


@dataclass(frozen=True)
class PathCheck:
    """What :func:`validate_path` found.

    Attributes
    ----------
    joints : ndarray of shape (n, dof)
        A configuration per point. Unreachable points are filled by linear
        interpolation (in the point index) between the nearest reachable points before
        and after them, and held at the first / last reachable configuration at the
        ends of the path; all NaN when no point is reachable.
    reachable : ndarray of bool, shape (n,)
        Whether each point was solved, and its configuration is free of collisions.
    unreachable_fraction : float
        The fraction of points not reachable, in ``[0, 1]``.
    accepted : bool
        ``unreachable_fraction <= max_unreachable``.
    seconds : float
        Wall-clock time of the validation (solving and collision checks).
    in_collision : int
        Points whose configuration was in collision (counted as unreachable too).
    """

    joints: FloatArray
    reachable: npt.NDArray[np.bool_]
    unreachable_fraction: float
    accepted: bool
    seconds: float
    in_collision: int


def validate_path(
    positions: npt.ArrayLike,
    solver: Reachability,
    *,
    orientations: npt.ArrayLike | None = None,
    seed: npt.ArrayLike | None = None,
    max_unreachable: float = 0.25,
    collision: CollisionChecker | None = None,
) -> PathCheck:
    """Check whether a robot can follow a Cartesian path.

    Parameters
    ----------
    positions : array_like of shape (n, 3)
        Tool positions in the solver's base frame (m), in path order.
    solver : Reachability
        The inverse kinematics. If it has a ``solve_path`` method, it is called once as
        ``solver.solve_path(positions, orientations, seed)`` and must return
        ``(joints (n, dof), reachable (n,))``; otherwise ``solver.solve`` is called point
        by point, each warm-started (``seed=``) from the last solution found (the first
        from ``seed``).
    orientations : array_like of shape (n, 4), optional
        Tool orientations ``(x, y, z, w)``; None checks positions only.
    seed : array_like of shape (dof,), optional
        The configuration to start the first point from.
    max_unreachable : float
        The largest fraction of unreachable points of an accepted path, in ``[0, 1]``.
    collision : CollisionChecker, optional
        When given, every configuration found is checked; those in collision count as
        unreachable.

    Returns
    -------
    PathCheck

    Raises
    ------
    UsageError
        Bad shapes or values, ``max_unreachable`` out of ``[0, 1]``, an empty path, or
        a solver returning configurations of the wrong shape.
    """
    start = time.perf_counter()
    p = _points(positions, 3, "positions")
    n = len(p)
    if n == 0:
        raise UsageError("positions: an empty path")
    o = None if orientations is None else _points(orientations, 4, "orientations", n)
    if not (isinstance(max_unreachable, int | float) and 0.0 <= max_unreachable <= 1.0):
        raise UsageError(f"max_unreachable must be in [0, 1], got {max_unreachable!r}")
    dof = int(solver.dof)
    seed_q = None if seed is None else _vector(seed, dof, "seed")

    solve_path = getattr(solver, "solve_path", None)
    if callable(solve_path):
        raw_joints, raw_ok = solve_path(p, o, seed_q)
        joints = np.array(raw_joints, dtype=np.float64)
        reachable = np.array(raw_ok, dtype=bool)
        if joints.shape != (n, dof) or reachable.shape != (n,):
            raise UsageError(
                f"solver.solve_path returned joints of shape {joints.shape} and reachable "
                f"of shape {reachable.shape}, want ({n}, {dof}) and ({n},)"
            )
    else:
        joints = np.full((n, dof), np.nan)
        reachable = np.zeros(n, dtype=bool)
        warm: FloatArray | None = seed_q
        for k in range(n):
            q = solver.solve(p[k], None if o is None else o[k], warm)
            if q is None:
                continue
            found = np.asarray(q, dtype=np.float64)
            if found.shape != (dof,):
                raise UsageError(
                    f"solver.solve returned shape {found.shape} at point {k}, want ({dof},)"
                )
            joints[k] = found
            reachable[k] = True
            warm = found

    collided = 0
    if collision is not None:
        for k in np.flatnonzero(reachable).tolist():
            if collision.in_collision(joints[k]):
                reachable[k] = False
                collided += 1

    filled = _interpolate(joints, reachable)
    fraction = float(n - int(np.count_nonzero(reachable))) / n
    return PathCheck(
        joints=filled,
        reachable=reachable,
        unreachable_fraction=fraction,
        accepted=fraction <= max_unreachable,
        seconds=time.perf_counter() - start,
        in_collision=collided,
    )


def _interpolate(joints: FloatArray, reachable: npt.NDArray[np.bool_]) -> FloatArray:
    """Fill the unreachable rows linearly between reachable ones, held at the ends."""
    out = np.array(joints, dtype=np.float64)
    known = np.flatnonzero(reachable)
    if len(known) == 0:
        out[:] = np.nan
        return out
    index = np.arange(len(out), dtype=np.float64)
    for d in range(out.shape[1]):
        out[:, d] = np.interp(index, known.astype(np.float64), joints[known, d])
    return out
