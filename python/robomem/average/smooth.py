"""Post-processing of a stereotype or a trajectory: :func:`smooth` (a smoothing spline per
coordinate) and :func:`simplify` (Ramer-Douglas-Peucker), each reporting how far it moved
the motion."""

from __future__ import annotations

import itertools
from dataclasses import replace
from typing import Any, overload

import numpy as np
import numpy.typing as npt
from scipy.interpolate import make_smoothing_spline

from robomem.errors import UsageError
from robomem.model import Stereotype, Trajectory

__all__ = ["simplify", "smooth"]

FloatArray = npt.NDArray[np.float64]


def _parts(motion: Stereotype | Trajectory) -> tuple[FloatArray, FloatArray]:
    if not isinstance(motion, Stereotype | Trajectory):
        raise UsageError(f"expected a Stereotype or a Trajectory, got {type(motion).__name__}")
    return np.asarray(motion.times), np.asarray(motion.positions)


def _with_report(
    motion: Stereotype | Trajectory, report: dict[str, Any], **changes: Any
) -> Stereotype | Trajectory:
    if isinstance(motion, Stereotype):
        return replace(motion, processing=(*motion.processing, report), **changes)
    meta: dict[str, Any] = dict(motion.meta)
    meta["processing"] = [*meta.get("processing", []), report]
    return Trajectory(
        changes.get("times", motion.times),
        changes.get("positions", motion.positions),
        changes.get("orientations", motion.orientations),
        frame=motion.frame,
        reference=motion.reference,
        meta=meta,
    )


@overload
def smooth(motion: Stereotype, lam: float | None = ...) -> Stereotype: ...
@overload
def smooth(motion: Trajectory, lam: float | None = ...) -> Trajectory: ...
def smooth(motion: Stereotype | Trajectory, lam: float | None = None) -> Stereotype | Trajectory:
    """``motion`` with its positions replaced by a smoothing spline of each coordinate.

    Each coordinate ``x(t)`` becomes the cubic smoothing spline ``f`` minimising
    ``Σ_i (x_i − f(t_i))² + lam · ∫ f''(t)² dt`` (:func:`scipy.interpolate.make_smoothing_spline`),
    sampled at the same times: larger ``lam`` is smoother, in units of
    ``seconds³``; ``None`` chooses ``lam`` by generalised cross-validation. Orientations
    and times are kept. The report appended to ``processing`` (or to
    ``meta["processing"]`` of a trajectory) gives ``lam`` and ``max_deviation``, the
    largest distance from an original point to its smoothed one; a stereotype's
    ``tube_radius`` grows by each point's deviation, so that it still covers its members.

    Motions of fewer than 5 points are returned unchanged (a deviation of 0).
    """
    t, p = _parts(motion)
    if lam is not None and not (np.isfinite(lam) and lam >= 0):
        raise UsageError(f"lam must be a number >= 0 or None, not {lam!r}")
    if t.shape[0] < 5:
        report = {"step": "smooth", "lam": lam, "max_deviation": 0.0}
        return _with_report(motion, report)
    smoothed = np.column_stack(
        [make_smoothing_spline(t, p[:, c], lam=lam)(t) for c in range(p.shape[1])]
    )
    deviation = np.linalg.norm(smoothed - p, axis=1)
    report = {
        "step": "smooth",
        "lam": lam,
        "max_deviation": float(deviation.max()),
    }
    changes: dict[str, Any] = {"positions": smoothed}
    if isinstance(motion, Stereotype):
        changes["tube_radius"] = motion.tube_radius + deviation
    return _with_report(motion, report, **changes)


def _segment_distances(p: FloatArray, a: int, b: int) -> FloatArray:
    """Distances of ``p[a+1:b]`` to the segment ``p[a]``–``p[b]``."""
    seg = p[b] - p[a]
    rel = p[a + 1 : b] - p[a]
    denom = float(seg @ seg)
    u = np.zeros(rel.shape[0]) if denom == 0.0 else np.clip(rel @ seg / denom, 0.0, 1.0)
    return np.asarray(np.linalg.norm(rel - u[:, np.newaxis] * seg, axis=1))


