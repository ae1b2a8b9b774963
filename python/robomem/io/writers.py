"""Write simulated episodes as a CRAM/ROS robot logs them: tf.json, ROS bags, cram_log.owl.

The writers take plain values (the frozen dataclasses below) and know nothing of the
simulator. Each writes atomically (a temporary file, or folder, beside the target,
then :func:`os.replace`) and deterministically.

Motion (:class:`MotionLog`)
    A list of ``/tf`` messages ``(stamp_ns, transforms)`` in time order, and the static
    edges, published once on ``/tf_static`` at the first message's stamp. Stamps are
    integer nanoseconds since the epoch; every transform of a message holds at the
    message's stamp (its header stamp). A transform is ``T(parent ← child)``: a
    translation in metres and a unit quaternion ``(x, y, z, w)``. Per edge
    ``(parent, child)`` the stamps increase strictly.

``tf.json`` (:func:`write_tfjson`)
    What CRAM's mongodb logger exported: one mongoexport document a line, keys in the
    order ``_id`` (``{"$oid": 24 hex}``), ``transforms`` (each ``{"header": {"seq",
    "stamp": {"$date": ms}, "frame_id"}, "child_frame_id", "transform":
    {"translation": {x, y, z}, "rotation": {x, y, z, w}}}``), ``__recorded``
    (``{"$date": ms}``), ``__topic`` (``/tf`` or ``/tf_static``) and ``__host``. Frame
    names get old tf's leading ``/``. Floats are written with :func:`repr`, so they
    read back bit-exact; stamps must be whole milliseconds. Gzip output has
    ``mtime=0`` and no file name in its header.

ROS bags (:func:`write_bag`)
    ``tf2_msgs/msg/TFMessage`` messages of ``geometry_msgs/msg/TransformStamped``
    on ``/tf`` and ``/tf_static`` (a connection each), written with rosbags: a ROS 1
    bag file (``rosbag1``; ``/tf_static`` latched), or a ROS 2 bag folder (format
    version 8) with MCAP or sqlite3 storage (``/tf_static`` offered as
    ``transient_local``), or just that folder's storage file when the target is named
    ``*.mcap`` / ``*.db3``. Stamps are ``(sec, nanosec)`` of the integer nanoseconds,
    exact, and each message's log time is its header stamp.

``cram_log.owl`` (:func:`write_owl`)
    RDF/XML in the vocabulary and layout of CRAM's OWL exporter, in this order: the
    DOCTYPE with the ``owl``, ``xsd``, ``knowrob``, ``rdfs``, ``rdf`` and ``log``
    entities; property and class declarations; the events (tasks, parents before
    children) as ``owl:namedIndividual`` with ``rdf:type``, ``knowrob:taskContext``,
    ``knowrob:goalContext``, ``knowrob:startTime`` / ``endTime``, ``knowrob:subAction``
    (in order), ``knowrob:previousAction`` / ``nextAction`` between siblings,
    ``knowrob:objectActedOn``, ``knowrob:perceptionRequest`` /
    ``perceptionResult``, ``knowrob:eventFailure`` (on the raising task) and
    ``knowrob:caughtFailure`` (on the catching one); the perceived objects (typed, e.g.
    ``knowrob:Cup``, with a ``knowrob:designator`` for each perception of them: an object
    seen several times is one individual, in the order first seen, its designators in
    the order of the perceptions); the designators (``CRAMDesignator``;
    a perception result has ``knowrob:designatorObjectType``, ``knowrob:equationTime``
    and ``knowrob:eventOccursAt`` a pose); the poses (``RotationMatrix3D`` with
    ``knowrob:m00`` … ``knowrob:m33`` as ``xsd:double``, the row-major 4x4 matrix
    ``T(frame ← object)``, and ``knowrob:relativeTo`` the frame); the failures (typed by
    class, ``rdfs:label`` ``CRAM-PLAN-FAILURES:<UPPER-KEBAB>``, ``knowrob:startTime``);
    and the timepoints as ``owl:NamedIndividual`` (capital N, as the real logs) of type
    ``knowrob:TimePoint``, in time order. A time ``t`` seconds is named
    ``timepoint_<t>`` rounded to the millisecond: whole seconds as plain integers
    (``timepoint_1396512489``), else with the fraction and no trailing zeros
    (``timepoint_1396512489.12``).
"""

from __future__ import annotations

import gzip as gzip_module
import hashlib
import json
import math
import numbers
import operator
import os
import re
import shutil
import tempfile
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, Literal
from xml.sax.saxutils import escape

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = [
    "OWL_HEADER",
    "BagKind",
    "LoggedFailure",
    "LoggedTask",
    "MotionLog",
    "Perception",
    "TransformSample",
    "failure_label",
    "timepoint_name",
    "write_bag",
    "write_owl",
    "write_tfjson",
    "write_truth",
]

Vector3 = tuple[float, float, float]
Quaternion = tuple[float, float, float, float]
BagKind = Literal["mcap", "rosbag1", "sqlite3"]

