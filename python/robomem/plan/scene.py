"""Collision checks of any URDF robot among obstacles of a scene file.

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

:class:`SceneChecker` checks configurations of the chain from a base link to a tip link
of a URDF robot (the robot's own collision geometry: meshes or primitives) against the
obstacles and, optionally, against itself, with pybullet (the ``sim`` extra). It has
the interface of :class:`robomem.sim.checker.WorldChecker` (``in_collision``,
``motion_free``, ``free_prefix``, ``path_free``, ``step``, ``checks``), so one can
stand in for the other.

Self-collision is checked between pairs of links that the configuration can move
relative to each other and that are not adjacent. Adjacent: one is the other's parent
once links without collision geometry are left out (the Panda's ``panda_link7`` and
``panda_hand``, through the empty ``panda_link8``). Pairs that the configuration
cannot move relative to each other (two fingers held at one opening, the hand and
its fingers) are never checked: whether they touch does not depend on the
configuration.
"""

from __future__ import annotations

import json
import math
import re
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, TypeAlias, cast

import numpy as np
import numpy.typing as npt
import yaml
from lxml import etree

from robomem._quaternion import quat_mul
from robomem.errors import (
    FormatError,
    InputError,
    RecordError,
    SourceNotFoundError,
    UsageError,
)
from robomem.kinematics import MotionChecks, SerialChain

__all__ = ["SHAPES", "Obstacle", "Scene", "SceneChecker"]

FloatArray: TypeAlias = npt.NDArray[np.float64]
Shape: TypeAlias = Literal["box", "sphere", "cylinder", "mesh"]
#: The obstacle shapes a scene file may use.
SHAPES: tuple[Shape, ...] = ("box", "sphere", "cylinder", "mesh")
#: The longest unchecked joint-space step of a motion, as a fraction of the diagonal of
#: the box of the joint limits (as :data:`robomem.sim.checker.VALIDITY_RESOLUTION`).
VALIDITY_RESOLUTION = 0.005
_MESH_SUFFIXES = (".obj", ".stl")
_YAML_SUFFIXES = (".yaml", ".yml")
#: A number with an exponent, that YAML 1.1 reads as text without a point and a sign.
_EXPONENT = re.compile(r"[-+]?(\d[\d_]*\.?[\d_]*|\.[\d_]+)[eE][-+]?\d+")
_UNIT_TOLERANCE = 1e-6
_LIMIT_TOLERANCE = 1e-9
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


def _reject_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number a scene file may hold")


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"the key {key!r} twice in one object")
        out[key] = value
    return out


@dataclass(frozen=True)
class _Marks:
    """Where the parts of a scene file are (1-based lines, for messages), if known."""

    kind: str = "a JSON object"
    """What the top level must be, in words."""
    top: int | None = None
    """The line the top level starts on."""
    keys: Mapping[str, int] = field(default_factory=dict)
    """A top-level key (as written) → the line its value starts on."""
    items: Sequence[int] = ()
    """The line each obstacle starts on."""

    def where(self, *keys: Any) -> str | None:
        """The line of the first of ``keys`` in the file (of the top level without)."""
        lines = [self.keys[str(k)] for k in keys if str(k) in self.keys]
        line = min(lines) if lines else self.top
        return None if line is None else f"line {line}"


_MERGE_TAG = "tag:yaml.org,2002:merge"


def _load_yaml(text: str, source: str) -> tuple[Any, _Marks]:
    """The data of a YAML scene file, and where its top-level keys and obstacles are."""
    # yaml.safe_load's own two steps (compose the nodes, build plain data from them with
    # the safe constructors), taken one by one to keep the nodes' lines for messages.
    loader: yaml.SafeLoader | None = None
    try:
        loader = yaml.SafeLoader(text)
        root = loader.get_single_node()
        if root is None:
            raise FormatError(
                "an empty YAML file; expected a mapping with a list 'obstacles'", source=source
            )
        _check_unique_keys(root, source)
        marks = _yaml_marks(root)
        data = loader.construct_document(root)
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        said = ", ".join(part for part in (err.context, err.problem) if part)
        if isinstance(err, yaml.constructor.ConstructorError):
            message = f"not plain data: {said} (a scene file holds no tags that build objects)"
        else:
            message = f"not YAML: {said}"
        raise FormatError(
            message,
            source=source,
            location=None if mark is None else f"line {mark.line + 1}",
        ) from None
    except yaml.reader.ReaderError as err:
        line = text.count("\n", 0, err.position) + 1
        char = err.character
        raise FormatError(
            f"not YAML: {err.reason} (#x{char:04x})"
            if isinstance(char, int)
            else f"not YAML: {err.reason} ({char!r})",
            source=source,
            location=f"line {line}",
        ) from None
    except yaml.YAMLError as err:
        raise FormatError(f"not YAML: {' '.join(str(err).split())}", source=source) from None
    except RecursionError:
        raise FormatError("not YAML: nested too deeply", source=source) from None
    finally:
        if loader is not None:
            loader.dispose()
    return data, marks


