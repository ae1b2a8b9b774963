"""Times given absolute or relative to the log, windows clipped to the chain's data."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import numpy as np
import pytest

from robomem._core import TransformBuffer, TransformRecords
from robomem.errors import UnknownFrameError, UsageError
from robomem.io.motion import load_buffer
from robomem.timespan import (
    TimeSpec,
    chain_span,
    log_span,
    parse_time,
    parse_window,
    resolve_window,
)

BUNDLED = Path(__file__).resolve().parents[1] / "examples" / "data" / "pr2-grasp"
NS = 1_000_000_000


def buffer_of(rows: list[tuple[str, str, int, bool]]) -> TransformBuffer:
    """A buffer of identity transforms: (parent, child, stamp ns, static)."""
    n = len(rows)
    records = TransformRecords(
        "made",
        np.array([r[2] for r in rows], dtype=np.int64),
        [r[0] for r in rows],
        [r[1] for r in rows],
        np.zeros((n, 3)),
        np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)),
        np.array([r[3] for r in rows], dtype=np.bool_),
        [f"row {k}" for k in range(n)],
    )
    buffer = TransformBuffer()
    buffer.extend(records)
    return buffer


# odom → base moves from 100 s to 110 s; base → arm from 102.5 s to 108 s; map → odom
# from 95 s to 120 s, so the log begins at 95 s.
ROWS = [
    *(("odom", "base", (100 + k) * NS, False) for k in range(11)),
    *(("base", "arm", int((102.5 + k * 0.5) * NS), False) for k in range(12)),
    ("map", "odom", 95 * NS, False),
    ("map", "odom", 120 * NS, False),
    ("arm", "tool", 0, True),
]


def test_plain_numbers_are_absolute_and_a_plus_counts_from_the_log_start():
    assert parse_time("1396512410.5") == TimeSpec(1396512410.5, relative=False)
    assert parse_time(" +10 ") == TimeSpec(10.0, relative=True)
    assert parse_time("+0.25").to_ns(7 * NS) == 7 * NS + NS // 4
    assert parse_time("930").to_ns(None) == 930 * NS
    assert parse_window("+10:+20") == (TimeSpec(10.0, True), TimeSpec(20.0, True))
    assert parse_window("930:+5") == (TimeSpec(930.0), TimeSpec(5.0, True))
    assert [str(t) for t in parse_window("1396512410.25:+10")] == ["1396512410.25", "+10"]
    for bad in ("ten", "++1", "+-1", "nan", "inf", ""):
        with pytest.raises(UsageError, match="seconds"):
            parse_time(bad)
    with pytest.raises(UsageError, match="START:END"):
        parse_window("10-20")
    with pytest.raises(UsageError, match="START <= END"):
        parse_window("+20:+10")
    with pytest.raises(UsageError, match="no moving frame"):
        parse_time("+1").to_ns(None)


def test_spans_of_the_log_and_of_a_chain():
    buffer = buffer_of(ROWS)
    assert log_span(buffer) is not None
    assert (log_span(buffer).first_ns, log_span(buffer).last_ns) == (95 * NS, 120 * NS)
    span = chain_span(buffer, "tool", "odom")  # through base → arm and odom → base
    assert (span.first_ns, span.last_ns) == (int(102.5 * NS), 108 * NS)
    assert span.duration == 5.5
    assert chain_span(buffer, "tool", "arm") is None  # static only
    with pytest.raises(UnknownFrameError, match="has 5 frames: arm, base, map, odom, tool"):
        chain_span(buffer, "tol", "odom")


def test_a_window_is_resolved_and_clipped_to_the_chain():
    buffer = buffer_of(ROWS)
    inside = resolve_window(buffer, "tool", "odom", TimeSpec(103), TimeSpec(104))
    assert (inside.start_ns, inside.end_ns, inside.clipped) == (103 * NS, 104 * NS, False)
    assert inside.describe_clipping() == ""
    relative = resolve_window(buffer, "tool", "odom", *parse_window("+8:+9.5"))
    assert (relative.start_ns, relative.end_ns) == (103 * NS, int(104.5 * NS))  # 95 s + …
    early = resolve_window(buffer, "tool", "odom", TimeSpec(102.32), TimeSpec(109))
    assert (early.start_ns, early.end_ns) == (int(102.5 * NS), 108 * NS)
    assert early.clipped_start == pytest.approx(0.18) and early.clipped_end == pytest.approx(1)
    said = early.describe_clipping()
    assert "clipped to the data of 'tool' in 'odom', 102.500 to 108.000" in said
    assert "began 0.180 s before its first stamp and ended 1.000 s after its last" in said
    whole = resolve_window(buffer, "tool", "odom")
    assert (whole.start_ns, whole.end_ns, whole.clipped) == (int(102.5 * NS), 108 * NS, False)
    static = resolve_window(buffer, "tool", "arm", TimeSpec(1), TimeSpec(2))
    assert (static.start_ns, static.end_ns) == (NS, 2 * NS)
    with pytest.raises(UsageError, match="static"):
        resolve_window(buffer, "tool", "arm")


def test_a_window_outside_the_data_says_the_log_span_and_how_to_count_from_it():
    buffer = buffer_of(ROWS)
    with pytest.raises(UsageError) as caught:
        resolve_window(buffer, "tool", "odom", TimeSpec(10), TimeSpec(20), label="--from 10")
    message = str(caught.value)
    assert message.startswith("--from 10 (10.000 to 20.000) is entirely before the data")
    assert "the log spans 95.000 to 120.000 (25.000 s)" in message
    assert "'tool' in 'odom' has data from 102.500 to 108.000 (5.500 s)" in message
    assert "a leading '+' means seconds after the log's first stamp (+10 is 105.000)" in message
    with pytest.raises(UsageError, match="entirely after"):
        resolve_window(buffer, "tool", "odom", *parse_window("+13.5:+14"))
    with pytest.raises(UsageError, match="ends before it starts"):
        resolve_window(buffer, "tool", "odom", TimeSpec(105), TimeSpec(1, relative=True))


def test_a_clipped_start_in_nanoseconds_stays_inside_once_in_microseconds():
    first = 1714741164_177519301  # a bag's header stamp, not a whole microsecond
    buffer = buffer_of([("odom", "base", first, False), ("odom", "base", first + NS, False)])
    win = resolve_window(buffer, "base", "odom", TimeSpec(1714741164.0), TimeSpec(1714741164.5))
    assert win.start_ns == first
    assert round(win.start * 1e6) * 1000 >= first  # as extraction rounds it
    assert round(win.end * 1e6) * 1000 <= win.end_ns


def test_relative_times_count_from_the_bundled_logs_first_stamp():
    with gzip.open(BUNDLED / "tf.json.gz", "rt") as stream:
        docs = [json.loads(line) for line in stream]
    first = min(  # the first stamp (ms) of the raw log's moving transforms, read by hand
        item["header"]["stamp"]["$date"]
        for doc in docs
        if doc["__topic"] == "/tf"
        for item in doc["transforms"]
    )
    buffer, _ = load_buffer([BUNDLED / "tf.json.gz"])
    win = resolve_window(buffer, "r_wrist_roll_link", "base_link", *parse_window("+10:+20"))
    assert (win.start_ns, win.end_ns) == (
        (first + 10_000) * 1_000_000,
        (first + 20_000) * 1_000_000,
    )
