"""Joint-space motion planning for the simulated Panda (OMPL), time parameterisation and
short Cartesian paths.

Conventions
-----------
* Configurations are the 7 arm joint values (rad) in :attr:`World.arm_joints` order;
  paths are ndarrays of shape (n_waypoints, 7).
* Times are seconds from the start of the motion; velocities rad/s, accelerations rad/s².
* Target poses are in ``map``, quaternions ``(x, y, z, w)`` (see :mod:`robomem.sim.world`).

The planners search the box of the joint limits; a state is valid when
:meth:`World.in_collision` says it is free (asked through a
:class:`robomem.sim.checker.WorldChecker`, which can be passed in to share it), and
edges are checked at a resolution of 0.5 % of the space's extent (about 0.065 rad for the
Panda), as :meth:`WorldChecker.motion_free` checks them.

Determinism: OMPL seeds every random generator it creates from one global seed
generator. :func:`plan_rrt_connect` and :func:`rrt_connect` reseed that generator and
build a fresh planner (and path simplifier) for each call, and simplification runs to
its end (no time limit), so the path is a function of the inputs and ``seed`` whenever
the search ends on its own, whatever the process did before. How long the search may run
is what decides the rest: with a ``time_limit`` alone, a search that needs about as long
as it is given finds its path on a fast or idle machine and gives up on a slow or busy
one. With ``max_checks``, the search ends after that many state validity checks instead,
so its answer (a path or None) does not depend on the machine at all; the simulator's
episodes plan that way. The roadmap of :class:`RoadmapPlanner` grows for as long as it is
given (and OMPL's PRM checks for a solution in a thread of its own), so its answers
depend on the machine's speed.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from robomem.errors import UsageError
from robomem.sim.checker import VALIDITY_RESOLUTION, WorldChecker
from robomem.sim.poses import Pose
from robomem.sim.world import World

__all__ = [
    "PANDA_MAX_VELOCITY",
    "JointPath",
    "RoadmapPlanner",
    "cartesian_path",
    "plan_rrt_connect",
    "rrt_connect",
    "time_parameterize",
]

FloatArray = npt.NDArray[np.float64]

#: Panda joint velocity limits (rad/s) from the URDF.
PANDA_MAX_VELOCITY: tuple[float, ...] = (2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61)
_VALIDITY_RESOLUTION = VALIDITY_RESOLUTION


@dataclass(frozen=True)
class JointPath:
    """A collision-free joint-space path.

    Attributes
    ----------
    configurations : ndarray of shape (n_waypoints, 7)
        Waypoints (rad), first the start, last the goal; straight segments between them.
    planning_time : float
        Seconds spent planning (wall clock, including simplification).
    planner : str
        The planner's name, e.g. ``"RRTConnect"``.
    """

    configurations: FloatArray
    planning_time: float
    planner: str


def _set_seed(seed: int) -> None:
    # OMPL logs an error when reseeding after its first generator exists, yet reseeds:
    # every generator created afterwards (we build a fresh planner) is deterministic.
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    ou.RNG.setSeed(max(1, int(seed) + 1))
    ou.setLogLevel(level)


def _quiet() -> None:
    if ou.getLogLevel() in (
        ou.LogLevel.LOG_DEBUG,
        ou.LogLevel.LOG_INFO,
        ou.LogLevel.LOG_DEV1,
        ou.LogLevel.LOG_DEV2,
    ):
        ou.setLogLevel(ou.LogLevel.LOG_WARN)


def _space(world: World) -> Any:
    return _box_space(np.asarray(world.joint_limits, dtype=np.float64))


def _box_space(limits: FloatArray) -> Any:
    """OMPL's real vector space over the joint box ``limits`` (n, 2)."""
    n = len(limits)
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for i, (lo, hi) in enumerate(limits):
        bounds.setLow(i, float(lo))
        bounds.setHigh(i, float(hi))
    space.setBounds(bounds)
    return space


def _validity(checker: Any, n: int = 7, counter: list[int] | None = None) -> Callable[[Any], bool]:
    def valid(state: Any) -> bool:
        if counter is not None:
            counter[0] += 1
        q = [state[i] for i in range(n)]
        return not checker.in_collision(q)

    return valid


def _budget(max_checks: int | None) -> int | None:
    if max_checks is None:
        return None
    integer = isinstance(max_checks, int | np.integer) and not isinstance(max_checks, bool)
    if not integer or max_checks < 1:
        raise UsageError(f"max_checks must be a positive integer, got {max_checks!r}")
    return int(max_checks)


