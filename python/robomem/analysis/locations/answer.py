"""The answer to where to search: :class:`Place` and :class:`Suggestion`, and how they print.

A :class:`Suggestion` holds the places to search, best first, with why; ``to_dict`` is
what ``robomem where --json`` prints, ``render`` the text for people (times as ISO 8601
UTC when they are unix seconds: ``docs/locations.md``, "Times").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

from robomem.analysis.locations.frames import (
    FloatArray,
    Vector3,
)

_UNIX = 1e9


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