def _check_unique_keys(root: yaml.Node, source: str) -> None:
    """FormatError at a key given twice in one mapping (YAML would keep the last)."""
    seen: set[int] = set()  # nodes, by id: an alias is walked once
    todo = [root]
    while todo:
        node = todo.pop()
        if id(node) in seen:
            continue
        seen.add(id(node))
        if isinstance(node, yaml.MappingNode):
            first: dict[tuple[str, str], int] = {}
            for key, value in node.value:
                todo.extend((key, value))
                if not isinstance(key, yaml.ScalarNode) or key.tag == _MERGE_TAG:
                    continue
                line = key.start_mark.line + 1
                if (key.tag, key.value) in first:
                    raise FormatError(
                        f"the key {key.value!r} twice in one mapping (first on line "
                        f"{first[key.tag, key.value]})",
                        source=source,
                        location=f"line {line}",
                    )
                first[key.tag, key.value] = line
        elif isinstance(node, yaml.SequenceNode):
            todo.extend(node.value)


def _yaml_marks(root: yaml.Node) -> _Marks:
    keys: dict[str, int] = {}
    items: list[int] = []
    if isinstance(root, yaml.MappingNode):
        for key, value in root.value:
            if not isinstance(key, yaml.ScalarNode):
                continue
            keys[key.value] = value.start_mark.line + 1
            if key.value == "obstacles" and isinstance(value, yaml.SequenceNode):
                items = [item.start_mark.line + 1 for item in value.value]
    return _Marks("a YAML mapping", root.start_mark.line + 1, keys, items)


def _at(index: int, name: Any, line: int | None = None) -> str:
    where = f"line {line}, " if line is not None else ""
    return f"{where}obstacle {index}" + (f" {name!r}" if isinstance(name, str) and name else "")


def _float(value: float) -> float:
    """``float(value)``; an integer too large for a float is infinite."""
    try:
        return float(value)
    except OverflowError:
        return math.inf


def _text_hint(values: Any) -> str:
    """What to say of a number written as text (YAML reads ``1e-2`` so: see below)."""
    for v in values if isinstance(values, list) else ():
        if isinstance(v, str):
            try:
                float(v)
            except ValueError:
                continue
            if _EXPONENT.fullmatch(v.strip()):
                return (
                    f"; {v!r} is text: YAML reads a number with an exponent only with a "
                    "point and a signed exponent, write 1.0e-2 or 1.0e+2"
                )
            return f"; {v!r} is text, not a number"
    return ""


def _numbers(value: Any, count: int, what: str, where: str, source: str | None) -> list[float]:
    if (
        not isinstance(value, list)
        or len(value) != count
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    ):
        raise RecordError(
            f"{what} must be a list of {count} numbers, got {value!r}{_text_hint(value)}",
            source=source,
            location=where,
        )
    out = [_float(v) for v in value]
    if not all(math.isfinite(v) for v in out):
        raise RecordError(f"{what} must be finite, got {value!r}", source=source, location=where)
    return out


def _positive(value: Any, what: str, where: str, source: str | None) -> float:
    if not isinstance(value, int | float) or isinstance(value, bool):
        raise RecordError(
            f"{what} must be a number, got {value!r}{_text_hint([value])}",
            source=source,
            location=where,
        )
    v = _float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise RecordError(
            f"{what} must be finite and positive, got {value!r}", source=source, location=where
        )
    return v