def _checker(
    world: World, fingers: float | None, ignore: Iterable[str], checker: WorldChecker | None
) -> WorldChecker:
    if checker is not None:
        if checker.world is not world:
            raise UsageError("checker: a WorldChecker of another world")
        return checker
    f = world.fingers if fingers is None else float(fingers)
    return WorldChecker(world, fingers=f, ignore=ignore)


def _state(space: Any, q: FloatArray) -> Any:
    s = space.allocState()
    for i in range(len(q)):
        s[i] = float(q[i])
    return s


def _path_array(path: Any, dof: int = 7) -> FloatArray:
    n = path.getStateCount()
    return np.array([[path.getState(i)[j] for j in range(dof)] for i in range(n)], dtype=np.float64)


def _as_q(q: npt.ArrayLike, what: str) -> FloatArray:
    a = np.asarray(q, dtype=np.float64).reshape(-1)
    if a.shape != (7,):
        raise UsageError(f"{what}: expected 7 joint values, got shape {np.shape(q)}")
    return a


def _check_ends(checker: WorldChecker, qs: FloatArray, qg: FloatArray) -> bool:
    return not (checker.in_collision(qs) or checker.in_collision(qg))


def _rrt_connect(
    limits: FloatArray,
    checker: Any,
    qs: FloatArray,
    qg: FloatArray,
    time_limit: float,
    seed: int,
    simplify: bool,
    max_checks: int | None = None,
) -> FloatArray | None:
    """RRTConnect in the joint box ``limits`` (n, 2), states checked by
    ``checker.in_collision`` every :data:`VALIDITY_RESOLUTION` of the box: the waypoints,
    or None without an exact solution in ``time_limit`` s (or, when ``max_checks`` is
    given, once the search has made that many state validity checks)."""
    _quiet()
    _set_seed(seed)
    n = len(limits)
    space = _box_space(limits)
    ss = og.SimpleSetup(space)
    checks = [0]
    ss.setStateValidityChecker(_validity(checker, n, checks))
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(_VALIDITY_RESOLUTION)
    ss.setStartAndGoalStates(_state(space, qs), _state(space, qg))
    ss.setPlanner(og.RRTConnect(si))
    try:
        if max_checks is None:
            status = ss.solve(float(time_limit))
        else:
            # Evaluated by the planner between its iterations, in this thread: the
            # search stops at the same point of its (seeded) course on any machine.
            budget = max_checks
            status = ss.solve(ob.PlannerTerminationCondition(lambda: checks[0] >= budget))
        if status.getStatus() != ob.PlannerStatus.EXACT_SOLUTION or not ss.haveExactSolutionPath():
            return None
        if simplify:
            ss.simplifySolution()
        path = _path_array(ss.getSolutionPath(), n)
    finally:
        ss.clear()
        del ss
    path[0], path[-1] = qs, qg
    return path


def rrt_connect(
    lower: npt.ArrayLike,
    upper: npt.ArrayLike,
    checker: Any,
    q_start: npt.ArrayLike,
    q_goal: npt.ArrayLike,
    *,
    time_limit: float = 2.0,
    seed: int = 0,
    simplify: bool = True,
    max_checks: int | None = None,
) -> FloatArray | None:
    """OMPL's RRTConnect for any arm: a joint-space path from ``q_start`` to ``q_goal``
    within the joint limits ``lower``/``upper``, every state free by
    ``checker.in_collision`` (e.g. :class:`robomem.plan.scene.SceneChecker`), checked every
    :data:`VALIDITY_RESOLUTION` of the joint box's extent as OMPL does.

    Returns the waypoints (ends included, straight motions between them), or None when
    an end collides or no exact solution is found in ``time_limit`` s. ``max_checks``, a
    positive integer, replaces the time limit by a budget of state validity checks (the
    search ends once it has made that many; ``time_limit`` is then not used). The path
    found is the same for a ``seed`` whenever it is found; which searches find one
    depends on the machine's speed with a time limit, on nothing but the inputs and
    ``seed`` with ``max_checks`` (see the module docstring).
    """
    lo = np.asarray(lower, dtype=np.float64).reshape(-1)
    hi = np.asarray(upper, dtype=np.float64).reshape(-1)
    qs = np.asarray(q_start, dtype=np.float64).reshape(-1)
    qg = np.asarray(q_goal, dtype=np.float64).reshape(-1)
    if not (lo.shape == hi.shape == qs.shape == qg.shape) or lo.size == 0:
        raise UsageError(
            f"lower, upper, q_start and q_goal must have one value a joint, got shapes "
            f"{lo.shape}, {hi.shape}, {qs.shape}, {qg.shape}"
        )
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi > lo)):
        raise UsageError("joint limits must be finite with lower < upper")
    budget = _budget(max_checks)
    if checker.in_collision(qs) or checker.in_collision(qg):
        return None
    limits = np.column_stack([lo, hi])
    return _rrt_connect(limits, checker, qs, qg, time_limit, seed, simplify, budget)