_NS_PER_MS = 1_000_000
_NS_PER_S = 1_000_000_000
_UNIT_TOLERANCE = 1e-9
# ROS time is (int32 sec, uint32 nanosec).
_MAX_ROS_NS = (2**31) * _NS_PER_S
# Ids become URI fragments after "&log;" and local names of the reader: keep them NCNames.
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_.\-]*")


# --------------------------------------------------------------------------- motion


def _floats(values: Iterable[float], n: int, what: str, where: str) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: {what} must be {n} numbers") from None
    if len(out) != n:
        raise ValueError(f"{where}: {what} must have {n} values, got {len(out)}")
    if not all(math.isfinite(v) for v in out):
        raise ValueError(f"{where}: {what} {out!r} is not finite")
    return out


@dataclass(frozen=True, slots=True)
class TransformSample:
    """One transform ``T(parent ← child)``, as one entry of a tf message.

    Attributes
    ----------
    parent, child : str
        Frame names without a leading ``/`` (the tf.json writer adds it).
    translation : tuple of 3 float
        Metres: the child's origin in the parent frame.
    rotation : tuple of 4 float
        The unit quaternion ``(x, y, z, w)`` rotating child axes into the parent's.

    Raises
    ------
    ValueError
        On construction, if a frame name is empty, starts with ``/`` or equals the
        other, or a value is missing or not finite. (The unit norm is checked by
        :class:`MotionLog`, which knows the stamp.)
    """

    parent: str
    child: str
    translation: Vector3
    rotation: Quaternion

    def __post_init__(self) -> None:
        edge = self.edge
        for name in (self.parent, self.child):
            if not isinstance(name, str) or not name or name.startswith("/") or name.isspace():
                raise ValueError(
                    f"edge {edge}: frame names must be non-empty and without a leading '/', "
                    f"got {name!r}"
                )
        if self.parent == self.child:
            raise ValueError(f"edge {edge}: a frame cannot be its own parent")
        # Normalise lists, ints and numpy scalars to tuples of Python floats.
        where = f"edge {edge}"
        object.__setattr__(self, "translation", _floats(self.translation, 3, "translation", where))
        object.__setattr__(self, "rotation", _floats(self.rotation, 4, "rotation", where))

    @property
    def edge(self) -> str:
        """``"parent -> child"``, as error messages name the edge."""
        return f"{self.parent} -> {self.child}"


@dataclass(frozen=True, slots=True)
class MotionLog:
    """A motion log: static edges and /tf messages in time order.

    Attributes
    ----------
    static : tuple of TransformSample
        Published once on ``/tf_static``, at the first message's stamp.
    messages : tuple of (int, tuple of TransformSample)
        ``/tf`` messages ``(stamp_ns, transforms)``: integer nanoseconds since the epoch,
        non-decreasing from message to message.

    Raises
    ------
    ValueError
        On construction (see :meth:`check`).

    Examples
    --------
    >>> edge = TransformSample("map", "base", (1.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    >>> log = MotionLog(static=(), messages=((1_000_000_000, (edge,)),))
    >>> log.n_transforms
    1
    """

    static: tuple[TransformSample, ...]
    messages: tuple[tuple[int, tuple[TransformSample, ...]], ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "static", tuple(self.static))
        object.__setattr__(
            self,
            "messages",
            tuple((_stamp(stamp), tuple(items)) for stamp, items in self.messages),
        )
        self.check()

    @property
    def n_transforms(self) -> int:
        """How many transforms, static ones included."""
        return len(self.static) + sum(len(items) for _, items in self.messages)

    @property
    def static_stamp(self) -> int | None:
        """The stamp of the /tf_static message (the first /tf stamp), or None if empty."""
        return self.messages[0][0] if self.messages else None

    def check(self) -> None:
        """Validate the log.

        Raises
        ------
        ValueError
            Naming the edge and the stamp: a stamp that is not a non-negative integer,
            messages out of time order, an empty message, a stamp that does not increase
            strictly on its edge (a repeated edge in one message included), a
            quaternion whose norm is off 1 by more than 1e-9, a static edge given twice,
            or static edges without any message to take the stamp from.
        """
        for item in self.static:
            if not isinstance(item, TransformSample):
                raise ValueError(f"static: expected TransformSample, got {type(item).__name__}")
        if self.static and not self.messages:
            raise ValueError("static edges need at least one /tf message to take its stamp")
        last: dict[tuple[str, str], int] = {}
        previous = -1
        for stamp, items in self.messages:
            if isinstance(stamp, bool) or not isinstance(stamp, int) or stamp < 0:
                raise ValueError(f"message stamp {stamp!r}: expected a non-negative int of ns")
            if not items:
                raise ValueError(f"message at stamp {stamp} ns has no transforms")
            if stamp < previous:
                raise ValueError(
                    f"edge {items[0].edge} at stamp {stamp} ns: messages out of time order "
                    f"(the previous message is at {previous} ns)"
                )
            previous = stamp
            for item in items:
                if not isinstance(item, TransformSample):
                    raise ValueError(
                        f"message at stamp {stamp} ns: expected TransformSample, "
                        f"got {type(item).__name__}"
                    )
                key = (item.parent, item.child)
                before = last.get(key)
                if before is not None and stamp <= before:
                    raise ValueError(
                        f"edge {item.edge} at stamp {stamp} ns: stamps must increase strictly "
                        f"on an edge (previous {before} ns)"
                    )
                last[key] = stamp
                _check_unit(item, stamp)
        stamp0 = self.static_stamp
        seen: set[tuple[str, str]] = set()
        for item in self.static:
            key = (item.parent, item.child)
            if key in seen:
                raise ValueError(f"edge {item.edge} (static, stamp {stamp0} ns): given twice")
            seen.add(key)
            _check_unit(item, stamp0)

    def _all(self) -> Iterator[tuple[str, int, tuple[TransformSample, ...]]]:
        """(topic, stamp, transforms) in publishing order: /tf_static first."""
        if self.static and self.messages:
            yield "/tf_static", self.messages[0][0], self.static
        for stamp, items in self.messages:
            yield "/tf", stamp, items


