"""The ``tf.json`` reader: one mongoexport document of a /tf message a line.

The reading is done by the Rust core (``robomem._core.read_tfjson``); this module gives
it its documented Python face. Plain and gzip files are told apart by their first
bytes, not their names.
"""

from __future__ import annotations

from os import PathLike, fspath

from robomem._core import TransformRecords
from robomem._core import read_tfjson as _read_tfjson
from robomem._skips import check_on_error

__all__ = ["read_tfjson"]


def read_tfjson(path: str | PathLike[str], *, on_error: str = "raise") -> TransformRecords:
    """Read a tf.json motion log into transform records.

    Parameters
    ----------
    path : str or path-like
        The file, plain or gzip-compressed.
    on_error : {"raise", "skip"}
        ``"raise"`` stops at the first bad line or transform with an error naming the
        file and line; ``"skip"`` skips it and counts it in ``records.skipped``.

    Returns
    -------
    TransformRecords
        Columns of the transforms in file order: ``stamps`` (n,) int64 nanoseconds
        (header stamps), ``parents``, ``children``, ``translations`` (n, 3),
        ``rotations`` (n, 4) unit quaternions (x, y, z, w), ``is_static`` (n,).

    Raises
    ------
    SourceNotFoundError
        The file does not exist.
    FormatError
        Malformed JSON, or a truncated gzip stream.
    RecordError
        A message of another type, NaN or infinity, a quaternion far from unit norm.

    Examples
    --------
    >>> import gzip, pathlib, tempfile
    >>> line = ('{"transforms": [{"header": {"stamp": {"$date": 1396512489123}, '
    ...         '"frame_id": "/odom_combined"}, "child_frame_id": "/base_footprint", '
    ...         '"transform": {"translation": {"x": 1.0, "y": 2.0, "z": 0.0}, '
    ...         '"rotation": {"x": 0, "y": 0, "z": 0, "w": 1}}}], "__topic": "/tf"}')
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "tf.json.gz"
    >>> _ = path.write_bytes(gzip.compress(line.encode()))
    >>> records = read_tfjson(path)
    >>> len(records), records.parents, records.stamps[0]
    (1, ['odom_combined'], np.int64(1396512489123000000))
    """
    return _read_tfjson(fspath(path), on_error=check_on_error(on_error))
