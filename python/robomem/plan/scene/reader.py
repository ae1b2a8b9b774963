"""The strict reader of scene files: JSON without constants or repeated keys, YAML as
plain data with the lines of its keys and obstacles, and each obstacle checked from
plain data into an :class:`~robomem.plan.scene.obstacle.Obstacle`."""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from robomem.errors import FormatError, RecordError, SourceNotFoundError
from robomem.plan.scene.obstacle import _KEYS, _REQUIRED, _UNIT_TOLERANCE, SHAPES, Obstacle

_MESH_SUFFIXES = (".obj", ".stl")
_YAML_SUFFIXES = (".yaml", ".yml")
#: A number with an exponent, that YAML 1.1 reads as text without a point and a sign.
_EXPONENT = re.compile(r"[-+]?(\d[\d_]*\.?[\d_]*|\.[\d_]+)[eE][-+]?\d+")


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