def _obstacle(
    item: Any, index: int, folder: Path, source: str | None, line: int | None = None
) -> Obstacle:
    if not isinstance(item, dict):
        raise RecordError(
            f"expected an object with 'name', 'shape' and 'pose', got {type(item).__name__}",
            source=source,
            location=_at(index, None, line),
        )
    name = item.get("name")
    where = _at(index, name, line)
    if not isinstance(name, str) or not name:
        raise RecordError(
            f"'name' must be a non-empty string, got {name!r}", source=source, location=where
        )
    shape = item.get("shape")
    if shape not in SHAPES:
        raise RecordError(
            f"unknown shape {shape!r}; expected one of {', '.join(SHAPES)}",
            source=source,
            location=where,
        )
    allowed = _KEYS[shape] | {"name", "shape", "pose"}
    unknown = set(item) - allowed
    if unknown:
        raise RecordError(
            f"unknown keys {sorted(unknown, key=str)} for a {shape}; expected {sorted(allowed)}",
            source=source,
            location=where,
        )
    for key in (*_REQUIRED[shape], "pose"):
        if key not in item:
            raise RecordError(f"a {shape} needs {key!r}", source=source, location=where)
    pose = item["pose"]
    if (
        not isinstance(pose, dict)
        or "position" not in pose
        or set(pose)
        - {
            "position",
            "orientation",
        }
    ):
        raise RecordError(
            f"'pose' must be {{'position': [x, y, z], 'orientation': [qx, qy, qz, qw]}}, "
            f"got {pose!r}",
            source=source,
            location=where,
        )
    p = _numbers(pose["position"], 3, "pose.position", where, source)
    q = _numbers(
        pose.get("orientation", [0.0, 0.0, 0.0, 1.0]), 4, "pose.orientation", where, source
    )
    norm = math.sqrt(sum(v * v for v in q))
    if abs(norm - 1.0) > _UNIT_TOLERANCE:
        raise RecordError(
            f"pose.orientation {q} is not a unit quaternion (norm {norm:.6g})",
            source=source,
            location=where,
        )
    position = (p[0], p[1], p[2])
    orientation = (q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm)
    if shape == "box":
        s = _numbers(item["size"], 3, "size", where, source)
        for v in s:
            _positive(v, "size", where, source)
        return Obstacle(name, "box", position, orientation, size=(s[0], s[1], s[2]))
    if shape == "sphere":
        r = _positive(item["radius"], "radius", where, source)
        return Obstacle(name, "sphere", position, orientation, radius=r)
    if shape == "cylinder":
        r = _positive(item["radius"], "radius", where, source)
        h = _positive(item["length"], "length", where, source)
        return Obstacle(name, "cylinder", position, orientation, radius=r, length=h)
    raw = item["path"]
    if not isinstance(raw, str) or not raw:
        raise RecordError(f"'path' must be a file name, got {raw!r}", source=source, location=where)
    mesh = (folder / raw).resolve()
    if not mesh.is_relative_to(folder):
        raise RecordError(
            f"mesh path {raw!r} leaves the scene file's folder {folder}",
            source=source,
            location=where,
        )
    if mesh.suffix.lower() not in _MESH_SUFFIXES:
        raise RecordError(
            f"mesh {raw!r}: expected a {' or '.join(_MESH_SUFFIXES)} file",
            source=source,
            location=where,
        )
    if not mesh.is_file():
        raise SourceNotFoundError(f"no mesh file {raw!r} ({mesh})", source=source, location=where)
    scale_value = item.get("scale", [1.0, 1.0, 1.0])
    if isinstance(scale_value, int | float) and not isinstance(scale_value, bool):
        scale_value = [scale_value] * 3
    sc = _numbers(scale_value, 3, "scale", where, source)
    for v in sc:
        _positive(v, "scale", where, source)
    convex = item.get("convex", False)
    if not isinstance(convex, bool):
        raise RecordError(
            f"'convex' must be true or false, got {convex!r}", source=source, location=where
        )
    return Obstacle(
        name,
        "mesh",
        position,
        orientation,
        path=mesh,
        scale=(sc[0], sc[1], sc[2]),
        convex=convex,
    )


# --------------------------------------------------------------------------- maths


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


# --------------------------------------------------------------------------- URDF


@dataclass(frozen=True)
class _Tree:
    parent: dict[str, tuple[str, str, str]]
    """child link → (parent link, joint name, joint type)."""
    geometry: frozenset[str]
    """Links with collision geometry."""
    limits: dict[str, tuple[float, float]]
    """Movable joint → (lower, upper)."""


