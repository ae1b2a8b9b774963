"""Path helpers of the memory planner: orientations blended onto the ends, points picked
by arc length, motions checked coarse to fine, joint paths thinned (Douglas–Peucker) and
checked."""

from __future__ import annotations

import itertools
import math

import numpy as np
import numpy.typing as npt

from robomem._quaternion import quat_mul
from robomem.plan.memory.protocols import CollisionChecker

FloatArray = npt.NDArray[np.float64]


def blend_orientations(
    orientations: npt.ArrayLike,
    positions: npt.ArrayLike,
    start: npt.ArrayLike,
    goal: npt.ArrayLike,
) -> FloatArray:
    """Orientations turned onto ``start`` at the first point and ``goal`` at the last.

    The rotation taking the first orientation to ``start`` and the one taking the last to
    ``goal`` are interpolated (slerp) by the path's progress and applied on the left, as
    :func:`robomem.recall.adapt` blends the translations of the ends. Quaternions are
    ``(x, y, z, w)``.
    """
    from robomem.recall import progress

    # numpy quaternion algebra: scipy's Rotation and Slerp objects cost a millisecond a
    # candidate here, a tenth of the planner's time on the shelf.
    rot = np.asarray(orientations, dtype=np.float64)
    ends = np.vstack([np.asarray(start, dtype=np.float64), np.asarray(goal, dtype=np.float64)])
    inverse = rot[[0, -1]] * np.array([-1.0, -1.0, -1.0, 1.0])
    e0, e1 = np.column_stack(quat_mul(ends.T, inverse.T))
    if float(e0 @ e1) < 0.0:
        e1 = -e1
    theta = math.acos(min(1.0, float(e0 @ e1)))
    s = progress(np.asarray(positions, dtype=np.float64))[:, np.newaxis]
    if theta < 1e-9:
        blend = e0 + s * (e1 - e0)
    else:
        blend = (np.sin((1.0 - s) * theta) * e0 + np.sin(s * theta) * e1) / math.sin(theta)
    blend /= np.linalg.norm(blend, axis=1, keepdims=True)
    out = np.column_stack(quat_mul(blend.T, rot.T))
    out[-1] = ends[1]
    return out


def by_arc_length(positions: npt.ArrayLike, spacing: float) -> npt.NDArray[np.intp]:
    """Indices of points about ``spacing`` apart along the path, the first and last included."""
    p = np.asarray(positions, dtype=np.float64)
    steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
    along = np.concatenate([[0.0], np.cumsum(steps)])
    total = float(along[-1])
    if total <= 0.0:
        return np.array([0, len(p) - 1], dtype=np.intp)
    marks = np.linspace(0.0, total, max(2, math.ceil(total / spacing) + 1))
    picked = np.searchsorted(along, marks, side="left").clip(0, len(p) - 1)
    picked[-1] = len(p) - 1
    return np.unique(picked).astype(np.intp)


def coarse_to_fine(checker: CollisionChecker, path: FloatArray, every: int) -> bool:
    """Whether the motions between ``path``'s waypoints (the first known free) are free.

    Each motion is cut as the checker's ``motion_free`` cuts it (``step`` apart); every
    ``every``-th configuration of every motion (and its end) is checked first, then the
    others, so that a path that collides is found at a fraction of the dense checks. The
    last motion goes first, then the others in order (the planner passes paths from the
    goal back: the straight joint motion out of the start, where most paths that collide
    do, comes first).
    """
    motions = []
    for a, b in itertools.pairwise(path):
        m = max(1, math.ceil(float(np.linalg.norm(b - a)) / checker.step))
        motions.append((a, b, m))
    motions = motions[-1:] + motions[:-1]
    for coarse in (True, False):
        for a, b, m in motions:
            for t in range(1, m + 1):
                if (t % every == 0 or t == m) != coarse:
                    continue
                if checker.in_collision(b if t == m else a + (t / m) * (b - a)):
                    return False
    return True


def thin(path: FloatArray, tolerance: float) -> list[int]:
    """Douglas–Peucker in joint space: indices of the waypoints to keep."""
    keep = {0, len(path) - 1}
    stack = [(0, len(path) - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        a, b = path[i], path[j]
        d = b - a
        length = float(d @ d)
        seg = path[i + 1 : j] - a
        if length > 0:
            t = np.clip(seg @ d / length, 0.0, 1.0)
            dist = np.linalg.norm(seg - t[:, None] * d, axis=1)
        else:
            dist = np.linalg.norm(seg, axis=1)
        k = int(np.argmax(dist))
        if dist[k] > tolerance:
            m = i + 1 + k
            keep.add(m)
            stack += [(i, m), (m, j)]
    return sorted(keep)


def thinned(
    checker: CollisionChecker, joints: FloatArray, tolerance: float, *, waypoints: bool = False
) -> tuple[FloatArray, int]:
    """The path with fewer waypoints (:func:`thin`), its motions checked densely.

    The waypoints are free already, or, with ``waypoints``, checked here too (the end of
    each motion). Each motion of the thinned path is checked between its ends; where one
    collides, the original waypoints of that stretch are kept and their motions checked
    instead. Returns the path and how many of the original waypoints it covers free from
    the start (``len(joints)``: all).
    """
    keep = thin(joints, tolerance)
    out = [joints[0]]
    for i, j in itertools.pairwise(keep):
        if checker.motion_free(joints[i], joints[j], include_end=waypoints):
            out.append(joints[j])
            continue
        for k in range(i + 1, j + 1):
            if not checker.motion_free(joints[k - 1], joints[k], include_end=waypoints):
                return np.array(out), k
            out.append(joints[k])
    return np.array(out), len(joints)
