"""The world frame and the identities: what every analysis of sightings decides first.

:func:`_split_frames` keeps the sightings of the world frame and counts the others,
:func:`_resolve_identities` chooses how an object is recognised again; the rules are in
``docs/locations.md`` ("World frame", "Identities"). Also the checks and small helpers
the analyses share.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Sequence

import numpy as np
import numpy.typing as npt

from robomem.errors import UsageError
from robomem.io.sightings import Sighting

Vector3 = tuple[float, float, float]
FloatArray = npt.NDArray[np.float64]

_IDENTITIES = ("auto", "object", "place")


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
