"""The store's folder: files written atomically, the part files' names and order, the
manifest, what a writer leaves there (foreign files refused), opened for writing or
reading.
"""

from __future__ import annotations

import calendar
import json
import os
import re
import time
import uuid
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from robomem.errors import FormatError, SourceNotFoundError, StoreError
from robomem.io.store.schema import SCHEMA, STORE_FORMAT, STORE_VERSION

MANIFEST_NAME = "_robomem_store.json"
"""The manifest's file name inside a store folder."""

LOCK_NAME = ".lock"
"""The file inside a store folder that writers lock (module docstring)."""

# Names sort in write order: the timestamp has fixed width, nanosecond resolution.
_PART_RE = re.compile(r"^part-(\d{8}T\d{6})\.(\d{9})Z-([0-9a-f]{8})\.parquet$")


def _fsync_dir(folder: Path) -> None:
    """Make a rename inside ``folder`` durable (POSIX only; Windows has no such call)."""
    if os.name == "nt":
        return
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    except OSError:  # some filesystems refuse fsync on a directory
        pass
    finally:
        os.close(fd)


def _atomic_write(folder: Path, name: str, write: Callable[[Any], None]) -> Path:
    """Write ``folder/name`` through a hidden temp file, fsync and :func:`os.replace`."""
    final = folder / name
    temp = folder / f".{name}.{uuid.uuid4().hex[:8]}.tmp"
    try:
        with temp.open("xb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temp, final)  # noqa: PTH105  (the one call that must be atomic)
    except BaseException:
        temp.unlink(missing_ok=True)
        raise
    _fsync_dir(folder)
    return final


def _part_paths(folder: Path) -> list[Path]:
    return sorted(
        (entry for entry in folder.iterdir() if _PART_RE.match(entry.name)),
        key=lambda entry: entry.name,
    )


def _part_ns(name: str) -> int:
    """The UTC nanosecond timestamp in a part file name."""
    match = _PART_RE.match(name)
    if match is None:  # pragma: no cover - only called on matching names
        return 0
    seconds = calendar.timegm(time.strptime(match.group(1), "%Y%m%dT%H%M%S"))
    return seconds * 1_000_000_000 + int(match.group(2))


def _part_name(existing: Sequence[Path]) -> str:
    """A new part name that sorts after every existing part, even if the clock stepped back."""
    ns = time.time_ns()
    if existing:
        ns = max(ns, _part_ns(existing[-1].name) + 1)
    seconds, fraction = divmod(ns, 1_000_000_000)
    stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime(seconds))
    return f"part-{stamp}.{fraction:09d}Z-{uuid.uuid4().hex[:8]}.parquet"


def _read_manifest(folder: Path) -> dict[str, Any] | None:
    manifest = folder / MANIFEST_NAME
    if not manifest.is_file():
        return None
    try:
        content = json.loads(manifest.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FormatError(
            f"the store manifest cannot be read as JSON ({exc})", source=str(manifest)
        ) from exc
    if not isinstance(content, dict) or content.get("format") != STORE_FORMAT:
        raise StoreError(
            f"{manifest} is not a robomem episode store manifest (expected format {STORE_FORMAT!r})"
        )
    version = content.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise FormatError(
            f"the store version is {version!r}, expected a positive integer",
            source=str(manifest),
        )
    if version > STORE_VERSION:
        raise StoreError(
            f"{folder} is an episode store of version {version}, newer than this "
            f"robomem reads (version {STORE_VERSION}); upgrade robomem"
        )
    return content


def _write_manifest(folder: Path) -> None:
    content = {
        "format": STORE_FORMAT,
        "version": STORE_VERSION,
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "columns": {field.name: str(field.type) for field in SCHEMA},
    }
    data = (json.dumps(content, indent=2, sort_keys=True) + "\n").encode("utf-8")
    _atomic_write(folder, MANIFEST_NAME, lambda handle: handle.write(data))


def _open_store_for_writing(folder: Path) -> None:
    if folder.exists() and not folder.is_dir():
        raise StoreError(f"{folder} is not a folder; an episode store is a folder")
    if not folder.exists():
        folder.mkdir(parents=True, exist_ok=True)
    if _read_manifest(folder) is not None:
        return
    _refuse_foreign(folder)
    _write_manifest(folder)


def _ours(name: str) -> bool:
    """A file a writer makes in a store that is not yet one: the lock, temporary files."""
    return name == LOCK_NAME or (name.startswith(".") and name.endswith((".tmp", ".staged")))


def _refuse_foreign(folder: Path) -> None:
    """StoreError for a folder without a manifest that holds anything but our files."""
    if folder.is_dir() and any(not _ours(entry.name) for entry in folder.iterdir()):
        raise StoreError(
            f"{folder} is not empty and is not a robomem episode store (it has no "
            f"{MANIFEST_NAME}); refusing to write into it"
        )


def _open_store_for_reading(path: str | os.PathLike[str]) -> Path:
    folder = Path(path)
    if not folder.exists():
        raise SourceNotFoundError("no such episode store folder", source=str(folder))
    if not folder.is_dir():
        raise StoreError(f"{folder} is not a folder; an episode store is a folder")
    if _read_manifest(folder) is None:
        raise StoreError(f"{folder} is not a robomem episode store (it has no {MANIFEST_NAME})")
    return folder
