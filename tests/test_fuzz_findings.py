"""Every finding of the fuzzers (fuzz/), kept as a regression test before it was fixed.

``tests/fuzz-findings/<target>/<name>`` is an input that made ``fuzz/targets.py``'s
``<target>`` raise something other than a robomem error; replayed here, it must not.
What each was:

- ``bag/bag-own-tfmessage-definition``: a ROS 1 bag whose own definition of
  ``tf2_msgs/TFMessage`` lacks ``child_frame_id``: an ``AttributeError`` from deep in
  the bag reader, now a ``RecordError`` naming the message (or a counted skip).
- ``store/part-undecodable-utf8``: a Parquet part whose metadata is not UTF-8:
  pyarrow's ``UnicodeDecodeError``, now a ``FormatError`` naming the part.
- ``store/part-string-not-utf8``: a part whose ``frame`` column holds a string that is
  not UTF-8 (Parquet does not check): ``UnicodeDecodeError`` when the rows were made,
  now a ``FormatError`` (the table is validated as it is read).
- ``store/part-claims-rows-it-lacks`` (``make fuzz``, 10 minutes): a 4 KB part whose row
  group claims 314,717,435,515 rows, its columns one value each: the reader allocated
  for the claimed rows until out of memory (over 2 GB), now a ``FormatError`` naming
  the row group, before anything is decoded (a row group holds at most MAX_GROUP_ROWS).
- ``store/part-bad-level-histogram`` (``make fuzz`` again, after the first fix checked
  each column chunk's count): a footer whose size statistics are malformed; building
  that column chunk's metadata aborts the process in pyarrow 26 (``std::terminate``),
  reading the file reports it. The row counts are now checked without it.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

from robomem.errors import FormatError, RecordError
from robomem.io.bags import read_bag_tf
from robomem.io.store import check_store, read_episodes, write_episodes

ROOT = Path(__file__).resolve().parents[1]
FINDINGS = ROOT / "tests" / "fuzz-findings"


def _targets() -> dict[str, object]:
    spec = importlib.util.spec_from_file_location("fuzz_targets", ROOT / "fuzz" / "targets.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["fuzz_targets"] = module
    spec.loader.exec_module(module)
    return module.TARGETS  # type: ignore[no-any-return]


CASES = sorted((p.parent.name, p) for p in FINDINGS.glob("*/*"))


def test_there_are_findings_to_replay() -> None:
    assert {target for target, _ in CASES} >= {"bag", "store"}


@pytest.mark.parametrize(("target", "path"), CASES, ids=[f"{t}/{p.name}" for t, p in CASES])
def test_a_finding_is_answered_with_a_robomem_error(target: str, path: Path) -> None:
    _targets()[target](path.read_bytes())  # type: ignore[operator]


def test_the_bag_finding_names_the_message(tmp_path: Path) -> None:
    data = (FINDINGS / "bag" / "bag-own-tfmessage-definition").read_bytes()
    bag = tmp_path / "motion.bag"
    bag.write_bytes(data[1:])  # the target's first byte picks the container
    with pytest.raises(RecordError, match="without the fields of the standard definition"):
        read_bag_tf(bag)
    skipped = read_bag_tf(bag, on_error="skip").skipped
    assert "message not of the standard TFMessage fields" in skipped


def test_a_part_with_malformed_statistics_is_a_format_error(tmp_path: Path) -> None:
    store = tmp_path / "store"
    write_episodes(store, [])
    part = store / "part-20260101T000000.000000000Z-00000000.parquet"
    part.write_bytes((FINDINGS / "store" / "part-bad-level-histogram").read_bytes())
    with pytest.raises(FormatError, match="histogram size mismatch"):
        read_episodes(store)
    assert check_store(store) != []


def test_a_part_claiming_rows_it_lacks_is_refused_before_reading(tmp_path: Path) -> None:
    store = tmp_path / "store"
    write_episodes(store, [])
    part = store / "part-20260101T000000.000000000Z-00000000.parquet"
    part.write_bytes((FINDINGS / "store" / "part-claims-rows-it-lacks").read_bytes())
    with pytest.raises(FormatError, match="row group 0 claims 314717435515 rows; a part") as info:
        read_episodes(store)
    assert str(part) in str(info.value)
    assert any("claims 314717435515 rows" in p for p in check_store(store))


@pytest.mark.parametrize("name", ["part-undecodable-utf8", "part-string-not-utf8"])
def test_the_store_findings_name_the_part(tmp_path: Path, name: str) -> None:
    store = tmp_path / "store"
    write_episodes(store, [])
    part = store / "part-20260101T000000.000000000Z-00000000.parquet"
    part.write_bytes((FINDINGS / "store" / name).read_bytes())
    with pytest.raises(FormatError, match="cannot read the part file as Parquet") as info:
        read_episodes(store)
    assert str(part) in str(info.value)
    assert check_store(store) != []