def _stamp(stamp: Any) -> Any:
    """Integers of any kind (numpy's included) as int; anything else left for check()."""
    if isinstance(stamp, bool):
        return stamp
    try:
        return operator.index(stamp)
    except TypeError:
        return stamp


def _check_unit(item: TransformSample, stamp: int | None) -> None:
    norm = math.sqrt(math.fsum(v * v for v in item.rotation))
    if abs(norm - 1.0) > _UNIT_TOLERANCE:
        raise ValueError(
            f"edge {item.edge} at stamp {stamp} ns: rotation {item.rotation!r} is not a unit "
            f"quaternion (norm {norm!r})"
        )


# --------------------------------------------------------------------------- files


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


# --------------------------------------------------------------------------- tf.json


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


# --------------------------------------------------------------------------- bags


def _tf_typestore(ros1: bool) -> Typestore:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in store.types:
        store.register(
            get_types_from_msg(
                "geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"
            )
        )
    return store


class _TfEncoder:
    """Builds and serialises TFMessages with one typestore."""

    def __init__(self, store: Typestore, ros1: bool) -> None:
        types = store.types
        self._time = types["builtin_interfaces/msg/Time"]
        self._header = types["std_msgs/msg/Header"]
        self._vector = types["geometry_msgs/msg/Vector3"]
        self._quaternion = types["geometry_msgs/msg/Quaternion"]
        self._transform = types["geometry_msgs/msg/Transform"]
        self._stamped = types["geometry_msgs/msg/TransformStamped"]
        self._message = types["tf2_msgs/msg/TFMessage"]
        self._ros1 = ros1
        self._serialize = store.serialize_ros1 if ros1 else store.serialize_cdr

    def encode(self, stamp: int, items: Sequence[TransformSample], seq: int) -> bytes:
        time = self._time(sec=stamp // _NS_PER_S, nanosec=stamp % _NS_PER_S)
        transforms = []
        for item in items:
            if self._ros1:
                header = self._header(seq=seq, stamp=time, frame_id=item.parent)
            else:
                header = self._header(stamp=time, frame_id=item.parent)
            tx, ty, tz = item.translation
            qx, qy, qz, qw = item.rotation
            transform = self._transform(
                translation=self._vector(x=tx, y=ty, z=tz),
                rotation=self._quaternion(x=qx, y=qy, z=qz, w=qw),
            )
            transforms.append(
                self._stamped(header=header, child_frame_id=item.child, transform=transform)
            )
        message = self._message(transforms=transforms)
        return bytes(self._serialize(message, "tf2_msgs/msg/TFMessage"))


def _qos(static: bool) -> list[Any]:
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    unset = QosTime(0, 0)
    return [
        Qos(
            history=QosHistory.KEEP_LAST,
            depth=1 if static else 100,
            reliability=QosReliability.RELIABLE,
            durability=QosDurability.TRANSIENT_LOCAL if static else QosDurability.VOLATILE,
            deadline=unset,
            lifespan=unset,
            liveliness=QosLiveliness.AUTOMATIC,
            liveliness_lease_duration=unset,
            avoid_ros_namespace_conventions=False,
        )
    ]


def write_bag(path: str | os.PathLike[str], log: MotionLog, *, kind: BagKind) -> Path:
    """Write a motion log as a ROS bag of ``tf2_msgs/msg/TFMessage`` on /tf and /tf_static.

    Parameters
    ----------
    path : str or path-like
        For ``kind="rosbag1"`` the bag file. For ``"mcap"`` and ``"sqlite3"``: a path
        ending in ``.mcap`` (``.db3``) gets one storage file (what ``ros2 bag`` keeps
        inside its folder, without ``metadata.yaml``); any other path gets the ROS 2
        bag folder (``metadata.yaml`` and ``<name>.mcap`` or ``<name>.db3`` inside).
        Replaced atomically if it exists.
    log : MotionLog
        The motion. Nanosecond stamps are kept exactly.
    kind : {"mcap", "rosbag1", "sqlite3"}
        The container.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ValueError
        If ``kind`` is unknown, or a stamp does not fit ROS time (int32 seconds).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from robomem.io.bags import read_bag_tf
    >>> edge = TransformSample("map", "base", (1.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    >>> log = MotionLog(static=(), messages=((1_700_000_000_000_000_001, (edge,)),))
    >>> out = write_bag(pathlib.Path(tempfile.mkdtemp()) / "tf_bag", log, kind="mcap")
    >>> int(read_bag_tf(out).stamps[0])
    1700000000000000001
    """
    if kind not in ("mcap", "rosbag1", "sqlite3"):
        raise ValueError(f"kind must be 'mcap', 'rosbag1' or 'sqlite3', got {kind!r}")
    for _topic, stamp, items in log._all():
        if stamp >= _MAX_ROS_NS:
            raise ValueError(
                f"edge {items[0].edge} at stamp {stamp} ns: beyond ROS time (int32 seconds)"
            )
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    ros1 = kind == "rosbag1"
    store = _tf_typestore(ros1)
    encoder = _TfEncoder(store, ros1)
    # The writers refuse existing paths and name the storage file after the folder:
    # build under the final name inside a private folder, then move it into place.
    work = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    built = work / target.name
    try:
        if ros1:
            _write_rosbag1(built, log, store, encoder)
        else:
            _write_rosbag2(built, log, store, encoder, mcap=kind == "mcap")
            suffix = ".mcap" if kind == "mcap" else ".db3"
            if target.suffix == suffix:
                # A single storage file was asked for: keep it, drop metadata.yaml.
                storage = built / f"{target.name}{suffix}"
                built = work / f"{target.name}.single"
                storage.replace(built)
        _replace_tree(built, target)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return target


def _write_rosbag1(path: Path, log: MotionLog, store: Typestore, encoder: _TfEncoder) -> None:
    from rosbags.rosbag1 import Writer

    with Writer(path) as writer:
        connections = {
            "/tf_static": writer.add_connection(
                "/tf_static", "tf2_msgs/msg/TFMessage", typestore=store, latching=1
            )
            if log.static
            else None,
            "/tf": writer.add_connection(
                "/tf", "tf2_msgs/msg/TFMessage", typestore=store, latching=0
            ),
        }
        for seq, (topic, stamp, items) in enumerate(log._all()):
            connection = connections[topic]
            assert connection is not None
            writer.write(connection, stamp, encoder.encode(stamp, items, seq))


def _write_rosbag2(
    path: Path, log: MotionLog, store: Typestore, encoder: _TfEncoder, *, mcap: bool
) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugin = StoragePlugin.MCAP if mcap else StoragePlugin.SQLITE3
    with Writer(path, version=8, storage_plugin=plugin) as writer:
        connections = {
            "/tf_static": writer.add_connection(
                "/tf_static",
                "tf2_msgs/msg/TFMessage",
                typestore=store,
                offered_qos_profiles=_qos(static=True),
            )
            if log.static
            else None,
            "/tf": writer.add_connection(
                "/tf", "tf2_msgs/msg/TFMessage", typestore=store, offered_qos_profiles=_qos(False)
            ),
        }
        for topic, stamp, items in log._all():
            connection = connections[topic]
            assert connection is not None
            writer.write(connection, stamp, encoder.encode(stamp, items, 0))


# --------------------------------------------------------------------------- tasks


@dataclass(frozen=True, slots=True)
class LoggedFailure:
    """A failure a task raised, as CRAM logs it.

    Attributes
    ----------
    id : str
        The individual's local name, e.g. ``ArmMovement_x1_failure_0``.
    cls : str
        The failure class, e.g. ``ManipulationPoseUnreachable``.
    time : float
        When it was raised, seconds.
    """

    id: str
    cls: str
    time: float


@dataclass(frozen=True, slots=True)
class Perception:
    """What a perception task saw: a designator with the object's type and pose.

    Attributes
    ----------
    designator_id : str
        The result designator (``perceptionResult``).
    object_name : str
        The object individual, linked to the designator with ``knowrob:designator``.
        Perceptions of one physical object share it (one individual, a designator each).
    object_type : str
        Its class, e.g. ``Cup``.
    position : tuple of 3 float
        Metres, in ``frame``.
    orientation : tuple of 4 float
        Unit quaternion ``(x, y, z, w)``, in ``frame``.
    time : float
        When the object was seen (the designator's ``equationTime``), seconds.
    frame : str, default "map"
        The frame of the pose (``knowrob:relativeTo``).
    """

    designator_id: str
    object_name: str
    object_type: str
    position: Vector3
    orientation: Quaternion
    time: float
    frame: str = "map"

    def __post_init__(self) -> None:
        where = f"perception {self.designator_id!r}"
        object.__setattr__(self, "position", _floats(self.position, 3, "position", where))
        object.__setattr__(self, "orientation", _floats(self.orientation, 4, "orientation", where))

    @property
    def request_id(self) -> str:
        """The id of the request designator (``perceptionRequest``)."""
        return f"{self.designator_id}_request"

    @property
    def pose_id(self) -> str:
        """The id of the pose individual (``RotationMatrix3D_<designator_id>``)."""
        return f"RotationMatrix3D_{self.designator_id}"

    def matrix(self) -> tuple[tuple[float, float, float, float], ...]:
        """The pose as the row-major 4x4 homogeneous matrix ``T(frame ← object)``."""
        x, y, z, w = self.orientation
        px, py, pz = self.position
        return (
            (1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w), px),
            (2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w), py),
            (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y), pz),
            (0.0, 0.0, 0.0, 1.0),
        )


