"""The memory planner: a joint path from remembered motions, planned only where they fall short.

:class:`MemoryPlanner` answers "move the tool from this configuration to that pose" with
the motion knowledge base (:class:`robomem.kb.MotionKB`), a serial chain that solves IK
(:class:`robomem.kinematics.SerialChain`), a collision checker (:class:`CollisionChecker`:
``in_collision(q)``, ``motion_free(a, b, include_end=...)`` and the joint-space ``step``
of its dense motion checks, as :class:`robomem.sim.WorldChecker` has them) and a planner
to fall back on (:class:`Fallback`: OMPL's RRTConnect in :func:`rrt_connect_fallback`).

What it does, in order (the method measured as (c) in ``benches/bench_planning.py`` and
``docs/benchmarks.md``):

0. **Remembered paths.** The joint paths this planner remembered for the task
   (:meth:`MemoryPlanner.remember_path`, kept in the KB per robot and workcell), whose
   tip ends nearest the goal (within ``path_radius``, at most ``paths`` of them): each
   one's goal configuration re-solved by IK seeded from its own, the start joined to its
   second waypoint, and the whole checked coarse to fine; the first free is the answer.
1. **Recall.** The KB's motions whose start and end fit the tool's start and the goal
   (:meth:`~robomem.kb.MotionKB.query`, at most ``limit``), tried in the order of how far
   each one's last orientation is from the goal's, ties by the query's rank. Each is
   adapted to the start and goal (:func:`robomem.recall.adapt`), its orientations
   blended onto the start's and the goal's (:func:`blend_orientations`), and thinned to
   points ``spacing`` metres apart along its path.
2. **Joint paths, shortest first.** For each candidate, the IK solution of its points
   forward from the start configuration, and backward from each *goal posture* (a
   collision-free IK solution of the goal, seeded first from the postures that earlier
   plans in this workcell ended in: the posture memory), entered by a straight joint
   motion from the start or switched onto from the forward solution where that makes the
   whole shortest. The first candidate forward alone is tried first (most open-table and
   cluttered problems end there); then, ``batch`` candidates at a time, every option
   shortest first; then the same with ``extra_postures`` more postures. Before all of
   them (``direct``), a straight joint motion from the start to the goal (to where the
   first candidate's forward solution ends, or to the IK solution found from the start,
   the quicker first): free, it is the answer (no corner to slow down at).
3. **Checks, cheap first.** A joint path is checked at the configurations of its last
   quarter first, from the goal back (where an approach meets the shelf or the clutter),
   then thinned (Douglas–Peucker in joint space, ``thin_tolerance`` rad) and its motions
   checked coarse to fine (:func:`coarse_to_fine`): a path that collides costs a few
   checks.
4. **Repair.** When no joint path is free as a whole, each candidate's longest free start
   (from the start configuration) and end (from a free goal configuration) are found by
   IK with every configuration checked (:func:`robomem.kinematics.validate_path`); when
   they meet by a free straight motion the joined path is the answer; else the fallback
   plans from the end of the longest free start to the start of its free end.
5. **Memory grows.** The goal configuration of every path found goes to the front of the
   posture memory (when it is at least 0.3 rad from those there), for the next plan; and
   :meth:`MemoryPlanner.remember` turns a path found into a motion of the KB (and an
   episode of a store) and, shortened offline (``offline_attempts`` shortcut attempts,
   outside any planning budget), into a remembered joint path (step 0): the next
   problem like it is answered from memory, without relearning the rest (as OMPL's
   Thunder keeps every solved path).
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from robomem.errors import UsageError
from robomem.plan.memory.paths import (
    blend_orientations,
    by_arc_length,
    coarse_to_fine,
    thin,
    thinned,
)
from robomem.plan.memory.protocols import CollisionChecker, Fallback, GoalSolver
from robomem.plan.memory.result import PlanResult, Source
from robomem.plan.memory.settings import PlannerSettings

if TYPE_CHECKING:
    from robomem.kb import MotionKB
    from robomem.kinematics import SerialChain
    from robomem.plan.timing import JointLimits

FloatArray = npt.NDArray[np.float64]


class MemoryPlanner:
    """Plan joint paths from the motions of a knowledge base (the module docstring).

    Parameters
    ----------
    kb : MotionKB
        The motions to recall.
    chain : SerialChain
        The arm from the motions' reference frame (its base link) to their moving frame
        (its tip link): IK of the goal and along the candidates, FK of the start.
    checker : CollisionChecker
        Checks configurations and straight joint motions.
    fallback : Fallback, optional
        Plans what memory does not cover; without one, a problem that needs it has no
        answer (``PlanResult.path is None``).
    goal_solver : callable, optional
        ``goal_solver(position, orientation, seed)``: a collision-free goal configuration
        when the chain's own restarts find none (e.g. the simulator's IK with collision
        checks), used before the fallback.
    settings : PlannerSettings
        The tuning (defaults: what ``docs/benchmarks.md`` measured).
    postures : sequence of array, optional
        Goal configurations remembered from earlier plans in this workcell, the latest
        first (:attr:`postures` after earlier plans).
    workcell : str, optional
        Keep the posture memory in the KB under this workcell (and ``robot``): the
        postures remembered there are loaded (after ``postures``), and each new one is
        stored (:meth:`robomem.kb.MotionKB.add_posture`; a read-only KB keeps them in
        memory only). Without it the memory lives as long as the planner.
    robot : str
        The robot key of the stored posture memory.
    limits : JointLimits, optional
        With them, every path found is post-processed into a time-parameterised
        trajectory (:attr:`PlanResult.trajectory`; shortcut and smoothed, its samples
        checked, timed by TOPP-RA; ``post_process_attempts`` shortcut attempts), timed as
        part of the plan.
    """

    def __init__(
        self,
        kb: MotionKB,
        chain: SerialChain,
        checker: CollisionChecker,
        *,
        fallback: Fallback | None = None,
        goal_solver: GoalSolver | None = None,
        settings: PlannerSettings | None = None,
        postures: Sequence[npt.ArrayLike] = (),
        workcell: str | None = None,
        robot: str = "",
        limits: JointLimits | None = None,
        post_process_attempts: int = 10,
    ) -> None:
        self.kb, self.chain, self.checker = kb, chain, checker
        self.fallback = fallback
        self.goal_solver = goal_solver
        self.settings = settings or PlannerSettings()
        n = len(chain.lower)
        self.n_joints = n
        #: The posture memory: goal configurations of the paths found, each at least
        #: ``posture_separation`` from those before it, the latest first.
        self.postures: list[FloatArray] = [self._joints(q, "posture") for q in postures]
        self.workcell, self.robot = workcell, robot
        self.limits, self.post_process_attempts = limits, post_process_attempts
        if workcell is not None:
            stored = kb.postures(robot=robot, workcell=workcell)
            self.postures += [q for q in stored if q.shape == (n,)]
        #: The path memory: per task, the joint paths remembered (:meth:`remember_path`),
        #: the latest first, each with its tip's end position (loaded from the KB, when
        #: the planner has a workcell, at the first plan of the task).
        self.paths: dict[str, list[tuple[FloatArray, FloatArray]]] = {}

    def _paths(self, task: str) -> list[tuple[FloatArray, FloatArray]]:
        if task not in self.paths:
            stored = []
            if self.workcell is not None:
                stored = self.kb.joint_paths(robot=self.robot, workcell=self.workcell, task=task)
            n = self.n_joints
            self.paths[task] = [(w, self.chain.fk(w[-1])[0]) for w in stored if w.shape[1] == n]
        return self.paths[task]

    def remember_path(self, path: npt.ArrayLike, *, task: str, seed: int = 0) -> FloatArray:
        """Shorten a free joint path offline and keep it in the path memory of ``task``
        (first), stored in the KB when the planner has a workcell; the shortened path.

        Shortened by :func:`robomem.plan.timing.shortcut` (``offline_attempts`` attempts,
        every new motion checked at half the checker's step): the time a planner does not
        have at run time, spent once for every later use.
        """
        from robomem.plan.timing import is_free_from, shortcut

        w = np.asarray(path, dtype=np.float64)
        if w.ndim != 2 or w.shape[1] != self.n_joints or len(w) < 2:
            raise UsageError(
                f"a joint path must be at least 2 waypoints of {self.n_joints} joints, got "
                f"shape {w.shape}"
            )
        short = shortcut(
            w,
            is_free_from(self.checker),
            seed=seed,
            attempts=self.settings.offline_attempts,
            resolution=self.checker.step / 2,
        ).path
        if len(short) < 2:  # start and goal the same configuration
            short = np.vstack([short, short])
        self._paths(task).insert(0, (short, self.chain.fk(short[-1])[0]))
        if self.workcell is not None and not self.kb.readonly:
            self.kb.add_joint_path(short, robot=self.robot, workcell=self.workcell, task=task)
        return short

    def remember_posture(self, q: FloatArray) -> bool:
        """Put ``q`` at the front of the posture memory unless one there is within
        ``posture_separation``; stored in the KB when the planner has a workcell. Whether
        it was new."""
        sep = self.settings.posture_separation
        if any(np.linalg.norm(q - w) < sep for w in self.postures):
            return False
        self.postures.insert(0, np.array(q, dtype=np.float64))
        if self.workcell is not None and not self.kb.readonly:
            self.kb.add_posture(q, robot=self.robot, workcell=self.workcell)
        return True

    def _joints(self, q: npt.ArrayLike, name: str) -> FloatArray:
        a = np.asarray(q, dtype=np.float64)
        if a.shape != (self.n_joints,) or not np.all(np.isfinite(a)):
            raise UsageError(
                f"{name} must be {self.n_joints} finite joint values, got shape {a.shape}"
            )
        return a.copy()

    # -- goal postures

    def free_goal(
        self, goal_p: FloatArray, goal_q: FloatArray, first: FloatArray | None
    ) -> FloatArray | None:
        """A collision-free IK solution of the goal: ``first`` if free, else restarts."""
        if first is not None and not self.checker.in_collision(first):
            return first
        found = self.goal_postures(goal_p, goal_q, 1, remembered=False)
        return found[0] if found else None

    def goal_postures(
        self, goal_p: FloatArray, goal_q: FloatArray, count: int, *, remembered: bool = True
    ) -> list[FloatArray]:
        """Up to ``count`` distinct collision-free IK solutions of the goal, seeded first
        (unless not ``remembered``) from the latest ``settings.postures`` remembered, then
        from up to ``settings.goal_restarts`` random ones (a fixed generator: the same
        problem gives the same postures)."""
        cfg = self.settings
        rng = np.random.default_rng(0)
        lo, hi = self.chain.lower, self.chain.upper
        found: list[FloatArray] = []
        seeds = list(self.postures[: cfg.postures]) if remembered else []
        for attempt in range(cfg.goal_restarts + len(seeds)):
            if len(found) == count:
                break
            seed = seeds[attempt] if attempt < len(seeds) else rng.uniform(lo, hi)
            q = self.chain.solve(goal_p, goal_q, seed, rng_seed=attempt)
            if q is None or any(np.linalg.norm(q - f) < cfg.posture_separation for f in found):
                continue
            if not self.checker.in_collision(q):
                found.append(q)
        return found

    # -- joint paths of a candidate

    def _options(
        self,
        start: FloatArray,
        item: Any,
        points: FloatArray,
        orients: FloatArray,
        fwd: FloatArray | None,
        postures: list[FloatArray],
        *,
        forward: bool = True,
    ) -> list[tuple[float, Any, FloatArray, str]]:
        """The joint paths that follow one candidate's hand path, with their lengths:
        ``fwd`` (the IK solution forward from the start; None: unreachable), unless not
        ``forward``; and backward from each goal posture, entered at the point of the
        path's first half that makes the whole shortest, either by a straight joint motion
        from the start or from the forward solution of that point (the second half, the
        approach, is always followed in the goal's posture)."""
        n = len(points)
        out = []
        head = np.zeros(0)
        if fwd is not None:
            head = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(fwd, axis=0), axis=1))])
            if forward:
                out.append((float(head[-1]), item, fwd, "forward"))
        for g, q in enumerate(postures):
            bj, bok = self.chain.solve_path(points[::-1], orients[::-1], q)
            if not np.all(bok):
                continue
            back = np.array(bj)[::-1]
            back[-1] = q
            seg = np.linalg.norm(np.diff(back, axis=0), axis=1)
            rest = np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]])
            cost = (np.linalg.norm(back - start, axis=1) + rest)[: n // 2 + 1]
            i = int(np.argmin(cost))
            path = np.vstack([start[np.newaxis, :], back[i:]])
            out.append((float(cost[i]), item, path, f"posture {g} from {i}/{n}"))
            if fwd is not None:
                via = (head + np.linalg.norm(back - fwd, axis=1) + rest)[1 : n // 2 + 1]
                j = 1 + int(np.argmin(via))
                path = np.vstack([fwd[: j + 1], back[j:]])
                out.append((float(via[j - 1]), item, path, f"posture {g} switched at {j}/{n}"))
        return out

    def _free(self, path: FloatArray, *, goal_free: bool) -> FloatArray | None:
        """The path thinned, if it is free; else None (the module docstring, step 3)."""
        n = len(path)
        quarter = max(1, (n - 1) // 4)
        screen = path[n - quarter : n - 1] if goal_free else path[n - quarter :]
        if any(self.checker.in_collision(q) for q in screen[::-1]):
            return None
        kept = path[thin(path, self.settings.thin_tolerance)]
        return kept if coarse_to_fine(self.checker, kept[::-1], self.settings.coarse) else None

    def _validate(self, points: FloatArray, orients: FloatArray, seed: FloatArray) -> Any:
        """IK along the points from ``seed``, every configuration collision-checked."""
        from robomem.kinematics import validate_path

        return validate_path(
            points,
            self.chain,
            orientations=orients,
            seed=seed,
            max_unreachable=1.0,
            collision=self.checker,
        )

    # -- experience

    def remember(
        self,
        result: PlanResult,
        *,
        task: str,
        frame: str,
        reference: str,
        robot: str = "",
        times: npt.ArrayLike | None = None,
        store: str | Path | None = None,
        spacing: float = 0.05,
    ) -> int:
        """Keep a path found as a motion of the KB (a one-member stereotype, as
        :func:`robomem.learn.learn` keeps an episode that no cluster takes), and its joint
        path, shortened offline, in the path memory (:meth:`remember_path`); the motion's
        id.

        The tip's path is the chain's FK along the joint path (the timed trajectory's
        samples when the plan has one), each straight joint motion cut into steps of at
        most ``spacing`` rad; its times are the trajectory's, or ``times`` (one a
        waypoint) spread over the steps, or else the joint path's arc length at 1 rad/s.
        With ``store``, the same trajectory is written into that episode store
        (``meta``: a ``plan-…`` task id, the task kind, outcome ``"succeeded"`` (a
        planned path, free by the checker), and the plan's source).

        Raises
        ------
        UsageError
            A result without a path; ``times`` not one increasing value a waypoint.
        StoreError
            The KB is read-only.
        """
        import uuid

        from robomem.average import stereotype
        from robomem.model import Trajectory

        if result.path is None:
            raise UsageError(f"nothing to remember: the plan found no path ({result.how})")
        path = np.asarray(result.path, dtype=np.float64)
        if result.trajectory is not None and times is None:
            # The motion as it is executed: the timed trajectory's samples.
            path = np.asarray(result.trajectory.positions, dtype=np.float64)
            times = result.trajectory.times
        lengths = np.linalg.norm(np.diff(path, axis=0), axis=1)
        if times is None:
            at = np.concatenate([[0.0], np.cumsum(lengths)])
        else:
            at = np.asarray(times, dtype=np.float64)
            if at.shape != (len(path),) or not np.all(np.diff(at) > 0):
                raise UsageError(
                    f"times must be {len(path)} increasing values, one a waypoint of the path"
                )
        joints, stamps = [path[0]], [float(at[0])]
        for k, (a, b) in enumerate(itertools.pairwise(path)):
            steps = max(1, math.ceil(float(lengths[k]) / spacing))
            for t in range(1, steps + 1):
                joints.append(a + (t / steps) * (b - a))
                stamps.append(float(at[k] + (t / steps) * (at[k + 1] - at[k])))
        poses = [self.chain.fk(q) for q in joints]
        keep = np.concatenate([[True], np.diff(stamps) > 0])
        times_out = np.asarray(stamps)[keep]
        positions = np.array([p for p, _ in poses])[keep]
        orientations = np.array([o for _, o in poses])[keep]
        task_id = f"plan-{uuid.uuid4().hex[:12]}"
        traj = Trajectory(
            times_out - times_out[0],
            positions,
            orientations,
            frame=frame,
            reference=reference,
            meta={
                "task_id": task_id,
                "context": task,
                "outcome": "succeeded",
                "plan_source": result.source,
            },
        )
        if store is not None:
            from robomem.io.store import write_episodes

            write_episodes(store, [traj])
        motion = self.kb.add(
            stereotype([traj]), task=task, frame=frame, reference=reference, robot=robot
        )
        self.remember_path(result.path, task=task)
        return motion

    # -- planning

    def plan(
        self,
        start_joints: npt.ArrayLike,
        goal_position: npt.ArrayLike,
        goal_orientation: npt.ArrayLike,
        *,
        task: str,
        frame: str,
        reference: str | None = None,
        robot: str | None = None,
        seed: int = 0,
    ) -> PlanResult:
        """A free joint path from ``start_joints`` to a configuration that puts the
        chain's tip at the goal pose (in the chain's base frame; orientation
        ``(x, y, z, w)``), from the KB's motions of ``task`` and ``frame`` (and
        ``reference``, ``robot``), repaired by the fallback where they fall short.

        ``seed`` seeds the fallback. The goal configuration of a path found is remembered
        in :attr:`postures`.

        Raises
        ------
        UsageError
            A start of the wrong width, not finite, outside the joint limits or in
            collision; a goal pose that is not finite, whose quaternion's norm is not
            within 1e-3 of 1 (it is normalised), or whose position is beyond the chain's
            :attr:`~robomem.kinematics.SerialChain.reach`.
        """
        from robomem.recall import adapt

        cfg = self.settings
        begin = time.perf_counter()
        start = self._joints(start_joints, "start_joints")
        goal_p = np.asarray(goal_position, dtype=np.float64)
        goal_q = np.asarray(goal_orientation, dtype=np.float64)
        if goal_p.shape != (3,) or not np.all(np.isfinite(goal_p)):
            raise UsageError(f"goal position must be 3 finite numbers, got {goal_p.tolist()}")
        if goal_q.shape != (4,) or not np.all(np.isfinite(goal_q)):
            raise UsageError(f"goal orientation must be 4 finite numbers, got {goal_q.tolist()}")
        norm = float(np.linalg.norm(goal_q))
        if abs(norm - 1.0) > 1e-3:  # a quaternion typed to 4 decimals is within 1e-3
            raise UsageError(
                f"goal orientation must be a unit quaternion (x, y, z, w), got "
                f"{goal_q.tolist()} of norm {norm:.6g}"
            )
        goal_q = goal_q / norm
        distance = float(np.linalg.norm(goal_p))
        if distance > self.chain.reach:
            raise UsageError(
                f"goal position {goal_p.tolist()} is {distance:.3f} m from "
                f"{self.chain.base_link}'s origin, out of the reach of the chain to "
                f"{self.chain.tip_link} ({self.chain.reach:.3f} m at most)"
            )
        if np.any(start < self.chain.lower - 1e-9) or np.any(start > self.chain.upper + 1e-9):
            raise UsageError(f"start_joints {start.tolist()} are outside the joint limits")
        if self.checker.in_collision(start):
            raise UsageError(f"start_joints {start.tolist()} are in collision")
        start_p, start_q = self.chain.fk(start)
        stages: dict[str, float] = {}
        tried: list[str] = []

        def done(path: FloatArray | None, source: Source, how: str) -> PlanResult:
            trajectory = None
            if path is not None and self.limits is not None:
                from robomem.plan.timing import is_free_from, post_process

                t0 = time.perf_counter()
                trajectory = post_process(
                    path,
                    self.limits,
                    is_free_from(self.checker),
                    seed=seed,
                    attempts=self.post_process_attempts,
                    resolution=self.checker.step,
                )
                stages["post-process"] = time.perf_counter() - t0
            seconds = time.perf_counter() - begin
            if path is not None:
                self.remember_posture(path[-1])
            return PlanResult(path, source, how, tried, seconds, stages, trajectory)

        t0 = time.perf_counter()
        remembered = self._paths(task)
        if remembered:
            near = sorted(
                (float(np.linalg.norm(end - goal_p)), i) for i, (_, end) in enumerate(remembered)
            )
            for distance, i in near[: cfg.paths]:
                if distance > cfg.path_radius:
                    break
                w = remembered[i][0]
                # From its own end only: a restart elsewhere would not follow the path.
                q = self.chain.solve(goal_p, goal_q, w[-1], restarts=0)
                if q is None or self.checker.in_collision(q):
                    tried.append(f"path {i}: no free goal configuration near its end")
                    continue
                candidate = np.vstack([start[np.newaxis, :], w[1:-1], q[np.newaxis, :]])
                if coarse_to_fine(self.checker, candidate[::-1], cfg.coarse):
                    tried.append(f"path {i}: remembered")
                    stages["remembered paths"] = time.perf_counter() - t0
                    return done(candidate, "memory", "remembered")
                tried.append(f"path {i}: collides")
            stages["remembered paths"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        from robomem.kb import UnknownKeyError

        try:
            found = self.kb.query(
                start_p,
                goal_p,
                task=task,
                frame=frame,
                reference=reference,
                robot=robot,
                eps_delta=cfg.eps_delta,
                limit=cfg.limit,
            )
        except UnknownKeyError as exc:  # nothing remembered yet: the fallback plans
            found = []
            tried.append(f"memory: {exc}")
        stages["recall"] = time.perf_counter() - t0
        prepared: dict[int, tuple[FloatArray, FloatArray, FloatArray | None]] = {}

        def points_of(k: int) -> tuple[FloatArray, FloatArray, FloatArray | None]:
            """Candidate k's points, orientations and IK forward from the start (None when
            a point is unreachable), computed when first asked for."""
            if k not in prepared:
                motion = adapt(found[k].motion.stereotype, start_p, goal_p)
                positions = np.asarray(motion.positions)
                if motion.orientations is None:
                    raise UsageError(f"motion {found[k].id} has no orientations to follow")
                quats = blend_orientations(motion.orientations, positions, start_q, goal_q)
                picked = by_arc_length(positions, cfg.spacing)
                points, orients = positions[picked], quats[picked]
                joints, ok = self.chain.solve_path(points, orients, start)
                fwd = np.array(joints) if np.all(ok) else None
                if fwd is not None:
                    fwd[0] = start
                prepared[k] = (points, orients, fwd)
            return prepared[k]

        def turn(k: int) -> float:
            last = found[k].motion.stereotype.orientations
            if last is None:
                return math.pi
            return 2.0 * math.acos(min(1.0, abs(float(np.dot(last[-1], goal_q)))))

        candidates = [(found[k], k) for k in sorted(range(len(found)), key=turn)]
        forwarded: set[int] = set()

        def first_free(group: Sequence[tuple[Any, int]], postures: list[FloatArray]) -> Any:
            options = []
            for item, k in group:
                options += self._options(
                    start, item, *points_of(k), postures, forward=k not in forwarded
                )
                forwarded.add(k)
            options.sort(key=lambda o: o[0])
            for _, item, path, how in options:
                kept = self._free(path, goal_free=how != "forward")
                if kept is not None:
                    tried.append(f"{item.id}: {how}")
                    return kept
            return None

        t0 = time.perf_counter()
        if candidates and cfg.direct:
            # A straight joint motion to the goal, when it is free, is shorter and has no
            # corner to slow down at: to where the first candidate ends, or to the goal
            # configuration IK finds from the start itself, the quicker first (the
            # slowest joint's travel over its speed limit decides a straight motion).
            fwd = points_of(candidates[0][1])[2]
            ends = [
                q for q in (self.chain.solve(goal_p, goal_q, start, restarts=0),) if q is not None
            ]
            ends += [fwd[-1]] if fwd is not None else []
            speed = self.limits.velocity if self.limits is not None else np.ones(self.n_joints)
            ends.sort(key=lambda q: float(np.max(np.abs(q - start) / speed)))
            for q in ends:
                direct = np.vstack([start, q])
                if not self.checker.in_collision(q) and coarse_to_fine(
                    self.checker, direct[::-1], cfg.coarse
                ):
                    tried.append(f"{candidates[0][0].id}: direct")
                    stages["whole paths"] = time.perf_counter() - t0
                    return done(direct, "memory", "direct")
        path = first_free(candidates[:1], []) if candidates else None
        # Goal postures serve the candidates' backward options only: none without one.
        more_needed = path is None and bool(candidates)
        postures = self.goal_postures(goal_p, goal_q, cfg.postures) if more_needed else []
        for at in range(0, len(candidates), cfg.batch) if more_needed else ():
            path = first_free(candidates[at : at + cfg.batch], postures)
            if path is not None:
                break
        if path is None and candidates and cfg.extra_postures:
            more = self.goal_postures(goal_p, goal_q, cfg.postures + cfg.extra_postures)
            sep = cfg.posture_separation
            extra = [q for q in more if all(np.linalg.norm(q - f) >= sep for f in postures)]
            for at in range(0, len(candidates), cfg.batch) if extra else ():
                path = first_free(candidates[at : at + cfg.batch], extra)
                if path is not None:
                    break
        stages["whole paths"] = time.perf_counter() - t0
        if path is not None:
            return done(path, "memory", "whole")

        # Second pass, none is free as a whole: the longest free start and end of each,
        # joined where they meet.
        t0 = time.perf_counter()
        best: tuple[int, FloatArray, FloatArray] | None = None
        for item, k in candidates:
            points, orients, _ = points_of(k)
            n = len(points)
            fwd_check = self._validate(points, orients, start)
            joints = fwd_check.joints.copy()
            joints[0] = start
            kf = int(np.argmin(fwd_check.reachable)) if not fwd_check.reachable.all() else n
            if kf == n:
                kept, covered = thinned(self.checker, joints, cfg.thin_tolerance)
                if covered == n:
                    tried.append(f"{item.id}: whole")
                    stages["repair"] = time.perf_counter() - t0
                    return done(kept, "memory", "whole")
                kf = covered
            q_goal = self.free_goal(goal_p, goal_q, joints[-1] if fwd_check.reachable[-1] else None)
            back, kb = joints, n
            if q_goal is not None:
                bwd = self._validate(points[::-1], orients[::-1], q_goal)
                back = bwd.joints[::-1].copy()
                back[-1] = q_goal
                ok = bwd.reachable
                kb = n - (int(np.argmin(ok)) if not ok.all() else n)
                joins = ([0] if kb == 0 else []) + list(range(max(kb, 1), kf))
                for i in joins:
                    a = start if i == 0 else joints[i]
                    if not self.checker.motion_free(a, back[i], include_end=False):
                        continue
                    head, got = (
                        thinned(self.checker, joints[: i + 1], cfg.thin_tolerance)
                        if i
                        else (a[None], 1)
                    )
                    tail, complete = thinned(self.checker, back[i:], cfg.thin_tolerance)
                    if got == i + 1 and complete == n - i:
                        tried.append(f"{item.id}: joined at {i}/{n}")
                        joined = np.vstack([head, tail[int(i == 0) :]] if i else [a[None], tail])
                        stages["repair"] = time.perf_counter() - t0
                        return done(joined, "memory", "joined")
            tried.append(f"{item.id}: start {kf}/{n}, end {n - kb}/{n}")
            if kf > 0 and (best is None or kf + n - kb > len(best[1]) + len(best[2])):
                best = (kf, joints[:kf], back[kb:])
        stages["repair"] = time.perf_counter() - t0

        # The rest by the fallback: from the end of the longest free start to its free end.
        t0 = time.perf_counter()
        prefix = best[1] if best is not None else start[np.newaxis, :]
        suffix = best[2] if best is not None else np.zeros((0, self.n_joints))
        source: Source = "memory+planner" if best is not None else "planner"
        if len(suffix) == 0:
            q_end = self.free_goal(goal_p, goal_q, self.chain.solve(goal_p, goal_q, prefix[-1]))
            if q_end is None and self.goal_solver is not None:
                q_end = self.goal_solver(goal_p, goal_q, seed)
            if q_end is None:
                stages["fallback"] = time.perf_counter() - t0
                return done(None, "none", "no goal IK")
            suffix = q_end[np.newaxis, :]
        if self.fallback is None:
            stages["fallback"] = time.perf_counter() - t0
            return done(None, "none", "memory falls short and there is no fallback planner")
        head, _ = thinned(self.checker, prefix, cfg.thin_tolerance)
        tail_back, _ = thinned(self.checker, suffix[::-1], cfg.thin_tolerance)
        tail = tail_back[::-1]
        rest = self.fallback(head[-1], tail[0], seed=seed)
        stages["fallback"] = time.perf_counter() - t0
        if rest is None:
            return done(None, "none", "no plan within the time limit")
        return done(np.vstack([head, rest[1:-1], tail]), source, "planned")
