"""Tests of robomem.io.bags: /tf and /tf_static from ROS 1, ROS 2 sqlite3 and MCAP bags.

Every expectation is computed here from the raw messages by a plain rosbags loop, never by
robomem, and frame chains are composed here with 4x4 matrices and scipy's Slerp.
"""

from __future__ import annotations

import bisect
import shutil
import sqlite3
from collections import Counter, defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from scipy.spatial.transform import Rotation, Slerp

from robomem._core import TransformBuffer
from robomem.errors import (
    FormatError,
    InputError,
    RecordError,
    SourceNotFoundError,
    UsageError,
)
from robomem.io.bags import detect_bag_format, read_bag_tf

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data"
BAGS = DATA / "bags"
ROS1_BAG = BAGS / "tf_example.bag"
ROS2_DIR = BAGS / "tf_example"
MCAP = BAGS / "nav2_turtlebot.mcap"
SAMPLES = [ROS1_BAG, ROS2_DIR, ROS2_DIR / "tf_example.db3", MCAP]
TF = "tf2_msgs/msg/TFMessage"
DAY_NS = 86_400 * 10**9


def need(path: Path) -> Path:
    if not path.exists():
        pytest.skip(f"sample bag {path} not found (../shared is absent)")
    return path


# --- the independent reference: plain rosbags ------------------------------------------


@dataclass(frozen=True)
class Raw:
    topic: str
    recorded: int
    stamp: int
    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float]


def raw_transforms(path: Path) -> list[Raw]:
    """Every transform on /tf and /tf_static, read by AnyReader + deserialize."""
    rows = []
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        conns = [c for c in reader.connections if c.topic in ("/tf", "/tf_static")]
        for conn, recorded, raw in reader.messages(conns):
            msg: Any = reader.deserialize(raw, conn.msgtype)
            for item in msg.transforms:
                t, q = item.transform.translation, item.transform.rotation
                rows.append(
                    Raw(
                        conn.topic,
                        recorded,
                        item.header.stamp.sec * 10**9 + item.header.stamp.nanosec,
                        item.header.frame_id,
                        item.child_frame_id,
                        (t.x, t.y, t.z),
                        (q.x, q.y, q.z, q.w),
                    )
                )
    return rows


@pytest.fixture(scope="module", params=SAMPLES, ids=lambda p: p.name)
def sample(request: pytest.FixtureRequest) -> tuple[Path, list[Raw]]:
    path = need(request.param)
    # AnyReader picks rosbag1/rosbag2 by suffix and needs a folder or known suffix.
    return path, raw_transforms(path if path.suffix != ".db3" else path.parent)


# --- reading the sample bags -----------------------------------------------------------


def test_counts_per_edge(sample: tuple[Path, list[Raw]]) -> None:
    path, raw = sample
    records = read_bag_tf(path)
    assert len(records) == len(raw)
    ours = Counter(zip(records.parents, records.children, strict=True))
    theirs = Counter((r.parent.lstrip("/"), r.child.lstrip("/")) for r in raw)
    assert ours == theirs
    assert records.skipped == {}
    assert records.source == str(path)


def test_known_sample_contents() -> None:
    records = read_bag_tf(need(ROS1_BAG))
    edges = Counter(zip(records.parents, records.children, strict=True))
    assert edges == {("odom", "base_footprint"): 517, ("base_footprint", "base_link"): 1}
    nav2 = read_bag_tf(need(MCAP))
    assert len(nav2) == 7313
    assert int(nav2.is_static.sum()) == 29