@dataclass(frozen=True, slots=True)
class LoggedTask:
    """One task of a CRAM task log, with its subtasks.

    Attributes
    ----------
    id : str
        The individual's local name, e.g. ``CRAMAction_k3Jd9aQx``.
    type : str
        Its ``rdf:type`` local name (``CRAMAction``, ``ArmMovement`` …).
    context : str
        Its ``taskContext`` (``GRASP`` …).
    start, end : float
        Seconds (unix, or relative in simulation), rounded to the millisecond on output.
    subtasks : tuple of LoggedTask
        In order (``subAction``; siblings are chained with previous/nextAction).
    objects : tuple of str
        ``objectActedOn`` ids (designators or object individuals).
    goal_context : str or None
        Its ``goalContext``.
    failures_raised : tuple of LoggedFailure
        Raised by this task (``eventFailure``).
    failures_caught : tuple of str
        Ids of failures raised by this task or below it that it caught
        (``caughtFailure``), e.g. on a ``WithFailureHandling``.
    perception : Perception or None
        What this (``UIMAPerception``) task perceived.
    """

    id: str
    type: str
    context: str
    start: float
    end: float
    subtasks: tuple[LoggedTask, ...] = ()
    objects: tuple[str, ...] = ()
    goal_context: str | None = None
    failures_raised: tuple[LoggedFailure, ...] = ()
    failures_caught: tuple[str, ...] = ()
    perception: Perception | None = None

    def walk(self) -> Iterator[LoggedTask]:
        """This task and all below it, parents before children, in order."""
        stack: list[LoggedTask] = [self]
        while stack:
            task = stack.pop()
            yield task
            stack.extend(reversed(task.subtasks))


