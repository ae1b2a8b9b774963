"""Motion logs of any kind into one transform buffer.

A motion source is a tf.json file (plain or gzip), a ROS 1 bag, or a ROS 2 bag (a
folder with ``metadata.yaml``, a ``.db3`` or an ``.mcap``). The kind is told from the
content (magic bytes, or a folder's ``metadata.yaml``), never from the name.
"""

from __future__ import annotations

from collections.abc import Iterable
from os import PathLike
from pathlib import Path
from typing import Literal

from robomem._core import TransformBuffer, TransformRecords
from robomem._skips import SkipCounter, check_on_error
from robomem.errors import FormatError, SourceNotFoundError
from robomem.io.bags import read_bag_tf
from robomem.io.tfjson import read_tfjson

__all__ = ["MotionKind", "detect_motion_kind", "load_buffer", "read_motion"]

MotionKind = Literal["tfjson", "bag"]

_BAG_MAGICS = (b"#ROSBAG V2.0", b"\x89MCAP0\r\n", b"SQLite format 3\x00")


def detect_motion_kind(path: str | PathLike[str]) -> MotionKind:
    """Say whether ``path`` is a tf.json log or a ROS bag, from its content.

    Raises
    ------
    SourceNotFoundError
        Nothing exists at ``path``.
    FormatError
        It is neither.
    """
    p = Path(path)
    if not p.exists():
        raise SourceNotFoundError("no such file or folder", source=str(p))
    if p.is_dir():
        return "bag"
    with p.open("rb") as f:
        head = f.read(64)
    if head.startswith(b"\x1f\x8b") or head.lstrip()[:1] in (b"{", b""):
        return "tfjson"
    if head.startswith(_BAG_MAGICS):
        return "bag"
    raise FormatError(
        "not a motion log: expected tf.json (one JSON document a line, plain or gzip), "
        "a ROS 1 bag, or a ROS 2 bag (sqlite3 or MCAP)",
        source=str(p),
    )


def read_motion(path: str | PathLike[str], *, on_error: str = "raise") -> TransformRecords:
    """Read the transforms of one motion source, whatever its kind."""
    check_on_error(on_error)
    if detect_motion_kind(path) == "tfjson":
        return read_tfjson(path, on_error=on_error)
    return read_bag_tf(path, on_error=on_error)


def load_buffer(
    paths: Iterable[str | PathLike[str]], *, on_error: str = "raise"
) -> tuple[TransformBuffer, SkipCounter]:
    """Read motion sources into one transform buffer.

    Parameters
    ----------
    paths : iterable of path-like
        Motion sources, read in the order given.
    on_error : {"raise", "skip"}
        Skipped records (while reading, or because time ran backwards on an edge) are
        counted in the returned counter.

    Returns
    -------
    buffer : TransformBuffer
    skipped : SkipCounter
    """
    check_on_error(on_error)
    buffer = TransformBuffer()
    skipped = SkipCounter()
    for path in paths:
        records = read_motion(path, on_error=on_error)
        skipped.merge(buffer.extend(records, on_error=on_error))
    return buffer, skipped