def plan_rrt_connect(
    world: World,
    q_start: npt.ArrayLike,
    q_goal: npt.ArrayLike,
    *,
    time_limit: float = 2.0,
    seed: int = 0,
    ignore: Iterable[str] = (),
    fingers: float | None = None,
    simplify: bool = True,
    checker: WorldChecker | None = None,
    max_checks: int | None = None,
) -> JointPath | None:
    """Plan a collision-free joint-space path with OMPL's RRTConnect.

    Parameters
    ----------
    world : World
        Collision checking goes through :meth:`World.in_collision` (an attached object
        is carried along).
    q_start, q_goal : array_like of shape (7,)
        Start and goal configurations (rad).
    time_limit : float
        Seconds for the search (simplification comes on top), unless ``max_checks`` is
        given. A search that needs about this long may succeed on one machine and fail
        on a slower or busier one.
    seed : int
        Seed of OMPL's random generators (same seed, same inputs → same path).
    ignore : iterable of str
        Bodies not checked (e.g. the object about to be grasped).
    fingers : float, optional
        Finger opening during the motion (default: the world's current opening).
    simplify : bool
        Shortcut and smooth the path (``SimpleSetup.simplifySolution``).
    checker : WorldChecker, optional
        Check states through this checker of ``world`` (its fingers and ignored bodies
        replace ``fingers`` and ``ignore``), e.g. to share it or count its checks.
    max_checks : int, optional
        A budget of state validity checks in place of ``time_limit``: the search gives up
        once it has made that many (the search's own checks; simplification's are not
        counted), so whether a path is found, and which, depends on the inputs and
        ``seed`` alone.

    Returns
    -------
    JointPath or None
        None when the start or goal is in collision or no exact solution was found.

    Raises
    ------
    UsageError
        ``max_checks`` is not a positive integer.
    """
    qs, qg = _as_q(q_start, "q_start"), _as_q(q_goal, "q_goal")
    budget = _budget(max_checks)
    check = _checker(world, fingers, ignore, checker)
    if not _check_ends(check, qs, qg):
        return None
    t0 = time.perf_counter()
    limits = np.asarray(world.joint_limits, dtype=np.float64)
    found = _rrt_connect(limits, check, qs, qg, time_limit, seed, simplify, budget)
    if found is None:
        return None
    return JointPath(found, time.perf_counter() - t0, "RRTConnect")


