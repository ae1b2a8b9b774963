"""Time-optimal timing with TOPP-RA, corners rounded where checked: :func:`time_parameterize`."""

from __future__ import annotations

import itertools
import math
import warnings
from typing import Any

import numpy as np
import numpy.typing as npt

from robomem.errors import UsageError
from robomem.plan.timing.free import IsFree
from robomem.plan.timing.limits import JointLimits
from robomem.plan.timing.paths import (
    _distance_to_path,
    _distinct,
    _path,
    _resolution,
    densify,
)
from robomem.plan.timing.trajectory import JointTrajectory

FloatArray = npt.NDArray[np.float64]


def _import_toppra() -> Any:
    # toppra's sources have invalid escape sequences: Python warns when it first compiles
    # them (a fresh install has no bytecode), which warnings-as-errors would turn fatal.
    # It also logs every solve at INFO level.
    import logging

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SyntaxWarning)
        warnings.simplefilter("ignore", DeprecationWarning)
        import toppra

    logging.getLogger("toppra").setLevel(logging.WARNING)
    return toppra


def _toppra(toppra: Any, path: Any, s: FloatArray, limits: JointLimits, grid: int) -> Any:
    """TOPP-RA's time-optimal, rest-to-rest parameterisation of a geometric path.

    The grid: ``grid`` equal intervals, the knots ``s`` and the midpoints between knots
    (the corners, between two knots, get grid points however small they are).
    """
    constraint = toppra.constraint
    velocity = constraint.JointVelocityConstraint(np.stack([-limits.velocity, limits.velocity], 1))
    acceleration = constraint.JointAccelerationConstraint(
        np.stack([-limits.acceleration, limits.acceleration], 1),
        discretization_scheme=constraint.DiscretizationType.Interpolation,
    )
    middles = 0.5 * (s[1:] + s[:-1])
    gridpoints = np.unique(np.concatenate([s, middles, np.linspace(s[0], s[-1], grid + 1)]))
    instance = toppra.algorithm.TOPPRA(
        [velocity, acceleration],
        path,
        gridpoints=gridpoints,
        solver_wrapper="seidel",
        parametrizer="ParametrizeConstAccel",
    )
    trajectory = instance.compute_trajectory(0.0, 0.0)
    if trajectory is None:
        raise UsageError("TOPP-RA found no time parameterisation of the path within the limits")
    return trajectory


def _blend_knots(qs: FloatArray, blend: FloatArray, spacing: float) -> FloatArray:
    """Points along the segments, ``blend[k]`` before and after corner ``k``, corners out.

    The radius at a corner is at most 0.4 of either segment's length; along a segment the
    points are at most ``spacing`` apart, so the spline is straight away from the corners.
    """
    lengths = np.linalg.norm(np.diff(qs, axis=0), axis=1)
    n = len(qs)
    radius = np.zeros(n)
    for k in range(1, n - 1):
        radius[k] = min(blend[k], 0.4 * lengths[k - 1], 0.4 * lengths[k])
    points = [qs[0]]
    for k in range(n - 1):
        a, b, length = qs[k], qs[k + 1], lengths[k]
        first, last = radius[k], length - radius[k + 1]
        pieces = max(1, math.ceil((last - first) / spacing))
        points.extend(
            a + d / length * (b - a)
            for d in np.linspace(first, last, pieces + 1)
            if d > 1e-12 and length - d > 1e-12
        )
    points.append(qs[-1])
    return _distinct(np.array(points))


def _spline(
    toppra: Any, qs: FloatArray, blend: FloatArray, spacing: float
) -> tuple[Any, FloatArray]:
    """The cubic spline path through the knots of :func:`_blend_knots`, and its length."""
    knots = _blend_knots(qs, blend, spacing)
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(knots, axis=0), axis=1))]
    return toppra.SplineInterpolator(s, knots, bc_type="natural"), s


def _within(limits: JointLimits, qd: FloatArray, qdd: FloatArray, tolerance: float) -> bool:
    """Whether every sampled velocity and acceleration is within ``1 + tolerance`` × limits."""
    return bool(
        np.all(np.abs(qd) <= limits.velocity * (1 + tolerance))
        and np.all(np.abs(qdd) <= limits.acceleration * (1 + tolerance))
    )