def failure_label(cls: str) -> str:
    """CRAM's label of a failure class: ``CRAM-PLAN-FAILURES:<UPPER-KEBAB>``.

    Examples
    --------
    >>> failure_label("ManipulationPoseUnreachable")
    'CRAM-PLAN-FAILURES:MANIPULATION-POSE-UNREACHABLE'
    >>> failure_label("IKFailed")
    'CRAM-PLAN-FAILURES:IK-FAILED'
    """
    kebab = re.sub(r"(?<=[a-z0-9])(?=[A-Z])|(?<=[A-Z])(?=[A-Z][a-z])", "-", cls)
    return f"CRAM-PLAN-FAILURES:{kebab.upper()}"


def _milliseconds(seconds: float, what: str) -> int:
    if isinstance(seconds, bool) or not isinstance(seconds, numbers.Real):
        raise ValueError(f"{what}: expected seconds as a number, got {seconds!r}")
    if not math.isfinite(seconds) or seconds < 0:
        raise ValueError(f"{what}: expected finite non-negative seconds, got {seconds!r}")
    return round(float(seconds) * 1000)


def _timepoint_ms(ms: int) -> str:
    whole, fraction = divmod(ms, 1000)
    if not fraction:
        return f"timepoint_{whole}"
    return f"timepoint_{whole}.{fraction:03d}".rstrip("0")


def timepoint_name(seconds: float) -> str:
    """The timepoint individual naming ``seconds``, rounded to the millisecond.

    Raises
    ------
    ValueError
        If ``seconds`` is negative or not finite.

    Examples
    --------
    >>> timepoint_name(1396512489.0), timepoint_name(1396512489.12), timepoint_name(11.604)
    ('timepoint_1396512489', 'timepoint_1396512489.12', 'timepoint_11.604')
    """
    return _timepoint_ms(_milliseconds(seconds, "time"))


def _name(value: str, what: str) -> str:
    if not isinstance(value, str) or _NAME.fullmatch(value) is None:
        raise ValueError(
            f"{what} {value!r}: expected a name of letters, digits, '_', '.', '-' "
            "(not starting with a digit, '.' or '-')"
        )
    return value


def _text(value: str) -> str:
    return escape(value)


def _double(value: float) -> str:
    return f'rdf:datatype="&xsd;double">{float(value)!r}'


class _Timepoints:
    def __init__(self) -> None:
        self.ms: set[int] = set()

    def ref(self, seconds: float, what: str) -> str:
        ms = _milliseconds(seconds, what)
        self.ms.add(ms)
        return f"&log;{_timepoint_ms(ms)}"


