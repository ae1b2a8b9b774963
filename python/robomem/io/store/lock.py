"""One writer at a time: the store's writer lock (``flock`` on ``.lock``), held by
:func:`writing`; what killed writers left removed once it is held.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections.abc import Iterator
from pathlib import Path

from robomem.errors import StoreBusyError, StoreError
from robomem.io.store.folder import (
    LOCK_NAME,
    _open_store_for_writing,
    _ours,
    _read_manifest,
    _refuse_foreign,
)

LOCK_TIMEOUT = 30.0
"""Seconds a writer waits for another to finish, by default."""

_held = threading.local()  # the folders this thread holds the writer lock of


def _lock(fd: int, folder: Path, timeout: float) -> None:
    import fcntl

    deadline = time.monotonic() + timeout
    while True:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return
        except BlockingIOError:
            if time.monotonic() >= deadline:
                raise StoreBusyError(
                    f"{folder} is busy: another process is writing it (waited {timeout:g} s "
                    f"for its lock, {folder / LOCK_NAME}); nothing was written"
                ) from None
            time.sleep(0.02)


def _remove_leftovers(folder: Path) -> None:
    """What killed writers left: hidden temporary and staged files (the lock is held, so
    no writer is using them)."""
    for entry in folder.iterdir():
        if entry.name != LOCK_NAME and _ours(entry.name):
            entry.unlink(missing_ok=True)


@contextlib.contextmanager
def writing(path: str | os.PathLike[str], *, timeout: float | None = None) -> Iterator[Path]:
    """Hold the writer lock of the episode store ``path`` (created when missing, as by
    :func:`write_episodes`) for the ``with`` block: no other writer writes it meanwhile
    (module docstring). Writes in the block by this thread do not wait for it again.

    Raises
    ------
    StoreBusyError
        Another writer held it for longer than ``timeout`` seconds (None:
        :data:`LOCK_TIMEOUT`).
    StoreError
        ``path`` is not a store folder, or the lock file cannot be opened.
    """
    folder = Path(path)
    wait = LOCK_TIMEOUT if timeout is None else float(timeout)
    held: set[str] = _held.__dict__.setdefault("folders", set())
    key = str(folder.absolute())
    if key in held:  # this thread holds it already (a write inside a locked block)
        yield folder
        return
    if folder.exists() and not folder.is_dir():
        raise StoreError(f"{folder} is not a folder; an episode store is a folder")
    try:
        if folder.is_dir() and _read_manifest(folder) is None:
            _refuse_foreign(folder)  # before any lock file is made in it
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(folder / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise StoreError(f"cannot lock the episode store {folder}: {exc}") from exc
    try:
        if os.name != "nt":
            _lock(fd, folder, wait)
        held.add(key)
        try:
            try:
                _open_store_for_writing(folder)
                _remove_leftovers(folder)
            except OSError as exc:
                raise StoreError(f"cannot write the episode store {folder}: {exc}") from exc
            yield folder
        finally:
            held.discard(key)
    finally:
        os.close(fd)  # releases the lock
