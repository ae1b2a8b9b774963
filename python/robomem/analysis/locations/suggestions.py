"""Where objects are likely to be: search areas and companions learned from sightings.

The input is what perception recorded in the task logs (:mod:`robomem.io.sightings`):
sightings (an object's identity, kind, time and pose in a frame) and manipulations
(tasks that acted on objects). Everything is computed in one world frame; the rules:

World frame
    One frame is used: the ``frame`` asked for, or by default the frame of most
    sightings (ties: the alphabetically first). Sightings in any other frame are
    never mixed in: they are counted by frame (:attr:`Stays.other_frames`) and
    reported in a :class:`Suggestion`'s notes.

Identities
    With ``identities="object"`` a sighting's object is its :attr:`Sighting.object`
    (the object individual of the log). Logs whose objects have no stable individual
    (every sighting its own designator, as in the real KnowRob logs and robomem's
    plain simulations) are read with ``identities="place"``: the identity is the kind
    plus the place (a sighting belongs to a stay of its kind within ``same_place``).
    ``"auto"`` (the default) picks ``"object"`` when some identity was seen in two or
    more sightings, and ``"place"`` otherwise.

Stays: repeated sightings counted once (:func:`dedupe`)
    The sightings of one object, in time order, form one *stay* while each lies
    within ``same_place`` metres of the stay's *first* sighting and no manipulation
    of that object *ended* strictly between the previous sighting and this one; any
    other sighting starts a new stay. Only a manipulation's end counts because CRAM's
    GRASP perceives its object before touching it: the grasp starts before the
    sighting it acts on, and the object can have moved only once it ends. Every
    manipulation of the object counts, whether or not it moved it (a failed grasp
    breaks the stay too). In ``"place"`` mode a sighting joins the nearest stay of
    its kind whose first sighting is within ``same_place`` and that no manipulation
    of one of its members' identities broke since its last sighting; two objects of
    one kind that take turns at one place are then one stay. A stay has its first
    and last time seen, its number of sightings, its *occasions* (sightings, a burst
    within ``window`` seconds of the first of it counted once) and the mean position
    of its sightings.

Search areas (:func:`areas`)
    The stays of a kind (matched case-insensitively: ``"cup"`` finds ``Cup``) are
    clustered on their positions with scikit-learn's DBSCAN (``eps`` metres,
    ``min_samples`` stays; deterministic: the stays in the order of their first
    sighting). An area has its centre (the mean of its stays' positions), its spread
    (the RMS distance of the stays to the centre, and the per-axis standard
    deviation), its occasions (how often something of the kind was seen there), its
    count (stays: how often it was found newly put there), its raw sightings, its
    last time seen and its objects. Areas are ranked by occasions, more first (how
    often the kind was seen there measures how long things stand there; stays alone
    would rank an area where the cup stood for a week below one where it was put
    down twice for a minute), then by count, then by the last time seen, later first.
    Stays in no cluster (DBSCAN's noise) are areas of their own, with count 1 and no
    spread, ranked after every cluster (among themselves the same way). ``eps``
    should lie between the spacing of placements within an area and the gap between
    areas (the default 0.12 m suits areas some 0.15 m across).

Companions: what is seen together (:func:`companions`)
    Sightings (in the world frame) are grouped into *scenes* in time order: a scene
    starts at the first sighting not yet in a scene and holds every sighting within
    ``window`` seconds after it. Two objects are *seen together* in a scene when a
    sighting of one lies within ``together`` metres of a sighting of the other. Per
    pair: the scenes together, each object's number of scenes, and the strength
    ``together / min(scenes of a, scenes of b)`` (1 when the rarer of the two was
    always seen with the other).

Search suggestions (:func:`suggest`)
    The memories are restricted to ``at`` (sightings at or before it, manipulations
    started at or before it). For each object asked about (the one named, or every
    object of the kind) its last sighting is where it was last seen. A companion of
    it (strength at least ``min_strength``, at least ``min_scenes`` scenes together)
    that was seen *after* that, more than ``moved`` metres from where the companion
    was when the object was last seen (its last sighting up to ``window`` seconds
    after the object's), is evidence that the object moved with it. Evidence whose
    new sightings lie within ``2 * together`` of each other is one place. Where the
    object is predicted there depends on how the pair stands together, learned from
    its scenes together grouped into placements (a scene joins the first placement
    whose first scene saw the first of the two, by name, within ``moved`` of where
    this scene sees it):

    - *rigid* (seen together at two or more placements, the RMS deviation of the
      placements' mean offsets at most ``same_place``): the object's last position
      moved as its companions moved, by a planar rigid motion (a turn about the
      vertical and a shift) fitted to two or more companions' old and new positions
      when its RMS residual is at most ``same_place``, else by their mean shift;
    - *loose* (the offsets vary more) or *unknown* (one placement only): the
      companions' new positions plus their mean offset to the object over the
      placements, moved to the centre of the nearest area within ``together / 2``
      (a cluster of stays of any kind, or an area of the object's own), since the
      offset then tells the area but not the spot.

    Companion places come first (more companions, then larger total strength, then
    more recent); then the areas of the kind (of the one object, when an object was
    named), ranked as above; an area within ``together / 2`` of a companion place is
    merged into it (its counts are the place's).

Reading (:func:`read_memories`, :func:`where`)
    Every ``*.owl`` file named, or under a folder named (sorted), is read with
    :func:`~robomem.io.sightings.read_sightings`. When no log has a sighting with a
    pose, :class:`NoLocationsError` (an :class:`~robomem.errors.InputError`) is
    raised, saying what each log holds, e.g. ``cram_log.owl: 13 perception results,
    none with a pose: no locations can be learned``; a command prints it and exits
    non-zero rather than answering from nothing. A suggestion notes the logs that
    contributed no pose.

Times print as ISO 8601 UTC when they are unix seconds (at or after 1e9, i.e.
September 2001), else as seconds.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from robomem._skips import SkipCounter, check_on_error, describe_skips
from robomem.errors import FormatError, InputError, SourceNotFoundError, UsageError
from robomem.io.sightings import Manipulation, Sighting, SightingLog, read_sightings

__all__ = [
    "Area",
    "CoOccurrence",
    "Companion",
    "Memories",
    "NoLocationsError",
    "Place",
    "Stay",
    "Stays",
    "Suggestion",
    "areas",
    "companions",
    "dedupe",
    "find_task_logs",
    "read_memories",
    "suggest",
    "where",
]

Vector3 = tuple[float, float, float]
FloatArray = npt.NDArray[np.float64]

_IDENTITIES = ("auto", "object", "place")
_UNIX = 1e9


class NoLocationsError(InputError):
    """The memories hold no sighting with a pose: no locations can be learned."""


# ------------------------------------------------------------------------------ values


@dataclass(frozen=True, slots=True)
class Stay:
    """One object at one place: its sightings there counted once.

    Attributes
    ----------
    object : str
        The identity (in ``"place"`` mode: that of the stay's first sighting).
    kind : str
        The object's kind.
    first_seen, last_seen : float
        Seconds.
    count : int
        Raw sightings in the stay.
    occasions : int
        Times it was seen there, sightings within ``window`` seconds of the
        occasion's first counted once (a burst of looks is one occasion).
    position : tuple of 3 float
        The mean position of the sightings, metres in ``frame``.
    frame : str
        The world frame.
    designators : tuple of str
        The sightings' designators, in time order.
    objects : tuple of str
        The identities of the sightings (one, except in ``"place"`` mode).
    """

    object: str
    kind: str
    first_seen: float
    last_seen: float
    count: int
    occasions: int
    position: Vector3
    frame: str
    designators: tuple[str, ...]
    objects: tuple[str, ...]


@dataclass(frozen=True)
class Stays:
    """The stays of a set of sightings, and what was left out.

    Attributes
    ----------
    stays : tuple of Stay
        By first sighting (ties: by identity).
    frame : str or None
        The world frame (None when there were no sightings).
    identities : {"object", "place"}
        How identities were read (see the module docstring).
    other_frames : dict of str to int
        Sightings in other frames, by frame: not used.
    """

    stays: tuple[Stay, ...]
    frame: str | None
    identities: str
    other_frames: dict[str, int] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.stays)

    def __iter__(self) -> Iterator[Stay]:
        return iter(self.stays)


@dataclass(frozen=True, slots=True)
class Area:
    """A search area: a density cluster of the stays of one kind.

    Attributes
    ----------
    kind : str
        The kind as the log spells it.
    centre : tuple of 3 float
        The mean of the stays' positions, metres.
    spread : float
        RMS distance of the stays' positions to the centre, metres.
    spread_xyz : tuple of 3 float
        Per-axis standard deviation of the stays' positions, metres.
    occasions : int
        How often something of the kind was seen here (its stays' occasions): the
        rank's first key.
    count : int
        Stays: how often something of the kind was found newly placed here.
    sightings : int
        Raw sightings of those stays.
    first_seen, last_seen : float
        Seconds.
    objects : tuple of str
        The identities of the stays, sorted.
    clustered : bool
        False for a lone stay (DBSCAN noise), an area of its own.
    frame : str
        The world frame.
    """

    kind: str
    centre: Vector3
    spread: float
    spread_xyz: Vector3
    occasions: int
    count: int
    sightings: int
    first_seen: float
    last_seen: float
    objects: tuple[str, ...]
    clustered: bool
    frame: str


@dataclass(frozen=True, slots=True)
class Companion:
    """Two objects (or kinds) and how often they were seen together.

    Attributes
    ----------
    a, b : str
        The two, ``a < b``.
    together : int
        Scenes in which they were seen together.
    scenes_a, scenes_b : int
        Scenes in which each was seen.
    strength : float
        ``together / min(scenes_a, scenes_b)``, in ``[0, 1]``.
    offset : tuple of 3 float
        Mean of ``b - a`` (the closest pair of their sightings) over the scenes
        together, metres.
    offset_spread : float
        RMS deviation of ``b - a`` from that mean, metres.
    links : tuple of (str, str)
        Per scene together, the designators of the two sightings that were closest.
    """

    a: str
    b: str
    together: int
    scenes_a: int
    scenes_b: int
    strength: float
    offset: Vector3
    offset_spread: float
    links: tuple[tuple[str, str], ...] = ()

    def other(self, name: str) -> str:
        """The other one of the pair."""
        return self.b if name == self.a else self.a


@dataclass(frozen=True)
class CoOccurrence:
    """What is seen with what.

    Attributes
    ----------
    pairs : tuple of Companion
        Every pair seen together at least once, strongest first (then by more scenes
        together, then by name).
    scenes : int
        Scenes in all.
    by : {"object", "kind"}
        What the names are: identities, or kinds.
    frame : str or None
        The world frame.
    other_frames : dict of str to int
        Sightings in other frames, not used.
    """

    pairs: tuple[Companion, ...]
    scenes: int
    by: str
    frame: str | None
    other_frames: dict[str, int] = field(default_factory=dict)

    def of(self, name: str) -> list[Companion]:
        """The pairs that hold ``name``, strongest first."""
        return [p for p in self.pairs if name in (p.a, p.b)]


@dataclass(frozen=True)
class Memories:
    """Sightings and manipulations of a set of task logs, in time order.

    Attributes
    ----------
    sightings : tuple of Sighting
        By time (ties: by the order of the logs, then of the log).
    manipulations : tuple of Manipulation
        By start.
    logs : tuple of SightingLog
        One per task log read, in the order read (empty when built from values).
    """

    sightings: tuple[Sighting, ...]
    manipulations: tuple[Manipulation, ...] = ()
    logs: tuple[SightingLog, ...] = ()

    @classmethod
    def from_logs(cls, logs: Iterable[SightingLog]) -> Memories:
        """Merge the logs' sightings and manipulations (stable sort by time).

        Parameters
        ----------
        logs : iterable of SightingLog

        Returns
        -------
        Memories
        """
        logs = tuple(logs)
        sightings = sorted((s for log in logs for s in log.sightings), key=lambda s: s.time)
        manipulations = sorted(
            (m for log in logs for m in log.manipulations), key=lambda m: m.start
        )
        return cls(tuple(sightings), tuple(manipulations), logs)

    @property
    def sources(self) -> tuple[str, ...]:
        """The task logs, in the order read."""
        return tuple(log.source for log in self.logs)

    def before(self, at: float | None) -> Memories:
        """The memories up to ``at`` seconds: sightings at or before it, manipulations
        started at or before it (all of them for ``None``).

        Parameters
        ----------
        at : float or None

        Returns
        -------
        Memories
        """
        if at is None:
            return self
        if not math.isfinite(at):
            raise UsageError(f"at must be finite seconds, got {at!r}")
        return Memories(
            tuple(s for s in self.sightings if s.time <= at),
            tuple(m for m in self.manipulations if m.start <= at),
            self.logs,
        )

    def kinds(self) -> list[str]:
        """The kinds seen, sorted."""
        return sorted({s.kind for s in self.sightings})


# ------------------------------------------------------------------------------ frames


def _world_frame(sightings: Sequence[Sighting], frame: str | None) -> str | None:
    if frame is not None:
        return frame.lstrip("/")
    counts = Counter(s.frame for s in sightings)
    if not counts:
        return None
    return min(counts, key=lambda f: (-counts[f], f))


def _split_frames(
    sightings: Sequence[Sighting], frame: str | None
) -> tuple[str | None, list[Sighting], dict[str, int]]:
    world = _world_frame(sightings, frame)
    used = [s for s in sightings if s.frame == world]
    other = Counter(s.frame for s in sightings if s.frame != world)
    return world, used, dict(sorted(other.items()))


def _check_positive(name: str, value: float) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise UsageError(f"{name} must be a positive number, got {value!r}")
    return float(value)


def _resolve_identities(identities: str, sightings: Sequence[Sighting]) -> str:
    if identities not in _IDENTITIES:
        raise UsageError(f"identities must be one of {_IDENTITIES}, got {identities!r}")
    if identities != "auto":
        return identities
    counts = Counter(s.object for s in sightings)
    return "object" if any(n > 1 for n in counts.values()) else "place"


def _by_time(sightings: Iterable[Sighting]) -> list[Sighting]:
    return sorted(sightings, key=lambda s: (s.time, s.source, s.designator))


def _distance(a: Sequence[float], b: Sequence[float]) -> float:
    return math.dist(a, b)


# ------------------------------------------------------------------------------ stays


class _Open:
    """A stay being built."""

    def __init__(self, first: Sighting) -> None:
        self.members = [first]
        self.anchor = first.position

    @property
    def last(self) -> Sighting:
        return self.members[-1]

    def identities(self) -> set[str]:
        return {s.object for s in self.members}

    def close(self, frame: str, window: float) -> Stay:
        occasions = 0
        start = -math.inf
        for s in self.members:
            if s.time > start + window:
                occasions += 1
                start = s.time
        positions = np.array([s.position for s in self.members], dtype=np.float64)
        mean = positions.mean(axis=0)
        first = self.members[0]
        return Stay(
            object=first.object,
            kind=first.kind,
            first_seen=first.time,
            last_seen=self.last.time,
            count=len(self.members),
            occasions=occasions,
            position=(float(mean[0]), float(mean[1]), float(mean[2])),
            frame=frame,
            designators=tuple(s.designator for s in self.members),
            objects=tuple(dict.fromkeys(s.object for s in self.members)),
        )


class _Breaks:
    """When manipulations of each identity ended, sorted, for "ended between" queries."""

    def __init__(self, manipulations: Iterable[Manipulation]) -> None:
        ends: dict[str, list[float]] = {}
        for m in manipulations:
            for obj in m.objects:
                ends.setdefault(obj, []).append(m.end)
        self.ends = {obj: np.sort(np.asarray(v, dtype=np.float64)) for obj, v in ends.items()}

    def between(self, objects: Iterable[str], after: float, before: float) -> bool:
        """Whether a manipulation of one of ``objects`` ended in ``(after, before)``."""
        for obj in objects:
            ends = self.ends.get(obj)
            if ends is None:
                continue
            i = int(np.searchsorted(ends, after, side="right"))
            if i < ends.size and ends[i] < before:
                return True
        return False


def dedupe(
    sightings: Iterable[Sighting],
    manipulations: Iterable[Manipulation] = (),
    *,
    same_place: float = 0.05,
    frame: str | None = None,
    identities: str = "auto",
    window: float = 2.0,
) -> Stays:
    """Count repeated sightings of an object that has not moved once: its stays.

    The rule is in the module docstring (Stays).

    Parameters
    ----------
    sightings : iterable of Sighting
        Any order.
    manipulations : iterable of Manipulation
        Tasks that acted on objects; one that ended between two sightings of an
        object separates them.
    same_place : float
        Metres: how far from a stay's first sighting a sighting may be and still
        belong to it.
    frame : str, optional
        The world frame; by default the frame of most sightings.
    identities : {"auto", "object", "place"}
        How an object is recognised again (see the module docstring).
    window : float
        Seconds: sightings of a stay within this much of an occasion's first are
        one occasion (:attr:`Stay.occasions`).

    Returns
    -------
    Stays
        The stays in the world frame, and the count of sightings in other frames.

    Raises
    ------
    UsageError
        If ``same_place`` is not a positive number or ``identities`` is unknown.
    """
    same_place = _check_positive("same_place", same_place)
    window = _check_positive("window", window)
    all_sightings = list(sightings)
    world, used, other = _split_frames(all_sightings, frame)
    mode = _resolve_identities(identities, used)
    if world is None:
        return Stays((), None, mode, other)
    breaks = _Breaks(manipulations)
    closed: list[Stay] = []
    if mode == "object":
        current: dict[str, _Open] = {}
        for s in _by_time(used):
            stay = current.get(s.object)
            if stay is not None and (
                _distance(s.position, stay.anchor) <= same_place
                and not breaks.between((s.object,), stay.last.time, s.time)
            ):
                stay.members.append(s)
                continue
            if stay is not None:
                closed.append(stay.close(world, window))
            current[s.object] = _Open(s)
        closed += [stay.close(world, window) for stay in current.values()]
    else:
        by_kind: dict[str, list[_Open]] = {}
        for s in _by_time(used):
            candidates = [
                stay
                for stay in by_kind.get(s.kind, [])
                if _distance(s.position, stay.anchor) <= same_place
                and not breaks.between(stay.identities(), stay.last.time, s.time)
            ]
            if candidates:
                best = min(candidates, key=lambda st: _distance(s.position, st.anchor))
                best.members.append(s)
            else:
                by_kind.setdefault(s.kind, []).append(_Open(s))
        closed += [stay.close(world, window) for stays in by_kind.values() for stay in stays]
    closed.sort(key=lambda st: (st.first_seen, st.object, st.designators[0]))
    return Stays(tuple(closed), world, mode, other)


# ------------------------------------------------------------------------------ areas


def _same_kind(a: str, b: str) -> bool:
    return a.casefold() == b.casefold()


def _area(members: Sequence[Stay], clustered: bool) -> Area:
    positions = np.array([st.position for st in members], dtype=np.float64)
    centre = positions.mean(axis=0)
    rms = float(np.sqrt(np.mean(np.sum((positions - centre) ** 2, axis=1))))
    std = positions.std(axis=0)
    return Area(
        kind=members[0].kind,
        centre=(float(centre[0]), float(centre[1]), float(centre[2])),
        spread=rms,
        spread_xyz=(float(std[0]), float(std[1]), float(std[2])),
        occasions=sum(st.occasions for st in members),
        count=len(members),
        sightings=sum(st.count for st in members),
        first_seen=min(st.first_seen for st in members),
        last_seen=max(st.last_seen for st in members),
        objects=tuple(sorted({o for st in members for o in st.objects})),
        clustered=clustered,
        frame=members[0].frame,
    )


def areas(
    stays: Stays | Iterable[Stay],
    kind: str | None = None,
    *,
    eps: float = 0.12,
    min_samples: int = 2,
) -> list[Area]:
    """The search areas of a kind: density clusters of its stays, best first.

    The clustering and the ranking are in the module docstring (Search areas).

    Parameters
    ----------
    stays : Stays or iterable of Stay
        From :func:`dedupe`; all in one frame.
    kind : str, optional
        The kind, case-insensitively; all stays when None (kinds are then clustered
        together).
    eps : float
        DBSCAN's neighbourhood radius, metres.
    min_samples : int
        Stays a neighbourhood needs to make a cluster (counting the stay itself).

    Returns
    -------
    list of Area
        Clusters by occasions (more first), then count (more first), then last
        time seen (later first); then the lone stays, ranked the same way. Empty
        when no stay is of the kind.

    Raises
    ------
    UsageError
        If ``eps`` is not positive, ``min_samples`` is below 1, or the stays are in
        more than one frame.
    """
    from sklearn.cluster import DBSCAN

    eps = _check_positive("eps", eps)
    if isinstance(min_samples, bool) or not isinstance(min_samples, int) or min_samples < 1:
        raise UsageError(f"min_samples must be an integer >= 1, got {min_samples!r}")
    chosen = [st for st in stays if kind is None or _same_kind(st.kind, kind)]
    if not chosen:
        return []
    frames = {st.frame for st in chosen}
    if len(frames) > 1:
        raise UsageError(f"stays in more than one frame cannot be clustered: {sorted(frames)}")
    chosen.sort(key=lambda st: (st.first_seen, st.object, st.designators[0]))
    positions = np.array([st.position for st in chosen], dtype=np.float64)
    labels = DBSCAN(eps=eps, min_samples=min_samples).fit(positions).labels_
    clusters: dict[int, list[Stay]] = {}
    lone: list[Area] = []
    for label, st in zip(labels.tolist(), chosen, strict=True):
        if label < 0:
            lone.append(_area([st], clustered=False))
        else:
            clusters.setdefault(int(label), []).append(st)
    found = [_area(members, clustered=True) for members in clusters.values()]
    found.sort(key=lambda a: (-a.occasions, -a.count, -a.last_seen, a.centre))
    lone.sort(key=lambda a: (-a.occasions, -a.last_seen, a.centre))
    return found + lone


# ------------------------------------------------------------------------------ companions


def _scenes(sightings: Sequence[Sighting], window: float) -> list[list[Sighting]]:
    scenes: list[list[Sighting]] = []
    start = -math.inf
    for s in sightings:
        if not scenes or s.time > start + window:
            scenes.append([])
            start = s.time
        scenes[-1].append(s)
    return scenes


def companions(
    sightings: Iterable[Sighting],
    *,
    together: float = 0.3,
    window: float = 2.0,
    frame: str | None = None,
    by: str = "auto",
) -> CoOccurrence:
    """Which objects are seen together, and how reliably.

    Scenes and the strength are defined in the module docstring (Companions).

    Parameters
    ----------
    sightings : iterable of Sighting
        Raw sightings (not stays: scenes need every sighting), any order.
    together : float
        Metres: how close two sightings of a scene must be for their objects to
        count as seen together.
    window : float
        Seconds: a scene holds the sightings within this much after its first.
    frame : str, optional
        The world frame; by default the frame of most sightings.
    by : {"auto", "object", "kind"}
        Pair identities, or kinds; ``"auto"`` pairs identities when they are stable
        (some identity seen twice) and kinds otherwise.

    Returns
    -------
    CoOccurrence

    Raises
    ------
    UsageError
        On a non-positive ``together`` or ``window`` or an unknown ``by``.
    """
    together = _check_positive("together", together)
    window = _check_positive("window", window)
    if by not in ("auto", "object", "kind"):
        raise UsageError(f"by must be 'auto', 'object' or 'kind', got {by!r}")
    world, used, other = _split_frames(list(sightings), frame)
    if by == "auto":
        by = "object" if _resolve_identities("auto", used) == "object" else "kind"

    def key(s: Sighting) -> str:
        return s.object if by == "object" else s.kind

    scenes = _scenes(_by_time(used), window)
    seen: Counter[str] = Counter()
    joint: Counter[tuple[str, str]] = Counter()
    offsets: dict[tuple[str, str], list[FloatArray]] = {}
    links: dict[tuple[str, str], list[tuple[str, str]]] = {}
    for scene in scenes:
        where: dict[str, list[FloatArray]] = {}
        named: dict[str, list[str]] = {}
        for s in scene:
            where.setdefault(key(s), []).append(np.asarray(s.position, dtype=np.float64))
            named.setdefault(key(s), []).append(s.designator)
        names = sorted(where)
        seen.update(names)
        for i, a in enumerate(names):
            pa = np.array(where[a])
            for b in names[i + 1 :]:
                pb = np.array(where[b])
                gaps = np.linalg.norm(pa[:, None, :] - pb[None, :, :], axis=2)
                j, k = np.unravel_index(int(np.argmin(gaps)), gaps.shape)
                if gaps[j, k] <= together:
                    joint[(a, b)] += 1
                    offsets.setdefault((a, b), []).append(pb[k] - pa[j])
                    links.setdefault((a, b), []).append((named[a][j], named[b][k]))
    pairs = []
    for (a, b), n in joint.items():
        deltas = np.array(offsets[(a, b)])
        mean = deltas.mean(axis=0)
        deviation = float(np.sqrt(np.mean(np.sum((deltas - mean) ** 2, axis=1))))
        pairs.append(
            Companion(
                a=a,
                b=b,
                together=n,
                scenes_a=seen[a],
                scenes_b=seen[b],
                strength=n / min(seen[a], seen[b]),
                offset=(float(mean[0]), float(mean[1]), float(mean[2])),
                offset_spread=deviation,
                links=tuple(links[(a, b)]),
            )
        )
    pairs.sort(key=lambda p: (-p.strength, -p.together, p.a, p.b))
    return CoOccurrence(tuple(pairs), len(scenes), by, world, other)


# ------------------------------------------------------------------------------ suggestions


@dataclass(frozen=True, slots=True)
class Place:
    """One place to search, with why.

    Attributes
    ----------
    rank : int
        1 for the best.
    centre : tuple of 3 float
        Metres, in the suggestion's frame.
    spread : float
        RMS distance to the centre, metres (of an area's stays, or of the companions'
        predictions of a companion place).
    spread_xyz : tuple of 3 float
        Per-axis standard deviation, metres.
    occasions : int
        Times the object (kind) was seen in the area (0 for a companion place
        matching no area).
    count : int
        Stays of the area (0 for a companion place matching no area).
    sightings : int
        Raw sightings behind the place.
    last_seen : float or None
        Seconds: the latest sighting behind the place.
    basis : {"companion", "area", "lone"}
        Companion evidence, a cluster of stays, or one stay in no cluster.
    reason : str
        Why, in words.
    objects : tuple of str
        The objects (or companions) behind the place.
    """

    rank: int
    centre: Vector3
    spread: float
    spread_xyz: Vector3
    occasions: int
    count: int
    sightings: int
    last_seen: float | None
    basis: str
    reason: str
    objects: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        """The place as plain JSON values.

        Returns
        -------
        dict
        """
        return {
            "rank": self.rank,
            "centre": list(self.centre),
            "spread": self.spread,
            "spread_xyz": list(self.spread_xyz),
            "occasions": self.occasions,
            "count": self.count,
            "sightings": self.sightings,
            "last_seen": self.last_seen,
            "last_seen_iso": _iso(self.last_seen),
            "basis": self.basis,
            "reason": self.reason,
            "objects": list(self.objects),
        }


@dataclass(frozen=True)
class Suggestion:
    """Where to search for an object or a kind, best first.

    Attributes
    ----------
    query : str
        What was asked.
    kind : str or None
        The kind found for it (None when nothing matched).
    objects : tuple of str
        The objects asked about (one when the query named an object).
    frame : str or None
        The frame of the centres.
    at : float or None
        The memories were restricted to this time.
    places : tuple of Place
        Best first.
    last_seen : tuple of (str, float, tuple of 3 float)
        Per object asked about: (object, time, position) of its last sighting.
    notes : tuple of str
        What the answer left out or could not use (other frames, logs without poses,
        nothing seen).
    sources : tuple of str
        The task logs.
    """

    query: str
    kind: str | None
    objects: tuple[str, ...]
    frame: str | None
    at: float | None
    places: tuple[Place, ...]
    last_seen: tuple[tuple[str, float, Vector3], ...] = ()
    notes: tuple[str, ...] = ()
    sources: tuple[str, ...] = ()

    @property
    def best(self) -> Place | None:
        """The first place, or None."""
        return self.places[0] if self.places else None

    def to_dict(self) -> dict[str, Any]:
        """The answer as plain JSON values (what ``robomem where --json`` prints).

        Returns
        -------
        dict
            ``query``, ``kind``, ``objects``, ``frame``, ``at`` (and ``at_iso``),
            ``places`` (each as :meth:`Place.to_dict`), ``last_seen`` (a list of
            ``{"object", "time", "time_iso", "position"}``), ``notes``, ``sources``.
        """
        return {
            "query": self.query,
            "kind": self.kind,
            "objects": list(self.objects),
            "frame": self.frame,
            "at": self.at,
            "at_iso": _iso(self.at),
            "places": [p.to_dict() for p in self.places],
            "last_seen": [
                {"object": o, "time": t, "time_iso": _iso(t), "position": list(p)}
                for o, t, p in self.last_seen
            ],
            "notes": list(self.notes),
            "sources": list(self.sources),
        }

    def render(self) -> str:
        """The answer for people: one line per place, best first, then the notes.

        Returns
        -------
        str
            Lines without a trailing newline.
        """
        head = f"where to search for {self.query!r}"
        if self.kind is not None and self.kind.casefold() != self.query.casefold():
            head += f" ({self.kind})"
        if self.at is not None:
            head += f", memories up to {_when(self.at)}"
        if self.frame is not None:
            head += f", positions in {self.frame!r}"
        lines = [head + ":"]
        if not self.places:
            lines.append("  no place to suggest")
        for p in self.places:
            seen = f"last seen {_when(p.last_seen)}" if p.last_seen is not None else ""
            stats = []
            if p.count:
                stats.append(f"seen {_count(p.occasions, 'time')}, put {_count(p.count, 'time')}")
            if seen:
                stats.append(seen)
            lines.append(
                f"  {p.rank}. {_xyz(p.centre)} ± {p.spread:.3f} m  [{p.basis}]  " + ", ".join(stats)
            )
            lines.append(f"     {p.reason}")
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)


def _iso(t: float | None) -> str | None:
    if t is None or not t >= _UNIX:
        return None
    text = datetime.fromtimestamp(t, tz=UTC).isoformat(timespec="milliseconds")
    return text.replace(".000+00:00", "Z").replace("+00:00", "Z")


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def _when(t: float | None) -> str:
    if t is None:
        return "never"
    return _iso(t) or f"t={t:.3f} s"


def _xyz(p: Sequence[float] | FloatArray) -> str:
    return "(" + ", ".join(f"{v:.3f}" for v in p) + ")"


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.1f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    if seconds < 172800:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"


@dataclass(slots=True)
class _Evidence:
    companion: str
    pair: Companion
    old: FloatArray  # where the companion was when the target was last seen
    new: FloatArray  # where it was seen since
    new_time: float
    offset: FloatArray  # mean of target - companion over their scenes together


@dataclass(slots=True)
class _Candidate:
    centre: FloatArray
    spread: float
    spread_xyz: FloatArray
    evidence: list[_Evidence]
    target: str
    rigid: bool
    strength: float
    latest: float
    reason: str
    occasions: int = 0
    count: int = 0
    sightings: int = 0


def _planar_fit(old: FloatArray, new: FloatArray) -> tuple[FloatArray, FloatArray, float]:
    """A turn about z and a translation moving ``old`` (k, 3) onto ``new`` (k, 3).

    Returns the 3x3 rotation, the translation (3,) and the RMS residual.
    """
    po = old[:, :2] - old[:, :2].mean(axis=0)
    pn = new[:, :2] - new[:, :2].mean(axis=0)
    h = po.T @ pn
    theta = math.atan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1])
    c, s = math.cos(theta), math.sin(theta)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    shift = new.mean(axis=0) - old.mean(axis=0) @ rot.T
    moved = old @ rot.T + shift
    residual = float(np.sqrt(np.mean(np.sum((moved - new) ** 2, axis=1))))
    return rot, shift, residual


def _keyer(by: str) -> Callable[[Sighting], str]:
    """The name a sighting goes by: its identity, or its kind."""

    def by_object(s: Sighting) -> str:
        return s.object

    def by_kind(s: Sighting) -> str:
        return s.kind

    return by_object if by == "object" else by_kind


def _label(name: str, kind: str, by: str) -> str:
    if by == "kind" or name.casefold() == kind.casefold():
        return f"the {kind.lower()}" if kind else name
    return f"the {kind.lower()} {name}" if kind else name


def _shape(
    pair: Companion, sighting: dict[str, Sighting], moved: float, same_place: float
) -> tuple[str, FloatArray]:
    """How a pair stands together, and its mean offset ``b - a`` over its placements.

    The scenes together are grouped into placements: a scene joins the first
    placement whose first sighting of ``a`` is within ``moved`` of this one's.
    ``"rigid"``: seen at two or more placements, the RMS deviation of the
    placements' mean offsets at most ``same_place``; ``"loose"``: at two or more, more
    than that; ``"unknown"``: at one placement only.
    """
    anchors: list[FloatArray] = []
    offsets: list[list[FloatArray]] = []
    for da, db in pair.links:
        a, b = sighting.get(da), sighting.get(db)
        if a is None or b is None:
            continue
        pa = np.asarray(a.position, dtype=np.float64)
        offset = np.asarray(b.position, dtype=np.float64) - pa
        home = next(
            (i for i, q in enumerate(anchors) if float(np.linalg.norm(pa - q)) <= moved), None
        )
        if home is None:
            anchors.append(pa)
            offsets.append([offset])
        else:
            offsets[home].append(offset)
    if len(offsets) < 2:
        return "unknown", np.asarray(pair.offset, dtype=np.float64)
    means = np.array([np.mean(v, axis=0) for v in offsets])
    centre = means.mean(axis=0)
    deviation = float(np.sqrt(np.mean(np.sum((means - centre) ** 2, axis=1))))
    return ("rigid" if deviation <= same_place else "loose"), centre


def _companion_places(
    target: str,
    target_kind: str,
    last: Sighting,
    used: Sequence[Sighting],
    co: CoOccurrence,
    kinds: dict[str, str],
    shapes: dict[tuple[str, str], tuple[str, FloatArray]],
    placements: Sequence[Area],
    n_pooled: int,
    *,
    same_place: float,
    together: float,
    moved: float,
    window: float,
    min_strength: float,
    min_scenes: int,
) -> list[_Candidate]:
    """The places companion evidence points to for one target (see the module doc)."""
    key_of = _keyer(co.by)
    evidence: list[_Evidence] = []
    for pair in co.of(target):
        if pair.strength < min_strength or pair.together < min_scenes:
            continue
        other = pair.other(target)
        mine = [s for s in used if key_of(s) == other]
        before = [s for s in mine if s.time <= last.time + window]
        after = [s for s in mine if s.time > last.time]
        if not before or not after:
            continue
        old = np.asarray(before[-1].position, dtype=np.float64)
        new_sighting = after[-1]
        new = np.asarray(new_sighting.position, dtype=np.float64)
        if float(np.linalg.norm(new - old)) <= moved:
            continue
        offset = shapes[(pair.a, pair.b)][1]
        if pair.b == other:  # offset is b - a; the target's offset from the companion is a - b
            offset = -offset
        evidence.append(_Evidence(other, pair, old, new, new_sighting.time, offset))
    if not evidence:
        return []
    # Evidence whose new sightings are within 2 * together of each other is one place.
    groups: list[list[_Evidence]] = []
    for ev in sorted(evidence, key=lambda e: (-e.new_time, e.companion)):
        home = next(
            (
                g
                for g in groups
                if any(float(np.linalg.norm(ev.new - e.new)) <= 2 * together for e in g)
            ),
            None,
        )
        if home is None:
            groups.append([ev])
        else:
            home.append(ev)
    p_last = np.asarray(last.position, dtype=np.float64)
    out = []
    target_label = _label(target, target_kind, co.by)
    for group in groups:
        them = "it" if len(group) == 1 else "them"
        olds = np.array([e.old for e in group])
        news = np.array([e.new for e in group])
        states = {shapes[(e.pair.a, e.pair.b)][0] for e in group}
        shaped = states == {"rigid"}
        if shaped:
            predictions = news - olds + p_last
            centre = predictions.mean(axis=0)
            how = "keeps its shape with it: moved as it moved"
            if len(group) >= 2:
                how = "keeps its shape with them: moved as they moved, on average"
            if len(group) >= 2:
                rot, shift, residual = _planar_fit(olds, news)
                if residual <= same_place:
                    centre = rot @ p_last + shift
                    how = "keeps its shape with them: moved as they moved (a turn and a shift)"
            gaps = predictions - centre
            spread = float(np.sqrt(np.mean(np.sum(gaps**2, axis=1))))
            spread_xyz = predictions.std(axis=0)
        else:
            predictions = news + np.array([e.offset for e in group])
            centre = predictions.mean(axis=0)
            gaps = predictions - centre
            spread = float(np.sqrt(np.mean(np.sum(gaps**2, axis=1))))
            spread_xyz = predictions.std(axis=0)
            how = (
                f"is put down beside {them}, not in one shape"
                if "loose" in states
                else f"was seen with {them} at one place only, so beside {them} as there"
            )
            nearest = min(
                placements,
                key=lambda a: float(np.linalg.norm(np.subtract(a.centre, centre))),
                default=None,
            )
            if (
                nearest is not None
                and float(np.linalg.norm(np.subtract(nearest.centre, centre))) <= together / 2
            ):
                centre = np.asarray(nearest.centre, dtype=np.float64)
                spread, spread_xyz = nearest.spread, np.asarray(nearest.spread_xyz)
                what = (
                    nearest.kind.lower()
                    if any(nearest is own for own in placements[n_pooled:])
                    else "things"
                )
                how += (
                    f"; the area there is at {_xyz(nearest.centre)} ({what} seen there "
                    f"{_count(nearest.occasions, 'time')})"
                )
        parts = []
        for e in group:
            n = min(e.pair.scenes_a, e.pair.scenes_b)
            parts.append(
                f"{_label(e.companion, kinds.get(e.companion, ''), co.by)}, seen with "
                f"{target_label} in {e.pair.together} of {n} scenes, was seen at "
                f"{_xyz(e.new)} {_duration(e.new_time - last.time)} after "
                f"{target_label} was last seen at {_xyz(p_last)}"
            )
        reason = "; ".join(parts) + f"; {target_label} {how}"
        out.append(
            _Candidate(
                centre=centre,
                spread=spread,
                spread_xyz=spread_xyz,
                evidence=group,
                target=target,
                rigid=shaped,
                strength=sum(e.pair.strength for e in group),
                latest=max(e.new_time for e in group),
                reason=reason,
            )
        )
    return out


def suggest(
    memories: Memories,
    query: str,
    *,
    at: float | None = None,
    frame: str | None = None,
    identities: str = "auto",
    same_place: float = 0.05,
    eps: float = 0.12,
    min_samples: int = 2,
    together: float = 0.3,
    moved: float = 0.1,
    window: float = 2.0,
    min_strength: float = 0.5,
    min_scenes: int = 2,
) -> Suggestion:
    """Where to search for an object (an identity) or for something of a kind.

    The rule (areas, companion evidence, their order) is in the module docstring
    (Search suggestions).

    Parameters
    ----------
    memories : Memories
        From :func:`read_memories` or :meth:`Memories.from_logs`.
    query : str
        An object identity (exactly, case-insensitively), else a kind
        (case-insensitively): ``"cup"`` finds ``Cup``.
    at : float, optional
        Use only the memories up to this time (seconds).
    frame : str, optional
        The world frame; by default the frame of most sightings.
    identities : {"auto", "object", "place"}
        See :func:`dedupe`.
    same_place : float
        See :func:`dedupe`; also the largest RMS deviation of a pair's offsets
        between its placements for the pair to keep its shape (rigid).
    eps, min_samples
        See :func:`areas`.
    together, window
        See :func:`companions`; ``together / 2`` is also how near an area must be
        to a companion place to be merged into it (or, for a loose arrangement, to
        be the place).
    moved : float
        Metres: how far from where it was when the object was last seen a
        companion must be seen to count as moved.
    min_strength : float
        The least strength of a companion whose sightings count as evidence.
    min_scenes : int
        The fewest scenes together of such a companion.

    Returns
    -------
    Suggestion
        Possibly without places (then a note says why).

    Raises
    ------
    UsageError
        On a bad parameter.
    """
    if not isinstance(query, str) or not query.strip():
        raise UsageError(f"query must name an object or a kind, got {query!r}")
    if not (0 <= min_strength <= 1):
        raise UsageError(f"min_strength must be in [0, 1], got {min_strength!r}")
    if isinstance(min_scenes, bool) or not isinstance(min_scenes, int) or min_scenes < 1:
        raise UsageError(f"min_scenes must be an integer >= 1, got {min_scenes!r}")
    query = query.strip()
    mem = memories.before(at)
    notes: list[str] = [
        f"{log.source}: {log.describe()}"
        for log in mem.logs
        if log.results == log.without_pose + sum(c for c, _ in log.skipped.values())
    ]
    world, used, other = _split_frames(mem.sightings, frame)
    for name, n in other.items():
        noun = "sighting" if n == 1 else "sightings"
        notes.append(f"{n} {noun} in frame {name!r} not used (the world frame is {world!r})")
    stays = dedupe(
        used,
        mem.manipulations,
        same_place=same_place,
        frame=world,
        identities=identities,
        window=window,
    )
    mode = stays.identities
    co = companions(
        used,
        together=together,
        window=window,
        frame=world,
        by="object" if mode == "object" else "kind",
    )
    kinds = (
        {s.object: s.kind for s in used} if co.by == "object" else {s.kind: s.kind for s in used}
    )

    by_object = {s.object.casefold(): s.object for s in used}
    named = by_object.get(query.casefold()) if mode == "object" else None
    if named is not None:
        kind: str | None = kinds[named]
        targets = [named]
        chosen_stays = [st for st in stays if named in st.objects]
    else:
        matches = sorted({s.kind for s in used if _same_kind(s.kind, query)})
        kind = matches[0] if matches else None
        targets = sorted({s.object for s in used if kind is not None and s.kind == kind})
        chosen_stays = [st for st in stays if kind is not None and st.kind == kind]
        if mode != "object" and kind is not None:
            targets = [kind]
    if kind is None:
        seen_kinds = sorted({s.kind for s in used})
        notes.append(
            f"nothing seen matches {query!r}"
            + (f" (kinds seen: {', '.join(seen_kinds)})" if seen_kinds else "")
        )
        return Suggestion(query, None, (), world, at, (), (), tuple(notes), memories.sources)

    by_designator = {s.designator: s for s in used}
    shapes = {(pair.a, pair.b): _shape(pair, by_designator, moved, same_place) for pair in co.pairs}
    found = areas(chosen_stays, None, eps=eps, min_samples=min_samples)
    # Where things are put: the clusters of every kind, and the target's own areas.
    placements = [
        *(a for a in areas(stays, None, eps=eps, min_samples=min_samples) if a.clustered),
        *found,
    ]
    key_of = _keyer(co.by)
    last_seen: list[tuple[str, float, Vector3]] = []
    candidates: list[_Candidate] = []
    for target in targets:
        mine = [s for s in _by_time(used) if key_of(s) == target]
        if not mine:
            continue
        last = mine[-1]
        last_seen.append((target, last.time, last.position))
        candidates += _companion_places(
            target,
            kind,
            last,
            _by_time(used),
            co,
            kinds,
            shapes,
            placements,
            len(placements) - len(found),
            same_place=same_place,
            together=together,
            moved=moved,
            window=window,
            min_strength=min_strength,
            min_scenes=min_scenes,
        )
    candidates.sort(key=lambda c: (-len(c.evidence), -c.strength, -c.latest))

    # An area of the target at a companion place is merged into it.
    remaining = []
    merged: dict[int, list[Area]] = {}
    for area in found:
        centre = np.asarray(area.centre, dtype=np.float64)
        host = next(
            (
                i
                for i, c in enumerate(candidates)
                if float(np.linalg.norm(c.centre - centre)) <= together / 2
            ),
            None,
        )
        if host is None:
            remaining.append(area)
        else:
            merged.setdefault(host, []).append(area)

    last_positions = {t: np.asarray(p, dtype=np.float64) for t, _, p in last_seen}
    places: list[Place] = []
    for i, c in enumerate(candidates):
        centre, spread, spread_xyz = c.centre, c.spread, c.spread_xyz
        hosted = merged.get(i, [])
        reason = c.reason
        if hosted:
            seen_there = sum(a.occasions for a in hosted)
            reason += (
                f" (where {_label(c.target, kind, co.by)} was seen "
                f"{_count(seen_there, 'time')} before)"
            )
        places.append(
            Place(
                rank=len(places) + 1,
                centre=_vec(centre),
                spread=spread,
                spread_xyz=_vec(spread_xyz),
                occasions=sum(a.occasions for a in hosted),
                count=sum(a.count for a in hosted),
                sightings=sum(a.sightings for a in hosted),
                last_seen=c.latest,
                basis="companion",
                reason=reason,
                objects=tuple(e.companion for e in c.evidence),
            )
        )
    for area in remaining:
        centre = np.asarray(area.centre, dtype=np.float64)
        here = [
            t
            for t, p in last_positions.items()
            if float(np.linalg.norm(p - centre)) <= max(eps, same_place) + area.spread
        ]
        reason = (
            f"{area.kind} seen here {_count(area.occasions, 'time')}, "
            f"put here {_count(area.count, 'time')}"
            if area.clustered
            else f"{area.kind} seen here {_count(area.occasions, 'time')}, in no cluster"
        )
        if here:
            reason += "; " + ", ".join(_label(t, kind, co.by) for t in here) + " was last seen here"
        places.append(
            Place(
                rank=len(places) + 1,
                centre=area.centre,
                spread=area.spread,
                spread_xyz=area.spread_xyz,
                occasions=area.occasions,
                count=area.count,
                sightings=area.sightings,
                last_seen=area.last_seen,
                basis="area" if area.clustered else "lone",
                reason=reason,
                objects=area.objects,
            )
        )
    return Suggestion(
        query=query,
        kind=kind,
        objects=tuple(targets),
        frame=world,
        at=at,
        places=tuple(places),
        last_seen=tuple(last_seen),
        notes=tuple(notes),
        sources=memories.sources,
    )


def _vec(a: FloatArray) -> Vector3:
    return (float(a[0]), float(a[1]), float(a[2]))


# ------------------------------------------------------------------------------ reading


def find_task_logs(paths: Iterable[str | Path]) -> list[Path]:
    """Every ``*.owl`` file named or under the folders named, sorted per argument.

    Parameters
    ----------
    paths : iterable of str or Path
        Files (taken as they are) and folders (searched recursively).

    Returns
    -------
    list of Path
        Without repeats, in argument order; a folder's files sorted by path.

    Raises
    ------
    SourceNotFoundError
        If a path does not exist.
    FormatError
        If a folder holds no ``*.owl`` file.
    UsageError
        If no path is given.
    """
    found: list[Path] = []
    given = list(paths)
    if not given:
        raise UsageError("give at least one task log or folder of task logs")
    for item in given:
        path = Path(item)
        if not path.exists():
            raise SourceNotFoundError("no such file or folder", source=str(item))
        if path.is_dir():
            inside = sorted(p for p in path.rglob("*.owl") if p.is_file())
            if not inside:
                raise FormatError("no task log (*.owl) in this folder", source=str(item))
            found += inside
        else:
            found.append(path)
    return list(dict.fromkeys(found))


def read_memories(paths: Iterable[str | Path], *, on_error: str = "raise") -> Memories:
    """Read the sightings and manipulations of every task log under ``paths``.

    Parameters
    ----------
    paths : iterable of str or Path
        Task logs and folders of them (see :func:`find_task_logs`).
    on_error : {"raise", "skip"}
        Passed to :func:`~robomem.io.sightings.read_sightings`.

    Returns
    -------
    Memories

    Raises
    ------
    NoLocationsError
        If no log has a sighting with a pose, saying what each log holds, e.g.
        ``"…/cram_log.owl: 13 perception results, none with a pose: no locations can
        be learned"``. Raised rather than returned so that a caller (the CLI) cannot
        answer from nothing; it is an :class:`~robomem.errors.InputError`.
    SourceNotFoundError, FormatError, RecordError
        As :func:`find_task_logs` and :func:`~robomem.io.sightings.read_sightings`.
    """
    check_on_error(on_error)
    logs = [read_sightings(path, on_error=on_error) for path in find_task_logs(paths)]
    memories = Memories.from_logs(logs)
    if not memories.sightings:
        tail = "no locations can be learned"
        if len(logs) == 1:
            raise NoLocationsError(f"{logs[0].describe()}: {tail}", source=logs[0].source)
        described = "; ".join(f"{log.source}: {log.describe()}" for log in logs)
        raise NoLocationsError(f"{described}: {tail}")
    return memories


def where(
    paths: Iterable[str | Path],
    query: str,
    *,
    at: float | None = None,
    on_error: str = "raise",
    **options: Any,
) -> Suggestion:
    """Read the memories under ``paths`` and suggest where to search for ``query``.

    Parameters
    ----------
    paths : iterable of str or Path
        Task logs and folders of them.
    query : str
        An object or a kind (see :func:`suggest`).
    at : float, optional
        Use only the memories up to this time.
    on_error : {"raise", "skip"}
        For the readers.
    **options
        Keywords of :func:`suggest` (``same_place``, ``eps``, ``together`` …).

    Returns
    -------
    Suggestion
        ``.render()`` for people, ``.to_dict()`` for JSON.

    Raises
    ------
    NoLocationsError
        If no log has a sighting with a pose.
    """
    memories = read_memories(paths, on_error=on_error)
    skipped = SkipCounter()
    for log in memories.logs:
        skipped.merge(log.skipped)
    answer = suggest(memories, query, at=at, **options)
    if skipped:
        answer = replace(answer, notes=(*answer.notes, describe_skips(skipped.as_dict())))
    return answer
