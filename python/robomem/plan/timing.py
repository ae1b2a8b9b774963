"""Post-processing shared by every planner: shortcutting, smoothing, time-optimal timing.

A planner (OMPL's RRTConnect, the memory planner) gives a piecewise-linear joint path: its
waypoints are joined by straight joint-space segments that were checked for collisions.
Executing it as it is means stopping at every waypoint. Three steps make it fast:

1. :func:`shortcut` joins random pairs of points of the path by a straight segment when
   that segment is collision free (checked densely through an :class:`IsFree` callable),
   so detours and zig-zags go.
2. :func:`time_parameterize` smooths the corners: a cubic spline through points on the
   segments, ``blend`` rad before and after each corner (the corner itself is left out),
   so the motion rounds each corner within about ``blend`` of it instead of stopping.
3. It times the spline time-optimally under the joint velocity and acceleration limits
   with TOPP-RA (the ``toppra`` package: reachability analysis on a grid of the path
   parameter, constant acceleration between grid points) and samples it at a fixed
   control rate.

The spline leaves the checked segments near the corners, so it is checked corner by
corner: its samples (at most ``resolution`` apart in joint space) near each corner must
stay within ``max_deviation`` of the path's segments, within the joint limits and, when
``is_free`` is given, be free. Where they are not, that corner's blend is halved
(``retries`` times), and then the motion stops at that corner: the path is split there
and each piece is timed from rest to rest, a straight segment exactly on the path. When
every corner is a stop, ``interpolation == "linear"``: never a corner cut unchecked.

:func:`post_process` does all three and checks the result whole: a shortcut or a rounded
corner that passed its own discrete checks can still graze an obstacle between them, and
then the planned path itself is timed, at rest at every waypoint.

Why TOPP-RA and not ruckig: ruckig's open-source version times a motion between two
states (intermediate waypoints are in its commercial version or its cloud service only),
and without waypoints it does not follow the path: a collision-checked path can only be
kept by stopping at every waypoint, the very thing to avoid. TOPP-RA times a given path
geometry, so the spline (checked as above) is followed as it is. It bounds velocity and
acceleration, not jerk: :attr:`JointLimits.jerk` is kept for tools that do.

>>> import numpy as np
>>> limits = JointLimits(
...     lower=[-3.0, -3.0], upper=[3.0, 3.0], velocity=[1.0, 1.0], acceleration=[2.0, 2.0]
... )
>>> trajectory = time_parameterize([[0.0, 0.0], [2.0, 0.0]], limits)
>>> round(trajectory.duration, 2)  # 0.5 s up to 1 rad/s, 1.5 s cruise, 0.5 s down
2.5
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple, Protocol

import numpy as np
import numpy.typing as npt

from robomem.errors import FormatError, UsageError
from robomem.kinematics import CollisionChecker

__all__ = [
    "PANDA_ACCELERATION",
    "PANDA_JERK",
    "IsFree",
    "JointLimits",
    "JointTrajectory",
    "Shortcut",
    "densify",
    "is_free_from",
    "post_process",
    "shortcut",
    "time_parameterize",
]

FloatArray = npt.NDArray[np.float64]

#: Franka Emika Panda joint acceleration limits (rad/s², joints 1–7): the "q̈_max" row of
#: the limits table in the Franka Control Interface documentation ("Robot and interface
#: specifications"). The URDF has velocity limits only.
PANDA_ACCELERATION: tuple[float, ...] = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
#: Franka Emika Panda joint jerk limits (rad/s³, joints 1–7): the "q⃛_max" row of the same
#: table.
PANDA_JERK: tuple[float, ...] = (7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0)
_PANDA_JOINT = re.compile(r"panda_joint([1-7])$")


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


# --- limits ---------------------------------------------------------------------------------


def _per_joint(value: npt.ArrayLike, n: int, what: str, *, positive: bool) -> FloatArray:
    try:
        array = np.array(np.broadcast_to(np.asarray(value, dtype=np.float64), (n,)))
    except (TypeError, ValueError) as err:
        raise UsageError(f"{what} must be one number or {n} numbers: {err}") from None
    if positive and not np.all(np.isfinite(array) & (array > 0)):
        raise UsageError(f"{what} must be finite and positive, got {array.tolist()}")
    return array


@dataclass(frozen=True)
class JointLimits:
    """Position, velocity, acceleration (and optionally jerk) limits of each joint.

    Parameters
    ----------
    lower, upper : array_like of shape (n,)
        Position limits (rad, or m for prismatic joints); ``-inf``/``inf`` for continuous
        joints.
    velocity, acceleration : float or array_like of shape (n,)
        Speed limits (rad/s) and acceleration limits (rad/s²), finite and positive.
    jerk : float or array_like of shape (n,), optional
        Jerk limits (rad/s³); :func:`time_parameterize` does not bound jerk.
    names : sequence of str, optional
        The joints' names, for messages.

    Raises
    ------
    UsageError
        Shapes that disagree, a limit that is not positive and finite, or ``lower >
        upper``.
    """

    lower: FloatArray
    upper: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    jerk: FloatArray | None = None
    names: tuple[str, ...] = field(default=())

    def __init__(
        self,
        lower: npt.ArrayLike,
        upper: npt.ArrayLike,
        velocity: npt.ArrayLike,
        acceleration: npt.ArrayLike,
        jerk: npt.ArrayLike | None = None,
        names: Sequence[str] = (),
    ) -> None:
        lo = np.array(lower, dtype=np.float64).reshape(-1)
        hi = np.array(upper, dtype=np.float64).reshape(-1)
        n = lo.size
        if n == 0 or hi.shape != (n,):
            raise UsageError(
                f"lower and upper must have one value per joint, got shapes {np.shape(lower)} "
                f"and {np.shape(upper)}"
            )
        if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo > hi):
            raise UsageError(f"joint limits must have lower <= upper, got {lo} and {hi}")
        if names and len(names) != n:
            raise UsageError(f"{len(names)} joint names for {n} joints")
        values = {
            "lower": lo,
            "upper": hi,
            "velocity": _per_joint(velocity, n, "velocity limits", positive=True),
            "acceleration": _per_joint(acceleration, n, "acceleration limits", positive=True),
            "jerk": None if jerk is None else _per_joint(jerk, n, "jerk limits", positive=True),
            "names": tuple(names),
        }
        for key, value in values.items():
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
            object.__setattr__(self, key, value)

    @property
    def dof(self) -> int:
        """The number of joints."""
        return int(self.lower.size)

    def scaled(self, velocity: float = 1.0, acceleration: float = 1.0) -> JointLimits:
        """The same limits with velocity and acceleration (and jerk) scaled, in (0, 1]."""
        for what, factor in (("velocity", velocity), ("acceleration", acceleration)):
            if not (math.isfinite(factor) and 0.0 < factor <= 1.0):
                raise UsageError(f"{what} scale must be in (0, 1], got {factor}")
        return JointLimits(
            self.lower,
            self.upper,
            self.velocity * velocity,
            self.acceleration * acceleration,
            None if self.jerk is None else self.jerk * acceleration,
            self.names,
        )

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        base_link: str,
        tip_link: str,
        *,
        acceleration: npt.ArrayLike | None = None,
        jerk: npt.ArrayLike | None = None,
    ) -> JointLimits:
        """The limits of the movable joints from ``base_link`` to ``tip_link`` in a URDF.

        The chain is found and its positions limits are read as
        :meth:`robomem.kinematics.SerialChain.from_urdf` reads them (same errors); the
        speed limits are each joint's ``<limit velocity>``. URDF has no acceleration or
        jerk limits: they are arguments.

        Parameters
        ----------
        path : str or Path
            The URDF file.
        base_link, tip_link : str
            The ends of the chain.
        acceleration : float or array_like of shape (n,), optional
            Acceleration limits (rad/s²). Default: for a chain of the Panda's joints
            ``panda_joint1`` … ``panda_joint7``, :data:`PANDA_ACCELERATION` (Franka's
            datasheet); for any other robot it must be given.
        jerk : float or array_like of shape (n,), optional
            Jerk limits (rad/s³). Default: :data:`PANDA_JERK` for the Panda, else none.

        Raises
        ------
        FormatError
            As :meth:`SerialChain.from_urdf`, and a movable joint of the chain without a
            positive, finite ``<limit velocity>``.
        UsageError
            As :meth:`SerialChain.from_urdf`; no ``acceleration`` for a robot other than
            the Panda.
        """
        # The chain's parsing, errors included, is SerialChain's; only velocity is new.
        from robomem.kinematics import SerialChain, _limit, _Urdf, _where

        chain = SerialChain.from_urdf(path, base_link, tip_link)
        source = str(Path(path))
        elements = {e.get("name"): e for e in _Urdf.parse(Path(path)).parent_joint.values()}
        velocity = []
        for name in chain.joint_names:
            element = elements[name]
            limit = element.find("limit")
            value = math.nan if limit is None else _limit(limit, "velocity", element, source)
            if not value > 0:
                raise FormatError(
                    "a movable joint needs a positive <limit velocity>, got "
                    + ("no <limit>" if limit is None else repr(limit.get("velocity"))),
                    source=source,
                    location=_where(element),
                )
            velocity.append(value)
        panda = [m for m in map(_PANDA_JOINT.match, chain.joint_names) if m]
        is_panda = [int(m.group(1)) for m in panda] == list(range(1, 8))
        if acceleration is None:
            if not is_panda:
                raise UsageError(
                    f"{source}: URDF has no acceleration limits: pass acceleration= for the "
                    f"joints {', '.join(chain.joint_names)} (the default is the Panda's, "
                    "for panda_joint1 … panda_joint7 only)"
                )
            acceleration = PANDA_ACCELERATION
        if jerk is None and is_panda:
            jerk = PANDA_JERK
        return cls(chain.lower, chain.upper, velocity, acceleration, jerk, chain.joint_names)


# --- paths ----------------------------------------------------------------------------------


def _path(path: npt.ArrayLike, n_joints: int | None = None, what: str = "path") -> FloatArray:
    try:
        qs = np.array(path, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise UsageError(f"{what} must be an array of joint values: {err}") from None
    if qs.ndim != 2 or qs.shape[0] < 1 or qs.shape[1] < 1:
        raise UsageError(f"{what} must have shape (n_waypoints, n_joints), got {qs.shape}")
    if n_joints is not None and qs.shape[1] != n_joints:
        raise UsageError(f"{what} has {qs.shape[1]} joint values a waypoint, the limits {n_joints}")
    bad = ~np.all(np.isfinite(qs), axis=1)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise UsageError(f"{what}[{row}] must be finite, got {qs[row].tolist()}")
    return qs


def _resolution(resolution: float) -> float:
    if not (math.isfinite(resolution) and resolution > 0):
        raise UsageError(f"resolution must be a positive number of rad, got {resolution}")
    return float(resolution)


def _distinct(qs: FloatArray) -> FloatArray:
    """The waypoints without repeats (consecutive ones closer than 1e-12)."""
    keep = np.r_[True, np.linalg.norm(np.diff(qs, axis=0), axis=1) > 1e-12]
    return qs[keep]


def _segment(a: FloatArray, b: FloatArray, resolution: float) -> FloatArray:
    """Points from ``a`` (excluded) to ``b`` (included) at most ``resolution`` apart."""
    n = max(1, math.ceil(float(np.linalg.norm(b - a)) / resolution))
    u = np.arange(1, n + 1, dtype=np.float64)[:, None] / n
    out = a + u * (b - a)
    out[-1] = b
    return out


def densify(path: npt.ArrayLike, resolution: float) -> FloatArray:
    """The configurations along a piecewise-linear path at most ``resolution`` apart.

    Every waypoint is kept; between two, the segment is split into equal parts of at most
    ``resolution`` (Euclidean joint-space distance, rad).

    >>> densify([[0.0], [1.0]], 0.3).ravel().tolist()
    [0.0, 0.25, 0.5, 0.75, 1.0]
    """
    qs = _path(path)
    step = _resolution(resolution)
    parts = [qs[:1]] + [_segment(qs[k], qs[k + 1], step) for k in range(len(qs) - 1)]
    return np.concatenate(parts)


def _length(qs: FloatArray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(qs, axis=0), axis=1)))


class Shortcut(NamedTuple):
    """What :func:`shortcut` did: the new path and the configurations it checked."""

    path: FloatArray
    checks: int


def shortcut(
    path: npt.ArrayLike,
    is_free: IsFree,
    *,
    seed: int | None = 0,
    rng: np.random.Generator | None = None,
    attempts: int = 100,
    resolution: float = 0.05,
    max_empty: int | None = None,
) -> Shortcut:
    """Randomised, collision-checked shortcutting of a piecewise-linear joint path.

    Each attempt draws two points of the path uniformly by arc length; when they lie on
    different segments, the straight segment between them replaces the part of the path
    between them if every configuration on it, at most ``resolution`` apart and both
    ends included, is free. The path only ever gets shorter, keeps its ends, and every
    new segment was checked (each of its points is within ``resolution / 2`` of a free
    configuration); the kept parts are the input's (assumed checked). Before the draws
    and after them, from the start, each waypoint whose neighbours are joined by a free
    straight segment (checked alike) is removed; waypoints in a straight line are merged.

    Parameters
    ----------
    path : array_like of shape (n_waypoints, n_joints)
        The path; its first and last waypoints are kept.
    is_free : IsFree
        Whether an ``(m, n_joints)`` array of configurations is free; see
        :func:`is_free_from` for a :class:`robomem.kinematics.CollisionChecker`.
    seed : int, optional
        Seed of the random draws (same seed, same inputs → same path); ignored when
        ``rng`` is given.
    rng : numpy.random.Generator, optional
        The generator to draw from.
    attempts : int
        Number of draws (≥ 0).
    resolution : float
        The longest unchecked joint-space step of a new segment (rad, Euclidean).
    max_empty : int, optional
        Stop after this many draws in a row that did not shorten the path (≥ 1), as
        OMPL's ``PathSimplifier::shortcutPath`` does with ``maxEmptySteps``: a path that
        is already short stops costing checks. None: all ``attempts`` draws.

    Returns
    -------
    Shortcut
        ``(path, checks)``: the new waypoints, and the number of configurations given to
        ``is_free``.

    Raises
    ------
    UsageError
        A path that is not a finite ``(n, n_joints)`` array, ``attempts < 0`` or a
        resolution that is not positive.
    """
    qs = _distinct(_path(path))
    step = _resolution(resolution)
    if attempts < 0:
        raise UsageError(f"attempts must be >= 0, got {attempts}")
    if max_empty is not None and max_empty < 1:
        raise UsageError(f"max_empty must be >= 1 or None, got {max_empty}")
    generator = rng if rng is not None else np.random.default_rng(seed)
    # Waypoints whose neighbours see each other go first: a path that a few straight
    # motions can replace (a remembered motion's waypoints, often) needs no random draws.
    qs, checks = _drop_seen(qs, is_free, step)
    empty = 0
    for _ in range(attempts):
        if len(qs) < 3 or (max_empty is not None and empty >= max_empty):
            break
        empty += 1
        lengths = np.linalg.norm(np.diff(qs, axis=0), axis=1)
        ends = np.cumsum(lengths)
        total = float(ends[-1])
        u, v = np.sort(generator.uniform(0.0, total, size=2))
        i = min(int(np.searchsorted(ends, u, side="right")), len(lengths) - 1)
        j = min(int(np.searchsorted(ends, v, side="right")), len(lengths) - 1)
        if i == j:
            continue
        a = qs[i] + (u - (ends[i] - lengths[i])) / lengths[i] * (qs[i + 1] - qs[i])
        b = qs[j] + (v - (ends[j] - lengths[j])) / lengths[j] * (qs[j + 1] - qs[j])
        old = float(np.linalg.norm(qs[i + 1] - a) + np.sum(lengths[i + 1 : j]))
        old += float(np.linalg.norm(b - qs[j]))
        if float(np.linalg.norm(b - a)) >= old - 1e-9:
            continue
        candidates = np.concatenate([a[None], _segment(a, b, step)])
        checks += len(candidates)
        if not is_free(candidates):
            continue
        qs = _distinct(np.concatenate([qs[: i + 1], a[None], b[None], qs[j + 1 :]]))
        empty = 0
    # Each shortcut adds two corners; a waypoint whose neighbours see each other goes.
    qs, more = _drop_seen(qs, is_free, step)
    return Shortcut(_merge_collinear(qs), checks + more)


def _drop_seen(qs: FloatArray, is_free: IsFree, step: float) -> tuple[FloatArray, int]:
    """From the start, each waypoint whose neighbours are joined by a free straight
    segment (checked at most ``step`` apart, both ends included) removed; the path and
    the configurations checked."""
    checks = 0
    k = 1
    while k < len(qs) - 1:
        candidates = np.concatenate([qs[k - 1][None], _segment(qs[k - 1], qs[k + 1], step)])
        checks += len(candidates)
        if is_free(candidates):
            qs = np.delete(qs, k, axis=0)
        else:
            k += 1
    return qs, checks


def _merge_collinear(qs: FloatArray, tolerance: float = 1e-9) -> FloatArray:
    keep = [0]
    for k in range(1, len(qs) - 1):
        a, b, c = qs[keep[-1]], qs[k], qs[k + 1]
        ab, ac = b - a, c - a
        t = float(np.dot(ab, ac) / np.dot(ac, ac))
        if not (0.0 <= t <= 1.0 and np.linalg.norm(ab - t * ac) <= tolerance):
            keep.append(k)
    keep.append(len(qs) - 1)
    return qs[keep] if len(qs) > 1 else qs


def _distance_to_path(points: FloatArray, qs: FloatArray) -> FloatArray:
    """Each point's Euclidean distance to the nearest segment of the polyline ``qs``."""
    if len(qs) == 1:
        return np.asarray(np.linalg.norm(points - qs[0], axis=1), dtype=np.float64)
    a, d = qs[:-1], np.diff(qs, axis=0)
    best = np.full(len(points), np.inf)
    for k in range(len(d)):
        t = np.clip((points - a[k]) @ d[k] / float(d[k] @ d[k]), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(points - (a[k] + t[:, None] * d[k]), axis=1))
    return best