def test_rows_are_the_raw_transforms_in_order(sample: tuple[Path, list[Raw]]) -> None:
    path, raw = sample
    records = read_bag_tf(path)
    # Both loops yield the bag's messages in log-time order.
    np.testing.assert_array_equal(records.stamps, [r.stamp for r in raw])
    np.testing.assert_array_equal(records.translations, [r.translation for r in raw])
    # The core normalises each quaternion, which may move its last bit.
    np.testing.assert_allclose(records.rotations, [r.rotation for r in raw], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(records.is_static, [r.topic == "/tf_static" for r in raw])
    assert records.stamps.dtype == np.int64
    assert records.translations.shape == (len(raw), 3)
    assert records.rotations.shape == (len(raw), 4)


def test_stamps_are_header_stamps_not_recording_time() -> None:
    raw = raw_transforms(need(MCAP))
    records = read_bag_tf(MCAP)
    np.testing.assert_array_equal(records.stamps, [r.stamp for r in raw])
    recorded = np.array([r.recorded for r in raw])
    # The MCAP was recorded on wall-clock time with simulated header stamps: every header
    # stamp is more than 20 days away from the message's recording time.
    assert np.all(np.abs(recorded - records.stamps) > 20 * DAY_NS)
    dynamic = ~records.is_static
    assert records.stamps[dynamic].min() == 928_800_000_000


def test_static_edges(sample: tuple[Path, list[Raw]]) -> None:
    path, raw = sample
    records = read_bag_tf(path)
    static = {
        (p, c)
        for p, c, s in zip(records.parents, records.children, records.is_static, strict=True)
        if s
    }
    assert static == {(r.parent, r.child) for r in raw if r.topic == "/tf_static"}


# --- format detection, corrupt and missing bags -----------------------------------------


@pytest.mark.parametrize(
    "name", ["tf_example.bag", "nav2_turtlebot.mcap", "tf_example/tf_example.db3"]
)
@pytest.mark.parametrize("disguise", ["x.txt", "y.bag", "z.mcap", "noext"])
def test_format_from_content_not_name(tmp_path: Path, name: str, disguise: str) -> None:
    original = need(BAGS / name)
    copy = tmp_path / disguise
    shutil.copyfile(original, copy)
    assert len(read_bag_tf(copy)) == len(read_bag_tf(original))


def test_detect_bag_format() -> None:
    assert detect_bag_format(need(ROS1_BAG)) == ("rosbag1", ROS1_BAG)
    assert detect_bag_format(need(ROS2_DIR)) == ("rosbag2", ROS2_DIR)
    assert detect_bag_format(ROS2_DIR / "tf_example.db3")[0] == "sqlite3"
    assert detect_bag_format(need(MCAP)) == ("mcap", MCAP)


def test_folder_without_metadata_holding_one_storage_file(tmp_path: Path) -> None:
    folder = tmp_path / "bag"
    folder.mkdir()
    shutil.copyfile(need(MCAP), folder / "data.bin")
    assert detect_bag_format(folder) == ("mcap", folder / "data.bin")
    assert len(read_bag_tf(folder)) == 7313


def test_text_file_named_bag_is_a_format_error(tmp_path: Path) -> None:
    path = tmp_path / "notes.bag"
    path.write_text("these are not the transforms you are looking for\n")
    with pytest.raises(FormatError, match=r"not a bag.*expected a ROS 1 bag") as info:
        read_bag_tf(path)
    assert info.value.source == str(path)
    assert str(path) in str(info.value)


def test_empty_folder_is_a_format_error(tmp_path: Path) -> None:
    with pytest.raises(FormatError, match=r"metadata\.yaml"):
        read_bag_tf(tmp_path)


@pytest.mark.parametrize(
    "name", ["tf_example.bag", "nav2_turtlebot.mcap", "tf_example/tf_example.db3"]
)
@pytest.mark.parametrize("keep", [0.5, 0.9, 0.999])
def test_truncated_bag_is_a_format_error(tmp_path: Path, name: str, keep: float) -> None:
    data = need(BAGS / name).read_bytes()
    path = tmp_path / Path(name).name
    path.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(FormatError) as info:
        read_bag_tf(path)
    assert info.value.source == str(path)


def test_truncated_storage_in_a_bag_folder(tmp_path: Path) -> None:
    folder = tmp_path / "bag"
    shutil.copytree(need(ROS2_DIR), folder)
    db3 = folder / "tf_example.db3"
    db3.write_bytes(db3.read_bytes()[:-1000])
    with pytest.raises(FormatError, match="truncated"):
        read_bag_tf(folder)


def test_corrupt_chunk_is_a_format_error(tmp_path: Path) -> None:
    data = bytearray(need(MCAP).read_bytes())
    middle = len(data) // 2
    data[middle : middle + 4096] = bytes(4096)  # zeroes inside a zstd chunk
    path = tmp_path / "corrupt.mcap"
    path.write_bytes(bytes(data))
    with pytest.raises((FormatError, RecordError)) as info:
        read_bag_tf(path)
    assert info.value.source == str(path)


def test_missing_path(tmp_path: Path) -> None:
    path = tmp_path / "nowhere.bag"
    with pytest.raises(SourceNotFoundError) as info:
        read_bag_tf(path)
    assert isinstance(info.value, FileNotFoundError)
    assert str(path) in str(info.value)


def test_bag_without_tf_topics_names_its_topics() -> None:
    with pytest.raises(InputError, match=r"/tf_static \(tf2_msgs/msg/TFMessage\)"):
        read_bag_tf(need(ROS1_BAG), topics=("/robot/tf",))
    with pytest.raises(InputError, match=r"/odom \(nav_msgs/msg/Odometry\)"):
        read_bag_tf(need(MCAP), topics=("/tf2",))


def test_on_error_is_checked() -> None:
    with pytest.raises(UsageError):
        read_bag_tf(need(ROS1_BAG), on_error="ignore")


# --- bags written here ------------------------------------------------------------------

Entry = tuple[int, str, str, Sequence[float], Sequence[float]]  # stamp ns, parent, child, t, q
IDENTITY = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))


