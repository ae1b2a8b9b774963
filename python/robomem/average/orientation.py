"""Mean orientations: the geodesic mean of unit quaternions, and the quaternion algebra
it needs (in numpy, vectorised)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from robomem.errors import UsageError

__all__ = ["quaternion_mean"]

FloatArray = npt.NDArray[np.float64]


def quaternion_mean(
    quaternions: npt.ArrayLike, weights: npt.ArrayLike | None = None, *, iterations: int = 20
) -> FloatArray:
    """The geodesic (Karcher) mean of unit quaternions ``(x, y, z, w)``, over axis -2.

    ``quaternions`` has shape ``(..., k, 4)``: ``k`` rotations to average for each
    leading index. ``q`` and ``-q`` are the same rotation and count the same. The mean
    minimises the weighted sum of squared rotation angles to the members; it is found by
    Gauss-Newton steps from the sign-aligned normalised sum, and is unique when the
    members lie within a ball of radius π/2. For rotations about one axis it is the
    rotation by the weighted mean angle.

    Examples
    --------
    >>> from scipy.spatial.transform import Rotation
    >>> q = Rotation.from_rotvec([[0, 0, 0.1], [0, 0, 0.5], [0, 0, 1.2]]).as_quat()
    >>> round(float(Rotation.from_quat(quaternion_mean(q)).magnitude()), 12)
    0.6
    """
    q = np.asarray(quaternions, dtype=np.float64)
    if q.ndim < 2 or q.shape[-1] != 4:
        raise UsageError(f"quaternions must have shape (..., k, 4), got {q.shape}")
    lead, k = q.shape[:-2], q.shape[-2]
    w = np.ones(k) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != (k,) or not np.all(w >= 0) or not np.any(w > 0):
        raise UsageError(f"weights must be {k} numbers >= 0, not all 0")
    w = w / w.sum()
    q = q.reshape(-1, k, 4)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    # Start: the weighted sum with every sign turned towards the heaviest member.
    ref = q[:, int(np.argmax(w))][:, np.newaxis]
    signs = np.where(np.sum(q * ref, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    start = np.einsum("k,nkc->nc", w, q * signs)
    mean = start / np.linalg.norm(start, axis=-1, keepdims=True)
    for _ in range(iterations):
        # The members seen from the mean, in the tangent space at the mean.
        offsets = _log(_multiply(_conjugate(mean)[:, np.newaxis], q))
        step = np.einsum("k,nkc->nc", w, offsets)
        mean = _multiply(mean, _exp(step))
        mean /= np.linalg.norm(mean, axis=-1, keepdims=True)
        if float(np.max(np.linalg.norm(step, axis=-1))) < 1e-10:
            break
    return np.asarray(mean.reshape(*lead, 4), dtype=np.float64)


# Quaternions (x, y, z, w) in numpy, vectorised: scipy's Rotation objects cost more to
# build than these few operations on the thousands of quaternions of a stereotype.


def _conjugate(q: FloatArray) -> FloatArray:
    return np.asarray(q * np.array([-1.0, -1.0, -1.0, 1.0]), dtype=np.float64)


def _multiply(a: FloatArray, b: FloatArray) -> FloatArray:
    """The Hamilton product ``a b`` (the rotation ``b`` first, then ``a``)."""
    av, aw = a[..., :3], a[..., 3:]
    bv, bw = b[..., :3], b[..., 3:]
    v = aw * bv + bw * av + np.cross(av, bv)
    w = aw * bw - np.sum(av * bv, axis=-1, keepdims=True)
    return np.concatenate([v, w], axis=-1)


def _log(q: FloatArray) -> FloatArray:
    """The rotation vector of unit quaternions (the angle in ``[0, π]``, either sign)."""
    q = np.where(q[..., 3:] < 0, -q, q)
    s = np.linalg.norm(q[..., :3], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., 3:])
    # angle / s → 2 / w as s → 0 (then w → 1).
    scale = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0 / q[..., 3:])
    return np.asarray(q[..., :3] * scale, dtype=np.float64)


def _exp(r: FloatArray) -> FloatArray:
    """The unit quaternion of rotation vectors."""
    angle = np.linalg.norm(r, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(θ/2) / θ → 1/2 − θ²/48 as θ → 0.
    sinc = np.where(angle > 1e-8, np.sin(half) / np.where(angle > 1e-8, angle, 1.0), 0.5)
    return np.concatenate([r * sinc, np.cos(half)], axis=-1)


def _consistent_signs(q: FloatArray) -> FloatArray:
    """``q`` with each quaternion's sign chosen to be closest to the one before."""
    out = q.copy()
    for i in range(1, out.shape[0]):
        if float(out[i] @ out[i - 1]) < 0:
            out[i] = -out[i]
    return out