def _prepare_urdf(urdf: Path, mesh_dirs: Sequence[Path], out: Path) -> _Tree:
    """Write ``urdf`` to ``out`` with visuals dropped and collision meshes made absolute."""
    source = str(urdf)
    try:
        parser = etree.XMLParser(
            resolve_entities=False,
            no_network=True,
            load_dtd=False,
            huge_tree=False,
            remove_comments=True,
            remove_pis=True,
        )
        root = etree.parse(source, parser).getroot()
    except (etree.XMLSyntaxError, OSError) as err:
        raise FormatError(f"cannot read the URDF: {err}", source=source) from None
    geometry: set[str] = set()
    for link in root.iterfind("link"):
        for visual in link.findall("visual"):
            link.remove(visual)
        collisions = link.findall("collision")
        if collisions:
            geometry.add(str(link.get("name")))
        for mesh in link.iterfind("collision/geometry/mesh"):
            name = str(mesh.get("filename") or "")
            mesh.set("filename", str(_find_mesh(name, urdf, mesh_dirs, str(link.get("name")))))
    parent: dict[str, tuple[str, str, str]] = {}
    limits: dict[str, tuple[float, float]] = {}
    for joint in root.iterfind("joint"):
        p, c = joint.find("parent"), joint.find("child")
        if p is None or c is None:
            continue  # SerialChain.from_urdf has rejected what matters on the chain
        kind = str(joint.get("type"))
        name = str(joint.get("name"))
        parent[str(c.get("link"))] = (str(p.get("link")), name, kind)
        limit = joint.find("limit")
        if kind in ("revolute", "prismatic") and limit is not None:
            try:
                limits[name] = (float(limit.get("lower", 0.0)), float(limit.get("upper", 0.0)))
            except ValueError:
                limits[name] = (0.0, 0.0)
        elif kind == "continuous":
            limits[name] = (-math.inf, math.inf)
    out.write_bytes(etree.tostring(root))
    return _Tree(parent, frozenset(geometry), limits)


def _find_mesh(name: str, urdf: Path, mesh_dirs: Sequence[Path], link: str) -> Path:
    rest = name
    for prefix in ("package://", "file://"):
        if rest.startswith(prefix):
            rest = rest[len(prefix) :]
    candidates: list[Path] = []
    if Path(rest).is_absolute():
        candidates.append(Path(rest))
    else:
        parts = Path(rest).parts
        for folder in (urdf.parent, *mesh_dirs):
            candidates.append(folder / rest)
            if name.startswith("package://") and len(parts) > 1:
                candidates.append(folder.joinpath(*parts[1:]))
    for c in candidates:
        if c.is_file():
            return c.resolve()
    looked = ", ".join(str(c) for c in candidates)
    raise SourceNotFoundError(
        f"link {link!r}: no collision mesh {name!r} (looked for {looked}; pass the folder "
        "that holds it as mesh_dirs)",
        source=str(urdf),
    )


# --------------------------------------------------------------------------- checker