# --- trajectories ---------------------------------------------------------------------------


@dataclass(frozen=True)
class JointTrajectory:
    """A joint trajectory sampled at a fixed control rate.

    Attributes
    ----------
    times : ndarray of shape (m,)
        Seconds from 0, a fixed step apart; the last step may be shorter.
    positions, velocities, accelerations : ndarray of shape (m, n_joints)
        rad, rad/s, rad/s² at those times; the first and last velocities are zero.
    interpolation : {"spline", "linear"}
        ``"spline"``: some corners were rounded (and the rounding checked), the motion
        stops at the others; ``"linear"``: along the segments, at rest at every waypoint.
    deviation : float
        The largest distance (rad, Euclidean) of the trajectory from the input path's
        segments, over samples at most ``resolution`` apart; 0 for ``"linear"``.
    checks : int
        Configurations given to ``is_free`` to validate the rounded corners.
    """

    times: FloatArray
    positions: FloatArray
    velocities: FloatArray
    accelerations: FloatArray
    interpolation: str = "linear"
    deviation: float = 0.0
    checks: int = 0

    @property
    def duration(self) -> float:
        """Seconds from the first sample to the last."""
        return float(self.times[-1] - self.times[0])

    @property
    def dt(self) -> float:
        """The sampling step (s); 0 for a single sample."""
        return float(self.times[1] - self.times[0]) if len(self.times) > 1 else 0.0

    def jerk_squared_sum(self) -> float:
        """The summed squared jerk ``Σ |Δ³q/Δt³|² Δt`` (rad²/s⁵) of the samples.

        Third differences of the positions over the samples a full step apart (a shorter
        last step is left out), as ``benches/bench_planning.py`` measures every method.
        """
        q = self.positions
        dt = self.dt
        if len(q) > 1 and self.times[-1] - self.times[-2] < dt - 1e-9:
            q = q[:-1]
        if len(q) < 4:
            return 0.0
        jerk = np.diff(q, n=3, axis=0) / dt**3
        return float(np.sum(jerk**2) * dt)

    def path_length(self) -> float:
        """The joint-space length (rad) of the sampled positions, summed Euclidean steps."""
        return _length(self.positions)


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


