"""tf.json reading: values against json.loads, and every kind of bad input."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import numpy as np
import pytest

from robomem._core import TransformBuffer
from robomem.errors import (
    FormatError,
    RecordError,
    SourceNotFoundError,
    TimeOrderError,
    UnknownFrameError,
    UsageError,
)
from robomem.io.motion import load_buffer
from robomem.io.tfjson import read_tfjson

BUNDLED = Path(__file__).resolve().parents[2] / "examples" / "data" / "pr2-grasp" / "tf.json.gz"


def doc(
    stamp_ms=1396512489123,
    parent="/odom_combined",
    child="/base_footprint",
    xyz=(1.0, 2.0, 0.5),
    q=(0.0, 0.0, 0.0, 1.0),
    topic="/tf",
):
    return {
        "_id": {"$oid": "0" * 24},
        "transforms": [
            {
                "header": {"seq": 1, "stamp": {"$date": stamp_ms}, "frame_id": parent},
                "child_frame_id": child,
                "transform": {
                    "translation": dict(zip("xyz", xyz, strict=True)),
                    "rotation": dict(zip("xyzw", q, strict=True)),
                },
            }
        ],
        "__recorded": {"$date": 0},
        "__topic": topic,
    }


def write_lines(path: Path, lines: list[str]) -> Path:
    path.write_text("\n".join(lines) + "\n")
    return path


def good_lines(n=3):
    return [json.dumps(doc(stamp_ms=1396512489000 + 20 * k, xyz=(k, 0, 0))) for k in range(n)]


def test_bundled_log_matches_json_loads_row_for_row():
    records = read_tfjson(BUNDLED)
    stamps, parents, children, xyz, quat = [], [], [], [], []
    with gzip.open(BUNDLED, "rt") as f:
        for line in f:
            for t in json.loads(line)["transforms"]:
                stamps.append(t["header"]["stamp"]["$date"] * 1_000_000)
                parents.append(t["header"]["frame_id"].lstrip("/"))
                children.append(t["child_frame_id"].lstrip("/"))
                tr, ro = t["transform"]["translation"], t["transform"]["rotation"]
                xyz.append([tr["x"], tr["y"], tr["z"]])
                quat.append([ro["x"], ro["y"], ro["z"], ro["w"]])
    assert len(records) == len(stamps) > 10_000
    np.testing.assert_array_equal(records.stamps, stamps)
    assert records.parents == parents and records.children == children
    np.testing.assert_array_equal(records.translations, xyz)  # parsed exactly
    quat = np.array(quat)
    np.testing.assert_allclose(
        records.rotations, quat / np.linalg.norm(quat, axis=1)[:, None], rtol=0, atol=1e-15
    )


def test_stamp_forms_and_plain_or_gzip(tmp_path):
    d1 = doc(stamp_ms=1396512489123)
    d2 = doc(stamp_ms=0)
    d2["transforms"][0]["header"]["stamp"] = {"$date": {"$numberLong": "1396512489124"}}
    d3 = doc(stamp_ms=0)
    d3["transforms"][0]["header"]["stamp"] = {"$date": "2014-04-03T08:08:09.125Z"}
    lines = [json.dumps(d) for d in (d1, d2, d3)]
    plain = write_lines(tmp_path / "tf.json", lines)
    packed = tmp_path / "motion.log"  # gzip is told by content, not by name
    packed.write_bytes(gzip.compress(plain.read_bytes()))
    for path in (plain, packed):
        r = read_tfjson(path)
        # 2014-04-03T08:08:09Z is 1396512489 unix seconds.
        assert r.stamps.tolist() == [1396512489123000000, 1396512489124000000, 1396512489125000000]


CASES = {
    "malformed JSON": ('{"transforms": [', FormatError, "malformed JSON"),
    "unknown message type": (
        json.dumps({"name": ["r_shoulder_pan_joint"], "__topic": "/joint_states"}),
        RecordError,
        "unknown message type: topic '/joint_states'",
    ),
    "NaN": (json.dumps(doc(xyz=(float("nan"), 0, 0))), RecordError, "NaN"),
    "Infinity": (json.dumps(doc(xyz=(0, float("inf"), 0))), RecordError, "Infinity"),
    "extended NaN": (
        json.dumps(doc()).replace('"x": 1.0', '"x": {"$numberDouble": "NaN"}'),
        RecordError,
        "x is NaN",
    ),
    "quaternion far from unit": (
        json.dumps(doc(q=(0.0, 0.0, 0.5, 0.5))),
        RecordError,
        "norm 0.707107, expected 1",
    ),
    "missing field": (
        json.dumps({"transforms": [{"child_frame_id": "a"}], "__topic": "/tf"}),
        RecordError,
        "missing field",
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_line_is_named_and_skippable(tmp_path, case):
    bad, error, text = CASES[case]
    lines = good_lines(3)
    lines.insert(1, bad)
    path = write_lines(tmp_path / "tf.json", lines)
    with pytest.raises(error) as info:
        read_tfjson(path)
    assert str(info.value).startswith(f"{path}, line 2")
    assert text in str(info.value)
    assert info.value.source == str(path)
    records = read_tfjson(path, on_error="skip")
    assert len(records) == 3
    ((count, first),) = records.skipped.values()
    assert count == 1 and first.startswith(f"{path}, line 2")


@pytest.mark.parametrize(
    ("stamps", "what"), [([0, 20, 20], "repeats"), ([0, 40, 20], "is earlier")]
)
def test_duplicate_and_out_of_order_stamps(tmp_path, stamps, what):
    lines = [json.dumps(doc(stamp_ms=1396512489000 + s)) for s in stamps]
    path = write_lines(tmp_path / "tf.json", lines)
    with pytest.raises(
        TimeOrderError, match=rf"line 3, transform 0: time runs backwards.*{what}.*line 2"
    ):
        load_buffer([path])
    buffer, skipped = load_buffer([path], on_error="skip")
    assert len(buffer) == 2 and skipped.total == 1


def test_truncated_gzip(tmp_path):
    data = gzip.compress(("\n".join(good_lines(3000)) + "\n").encode())
    path = tmp_path / "tf.json.gz"
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(
        FormatError, match=r"tf\.json\.gz, line \d+: cannot read past line \d+.*gzip"
    ):
        read_tfjson(path)
    records = read_tfjson(path, on_error="skip")
    assert 0 < len(records) < 3000
    assert sum(c for c, _ in records.skipped.values()) >= 1
    assert "unreadable rest of file" in records.skipped


def test_missing_file_and_bad_option(tmp_path):
    with pytest.raises(SourceNotFoundError, match="absent.json"):
        read_tfjson(tmp_path / "absent.json")
    with pytest.raises(FileNotFoundError):  # also the built-in class
        read_tfjson(tmp_path / "absent.json")
    with pytest.raises(UsageError, match="on_error"):
        read_tfjson(BUNDLED, on_error="ignore")


def test_unknown_frame_in_a_real_log_names_the_frame():
    buffer = TransformBuffer()
    buffer.extend(read_tfjson(BUNDLED))
    with pytest.raises(UnknownFrameError, match="unknown frame 'r_wrist_rol_link'"):
        buffer.lookup("r_wrist_rol_link", "base_link", 1396512420.0)


def test_blank_lines_are_not_records(tmp_path):
    lines = good_lines(2)
    path = write_lines(tmp_path / "tf.json", [lines[0], "", "   ", lines[1]])
    records = read_tfjson(path)
    assert len(records) == 2 and records.skipped == {}
