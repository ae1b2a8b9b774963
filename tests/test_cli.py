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
    # the two failed grasps are among the nine already: not stored again
    assert "skipped 2 already in the store" in " ".join(again.stdout.split())
    assert len(read_episodes(out)) == 9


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
    # every task skipped: nothing extracted is not success, and no store is made
    assert skipped.exit_code == 1
    assert "none of the 3 tasks chosen could be extracted" in " ".join(skipped.output.split())
    assert "skipped 3 records: 3 window not covered by the motion log" in " ".join(
        skipped.output.split()
    )
    assert not (tmp_path / "b").exists()


def test_errors_are_one_line_and_exit_1(tmp_path):
    missing = tmp_path / ("a-long-folder-name-" * 6) / "missing.owl"
    result = run("tasks", missing)
    assert result.exit_code == 1
    # one line, the path whole however long (not folded at the console's width)
    assert result.output.startswith("error: ") and result.output.count("\n") == 1
    assert str(missing) in result.output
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


# --- nothing stored twice, nothing invented ------------------------------------------------

PR2 = ["--frame", "r_wrist_roll_link", "--reference", "base_link"]


def said(text: str) -> str:
    """``text`` with rich's line wrapping undone."""
    return " ".join(text.split())


def first_moving_stamp(tfjson: Path) -> float:
    """The log's first stamp (s) of a /tf transform, read by hand."""
    import gzip

    with gzip.open(tfjson, "rt") as stream:
        docs = [json.loads(line) for line in stream]
    return min(
        item["header"]["stamp"]["$date"] / 1000
        for doc in docs
        if doc["__topic"] == "/tf"
        for item in doc["transforms"]
    )


def test_trajectory_takes_seconds_into_the_log_with_a_plus():
    log = BUNDLED / "tf.json.gz"
    first = first_moving_stamp(log)
    args = ["trajectory", log, "--frame", "r_wrist_roll_link", "--reference", "base_link"]
    result = run(*args, "--from", "+10", "--to", "+11", "--rate", "10")
    assert result.exit_code == 0, result.output
    times = [float(line.split()[0]) for line in result.stdout.splitlines()[1:]]
    np.testing.assert_allclose(times, first + 10 + np.arange(11) / 10, atol=1e-6)
    # The README's old form: plain numbers are absolute stamps, far before this log.
    old = run(*args, "--from", "10", "--to", "20")
    assert old.exit_code == 1
    message = said(old.stderr)
    assert "--from 10 --to 20 (10.000 to 20.000) is entirely before the data" in message
    assert f"the log spans {first:.3f} to 1396512641.089 (241.000 s)" in message
    assert f"a leading '+' means seconds after the log's first stamp (+10 is {first + 10:.3f})" in (
        message
    )
    assert run(*args, "--from", "ten").exit_code == 1


def test_trajectory_reaching_outside_the_data_is_clipped_and_says_so():
    log = BUNDLED / "tf.json.gz"
    first = first_moving_stamp(log)
    result = run(
        "trajectory",
        log,
        "--frame",
        "r_wrist_roll_link",
        "--reference",
        "base_link",
        "--from",
        f"{first - 0.18:.3f}",
        "--to",
        f"{first + 0.5:.3f}",
        "--csv",
    )
    assert result.exit_code == 0, result.output
    rows = result.stdout.splitlines()[1:]
    assert float(rows[0].split(",")[0]) == pytest.approx(first, abs=1e-6)
    assert float(rows[-1].split(",")[0]) == pytest.approx(first + 0.5, abs=1e-6)
    assert "began 0.180 s before its first stamp" in said(result.stderr)