#: The file name robomem's generators (:mod:`robomem.samples`, :mod:`robomem.sim`) give
#: the task logs they write. Real CRAM logs are called ``cram_log.owl``; ours are named
#: apart so that a generated log is never taken for a recorded one (the readers go by
#: content and read any ``*.owl``, so the name changes nothing else).
TASK_LOG = "task_log.owl"

#: The head of a cram_log.owl, as CRAM writes it: the entity block, the namespaces and
#: the ontology element.
OWL_HEADER = """<?xml version="1.0" encoding="utf-8"?>

<!DOCTYPE rdf:RDF [
    <!ENTITY owl "http://www.w3.org/2002/07/owl#" >
    <!ENTITY xsd "http://www.w3.org/2001/XMLSchema#" >
    <!ENTITY knowrob "http://knowrob.org/kb/knowrob.owl#" >
    <!ENTITY rdfs "http://www.w3.org/2000/01/rdf-schema#" >
    <!ENTITY rdf "http://www.w3.org/1999/02/22-rdf-syntax-ns#" >
    <!ENTITY log "http://knowrob.org/kb/cram_log.owl#" >
]>

<rdf:RDF xmlns="http://knowrob.org/kb/cram_log.owl#"
     xml:base="http://knowrob.org/kb/cram_log.owl"
     xmlns:owl="http://www.w3.org/2002/07/owl#"
     xmlns:xsd="http://www.w3.org/2001/XMLSchema#"
     xmlns:knowrob="http://knowrob.org/kb/knowrob.owl#"
     xmlns:rdfs="http://www.w3.org/2000/01/rdf-schema#"
     xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#"
     xmlns:log="http://knowrob.org/kb/cram_log.owl#">

    <owl:Ontology rdf:about="http://knowrob.org/kb/cram_log.owl">
        <owl:imports rdf:resource="knowrob.owl"/>
    </owl:Ontology>
"""

_OWL_PROPERTIES = (
    "startTime",
    "endTime",
    "previousAction",
    "nextAction",
    "subAction",
    "objectActedOn",
    "eventFailure",
    "caughtFailure",
    "designator",
    "successorDesignator",
    "equationTime",
    "eventOccursAt",
    "perceptionRequest",
    "perceptionResult",
    "taskContext",
    "goalContext",
)
_MATRIX_KEYS = tuple(f"m{i}{j}" for i in range(4) for j in range(4))


def _check_tree(top: LoggedTask) -> None:
    """Unique ids, sound times and failures, caught failures raised at or below the catcher."""
    seen: set[str] = set()

    # An object individual is one physical object: seen again, it gets another designator,
    # so its name recurs (with the same type) while every other id is used once.
    object_types: dict[str, str] = {}

    def claim(ident: str, what: str) -> None:
        _name(ident, what)
        if ident in seen:
            raise ValueError(f"{what} {ident!r}: the id is used twice in the log")
        seen.add(ident)

    for task in top.walk():
        where = f"task {task.id!r}"
        if not isinstance(task, LoggedTask):
            raise ValueError(f"expected LoggedTask, got {type(task).__name__}")
        claim(task.id, "task id")
        _name(task.type, f"{where}: type")
        if not isinstance(task.context, str):
            raise ValueError(f"{where}: context must be a string, got {task.context!r}")
        start = _milliseconds(task.start, f"{where}: start")
        end = _milliseconds(task.end, f"{where}: end")
        if end < start:
            raise ValueError(f"{where}: ends ({task.end!r}) before it starts ({task.start!r})")
        for obj in task.objects:
            _name(obj, f"{where}: object")
        for failure in task.failures_raised:
            claim(failure.id, f"{where}: failure id")
            _name(failure.cls, f"{where}: failure class")
            _milliseconds(failure.time, f"{where}: failure {failure.id!r} time")
        if task.perception is not None:
            p = task.perception
            claim(p.designator_id, f"{where}: designator id")
            claim(p.request_id, f"{where}: request designator id")
            claim(p.pose_id, f"{where}: pose id")
            _name(p.object_type, f"{where}: object type")
            known = object_types.get(p.object_name)
            if known is None:
                claim(p.object_name, f"{where}: object name")
                object_types[p.object_name] = p.object_type
            elif known != p.object_type:
                raise ValueError(
                    f"{where}: object {p.object_name!r} is perceived as a {p.object_type!r}, "
                    f"before as a {known!r}"
                )
            _milliseconds(p.time, f"{where}: perception time")
            norm = math.sqrt(math.fsum(v * v for v in p.orientation))
            if abs(norm - 1.0) > _UNIT_TOLERANCE:
                raise ValueError(f"{where}: perception orientation is not a unit quaternion")
    for task in top.walk():
        below = {f.id for t in task.walk() for f in t.failures_raised}
        for fid in task.failures_caught:
            if fid not in below:
                raise ValueError(
                    f"task {task.id!r}: caught failure {fid!r} is not raised by it or below it"
                )


