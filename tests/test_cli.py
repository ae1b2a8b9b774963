"""The robomem command, run as a user runs it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from robomem.cli import app
from robomem.io.store import read_episodes

ROOT = Path(__file__).resolve().parents[1]
BUNDLED = ROOT / "examples" / "data" / "pr2-grasp"
SHARED = ROOT.parent / "shared" / "data"

runner = CliRunner()


def run(*args: str):
    return runner.invoke(app, [str(a) for a in args])


def need_shared(*parts: str) -> Path:
    path = SHARED.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"{path} is absent (../shared is not beside this checkout)")
    return path


def test_tasks_lists_the_real_pr2_log():
    log = need_shared("knowrob", "pick-and-place", "cram_log.owl")
    result = run("tasks", log, "--type", "CRAMAction", "--json")
    assert result.exit_code == 0, result.output
    rows = [json.loads(line) for line in result.stdout.splitlines()]
    assert len(rows) == 12
    grasp = next(r for r in rows if r["id"] == "CRAMAction_487HDNIf")
    assert (grasp["context"], grasp["start"], grasp["end"]) == ("GRASP", 1396512489.0, 1396512505.0)
    assert sorted(r["context"] for r in rows).count("PUTDOWN") == 4
    text = run("tasks", log, "--context", "GRASP").stdout.splitlines()
    assert text[0].split() == [
        "id",
        "type",
        "context",
        "start",
        "end",
        "outcome",
        "failures",
        "parent",
    ]
    assert len(text) == 4
    assert text[1].split()[:5] == [
        "CRAMAction_487HDNIf",
        "CRAMAction",
        "GRASP",
        "1396512489.000",
        "1396512505.000",
    ]


def test_trajectory_of_a_bag_matches_an_independent_composition():
    bag = need_shared("bags", "tf_example.bag")
    result = run("trajectory", bag, "--frame", "base_link", "--reference", "odom", "--csv")
    assert result.exit_code == 0, result.output
    lines = result.stdout.splitlines()
    assert lines[0] == "t,x,y,z,qx,qy,qz,qw"
    rows = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    assert len(rows) == 517  # one row a stamp of odom → base_footprint

    from rosbags.highlevel import AnyReader

    raw, static = [], None
    with AnyReader([bag]) as reader:
        for conn, _, data in reader.messages():
            for t in reader.deserialize(data, conn.msgtype).transforms:
                tr, ro = t.transform.translation, t.transform.rotation
                m = np.eye(4)
                m[:3, :3] = Rotation.from_quat([ro.x, ro.y, ro.z, ro.w]).as_matrix()
                m[:3, 3] = [tr.x, tr.y, tr.z]
                if conn.topic == "/tf_static":
                    static = m
                else:
                    raw.append((t.header.stamp.sec + t.header.stamp.nanosec * 1e-9, m))
    raw.sort(key=lambda x: x[0])
    for row, (t, m) in zip(rows, raw, strict=True):
        expected = m @ static  # odom ← base_footprint ← base_link
        assert abs(row[0] - t) < 1e-6
        np.testing.assert_allclose(row[1:4], expected[:3, 3], atol=1e-9)
        np.testing.assert_allclose(
            Rotation.from_quat(row[4:]).as_matrix(), expected[:3, :3], atol=1e-9
        )


def test_trajectory_window_and_plain_output():
    result = run(
        "trajectory",
        BUNDLED / "tf.json.gz",
        "--frame",
        "r_wrist_roll_link",
        "--reference",
        "base_link",
        "--from",
        "1396512410",
        "--to",
        "1396512411",
        "--rate",
        "10",
    )
    assert result.exit_code == 0, result.output
    lines = result.stdout.splitlines()
    assert lines[0].split() == ["t", "x", "y", "z", "qx", "qy", "qz", "qw"]
    times = [float(line.split()[0]) for line in lines[1:]]
    np.testing.assert_allclose(times, 1396512410 + np.arange(11) / 10, atol=1e-6)


def test_ingest_an_experiment_folder_into_a_store(tmp_path):
    out = tmp_path / "episodes"
    result = run(
        "ingest",
        BUNDLED,
        "--task",
        "GRASP",
        "--frame",
        "r_wrist_roll_link",
        "--reference",
        "base_link",
        "-o",
        out,
    )
    assert result.exit_code == 0, result.output
    assert "wrote 9 trajectories" in result.stdout
    episodes = read_episodes(out)
    assert len(episodes) == 9
    assert {e.meta["context"] for e in episodes} == {"GRASP"}
    assert all(str(BUNDLED / "tf.json.gz") in e.meta["sources"] for e in episodes)
    again = run(
        "ingest",
        BUNDLED,
        "--task",
        "GRASP",
        "--outcome",
        "failed",
        "--frame",
        "r_wrist_roll_link",
        "--reference",
        "base_link",
        "-o",
        out,
    )
    assert again.exit_code == 0, again.output
    assert len(read_episodes(out)) == 9 + 2  # appended: the two failed grasps


def test_ingest_a_bag_alone_with_windows(tmp_path):
    bag = need_shared("bags", "nav2_turtlebot.mcap")
    result = run(
        "ingest",
        bag,
        "--window",
        "930:940",
        "--window",
        "950:955.5",
        "--frame",
        "base_link",
        "--reference",
        "odom",
        "-o",
        tmp_path / "ep",
    )
    assert result.exit_code == 0, result.output
    episodes = read_episodes(tmp_path / "ep")
    assert [(e.times[0], e.times[-1]) for e in episodes] == [(930.0, 940.0), (950.0, 955.5)]


def test_ingest_a_bag_with_a_task_log_reports_uncovered_tasks(tmp_path):
    bag = need_shared("bags", "tf_example.bag")
    log = need_shared("knowrob", "pick-and-place", "cram_log.owl")
    args = ["ingest", bag, log, "--task", "GRASP", "--frame", "base_link", "--reference", "odom"]
    failed = run(*args, "-o", tmp_path / "a")
    assert failed.exit_code == 1
    assert "task CRAMAction_487HDNIf" in failed.output and "extrapolation" in failed.output
    skipped = run(*args, "-o", tmp_path / "b", "--on-error", "skip")
    assert skipped.exit_code == 0, skipped.output
    assert "skipped 3 records: 3 window not covered by the motion log" in skipped.output


def test_errors_are_one_line_and_exit_1(tmp_path):
    result = run("tasks", tmp_path / "missing.owl")
    assert result.exit_code == 1
    assert "error:" in result.output and "missing.owl" in result.output
    assert "Traceback" not in result.output
    bad = tmp_path / "bad.json"
    bad.write_text("{oops\n")
    result = run("trajectory", bad, "--frame", "a", "--reference", "b")
    assert result.exit_code == 1 and "line 1: malformed JSON" in result.output
    result = run(
        "ingest",
        bad,
        "--frame",
        "a",
        "--reference",
        "b",
        "-o",
        tmp_path / "o",
        "--window",
        "5:1",
    )
    assert result.exit_code == 1 and "START <= END" in result.output