def test_ingest_windows_relative_and_clipped(tmp_path):
    bag = need_shared("bags", "nav2_turtlebot.mcap")
    from rosbags.highlevel import AnyReader

    stamps: dict[str, list[float]] = {}  # per child frame on /tf, read by hand
    with AnyReader([bag]) as reader:
        tf = [c for c in reader.connections if c.topic == "/tf"]
        for conn, _, raw in reader.messages(connections=tf):
            for item in reader.deserialize(raw, conn.msgtype).transforms:
                stamp = item.header.stamp.sec + item.header.stamp.nanosec * 1e-9
                stamps.setdefault(item.child_frame_id, []).append(stamp)
    first = min(stamps["base_link"])  # odom → base_link: the chain's data begins
    log_first = min(min(v) for v in stamps.values())  # what +SECONDS counts from
    args = ["ingest", bag, "--frame", "base_link", "--reference", "odom"]
    start = f"{first - 0.18:.3f}"
    result = run(*args, "--window", f"{start}:940", "--window", "+10:+20", "-o", tmp_path / "e")
    assert result.exit_code == 0, result.output
    assert f"--window {start}:940 clipped to the data of 'base_link' in 'odom'" in said(
        result.stderr
    )
    assert "began 0.180 s before its first stamp" in said(result.stderr)
    episodes = read_episodes(tmp_path / "e")
    spans = [(e.times[0], e.times[-1]) for e in episodes]
    assert spans == [
        pytest.approx((first, 940.0), abs=1e-6),
        pytest.approx((log_first + 10, log_first + 20), abs=1e-6),
    ]
    outside = run(*args, "--window", "10:20", "-o", tmp_path / "f")
    assert outside.exit_code == 1
    message = said(outside.stderr)
    assert "--window 10:20 (10.000 to 20.000) is entirely before the data" in message
    assert f"the log spans {log_first:.3f} to" in message and "leading '+'" in message


def test_an_unknown_frame_lists_every_frame():
    result = run(
        "trajectory", BUNDLED / "tf.json.gz", "--frame", "gripper", "--reference", "base_link"
    )
    assert result.exit_code == 1
    message = said(result.stderr)
    listed = message.split(" frames: ", 1)[1].split(", ")
    info = run("info", BUNDLED / "tf.json.gz", "--json")
    assert listed == json.loads(info.stdout)["frames"] and len(listed) == 17


def test_info_says_what_each_log_holds():
    import re

    owl = BUNDLED / "task_log.owl"
    text = owl.read_text()
    grasps = len(re.findall(r"taskContext[^>]*>GRASP<", text))
    result = run("info", BUNDLED / "tf.json.gz", owl)
    assert result.exit_code == 0, result.output
    out = result.stdout
    motion, tasks = out.split("\n\n")
    lines = motion.splitlines()
    assert lines[0] == f"{BUNDLED / 'tf.json.gz'}: motion log (tf.json)"
    assert lines[1] == "time span: 1396512400.089 to 1396512641.089 (241.000 s)"
    assert "17 frames, 16 edges (3 static, 13 moving); root odom_combined" in lines[2]
    tree = lines[lines.index("frames:") + 1 :]
    assert tree[0].strip() == "odom_combined" and len(tree) == 17
    assert re.search(r"└─ r_wrist_roll_link +moving: \d+ transforms, [\d.]+ Hz$", tree[-1])
    assert tasks.splitlines()[0] == f"{owl}: task log (KnowRob OWL)"
    row = next(line.split() for line in tasks.splitlines() if line.split()[:1] == ["GRASP"])
    assert row[:3] == ["GRASP", "CRAMAction", str(grasps)]
    assert int(row[3]) + int(row[4]) == grasps
    as_json = run("info", "--json", BUNDLED / "tf.json.gz", owl)
    objects = [json.loads(line) for line in as_json.stdout.splitlines()]
    assert [o["kind"] for o in objects] == ["motion", "tasks"]
    assert objects[0]["duration"] == pytest.approx(241.0)
    missing = run("info", BUNDLED / "nothing.bag")
    assert missing.exit_code == 1 and "nothing.bag" in missing.stderr