def post_process(
    path: npt.ArrayLike,
    limits: JointLimits,
    is_free: IsFree,
    *,
    seed: int | None = 0,
    attempts: int = 10,
    resolution: float = 0.05,
    dt: float = 0.02,
    blend: float = 0.15,
    max_empty: int | None = None,
) -> JointTrajectory:
    """:func:`shortcut`, then :func:`time_parameterize`, then the result checked whole.

    The trajectory's samples, joined by straight motions checked at most ``resolution``
    apart, must be free; when they are not (a shortcut or a rounded corner that passed its
    own discrete checks grazes an obstacle between them), the input path itself is timed
    at rest at every waypoint, on its own (assumed checked) segments.

    Parameters
    ----------
    path : array_like of shape (n_waypoints, limits.dof)
        A planner's path, waypoints joined by collision-checked straight segments.
    limits : JointLimits
    is_free : IsFree
    seed, attempts, max_empty
        Of :func:`shortcut`. Ten attempts gave RRTConnect's paths the shortest time to
        the task done (post-processing plus execution) in ``benches/bench_planning.py``:
        more attempts cost more checks than they save in execution (``docs/benchmarks.md``).
    resolution : float
        Of the final check (rad); the shortcuts and the rounded corners are checked at
        half of it, so that a motion that grazes an obstacle between their checks is
        seldom what the final check finds.
    dt, blend
        Of :func:`time_parameterize`.

    Returns
    -------
    JointTrajectory
        Its ``checks`` count every configuration given to ``is_free``.
    """
    fine = resolution / 2
    short = shortcut(
        path, is_free, seed=seed, attempts=attempts, resolution=fine, max_empty=max_empty
    )
    trajectory = time_parameterize(
        short.path, limits, is_free=is_free, dt=dt, blend=blend, resolution=fine
    )
    dense = densify(trajectory.positions, resolution)
    checks = short.checks + trajectory.checks + len(dense)
    if not is_free(dense):
        trajectory = time_parameterize(path, limits, dt=dt, blend=0.0)
    return dataclasses.replace(trajectory, checks=checks)
