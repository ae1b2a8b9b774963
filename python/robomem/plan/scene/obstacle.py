"""Obstacle: one box, sphere, cylinder or mesh of a scene with its pose, checked when
built; SHAPES and the keys each shape has."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, TypeAlias

from robomem.errors import UsageError

Shape: TypeAlias = Literal["box", "sphere", "cylinder", "mesh"]
#: The obstacle shapes a scene file may use.
SHAPES: tuple[Shape, ...] = ("box", "sphere", "cylinder", "mesh")
_UNIT_TOLERANCE = 1e-6
_KEYS: dict[str, frozenset[str]] = {
    "box": frozenset({"size"}),
    "sphere": frozenset({"radius"}),
    "cylinder": frozenset({"radius", "length"}),
    "mesh": frozenset({"path", "scale", "convex"}),
}
_REQUIRED: dict[str, tuple[str, ...]] = {
    "box": ("size",),
    "sphere": ("radius",),
    "cylinder": ("radius", "length"),
    "mesh": ("path",),
}


@dataclass(frozen=True)
class Obstacle:
    """One obstacle of a :class:`Scene`, in the robot's base frame.

    Attributes
    ----------
    name : str
        Unique in its scene.
    shape : {"box", "sphere", "cylinder", "mesh"}
    position : tuple of 3 floats
        The centre of the shape (a mesh: the origin of its file's coordinates), m.
    orientation : tuple of 4 floats
        Unit quaternion ``(x, y, z, w)``.
    size : tuple of 3 floats, optional
        A box's full extents (m).
    radius, length : float, optional
        A sphere's or a cylinder's radius, a cylinder's full length along its z axis (m).
    path : Path, optional
        A mesh's file (``.obj`` or ``.stl``).
    scale : tuple of 3 floats
        A mesh's scale along x, y, z.
    convex : bool
        A mesh: check its convex hull (solid) instead of its surface.
    """

    name: str
    shape: Shape
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    size: tuple[float, float, float] | None = None
    radius: float | None = None
    length: float | None = None
    path: Path | None = None
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    convex: bool = False

    def __post_init__(self) -> None:
        where = f"obstacle {self.name!r}"
        _check_shape(self, where)

    def to_dict(self, folder: str | Path | None = None) -> dict[str, Any]:
        """A JSON-friendly dict as the scene file has it.

        Parameters
        ----------
        folder : str or Path, optional
            The folder of the file it goes into: a mesh's path is written relative to it
            (and must lie inside it); without it, as it is.
        """
        out: dict[str, Any] = {"name": self.name, "shape": self.shape}
        if self.size is not None:
            out["size"] = list(self.size)
        if self.radius is not None:
            out["radius"] = self.radius
        if self.length is not None:
            out["length"] = self.length
        if self.path is not None:
            path = self.path
            if folder is not None:
                try:
                    path = self.path.resolve().relative_to(Path(folder).resolve())
                except ValueError:
                    raise UsageError(
                        f"obstacle {self.name!r}: mesh {self.path} is not inside {folder}"
                    ) from None
            out["path"] = path.as_posix()
            out["scale"] = list(self.scale)
            out["convex"] = self.convex
        out["pose"] = {"position": list(self.position), "orientation": list(self.orientation)}
        return out


def _check_shape(ob: Obstacle, where: str) -> None:
    """UsageError when an obstacle built in code is not a valid one."""
    if ob.shape not in SHAPES:
        raise UsageError(f"{where}: unknown shape {ob.shape!r}; expected one of {SHAPES}")
    values = [*ob.position, *ob.orientation]
    if len(ob.position) != 3 or len(ob.orientation) != 4 or not all(map(math.isfinite, values)):
        raise UsageError(f"{where}: the pose must be 3 + 4 finite numbers")
    if abs(math.sqrt(sum(v * v for v in ob.orientation)) - 1.0) > _UNIT_TOLERANCE:
        raise UsageError(
            f"{where}: the orientation {list(ob.orientation)} is not a unit quaternion"
        )
    given = {
        "size": ob.size is not None,
        "radius": ob.radius is not None,
        "length": ob.length is not None,
        "path": ob.path is not None,
    }
    for key, present in given.items():
        needed = key in _REQUIRED[ob.shape]
        if present != needed:
            raise UsageError(f"{where}: a {ob.shape} {'needs' if needed else 'has no'} {key!r}")
    dims = [*(ob.size or ()), *(() if ob.radius is None else (ob.radius,))]
    dims += [] if ob.length is None else [ob.length]
    if ob.shape == "mesh":
        dims = list(ob.scale)
    if not all(math.isfinite(v) and v > 0.0 for v in dims):
        raise UsageError(f"{where}: sizes must be finite and positive, got {dims}")
