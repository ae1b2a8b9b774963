"""Transforms from ROS bags (ROS 1 ``.bag``, ROS 2 sqlite3 and MCAP), read without ROS.

The bags are read with `rosbags <https://gitlab.com/ternaris/rosbags>`_. Each
``geometry_msgs/TransformStamped`` inside a ``tf2_msgs/msg/TFMessage`` (or the ROS 1
``tf/tfMessage``, which has the same layout) becomes one row of a
:class:`~robomem._core.TransformRecords`:

- the stamp is the transform's **header stamp**, ``sec * 10**9 + nanosec`` integer
  nanoseconds: the time the transform holds at. The time the recorder received the
  message is never used; it can be far off the header stamps (simulated time, replays);
- ``parent`` is ``header.frame_id`` and ``child`` is ``child_frame_id``, unchanged (the core
  strips a leading ``'/'``);
- a row is static when its topic's last name component is ``tf_static`` (``/tf_static``,
  ``/robot1/tf_static``); every connection of such a topic contributes, so transforms
  latched by several publishers are merged;
- the location of a row is ``"message K on TOPIC"``, where K counts the messages of that
  topic from 0 in the order the bag yields them (log time), followed by
  ``", transform J"`` (J from 0) when the message holds more than one transform.

The container is recognised by its content, never by its name:

=========================  =====================================================
``#ROSBAG V2.0``           a ROS 1 bag file
``\\x89MCAP0\\r\\n``           a single MCAP storage file (ROS 2 profile)
``SQLite format 3\\0``      a single ROS 2 sqlite3 storage file (``.db3``)
a folder + metadata.yaml   a ROS 2 bag folder (sqlite3 or MCAP storage)
=========================  =====================================================
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable, Collection, Iterator, Sequence
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Protocol

import numpy as np
from rosbags.interfaces import Connection, MessageDefinitionFormat
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

from robomem._core import TransformRecords
from robomem._skips import SkipCounter, check_on_error
from robomem.errors import FormatError, InputError, RecordError, RobomemError, SourceNotFoundError

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = [
    "TF_MESSAGE_TYPES",
    "BagFormat",
    "UnpackLimitError",
    "bag_topics",
    "check_unpacked_size",
    "detect_bag_format",
    "read_bag_tf",
]

BagFormat = Literal["rosbag1", "rosbag2", "mcap", "sqlite3"]
"""The containers :func:`read_bag_tf` reads: a ROS 1 bag, a ROS 2 bag folder, or one
ROS 2 storage file (MCAP or sqlite3)."""

TF_MESSAGE_TYPES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")
"""Message types read as transforms (rosbags' ROS 2 style names)."""

_MAGIC: tuple[tuple[bytes, BagFormat], ...] = (
    (b"#ROSBAG V2.0\n", "rosbag1"),
    (b"\x89MCAP0\r\n", "mcap"),
    (b"SQLite format 3\x00", "sqlite3"),
)
_EXPECTED = (
    "a ROS 1 bag (starting '#ROSBAG V2.0'), an MCAP file, a ROS 2 sqlite3 file (.db3), "
    "or a ROS 2 bag folder with metadata.yaml"
)
_TF_DEFINITION = "geometry_msgs/TransformStamped[] transforms"


class _BagReader(Protocol):
    """What robomem uses of rosbags' readers (rosbag1, rosbag2 and its storage readers)."""

    @property
    def connections(self) -> list[Connection]: ...

    def open(self) -> None: ...

    def close(self) -> None: ...

    def messages(
        self, connections: Collection[Connection], /
    ) -> Iterator[tuple[Connection, int, bytes]]: ...


def _sniff(path: Path) -> BagFormat | None:
    with path.open("rb") as stream:
        head = stream.read(16)
    for magic, kind in _MAGIC:
        if head.startswith(magic):
            return kind
    return None


def detect_bag_format(path: str | PathLike[str]) -> tuple[BagFormat, Path]:
    """Recognise a bag's container from its content.

    Parameters
    ----------
    path : str or path-like
        A ROS 1 bag file, a ROS 2 bag folder, or one ROS 2 storage file (MCAP or
        sqlite3). A folder without ``metadata.yaml`` holding exactly one MCAP or
        sqlite3 file is read as that file.

    Returns
    -------
    kind : {"rosbag1", "rosbag2", "mcap", "sqlite3"}
        The container.
    storage : Path
        The file or folder to open.

    Raises
    ------
    SourceNotFoundError
        ``path`` does not exist.
    FormatError
        ``path`` is none of the above.
    """
    source = Path(path)
    if not source.exists():
        raise SourceNotFoundError(f"no such bag; expected {_EXPECTED}", source=str(source))
    try:
        if source.is_dir():
            if (source / "metadata.yaml").is_file():
                return "rosbag2", source
            found = [
                (kind, child)
                for child in sorted(source.iterdir())
                if child.is_file() and (kind := _sniff(child)) in ("mcap", "sqlite3")
            ]
            if len(found) == 1:
                return found[0]
            what = "no" if not found else f"{len(found)}"
            raise FormatError(
                f"folder has no metadata.yaml and {what} MCAP or sqlite3 storage files; "
                f"expected {_EXPECTED}",
                source=str(source),
            )
        kind = _sniff(source)
    except OSError as err:
        raise InputError(f"cannot read: {err.strerror or err}", source=str(source)) from err
    if kind is None:
        with source.open("rb") as stream:
            head = stream.read(16)
        hint = " (a ROS 1 bag of an unsupported version)" if head.startswith(b"#ROSBAG") else ""
        raise FormatError(
            f"not a bag{hint}: begins with {head[:12]!r}; expected {_EXPECTED}",
            source=str(source),
        )
    return kind, source


class UnpackLimitError(InputError):
    """A bag's compressed chunks unpack to more than the limit given."""


def _unpacked(decompressor: Any, data: bytes, room: int) -> int:
    """Bytes ``data`` unpacks to, counted 1 MiB at a time, stopping past ``room``."""
    total = len(decompressor.decompress(data, 1 << 20))
    while total <= room and not decompressor.eof and not decompressor.needs_input:
        total += len(decompressor.decompress(b"", 1 << 20))
    return total


def _decompressor(compression: str, source: str, where: str) -> Any:
    if compression == "bz2":
        import bz2

        return bz2.BZ2Decompressor()
    if compression == "lz4":
        import lz4.frame  # type: ignore[import-untyped]

        return lz4.frame.LZ4FrameDecompressor()
    if compression == "zstd":
        try:
            from compression import zstd  # type: ignore[import-not-found]
        except ImportError:
            from backports import zstd
        return zstd.ZstdDecompressor()
    raise FormatError(f"{where}: unknown compression {compression!r}", source=source)


def _rosbag1_chunks(data: memoryview, source: str) -> Iterator[tuple[str, str, memoryview]]:
    """(where, compression, bytes) of each chunk record of a ROS 1 bag (format 2.0)."""
    at = len(b"#ROSBAG V2.0\n")
    while at < len(data):
        where = f"record at byte {at}"
        if at + 4 > len(data):
            raise FormatError(f"{where}: truncated header length", source=source)
        header_len = int.from_bytes(data[at : at + 4], "little")
        header = data[at + 4 : at + 4 + header_len]
        body_at = at + 4 + header_len
        if len(header) < header_len or body_at + 4 > len(data):
            raise FormatError(f"{where}: truncated header", source=source)
        body_len = int.from_bytes(data[body_at : body_at + 4], "little")
        body = data[body_at + 4 : body_at + 4 + body_len]
        if len(body) < body_len:
            raise FormatError(f"{where}: truncated data ({body_len} bytes declared)", source=source)
        fields: dict[bytes, bytes] = {}
        k = 0
        while k + 4 <= len(header):
            n = int.from_bytes(header[k : k + 4], "little")
            name, _, value = bytes(header[k + 4 : k + 4 + n]).partition(b"=")
            fields[name] = value
            k += 4 + n
        if fields.get(b"op") == b"\x05":
            compression = fields.get(b"compression", b"none").decode("ascii", "replace")
            yield where, compression, body
        at = body_at + 4 + body_len


def _mcap_chunks(data: memoryview, source: str) -> Iterator[tuple[str, str, memoryview]]:
    """(where, compression, bytes) of each chunk record of an MCAP file."""
    at = 8  # the magic
    end = len(data) - 8  # the closing magic
    while at < end:
        where = f"record at byte {at}"
        if at + 9 > len(data):
            raise FormatError(f"{where}: truncated record header", source=source)
        opcode = data[at]
        length = int.from_bytes(data[at + 1 : at + 9], "little")
        content = data[at + 9 : at + 9 + length]
        if len(content) < length:
            raise FormatError(f"{where}: truncated ({length} bytes declared)", source=source)
        if opcode == 0x02:  # the footer: nothing after it but the magic
            return
        if opcode == 0x06:  # a chunk: times, sizes, crc, compression, records
            if length < 32:
                raise FormatError(f"{where}: a chunk of {length} bytes", source=source)
            n = int.from_bytes(content[28:32], "little")
            compression = bytes(content[32 : 32 + n]).decode("ascii", "replace")
            size_at = 32 + n
            size = int.from_bytes(content[size_at : size_at + 8], "little")
            records = content[size_at + 8 : size_at + 8 + size]
            if len(records) < size:
                raise FormatError(f"{where}: a truncated chunk", source=source)
            yield where, compression or "none", records
        at += 9 + length


def check_unpacked_size(path: str | PathLike[str], limit: int) -> int:
    """How many bytes a ROS 1 bag's or an MCAP file's chunks unpack to, at most ``limit``.

    Every compressed chunk (bz2 or lz4 in a ROS 1 bag; lz4 or zstd in MCAP) is unpacked
    here a MiB at a time and counted, its output thrown away, so that a bag built as a
    decompression bomb is refused before a reader unpacks it whole into memory (the
    sizes the chunks declare are not trusted). Other files (sqlite3, which rosbags reads
    uncompressed, or anything else) are 0.

    Raises
    ------
    UnpackLimitError
        The chunks unpack to more than ``limit`` bytes (named: which record).
    FormatError
        The records' lengths run past the file's end, a chunk's compression is unknown,
        or its data is not valid in its compression.
    """
    source = Path(path)
    kind = _sniff(source) if source.is_file() else None
    if kind not in ("rosbag1", "mcap"):
        return 0
    data = memoryview(source.read_bytes())
    chunks = (
        _rosbag1_chunks(data, str(source)) if kind == "rosbag1" else _mcap_chunks(data, str(source))
    )
    total = 0
    for where, compression, body in chunks:
        if compression == "none":
            total += len(body)
        else:
            decompressor = _decompressor(compression, str(source), where)
            try:
                total += _unpacked(decompressor, bytes(body), limit - total)
            except Exception as exc:  # each codec has its own error (OSError, ZstdError, ...)
                raise FormatError(
                    f"{where}: not valid {compression} data ({exc})", source=str(source)
                ) from None
        if total > limit:
            raise UnpackLimitError(
                f"{where}: the chunks unpack to more than the limit of {limit} bytes",
                source=str(source),
            )
    return total


def _check_sqlite_size(path: Path) -> None:
    """Raise FormatError when a sqlite file is shorter than its header says.

    rosbags opens sqlite files as immutable, and SQLite then reads the missing pages of a
    truncated file as zeros: the messages come out garbled instead of failing. The header
    holds the page size (bytes 16-17, 1 meaning 65536) and the page count (bytes 28-31,
    valid when the change counter at 24-27 equals the one at 92-95).
    """
    with path.open("rb") as stream:
        header = stream.read(100)
    if len(header) < 100:
        raise FormatError("truncated sqlite3 file: shorter than its header", source=str(path))
    page_size = int.from_bytes(header[16:18], "big")
    page_size = 65536 if page_size == 1 else page_size
    pages = int.from_bytes(header[28:32], "big")
    if pages and header[24:28] == header[92:96] and path.stat().st_size < page_size * pages:
        raise FormatError(
            f"truncated sqlite3 file: {path.stat().st_size} bytes, "
            f"its header promises {pages} pages of {page_size} bytes",
            source=str(path),
        )


def _open_reader(kind: BagFormat, storage: Path) -> _BagReader:
    # Single storage files go straight to rosbags' storage readers: rosbag2.Reader would
    # pick the storage by file suffix, and the suffix is not to be trusted.
    if kind == "rosbag1":
        from rosbags.rosbag1 import Reader as Reader1

        return Reader1(storage)
    if kind == "rosbag2":
        from rosbags.rosbag2 import Reader as Reader2

        for child in sorted(storage.iterdir()):
            if child.is_file() and _sniff(child) == "sqlite3":
                _check_sqlite_size(child)
        return Reader2(storage)
    if kind == "mcap":
        from rosbags.rosbag2.storage_mcap import McapReader

        return McapReader(storage)
    from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader

    _check_sqlite_size(storage)
    return Sqlite3Reader(storage)


# The fields read of each type of a TFMessage, checked against the standard definition
# (rosbags' ROS 2 Humble store; ROS 1 Noetic's is the same for these, less Header.seq).
_READ_FIELDS = {
    "tf2_msgs/msg/TFMessage": ("transforms",),
    "geometry_msgs/msg/TransformStamped": ("header", "child_frame_id", "transform"),
    "std_msgs/msg/Header": ("stamp", "frame_id"),
    "builtin_interfaces/msg/Time": ("sec", "nanosec"),
    "geometry_msgs/msg/Transform": ("translation", "rotation"),
    "geometry_msgs/msg/Vector3": ("x", "y", "z"),
    "geometry_msgs/msg/Quaternion": ("x", "y", "z", "w"),
}


@functools.lru_cache(maxsize=1)
def _standard_fields() -> dict[str, dict[str, Any]]:
    fielddefs = get_typestore(Stores.ROS2_HUMBLE).fielddefs
    return {name: dict(fielddefs[name][1]) for name in _READ_FIELDS}


def _nonstandard(store: Typestore, msgtype: str) -> str | None:
    """Where ``store``'s ``msgtype`` differs from tf2_msgs/TFMessage in a field read, or None.

    A bag carries its own definitions, and nothing makes them the standard ones: a field
    missing, renamed or of another type would give rows of garbage or fail mid-message.
    Extra fields (ROS 1's ``Header.seq``) are fine.
    """
    standard = _standard_fields()
    for typename, names in _READ_FIELDS.items():
        own_name = msgtype if typename == TF_MESSAGE_TYPES[0] else typename
        own = store.fielddefs.get(own_name)
        if own is None:
            return f"it has no definition of {own_name}"
        fields = dict(own[1])
        for name in names:
            if name not in fields:
                return f"{own_name} has no field {name}"
            if fields[name] != standard[typename][name]:
                return f"{own_name}.{name} is not of the standard type"
    return None


@functools.lru_cache(maxsize=32)
def _typestore_for(
    msgtype: str, definition_format: MessageDefinitionFormat, definition: str, ros1: bool
) -> tuple[Typestore, str | None]:
    """A typestore that can deserialise ``msgtype``, built from the bag's definition, and
    how the definition differs from the standard one (:func:`_nonstandard`).

    Cached: generating the (de)serialisers is the dearest part of reading a small bag, and
    the bags of one robot share their definitions. The stores are never changed after.
    """
    if definition_format == MessageDefinitionFormat.MSG:
        types = get_types_from_msg(definition, msgtype)
    elif definition_format == MessageDefinitionFormat.IDL:
        types = {}
        separator = "=" * 80 + "\n"
        if definition.startswith(f"{separator}IDL: "):
            for part in definition.split(separator)[1:]:
                types.update(get_types_from_idl(part.split("\n", 1)[1]))
        else:
            types.update(get_types_from_idl(definition))
    else:
        # The bag lacks the definition (ROS 2 sqlite3 bags before Iron): the standard one
        # from rosbags' stores; TFMessage has not changed across distributions.
        store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
        if msgtype not in store.fielddefs:
            store.register(get_types_from_msg(_TF_DEFINITION, msgtype))
        return store, _nonstandard(store, msgtype)
    store = get_typestore(Stores.EMPTY)
    store.register(types)
    return store, _nonstandard(store, msgtype)


class _Columns:
    """Transform rows collected as flat Python lists, turned into arrays once."""

    def __init__(self) -> None:
        self.stamps: list[int] = []
        self.parents: list[str] = []
        self.children: list[str] = []
        self.values: list[float] = []
        self.static: list[bool] = []
        self.locations: list[str] = []

    def add_message(self, message: Any, static: bool, location: str) -> None:
        """Add a decoded TFMessage's transforms; its type has the standard fields
        (checked once per connection by :func:`_nonstandard`)."""
        transforms = message.transforms
        several = len(transforms) > 1
        stamps, values = self.stamps, self.values
        parents, children = self.parents, self.children
        locations = self.locations
        for index, item in enumerate(transforms):
            header = item.header
            stamp = header.stamp
            stamps.append(stamp.sec * 1_000_000_000 + stamp.nanosec)
            parents.append(header.frame_id)
            children.append(item.child_frame_id)
            transform = item.transform
            t = transform.translation
            q = transform.rotation
            values.extend((t.x, t.y, t.z, q.x, q.y, q.z, q.w))
            locations.append(f"{location}, transform {index}" if several else location)
        self.static.extend([static] * len(transforms))

    def records(
        self, source: str, on_error: str, skipped: dict[str, tuple[int, str]]
    ) -> TransformRecords:
        values = np.array(self.values, dtype=np.float64).reshape(-1, 7)
        return TransformRecords(
            source,
            np.array(self.stamps, dtype=np.int64),
            self.parents,
            self.children,
            np.ascontiguousarray(values[:, :3]),
            np.ascontiguousarray(values[:, 3:]),
            np.array(self.static, dtype=np.bool_),
            self.locations,
            on_error=on_error,
            skipped=skipped,
        )


def bag_topics(path: str | PathLike[str]) -> list[tuple[str, str, int]]:
    """Every topic of a bag, from its index: ``(topic, message type, message count)``.

    Parameters
    ----------
    path : str or path-like
        A bag, as :func:`read_bag_tf` takes it.

    Returns
    -------
    list of (str, str, int)
        Sorted by topic, then type; the connections of one topic and type summed.

    Raises
    ------
    SourceNotFoundError, FormatError
        As :func:`detect_bag_format`; or the bag cannot be opened.
    """
    kind, storage = detect_bag_format(path)
    source = str(path)
    try:
        reader = _open_reader(kind, storage)
        reader.open()
    except RobomemError:
        raise
    except Exception as err:
        raise _bag_error(err, source) from err
    try:
        counts: dict[tuple[str, str], int] = {}
        for connection in reader.connections:
            key = (connection.topic, connection.msgtype)
            counts[key] = counts.get(key, 0) + int(connection.msgcount)
    finally:
        with contextlib.suppress(Exception):
            reader.close()
    return [(topic, msgtype, n) for (topic, msgtype), n in sorted(counts.items())]


def _is_static_topic(topic: str) -> bool:
    return topic.rstrip("/").rsplit("/", 1)[-1] == "tf_static"


def _bag_error(err: Exception, source: str) -> InputError:
    if isinstance(err, PermissionError):
        return InputError(f"cannot read: {err.strerror or err}", source=source)
    text = str(err) or type(err).__name__
    return FormatError(f"corrupt or unreadable bag ({text})", source=source)


def read_bag_tf(
    path: str | PathLike[str],
    *,
    topics: Sequence[str] = ("/tf", "/tf_static"),
    on_error: str = "raise",
) -> TransformRecords:
    """Read the transforms recorded on the tf topics of a ROS bag.

    Parameters
    ----------
    path : str or path-like
        A ROS 1 bag file, a ROS 2 bag folder (sqlite3 or MCAP storage), or one ROS 2
        storage file (``.mcap`` or ``.db3``). The container is recognised by content,
        so the name does not matter.
    topics : sequence of str, default ("/tf", "/tf_static")
        The topics to read. Rows from a topic whose last name component is
        ``tf_static`` are static.
    on_error : {"raise", "skip"}, default "raise"
        What to do with an invalid transform (non-finite value, non-unit quaternion,
        bad frame name; judged by the core) or an invalid message (of another type than
        ``tf2_msgs/msg/TFMessage``, or undecodable): raise :class:`RecordError`, or skip
        it. Skipped transforms and skipped whole messages are counted in the
        result's ``skipped``.

    Returns
    -------
    TransformRecords
        One row per transform, in the bag's message order; stamps are the header stamps
        in integer nanoseconds. The source is ``str(path)``.

    Raises
    ------
    SourceNotFoundError
        ``path`` does not exist.
    FormatError
        ``path`` is not a bag, or the bag is corrupt (e.g. truncated).
    InputError
        The bag has none of ``topics``; the message lists the topics it has.
    RecordError
        An invalid transform or message, with ``on_error="raise"``; its location names
        the message (see the module docstring).

    Examples
    --------
    >>> from robomem.io.bags import read_bag_tf
    >>> records = read_bag_tf("tf_example.bag")  # doctest: +SKIP
    >>> len(records), records.stamps[:1]  # doctest: +SKIP
    (518, array([1714740908048476938]))
    """
    check_on_error(on_error)
    wanted = set(topics)
    if not wanted:
        raise InputError("no topics to read: topics is empty", source=str(path))
    kind, storage = detect_bag_format(path)
    source = str(path)
    ros1 = kind == "rosbag1"
    columns = _Columns()
    skips = SkipCounter()
    try:
        reader = _open_reader(kind, storage)
        reader.open()
    except RobomemError:
        raise
    except Exception as err:
        raise _bag_error(err, source) from err
    try:
        connections = [c for c in reader.connections if c.topic in wanted]
        if not connections:
            have = sorted({f"{c.topic} ({c.msgtype})" for c in reader.connections})
            raise InputError(
                f"the bag has none of the topics {', '.join(sorted(wanted))}; "
                f"it has: {', '.join(have) or 'no topics'}",
                source=source,
            )
        decoders: dict[int, Callable[[bytes, str], object]] = {}
        nonstandard: dict[int, str] = {}
        for connection in connections:
            if connection.msgtype in TF_MESSAGE_TYPES:
                try:
                    store, differs = _typestore_for(
                        connection.msgtype, connection.msgdef.format, connection.msgdef.data, ros1
                    )
                except Exception as err:
                    raise FormatError(
                        f"cannot use the message definition of {connection.msgtype} on "
                        f"{connection.topic}: {err}",
                        source=source,
                    ) from err
                if differs is not None:
                    nonstandard[connection.id] = differs
                    continue
                decoders[connection.id] = store.deserialize_ros1 if ros1 else store.deserialize_cdr
        counts = dict.fromkeys(wanted, 0)
        static_topics = {topic: _is_static_topic(topic) for topic in wanted}
        messages = reader.messages(connections)
        while True:
            try:
                connection, _, raw = next(messages)
            except StopIteration:
                break
            except Exception as err:
                raise _bag_error(err, source) from err
            topic = connection.topic
            location = f"message {counts[topic]} on {topic}"
            counts[topic] += 1
            decoder = decoders.get(connection.id)
            if decoder is None and connection.id in nonstandard:
                if on_error == "raise":
                    raise RecordError(
                        f"a {connection.msgtype} without the fields of the standard "
                        f"definition ({nonstandard[connection.id]}); this bag defines the "
                        "type its own way",
                        source=source,
                        location=location,
                    )
                skips.add("message not of the standard TFMessage fields", f"{source}, {location}")
                continue
            if decoder is None:
                reason = f"message not a {TF_MESSAGE_TYPES[0]}"
                if on_error == "raise":
                    raise RecordError(
                        f"expected {TF_MESSAGE_TYPES[0]} on a tf topic, got {connection.msgtype}",
                        source=source,
                        location=location,
                    )
                skips.add(reason, f"{source}, {location}")
                continue
            try:
                message = decoder(raw, connection.msgtype)
            except Exception as err:
                if on_error == "raise":
                    raise RecordError(
                        f"cannot decode {connection.msgtype}: {err}",
                        source=source,
                        location=location,
                    ) from err
                skips.add("undecodable message", f"{source}, {location}")
                continue
            columns.add_message(message, static_topics[topic], location)
    finally:
        with contextlib.suppress(Exception):  # a failed close must not hide the first error
            reader.close()
    return columns.records(source, on_error, skips.as_dict())
