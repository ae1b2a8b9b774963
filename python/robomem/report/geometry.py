"""The shapes the report's figures draw: the tube around a path, the dendrogram's lines."""

from __future__ import annotations

from typing import Any, cast

import numpy as np
import numpy.typing as npt

from robomem.errors import UsageError

FloatArray = npt.NDArray[np.float64]


def tube_mesh(
    points: npt.ArrayLike, radius: npt.ArrayLike, sides: int = 16
) -> tuple[FloatArray, npt.NDArray[np.int64]]:
    """A triangle mesh of the tube of varying ``radius`` around a 3-D path.

    At every point a ring of ``sides`` vertices lies in the plane normal to the path
    (frames carried along by parallel transport, so the tube does not twist), and
    consecutive rings are joined by two triangles per side.

    Returns
    -------
    vertices : ndarray of shape (n * sides, 3)
    faces : ndarray of shape (2 * (n − 1) * sides, 3)
        Vertex indices of each triangle.

    Examples
    --------
    >>> v, f = tube_mesh([[0, 0, 0], [1, 0, 0]], [0.5, 0.5], sides=4)
    >>> v.shape, f.shape
    ((8, 3), (8, 3))
    >>> np.allclose(np.linalg.norm(v[:, 1:], axis=1), 0.5)
    True
    """
    p = np.asarray(points, dtype=np.float64)
    r = np.broadcast_to(np.asarray(radius, dtype=np.float64), (p.shape[0],))
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 1:
        raise UsageError(f"a tube needs 3-D points, got shape {p.shape}")
    if sides < 3:
        raise UsageError(f"a tube needs at least 3 sides, not {sides}")
    n = p.shape[0]
    tangents = np.gradient(p, axis=0) if n > 1 else np.array([[1.0, 0.0, 0.0]])
    lengths = np.linalg.norm(tangents, axis=1)
    last = np.array([1.0, 0.0, 0.0])
    for i in range(n):  # stationary stretches keep the previous direction
        if lengths[i] > 1e-12:
            last = tangents[i] / lengths[i]
        tangents[i] = last
    first = tangents[0]
    helper = np.zeros(3)
    helper[int(np.argmin(np.abs(first)))] = 1.0
    normal = np.cross(first, helper)
    normal /= np.linalg.norm(normal)
    normals = np.empty_like(p)
    for i in range(n):
        t = tangents[i]
        candidate = normal - (normal @ t) * t
        size = float(np.linalg.norm(candidate))
        if size < 1e-9:  # the path turned back on itself: start a new frame
            helper = np.zeros(3)
            helper[int(np.argmin(np.abs(t)))] = 1.0
            candidate = np.cross(t, helper)
            size = float(np.linalg.norm(candidate))
        normal = candidate / size
        normals[i] = normal
    binormals = np.cross(tangents, normals)
    angles = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    cos, sin = np.cos(angles), np.sin(angles)
    rings = p[:, np.newaxis, :] + r[:, np.newaxis, np.newaxis] * (
        cos[np.newaxis, :, np.newaxis] * normals[:, np.newaxis, :]
        + sin[np.newaxis, :, np.newaxis] * binormals[:, np.newaxis, :]
    )
    vertices = rings.reshape(-1, 3)
    ring = np.arange(n - 1)[:, np.newaxis]
    side = np.arange(sides)[np.newaxis, :]
    a = ring * sides + side
    b = ring * sides + (side + 1) % sides
    c = a + sides
    d = b + sides
    faces = np.concatenate(
        [np.stack([a, b, c], axis=-1).reshape(-1, 3), np.stack([b, d, c], axis=-1).reshape(-1, 3)]
    )
    return np.asarray(vertices, dtype=np.float64), faces.astype(np.int64)


def dendrogram_layout(link: FloatArray) -> dict[str, Any]:
    from scipy.cluster.hierarchy import dendrogram

    return cast(dict[str, Any], dendrogram(link, no_plot=True))
