"""One simulated GRASP episode: perceive, solve IK, plan, execute, close the gripper.

An episode happens in a :class:`~robomem.sim.world.World` built from its own scene (the
base placed where the mobile robot stopped, objects on the table). Its phases, in
time order, each sampled at 50 Hz on whole milliseconds:

1. *drive*: the base moves from where the previous episode left it to this episode's
   spot (minimum-jerk in x, y and yaw, arm at home) — a ``BaseMovement`` task;
2. *perceive*: a ``UIMAPerception`` that reports the object's pose in ``map``
   (``ObjectNotFound`` at the configured rate ends the GRASP there);
3. *approach*: IK for the pre-grasp pose of the episode's strategy, OMPL RRTConnect in
   joint space from home (through a via point for ``"around"``), simplified and
   time-parameterised; no IK or no plan raises ``ManipulationPoseUnreachable`` (a first
   planning failure is caught and retried with a larger budget, as CRAM's failure
   handling does; a second one fails the GRASP). The planner's budget is a number of
   collision checks (:attr:`EpisodeConfig.plan_checks`), not seconds, so that a seed
   gives the same episodes on any machine, however busy;
4. *grasp*: a straight Cartesian approach, the fingers closing on the object;
5. *lift*: straight up, the object attached (``ObjectLost`` at the strategy's rate);
6. *retreat*: back home along the approach path, outside the GRASP task.

The strategy (``"above"``, ``"side"``, ``"around"``) is drawn per episode from those that
suit the scene; it is ground truth for evaluation and never an input to learning.

Slipping while lifting
----------------------
The world is kinematic, so whether the object slips out is drawn, at a rate per strategy
(:attr:`EpisodeConfig.p_drop`, defaults :data:`DEFAULT_P_DROP`). The defaults follow the
grasps' geometry: from ``above`` the fingers are turned to the object's yaw and close flat
on two opposite faces, gravity along the pads (3 %); from the ``side`` the hand is tilted
down and the fingers close across the line from the base whatever the object's yaw, so on
a box or a cube they mostly bite on two vertical edges, and on the cup's curved wall they
touch along two lines: an axis about which the object pivots out as it is lifted (65 %).
``around`` ends in the same grasp as ``side``; its rate is set low (6 %) by choice, as for
a strategy programmed with care for cluttered tables and shelves, so that in every scene
kind exactly one strategy, ``side``, is the failure-prone one: a known truth for the
outcome analysis, strong enough that a side grasp is more likely to fail than not. One
draw decides it in every episode, whatever the strategy, so the rates change which lifts
fail, never the scenes, strategies, plans or later draws a seed gives.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation

from robomem.errors import UsageError
from robomem.sim.planning import cartesian_path, plan_rrt_connect, time_parameterize
from robomem.sim.poses import Pose
from robomem.sim.scenes import Scene
from robomem.sim.world import World

__all__ = [
    "DEFAULT_P_DROP",
    "GRIPPER_FRAME",
    "HOME",
    "REFERENCE_FRAME",
    "STRATEGIES",
    "EpisodeConfig",
    "Phase",
    "SimulatedEpisode",
    "run_episode",
    "strategies_for",
]

FloatArray = npt.NDArray[np.float64]
Strategy = Literal["above", "side", "around"]

STRATEGIES: tuple[Strategy, ...] = ("above", "side", "around")
#: The Panda's "ready" configuration, where every episode starts and ends.
HOME: tuple[float, ...] = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)
#: The frame whose trajectory the episodes are about, and the frame it is expressed in.
GRIPPER_FRAME = "panda_hand"
REFERENCE_FRAME = "panda_link0"

DT_NS = 20_000_000  # 50 Hz
FINGERS_OPEN = 0.04
#: The first planning attempt's budget of collision checks (:attr:`EpisodeConfig.plan_checks`).
PLAN_CHECKS = 20_000


def strategies_for(kind: str) -> tuple[Strategy, ...]:
    """The approach strategies that suit a scene kind (no grasping from above under a roof)."""
    if kind == "open":
        return ("above", "side")
    if kind == "cluttered":
        return ("above", "side", "around")
    return ("side", "around")


#: The default probability, per strategy, that the object slips out while lifting (see
#: "Slipping while lifting" in the module docstring): ``side`` is the failure-prone one.
DEFAULT_P_DROP: Mapping[str, float] = MappingProxyType(
    {"above": 0.03, "side": 0.65, "around": 0.06}
)


def _probability(value: object, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not 0 <= value <= 1:
        raise UsageError(f"{what} must be a probability from 0 to 1, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class EpisodeConfig:
    """Rates and limits of the episodes.

    Attributes
    ----------
    p_not_found : float
        Probability that perception does not find the object (``ObjectNotFound``).
    p_drop : mapping of str to float
        Per strategy (every one of :data:`STRATEGIES`), the probability that the object
        slips out while lifting (``ObjectLost``); default :data:`DEFAULT_P_DROP`. Kept as
        a read-only copy of what is passed.
    plan_checks : int
        Collision checks the first planning attempt may make before it gives up (its
        budget, in place of a time limit); a retry gets three times as many. The
        default, :data:`PLAN_CHECKS`, lets the bundled experiments' searches succeed and
        fail as the seconds they were given (1, then 3) did when they were made; on a
        slower machine it is a few seconds of search. A budget of work rather than of
        time keeps the episodes of a seed the same on any machine.
    pregrasp_offset : float
        Metres between the pre-grasp and the grasp pose, along the approach.
    lift : float
        Metres lifted after the grasp.
    speed : float
        Fraction of the Panda's joint velocity limits used when executing.

    Raises
    ------
    UsageError
        On construction, if a probability is outside [0, 1], ``p_drop`` does not give
        exactly one rate for each strategy, or ``plan_checks`` is not a positive integer.

    Examples
    --------
    >>> EpisodeConfig().p_drop["side"]
    0.65
    >>> EpisodeConfig(p_drop={"above": 0.0, "side": 1.0, "around": 0.0}).drop_rate("side")
    1.0
    """

    p_not_found: float = 0.03
    p_drop: Mapping[str, float] = field(default_factory=lambda: DEFAULT_P_DROP)
    plan_checks: int = PLAN_CHECKS
    pregrasp_offset: float = 0.12
    lift: float = 0.10
    speed: float = 0.5

    def __post_init__(self) -> None:
        _probability(self.p_not_found, "p_not_found")
        checks = self.plan_checks
        if isinstance(checks, bool) or not isinstance(checks, int) or checks < 1:
            raise UsageError(f"plan_checks must be a positive integer, got {checks!r}")
        if not isinstance(self.p_drop, Mapping):
            raise UsageError(
                "p_drop must map every strategy (above, side, around) to a probability, "
                f"got {self.p_drop!r}"
            )
        missing = [s for s in STRATEGIES if s not in self.p_drop]
        unknown = [k for k in self.p_drop if k not in STRATEGIES]
        if missing or unknown:
            raise UsageError(
                f"p_drop must give a rate for each of {', '.join(STRATEGIES)}: "
                f"missing {missing}, unknown {unknown}"
            )
        rates = {s: _probability(self.p_drop[s], f"p_drop[{s!r}]") for s in STRATEGIES}
        # A private read-only copy: the frozen config must not change when the caller's
        # dict does.
        object.__setattr__(self, "p_drop", MappingProxyType(rates))

    def drop_rate(self, strategy: str) -> float:
        """The probability that the object slips out while lifting with ``strategy``."""
        try:
            return self.p_drop[strategy]
        except KeyError:
            raise UsageError(
                f"unknown strategy {strategy!r}; expected one of {', '.join(STRATEGIES)}"
            ) from None

    def __hash__(self) -> int:
        # The generated hash would fail on the mapping; hash its items instead.
        values = [getattr(self, f.name) for f in fields(self)]
        return hash(
            tuple(tuple(sorted(v.items())) if isinstance(v, Mapping) else v for v in values)
        )

    def __reduce__(self) -> tuple[type[EpisodeConfig], tuple[Any, ...]]:
        # A mappingproxy does not pickle; configs go to worker processes as plain dicts.
        values = [getattr(self, f.name) for f in fields(self)]
        return (type(self), tuple(dict(v) if isinstance(v, Mapping) else v for v in values))


@dataclass(frozen=True)
class Phase:
    """A stretch of the episode: samples at 50 Hz and the task it belongs to.

    Attributes
    ----------
    name : str
        ``drive``, ``perceive``, ``approach``, ``grasp``, ``lift``, ``retreat``.
    stamps : ndarray of shape (n,)
        Integer nanoseconds, whole milliseconds, increasing by 20 ms.
    arm : ndarray of shape (n, 7)
        Arm joint angles, radians.
    fingers : ndarray of shape (n,)
        Finger opening, metres per finger.
    base : ndarray of shape (n, 3)
        Base pose in ``map``: x, y (metres), yaw (radians).
    """

    name: str
    stamps: npt.NDArray[np.int64]
    arm: FloatArray
    fingers: FloatArray
    base: FloatArray


@dataclass
class SimulatedEpisode:
    """What happened in one episode, and what the simulator itself recorded.

    Attributes
    ----------
    index : int
    scene : Scene
    strategy : str
    object_name : str
    succeeded : bool
    failure : str or None
        The failure class that ended the GRASP, if any.
    recovered : tuple of str
        Failure classes raised and recovered from inside the GRASP.
    phases : list of Phase
    windows : dict
        Phase name → (first stamp, last stamp) in nanoseconds.
    record : dict
        The simulator's own record of :data:`GRIPPER_FRAME` in :data:`REFERENCE_FRAME`
        at every stamp of the GRASP: ``stamps`` (n,) int64 ns, ``positions`` (n, 3),
        ``orientations`` (n, 4) xyzw, from pybullet's forward kinematics.
    planning_time : float
        Seconds OMPL spent planning.
    """

    index: int
    scene: Scene
    strategy: str
    object_name: str
    succeeded: bool = False
    failure: str | None = None
    recovered: tuple[str, ...] = ()
    phases: list[Phase] = field(default_factory=list)
    windows: dict[str, tuple[int, int]] = field(default_factory=dict)
    record: dict[str, Any] = field(default_factory=dict)
    planning_time: float = 0.0


def _min_jerk(s: FloatArray) -> FloatArray:
    out: FloatArray = 10 * s**3 - 15 * s**4 + 6 * s**5
    return out


def _yaw_of(pose: Pose) -> float:
    return float(Rotation.from_quat(pose.orientation).as_euler("xyz")[2])


def _base_vector(pose: Pose) -> FloatArray:
    return np.array([pose.position[0], pose.position[1], _yaw_of(pose)])


def _phase(
    name: str, start_ns: int, arm: FloatArray, fingers: FloatArray | float, base: FloatArray
) -> Phase:
    """A phase whose rows are successive 50 Hz ticks after ``start_ns``.

    ``arm`` (n, 7) must begin with the configuration the previous phase ended in, so
    that a logger publishing only while something moves leaves no step to interpolate
    across between the last stamp before the phase and its first.
    """
    arm = np.atleast_2d(np.asarray(arm, dtype=np.float64))
    n = len(arm)
    stamps = start_ns + DT_NS * np.arange(1, n + 1, dtype=np.int64)
    fingers_col = np.broadcast_to(np.asarray(fingers, dtype=np.float64), (n,)).copy()
    base_rows = np.broadcast_to(np.asarray(base, dtype=np.float64), (n, 3)).copy()
    return Phase(name, stamps, arm, fingers_col, base_rows)


def _hold(
    name: str, start_ns: int, seconds: float, arm: npt.ArrayLike, fingers: float, base: FloatArray
) -> Phase:
    n = max(1, round(seconds * 1e9 / DT_NS))
    return _phase(name, start_ns, np.tile(np.asarray(arm, dtype=np.float64), (n, 1)), fingers, base)


def _starting_at(q0: FloatArray, path: FloatArray) -> FloatArray:
    """``path`` with ``q0`` as its first row (added unless it is there already)."""
    path = np.atleast_2d(path)
    if np.allclose(path[0], q0, atol=1e-12):
        return path
    return np.vstack([q0, path])


def _end(phases: Sequence[Phase], fallback: int) -> int:
    return int(phases[-1].stamps[-1]) if phases else fallback


#: (height above the object's centre in m, fraction of the pre-grasp offset) to try.
GRASP_CANDIDATES = ((0.0, 1.0), (0.015, 1.0), (0.0, 0.7), (0.03, 0.7))

#: How far the side approach points down: the hand's approach axis is (d, -SIDE_TILT)
#: normalised, with d the horizontal direction from the base to the object. Straight
#: horizontal approaches put the hand into the table for objects a few cm tall.
SIDE_TILT = 0.8


def grasp_frames(strategy: Strategy, obj: Pose, base: Pose) -> tuple[Rotation, FloatArray]:
    """The gripper's orientation and approach direction (unit, world frame) for a strategy.

    ``above`` approaches straight down with the fingers across the object's yaw;
    ``side`` and ``around`` approach from the robot's side, along the line from the base
    to the object tilted down by :data:`SIDE_TILT`, the fingers closing horizontally.
    """
    if strategy == "above":
        yaw = _yaw_of(obj)
        down = np.array([0.0, 0.0, -1.0])
        return Rotation.from_euler("xyz", [math.pi, 0.0, yaw + math.pi / 2]), down
    d = np.asarray(obj.position[:2]) - np.asarray(base.position[:2])
    d = d / np.linalg.norm(d)
    z = np.array([d[0], d[1], -SIDE_TILT])
    z = z / np.linalg.norm(z)  # the hand's z axis points along the approach
    y = np.cross([0.0, 0.0, 1.0], [d[0], d[1], 0.0])  # fingers close horizontally
    y = y / np.linalg.norm(y)
    x = np.cross(y, z)
    return Rotation.from_matrix(np.column_stack([x, y, z])), z


def run_episode(
    world: World,
    *,
    index: int,
    start_ns: int,
    previous_base: Pose | None,
    rng: np.random.Generator,
    config: EpisodeConfig | None = None,
    target: str | None = None,
) -> SimulatedEpisode:
    """Simulate one GRASP episode in ``world``; see the module docstring for the phases.

    Parameters
    ----------
    world : World
        The episode's world (its scene fixes the base pose and the objects).
    index : int
        The episode's number within its experiment.
    start_ns : int
        The stamp (whole milliseconds, in nanoseconds) at which the episode begins.
    previous_base : Pose or None
        Where the base stood before; None to start at this episode's spot.
    rng : numpy.random.Generator
        The episode's randomness (strategy, object, failures, planner seeds).
    config : EpisodeConfig, optional
    target : str, optional
        The object to grasp (a name in the scene); by default one is drawn from ``rng``
        (a draw fewer when given: the household simulation chooses it before it knows
        where the base goes).

    Returns
    -------
    SimulatedEpisode
    """
    cfg = config or EpisodeConfig()
    scene = world.scene
    if target is None:
        obj = scene.objects[int(rng.integers(len(scene.objects)))]
    else:
        obj = scene.object(target)
    choices = strategies_for(scene.kind)
    strategy = choices[int(rng.integers(len(choices)))]
    episode = SimulatedEpisode(index, scene, strategy, obj.name)
    home = np.asarray(HOME)
    base_now = _base_vector(scene.base)
    base_before = base_now if previous_base is None else _base_vector(previous_base)
    phases = episode.phases

    # 1. drive to the table
    n_drive = 100  # 2 s
    s = _min_jerk(np.linspace(0.0, 1.0, n_drive))
    delta = base_now - base_before
    delta[2] = (delta[2] + math.pi) % (2 * math.pi) - math.pi
    base_path = base_before + s[:, None] * delta
    drive = _phase("drive", start_ns, np.tile(home, (n_drive, 1)), FINGERS_OPEN, base_now)
    phases.append(Phase(drive.name, drive.stamps, drive.arm, drive.fingers, base_path))
    # 2. perceive
    phases.append(_hold("perceive", _end(phases, start_ns), 0.5, home, FINGERS_OPEN, base_now))
    found = rng.random() >= cfg.p_not_found
    seeds = rng.integers(0, 2**31 - 1, size=4)
    # One draw whatever the strategy, so the rates never shift later draws.
    dropped = rng.random() < cfg.drop_rate(strategy)
    if not found:
        return _finish(world, episode, "ObjectNotFound")

    rotation, approach = grasp_frames(strategy, obj.pose, scene.base)
    quat = tuple(float(v) for v in rotation.as_quat())
    ignore = (obj.name,)
    ik_seed = int(seeds[3])
    # Grasp candidates, as a grasp planner would offer them: a little higher on the object
    # or a shorter stand-off when the first is blocked. For each, a collision-free
    # pre-grasp whose straight-in motion is free too.
    q_pre = straight = None
    for k, (height, offset) in enumerate(GRASP_CANDIDATES):
        grasp_pos = np.asarray(obj.pose.position) + np.array([0.0, 0.0, height])
        pregrasp_pos = grasp_pos - offset * cfg.pregrasp_offset * approach
        grasp_pose = Pose.of(grasp_pos, quat)
        q_pre = world.inverse_kinematics(
            tuple(pregrasp_pos), quat, home, check_collision=True, seed=ik_seed + k
        )
        if q_pre is None:
            continue
        straight = cartesian_path(world, q_pre, grasp_pose, steps=25, ignore=ignore)
        if straight is not None:
            break
    if q_pre is None or straight is None:
        return _finish(world, episode, "ManipulationPoseUnreachable")
    waypoints = [home]
    if strategy == "around":
        # Swing in from one side: a via point back from the pre-grasp and off to the
        # side of the straight line, so the approach curves around what is in between.
        back = np.array([approach[0], approach[1], 0.0])
        back /= np.linalg.norm(back)
        side = np.cross([0.0, 0.0, 1.0], back)
        via_pos = pregrasp_pos - 0.15 * back + 0.2 * side + [0.0, 0.0, 0.05]
        q_via = world.inverse_kinematics(
            tuple(via_pos), quat, q_pre, check_collision=True, seed=ik_seed
        )
        if q_via is None:
            return _finish(world, episode, "ManipulationPoseUnreachable")
        waypoints.append(q_via)
    waypoints.append(q_pre)

    # 3. approach: plan each leg; a first failure is caught and retried with a larger
    # budget (of collision checks, not seconds: the same on any machine)
    legs: list[FloatArray] = []
    for k in range(len(waypoints) - 1):
        path = plan_rrt_connect(
            world, waypoints[k], waypoints[k + 1], max_checks=cfg.plan_checks, seed=int(seeds[k])
        )
        if path is None:
            episode.recovered += ("ManipulationPoseUnreachable",)
            path = plan_rrt_connect(
                world,
                waypoints[k],
                waypoints[k + 1],
                max_checks=3 * cfg.plan_checks,
                seed=int(seeds[k]) + 1,
            )
        if path is None:
            return _finish(world, episode, "ManipulationPoseUnreachable")
        episode.planning_time += path.planning_time
        legs.append(path.configurations if not legs else path.configurations[1:])
    configs = np.vstack(legs)
    _, q = time_parameterize(configs, speed=cfg.speed)
    phases.append(
        _phase("approach", _end(phases, start_ns), _starting_at(home, q), FINGERS_OPEN, base_now)
    )

    # 4. grasp: straight in (found with the pre-grasp above), then close the fingers
    straight = _starting_at(np.asarray(q_pre), straight)
    phases.append(_phase("grasp", _end(phases, start_ns), straight, FINGERS_OPEN, base_now))
    width = min(FINGERS_OPEN, obj.size[0] / 2 if obj.size else 0.02)
    phases.append(
        _phase(
            "grasp",
            _end(phases, start_ns),
            np.tile(straight[-1], (25, 1)),
            np.linspace(FINGERS_OPEN, width, 25),
            base_now,
        )
    )
    world.attach(obj.name)

    # 5. lift
    q_grasp = straight[-1]
    lift = cfg.lift if scene.kind != "shelf" else cfg.lift / 2  # under the shelf's roof
    up = Pose.of(grasp_pos + np.array([0.0, 0.0, lift]), quat)
    # The object leaves the table it rests on: contact with the table is expected here.
    lifting = cartesian_path(world, q_grasp, up, steps=25, ignore=(*ignore, "table"))
    if lifting is None:
        return _finish(world, episode, "ManipulationPoseUnreachable", fingers=width)
    phases.append(
        _phase("lift", _end(phases, start_ns), _starting_at(q_grasp, lifting), width, base_now)
    )
    if dropped:
        return _finish(world, episode, "ObjectLost", fingers=width)
    episode.succeeded = True
    return _finish(world, episode, None, fingers=width, retreat=configs[::-1])


def _finish(
    world: World,
    episode: SimulatedEpisode,
    failure: str | None,
    *,
    retreat: FloatArray | None = None,
    fingers: float = FINGERS_OPEN,
) -> SimulatedEpisode:
    """Closes the episode: the GRASP window, the simulator's record, the way home.

    The record is the gripper's pose relative to the base straight from pybullet's
    forward kinematics, deliberately not from the edges the logger publishes, so that
    reading the logs back can be checked against it.
    """
    episode.failure = failure
    phases = episode.phases
    grasp_phases = [p for p in phases if p.name not in ("drive", "retreat")]
    stamps = np.concatenate([p.stamps for p in grasp_phases])
    positions = np.empty((len(stamps), 3))
    orientations = np.empty((len(stamps), 4))
    row = 0
    for p in grasp_phases:
        for q, f in zip(p.arm, p.fingers, strict=True):
            world.set_configuration(q, fingers=float(f))
            poses = world.link_poses()
            base, hand = poses[REFERENCE_FRAME], poses[GRIPPER_FRAME]
            r_base = Rotation.from_quat(base.orientation)
            positions[row] = r_base.inv().apply(np.subtract(hand.position, base.position))
            quat = (r_base.inv() * Rotation.from_quat(hand.orientation)).as_quat()
            orientations[row] = quat if quat[3] >= 0 else -quat
            row += 1
    episode.record = {"stamps": stamps, "positions": positions, "orientations": orientations}
    last = phases[-1]
    here = last.arm[-1]
    # Home again: back along the approach when there was one, else in a straight line.
    way_home = _starting_at(here, retreat) if retreat is not None else np.vstack([here, HOME])
    if not np.allclose(here, HOME) or len(way_home) > 2:
        _, q = time_parameterize(way_home, speed=0.5)
        phases.append(
            _phase("retreat", int(last.stamps[-1]), _starting_at(here, q), fingers, last.base[-1])
        )
    if fingers != FINGERS_OPEN:
        phases.append(
            _phase(
                "retreat",
                int(phases[-1].stamps[-1]),
                np.tile(phases[-1].arm[-1], (25, 1)),
                np.linspace(fingers, FINGERS_OPEN, 25),
                last.base[-1],
            )
        )
    world.detach()
    for p in phases:
        first, last_stamp = episode.windows.get(p.name, (int(p.stamps[0]), int(p.stamps[-1])))
        episode.windows[p.name] = (min(first, int(p.stamps[0])), max(last_stamp, int(p.stamps[-1])))
    return episode
