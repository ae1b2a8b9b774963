"""Scene: the obstacles around a robot, read from a scene file.

A :class:`Scene` is a list of obstacles in the robot's base frame: boxes, spheres,
cylinders and meshes, each with a name and a pose. It is read from a JSON or a YAML file
by :meth:`Scene.from_file` (data only: nothing in the file is executed)::

    {
      "frame": "panda_link0",
      "obstacles": [
        {"name": "table", "shape": "box", "size": [0.8, 1.4, 0.75],
         "pose": {"position": [0.6, 0.0, -0.375], "orientation": [0, 0, 0, 1]}},
        {"name": "ball", "shape": "sphere", "radius": 0.05,
         "pose": {"position": [0.4, 0.2, 0.3]}},
        {"name": "can", "shape": "cylinder", "radius": 0.03, "length": 0.12,
         "pose": {"position": [0.5, -0.2, 0.06]}},
        {"name": "fixture", "shape": "mesh", "path": "meshes/fixture.obj",
         "scale": [1, 1, 1], "pose": {"position": [0.5, 0.0, 0.0]}}
      ]
    }

or in YAML (a file named ``*.yaml`` or ``*.yml``; comments, anchors and merge
keys allowed, tags that build objects not; a number with an exponent needs a point and
a signed exponent, ``1.0e-2``, as YAML reads ``1e-2`` as text)::

    frame: panda_link0
    obstacles:
      - name: table
        shape: box
        size: [0.8, 1.4, 0.75]
        pose: {position: [0.6, 0.0, -0.375], orientation: [0, 0, 0, 1]}
      - {name: ball, shape: sphere, radius: 0.05, pose: {position: [0.4, 0.2, 0.3]}}

Both are read under the same rules: unknown keys and shapes, a key given twice, missing,
non-positive or non-finite sizes, a non-finite pose and a non-unit quaternion are errors
that name the file, the obstacle (and, in YAML, its line) and what was expected.

``size`` is a box's full extents along its own x, y, z (m); a cylinder's axis is its z
axis, ``length`` its full height. ``pose.orientation`` is a unit quaternion ``(x, y, z,
w)``, identity when left out. ``frame``, if given, must be the checker's base link. A
mesh's ``path`` (``.obj`` or ``.stl``) is relative to the scene file's folder and must
stay inside it; a mesh obstacle is its surface (triangles, concave allowed), unless
``"convex": true`` asks for its convex hull, which is also solid inside.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from robomem.errors import (
    FormatError,
    InputError,
    RecordError,
    SourceNotFoundError,
    UsageError,
)
from robomem.plan.scene.obstacle import Obstacle
from robomem.plan.scene.poses import _compose, _invert
from robomem.plan.scene.reader import (
    _YAML_SUFFIXES,
    _at,
    _load_yaml,
    _Marks,
    _obstacle,
    _reject_constant,
    _unique_keys,
)


@dataclass(frozen=True)
class Scene:
    """Obstacles around a robot, in its base frame.

    Attributes
    ----------
    obstacles : tuple of Obstacle
        Their names are unique.
    frame : str or None
        The robot's base link the poses are in, if the scene says so.
    source : str or None
        The file it was read from.
    """

    obstacles: tuple[Obstacle, ...]
    frame: str | None = None
    source: str | None = None

    def __post_init__(self) -> None:
        names = [ob.name for ob in self.obstacles]
        seen: set[str] = set()
        for i, name in enumerate(names):
            if name in seen:
                raise UsageError(f"obstacle {i} {name!r}: a second obstacle of that name")
            seen.add(name)

    @property
    def names(self) -> tuple[str, ...]:
        """The obstacles' names, in order."""
        return tuple(ob.name for ob in self.obstacles)

    @classmethod
    def from_file(cls, path: str | Path) -> Scene:
        """Read a JSON or YAML scene file (see the module's description).

        A file named ``*.yaml`` or ``*.yml`` is read as YAML, any other as JSON. Both
        hold the same data under the same rules; YAML is read as plain data only (the
        loader of ``yaml.safe_load``: tags that would build objects are refused).

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        Scene

        Raises
        ------
        SourceNotFoundError
            No such file, or a mesh file it names does not exist.
        FormatError
            Not JSON (not YAML; the error gives the line), a key given twice in one
            object, or not an object with a list ``obstacles``.
        RecordError
            An obstacle that is not one (unknown shape or key, missing, non-finite or
            non-positive sizes, a non-finite pose or a non-unit quaternion, a mesh path
            leaving the file's folder or of another type than ``.obj``/``.stl``, a name
            taken twice). The error names the file, the obstacle's index and name (in a
            YAML file also its line), and what was expected.
        """
        file = Path(path)
        source = str(file)
        if not file.exists():
            raise SourceNotFoundError("no such scene file", source=source)
        if not file.is_file():
            raise InputError("not a file", source=source)
        try:
            text = file.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as err:
            raise InputError(f"cannot read: {err}", source=source) from None
        if file.suffix.lower() in _YAML_SUFFIXES:
            data, marks = _load_yaml(text, source)
            return cls._read(data, file.parent, source, marks)
        try:
            data = json.loads(text, parse_constant=_reject_constant, object_pairs_hook=_unique_keys)
        except json.JSONDecodeError as err:
            raise FormatError(
                f"not JSON: {err.msg}", source=source, location=f"line {err.lineno}"
            ) from None
        except ValueError as err:
            raise FormatError(str(err), source=source) from None
        except RecursionError:
            raise FormatError("not JSON: nested too deeply", source=source) from None
        return cls.from_dict(data, folder=file.parent, source=source)

    @classmethod
    def from_dict(cls, data: Any, *, folder: str | Path = ".", source: str | None = None) -> Scene:
        """A scene from the parsed content of a scene file.

        Parameters
        ----------
        data : dict
            ``{"frame": ..., "obstacles": [...]}`` as in a scene file.
        folder : str or Path
            The folder mesh paths are relative to (and must stay inside).
        source : str, optional
            Where ``data`` came from, for messages.

        Raises
        ------
        FormatError, RecordError, SourceNotFoundError
            As :meth:`from_file`.
        """
        return cls._read(data, Path(folder), source, _Marks())

    @classmethod
    def _read(cls, data: Any, folder: Path, source: str | None, marks: _Marks) -> Scene:
        if not isinstance(data, dict):
            raise FormatError(
                f"expected {marks.kind} with a list 'obstacles', got {type(data).__name__}",
                source=source,
                location=marks.where(),
            )
        unknown = set(data) - {"frame", "obstacles"}
        if unknown:
            raise FormatError(
                f"unknown keys {sorted(unknown, key=str)}; a scene has 'frame' and 'obstacles'",
                source=source,
                location=marks.where(*unknown),
            )
        items = data.get("obstacles")
        if not isinstance(items, list):
            raise FormatError(
                "expected a list 'obstacles'", source=source, location=marks.where("obstacles")
            )
        frame = data.get("frame")
        if frame is not None and not (isinstance(frame, str) and frame):
            raise FormatError(
                f"'frame' must be a link name, got {frame!r}",
                source=source,
                location=marks.where("frame"),
            )
        base = folder.resolve()
        obstacles: list[Obstacle] = []
        names: set[str] = set()
        for i, item in enumerate(items):
            line = marks.items[i] if i < len(marks.items) else None
            ob = _obstacle(item, i, base, source, line)
            if ob.name in names:
                raise RecordError(
                    "a second obstacle of that name",
                    source=source,
                    location=_at(i, ob.name, line),
                )
            names.add(ob.name)
            obstacles.append(ob)
        return cls(tuple(obstacles), frame=frame, source=source)

    @classmethod
    def from_sim(cls, scene: Any) -> Scene:
        """The obstacles of a simulator scene, in its robot's base frame.

        Parameters
        ----------
        scene : robomem.sim.Scene
            Its table, obstacles (boxes) and objects (boxes; the cup a cylinder), in
            ``map``, are moved into the frame of ``scene.base`` (``panda_link0``).

        Returns
        -------
        Scene
        """
        inv_p, inv_q = _invert(scene.base.position, scene.base.orientation)
        obstacles: list[Obstacle] = []

        def place(pose: Any) -> dict[str, Any]:
            p, q = _compose(inv_p, inv_q, pose.position, pose.orientation)
            return {"position": p, "orientation": q}

        for box in (scene.table, *scene.obstacles):
            size = tuple(2.0 * h for h in box.half_extents)
            obstacles.append(Obstacle(box.name, "box", size=size, **place(box.pose)))
        for o in scene.objects:
            if o.kind == "cup":
                obstacles.append(
                    Obstacle(
                        o.name, "cylinder", radius=o.size[0] / 2, length=o.size[2], **place(o.pose)
                    )
                )
            else:
                obstacles.append(Obstacle(o.name, "box", size=tuple(o.size), **place(o.pose)))
        return cls(tuple(obstacles), frame="panda_link0")

    def to_dict(self, folder: str | Path | None = None) -> dict[str, Any]:
        """A JSON-friendly dict as :meth:`from_dict` reads it (``folder``: as
        :meth:`Obstacle.to_dict`)."""
        out: dict[str, Any] = {}
        if self.frame is not None:
            out["frame"] = self.frame
        out["obstacles"] = [ob.to_dict(folder) for ob in self.obstacles]
        return out
