"""Per-task trajectories against the generator's own forward kinematics."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from robomem.errors import ExtrapolationError, UnknownFrameError, UsageError
from robomem.extract import extract_trajectories
from robomem.io.knowrob import read_tasks
from robomem.io.motion import load_buffer
from robomem.model import Outcome, Task
from robomem.samples import REFERENCE_FRAME, WRIST_FRAME, SampleTruth, generate_experiment

BUNDLED = Path(__file__).resolve().parents[1] / "examples" / "data" / "pr2-grasp"


def extract(folder: Path, **kwargs):
    log = read_tasks(folder / "task_log.owl")
    buffer, _ = load_buffer([folder / "tf.json.gz"])
    grasps = log.select(context="GRASP")
    return grasps, extract_trajectories(
        grasps, buffer, frame=WRIST_FRAME, reference=REFERENCE_FRAME, **kwargs
    )


def check_against_truth(folder: Path) -> int:
    truth = SampleTruth.from_json((folder / "truth.json").read_text())
    _, result = extract(folder)
    assert [t.meta["task_id"] for t in result.trajectories] == [g.id for g in truth.grasps]
    checked = 0
    for traj in result.trajectories:
        wrist = truth.wrist[traj.meta["task_id"]]
        stamps_ms = np.round(traj.times * 1000).astype(np.int64)
        index = {int(s): k for k, s in enumerate(stamps_ms)}
        rows = [index[int(s)] for s in wrist.stamps_ms]  # every true stamp was sampled
        np.testing.assert_allclose(traj.positions[rows], wrist.positions, rtol=0, atol=1e-9)
        q = traj.orientations[rows] * np.sign(traj.orientations[rows, 3:4])
        np.testing.assert_allclose(q, wrist.orientations, rtol=0, atol=1e-9)
        checked += len(rows)
    return checked


def test_bundled_episodes_equal_the_generators_forward_kinematics():
    assert check_against_truth(BUNDLED) > 2000


def test_freshly_generated_episodes_too(tmp_path):
    generate_experiment(tmp_path, n_grasps=3, seed=11)
    assert check_against_truth(tmp_path) > 500


def test_trajectories_cover_the_window_and_carry_the_task():
    grasps, result = extract(BUNDLED)
    by_id = {g.id: g for g in grasps}
    for traj in result.trajectories:
        task = by_id[traj.meta["task_id"]]
        assert traj.times[0] == task.start and traj.times[-1] == task.end
        assert traj.frame == WRIST_FRAME and traj.reference == REFERENCE_FRAME
        assert traj.meta["context"] == "GRASP"
        assert traj.meta["outcome"] == task.outcome.label
        assert traj.meta["failures"] == list(task.outcome.failures)
        assert traj.meta["objects"] == list(task.objects)
        assert str(BUNDLED / "tf.json.gz") not in traj.meta["sources"]  # none passed here
    assert {t.meta["outcome"] for t in result.trajectories} == {"succeeded", "failed"}


def test_resampling_at_a_fixed_rate():
    grasps, result = extract(BUNDLED, rate=10.0)
    traj = result.trajectories[0]
    steps = np.diff(traj.times)
    np.testing.assert_allclose(steps[:-1], 0.1, atol=1e-6)
    assert 0 < steps[-1] <= 0.1 + 1e-6
    assert traj.times[0] == grasps[0].start and traj.times[-1] == grasps[0].end


def test_lookback_bounds_how_old_the_state_in_force_may_be():
    log = read_tasks(BUNDLED / "task_log.owl")
    buffer, _ = load_buffer([BUNDLED / "tf.json.gz"])
    first, last = buffer.time_range()
    late = Task("late", "CRAMAction", "GRASP", last - 1.0, last + 0.5, Outcome(True))
    # 0.5 s past the log's end: in force with the default 1 s lookback, not with 0.1 s.
    ok = extract_trajectories([late], buffer, frame=WRIST_FRAME, reference=REFERENCE_FRAME)
    assert len(ok.trajectories) == 1
    with pytest.raises(ExtrapolationError, match=r"task late .*into the future"):
        extract_trajectories(
            [late], buffer, frame=WRIST_FRAME, reference=REFERENCE_FRAME, lookback=0.1
        )
    early = Task("early", "CRAMAction", "GRASP", first - 5.0, first + 1.0, Outcome(True))
    result = extract_trajectories(
        [early, *log.select(context="GRASP")[:1]],
        buffer,
        frame=WRIST_FRAME,
        reference=REFERENCE_FRAME,
        on_error="skip",
    )
    assert len(result.trajectories) == 1
    assert result.skipped == {"window not covered by the motion log": (1, "early")}


def test_bad_frames_and_arguments():
    log = read_tasks(BUNDLED / "task_log.owl")
    buffer, _ = load_buffer([BUNDLED / "tf.json.gz"])
    grasps = log.select(context="GRASP")
    with pytest.raises(UnknownFrameError, match="r_gripper"):
        extract_trajectories(grasps, buffer, frame="r_gripper", reference="base_link")
    with pytest.raises(UsageError, match="lookback"):
        extract_trajectories(grasps, buffer, frame=WRIST_FRAME, reference="base_link", lookback=-1)
    with pytest.raises(UsageError, match="rate"):
        extract_trajectories(grasps, buffer, frame=WRIST_FRAME, reference="base_link", rate=0)


def test_an_unknown_frame_is_told_with_every_frame_of_the_tree():
    import gzip
    import json

    frames = set()  # from the raw log: every parent and child named
    with gzip.open(BUNDLED / "tf.json.gz", "rt") as stream:
        for line in stream:
            for item in json.loads(line)["transforms"]:
                frames |= {item["header"]["frame_id"].lstrip("/"), item["child_frame_id"][1:]}
    assert len(frames) == 17  # more than the dozen the core's own message names
    log = read_tasks(BUNDLED / "task_log.owl")
    buffer, _ = load_buffer([BUNDLED / "tf.json.gz"])
    with pytest.raises(UnknownFrameError) as caught:
        extract_trajectories(
            log.select(context="GRASP"), buffer, frame="r_wrist_rol_link", reference="base_link"
        )
    message = str(caught.value)
    assert message.startswith("unknown frame 'r_wrist_rol_link': did you mean 'r_wrist_roll_link'")
    listed = message.split(" frames: ", 1)[1].split(", ")
    assert listed == sorted(frames) and "more" not in message


def test_a_very_large_tree_names_how_many_frames_are_not_listed():
    from robomem._core import TransformBuffer, TransformRecords
    from robomem.extract import FRAMES_SHOWN, check_frames

    n = FRAMES_SHOWN + 7
    children = [f"link_{k:03d}" for k in range(n)]
    records = TransformRecords(
        "made",
        np.zeros(n, dtype=np.int64),
        ["root"] * n,
        children,
        np.zeros((n, 3)),
        np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)),
        np.ones(n, dtype=np.bool_),
        [f"row {k}" for k in range(n)],
    )
    buffer = TransformBuffer()
    buffer.extend(records)
    check_frames(buffer, "link_000", "/root")  # known frames pass, a leading '/' ignored
    expected = rf"has {n + 1} frames: .*, and {n + 1 - FRAMES_SHOWN} more \(`robomem info"
    with pytest.raises(UnknownFrameError, match=expected):
        check_frames(buffer, "link_000", "nowhere")