class RoadmapPlanner:
    """A PRM whose roadmap is kept and grown across queries (multi-query planning).

    Parameters
    ----------
    world : World
        The world whose :meth:`World.in_collision` defines the free space. The roadmap is
        only valid while the obstacles do not move.
    seed : int
        Seed of OMPL's generators, applied when the roadmap is created.
    ignore : iterable of str
        Bodies never checked.
    fingers : float
        Finger opening assumed for every state.
    checker : WorldChecker, optional
        Check states through this checker of ``world`` (its fingers and ignored bodies
        replace ``fingers`` and ``ignore``).
    """

    def __init__(
        self,
        world: World,
        seed: int = 0,
        *,
        ignore: Iterable[str] = (),
        fingers: float = 0.04,
        checker: WorldChecker | None = None,
    ) -> None:
        self.world = world
        self.seed = seed
        self.checker = _checker(world, fingers, ignore, checker)
        _quiet()
        _set_seed(seed)
        self._space = _space(world)
        self._ss = og.SimpleSetup(self._space)
        self._ss.setStateValidityChecker(_validity(self.checker))
        si = self._ss.getSpaceInformation()
        si.setStateValidityCheckingResolution(_VALIDITY_RESOLUTION)
        self._planner = og.PRM(si)
        self._ss.setPlanner(self._planner)

    @property
    def milestones(self) -> int:
        """Number of vertices in the roadmap."""
        return int(self._planner.milestoneCount())

    def plan(
        self,
        q_start: npt.ArrayLike,
        q_goal: npt.ArrayLike,
        time_limit: float = 2.0,
        *,
        simplify: bool = True,
    ) -> JointPath | None:
        """Answer one query from the roadmap, growing it for up to ``time_limit`` s.

        Returns None when an end is in collision or no exact solution was found.
        """
        qs, qg = _as_q(q_start, "q_start"), _as_q(q_goal, "q_goal")
        if not _check_ends(self.checker, qs, qg):
            return None
        t0 = time.perf_counter()
        ss = self._ss
        # Forget the previous start and goal, keep the roadmap.
        self._planner.clearQuery()
        ss.getProblemDefinition().clearSolutionPaths()
        ss.setStartAndGoalStates(_state(self._space, qs), _state(self._space, qg))
        status = ss.solve(float(time_limit))
        if status.getStatus() != ob.PlannerStatus.EXACT_SOLUTION or not ss.haveExactSolutionPath():
            return None
        if simplify:
            ss.simplifySolution()
        path = _path_array(ss.getSolutionPath())
        path[0], path[-1] = qs, qg
        return JointPath(path, time.perf_counter() - t0, "PRM")

    def close(self) -> None:
        """Release the OMPL objects (avoids nanobind leak reports at interpreter exit)."""
        if self._ss is not None:
            self._ss.clear()
            self._ss = None
            self._planner = None

    def __enter__(self) -> RoadmapPlanner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def time_parameterize(
    path: JointPath | npt.ArrayLike,
    *,
    max_velocity: npt.ArrayLike | None = None,
    max_acceleration: npt.ArrayLike | float = 3.0,
    speed: float = 0.5,
    dt: float = 0.02,
) -> tuple[FloatArray, FloatArray]:
    """Time a piecewise-linear joint path with synchronised trapezoidal velocity profiles.

    Each segment ``q_k → q_{k+1}`` is traversed along the straight line
    ``q(t) = q_k + s(t) (q_{k+1} - q_k)`` with a path parameter ``s`` in [0, 1] that
    starts and stops at rest. ``s`` follows a trapezoid (or a triangle when the segment is
    short): with ``Δ = |q_{k+1} - q_k|`` per joint, the profile's peak rate and
    acceleration are the largest that keep every joint within ``speed * max_velocity``
    and ``max_acceleration``, i.e. ``ṡ_max = min_j v_j / Δ_j`` and
    ``s̈_max = min_j a_j / Δ_j``, so all joints start, cruise and stop together. Stopping at
    each waypoint keeps the motion exactly on the planned (collision-checked) segments.
    The segments are concatenated and sampled every ``dt``; the last sample is the last
    waypoint, so the final interval may be shorter than ``dt``; every waypoint is passed
    through (at rest).

    Parameters
    ----------
    path : JointPath or array_like of shape (n_waypoints, 7)
    max_velocity : array_like of shape (7,), optional
        Joint velocity limits (rad/s); default :data:`PANDA_MAX_VELOCITY`.
    max_acceleration : float or array_like of shape (7,)
        Joint acceleration limits (rad/s²).
    speed : float
        Fraction of ``max_velocity`` used, in (0, 1].
    dt : float
        Sampling period (s); 0.02 is 50 Hz.

    Returns
    -------
    times : ndarray of shape (m,)
        Seconds, from 0, step ``dt`` (the last step may be shorter).
    q : ndarray of shape (m, 7)
        Configurations; ``q[0]`` and ``q[-1]`` are the path's ends.
    """
    qs = np.asarray(path.configurations if isinstance(path, JointPath) else path, dtype=np.float64)
    if qs.ndim != 2 or qs.shape[0] < 1:
        raise UsageError(f"expected a path of shape (n_waypoints, n_joints), got {qs.shape}")
    n_j = qs.shape[1]
    vmax = np.asarray(PANDA_MAX_VELOCITY if max_velocity is None else max_velocity, dtype=float)
    v = np.broadcast_to(vmax * float(speed), (n_j,))
    a = np.broadcast_to(np.asarray(max_acceleration, dtype=float), (n_j,))
    if not (np.all(v > 0) and np.all(a > 0) and dt > 0):
        raise UsageError("velocity, acceleration limits and dt must be positive")

    # per segment: duration, rate, acceleration, ramp time (all of the path parameter s)
    segs: list[tuple[float, float, float, float]] = []
    for k in range(qs.shape[0] - 1):
        d = np.abs(qs[k + 1] - qs[k])
        moving = d > 1e-12
        if not moving.any():
            continue
        sd = float(np.min(v[moving] / d[moving]))
        sa = float(np.min(a[moving] / d[moving]))
        if sd * sd / sa >= 1.0:  # triangle: never reaches the peak rate
            tr = math.sqrt(1.0 / sa)
            sd = sa * tr
            segs.append((2.0 * tr, sd, sa, tr))
        else:
            tr = sd / sa
            segs.append((tr + 1.0 / sd, sd, sa, tr))
    total = float(sum(s[0] for s in segs))
    n = math.floor(total / dt + 1e-9)
    times = np.arange(n + 1, dtype=np.float64) * dt
    if total - times[-1] > 1e-9:
        times = np.append(times, total)
    out = np.empty((times.size, n_j))
    starts = np.cumsum([0.0] + [s[0] for s in segs])
    seg_q = [k for k in range(qs.shape[0] - 1) if np.any(np.abs(qs[k + 1] - qs[k]) > 1e-12)]
    for i, t in enumerate(times):
        if not segs:
            out[i] = qs[0]
            continue
        k = int(np.searchsorted(starts, t, side="right") - 1)
        k = min(max(k, 0), len(segs) - 1)
        dur, sd, sa, tr = segs[k]
        tau = min(max(t - starts[k], 0.0), dur)
        if tau < tr:
            s = 0.5 * sa * tau * tau
        elif tau <= dur - tr:
            s = 0.5 * sa * tr * tr + sd * (tau - tr)
        else:
            r = dur - tau
            s = 1.0 - 0.5 * sa * r * r
        j = seg_q[k]
        out[i] = qs[j] + min(max(s, 0.0), 1.0) * (qs[j + 1] - qs[j])
    out[0], out[-1] = qs[0], qs[-1]
    return times, out