def tf_message(store: Any, entries: Sequence[Entry], *, ros1: bool) -> Any:
    types = store.types
    transforms = []
    for stamp, parent, child, t, q in entries:
        time = types["builtin_interfaces/msg/Time"](sec=stamp // 10**9, nanosec=stamp % 10**9)
        header_cls = types["std_msgs/msg/Header"]
        header = (
            header_cls(seq=0, stamp=time, frame_id=parent)
            if ros1
            else header_cls(stamp=time, frame_id=parent)
        )
        transform = types["geometry_msgs/msg/Transform"](
            translation=types["geometry_msgs/msg/Vector3"](x=t[0], y=t[1], z=t[2]),
            rotation=types["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
        )
        transforms.append(
            types["geometry_msgs/msg/TransformStamped"](
                header=header, child_frame_id=child, transform=transform
            )
        )
    return types[TF](transforms=transforms)


def ros1_store() -> Any:
    store = get_typestore(Stores.ROS1_NOETIC)
    store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", TF))
    return store


def write_ros2(
    path: Path, messages: Sequence[tuple[str, Sequence[Entry]]], *, mcap: bool = False
) -> Path:
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = get_typestore(Stores.ROS2_HUMBLE)
    plugin = StoragePlugin.MCAP if mcap else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        conns: dict[str, Any] = {}
        for index, (topic, entries) in enumerate(messages):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, TF, typestore=store)
            raw = store.serialize_cdr(tf_message(store, entries, ros1=False), TF)
            writer.write(conns[topic], 1_000 + index, raw)
    return path


def good(stamp: int, parent: str = "odom", child: str = "base") -> Entry:
    return (stamp, parent, child, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0))


