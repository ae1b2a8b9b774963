"""The household: objects that someone else moves about the table between the episodes.

A household simulation (``simulate(..., household=True)``, the ``"open"`` scene only) keeps
the same physical objects on the table for the whole simulation and lets someone else
tidy them between the robot's episodes, so that where objects are likely to be, and
which objects are found together, can be learned from the robot's sightings and checked
against a known truth.

Areas
    Fixed placement areas on the table, discs in ``map`` on the table top
    (:data:`~robomem.sim.world.TABLE_TOP`): by default four along the table at
    ``x = 0.8``, ``y = -0.45, -0.15, 0.15, 0.45`` (``right`` … ``left`` as the robot sees
    them, facing +x), radius 0.08 m. Each has a usage *weight*, how often someone puts
    things there (default ``middle_right`` 0.45, ``middle_left`` 0.30, ``left`` 0.15,
    ``right`` 0.10; relative, normalised when drawn). An object is in an area when its
    centre is in the disc.
Objects and arrangements
    One object of each kind, ``cup0``, ``box1``, ``cube2``, with one identity for the
    whole simulation: in the task log one object individual each
    (:func:`object_id`, e.g. ``Cup_h3K9dQx2``, derived from the simulation's seed and the
    name). Arrangements are the groups kept together: by default ``breakfast`` (the cup
    and the box) and ``cube`` (the cube alone). The objects of an arrangement stand in
    one area, their footprints (circles round their extents) at least
    :data:`COMPANION_GAP` apart (room for the open fingers) and so at most a disc's
    diameter apart, each with a random yaw.
Moves
    Before the first episode every arrangement is put in an area drawn by the weights
    among those still free. Between two consecutive episodes each arrangement, in turn,
    is moved with probability ``p_move`` (default 0.3) to an area drawn by the weights
    among those no other arrangement occupies, its objects placed afresh. Arrangements
    never share an area; a move may put an arrangement back into its own area (elsewhere
    in it: ``from`` and ``to`` of the move are the same), which keeps how long objects
    stay in an area in the order of the weights (excluding its own area would flatten
    it towards uniform). The robot puts what it grasped back where it stood (this is
    not simulated: the next episode starts from the timeline).
The timeline
    :func:`make_timeline` draws all of it from the seed alone, for every episode of the
    simulation, before any episode runs: experiment ``k`` gets the slice of steps (global
    episode numbers) that follows experiment ``k - 1``'s, so the arrangements continue
    from one experiment into the next and nothing depends on how many processes run them.
Episodes
    The target is drawn from the objects (the episode's generator); the base stops at
    :func:`base_spot`, in front of the target's area (x 0.25–0.33 m, so the area's
    objects are about 0.39–0.64 m away, inside the Panda's reach), facing the area's centre.
    Every object stands in the world, so a companion can block a grasp (the cup behind
    the box, seen from the side): an occasional ``ManipulationPoseUnreachable``, as
    clutter gives a real robot.
Perception
    The robot sees what is in view (:func:`in_view`): within ``view_range`` (0.9 m)
    horizontally of the base and ``view_half_angle`` (50°) of its heading. The target
    is found or not as in every episode (``p_not_found``); every other object in view is
    missed ("occluded") with probability ``p_occluded`` (0.2), independently. A sighting
    is logged with Gaussian noise of ``position_noise`` (0.01 m) on each coordinate of
    the position (the orientation as it is); the truth keeps the true poses. This
    randomness comes from a generator of its own (see :func:`observe`).
"""

from __future__ import annotations

import math
import string
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from robomem.errors import UsageError
from robomem.sim.poses import Pose
from robomem.sim.scenes import (
    OBJECT_SIZES,
    OBJECT_TYPES,
    TABLE_TOP,
    SceneObject,
    make_table,
)

__all__ = [
    "BASE_X",
    "COMPANION_GAP",
    "DEFAULT_AREAS",
    "DEFAULT_ARRANGEMENTS",
    "DEFAULT_OBJECTS",
    "Area",
    "Arrangement",
    "Household",
    "HouseholdStep",
    "Move",
    "Observation",
    "Sighting",
    "Timeline",
    "base_spot",
    "in_view",
    "make_timeline",
    "object_id",
    "observe",
]

FloatArray = npt.NDArray[np.float64]

