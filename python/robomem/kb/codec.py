"""Motions as a motion KB holds them: a stereotype and its key checked and encoded into
a row (``_encode``), a row decoded back into a :class:`~robomem.kb.StoredMotion`
(``_decode``), and the JSON export: a motion as a record (:func:`export_record`), an
export document read and checked (``_parse_export``).

A row of ``motions``: ``id`` (never reused), the four key columns, ``delta``
(``|end − start|``), the start and end points (``start_x`` … ``end_z``, for the query),
``n_points``, ``n_members``, ``method``, ``success_rate``, ``created`` (ISO 8601, UTC),
``sources`` (a JSON array of strings), ``info`` (JSON: the stereotype's ``coverage``,
``member_ids``, ``method``, ``params``, ``success_rate``, ``frame``, ``reference`` and
``processing``), and the arrays ``times`` (n), ``positions`` (n × 3), ``orientations``
(n × 4, or NULL), ``std`` (n × 3) and ``tube_radius`` (n) as BLOBs of little-endian
IEEE-754 doubles, row-major, their shapes given by ``n_points``. A stereotype comes back
bit for bit (``-0.0`` included), its arrays read-only; ``params`` and ``processing`` come
back equal, with tuples as lists. Stereotypes are 3-D (positions of a frame in a
reference frame).

**JSON** (:meth:`~robomem.kb.MotionKB.export_json`, :meth:`~robomem.kb.MotionKB.import_json`):
an object ``{"format": "robomem-motion-kb", "version": 1, "motions": [...]}``, each motion
``{"id", "task", "frame", "reference", "robot", "created", "sources", "stereotype"}``
with the stereotype as :meth:`~robomem.model.Stereotype.to_dict` writes it. Importing
validates the whole file before writing anything (errors name the JSON path of the bad
element, e.g. ``$.motions[3].stereotype.times[7]``), keeps ``created`` and gives new
ids.
"""

from __future__ import annotations

import builtins
import json
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import numpy.typing as npt

from robomem._json import plain_json
from robomem.errors import (
    FormatError,
    RecordError,
    SourceNotFoundError,
    StoreError,
    UsageError,
)
from robomem.kb.query import _norm3
from robomem.kb.schema import EXPORT_VERSION, KB_FORMAT, _iso, _now
from robomem.kb.values import StoredMotion
from robomem.model import Stereotype

__all__ = ["export_record"]

FloatArray = npt.NDArray[np.float64]


# --- rows --------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Row:
    """A motion checked and encoded, ready to insert."""

    task: str
    frame: str
    reference: str
    robot: str
    delta: float
    start: tuple[float, float, float]
    end: tuple[float, float, float]
    n_points: int
    n_members: int
    method: str
    success_rate: float | None
    created: str
    sources: str
    info: str
    blobs: tuple[bytes, bytes, bytes | None, bytes, bytes]


def _key_text(value: Any, name: str, *, empty: bool = False) -> str:
    if not isinstance(value, str):
        raise UsageError(f"{name} must be a string, not {type(value).__name__}")
    if not value and not empty:
        raise UsageError(f"{name} must not be empty")
    return value


def _dumps(value: Any) -> str:
    return json.dumps(value, allow_nan=False, ensure_ascii=False, separators=(",", ":"))


def _blob(array: FloatArray) -> bytes:
    return np.ascontiguousarray(array, dtype="<f8").tobytes()


