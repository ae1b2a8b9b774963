"""Files and folders written beside their target, then moved into place (os.replace)."""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO


@contextmanager
def _atomic(path: Path) -> Iterator[IO[bytes]]:
    """A binary stream that replaces ``path`` when the block ends without an error."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    temp = Path(tmp)
    try:
        with os.fdopen(fd, "wb") as stream:
            yield stream
            stream.flush()
            os.fsync(stream.fileno())
        _chmod_default(temp)
        temp.replace(path)
    except BaseException:
        temp.unlink(missing_ok=True)
        raise


def _chmod_default(path: Path) -> None:
    # mkstemp creates 0600; give the file the mode a plain open() would have.
    umask = os.umask(0)
    os.umask(umask)
    path.chmod(0o666 & ~umask)


def _replace_tree(built: Path, target: Path) -> None:
    """Move ``built`` (a file or folder) to ``target``, replacing what is there."""
    if target.is_dir() and not target.is_symlink():
        old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old.", dir=target.parent))
        target.replace(old / target.name)
        try:
            built.replace(target)
        except BaseException:
            (old / target.name).replace(target)
            raise
        finally:
            shutil.rmtree(old, ignore_errors=True)
    else:
        built.replace(target)
