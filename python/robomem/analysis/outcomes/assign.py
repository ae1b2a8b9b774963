"""New motions assigned to clusters by their stereotypes: :func:`assign_clusters`.

The rule (the nearest stereotype within :data:`ASSIGN_REACH` times its cluster's radius)
is in ``docs/outcomes.md`` ("Assigning a new motion").
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from robomem.analysis.outcomes.terms import MIN_REACH, NOISE, NONE

#: A new motion belongs to its nearest cluster within this many times the cluster's radius.
ASSIGN_REACH = 2.0


def assign_clusters(
    series: Sequence[npt.ArrayLike],
    clusters: Sequence[tuple[str, npt.ArrayLike, float]],
    *,
    min_reach: float = MIN_REACH,
) -> list[str]:
    """Assign motions to clusters by their stereotypes (rule in ``docs/outcomes.md``).

    Parameters
    ----------
    series : sequence of array_like of shape (n_i, d)
        The motions as :func:`pose_series` makes them (positions in the first three
        columns).
    clusters : sequence of (label, series of shape (m_j, d), radius)
        The clusters' stereotypes, made the same way, and radii.
    min_reach : float
        Metres; a motion of smaller reach is ``"none"``.

    Returns
    -------
    list of str
        A label, ``"noise"`` or ``"none"`` per motion.
    """
    from robomem.shapes.metrics import cdist_dtw

    arrays = [np.asarray(s, dtype=np.float64) for s in series]
    out = [NONE] * len(arrays)
    moving = [
        i
        for i, a in enumerate(arrays)
        if len(a) > 1 and float(np.max(np.linalg.norm(a[:, :3] - a[0, :3], axis=1))) >= min_reach
    ]
    if not moving:
        return out
    if not clusters:
        for i in moving:
            out[i] = NOISE
        return out
    distances = cdist_dtw([arrays[i] for i in moving], [np.asarray(c[1]) for c in clusters])
    for row, i in enumerate(moving):
        j = int(np.argmin(distances[row]))
        label, _, radius = clusters[j]
        out[i] = label if distances[row, j] <= ASSIGN_REACH * radius else NOISE
    return out