def test_ingesting_again_stores_nothing_twice_and_says_so(tmp_path):
    out = tmp_path / "episodes"
    first = run("ingest", BUNDLED, "--task", "GRASP", *PR2, "-o", out)
    assert first.exit_code == 0, first.output
    again = run("ingest", BUNDLED, "--task", "GRASP", *PR2, "-o", out)
    assert again.exit_code == 0, again.output
    assert "wrote 0 trajectories" in said(again.stdout)
    assert "skipped 9 already in the store" in said(again.stdout)
    stored = read_episodes(out)
    ids = [e.meta["task_id"] for e in stored]
    assert len(ids) == 9 and len(set(ids)) == 9
    # the same folder named twice in one call: each episode written once
    both = run("ingest", BUNDLED, BUNDLED, "--task", "GRASP", *PR2, "-o", tmp_path / "both")
    assert both.exit_code == 0, both.output
    assert len(read_episodes(tmp_path / "both")) == 9
    assert "9 given more than once" in said(both.stdout)
    # --mode replace: the new copies replace the stored ones
    replaced = run("ingest", BUNDLED, "--task", "GRASP", *PR2, "-o", out, "--mode", "replace")
    assert replaced.exit_code == 0, replaced.output
    assert "wrote 9 trajectories" in said(replaced.stdout)
    assert "replaced 9" in said(replaced.stdout)
    assert sorted(e.meta["task_id"] for e in read_episodes(out)) == sorted(ids)


def test_window_episodes_have_an_unknown_outcome_and_ids_unique_per_source(tmp_path):
    other = tmp_path / "other"
    other.mkdir()
    copy = other / "tf.json.gz"
    copy.write_bytes((BUNDLED / "tf.json.gz").read_bytes())  # the same name, another file
    windows = ["--window", "1396512410:1396512415", "--window", "1396512420:1396512425.5"]
    out = tmp_path / "episodes"
    for log in (BUNDLED / "tf.json.gz", copy):
        result = run("ingest", log, *windows, *PR2, "-o", out)
        assert result.exit_code == 0, result.output
    episodes = read_episodes(out)
    assert len(episodes) == 4
    assert {e.meta["outcome"] for e in episodes} == {"unknown"}
    assert {e.meta["task_type"] for e in episodes} == {"TimeWindow"}
    ids = [e.meta["task_id"] for e in episodes]
    assert len(set(ids)) == 4  # two logs named tf.json.gz, two windows each
    assert all(i.startswith("tf-") for i in ids)
    assert ids[0].endswith("@1396512410-1396512415")
    assert ids[1].endswith("@1396512420-1396512425.5")
    again = run("ingest", copy, *windows, *PR2, "-o", out)  # the ids are stable
    assert again.exit_code == 0, again.output
    assert "skipped 2 already in the store" in said(again.stdout)
    assert len(read_episodes(out)) == 4
    refused = run("ingest", copy, *windows, *PR2, "-o", out, "--outcome", "succeeded")
    assert refused.exit_code == 1 and "unknown outcome" in said(refused.stderr)


# --- empty results are not success; failures leave nothing behind -------------------------


def test_a_context_is_matched_ignoring_case_only_when_one_matches(tmp_path):
    out = tmp_path / "episodes"
    lower = run("ingest", BUNDLED, "--task", "grasp", *PR2, "-o", out)
    assert lower.exit_code == 0, lower.output
    assert "using the context GRASP" in said(lower.stderr)
    assert "wrote 9 trajectories" in said(lower.stdout)
    none = run("ingest", BUNDLED, "--task", "NOSUCH", *PR2, "-o", tmp_path / "none")
    assert none.exit_code == 1
    assert "no task of that context" in said(none.stderr)
    assert "GRASP (9)" in said(none.stderr) and "PUTDOWN (7)" in said(none.stderr)
    assert not (tmp_path / "none").exists()
    log = BUNDLED / "task_log.owl"
    listed = run("tasks", log, "--context", "grasp")
    assert listed.exit_code == 0, listed.output
    assert len(listed.stdout.splitlines()) == 1 + 9
    missing = run("tasks", log, "--context", "NOSUCH")
    assert missing.exit_code == 1 and "GRASP (9)" in said(missing.stderr)
    empty = run("tasks", log, "--context", "GRASP", "--type", "NoSuchType")
    assert empty.exit_code == 1 and "none of its" in said(empty.stderr)


def test_ingest_that_extracts_nothing_fails_and_writes_nothing(tmp_path):
    out = tmp_path / "deep" / "episodes"
    result = run("ingest", BUNDLED, "--task", "GRASP", "--type", "NoSuchType", *PR2, "-o", out)
    assert result.exit_code == 1
    assert "nothing to write" in said(result.stderr)
    assert not (tmp_path / "deep").exists()


