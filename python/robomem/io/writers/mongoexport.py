"""The tf.json writer: a motion log as CRAM's mongoexport documents.

``tf.json`` (:func:`write_tfjson`)
    What CRAM's mongodb logger exported: one mongoexport document a line, keys in the
    order ``_id`` (``{"$oid": 24 hex}``), ``transforms`` (each ``{"header": {"seq",
    "stamp": {"$date": ms}, "frame_id"}, "child_frame_id", "transform":
    {"translation": {x, y, z}, "rotation": {x, y, z, w}}}``), ``__recorded``
    (``{"$date": ms}``), ``__topic`` (``/tf`` or ``/tf_static``) and ``__host``. Frame
    names get old tf's leading ``/``. Floats are written with :func:`repr`, so they
    read back bit-exact; stamps must be whole milliseconds. Gzip output has
    ``mtime=0`` and no file name in its header.
"""

from __future__ import annotations

import gzip as gzip_module
import hashlib
import json
import os
from pathlib import Path
from typing import Any

from robomem.io.writers.atomic import _atomic
from robomem.io.writers.motion_log import MotionLog, TransformSample

_NS_PER_MS = 1_000_000


def _object_id(host: str, counter: int, recorded_ms: int) -> str:
    """A Mongo ObjectId: 4 bytes of seconds, 5 of process identity (from the host), 3 of count."""
    process = hashlib.sha256(host.encode("utf-8")).hexdigest()[:10]
    return f"{(recorded_ms // 1000) & 0xFFFFFFFF:08x}{process}{counter & 0xFFFFFF:06x}"


def _tf_entry(item: TransformSample, seq: int, stamp_ms: int, slash: str) -> dict[str, Any]:
    tx, ty, tz = item.translation
    qx, qy, qz, qw = item.rotation
    return {
        "header": {"seq": seq, "stamp": {"$date": stamp_ms}, "frame_id": slash + item.parent},
        "child_frame_id": slash + item.child,
        "transform": {
            "translation": {"x": tx, "y": ty, "z": tz},
            "rotation": {"x": qx, "y": qy, "z": qz, "w": qw},
        },
    }


def write_tfjson(
    path: str | os.PathLike[str],
    log: MotionLog,
    *,
    gzip: bool = True,
    host: str = "sim",
    leading_slash: bool = True,
) -> Path:
    """Write a motion log as CRAM's mongoexport ``tf.json`` (one document a line).

    Parameters
    ----------
    path : str or path-like
        The file to write (replaced atomically); its folder is created if missing.
    log : MotionLog
        The motion. All stamps must be whole milliseconds.
    gzip : bool, default True
        Gzip-compress (``mtime=0``, no file name: the bytes depend on the log only).
    host : str, default "sim"
        The ``__host`` of every document (also seeds the ``_id`` process bytes).
    leading_slash : bool, default True
        Write frame names as old tf did, ``/base_link``.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ValueError
        If a stamp is not a whole number of milliseconds (naming the edge and stamp).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from robomem.io.tfjson import read_tfjson
    >>> edge = TransformSample("map", "base", (1.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    >>> log = MotionLog(static=(), messages=((1_396_512_489_123_000_000, (edge,)),))
    >>> out = write_tfjson(pathlib.Path(tempfile.mkdtemp()) / "tf.json.gz", log)
    >>> records = read_tfjson(out)
    >>> records.parents, int(records.stamps[0])
    (['map'], 1396512489123000000)
    """
    target = Path(path)
    for _topic, stamp, items in log._all():
        if stamp % _NS_PER_MS:
            raise ValueError(
                f"edge {items[0].edge} at stamp {stamp} ns: tf.json stamps are whole "
                "milliseconds ({'$date': ms})"
            )
    slash = "/" if leading_slash else ""
    with _atomic(target) as raw:
        zipped = None
        write = raw.write
        if gzip:
            zipped = gzip_module.GzipFile(
                filename="", mode="wb", fileobj=raw, compresslevel=9, mtime=0
            )
            write = zipped.write
        try:
            seq = {"/tf": 0, "/tf_static": 0}
            for counter, (topic, stamp, items) in enumerate(log._all()):
                stamp_ms = stamp // _NS_PER_MS
                entries = [_tf_entry(item, seq[topic], stamp_ms, slash) for item in items]
                seq[topic] += 1
                document = {
                    "_id": {"$oid": _object_id(host, counter, stamp_ms)},
                    "transforms": entries,
                    "__recorded": {"$date": stamp_ms},
                    "__topic": topic,
                    "__host": host,
                }
                line = json.dumps(document, separators=(",", ":"), allow_nan=False)
                write(line.encode("utf-8") + b"\n")
        finally:
            if zipped is not None:
                zipped.close()
    return target
