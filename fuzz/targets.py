"""The fuzz targets: each reads the fuzzer's bytes as a file a user hands robomem.

Robomem's own errors (:class:`robomem.errors.RobomemError`) are the expected answer to
bad input and are swallowed; anything else escapes, and is a finding. Run under atheris
by ``fuzz/readers.py``; replayed on the findings kept in ``tests/fuzz-findings`` by
``tests/test_fuzz_findings.py``.
"""

from __future__ import annotations

import contextlib
import tempfile
from collections.abc import Callable
from pathlib import Path

from robomem.errors import RobomemError
from robomem.io.bags import read_bag_tf
from robomem.io.datasets import read_libras, read_ts
from robomem.io.knowrob import read_tasks
from robomem.io.sightings import read_sightings
from robomem.io.store import MANIFEST_NAME, read_episodes, write_episodes
from robomem.io.tfjson import read_tfjson
from robomem.kb import MotionKB
from robomem.plan.scene import Scene

WORK = Path(tempfile.mkdtemp(prefix="robomem-fuzz-"))


def _file(name: str, data: bytes) -> Path:
    path = WORK / name
    path.write_bytes(data)
    return path


def owl(data: bytes) -> None:
    path = _file("cram_log.owl", data)
    for on_error in ("raise", "skip"):
        for strict in (False, True):
            with contextlib.suppress(RobomemError):
                read_tasks(path, on_error=on_error, strict=strict)
        with contextlib.suppress(RobomemError):
            read_sightings(path, on_error=on_error)


def tfjson(data: bytes) -> None:
    path = _file("tf.json", data)
    for on_error in ("raise", "skip"):
        with contextlib.suppress(RobomemError):
            read_tfjson(path, on_error=on_error)


def ts(data: bytes) -> None:
    with contextlib.suppress(RobomemError):
        read_ts(_file("data.ts", data))


def libras(data: bytes) -> None:
    path = _file("movement_libras.data", data)
    for on_error in ("raise", "skip"):
        with contextlib.suppress(RobomemError):
            read_libras(path, on_error=on_error)


def bag(data: bytes) -> None:
    # The first byte picks the container the rest is read as.
    kind = data[:1]
    name = {b"1": "motion.mcap", b"2": "motion.db3"}.get(kind, "motion.bag")
    path = _file(name, data[1:])
    for on_error in ("raise", "skip"):
        with contextlib.suppress(RobomemError):
            read_bag_tf(path, on_error=on_error)


_KB = WORK / "kb.sqlite"


def kb_json(data: bytes) -> None:
    path = _file("export.json", data)
    with MotionKB(_KB) as kb:
        with contextlib.suppress(RobomemError):
            kb.import_json(path)
        for motion in kb.list():  # what was imported must read back
            kb.get(motion.id)
            kb.delete(motion.id)


_STORE = WORK / "store"
_PART = "part-20260101T000000.000000000Z-00000000.parquet"


def store(data: bytes) -> None:
    if not (_STORE / MANIFEST_NAME).exists():
        write_episodes(_STORE, [])
    (_STORE / _PART).write_bytes(data)
    with contextlib.suppress(RobomemError):
        read_episodes(_STORE)


def scene(data: bytes) -> None:
    name = "scene.yaml" if data[:1] != b"{" else "scene.json"
    with contextlib.suppress(RobomemError):
        Scene.from_file(_file(name, data))


TARGETS: dict[str, Callable[[bytes], None]] = {
    "owl": owl,
    "tfjson": tfjson,
    "ts": ts,
    "libras": libras,
    "bag": bag,
    "kb_json": kb_json,
    "store": store,
    "scene": scene,
}