@pytest.mark.parametrize("mcap", [False, True], ids=["sqlite3", "mcap"])
@pytest.mark.parametrize(
    ("bad", "reason"),
    [
        (((float("nan"), 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)), "finite"),
        (((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 2.0)), "quaternion"),
    ],
    ids=["nan", "non-unit"],
)
def test_invalid_transform_names_the_message(
    tmp_path: Path, mcap: bool, bad: tuple[Sequence[float], Sequence[float]], reason: str
) -> None:
    messages = [
        ("/tf", [good(10**9)]),
        ("/tf", [good(2 * 10**9), (3 * 10**9, "odom", "base", *bad)]),
        ("/tf", [good(4 * 10**9)]),
    ]
    bag = write_ros2(tmp_path / "bag", messages, mcap=mcap)
    with pytest.raises(RecordError, match=reason) as info:
        read_bag_tf(bag)
    assert info.value.location == "message 1 on /tf, transform 1"
    assert info.value.source == str(bag)

    records = read_bag_tf(bag, on_error="skip")
    assert len(records) == 3
    np.testing.assert_array_equal(records.stamps, [10**9, 2 * 10**9, 4 * 10**9])
    ((count, first),) = records.skipped.values()
    assert count == 1
    assert first.endswith("message 1 on /tf, transform 1")


def test_several_static_connections_are_merged(tmp_path: Path) -> None:
    from rosbags.rosbag1 import Writer

    store = ros1_store()
    path = tmp_path / "two_publishers.bag"
    with Writer(path) as writer:
        tf = writer.add_connection("/tf", TF, typestore=store, callerid="/odometry")
        static_a = writer.add_connection("/tf_static", TF, typestore=store, callerid="/rsp")
        static_b = writer.add_connection("/tf_static", TF, typestore=store, callerid="/camera")
        for i in range(3):
            msg = tf_message(store, [good(i * 10**9, "odom", "base_link")], ros1=True)
            writer.write(tf, i * 10**9, store.serialize_ros1(msg, TF))
        arm = tf_message(store, [(0, "base_link", "arm", *IDENTITY)], ros1=True)
        writer.write(static_a, 1, store.serialize_ros1(arm, TF))
        cams = [(0, "base_link", "cam", *IDENTITY), (0, "cam", "cam_optical", *IDENTITY)]
        writer.write(static_b, 2, store.serialize_ros1(tf_message(store, cams, ros1=True), TF))

    records = read_bag_tf(path)
    static = [
        (p, c)
        for p, c, s in zip(records.parents, records.children, records.is_static, strict=True)
        if s
    ]
    assert sorted(static) == [("base_link", "arm"), ("base_link", "cam"), ("cam", "cam_optical")]
    assert int((~records.is_static).sum()) == 3


def test_bag_lacking_the_definition_uses_the_standard_one(tmp_path: Path) -> None:
    bag = write_ros2(tmp_path / "bag", [("/tf", [good(10**9)]), ("/tf_static", [good(0)])])
    (db3,) = bag.glob("*.db3")
    with sqlite3.connect(db3) as db:
        db.execute("DELETE FROM message_definitions")
    db.close()
    records = read_bag_tf(db3)
    assert len(records) == 2
    assert list(records.is_static) == [False, True]


def test_message_of_another_type_on_tf(tmp_path: Path) -> None:
    from rosbags.rosbag2 import Writer

    store = get_typestore(Stores.ROS2_HUMBLE)
    bag = tmp_path / "bag"
    with Writer(bag, version=9) as writer:
        tf = writer.add_connection("/tf_static", TF, typestore=store)
        text = writer.add_connection("/tf", "std_msgs/msg/String", typestore=store)
        static = tf_message(store, [(0, "a", "b", *IDENTITY)], ros1=False)
        writer.write(tf, 1, store.serialize_cdr(static, TF))
        for i in range(2):
            msg = store.types["std_msgs/msg/String"](data="hello")
            writer.write(text, 2 + i, store.serialize_cdr(msg, "std_msgs/msg/String"))

    with pytest.raises(RecordError, match="got std_msgs/msg/String") as info:
        read_bag_tf(bag)
    assert info.value.location == "message 0 on /tf"
    records = read_bag_tf(bag, on_error="skip")
    assert len(records) == 1
    ((reason, (count, first)),) = records.skipped.items()
    assert reason.startswith("message not a") and count == 2 and first == f"{bag}, message 0 on /tf"


