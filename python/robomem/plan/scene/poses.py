"""Rigid poses of positions and unit quaternions ``(x, y, z, w)``: a vector rotated, two
poses composed, a pose inverted (the simulator's scene moved into the base frame, the
base link put at the origin)."""

from __future__ import annotations

import math
from collections.abc import Sequence

from robomem._quaternion import quat_mul


def _rotate(q: Sequence[float], v: Sequence[float]) -> tuple[float, float, float]:
    r = quat_mul(quat_mul(q, (v[0], v[1], v[2], 0.0)), (-q[0], -q[1], -q[2], q[3]))
    return (r[0], r[1], r[2])


def _compose(
    pa: Sequence[float], qa: Sequence[float], pb_: Sequence[float], qb: Sequence[float]
) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    r = _rotate(qa, pb_)
    q = quat_mul(qa, qb)
    n = math.sqrt(sum(v * v for v in q))
    return (
        (pa[0] + r[0], pa[1] + r[1], pa[2] + r[2]),
        (q[0] / n, q[1] / n, q[2] / n, q[3] / n),
    )


def _invert(
    p: Sequence[float], q: Sequence[float]
) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    qi = (-q[0], -q[1], -q[2], q[3])
    r = _rotate(qi, p)
    return ((-r[0], -r[1], -r[2]), (qi[0], qi[1], qi[2], qi[3]))
