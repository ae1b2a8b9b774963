"""The bag writers: a motion log as a ROS 1 bag, or a ROS 2 bag (MCAP or sqlite3).

ROS bags (:func:`write_bag`)
    ``tf2_msgs/msg/TFMessage`` messages of ``geometry_msgs/msg/TransformStamped``
    on ``/tf`` and ``/tf_static`` (a connection each), written with rosbags: a ROS 1
    bag file (``rosbag1``; ``/tf_static`` latched), or a ROS 2 bag folder (format
    version 8) with MCAP or sqlite3 storage (``/tf_static`` offered as
    ``transient_local``), or just that folder's storage file when the target is named
    ``*.mcap`` / ``*.db3``. Stamps are ``(sec, nanosec)`` of the integer nanoseconds,
    exact, and each message's log time is its header stamp.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from robomem.io.writers.atomic import _replace_tree
from robomem.io.writers.motion_log import MotionLog, TransformSample

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

BagKind = Literal["mcap", "rosbag1", "sqlite3"]

_NS_PER_S = 1_000_000_000
# ROS time is (int32 sec, uint32 nanosec).
_MAX_ROS_NS = (2**31) * _NS_PER_S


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
