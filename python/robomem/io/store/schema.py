"""What a part file holds: the format's name and version, the Arrow schema (the
promoted columns, those ``where`` can match) and the most rows a row group holds.
"""

from __future__ import annotations

import pyarrow as pa

STORE_FORMAT = "robomem-episode-store"
"""The ``format`` entry of the manifest."""

STORE_VERSION = 1
"""The ``version`` entry of the manifest this module writes and the newest it reads."""

_STRING_PROMOTED = ("task_id", "task_type", "context", "outcome")
_FLOAT_PROMOTED = ("start", "end")

WHERE_COLUMNS = ("episode_id", "frame", "reference", *_STRING_PROMOTED)
"""Columns that the ``where`` argument of :func:`read_episodes` can match."""


def _points_type(width: int) -> pa.DataType:
    return pa.list_(pa.field("element", pa.list_(pa.field("element", pa.float64()), width)))


SCHEMA: pa.Schema = pa.schema(
    [
        pa.field("episode_id", pa.string(), nullable=False),
        pa.field("frame", pa.string(), nullable=False),
        pa.field("reference", pa.string(), nullable=False),
        pa.field("times", pa.list_(pa.field("element", pa.float64())), nullable=False),
        pa.field("positions", _points_type(3), nullable=False),
        pa.field("orientations", _points_type(4), nullable=True),
        pa.field("meta_json", pa.string(), nullable=False),
        *(pa.field(name, pa.string(), nullable=True) for name in _STRING_PROMOTED),
        *(pa.field(name, pa.float64(), nullable=True) for name in _FLOAT_PROMOTED),
    ],
    metadata={b"robomem.format": STORE_FORMAT.encode(), b"robomem.version": b"1"},
)

_STRING_COLUMNS = ["episode_id", "frame", "reference", "meta_json", *_STRING_PROMOTED]


MAX_GROUP_ROWS = 1 << 20
"""The most rows (episodes) a part's row group holds: what the writer puts in one at most,
and what the reader takes (pyarrow's own default)."""