def cartesian_path(
    world: World,
    q_start: npt.ArrayLike,
    target_pose: Pose,
    steps: int = 10,
    *,
    link: str = "panda_grasptarget",
    ignore: Iterable[str] = (),
    fingers: float | None = None,
    tolerance: float = 1e-3,
    max_joint_step: float = 0.2,
) -> FloatArray | None:
    """A straight-line motion of ``link`` from its pose at ``q_start`` to ``target_pose``.

    The position is interpolated linearly and the orientation by slerp over ``steps``
    equal steps; each step is solved by IK warm-started from the previous configuration
    (no random restarts, so the arm does not jump to another branch).

    Parameters
    ----------
    world : World
    q_start : array_like of shape (7,)
    target_pose : Pose
        Goal pose of ``link`` in ``map``.
    steps : int
        Number of interpolation steps (≥ 1).
    ignore : iterable of str
        Bodies not collision-checked (e.g. the object being grasped).
    max_joint_step : float
        Largest allowed change of any joint between consecutive steps (rad).

    Returns
    -------
    ndarray of shape (steps + 1, 7) or None
        Configurations, the first being ``q_start``; None if a step has no IK solution,
        jumps, or collides.
    """
    if steps < 1:
        raise UsageError(f"steps must be >= 1, got {steps}")
    q0 = _as_q(q_start, "q_start")
    ign = tuple(ignore)
    f = world.fingers if fingers is None else float(fingers)
    start = world.forward_kinematics(q0, link, fingers=f)
    p0, p1 = np.asarray(start.position), np.asarray(target_pose.position)
    out = [q0]
    q = q0
    for k in range(1, steps + 1):
        u = k / steps
        pos = (1 - u) * p0 + u * p1
        orn = _slerp(start.orientation, target_pose.orientation, u)
        sol = world.inverse_kinematics(pos, orn, q, link=link, tolerance=tolerance, max_restarts=0)
        if sol is None or np.max(np.abs(sol - q)) > max_joint_step:
            return None
        if world.in_collision(sol, f, ignore=ign):
            return None
        out.append(sol)
        q = sol
    return np.array(out, dtype=np.float64)


def _slerp(a: Sequence[float], b: Sequence[float], u: float) -> tuple[float, ...]:
    qa, qb = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    d = float(np.dot(qa, qb))
    if d < 0:
        qb, d = -qb, -d
    if d > 0.9995:
        r = qa + u * (qb - qa)
    else:
        th = math.acos(d)
        r = (math.sin((1 - u) * th) * qa + math.sin(u * th) * qb) / math.sin(th)
    r = r / np.linalg.norm(r)
    return tuple(float(x) for x in r)