def _task_lines(task: LoggedTask, parent: LoggedTask | None, times: _Timepoints) -> Iterator[str]:
    where = f"task {task.id!r}"
    yield f'    <owl:namedIndividual rdf:about="&log;{task.id}">'
    yield f'        <rdf:type rdf:resource="&knowrob;{task.type}"/>'
    yield (
        f'        <knowrob:taskContext rdf:datatype="&xsd;string">{_text(task.context)}'
        "</knowrob:taskContext>"
    )
    if task.goal_context is not None:
        yield (
            f'        <knowrob:goalContext rdf:datatype="&xsd;string">'
            f"{_text(task.goal_context)}</knowrob:goalContext>"
        )
    yield f'        <knowrob:startTime rdf:resource="{times.ref(task.start, where)}"/>'
    yield f'        <knowrob:endTime rdf:resource="{times.ref(task.end, where)}"/>'
    for child in task.subtasks:
        yield f'        <knowrob:subAction rdf:resource="&log;{child.id}"/>'
    if parent is not None:
        siblings = parent.subtasks
        position = next(i for i, s in enumerate(siblings) if s is task)
        if position > 0:
            yield (
                f'        <knowrob:previousAction rdf:resource="&log;{siblings[position - 1].id}"/>'
            )
        if position + 1 < len(siblings):
            yield f'        <knowrob:nextAction rdf:resource="&log;{siblings[position + 1].id}"/>'
    for obj in dict.fromkeys(task.objects):
        yield f'        <knowrob:objectActedOn rdf:resource="&log;{obj}"/>'
    if task.perception is not None:
        p = task.perception
        yield f'        <knowrob:perceptionRequest rdf:resource="&log;{p.request_id}"/>'
        yield f'        <knowrob:perceptionResult rdf:resource="&log;{p.designator_id}"/>'
    for failure in task.failures_raised:
        yield f'        <knowrob:eventFailure rdf:resource="&log;{failure.id}"/>'
    for fid in dict.fromkeys(task.failures_caught):
        yield f'        <knowrob:caughtFailure rdf:resource="&log;{fid}"/>'
    yield "    </owl:namedIndividual>"
    yield ""


def _owl_lines(top: LoggedTask, epoch_note: str | None) -> Iterator[str]:
    times = _Timepoints()
    tasks = list(top.walk())
    parents: dict[int, LoggedTask] = {id(c): t for t in tasks for c in t.subtasks}
    perceptions = [t.perception for t in tasks if t.perception is not None]
    failures = [f for t in tasks for f in t.failures_raised]

    yield OWL_HEADER
    if epoch_note is not None:
        if "--" in epoch_note or epoch_note.endswith("-"):
            raise ValueError(f"epoch_note {epoch_note!r}: an XML comment cannot hold '--'")
        yield f"    <!-- {epoch_note} -->"
        yield ""
    yield "    <!-- Property Definitions -->"
    yield ""
    for name in _OWL_PROPERTIES:
        yield f'    <owl:ObjectProperty rdf:about="&knowrob;{name}"/>'
        yield ""
    yield "    <!-- Class Definitions -->"
    yield ""
    for cls in dict.fromkeys([*(t.type for t in tasks), "TimePoint"]):
        yield f'    <owl:Class rdf:about="&knowrob;{cls}"/>'
        yield ""

    yield "    <!-- Event Individuals -->"
    yield ""
    for task in tasks:
        yield from _task_lines(task, parents.get(id(task)), times)

    yield "    <!-- Object Individuals -->"
    yield ""
    # One individual per object, with a designator for each time it was seen, in order.
    sightings: dict[str, list[Perception]] = {}
    for p in perceptions:
        sightings.setdefault(p.object_name, []).append(p)
    for name, seen in sightings.items():
        yield f'    <owl:namedIndividual rdf:about="&log;{name}">'
        yield f'        <rdf:type rdf:resource="&knowrob;{seen[0].object_type}"/>'
        for p in seen:
            yield f'        <knowrob:designator rdf:resource="&log;{p.designator_id}"/>'
        yield "    </owl:namedIndividual>"
        yield ""

    yield "    <!-- Designator Individuals -->"
    yield ""
    declared = {name for p in perceptions for name in (p.designator_id, p.object_name)}
    for p in perceptions:
        yield f'    <owl:namedIndividual rdf:about="&log;{p.request_id}">'
        yield '        <rdf:type rdf:resource="&knowrob;CRAMDesignator"/>'
        yield f'        <knowrob:successorDesignator rdf:resource="&log;{p.designator_id}"/>'
        yield "    </owl:namedIndividual>"
        yield ""
        when = times.ref(p.time, f"designator {p.designator_id!r}")
        yield f'    <owl:namedIndividual rdf:about="&log;{p.designator_id}">'
        yield '        <rdf:type rdf:resource="&knowrob;CRAMDesignator"/>'
        yield (
            '        <knowrob:designatorObjectType rdf:datatype="&xsd;string">'
            f"{_text(p.object_type)}</knowrob:designatorObjectType>"
        )
        yield f'        <knowrob:equationTime rdf:resource="{when}"/>'
        yield f'        <knowrob:eventOccursAt rdf:resource="&log;{p.pose_id}"/>'
        yield "    </owl:namedIndividual>"
        yield ""
    for obj in dict.fromkeys(o for t in tasks for o in t.objects):
        if obj in declared:
            continue
        yield f'    <owl:namedIndividual rdf:about="&log;{obj}">'
        yield '        <rdf:type rdf:resource="&knowrob;CRAMDesignator"/>'
        yield "    </owl:namedIndividual>"
        yield ""

    yield "    <!-- Pose Individuals -->"
    yield ""
    for p in perceptions:
        yield f'    <owl:namedIndividual rdf:about="&log;{p.pose_id}">'
        yield '        <rdf:type rdf:resource="&knowrob;RotationMatrix3D"/>'
        values = [v for row in p.matrix() for v in row]
        for key, value in zip(_MATRIX_KEYS, values, strict=True):
            yield f"        <knowrob:{key} {_double(value)}</knowrob:{key}>"
        yield (
            f'        <knowrob:relativeTo rdf:datatype="&xsd;string">{_text(p.frame)}'
            "</knowrob:relativeTo>"
        )
        yield "    </owl:namedIndividual>"
        yield ""

    yield "    <!-- Failure Individuals -->"
    yield ""
    for failure in failures:
        at = times.ref(failure.time, f"failure {failure.id!r}")
        yield f'    <owl:namedIndividual rdf:about="&log;{failure.id}">'
        yield f'        <rdf:type rdf:resource="&knowrob;{failure.cls}"/>'
        yield (
            f'        <rdfs:label rdf:datatype="&xsd;string">{failure_label(failure.cls)}'
            "</rdfs:label>"
        )
        yield f'        <knowrob:startTime rdf:resource="{at}"/>'
        yield "    </owl:namedIndividual>"
        yield ""

    yield "    <!-- Timepoint Individuals -->"
    yield ""
    for ms in sorted(times.ms):
        yield f'    <owl:NamedIndividual rdf:about="&log;{_timepoint_ms(ms)}">'
        yield '        <rdf:type rdf:resource="&knowrob;TimePoint"/>'
        yield "    </owl:NamedIndividual>"
        yield ""
    yield "</rdf:RDF>"