#: Edge-to-edge clearance (m) between the footprints of objects standing together: the
#: open fingers (8 cm apart, 2 cm thick) need it beside the object they close on.
COMPANION_GAP = 0.03
#: Where the base stops in x (m, ``map``): 0.17 to 0.25 m before the table's near edge.
BASE_X = (0.25, 0.33)
#: How far (m) the base stops to either side of the target area's centre line, and how far
#: (rad) its heading is off the direction to the area's centre.
_BASE_Y_SPREAD = 0.05
_BASE_YAW_SPREAD = 0.1
#: The Panda's comfortable reach (m, horizontal, from ``panda_link0``), as the other scenes
#: place their objects.
_REACH = (0.35, 0.75)
#: Areas keep this far (m) inside the table's edges.
_TABLE_MARGIN = 0.06
_ATTEMPTS = 1000
_ALPHABET = string.ascii_letters + string.digits


@dataclass(frozen=True)
class Area:
    """A placement area: a disc on the table top.

    Attributes
    ----------
    name : str
    centre : tuple of 2 float
        x, y (m) in ``map``; the disc lies on the table top, z = ``TABLE_TOP``.
    radius : float
        Metres; an object is in the area when its centre is within it.
    weight : float
        How often someone puts things here, relative to the other areas (> 0).
    """

    name: str
    centre: tuple[float, float]
    radius: float
    weight: float

    def contains(self, xy: Sequence[float], *, tolerance: float = 1e-9) -> bool:
        """Whether the point ``xy`` (shape (2,) or more, m) is in the disc."""
        return math.hypot(xy[0] - self.centre[0], xy[1] - self.centre[1]) <= (
            self.radius + tolerance
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly: ``name``, ``centre`` (x, y, z in ``map``), ``radius``, ``weight``."""
        return {
            "name": self.name,
            "centre": [self.centre[0], self.centre[1], TABLE_TOP],
            "radius": self.radius,
            "weight": self.weight,
        }


@dataclass(frozen=True)
class Arrangement:
    """Objects kept together (always in one area, moved as one)."""

    name: str
    objects: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly: ``name`` and ``objects``."""
        return {"name": self.name, "objects": list(self.objects)}


DEFAULT_AREAS: tuple[Area, ...] = (
    Area("right", (0.8, -0.45), 0.08, 0.10),
    Area("middle_right", (0.8, -0.15), 0.08, 0.45),
    Area("middle_left", (0.8, 0.15), 0.08, 0.30),
    Area("left", (0.8, 0.45), 0.08, 0.15),
)
#: (name, kind) of the household's objects, named as the other scenes name theirs.
DEFAULT_OBJECTS: tuple[tuple[str, str], ...] = (("cup0", "cup"), ("box1", "box"), ("cube2", "cube"))
DEFAULT_ARRANGEMENTS: tuple[Arrangement, ...] = (
    Arrangement("breakfast", ("cup0", "box1")),
    Arrangement("cube", ("cube2",)),
)


def _check_probability(value: float, what: str) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not 0 <= value <= 1:
        raise UsageError(f"{what} must be a probability from 0 to 1, got {value!r}")


def _footprint(kind: str) -> float:
    """The radius (m) of the circle round an object's extents: no yaw makes it overlap."""
    size = OBJECT_SIZES[kind]
    return 0.5 * math.hypot(size[0], size[1])


@dataclass(frozen=True)
class Household:
    """The household's layout and rates (defaults in the module docstring).

    Attributes
    ----------
    areas : tuple of Area
    objects : tuple of (str, str)
        Each object's name and kind (``"cup"``, ``"box"`` or ``"cube"``).
    arrangements : tuple of Arrangement
        Every object in exactly one; at most as many as there are areas.
    p_move : float
        Probability that an arrangement is moved between two episodes.
    p_occluded : float
        Probability that an object in view other than the target is not seen.
    position_noise : float
        Standard deviation (m) of the noise on each coordinate of a logged position.
    view_range : float
        Metres, horizontal, from the base.
    view_half_angle : float
        Radians either side of the base's heading.

    Raises
    ------
    UsageError
        On construction: a probability outside [0, 1], a negative noise or a view that is
        not positive, names given twice, an unknown kind, an object in no arrangement or
        in two, an unknown object in an arrangement, more arrangements than areas, an
        area that is off the table, out of reach from :func:`base_spot` or without a
        positive weight and radius, or an arrangement that does not fit an area.
    """

    areas: tuple[Area, ...] = DEFAULT_AREAS
    objects: tuple[tuple[str, str], ...] = DEFAULT_OBJECTS
    arrangements: tuple[Arrangement, ...] = DEFAULT_ARRANGEMENTS
    p_move: float = 0.3
    p_occluded: float = 0.2
    position_noise: float = 0.01
    view_range: float = 0.9
    view_half_angle: float = math.radians(50.0)

    def __post_init__(self) -> None:
        _check_probability(self.p_move, "p_move")
        _check_probability(self.p_occluded, "p_occluded")
        if not (math.isfinite(self.position_noise) and self.position_noise >= 0):
            raise UsageError(f"position_noise must be >= 0 m, got {self.position_noise!r}")
        if not (self.view_range > 0 and 0 < self.view_half_angle <= math.pi):
            raise UsageError(
                "view_range must be > 0 m and view_half_angle in (0, pi] rad, got "
                f"{self.view_range!r} and {self.view_half_angle!r}"
            )
        names = [name for name, _ in self.objects]
        if not names or len(set(names)) != len(names):
            raise UsageError(f"objects must have distinct names, got {names}")
        for name, kind in self.objects:
            if kind not in OBJECT_SIZES:
                raise UsageError(
                    f"object {name!r}: unknown kind {kind!r}; expected one of "
                    f"{', '.join(OBJECT_SIZES)}"
                )
        grouped = [o for a in self.arrangements for o in a.objects]
        unknown = sorted(set(grouped) - set(names))
        if unknown:
            raise UsageError(f"arrangements name unknown objects {unknown}; objects: {names}")
        if sorted(grouped) != sorted(names):
            raise UsageError(
                "every object must be in exactly one arrangement; arrangements hold "
                f"{grouped}, objects are {names}"
            )
        arrangement_names = [a.name for a in self.arrangements]
        if len(set(arrangement_names)) != len(arrangement_names):
            raise UsageError(f"arrangements must have distinct names, got {arrangement_names}")
        area_names = [a.name for a in self.areas]
        if len(set(area_names)) != len(area_names):
            raise UsageError(f"areas must have distinct names, got {area_names}")
        if len(self.arrangements) > len(self.areas):
            raise UsageError(
                f"{len(self.arrangements)} arrangements need as many areas (each one of its "
                f"own), got {len(self.areas)}"
            )
        for area in self.areas:
            self._check_area(area)
        check = np.random.default_rng(0)
        for arrangement in self.arrangements:
            for area in self.areas:
                _place(self._kinds(arrangement), area, check)

    def _check_area(self, area: Area) -> None:
        if not (area.radius > 0 and area.weight > 0):
            raise UsageError(
                f"area {area.name!r}: radius and weight must be > 0, got {area.radius!r} "
                f"and {area.weight!r}"
            )
        table = make_table()
        (cx, cy, _), (hx, hy, _) = table.pose.position, table.half_extents
        x, y = area.centre
        inside = area.radius + _TABLE_MARGIN
        if abs(x - cx) > hx - inside or abs(y - cy) > hy - inside:
            raise UsageError(
                f"area {area.name!r} at {area.centre} (radius {area.radius} m) must lie on the "
                f"table, {_TABLE_MARGIN} m inside its edges (x {cx - hx} to {cx + hx}, "
                f"y {cy - hy} to {cy + hy})"
            )
        # The farthest and nearest an object of the area can be from a base spot.
        near = x - BASE_X[1] - area.radius
        far = math.hypot(x - BASE_X[0] + area.radius, _BASE_Y_SPREAD + area.radius)
        if near < _REACH[0] or far > _REACH[1]:
            raise UsageError(
                f"area {area.name!r}: its objects would be {near:.2f} to {far:.2f} m from the "
                f"base, outside the Panda's reach of {_REACH[0]} to {_REACH[1]} m (the base "
                f"stops at x {BASE_X[0]} to {BASE_X[1]}); put the area's centre at x from "
                f"{BASE_X[1] + area.radius + _REACH[0]:.2f} to about "
                f"{BASE_X[0] - area.radius + _REACH[1] - 0.02:.2f}"
            )

    def area(self, name: str) -> Area:
        """The area called ``name``; raise UsageError if there is none."""
        for a in self.areas:
            if a.name == name:
                return a
        raise UsageError(f"no area {name!r}; areas: {[a.name for a in self.areas]}")

    def kind_of(self, name: str) -> str:
        """The kind of the object called ``name``."""
        for n, kind in self.objects:
            if n == name:
                return kind
        raise UsageError(f"no object {name!r}; objects: {[n for n, _ in self.objects]}")

    def arrangement_of(self, name: str) -> Arrangement:
        """The arrangement that holds the object called ``name``."""
        for a in self.arrangements:
            if name in a.objects:
                return a
        raise UsageError(f"no object {name!r}; objects: {[n for n, _ in self.objects]}")

    def _kinds(self, arrangement: Arrangement) -> list[tuple[str, str]]:
        return [(name, self.kind_of(name)) for name in arrangement.objects]

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly: every attribute, areas and arrangements as dicts."""
        return {
            "areas": [a.to_dict() for a in self.areas],
            "objects": [{"name": n, "kind": k} for n, k in self.objects],
            "arrangements": [a.to_dict() for a in self.arrangements],
            "p_move": self.p_move,
            "p_occluded": self.p_occluded,
            "position_noise": self.position_noise,
            "view_range": self.view_range,
            "view_half_angle": self.view_half_angle,
        }


@dataclass(frozen=True)
class HouseholdStep:
    """Where everything stands during one episode.

    Attributes
    ----------
    step : int
        The episode's number in the whole simulation (0 for the first).
    objects : tuple of SceneObject
        Every object, in the household's order, at its true pose in ``map``.
    areas : tuple of str
        The area of each object, aligned with ``objects``.
    """

    step: int
    objects: tuple[SceneObject, ...]
    areas: tuple[str, ...]

    def area_of(self, name: str) -> str:
        """The area the object called ``name`` stands in."""
        for obj, area in zip(self.objects, self.areas, strict=True):
            if obj.name == name:
                return area
        raise UsageError(f"no object {name!r}; objects: {[o.name for o in self.objects]}")


@dataclass(frozen=True)
class Move:
    """An arrangement moved by someone else just before episode ``step``.

    Attributes
    ----------
    step : int
        The move happened between episodes ``step - 1`` and ``step`` (simulation-wide
        numbers).
    arrangement : str
    objects : tuple of str
    source, destination : str
        Area names (the same when the arrangement was put back elsewhere in its area).
    """

    step: int
    arrangement: str
    objects: tuple[str, ...]
    source: str
    destination: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly: ``between`` (the two episodes), ``arrangement``, ``objects``,
        ``from``, ``to``."""
        return {
            "between": [self.step - 1, self.step],
            "arrangement": self.arrangement,
            "objects": list(self.objects),
            "from": self.source,
            "to": self.destination,
        }


def object_id(seed: int, name: str, kind: str) -> str:
    """The object individual of a physical object: its KnowRob class and 8 characters.

    The characters derive from the simulation's seed and the object's name alone, so the
    object has one identity in every experiment of a simulation.

    Examples
    --------
    >>> object_id(7, "cup0", "cup") == object_id(7, "cup0", "cup") != object_id(8, "cup0", "cup")
    True
    >>> object_id(7, "cup0", "cup")[:4]
    'Cup_'
    """
    rng = np.random.default_rng([seed, zlib.crc32(name.encode("utf-8"))])
    letters = "".join(_ALPHABET[int(i)] for i in rng.integers(len(_ALPHABET), size=8))
    return f"{OBJECT_TYPES.get(kind, 'Object')}_{letters}"


@dataclass(frozen=True)
class Timeline:
    """Where the household's objects stand in each episode, and the moves in between.

    Attributes
    ----------
    household : Household
    seed : int
        The seed it was drawn from (also the object identities' seed).
    steps : tuple of HouseholdStep
        Consecutive steps (episodes), from ``steps[0].step``.
    moves : tuple of Move
        The moves into these steps, in time order; a slice holds the move into its first
        step too (made after the previous slice's last episode).
    """

    household: Household
    seed: int
    steps: tuple[HouseholdStep, ...]
    moves: tuple[Move, ...]

    def __len__(self) -> int:
        return len(self.steps)

    @property
    def start(self) -> int:
        """The simulation-wide number of the first step."""
        return self.steps[0].step if self.steps else 0

    def object_id(self, name: str) -> str:
        """The object individual of the object called ``name`` (see :func:`object_id`)."""
        return object_id(self.seed, name, self.household.kind_of(name))

    def slice(self, start: int, stop: int) -> Timeline:
        """The steps ``start`` to ``stop - 1`` (simulation-wide numbers) and their moves.

        Raises
        ------
        UsageError
            If the range is empty or not inside this timeline.
        """
        first = self.start
        if not first <= start < stop <= first + len(self.steps):
            raise UsageError(
                f"steps {start} to {stop - 1} are not inside the timeline's {first} to "
                f"{first + len(self.steps) - 1}"
            )
        steps = self.steps[start - first : stop - first]
        moves = tuple(m for m in self.moves if start <= m.step < stop)
        return Timeline(self.household, self.seed, steps, moves)

    def to_dict(self) -> dict[str, Any]:
        """The household (with each object's ``id``) and the moves, JSON-friendly."""
        household = self.household.to_dict()
        for obj in household["objects"]:
            obj["id"] = self.object_id(obj["name"])
        return {
            "household": household,
            "moves": [m.to_dict() for m in self.moves],
            "steps": [self.start, self.start + len(self.steps)],
            "area_usage": self.area_usage(),
        }

    def area_usage(self) -> dict[str, int]:
        """Per area, how many (object, episode) pairs of these steps it held."""
        usage = {a.name: 0 for a in self.household.areas}
        for step in self.steps:
            for area in step.areas:
                usage[area] += 1
        return usage


def _weighted(areas: Sequence[Area], rng: np.random.Generator) -> Area:
    weights = np.array([a.weight for a in areas], dtype=np.float64)
    return areas[int(rng.choice(len(areas), p=weights / weights.sum()))]


def _place(
    group: Sequence[tuple[str, str]], area: Area, rng: np.random.Generator
) -> list[SceneObject]:
    """The objects of an arrangement standing in ``area``, apart by the gap, random yaws."""
    for _attempt in range(_ATTEMPTS):
        spots: list[tuple[float, float, float]] = []  # x, y, footprint radius
        for _, kind in group:
            r = area.radius * math.sqrt(float(rng.random()))  # uniform over the disc
            a = float(rng.uniform(-math.pi, math.pi))
            x, y = area.centre[0] + r * math.cos(a), area.centre[1] + r * math.sin(a)
            radius = _footprint(kind)
            if any(
                math.hypot(x - ox, y - oy) < radius + o_r + COMPANION_GAP for ox, oy, o_r in spots
            ):
                break
            spots.append((x, y, radius))
        else:
            out = []
            for (name, kind), (x, y, _) in zip(group, spots, strict=True):
                yaw = float(rng.uniform(-math.pi, math.pi))
                size = OBJECT_SIZES[kind]
                pose = Pose(
                    (x, y, TABLE_TOP + size[2] / 2),
                    (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)),
                )
                out.append(SceneObject(name, kind, pose, size))
            return out
    names = [name for name, _ in group]
    raise UsageError(
        f"the objects {names} do not fit area {area.name!r} (radius {area.radius} m) "
        f"{COMPANION_GAP} m apart: make the area larger or the arrangement smaller"
    )