def _encode(
    stereotype: Any,
    *,
    task: Any,
    frame: Any,
    reference: Any,
    robot: Any,
    sources: Any,
    created: datetime | None,
    where: str,
) -> _Row:
    if not isinstance(stereotype, Stereotype):
        raise UsageError(f"{where}: expected a Stereotype, got {type(stereotype).__name__}")
    task = _key_text(task, f"{where}: task")
    frame = _key_text(frame, f"{where}: frame")
    reference = _key_text(reference, f"{where}: reference")
    robot = _key_text(robot, f"{where}: robot", empty=True)
    if stereotype.frame and stereotype.frame != frame:
        raise UsageError(f"{where}: the stereotype is of frame {stereotype.frame!r}, not {frame!r}")
    if stereotype.reference and stereotype.reference != reference:
        raise UsageError(
            f"{where}: the stereotype is in {stereotype.reference!r}, not {reference!r}"
        )
    if isinstance(sources, str) or not isinstance(sources, Iterable):
        raise UsageError(f"{where}: sources must be a sequence of strings")
    source_list = list(sources)
    if not all(isinstance(s, str) for s in source_list):
        raise UsageError(f"{where}: sources must be strings")
    n = len(stereotype)
    if n == 0:
        raise UsageError(f"{where}: the stereotype has no points")
    shapes = {
        "times": (n,),
        "positions": (n, 3),
        "std": (n, 3),
        "tube_radius": (n,),
        "orientations": (n, 4),
    }
    for name, shape in shapes.items():
        array = getattr(stereotype, name)
        if array is None:
            continue
        if array.shape != shape:
            raise UsageError(
                f"{where}: {name} has shape {array.shape}, expected {shape} "
                "(the KB holds 3-D motions)"
            )
        if not np.all(np.isfinite(array)):
            raise UsageError(f"{where}: the stereotype's {name} holds NaN or infinity")
    info = {
        "coverage": plain_json(stereotype.coverage, f"{where}: coverage"),
        "member_ids": [str(m) for m in stereotype.member_ids],
        "method": stereotype.method,
        "params": plain_json(stereotype.params, f"{where}: params"),
        "success_rate": plain_json(stereotype.success_rate, f"{where}: success_rate"),
        "frame": stereotype.frame,
        "reference": stereotype.reference,
        "processing": plain_json(list(stereotype.processing), f"{where}: processing"),
    }
    p = np.asarray(stereotype.positions, dtype=np.float64)
    start, end = p[0], p[-1]
    q = stereotype.orientations
    return _Row(
        task=task,
        frame=frame,
        reference=reference,
        robot=robot,
        delta=float(_norm3(end - start)),
        start=(float(start[0]), float(start[1]), float(start[2])),
        end=(float(end[0]), float(end[1]), float(end[2])),
        n_points=n,
        n_members=len(stereotype.member_ids),
        method=stereotype.method,
        success_rate=stereotype.success_rate,
        created=_iso(created if created is not None else _now()),
        sources=_dumps(source_list),
        info=_dumps(info),
        blobs=(
            _blob(stereotype.times),
            _blob(p),
            None if q is None else _blob(q),
            _blob(stereotype.std),
            _blob(stereotype.tube_radius),
        ),
    )


_INSERT = """
INSERT INTO motions (task, frame, reference, robot, delta,
    start_x, start_y, start_z, end_x, end_y, end_z, n_points, n_members, method,
    success_rate, created, sources, info, times, positions, orientations, std, tube_radius)
VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)
"""

_FULL_COLUMNS = (
    "id, task, frame, reference, robot, n_points, created, sources, info, "
    "times, positions, orientations, std, tube_radius"
)
_SUMMARY_COLUMNS = (
    "id, task, frame, reference, robot, delta, start_x, start_y, start_z, "
    "end_x, end_y, end_z, n_points, n_members, method, success_rate, created"
)