def test_report_refuses_an_empty_store_or_a_kb_of_another_store(tmp_path):
    from robomem.average import stereotype
    from robomem.io.store import write_episodes
    from robomem.kb import MotionKB

    store = tmp_path / "episodes"
    assert run("ingest", BUNDLED, "--task", "GRASP", *PR2, "-o", store).exit_code == 0
    members = read_episodes(store)[:3]
    kb = tmp_path / "other.sqlite"
    with MotionKB(kb) as motions:  # learned from episodes the store below does not hold
        motions.add(
            stereotype(members),
            task="GRASP",
            frame="r_wrist_roll_link",
            reference="base_link",
        )
    empty = tmp_path / "empty"
    write_episodes(empty, [])
    result = run("report", empty, "--kb", kb, "-o", tmp_path / "r1")
    assert result.exit_code == 1 and "nothing to report on" in said(result.stderr)
    assert not (tmp_path / "r1").exists()
    windows = tmp_path / "windows"
    cut = run("ingest", BUNDLED / "tf.json.gz", "--window", "1396512410:1396512415",
              "--task", "GRASP", *PR2, "-o", windows)  # fmt: skip
    assert cut.exit_code == 0, cut.output
    result = run("report", windows, "--kb", kb, "-o", tmp_path / "r2")
    assert result.exit_code == 1
    assert "none of the 3 episodes its motions were learned from" in said(result.stderr)
    assert not (tmp_path / "r2").exists()
    result = run("report", store, "--kb", tmp_path / "missing.sqlite", "-o", tmp_path / "r3")
    assert result.exit_code == 1 and "no such motion KB" in said(result.stderr)
    assert not (tmp_path / "r3").exists()


def test_a_failed_simulation_leaves_nothing_it_wrote(tmp_path, monkeypatch):
    pytest.importorskip("pybullet")
    from robomem.errors import UsageError

    def half_done(folder, **_: object):
        (Path(folder) / "experiment-000").mkdir(parents=True)
        (Path(folder) / "experiment-000" / "task_log.owl").write_text("<rdf/>")
        raise UsageError("the simulation stopped")

    monkeypatch.setattr("robomem.sim.experiment.simulate", half_done)
    result = run("simulate", "-o", tmp_path / "new", "--episodes", "2")
    assert result.exit_code == 1 and "the simulation stopped" in said(result.stderr)
    assert not (tmp_path / "new").exists()
    kept = tmp_path / "kept"
    kept.mkdir()
    (kept / "notes.txt").write_text("mine")
    result = run("simulate", "-o", kept, "--episodes", "2")
    assert result.exit_code == 1
    assert sorted(p.name for p in kept.iterdir()) == ["notes.txt"]


def test_ros_serve_without_rospy_says_how_to_get_it(tmp_path: Path) -> None:
    import importlib.util

    if importlib.util.find_spec("rospy") is not None:
        pytest.skip("rospy is importable here: tests/ros/ run the node")
    args = ["ros", "serve", "--kb", str(tmp_path / "m.sqlite"), "--task", "GRASP"]
    result = runner.invoke(app, [*args, "--frame", "hand", "--reference", "base"])
    assert result.exit_code == 1
    said = " ".join((result.stderr or result.output).split())
    assert "robomem ros needs rospy" in said and "--system-site-packages" in said


def test_ingest_and_learn_without_a_scheduler_never_import_dask(tmp_path: Path) -> None:
    import subprocess
    import sys

    script = f"""
import sys
from robomem.cli import main
for argv in (
    ["ingest", {str(BUNDLED)!r}, "--task", "GRASP", *{PR2!r}, "-o", {str(tmp_path / "e")!r}],
    ["learn", {str(tmp_path / "e")!r}, "--kb", {str(tmp_path / "kb.sqlite")!r}],
):
    sys.argv = ["robomem", *argv]
    try:
        main()
    except SystemExit as exit:
        assert not exit.code, exit.code
loaded = sorted(m for m in sys.modules if m.split(".")[0] in ("dask", "distributed"))
assert not loaded, loaded
assert "robomem.distributed" not in sys.modules
print("no dask")
"""
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=300, check=False
    )
    assert done.returncode == 0, done.stderr
    assert "no dask" in done.stdout and "stored motion" in done.stdout


