"""robomem.ros.recorder.LiveRecorder (no ROS needed): transforms and task events fed as
they would arrive live give the episodes that robomem's extraction cuts from the whole
log, and a recorder cut short keeps every task that had ended."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from robomem.extract import extract_trajectories
from robomem.io.knowrob import read_tasks
from robomem.io.motion import load_buffer, read_motion
from robomem.io.store import read_episodes
from robomem.ros.recorder import LiveRecorder, task_events

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENT = ROOT / "examples" / "data" / "sim" / "experiment-open"
FRAME, REFERENCE = "panda_hand", "panda_link0"


def feed(
    recorder: LiveRecorder,
    records: Any,
    events: list[tuple[float, str]],
    *,
    chunk: int = 500,
    stop_after: int | None = None,
) -> int:
    """Transforms in stream order, ``chunk`` at a time, each followed by the events up to
    its newest stamp and a poll; returns how many chunks were fed."""
    stamps, static = records.stamps, records.is_static
    parents, children = records.parents, records.children
    k_event = 0
    chunks = 0
    newest = -np.inf
    for lo in range(0, len(stamps), chunk):
        sl = slice(lo, lo + chunk)
        for flag in (True, False):
            pick = np.flatnonzero(static[sl] == flag) + lo
            if len(pick):
                recorder.add_transforms(
                    stamps[pick],
                    [parents[i] for i in pick],
                    [children[i] for i in pick],
                    records.translations[pick],
                    records.rotations[pick],
                    static=flag,
                )
        newest = max(newest, float(stamps[sl].max()) / 1e9)
        while k_event < len(events) and events[k_event][0] <= newest:
            recorder.event(events[k_event][1])
            k_event += 1
        recorder.poll()
        chunks += 1
        if stop_after is not None and chunks >= stop_after:
            return chunks
    for _, text in events[k_event:]:
        recorder.event(text)
    recorder.flush()
    return chunks


def test_live_episodes_are_the_episodes_cut_from_the_whole_log(tmp_path: Path) -> None:
    (motion,) = sorted(EXPERIMENT.glob("tf.json*"))
    records = read_motion(motion)
    tasks = read_tasks(EXPERIMENT / "task_log.owl")
    grasps = tasks.select(context="GRASP")
    assert len(grasps) >= 5
    buffer, _ = load_buffer([motion])
    whole = extract_trajectories(grasps, buffer, frame=FRAME, reference=REFERENCE)

    recorder = LiveRecorder(
        tmp_path / "live", frame=FRAME, reference=REFERENCE, contexts=["GRASP"], clock=lambda: 0.0
    )
    feed(recorder, records, task_events(list(tasks.tasks)))
    assert recorder.pending == 0
    live = {t.meta["task_id"]: t for t in read_episodes(tmp_path / "live")}
    assert sorted(live) == sorted(t.meta["task_id"] for t in whole.trajectories)
    for t in whole.trajectories:
        got = live[t.meta["task_id"]]
        np.testing.assert_array_equal(got.times, t.times)
        np.testing.assert_allclose(got.positions, t.positions, rtol=0, atol=1e-9)
        np.testing.assert_allclose(got.orientations, t.orientations, rtol=0, atol=1e-9)
        assert got.meta["outcome"] == t.meta["outcome"]
        assert got.meta["context"] == "GRASP"
    assert not recorder.skipped, recorder.skipped


def test_a_recorder_cut_short_keeps_every_task_that_had_ended(tmp_path: Path) -> None:
    (motion,) = sorted(EXPERIMENT.glob("tf.json*"))
    records = read_motion(motion)
    tasks = list(read_tasks(EXPERIMENT / "task_log.owl").tasks)
    recorder = LiveRecorder(
        tmp_path / "live", frame=FRAME, reference=REFERENCE, contexts=["GRASP"], clock=lambda: 0.0
    )
    chunks = feed(recorder, records, task_events(tasks), stop_after=len(records.stamps) // 1000)
    fed = slice(0, chunks * 500)
    newest = float(records.stamps[fed][~records.is_static[fed]].max()) / 1e9
    del recorder  # "killed": nothing flushed, nothing closed
    stored = {t.meta["task_id"] for t in read_episodes(tmp_path / "live")}
    grasps = [t for t in tasks if t.context == "GRASP"]
    ready = {t.id for t in grasps if t.end + 1.5 <= newest}  # transforms came past its end
    assert len(ready) >= 2
    assert stored == ready
    assert len(ready) < len(grasps)  # it was cut short


def test_bad_events_are_counted_with_why(tmp_path: Path) -> None:
    recorder = LiveRecorder(tmp_path / "live", frame=FRAME, reference=REFERENCE)
    for text in (
        "not json",
        "[1]",
        json.dumps({"event": "start", "id": "a"}),
        json.dumps({"event": "pause", "id": "a", "time": 1}),
        json.dumps({"event": "end", "id": "never-started", "time": 2.0}),
        json.dumps({"event": "start", "id": "b", "time": 1.0}),
        json.dumps({"event": "end", "id": "b", "time": 2.0, "outcome": "maybe"}),
    ):
        recorder.event(text)
    said = recorder.skipped.as_dict()
    assert sum(c for c, _ in said.values()) == 6
    assert said["task ended that was not seen to start"] == (1, "never-started")
    assert any("outcome must be succeeded" in why for why in said)
    assert recorder.pending == 0


def test_only_the_transforms_a_recorded_task_needs_are_kept(tmp_path: Path) -> None:
    recorder = LiveRecorder(
        tmp_path / "live", frame="hand", reference="base", contexts=["GRASP"], clock=lambda: 0.0
    )
    # a task of the whole run, of a kind not recorded: it must not hold every transform
    recorder.event(json.dumps({"event": "start", "id": "run", "context": "RUN", "time": 0.0}))
    for second in range(100):
        stamps = (second * 10**9 + np.arange(10) * 10**8).astype(np.int64)
        recorder.add_transforms(
            stamps,
            ["base"] * 10,
            ["hand"] * 10,
            np.zeros((10, 3)),
            np.tile([0, 0, 0, 1.0], (10, 1)),
        )
        recorder.poll()
    kept = sum(len(records) for records, _, _ in recorder._dynamic)
    assert kept <= 40  # about the last 2 s (lookback and a second), not 1,000 transforms
    recorder.event(json.dumps({"event": "end", "id": "run", "time": 100.0}))
    assert not recorder.skipped  # its end is known, not "never seen to start"
    assert recorder.pending == 0


def test_a_task_log_read_at_the_end_gives_the_episodes_of_the_whole_log(tmp_path: Path) -> None:
    # No events at all: CRAM's log is handed over once the transforms are in, as a robot
    # writes it at the end of its run; the recorder keeps the transforms for it.
    (motion,) = sorted(EXPERIMENT.glob("tf.json*"))
    records = read_motion(motion)
    tasks = read_tasks(EXPERIMENT / "task_log.owl")
    buffer, _ = load_buffer([motion])
    whole = extract_trajectories(
        tasks.select(context="GRASP"), buffer, frame=FRAME, reference=REFERENCE
    )
    span = float(records.stamps.max() - records.stamps.min()) / 1e9
    recorder = LiveRecorder(
        tmp_path / "live", frame=FRAME, reference=REFERENCE, contexts=["GRASP"],
        keep=span + 10, clock=lambda: 0.0,
    )  # fmt: skip
    # one GRASP's start came as an event; the log ends it
    first = min(tasks.select(context="GRASP"), key=lambda t: t.start)
    feed(recorder, records, [task_events([first])[0]])
    assert recorder.pending == 1
    # what is kept a while is kept compact (numpy columns, not a record a batch)
    from robomem.ros.recorder import _Columns

    assert any(isinstance(r, _Columns) for r, _, _ in recorder._dynamic)
    queued = recorder.add_tasks(list(tasks.tasks))
    assert queued == len(whole.trajectories) and recorder.pending == queued
    assert recorder.add_tasks(list(tasks.tasks)) == 0  # read again: nothing new
    recorder.flush()  # the last GRASP ends within the tail of the log
    assert recorder.pending == 0 and not recorder.skipped, recorder.skipped
    live = {t.meta["task_id"]: t for t in read_episodes(tmp_path / "live")}
    assert sorted(live) == sorted(t.meta["task_id"] for t in whole.trajectories)
    for t in whole.trajectories:
        got = live[t.meta["task_id"]]
        np.testing.assert_array_equal(got.times, t.times)
        np.testing.assert_allclose(got.positions, t.positions, rtol=0, atol=1e-9)
        assert got.meta["outcome"] == t.meta["outcome"]


def test_without_keep_a_late_task_log_finds_its_windows_gone_and_says_so(
    tmp_path: Path,
) -> None:
    (motion,) = sorted(EXPERIMENT.glob("tf.json*"))
    records = read_motion(motion)
    tasks = read_tasks(EXPERIMENT / "task_log.owl")
    recorder = LiveRecorder(
        tmp_path / "live", frame=FRAME, reference=REFERENCE, contexts=["GRASP"], clock=lambda: 0.0
    )
    feed(recorder, records, [])
    grasps = len(tasks.select(context="GRASP"))
    assert recorder.add_tasks(list(tasks.tasks)) == grasps
    done = recorder.flush()
    # only a task within the last seconds kept (lookback and a second) is still covered
    assert len(done.written) + len(done.skipped) == grasps and len(done.skipped) >= grasps - 1
    assert sum(c for c, _ in recorder.skipped.as_dict().values()) == len(done.skipped)
    gone = {"no transforms over its window", "window not covered by the transforms"}
    assert {why for _, why in done.skipped} <= gone