def test_undecodable_message(tmp_path: Path) -> None:
    from rosbags.rosbag2 import Writer

    store = get_typestore(Stores.ROS2_HUMBLE)
    bag = tmp_path / "bag"
    with Writer(bag, version=9) as writer:
        tf = writer.add_connection("/tf", TF, typestore=store)
        writer.write(tf, 1, store.serialize_cdr(tf_message(store, [good(1)], ros1=False), TF))
        writer.write(tf, 2, b"\x00\x01\x00\x00\xff\xff\xff\x7f")  # claims 2**31 transforms
    with pytest.raises(RecordError, match="cannot decode") as info:
        read_bag_tf(bag)
    assert info.value.location == "message 1 on /tf"
    records = read_bag_tf(bag, on_error="skip")
    assert len(records) == 1
    assert records.skipped == {"undecodable message": (1, f"{bag}, message 1 on /tf")}


# A bag carries its own message definitions; these are ROS 1 bags whose TFMessage types
# differ from the standard ones in one place each.
OWN_TYPES = {
    TF: "geometry_msgs/TransformStamped[] transforms",
    "geometry_msgs/msg/TransformStamped": (
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform"
    ),
    "std_msgs/msg/Header": "uint32 seq\ntime stamp\nstring frame_id",
    "geometry_msgs/msg/Transform": (
        "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation"
    ),
    "geometry_msgs/msg/Vector3": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/msg/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w",
}


def write_own_definition(path: Path, changes: dict[str, str], values: dict[str, Any]) -> Path:
    """A ROS 1 bag of two messages whose types are OWN_TYPES with ``changes``; a field
    named in ``values`` (``"type.field"``) gets that value, the others the standard one."""
    from rosbags.rosbag1 import Writer

    store = get_typestore(Stores.EMPTY)
    for name, text in {**OWN_TYPES, **changes}.items():
        store.register(get_types_from_msg(text, name))
    types = store.types

    def make(name: str, **standard: Any) -> Any:
        fields = [field for field, _ in store.fielddefs[name][1]]
        short = name.rsplit("/", 1)[-1]
        given = {f: values.get(f"{short}.{f}", standard.get(f, 0)) for f in fields}
        return types[name](**given)

    with Writer(path) as writer:
        tf = writer.add_connection("/tf", TF, typestore=store)
        for i in range(2):
            stamp = make("builtin_interfaces/msg/Time", sec=i + 1, nanosec=5)
            header = make("std_msgs/msg/Header", stamp=stamp, frame_id="odom")
            transform = make(
                "geometry_msgs/msg/Transform",
                translation=make("geometry_msgs/msg/Vector3", x=1.0, y=2.0, z=3.0),
                rotation=make("geometry_msgs/msg/Quaternion", x=0.0, y=0.0, z=0.0, w=1.0),
            )
            item = make(
                "geometry_msgs/msg/TransformStamped",
                header=header,
                child_frame_id="base",
                transform=transform,
            )
            message = types[TF](transforms=[item])
            writer.write(tf, 10 + i, store.serialize_ros1(message, TF))
    return path


def test_own_definition_with_the_standard_fields_and_more_is_read(tmp_path: Path) -> None:
    stamped = "geometry_msgs/msg/TransformStamped"
    extra = {stamped: OWN_TYPES[stamped] + "\nstring note"}
    bag = write_own_definition(tmp_path / "extra.bag", extra, {"TransformStamped.note": "hi"})
    records = read_bag_tf(bag)
    np.testing.assert_array_equal(records.stamps, [10**9 + 5, 2 * 10**9 + 5])
    assert list(records.parents) == ["odom", "odom"] and list(records.children) == ["base"] * 2
    np.testing.assert_array_equal(records.translations, [[1.0, 2.0, 3.0]] * 2)
    assert records.skipped == {}


