"""Companions: what is seen together, and how reliably (:func:`companions`).

Scenes and the strength of a pair are defined in ``docs/locations.md`` ("Companions").
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from robomem.analysis.locations.frames import (
    FloatArray,
    Vector3,
    _by_time,
    _check_positive,
    _resolve_identities,
    _split_frames,
)
from robomem.errors import UsageError
from robomem.io.sightings import Sighting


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

    Scenes and the strength are defined in ``docs/locations.md`` (Companions).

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
