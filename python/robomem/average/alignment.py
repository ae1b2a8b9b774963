"""What DTW alignments to an average give (``"dba"`` and ``"curve"``): per point of the
average, each member's aligned points, times and orientations; from them the average's
orientations, spread and tube; and the length asked for, the members' mean ends."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from robomem.average.members import _Members
from robomem.average.orientation import _consistent_signs, quaternion_mean
from robomem.average.spread import _spread
from robomem.errors import UsageError

FloatArray = npt.NDArray[np.float64]


def _cells(
    m: _Members, paths: Sequence[npt.NDArray[np.int64]]
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.intp]]:
    """The cells of all members' DTW ``paths`` at once: the average's point, the
    member's point as a row of the members' points stacked in order, and the member."""
    offsets = np.cumsum([0] + [p.shape[0] for p in m.positions[:-1]])
    rows = np.concatenate([p[:, 0] for p in paths])
    cols = np.concatenate([p[:, 1] + o for p, o in zip(paths, offsets, strict=True)])
    owner = np.repeat(np.arange(len(paths)), [p.shape[0] for p in paths])
    return rows, cols, owner


def _aligned(
    m: _Members, paths: Sequence[npt.NDArray[np.int64]], n: int, *, points: bool, orientations: bool
) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    """Per point of an average of ``n`` points and per member: the mean of the member's
    points (if ``points``; else an empty array), times and orientations (if
    ``orientations`` and the members have them) that its DTW ``paths`` align to it."""
    k_members, d = len(m.positions), m.positions[0].shape[1]
    rows, cols, owner = _cells(m, paths)
    at = rows * k_members + owner
    counts = np.bincount(at, minlength=n * k_members).astype(np.float64)

    def mean_of(values: FloatArray) -> FloatArray:
        """Per (point, member) the mean of ``values`` (cells, c) over its cells."""
        c = values.shape[1]
        flat = (at[:, np.newaxis] * c + np.arange(c)).ravel()
        sums = np.bincount(flat, values.ravel(), n * k_members * c).reshape(n, k_members, c)
        return np.asarray(sums / counts.reshape(n, k_members, 1), dtype=np.float64)

    t_al = mean_of(np.concatenate(m.times)[cols, np.newaxis])[:, :, 0]
    out = mean_of(np.concatenate(m.positions)[cols]) if points else np.empty((0, k_members, d))
    q_al = None
    if orientations and m.orientations is not None:
        # The member's orientations aligned to each point: a few neighbours, so the
        # normalised sum of the sign-aligned quaternions (their chordal mean).
        q = np.concatenate([_consistent_signs(q) for q in m.orientations])[cols]
        q_al = mean_of(q)
        q_al /= np.linalg.norm(q_al, axis=2, keepdims=True)
    return out, t_al, q_al


def _first_of_equal_times(times: FloatArray) -> npt.NDArray[np.bool_]:
    """Which points to keep of a non-decreasing ``times``: the first of each run of equal
    times, except that a run ending the motion keeps its last, so that the end stays."""
    keep = np.concatenate([[True], np.diff(times) > 0])
    if times.size > 1 and not keep[-1]:
        last_kept = np.flatnonzero(keep)[-1]
        keep[last_kept] = last_kept == 0
        keep[-1] = True
    return keep


def _length(m: _Members, length: int | str, medoid: int | None) -> int:
    """The number of points ``length`` asks for (``medoid``: the medoid's index, for
    ``"medoid"``)."""
    lengths = np.array([p.shape[0] for p in m.positions])
    if isinstance(length, str):
        if length == "medoid" and medoid is not None:
            return int(lengths[medoid])
        if length == "mean":
            return round(float(np.average(lengths, weights=m.weights)))
        if length == "longest":
            return int(lengths.max())
        raise UsageError(
            f"length must be 'medoid', 'mean', 'longest' or a number, not {length!r}"
            if medoid is not None
            else f"length must be 'mean', 'longest' or a number, not {length!r}"
        )
    if isinstance(length, bool) or not isinstance(length, int | np.integer) or length < 1:
        raise UsageError(f"length must be a positive integer, not {length!r}")
    return int(length)


def _aligned_average(
    m: _Members,
    times: FloatArray,
    positions: FloatArray,
    aligned: FloatArray,
    aligned_orientations: FloatArray | None,
    coverage: float,
    info: dict[str, Any],
) -> tuple[FloatArray, FloatArray, FloatArray | None, FloatArray, FloatArray, dict[str, Any]]:
    """An average of ``positions`` at ``times`` with its members' ``aligned`` points and
    orientations (from :func:`_aligned`): its mean orientations, spread and tube, the
    points of equal time merged (in DBA, the same member points aligned twice), and
    ``info`` with the number merged."""
    w = m.weights
    quats = (
        None
        if aligned_orientations is None
        else _consistent_signs(quaternion_mean(aligned_orientations, w))
    )
    std, radius = _spread(positions, aligned, w, coverage)
    keep = _first_of_equal_times(times)
    info["merged"] = int(times.size - keep.sum())
    return (
        times[keep],
        positions[keep],
        None if quats is None else quats[keep],
        std[keep],
        radius[keep],
        info,
    )


def _mean_point(m: _Members, wn: FloatArray, index: int) -> FloatArray:
    """The members' point ``index`` (0: the starts, -1: the ends), averaged by ``wn``."""
    return np.asarray(wn @ np.stack([p[index] for p in m.positions]), dtype=np.float64)