def write_owl(
    path: str | os.PathLike[str], top: LoggedTask, *, epoch_note: str | None = None
) -> Path:
    """Write a task tree as a CRAM ``cram_log.owl`` (layout in the module docstring).

    Parameters
    ----------
    path : str or path-like
        The file to write (replaced atomically); its folder is created if missing.
    top : LoggedTask
        The top-level task (e.g. ``CRAMAction`` ``ANONYMOUS-TOP-LEVEL``).
    epoch_note : str or None, default None
        A comment written after the ontology header, e.g. what the times count from
        (``"times: seconds of the simulation clock"``). It cannot hold ``--``.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ValueError
        On an id used twice (an object individual's name recurs only as the
        ``object_name`` of perceptions with the same ``object_type``) or not a name
        (letters, digits, ``_ . -``), a negative or non-finite time, a task ending before
        it starts, a caught failure not raised by the catcher or below it, or a perception
        quaternion that is not unit.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from robomem.io.knowrob import read_tasks
    >>> task = LoggedTask("CRAMAction_a1", "CRAMAction", "ANONYMOUS-TOP-LEVEL", 10.0, 12.5)
    >>> out = write_owl(pathlib.Path(tempfile.mkdtemp()) / "cram_log.owl", task)
    >>> [(t.id, t.start, t.end) for t in read_tasks(out).tasks]
    [('CRAMAction_a1', 10.0, 12.5)]
    """
    _check_tree(top)
    if epoch_note is not None and ("--" in epoch_note or epoch_note.endswith("-")):
        raise ValueError(f"epoch_note {epoch_note!r}: an XML comment cannot hold '--'")
    target = Path(path)
    with _atomic(target) as stream:
        for line in _owl_lines(top, epoch_note):
            stream.write(line.encode("utf-8") + b"\n")
    return target


# --------------------------------------------------------------------------- truth


def write_truth(path: str | os.PathLike[str], data: dict[str, Any]) -> Path:
    """Write what was simulated as JSON: sorted keys, floats exact, atomically.

    Parameters
    ----------
    path : str or path-like
        The file (e.g. ``truth.json``).
    data : dict
        JSON-compatible values; NaN and infinity are refused.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ValueError
        If ``data`` holds NaN or infinity.
    TypeError
        If ``data`` holds values JSON cannot represent.
    """
    target = Path(path)
    text = json.dumps(data, sort_keys=True, indent=1, allow_nan=False, ensure_ascii=False)
    with _atomic(target) as stream:
        stream.write(text.encode("utf-8") + b"\n")
    return target