def make_timeline(episodes: int, *, seed: int, household: Household | None = None) -> Timeline:
    """Draw where the household's objects stand in each of ``episodes`` episodes.

    Parameters
    ----------
    episodes : int
        How many episodes the whole simulation has (steps ``0 … episodes - 1``).
    seed : int
        Non-negative; the only source of randomness (with the household's rates).
    household : Household, optional
        Default: ``Household()``.

    Returns
    -------
    Timeline

    Examples
    --------
    >>> t = make_timeline(5, seed=1)
    >>> len(t), [o.name for o in t.steps[0].objects]
    (5, ['cup0', 'box1', 'cube2'])
    >>> make_timeline(5, seed=1) == t
    True
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise UsageError(f"episodes must be at least 1, got {episodes!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise UsageError(f"seed must be a non-negative integer, got {seed!r}")
    hh = household or Household()
    rng = np.random.default_rng([seed, zlib.crc32(b"household")])
    where: dict[str, str] = {}  # arrangement → area
    poses: dict[str, SceneObject] = {}
    for arrangement in hh.arrangements:
        free = [a for a in hh.areas if a.name not in where.values()]
        area = _weighted(free, rng)
        where[arrangement.name] = area.name
        poses.update({o.name: o for o in _place(hh._kinds(arrangement), area, rng)})
    area_of = {name: where[a.name] for a in hh.arrangements for name in a.objects}
    steps: list[HouseholdStep] = []
    moves: list[Move] = []
    for step in range(episodes):
        if step > 0:
            for arrangement in hh.arrangements:
                if rng.random() >= hh.p_move:
                    continue
                taken = {v for k, v in where.items() if k != arrangement.name}
                area = _weighted([a for a in hh.areas if a.name not in taken], rng)
                moves.append(
                    Move(
                        step,
                        arrangement.name,
                        arrangement.objects,
                        where[arrangement.name],
                        area.name,
                    )
                )
                where[arrangement.name] = area.name
                poses.update({o.name: o for o in _place(hh._kinds(arrangement), area, rng)})
                area_of.update(dict.fromkeys(arrangement.objects, area.name))
        names = [name for name, _ in hh.objects]
        steps.append(
            HouseholdStep(step, tuple(poses[n] for n in names), tuple(area_of[n] for n in names))
        )
    return Timeline(hh, seed, tuple(steps), tuple(moves))


def base_spot(area: Area, rng: np.random.Generator) -> Pose:
    """Where the base stops to grasp from ``area``: in front of it, facing its centre.

    x uniform in :data:`BASE_X`, y within 0.05 m of the area's, the heading within 0.1 rad
    of the direction to the area's centre; ``panda_link0`` at table-top height. Three
    draws from ``rng``.
    """
    x = float(rng.uniform(*BASE_X))
    y = area.centre[1] + float(rng.uniform(-_BASE_Y_SPREAD, _BASE_Y_SPREAD))
    yaw = math.atan2(area.centre[1] - y, area.centre[0] - x)
    yaw += float(rng.uniform(-_BASE_YAW_SPREAD, _BASE_YAW_SPREAD))
    return Pose((x, y, TABLE_TOP), (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)))


def in_view(base: Pose, position: Sequence[float], household: Household) -> bool:
    """Whether a point (shape (3,) or (2,), m, ``map``) is in the robot's view from ``base``.

    In view: within ``household.view_range`` horizontally of the base and within
    ``household.view_half_angle`` of its heading (the base's yaw).
    """
    dx, dy = position[0] - base.position[0], position[1] - base.position[1]
    if math.hypot(dx, dy) > household.view_range:
        return False
    o = base.orientation
    heading = 2.0 * math.atan2(o[2], o[3])
    off = (math.atan2(dy, dx) - heading + math.pi) % (2 * math.pi) - math.pi
    return abs(off) <= household.view_half_angle


@dataclass(frozen=True)
class Sighting:
    """One object seen in an episode, as the task log has it.

    Attributes
    ----------
    object_name : str
    kind : str
    position : tuple of 3 float
        The logged position (m, ``map``): the true one plus noise.
    orientation : tuple of 4 float
        The logged (true) orientation, ``(x, y, z, w)``.
    """

    object_name: str
    kind: str
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]


@dataclass(frozen=True)
class Observation:
    """What the robot's perception reported in one episode.

    Attributes
    ----------
    in_view : tuple of str
        The objects in view (:func:`in_view`), in the household's order.
    target : Sighting or None
        The target's sighting, None when it was not found.
    others : tuple of Sighting
        The other objects seen, in the household's order.
    """

    in_view: tuple[str, ...]
    target: Sighting | None
    others: tuple[Sighting, ...]

    @property
    def seen(self) -> tuple[str, ...]:
        """Names of every object seen, the target's first when it was found."""
        first = () if self.target is None else (self.target.object_name,)
        return first + tuple(s.object_name for s in self.others)


def observe(
    step: HouseholdStep,
    base: Pose,
    target: str,
    *,
    found: bool,
    rng: np.random.Generator,
    household: Household,
) -> Observation:
    """What perception reports from ``base`` (see Perception in the module docstring).

    Draws, per object in the household's order: for the target three normals (its
    noise, drawn whether or not it was found); for another object in view one uniform
    (occluded or not) and, when seen, three normals. Nothing for objects out of view.

    Parameters
    ----------
    step : HouseholdStep
    base : Pose
        The base's pose in ``map`` during the perception.
    target : str
    found : bool
        Whether the target was found (the episode's ``ObjectNotFound`` draw).
    rng : numpy.random.Generator
    household : Household

    Returns
    -------
    Observation
    """
    view: list[str] = []
    others: list[Sighting] = []
    seen_target: Sighting | None = None
    sigma = household.position_noise
    for obj in step.objects:
        visible = in_view(base, obj.pose.position, household)
        if visible:
            view.append(obj.name)
        if obj.name == target:
            noise = rng.normal(0.0, sigma, 3)
            if found:
                seen_target = _sighting(obj, noise)
        elif visible and rng.random() >= household.p_occluded:
            others.append(_sighting(obj, rng.normal(0.0, sigma, 3)))
    return Observation(tuple(view), seen_target, tuple(others))


def _sighting(obj: SceneObject, noise: FloatArray) -> Sighting:
    p = np.asarray(obj.pose.position) + noise
    return Sighting(
        obj.name, obj.kind, (float(p[0]), float(p[1]), float(p[2])), obj.pose.orientation
    )
