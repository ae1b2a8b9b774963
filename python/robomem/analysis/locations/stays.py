"""Stays: an object's repeated sightings at one place counted once (:func:`dedupe`).

The rule (a stay's extent, the manipulations that break it, ``"place"`` mode) is in
``docs/locations.md`` ("Stays").
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

import numpy as np

from robomem.analysis.locations.frames import (
    Vector3,
    _by_time,
    _check_positive,
    _distance,
    _resolve_identities,
    _split_frames,
)
from robomem.io.sightings import Manipulation, Sighting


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
        How identities were read (see ``docs/locations.md``).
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

    The rule is in ``docs/locations.md`` (Stays).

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
        How an object is recognised again (see ``docs/locations.md``).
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
