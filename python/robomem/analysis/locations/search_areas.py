"""Search areas: density clusters of the stays of one kind (:func:`areas`), ranked.

The clustering and the ranking are in ``docs/locations.md`` ("Search areas").
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from robomem.analysis.locations.frames import (
    Vector3,
    _check_positive,
)
from robomem.analysis.locations.stays import Stay, Stays
from robomem.errors import UsageError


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

    The clustering and the ranking are in ``docs/locations.md`` (Search areas).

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
