"""Companion evidence: the places a companion seen elsewhere points to.

:func:`_companion_places` finds, for one object, the companions seen since it was last
seen, far from where they were, and predicts where it is from how the pair stands
together (:func:`_shape`: rigid, loose or unknown); the rule is in
``docs/locations.md`` ("Search suggestions").
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from robomem.analysis.locations.answer import _count, _duration, _xyz
from robomem.analysis.locations.cooccurrence import Companion, CoOccurrence
from robomem.analysis.locations.frames import (
    FloatArray,
)
from robomem.analysis.locations.search_areas import Area
from robomem.io.sightings import Sighting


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
    """The places companion evidence points to for one target (``docs/locations.md``)."""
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