def _without_failure_individuals(folder: Path) -> Path:
    """The bundled experiment with its task log's failure individuals removed, as the
    PR2 dough-rolling logs of the public collection were written: the tasks name
    failures (``caughtFailure``, ``eventFailure``) that the file never defines."""
    text = (BUNDLED / "task_log.owl").read_text(encoding="utf-8")
    head, rest = text.split("    <!-- Failure Individuals -->", 1)
    tail = rest[rest.index("    <!-- Timepoint Individuals -->") :]
    folder.mkdir()
    (folder / "task_log.owl").write_text(head + tail, encoding="utf-8")
    (folder / "tf.json.gz").symlink_to(BUNDLED / "tf.json.gz")
    return folder


def test_logs_naming_undefined_failures_read_by_default(tmp_path):
    run_ = _without_failure_individuals(tmp_path / "run")
    log = run_ / "task_log.owl"
    # the oracle: the whole log, whose failures are all ManipulationPoseUnreachable
    whole = [
        json.loads(x) for x in run("tasks", BUNDLED / "task_log.owl", "--json").stdout.splitlines()
    ]
    result = run("tasks", log, "--json")
    assert result.exit_code == 0, result.output
    rows = [json.loads(x) for x in result.stdout.splitlines()]
    assert len(rows) == len(whole) > 0
    for got, want in zip(rows, whole, strict=True):
        assert (got["id"], got["outcome"], got["start"], got["end"]) == (
            want["id"],
            want["outcome"],
            want["start"],
            want["end"],
        )
        assert set(want["failures"]) <= {"ManipulationPoseUnreachable"}
        assert got["failures"] == (["unknown"] if want["failures"] else [])
    assert sum(r["outcome"] == "failed" for r in rows) > 0
    assert said(result.stderr) == (
        "read 4 things the logs leave out as unknown: 4 failures without a class in this "
        "file (read as class 'unknown') (first at line 631 (PerformOnProcessModule_Qk5KbDXx): "
        "PerformOnProcessModule_Qk5KbDXx_failure_0)"
    )

    strict = run("tasks", log, "--strict")
    assert strict.exit_code == 1
    assert "failure 'PerformOnProcessModule_Qk5KbDXx_failure_0' is not defined" in said(
        strict.output
    )
    skipped = run("tasks", log, "--strict", "--on-error", "skip", "--json")
    assert skipped.exit_code == 0, skipped.output
    assert "undefined failure" in said(skipped.stderr)
    assert len(skipped.stdout.splitlines()) < len(rows)

    outcomes = run("outcomes", log, "--json")
    assert outcomes.exit_code == 0, outcomes.output
    assert "4 failures without a class" in said(outcomes.stderr)
    assert run("outcomes", log, "--strict").exit_code == 1
    assert run("outcomes", log, "--strict", "--on-error", "skip").exit_code == 0

    out = tmp_path / "episodes"
    ingest = ["--task", "GRASP", "--frame", "r_wrist_roll_link", "--reference", "base_link"]
    result = run("ingest", run_, *ingest, "-o", out)
    assert result.exit_code == 0, result.output
    assert "4 failures without a class" in said(result.stderr)
    assert f"{log}, line 631" in said(result.stderr)
    reference = run("ingest", BUNDLED, *ingest, "-o", tmp_path / "reference")
    assert reference.exit_code == 0, reference.output
    got = {e.meta["task_id"]: e for e in read_episodes(out)}
    want = {e.meta["task_id"]: e for e in read_episodes(tmp_path / "reference")}
    assert sorted(got) == sorted(want) and len(got) == 9
    for key, episode in got.items():
        assert episode.meta["outcome"] == want[key].meta["outcome"]
        assert episode.meta["escaped"] == ["unknown"] * len(want[key].meta["escaped"])
        assert np.array_equal(episode.positions, want[key].positions)
