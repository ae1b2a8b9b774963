"""One part file read: the identities of its rows, its columns checked against the
schema, its footer's row counts checked before anything is decoded.
"""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from robomem.errors import FormatError
from robomem.io.store.encode import _episode_key, _Key
from robomem.io.store.schema import MAX_GROUP_ROWS, SCHEMA


def _stored_keys(part: Path) -> list[_Key | None]:
    """The identity of each row of a part file, reading only the columns it needs."""
    try:
        with part.open("rb") as handle:
            parquet = pq.ParquetFile(handle)
            _check_row_counts(parquet.metadata, part)
            table = parquet.read(columns=["frame", "reference", "meta_json"])
        table.validate(full=True)
    except FormatError:
        raise
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise FormatError(
            f"cannot read the part file as Parquet ({exc})", source=str(part)
        ) from exc
    keys: list[_Key | None] = []
    columns = zip(
        table.column("frame").to_pylist(),
        table.column("reference").to_pylist(),
        table.column("meta_json").to_pylist(),
        strict=True,
    )
    for row, (frame, reference, text) in enumerate(columns):
        try:
            meta = json.loads(text) if isinstance(text, str) else None
        except json.JSONDecodeError as exc:
            raise FormatError(
                f"meta_json is not valid JSON ({exc})", source=str(part), location=f"row {row}"
            ) from exc
        if isinstance(meta, dict) and isinstance(frame, str) and isinstance(reference, str):
            keys.append(_episode_key(frame, reference, meta))
        else:
            keys.append(None)
    return keys


def _same_type(found: pa.DataType, expected: pa.DataType) -> bool:
    """Type equality that ignores the names of list items (writers differ there)."""
    if pa.types.is_list(expected):
        return pa.types.is_list(found) and _same_type(found.value_type, expected.value_type)
    if pa.types.is_fixed_size_list(expected):
        return (
            pa.types.is_fixed_size_list(found)
            and found.list_size == expected.list_size
            and _same_type(found.value_type, expected.value_type)
        )
    return bool(found == expected)


def _check_row_counts(meta: pq.FileMetaData, part: Path) -> None:
    """FormatError unless the footer's row counts agree and are within MAX_GROUP_ROWS.

    The reader allocates for the rows a row group claims before it decodes a page, so a
    part of a few kilobytes claiming 3e11 rows took all memory (a fuzzing finding:
    ``tests/fuzz-findings/store/part-claims-rows-it-lacks``). Only the row groups' counts
    are read: building a column chunk's metadata from a corrupt footer aborts the process
    in pyarrow 26 (``store/part-bad-level-histogram``), where reading reports an error.
    """
    total = 0
    for index in range(meta.num_row_groups):
        rows = meta.row_group(index).num_rows
        if not 0 <= rows <= MAX_GROUP_ROWS:
            raise FormatError(
                f"row group {index} claims {rows} rows; a part's row group holds at most "
                f"{MAX_GROUP_ROWS}",
                source=str(part),
            )
        total += rows
    if total != meta.num_rows:
        raise FormatError(
            f"the row groups claim {total} rows, the file's footer {meta.num_rows}",
            source=str(part),
        )


def _read_part(part: Path) -> pa.Table:
    try:
        with part.open("rb") as handle:
            parquet = pq.ParquetFile(handle)
            names = set(parquet.schema_arrow.names)
            for field in SCHEMA:
                if field.name not in names:
                    raise FormatError(
                        f"the part file has no column {field.name!r} (expected type {field.type})",
                        source=str(part),
                    )
                found = parquet.schema_arrow.field(field.name).type
                if not _same_type(found, field.type):
                    raise FormatError(
                        f"the column {field.name!r} has type {found}, expected {field.type}",
                        source=str(part),
                    )
            _check_row_counts(parquet.metadata, part)
            table = parquet.read(columns=SCHEMA.names)
            table.validate(full=True)  # Parquet does not check, e.g., that strings are UTF-8
    except FormatError:
        raise
    except (pa.ArrowException, OSError, ValueError) as exc:  # a corrupt file: also ValueError
        raise FormatError(
            f"cannot read the part file as Parquet ({exc})", source=str(part)
        ) from exc
    return table