@pytest.mark.parametrize(
    ("changes", "values", "reason"),
    [
        (
            {"geometry_msgs/msg/Vector3": "string x\nfloat64 y\nfloat64 z"},
            {"Vector3.x": "1.0"},  # np.array would take "1.0" for 1.0: read as garbage
            "geometry_msgs/msg/Vector3.x is not of the standard type",
        ),
        (
            {"std_msgs/msg/Header": "uint32 seq\ntime stamp\nstring frame"},
            {"Header.frame": "odom"},
            "std_msgs/msg/Header has no field frame_id",
        ),
        (
            {"std_msgs/msg/Header": "uint32 seq\nuint64 stamp\nstring frame_id"},
            {"Header.stamp": 7},
            "std_msgs/msg/Header.stamp is not of the standard type",
        ),
    ],
    ids=["field-of-another-type", "field-renamed", "stamp-an-integer"],
)
def test_own_definition_without_the_standard_fields_is_refused(
    tmp_path: Path, changes: dict[str, str], values: dict[str, Any], reason: str
) -> None:
    bag = write_own_definition(tmp_path / "own.bag", changes, values)
    with pytest.raises(RecordError, match="without the fields of the standard") as info:
        read_bag_tf(bag)
    assert reason in str(info.value)
    assert info.value.location == "message 0 on /tf"
    records = read_bag_tf(bag, on_error="skip")
    assert len(records) == 0
    assert records.skipped == {
        "message not of the standard TFMessage fields": (2, f"{bag}, message 0 on /tf")
    }


# --- frame chains against an independent composition ------------------------------------
#
# Query times are whole seconds plus multiples of 1/512 s: exact in float64 even near
# 1.7e9 s, and exact in integer nanoseconds (1/512 s = 1 953 125 ns). Both sides then
# interpolate at the very same nanosecond, and 1e-9 leaves only rounding.

STEP_NS = 1_953_125


def seconds(ns: int) -> float:
    return ns // 10**9 + (ns % 10**9) / 1e9