class SceneChecker(MotionChecks):
    """Collision checks of a URDF robot's configurations among a scene's obstacles.

    Parameters
    ----------
    urdf : str or Path
        The robot. Its links' ``<collision>`` geometry (meshes, boxes, spheres,
        cylinders) is what collides; pybullet takes a collision mesh's convex hull.
    base_link, tip_link : str
        The chain whose movable joints a configuration gives, base to tip. The base
        link's frame is the scene's frame. Links below the tip (a hand's fingers) are
        checked too, with their joints held at ``fixed_joints``.
    scene : Scene or str or Path
        The obstacles, or a scene file (:meth:`Scene.from_file`).
    ignore : iterable of str
        Obstacles never checked (by name).
    padding : float
        Clearance (m, ≥ 0) the robot must keep from the obstacles: closer counts as a
        collision. Self-collision is checked without it.
    self_collision : bool
        Check pairs of links against each other (see the module's description).
    allowed_pairs : iterable of (str, str)
        More link pairs never checked against each other.
    fixed_joints : mapping of str to float
        Values of the movable joints off the chain (a gripper's opening); the others off
        the chain are held at 0 (or the limit nearest to it).
    mesh_dirs : iterable of str or Path
        Folders to look for the URDF's collision meshes in, after the URDF's folder: a
        ``package://pkg/rest`` name is looked for as ``folder/pkg/rest`` and
        ``folder/rest``.
    resolution : float
        The longest unchecked step of a motion, as a fraction of the diagonal of the box
        of the joint limits, in (0, 1] (continuous joints count 2π).

    Attributes
    ----------
    checks : int
        Configurations checked so far (by :meth:`in_collision`, also those of the motion
        checks); reset it freely.
    step : float
        The longest unchecked joint-space step of a motion (rad, Euclidean).
    joint_names : tuple of str
        The chain's movable joints, the order of a configuration.
    joint_limits : ndarray of shape (dof, 2)
        Lower and upper limits.
    obstacle_names : tuple of str
    self_pairs : frozenset of (str, str)
        The link pairs checked against each other (sorted names).

    Raises
    ------
    UsageError
        Unknown links or joints, a chain that does not connect ``base_link`` to
        ``tip_link``, a scene whose ``frame`` is another link, an unknown obstacle in
        ``ignore``, a negative padding or a resolution out of (0, 1].
    SourceNotFoundError, FormatError
        The URDF, or a collision mesh it names, cannot be found or read.
    """

    def __init__(
        self,
        urdf: str | Path,
        base_link: str,
        tip_link: str,
        scene: Scene | str | Path,
        *,
        ignore: Iterable[str] = (),
        padding: float = 0.0,
        self_collision: bool = True,
        allowed_pairs: Iterable[tuple[str, str]] = (),
        fixed_joints: Mapping[str, float] | None = None,
        mesh_dirs: Iterable[str | Path] = (),
        resolution: float = VALIDITY_RESOLUTION,
    ) -> None:
        import pybullet as pb

        self._pb = pb
        if not (math.isfinite(resolution) and 0.0 < resolution <= 1.0):
            raise UsageError(f"resolution must be in (0, 1], got {resolution}")
        if not (math.isfinite(padding) and padding >= 0.0):
            raise UsageError(f"padding must be finite and ≥ 0 m, got {padding}")
        file = Path(urdf)
        self.scene = scene if isinstance(scene, Scene) else Scene.from_file(scene)
        if self.scene.frame is not None and self.scene.frame != base_link:
            raise UsageError(
                f"{self.scene.source or 'scene'}: its obstacles are in {self.scene.frame!r}, "
                f"not in the base link {base_link!r}"
            )
        self.chain = SerialChain.from_urdf(file, base_link, tip_link)
        self.joint_names = self.chain.joint_names
        self.joint_limits = np.stack([self.chain.lower, self.chain.upper], axis=1)
        self.joint_limits.setflags(write=False)
        self.padding = float(padding)
        self.ignore = tuple(ignore)
        unknown = [n for n in self.ignore if n not in self.scene.names]
        if unknown:
            raise UsageError(
                f"ignore: no obstacles {unknown} in the scene; it has {list(self.scene.names)}"
            )
        span = self.joint_limits[:, 1] - self.joint_limits[:, 0]
        span = np.where(np.isfinite(span), span, 2.0 * math.pi)
        self.step = float(resolution * np.linalg.norm(span))
        self.checks = 0
        self._cid: int = pb.connect(pb.DIRECT)
        try:
            self._build(file, base_link, self_collision, allowed_pairs, fixed_joints, mesh_dirs)
        except Exception:
            pb.disconnect(physicsClientId=self._cid)
            self._cid = -1
            raise

    def _build(
        self,
        file: Path,
        base_link: str,
        self_collision: bool,
        allowed_pairs: Iterable[tuple[str, str]],
        fixed_joints: Mapping[str, float] | None,
        mesh_dirs: Iterable[str | Path],
    ) -> None:
        pb = self._pb
        cid = self._cid
        flags = pb.URDF_USE_SELF_COLLISION | pb.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT
        with tempfile.TemporaryDirectory(prefix="robomem-urdf-") as tmp:
            prepared = Path(tmp) / file.name
            tree = _prepare_urdf(file, [Path(d) for d in mesh_dirs], prepared)
            robot = pb.loadURDF(
                str(prepared),
                useFixedBase=True,
                flags=flags if self_collision else 0,
                physicsClientId=cid,
            )
            n = pb.getNumJoints(robot, physicsClientId=cid)
            infos = [pb.getJointInfo(robot, j, physicsClientId=cid) for j in range(n)]
            root = pb.getBodyInfo(robot, physicsClientId=cid)[0].decode()
            link_index = {root: -1, **{i[12].decode(): int(i[0]) for i in infos}}
            joint_index = {i[1].decode(): int(i[0]) for i in infos}
            movable = [i[1].decode() for i in infos if i[2] != pb.JOINT_FIXED]
            values = self._fixed_values(movable, tree, fixed_joints)
            for name, v in values.items():
                pb.resetJointState(robot, joint_index[name], v, physicsClientId=cid)
            if base_link != root:
                # Put the base link at the origin: reload with the root placed so.
                s = pb.getLinkState(
                    robot,
                    link_index[base_link],
                    computeForwardKinematics=True,
                    physicsClientId=cid,
                )
                pos, orn = _invert(s[4], s[5])
                pb.removeBody(robot, physicsClientId=cid)
                robot = pb.loadURDF(
                    str(prepared),
                    basePosition=pos,
                    baseOrientation=orn,
                    useFixedBase=True,
                    flags=flags if self_collision else 0,
                    physicsClientId=cid,
                )
                for name, v in values.items():
                    pb.resetJointState(robot, joint_index[name], v, physicsClientId=cid)
        self._robot: int = robot
        self._arm = [joint_index[name] for name in self.joint_names]
        self._link_index = link_index
        self.self_pairs: frozenset[tuple[str, str]] = frozenset()
        if self_collision:
            self.self_pairs = self._self_pairs(tree, set(link_index), allowed_pairs)
            names = sorted(link_index)
            for a_i, a in enumerate(names):
                for b in names[a_i + 1 :]:
                    if (a, b) not in self.self_pairs:
                        pb.setCollisionFilterPair(
                            robot, robot, link_index[a], link_index[b], 0, physicsClientId=cid
                        )
        self._bodies: dict[str, int] = {}
        for i, ob in enumerate(self.scene.obstacles):
            self._bodies[ob.name] = self._add(ob, i)
        self.obstacle_names = self.scene.names
        self._ignored = frozenset(self._bodies[n] for n in self.ignore)
        self._obstacles = [b for n, b in self._bodies.items() if n not in self.ignore]
        self._applied: tuple[float, ...] | None = None

    def _fixed_values(
        self,
        movable: Sequence[str],
        tree: _Tree,
        fixed_joints: Mapping[str, float] | None,
    ) -> dict[str, float]:
        given = dict(fixed_joints or {})
        for name, v in given.items():
            if name in self.joint_names:
                raise UsageError(f"fixed_joints: {name!r} is a joint of the chain")
            if name not in movable:
                raise UsageError(
                    f"fixed_joints: no movable joint {name!r} off the chain; they are "
                    f"{[m for m in movable if m not in self.joint_names]}"
                )
            lo, hi = tree.limits.get(name, (-math.inf, math.inf))
            if not (math.isfinite(v) and lo <= v <= hi):
                raise UsageError(f"fixed_joints: {name!r} = {v} is outside [{lo}, {hi}]")
        out: dict[str, float] = {}
        for name in movable:
            if name in self.joint_names:
                continue
            lo, hi = tree.limits.get(name, (-math.inf, math.inf))
            out[name] = float(given.get(name, min(max(0.0, lo), hi)))
        return out

    def _self_pairs(
        self, tree: _Tree, links: set[str], allowed: Iterable[tuple[str, str]]
    ) -> frozenset[tuple[str, str]]:
        chain = set(self.joint_names)

        def above(link: str) -> frozenset[str]:
            moving: set[str] = set()
            while link in tree.parent:
                link, joint, _ = tree.parent[link]
                if joint in chain:
                    moving.add(joint)
            return frozenset(moving)

        def solid_parent(link: str) -> str | None:
            # The nearest ancestor with collision geometry.
            while link in tree.parent:
                link = tree.parent[link][0]
                if link in tree.geometry:
                    return link
            return None

        skip = set()
        for a, b in allowed:
            for name in (a, b):
                if name not in links:
                    raise UsageError(f"allowed_pairs: no link {name!r} in the URDF")
            skip.add((min(a, b), max(a, b)))
        solid = sorted(tree.geometry & links)
        moving = {name: above(name) for name in solid}
        pairs = set()
        for i, a in enumerate(solid):
            for b in solid[i + 1 :]:
                if moving[a] == moving[b]:
                    continue  # the configuration cannot move them relative to each other
                if solid_parent(a) == b or solid_parent(b) == a:
                    continue  # adjacent
                if (a, b) in skip:
                    continue
                pairs.add((a, b))
        return frozenset(pairs)

    def _add(self, ob: Obstacle, index: int) -> int:
        pb = self._pb
        cid = self._cid
        if ob.shape == "box":
            assert ob.size is not None
            half = [s / 2.0 for s in ob.size]
            shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=cid)
        elif ob.shape == "sphere":
            shape = pb.createCollisionShape(pb.GEOM_SPHERE, radius=ob.radius, physicsClientId=cid)
        elif ob.shape == "cylinder":
            shape = pb.createCollisionShape(
                pb.GEOM_CYLINDER, radius=ob.radius, height=ob.length, physicsClientId=cid
            )
        else:
            assert ob.path is not None
            try:
                shape = pb.createCollisionShape(
                    pb.GEOM_MESH,
                    fileName=str(ob.path),
                    meshScale=list(ob.scale),
                    flags=0 if ob.convex else pb.GEOM_FORCE_CONCAVE_TRIMESH,
                    physicsClientId=cid,
                )
            except pb.error as err:
                raise RecordError(
                    f"cannot load the mesh {ob.path}: {err}",
                    source=self.scene.source,
                    location=_at(index, ob.name),
                ) from None
        if shape < 0:
            raise RecordError(
                f"pybullet could not make a {ob.shape} of it",
                source=self.scene.source,
                location=_at(index, ob.name),
            )
        return cast(
            int,
            pb.createMultiBody(0.0, shape, -1, ob.position, ob.orientation, physicsClientId=cid),
        )

    # -- checks ---------------------------------------------------------------------

    @property
    def dof(self) -> int:
        """The number of joints of a configuration."""
        return len(self.joint_names)

    def _configuration(self, joints: npt.ArrayLike) -> tuple[float, ...]:
        try:
            q = np.asarray(joints, dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise UsageError(f"a configuration must be {self.dof} numbers: {err}") from None
        if q.shape != (self.dof,):
            raise UsageError(
                f"a configuration of {list(self.joint_names)} has shape ({self.dof},), "
                f"got {q.shape}"
            )
        lim = self.joint_limits
        if not np.all(np.isfinite(q)):
            raise UsageError(f"a configuration must be finite, got {q.tolist()}")
        low = q < lim[:, 0] - _LIMIT_TOLERANCE
        high = q > lim[:, 1] + _LIMIT_TOLERANCE
        if low.any() or high.any():
            k = int(np.flatnonzero(low | high)[0])
            raise UsageError(
                f"joint {self.joint_names[k]!r} = {q[k]:.6g} is outside its limits "
                f"[{lim[k, 0]:.6g}, {lim[k, 1]:.6g}]"
            )
        return tuple(float(v) for v in np.clip(q, lim[:, 0], lim[:, 1]))

    def in_collision(self, joints: npt.ArrayLike) -> bool:
        """Whether the robot at ``joints`` (shape ``(dof,)``) collides.

        Raises
        ------
        UsageError
            ``joints`` is not ``dof`` finite numbers within the joint limits.
        """
        q = self._configuration(joints)
        self.checks += 1
        pb = self._pb
        cid = self._cid
        robot = self._robot
        if self._applied != q:
            pb.resetJointStatesMultiDof(robot, self._arm, [[v] for v in q], physicsClientId=cid)
            self._applied = q
        pb.performCollisionDetection(physicsClientId=cid)
        padding = self.padding
        ignored = self._ignored
        for cp in pb.getContactPoints(bodyA=robot, physicsClientId=cid):
            if cp[8] >= 0.0:
                continue
            if cp[2] == robot or cp[2] not in ignored:
                return True
        if padding > 0.0:
            for body in self._obstacles:
                pts = pb.getClosestPoints(robot, body, padding, physicsClientId=cid)
                if any(p[8] < padding for p in pts):
                    return True
        return False

    def is_free(self, joints: npt.ArrayLike) -> bool:
        """``not in_collision(joints)``."""
        return not self.in_collision(joints)

    def _motion_end(self, joints: npt.ArrayLike) -> FloatArray:
        return np.asarray(self._configuration(joints))

    def close(self) -> None:
        """Disconnect the pybullet client (idempotent)."""
        if self._cid >= 0:
            self._pb.disconnect(physicsClientId=self._cid)
            self._cid = -1

    def __enter__(self) -> SceneChecker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return (
            f"SceneChecker({self.chain.base_link!r} → {self.chain.tip_link!r}, "
            f"{len(self.obstacle_names)} obstacles, ignore={list(self.ignore)}, "
            f"padding={self.padding}, step={self.step:.4f})"
        )