def _synchronised_distances(t: FloatArray, p: FloatArray, a: int, b: int) -> FloatArray:
    """Distances of ``p[a+1:b]`` to the chord's point at the same time."""
    u = (t[a + 1 : b] - t[a]) / (t[b] - t[a])
    on_chord = p[a] + u[:, np.newaxis] * (p[b] - p[a])
    return np.asarray(np.linalg.norm(p[a + 1 : b] - on_chord, axis=1))


def _rdp(
    t: FloatArray, p: FloatArray, tolerance: float, keep_timing: bool
) -> npt.NDArray[np.bool_]:
    keep = np.zeros(p.shape[0], dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, p.shape[0] - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        dist = _synchronised_distances(t, p, a, b) if keep_timing else _segment_distances(p, a, b)
        k = int(np.argmax(dist))
        if dist[k] > tolerance:
            split = a + 1 + k
            keep[split] = True
            stack.extend([(a, split), (split, b)])
    return keep


def _deviations(
    t: FloatArray, p: FloatArray, keep: npt.NDArray[np.bool_], keep_timing: bool
) -> FloatArray:
    kept: list[int] = np.flatnonzero(keep).tolist()
    out = np.zeros(p.shape[0])
    for a, b in itertools.pairwise(kept):
        if b - a >= 2:
            out[a + 1 : b] = (
                _synchronised_distances(t, p, a, b) if keep_timing else _segment_distances(p, a, b)
            )
    return out


@overload
def simplify(motion: Stereotype, tolerance: float, *, keep_timing: bool = ...) -> Stereotype: ...
@overload
def simplify(motion: Trajectory, tolerance: float, *, keep_timing: bool = ...) -> Trajectory: ...
def simplify(
    motion: Stereotype | Trajectory, tolerance: float, *, keep_timing: bool = False
) -> Stereotype | Trajectory:
    """``motion`` with the points Ramer-Douglas-Peucker can drop within ``tolerance``.

    The first and last points are kept; between two kept points, the point farthest from
    the segment joining them is kept if it is farther than ``tolerance`` (in the units of
    the positions, metres for trajectories), recursively. With ``keep_timing`` the
    distance of a point is instead to where the segment is *at the point's time*
    (moving at constant speed from one kept point to the next; the synchronised
    Euclidean distance of top-down time-ratio simplification), so that following the
    simplified motion in time stays within ``tolerance`` of the original at every one
    of its times, not just along the path.

    The report appended to ``processing`` (or ``meta["processing"]``) gives the
    tolerance, the points kept out of how many, and ``max_deviation``, the largest
    distance (by the same measure) from a dropped point to the simplified motion.
    """
    t, p = _parts(motion)
    if not (np.isfinite(tolerance) and tolerance >= 0):
        raise UsageError(f"tolerance must be a number >= 0, not {tolerance!r}")
    keep = _rdp(t, p, float(tolerance), keep_timing) if p.shape[0] > 2 else np.ones(len(t), bool)
    deviation = _deviations(t, p, keep, keep_timing)
    report = {
        "step": "simplify",
        "tolerance": float(tolerance),
        "keep_timing": keep_timing,
        "points": int(keep.sum()),
        "of": int(p.shape[0]),
        "max_deviation": float(deviation.max()) if deviation.size else 0.0,
    }
    changes: dict[str, Any] = {"times": t[keep], "positions": p[keep]}
    if motion.orientations is not None:
        changes["orientations"] = motion.orientations[keep]
    if isinstance(motion, Stereotype):
        changes["std"] = motion.std[keep]
        changes["tube_radius"] = motion.tube_radius[keep]
    return _with_report(motion, report, **changes)