def query_times(lo: int, hi: int, count: int) -> list[int]:
    """``count`` exactly representable nanosecond times strictly inside ``(lo, hi)``."""
    picks = np.linspace(lo, hi, count + 2)[1:-1]
    out = sorted({(int(x) // STEP_NS) * STEP_NS for x in picks})
    return [t for t in out if lo < t < hi]


def matrix(t: Sequence[float], q: Sequence[float]) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = Rotation.from_quat(q).as_matrix()
    out[:3, 3] = t
    return out


class Reference:
    """Poses composed from the raw transforms: 4x4 matrices, lerp + slerp between stamps."""

    def __init__(self, raw: list[Raw]) -> None:
        self.static: dict[str, np.ndarray] = {}
        self.parent: dict[str, str] = {}
        series: dict[str, list[Raw]] = defaultdict(list)
        for row in raw:
            self.parent[row.child] = row.parent
            if row.topic == "/tf_static":
                self.static[row.child] = matrix(row.translation, row.rotation)
            else:
                series[row.child].append(row)
        self.series = {
            child: (
                [r.stamp for r in rows],
                np.array([r.translation for r in rows]),
                np.array([r.rotation for r in rows]),
            )
            for child, rows in series.items()
        }

    def edge(self, child: str, time: int) -> np.ndarray:
        """``child2parent`` at ``time`` (integer nanoseconds)."""
        if child in self.static:
            return self.static[child]
        stamps, translations, rotations = self.series[child]
        i = bisect.bisect_right(stamps, time) - 1
        if stamps[i] == time:
            return matrix(translations[i], rotations[i])
        s = (time - stamps[i]) / (stamps[i + 1] - stamps[i])
        slerp = Slerp([0.0, 1.0], Rotation.from_quat(rotations[i : i + 2]))
        out = np.eye(4)
        out[:3, :3] = slerp([s]).as_matrix()[0]
        out[:3, 3] = (1 - s) * translations[i] + s * translations[i + 1]
        return out

    def pose(self, frame: str, reference: str, time: int) -> np.ndarray:
        """``frame2reference`` at ``time``; ``reference`` must be an ancestor of ``frame``."""
        out = np.eye(4)
        while frame != reference:
            out = self.edge(frame, time) @ out
            frame = self.parent[frame]
        return out

    def span(self, frame: str, reference: str) -> tuple[int, int]:
        lo, hi = -(2**62), 2**62
        while frame != reference:
            if frame in self.series:
                stamps = self.series[frame][0]
                lo, hi = max(lo, stamps[0]), min(hi, stamps[-1])
            frame = self.parent[frame]
        return lo, hi


def assert_pose(got: np.ndarray, want: np.ndarray, atol: float = 1e-9) -> None:
    assert got.shape == (7,)
    np.testing.assert_allclose(got[:3], want[:3, 3], rtol=0, atol=atol)
    q = Rotation.from_matrix(want[:3, :3]).as_quat()
    sign = 1.0 if float(np.dot(got[3:], q)) >= 0 else -1.0
    np.testing.assert_allclose(got[3:], sign * q, rtol=0, atol=atol)


def buffer_of(path: Path) -> TransformBuffer:
    buffer = TransformBuffer()
    buffer.extend(read_bag_tf(path))
    return buffer


@pytest.mark.parametrize(
    ("frame", "reference"),
    [
        ("oakd_rgb_camera_optical_frame", "odom"),
        ("oakd_rgb_camera_optical_frame", "map"),
        ("rplidar_link", "map"),
        ("left_wheel", "odom"),
        ("base_footprint", "map"),
    ],
)
def test_nav2_frame_chains(frame: str, reference: str) -> None:
    ref = Reference(raw_transforms(need(MCAP)))
    buffer = buffer_of(MCAP)
    lo, hi = ref.span(frame, reference)
    for time in query_times(lo, hi, 41):
        got = buffer.lookup(frame, reference, seconds(time))
        assert_pose(got, ref.pose(frame, reference, time))
    # At recorded stamps (whole milliseconds near 1000 s, exact enough in float seconds).
    stamps = ref.series["base_link"][0]
    for time in [t for t in stamps if lo < t < hi][::97]:
        assert_pose(
            buffer.lookup(frame, reference, seconds(time)), ref.pose(frame, reference, time)
        )


@pytest.mark.parametrize("path", [ROS1_BAG, ROS2_DIR, ROS2_DIR / "tf_example.db3"], ids=str)
def test_tf_example_frame_chain(path: Path) -> None:
    need(path)
    ref = Reference(raw_transforms(path if path.suffix != ".db3" else path.parent))
    buffer = buffer_of(path)
    lo, hi = ref.span("base_link", "odom")
    for time in query_times(lo, hi, 61):
        got = buffer.lookup("base_link", "odom", seconds(time))
        assert_pose(got, ref.pose("base_link", "odom", time))


# --- compressed chunks unpacked with a cap (a bag as a decompression bomb) -------------


def _ros1_record(fields: dict[str, bytes], data: bytes) -> bytes:
    header = b"".join(
        len(k.encode() + b"=" + v).to_bytes(4, "little") + k.encode() + b"=" + v
        for k, v in fields.items()
    )
    return len(header).to_bytes(4, "little") + header + len(data).to_bytes(4, "little") + data


def _ros1_bomb(packed: bytes, compression: bytes, claimed: int) -> bytes:
    """A ROS 1 bag of one chunk, built by hand from the format's record layout."""
    bag_header = _ros1_record({"op": b"\x03", "index_pos": b"\0" * 8}, b" " * 64)
    size = claimed.to_bytes(4, "little")
    chunk = _ros1_record({"op": b"\x05", "compression": compression, "size": size}, packed)
    return b"#ROSBAG V2.0\n" + bag_header + chunk


def _mcap_bomb(packed: bytes, compression: bytes, claimed: int) -> bytes:
    """An MCAP file of a header, one chunk and a footer, built by hand (MCAP spec)."""

    def record(opcode: int, content: bytes) -> bytes:
        return bytes([opcode]) + len(content).to_bytes(8, "little") + content

    def text(value: bytes) -> bytes:
        return len(value).to_bytes(4, "little") + value

    chunk = (
        (0).to_bytes(8, "little") * 2
        + claimed.to_bytes(8, "little")
        + (0).to_bytes(4, "little")
        + text(compression)
        + len(packed).to_bytes(8, "little")
        + packed
    )
    magic = b"\x89MCAP0\r\n"
    footer = record(0x02, b"\0" * 20)
    return (
        magic + record(0x01, text(b"ros2") + text(b"test")) + record(0x06, chunk) + footer + magic
    )


def _packers() -> dict[str, Any]:
    import bz2

    import lz4.frame

    try:
        from compression import zstd  # type: ignore[import-not-found]
    except ImportError:
        from backports import zstd  # type: ignore[import-not-found,no-redef]
    return {"bz2": bz2.compress, "lz4": lz4.frame.compress, "zstd": zstd.compress}


@pytest.mark.parametrize(
    ("container", "compression"),
    [("rosbag1", "bz2"), ("rosbag1", "lz4"), ("mcap", "lz4"), ("mcap", "zstd")],
)
def test_a_bomb_of_a_bag_is_refused_whatever_its_chunks_claim(
    tmp_path: Path, container: str, compression: str
) -> None:
    from robomem.io.bags import UnpackLimitError, check_unpacked_size

    zeros = 64 * 2**20
    packed = _packers()[compression](b"\0" * zeros)
    assert len(packed) < 2**20  # a small file
    build = _ros1_bomb if container == "rosbag1" else _mcap_bomb
    for claimed in (zeros, 100):  # honest, and lying about its size
        path = tmp_path / f"bomb-{claimed}"
        path.write_bytes(build(packed, compression.encode(), claimed))
        with pytest.raises(UnpackLimitError, match="more than the limit of 16777216"):
            check_unpacked_size(path, 16 * 2**20)
        assert check_unpacked_size(path, zeros) == zeros  # counted exactly when allowed


def test_real_bags_unpack_within_a_limit_to_what_they_hold(tmp_path: Path) -> None:
    from rosbags.rosbag1 import Writer

    from robomem.io.bags import UnpackLimitError, check_unpacked_size

    store = ros1_store()
    sizes = {}
    for compression in (None, Writer.CompressionFormat.BZ2, Writer.CompressionFormat.LZ4):
        path = tmp_path / f"{compression}.bag"
        bag = Writer(path)
        if compression is not None:
            bag.set_compression(compression)
        with bag as writer:
            tf = writer.add_connection("/tf", TF, typestore=store)
            for i in range(2000):
                msg = tf_message(store, [good(i * 10**7, "odom", "base_link")], ros1=True)
                writer.write(tf, i * 10**7, store.serialize_ros1(msg, TF))
        sizes[compression] = check_unpacked_size(path, 64 * 2**20)
        assert len(read_bag_tf(path)) == 2000
        with pytest.raises(UnpackLimitError):
            check_unpacked_size(path, sizes[compression] - 1)
    # The same messages, packed or not: the same bytes once unpacked.
    assert len(set(sizes.values())) == 1 and sizes[None] > 2000 * 50
    for sample in (ROS1_BAG, MCAP):
        if sample.is_file():
            assert check_unpacked_size(sample, 2**30) > 0
    sqlite = tmp_path / "x.db3"
    sqlite3.connect(sqlite).execute("CREATE TABLE t (x)").connection.commit()
    assert check_unpacked_size(sqlite, 1) == 0


def test_a_chunk_that_is_not_its_compression_is_a_format_error(tmp_path: Path) -> None:
    from robomem.io.bags import check_unpacked_size

    for build, compression in ((_ros1_bomb, b"bz2"), (_mcap_bomb, b"zstd"), (_ros1_bomb, b"xz")):
        path = tmp_path / "bad"
        path.write_bytes(build(b"not packed at all" * 10, compression, 100))
        with pytest.raises(FormatError, match="record at byte"):
            check_unpacked_size(path, 2**20)
    path.write_bytes(_ros1_bomb(b"x" * 100, b"none", 100)[:-10])  # truncated
    with pytest.raises(FormatError, match="truncated"):
        check_unpacked_size(path, 2**20)