def _decode(row: Sequence[Any], fail: Callable[..., StoreError]) -> StoredMotion:
    """The motion of a row of ``_FULL_COLUMNS``; ``fail(what, exc=None)`` makes the
    error of a row that cannot be decoded (the KB's, naming its file)."""
    (mid, task, frame, reference, robot, n, created, sources, info, *blobs) = row
    where = f"motion {mid}"

    def array(blob: Any, name: str, width: int | None) -> FloatArray:
        size = n * (width or 1)
        if not isinstance(blob, bytes) or len(blob) != 8 * size:
            got = len(blob) if isinstance(blob, bytes) else type(blob).__name__
            raise fail(
                f"{where}: the column {name!r} holds {got} bytes, expected {8 * size} ({n} points)"
            )
        # Read-only views of the row's bytes (a copy only on big-endian machines).
        out = np.frombuffer(blob, dtype="<f8").astype(np.float64, copy=False)
        out.flags.writeable = False
        return out.reshape(n, width) if width else out

    try:
        meta = json.loads(info)
        source_list = json.loads(sources)
        when = datetime.fromisoformat(created)
    except (TypeError, ValueError) as exc:
        raise fail(f"{where}: its info, sources or created cannot be read", exc) from exc
    if not isinstance(meta, dict) or not isinstance(source_list, list):
        raise fail(f"{where}: its info must be a JSON object, sources an array")
    times, positions, quats, std, radius = blobs
    t = array(times, "times", None)
    if n > 1 and not np.all(t[1:] > t[:-1]):
        raise fail(f"{where}: its times are not strictly increasing")
    try:
        # The arrays are read-only views of the row's bytes, of the lengths checked
        # above: a stereotype of them needs no copy and no second check.
        st = Stereotype._trusted(
            times=t,
            positions=array(positions, "positions", 3),
            orientations=None if quats is None else array(quats, "orientations", 4),
            std=array(std, "std", 3),
            tube_radius=array(radius, "tube_radius", None),
            coverage=float(meta["coverage"]),
            member_ids=tuple(str(m) for m in meta["member_ids"]),
            method=str(meta["method"]),
            params=MappingProxyType(dict(meta["params"])),
            success_rate=meta["success_rate"],
            frame=str(meta["frame"]),
            reference=str(meta["reference"]),
            processing=tuple(dict(p) for p in meta["processing"]),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise fail(f"{where}: its info is incomplete", exc) from exc
    return StoredMotion(
        id=int(mid),
        task=task,
        frame=frame,
        reference=reference,
        robot=robot,
        stereotype=st,
        sources=tuple(str(s) for s in source_list),
        created=when,
    )


# --- JSON --------------------------------------------------------------------------------


def export_record(motion: StoredMotion) -> dict[str, Any]:
    """One motion as :meth:`~robomem.kb.MotionKB.export_json` writes it: its key, creation time,
    sources and ``stereotype`` (:meth:`~robomem.model.Stereotype.to_dict`)."""
    return {
        "id": motion.id,
        "task": motion.task,
        "frame": motion.frame,
        "reference": motion.reference,
        "robot": motion.robot,
        "created": _iso(motion.created),
        "sources": list(motion.sources),
        "stereotype": motion.stereotype.to_dict(),
    }


def _reject_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number")


def _parse_export(path: Path, source: str) -> builtins.list[_Row]:
    if not path.is_file():
        raise SourceNotFoundError("no such JSON file", source=source)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise FormatError(f"not UTF-8 text ({exc})", source=source) from exc
    except OSError as exc:
        raise FormatError(f"cannot be read ({exc})", source=source) from exc
    try:
        data = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as exc:
        raise FormatError(
            f"not valid JSON: {exc.msg}",
            source=source,
            location=f"line {exc.lineno}, column {exc.colno}",
        ) from exc
    except ValueError as exc:  # NaN, Infinity
        raise FormatError(f"not valid JSON: {exc}", source=source) from exc
    if not isinstance(data, dict):
        raise FormatError(
            f"expected a JSON object with format {KB_FORMAT!r}", source=source, location="$"
        )
    if data.get("format") != KB_FORMAT:
        raise FormatError(
            f"not a motion KB export (format is {data.get('format')!r}, expected {KB_FORMAT!r})",
            source=source,
            location="$.format",
        )
    version = data.get("version")
    if type(version) is not int or version < 1:
        raise FormatError(
            f"expected a positive integer version, got {version!r}",
            source=source,
            location="$.version",
        )
    if version > EXPORT_VERSION:
        raise FormatError(
            f"written by a newer robomem (version {version}; this reads {EXPORT_VERSION})",
            source=source,
            location="$.version",
        )
    motions = data.get("motions")
    if not isinstance(motions, list):
        raise RecordError("expected an array of motions", source=source, location="$.motions")
    rows = []
    keys = {"id", "task", "frame", "reference", "robot", "created", "sources", "stereotype"}
    for i, item in enumerate(motions):
        at = f"$.motions[{i}]"

        def fail(where: str, message: str) -> RecordError:
            return RecordError(message, source=source, location=where)

        if not isinstance(item, dict):
            raise fail(at, f"expected a JSON object, got {type(item).__name__}")
        for key in ("task", "frame", "reference", "stereotype"):
            if key not in item:
                raise fail(at, f"the motion has no {key!r}")
        unknown = sorted(set(item) - keys)
        if unknown:
            raise fail(f"{at}.{unknown[0]}", f"unknown key (expected {', '.join(sorted(keys))})")
        for key, may_be_empty in (("task", False), ("frame", False), ("reference", False)):
            value = item[key]
            if not isinstance(value, str) or (not value and not may_be_empty):
                raise fail(f"{at}.{key}", f"expected a non-empty string, got {value!r}")
        robot = item.get("robot", "")
        if not isinstance(robot, str):
            raise fail(f"{at}.robot", f"expected a string, got {robot!r}")
        sources = item.get("sources", [])
        if not isinstance(sources, list):
            raise fail(f"{at}.sources", "expected an array of strings")
        for j, s in enumerate(sources):
            if not isinstance(s, str):
                raise fail(f"{at}.sources[{j}]", f"expected a string, got {s!r}")
        created: datetime | None = None
        if "created" in item:
            try:
                created = datetime.fromisoformat(item["created"])
            except (TypeError, ValueError):
                raise fail(
                    f"{at}.created", f"expected an ISO 8601 time, got {item['created']!r}"
                ) from None
            if created.tzinfo is None:
                raise fail(f"{at}.created", "expected a time with its UTC offset")
        if "id" in item and type(item["id"]) is not int:
            raise fail(f"{at}.id", f"expected an integer, got {item['id']!r}")
        st = Stereotype.from_dict(item["stereotype"], source=source, location=f"{at}.stereotype")
        try:
            rows.append(
                _encode(
                    st,
                    task=item["task"],
                    frame=item["frame"],
                    reference=item["reference"],
                    robot=robot,
                    sources=sources,
                    created=created,
                    where=at,
                )
            )
        except UsageError as exc:
            raise fail(f"{at}.stereotype", str(exc).removeprefix(f"{at}: ")) from None
    return rows
