"""robomem.io.datasets: the shared labelled motion datasets, and malformed inputs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from robomem.errors import FormatError, SourceNotFoundError
from robomem.io.datasets import (
    load_articulary_word_recognition,
    load_libras,
    read_libras,
    read_ts,
)

# tests/io/test_datasets.py → parents[2] is the project root; the data is its sibling.
DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "motion"


def need(path: Path) -> Path:
    if not path.exists():
        pytest.skip(f"the shared motion datasets are not at {path} (../shared/data/motion)")
    return path


def test_articulary_word_recognition():
    folder = need(DATA / "ArticularyWordRecognition")
    data = load_articulary_word_recognition(folder)
    assert len(data) == 575
    assert {s.shape for s in data.series} == {(144, 9)}
    assert len(data.classes) == 25 and set(data.labels) == set(data.classes)
    assert len(load_articulary_word_recognition(folder, split="train")) == 275
    # The first value of the first row of TRAIN, as written in the file.
    assert data.series[0][0, 0] == 0.87159
    assert data.labels[0] == "1.0" and not data.skipped


def test_libras_skips_and_reports_its_bogus_first_line():
    path = need(DATA / "Libras" / "movement_libras.data")
    with pytest.raises(FormatError, match=r"movement_libras.data, line 1: expected a number"):
        read_libras(path)
    data = load_libras(path.parent)
    assert len(data) == 360 and data.n_skipped == 1
    assert data.skipped == {"malformed row": (1, "line 1")}
    assert {s.shape for s in data.series} == {(45, 2)}
    assert np.bincount(data.labels.astype(int)).tolist() == [0] + [24] * 15
    second_line = path.read_text().splitlines()[1].split(",")
    np.testing.assert_array_equal(data.series[0][:, 0], [float(v) for v in second_line[0:90:2]])
    np.testing.assert_array_equal(data.series[0][:, 1], [float(v) for v in second_line[1:90:2]])


HEADER = """# a comment
@problemName Toy
@timeStamps false
@missing false
@univariate false
@dimensions 2
@equalLength true
@seriesLength 3
@classLabel true a b
@data
"""


def test_read_ts_round_trip(tmp_path):
    path = tmp_path / "toy.ts"
    path.write_text(HEADER + "1,2,3:4,5,6:a\n7,8,9:1,1,1:b\n")
    data = read_ts(path)
    assert data.name == "Toy" and data.classes == ("a", "b")
    np.testing.assert_array_equal(data.series[0], [[1, 4], [2, 5], [3, 6]])
    assert data.labels.tolist() == ["a", "b"]


@pytest.mark.parametrize(
    ("row", "message"),
    [
        ("1,2,3:4,5,6:c", "label 'c' is not one of"),
        ("1,2,3:a", "expected 2 channels"),
        ("1,2,3:4,5:a", "unequal length"),
        ("1,2,x:4,5,6:a", "expected a number, got 'x'"),
        ("1,2:4,5:a", "expected series length 3"),
    ],
)
def test_read_ts_names_file_and_line_of_bad_rows(tmp_path, row, message):
    path = tmp_path / "bad.ts"
    path.write_text(HEADER + "1,2,3:4,5,6:a\n" + row + "\n")
    with pytest.raises(FormatError, match=message) as info:
        read_ts(path)
    assert info.value.source == str(path) and info.value.location == "line 12"


def test_read_ts_header_errors(tmp_path):
    path = tmp_path / "h.ts"
    path.write_text("@problemName X\n")
    with pytest.raises(FormatError, match="no @data"):
        read_ts(path)
    path.write_text("@timeStamps true\n@data\n")
    with pytest.raises(FormatError, match="not supported"):
        read_ts(path)
    with pytest.raises(SourceNotFoundError):
        read_ts(tmp_path / "missing.ts")


def test_read_libras_skip_mode_counts_every_bad_row(tmp_path):
    good = ",".join(["0.5"] * 90) + ",3"
    path = tmp_path / "l.data"
    path.write_text("FIRST,SECOND\n" + good + "\n" + ",".join(["0.5"] * 90) + ",x\n")
    with pytest.raises(FormatError, match="line 1"):
        read_libras(path)
    data = read_libras(path, on_error="skip")
    assert len(data) == 1 and data.skipped == {"malformed row": (2, "line 1")}
