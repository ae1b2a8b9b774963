"""The store checked: :func:`check_store` (the manifest, every part's schema and meta,
no episode held twice) and :func:`list_parts`.
"""

from __future__ import annotations

import os
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from robomem.errors import FormatError
from robomem.io.store.encode import _Key
from robomem.io.store.folder import _open_store_for_reading, _part_paths
from robomem.io.store.parts import _stored_keys
from robomem.io.store.schema import SCHEMA


def check_store(path: str | os.PathLike[str]) -> list[str]:
    """The store's own consistency check: ``[]`` when it is sound, else one sentence a
    problem.

    It checks the manifest; that every part file reads as Parquet with the store's
    schema and meta that is JSON; and that no episode (its identity, module docstring)
    is held twice. What killed writers left behind (hidden temporary files, which
    readers ignore and the next writer removes) is not a problem.

    Raises
    ------
    SourceNotFoundError, StoreError
        ``path`` is no episode store at all.
    """
    folder = _open_store_for_reading(path)
    problems: list[str] = []
    where: dict[_Key, str] = {}
    for part in _part_paths(folder):
        try:
            schema = pq.read_schema(part)
        except (pa.ArrowException, OSError, ValueError) as exc:
            problems.append(f"{part}: cannot be read as Parquet ({exc})")
            continue
        if not schema.remove_metadata().equals(SCHEMA):
            problems.append(f"{part}: its schema is not the store's ({schema})")
            continue
        try:
            keys = _stored_keys(part)
        except FormatError as exc:
            problems.append(str(exc))
            continue
        for row, key in enumerate(keys):
            if key is None:
                continue
            if key in where:
                problems.append(
                    f"{part}, row {row}: episode {key[0]!r} is held twice (also in {where[key]})"
                )
            else:
                where[key] = f"{part.name}, row {row}"
    return problems


def list_parts(path: str | os.PathLike[str]) -> list[Path]:
    """The part files of a store, in write order.

    Raises
    ------
    SourceNotFoundError
        ``path`` does not exist.
    StoreError
        ``path`` is not a robomem episode store.
    """
    return _part_paths(_open_store_for_reading(path))
