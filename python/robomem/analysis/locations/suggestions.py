"""Search suggestions: where to search for an object or a kind (:func:`suggest`).

The areas of the kind, and the places companions seen since point to, best first; the
rule (areas, companion evidence, their order) is in ``docs/locations.md`` ("Search
suggestions").
"""

from __future__ import annotations

import numpy as np

from robomem.analysis.locations.answer import Place, Suggestion, _count
from robomem.analysis.locations.cooccurrence import companions
from robomem.analysis.locations.evidence import (
    _Candidate,
    _companion_places,
    _keyer,
    _label,
    _shape,
)
from robomem.analysis.locations.frames import (
    FloatArray,
    Vector3,
    _by_time,
    _split_frames,
)
from robomem.analysis.locations.memories import Memories
from robomem.analysis.locations.search_areas import Area, _same_kind, areas
from robomem.analysis.locations.stays import dedupe
from robomem.errors import UsageError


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

    The rule (areas, companion evidence, their order) is in ``docs/locations.md``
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