def _sample(trajectory: Any, dt: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    duration = float(trajectory.duration)
    times = np.arange(math.floor(duration / dt + 1e-9) + 1, dtype=np.float64) * dt
    if duration - times[-1] > 1e-9:
        times = np.append(times, duration)
    q = np.asarray(trajectory(times), dtype=np.float64)
    qd = np.asarray(trajectory(times, 1), dtype=np.float64)
    qdd = np.asarray(trajectory(times, 2), dtype=np.float64)
    qd[0] = qd[-1] = 0.0
    return times, q, qd, qdd


def time_parameterize(
    path: npt.ArrayLike,
    limits: JointLimits,
    *,
    is_free: IsFree | None = None,
    dt: float = 0.02,
    blend: float = 0.15,
    max_deviation: float | None = None,
    resolution: float = 0.05,
    retries: int = 2,
    spacing: float = 0.3,
    gridpoints: int = 100,
    limit_tolerance: float = 0.02,
) -> JointTrajectory:
    """A time-optimal trajectory along a joint path, rounding its corners where safe.

    A cubic spline (natural ends, chord-length parameter) through points on the path's
    segments, ``blend`` before and after each corner, is timed with TOPP-RA under the
    velocity and acceleration limits, starting and ending at rest, and sampled every
    ``dt``. A corner's rounding is accepted when the spline's samples nearest to it (at
    most ``resolution`` apart) are within ``max_deviation`` of the path's segments, within
    the position limits, and free (``is_free``, when given). Otherwise that corner's blend
    is halved, up to ``retries`` times; then the motion stops at that corner (the pieces
    between stops are timed from rest to rest, a straight piece exactly on its segment).

    Between TOPP-RA's grid points the acceleration of the path parameter is constant, so
    on a curve the joint velocities and accelerations can exceed the limits slightly
    between them. The samples are checked: when one exceeds ``1 + limit_tolerance``
    times a limit, the grid is refined (2×, then 4×), and then the piece is split at
    every corner. On a straight segment the joints' accelerations are the path
    parameter's scaled, so the limits hold up to rounding.

    Parameters
    ----------
    path : array_like of shape (n_waypoints, n_joints)
        Waypoints joined by straight (collision-checked) segments.
    limits : JointLimits
        The joints' limits; the waypoints must be within the position limits.
    is_free : IsFree, optional
        Checks the rounded corners. Without it only ``max_deviation`` bounds how far the
        motion leaves the checked segments.
    dt : float
        Sampling step (s); 0.02 is 50 Hz.
    blend : float
        How far before and after a corner the rounding begins (rad, joint space); 0 times
        the path segment by segment.
    max_deviation : float, optional
        Largest accepted distance from the path's segments (rad); default ``blend``.
    resolution : float
        Joint-space spacing (rad) of the samples checked for deviation and collisions.
    retries : int
        How many times a corner's blend is halved before the motion stops there.
    spacing : float
        Largest distance (rad) between the spline's points along a segment.
    gridpoints : int
        TOPP-RA grid intervals (over the whole path, or per segment for ``"linear"``);
        more is closer to time-optimal and slower.
    limit_tolerance : float
        How far (a fraction) a sampled velocity or acceleration of a rounded trajectory
        may exceed its limit.

    Returns
    -------
    JointTrajectory

    Raises
    ------
    UsageError
        A path that is not a finite ``(n, limits.dof)`` array, a waypoint outside the
        position limits, or a non-positive ``dt``, ``resolution``, ``spacing``.
    """
    qs = _path(path, limits.dof)
    outside = np.flatnonzero(np.any((qs < limits.lower - 1e-9) | (qs > limits.upper + 1e-9), 1))
    if outside.size:
        row = int(outside[0])
        raise UsageError(
            f"path[{row}] is outside the joint limits: {qs[row].tolist()} not within "
            f"{limits.lower.tolist()} … {limits.upper.tolist()}"
        )
    for what, value in (("dt", dt), ("spacing", spacing), ("limit_tolerance", limit_tolerance)):
        if not (math.isfinite(value) and value > 0):
            raise UsageError(f"{what} must be positive, got {value}")
    step = _resolution(resolution)
    if not (math.isfinite(blend) and blend >= 0):
        raise UsageError(f"blend must be >= 0, got {blend}")
    tolerance = blend if max_deviation is None else float(max_deviation)
    qs = _distinct(qs)
    if len(qs) == 1:
        zero = np.zeros_like(qs)
        return JointTrajectory(np.zeros(1), qs.copy(), zero, zero.copy())
    toppra = _import_toppra()
    checks = 0
    n = len(qs)
    radii = np.full(n, blend)
    stops = {0, n - 1} | (set(range(1, n - 1)) if blend == 0 else set())
    for attempt in range(retries + 1):
        failed: set[int] = set()
        for piece in _pieces(qs, stops):
            if len(piece) < 3:
                continue
            path_, s = _spline(toppra, qs[piece], radii[piece], spacing)
            # The geometric path at most `resolution` apart (its speed |dq/ds| is about 1).
            dense = np.asarray(path_(np.linspace(0.0, s[-1], math.ceil(s[-1] / (0.5 * step)) + 1)))
            # Each sample belongs to the corner nearest to it: a corner fails alone.
            corners = np.array(piece[1:-1])
            owner = corners[
                np.argmin(np.linalg.norm(dense[:, None, :] - qs[corners][None], axis=2), axis=1)
            ]
            near = _distance_to_path(dense, qs[piece])
            bad = (near > tolerance) | np.any((dense < limits.lower) | (dense > limits.upper), 1)
            for corner in corners:
                mine = owner == corner
                if bad[mine].any():
                    failed.add(int(corner))
                elif is_free is not None:
                    checks += int(mine.sum())
                    if not is_free(dense[mine]):
                        failed.add(int(corner))
        if not failed:
            break
        for corner in failed:
            radii[corner] /= 2
            if attempt == retries:
                stops.add(corner)
    return _timed(
        toppra, qs, stops, radii, limits, dt, spacing, gridpoints, limit_tolerance, step, checks
    )


def _pieces(qs: FloatArray, stops: set[int]) -> list[list[int]]:
    """The waypoints' indices split at the stops (each stop ends one piece, starts the next)."""
    ends = sorted(stops)
    return [list(range(a, b + 1)) for a, b in itertools.pairwise(ends)]


def _timed(
    toppra: Any,
    qs: FloatArray,
    stops: set[int],
    radii: FloatArray,
    limits: JointLimits,
    dt: float,
    spacing: float,
    grid: int,
    limit_tolerance: float,
    step: float,
    checks: int,
) -> JointTrajectory:
    """Each piece between two stops timed from rest to rest, all sampled every ``dt``.

    A rounded piece whose samples exceed the limits by more than ``limit_tolerance``
    after refining the grid is split at every corner (straight segments: exact).
    """
    timed: list[Any] = []
    pieces = _pieces(qs, stops)
    while pieces:
        piece = pieces.pop(0)
        if len(piece) == 2:
            s = np.array([0.0, float(np.linalg.norm(qs[piece[1]] - qs[piece[0]]))])
            line = toppra.SplineInterpolator(s, qs[piece], bc_type="natural")
            timed.append(_toppra(toppra, line, s, limits, grid))
            continue
        path_, s = _spline(toppra, qs[piece], radii[piece], spacing)
        for refine in (1, 2, 4):
            trajectory = _toppra(toppra, path_, s, limits, grid * refine)
            _, _, qd, qdd = _sample(trajectory, dt)
            if _within(limits, qd, qdd, limit_tolerance):
                timed.append(trajectory)
                break
        else:
            pieces[:0] = [[a, b] for a, b in itertools.pairwise(piece)]
    starts = np.r_[0.0, np.cumsum([float(p.duration) for p in timed])]
    total = float(starts[-1])
    times = np.arange(math.floor(total / dt + 1e-9) + 1, dtype=np.float64) * dt
    if total - times[-1] > 1e-9:
        times = np.append(times, total)
    which = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(timed) - 1)
    q, qd, qdd = (np.empty((len(times), qs.shape[1])) for _ in range(3))
    for k, piece_trajectory in enumerate(timed):
        rows = np.flatnonzero(which == k)
        if rows.size == 0:
            continue
        local = np.clip(times[rows] - starts[k], 0.0, float(piece_trajectory.duration))
        q[rows] = piece_trajectory(local)
        qd[rows] = piece_trajectory(local, 1)
        qdd[rows] = piece_trajectory(local, 2)
    q[0], q[-1] = qs[0], qs[-1]
    qd[0] = qd[-1] = 0.0
    rounded = len(timed) < len(qs) - 1
    deviation = 0.0
    if rounded:
        dense = densify(q, 0.5 * step)
        deviation = float(np.max(_distance_to_path(dense, qs)))
    return JointTrajectory(times, q, qd, qdd, "spline" if rounded else "linear", deviation, checks)
