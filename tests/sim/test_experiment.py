"""Simulated experiments, read back through robomem's own ingestion."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("pybullet")
pytest.importorskip("ompl")

from lxml import etree
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from robomem.cli import app
from robomem.extract import extract_trajectories
from robomem.io.knowrob import read_tasks
from robomem.io.motion import load_buffer
from robomem.sim.experiment import simulate_experiment


@pytest.fixture(scope="module")
def experiment(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sim") / "experiment"
    return simulate_experiment(folder, scene="cluttered", episodes=4, seed=5)


@pytest.mark.parametrize("source", ["tf.json.gz", "bags/motion.mcap", "bags/motion.bag"])
def test_ingested_gripper_equals_the_simulators_record(experiment, source):
    buffer, skipped = load_buffer([experiment.folder / source])
    assert not skipped
    checked = 0
    for ep in experiment.episodes:
        record = ep.record
        poses = buffer.lookup_many_ns("panda_hand", "panda_link0", np.asarray(record["stamps"]))
        np.testing.assert_allclose(poses[:, :3], record["positions"], rtol=0, atol=1e-6)
        q = poses[:, 3:] * np.sign(poses[:, 6:7])
        np.testing.assert_allclose(q, record["orientations"], rtol=0, atol=1e-6)
        checked += len(poses)
    assert checked > 300


def test_extracted_grasps_follow_the_record_and_the_task_log(experiment):
    log = read_tasks(experiment.folder / "task_log.owl")
    grasps = log.select(context="GRASP")
    assert [g.id for g in grasps] == experiment.grasp_ids
    truth = json.loads((experiment.folder / "truth.json").read_text())["episodes"]
    for grasp, ep, t in zip(grasps, experiment.episodes, truth, strict=True):
        assert grasp.outcome.succeeded == ep.succeeded
        assert t["outcome"] == grasp.outcome.label and t["strategy"] == ep.strategy
        if ep.failure:
            assert ep.failure in grasp.outcome.failures
    buffer, _ = load_buffer([experiment.folder / "tf.json.gz"])
    result = extract_trajectories(grasps, buffer, frame="panda_hand", reference="panda_link0")
    for traj, ep in zip(result.trajectories, experiment.episodes, strict=True):
        stamps = np.round(traj.times * 1e3).astype(np.int64) * 1_000_000
        index = {int(s): k for k, s in enumerate(np.asarray(ep.record["stamps"]))}
        rows = [index[int(s)] for s in stamps]
        np.testing.assert_allclose(traj.positions, ep.record["positions"][rows], atol=1e-6)


def test_perceived_object_pose_is_logged_as_a_knowrob_matrix(experiment):
    tree = etree.parse(str(experiment.folder / "task_log.owl"))
    ns = {
        "knowrob": "http://knowrob.org/kb/knowrob.owl#",
        "rdf": "http://www.w3.org/1999/02/22-rdf-syntax-ns#",
    }
    matrices = [el for el in tree.iter() if el.find("knowrob:m03", ns) is not None]
    truth = json.loads((experiment.folder / "truth.json").read_text())["episodes"]
    seen = [t for t in truth if t["failure"] != "ObjectNotFound"]
    assert len(matrices) == len(seen) > 0
    for el, t in zip(matrices, seen, strict=True):
        m = np.array(
            [[float(el.find(f"knowrob:m{r}{c}", ns).text) for c in range(4)] for r in range(4)]
        )
        pose = t["object"]["pose"]
        np.testing.assert_allclose(m[:3, 3], pose["position"], atol=1e-12)
        np.testing.assert_allclose(
            m[:3, :3], Rotation.from_quat(pose["orientation"]).as_matrix(), atol=1e-12
        )


def simulate_fresh(folder, **settings):
    """simulate_experiment in a fresh interpreter, as `robomem simulate` and its workers
    run it: the determinism asked of the simulator here is from run to run, whatever the
    interpreter's hash seed and however busy the machine (in one process too, see
    test_a_machine_held_up_while_planning_writes_the_same_logs)."""
    code = (
        "import json, sys\n"
        "from robomem.sim.experiment import simulate_experiment\n"
        "simulate_experiment(sys.argv[1], **json.loads(sys.argv[2]))\n"
    )
    subprocess.run(
        [sys.executable, "-c", code, str(folder), json.dumps(settings)],
        check=True,
        capture_output=True,
        timeout=600,
    )
    return folder


def test_the_same_seed_gives_the_same_logs(tmp_path):
    settings = {"scene": "cluttered", "episodes": 4, "seed": 5, "bags": False}
    one = simulate_fresh(tmp_path / "one", **settings)
    two = simulate_fresh(tmp_path / "two", **settings)
    for name in ("tf.json.gz", "task_log.owl", "truth.json"):
        assert (one / name).read_bytes() == (two / name).read_bytes(), name


def test_a_machine_held_up_while_planning_writes_the_same_logs(tmp_path, monkeypatch):
    # The two variants of one seed's logs came from a planner given seconds: on a busy
    # machine a search ran out of time that finished on an idle one. Here every planning
    # attempt is held up for 1.5 s, longer than a first attempt was once given (1 s);
    # the logs must not change.
    from robomem.sim.checker import WorldChecker

    # One episode whose search takes a dozen iterations (of about 300 checks in all),
    # so that it is held up in the middle of its course.
    settings = {"scene": "cluttered", "episodes": 1, "seed": 1, "bags": False}
    idle = simulate_experiment(tmp_path / "idle", **settings).folder
    check = WorldChecker.in_collision

    def held_up(self, joints):
        if self.checks == 9:  # each attempt checks with a checker of its own
            time.sleep(1.5)
        return check(self, joints)

    monkeypatch.setattr(WorldChecker, "in_collision", held_up)
    busy = simulate_experiment(tmp_path / "busy", **settings).folder
    for name in ("tf.json.gz", "task_log.owl", "truth.json"):
        assert (idle / name).read_bytes() == (busy / name).read_bytes(), name


def test_the_planners_budget_is_a_number_of_checks(tmp_path):
    from robomem.sim.episode import EpisodeConfig

    # The episode of the test above plans fine with the default budget; with a budget of
    # one check no search gets past its start, the first attempt and its retry (three
    # checks) fail and so does the GRASP.
    settings = {"scene": "cluttered", "episodes": 1, "seed": 1, "bags": False}
    default = simulate_experiment(tmp_path / "default", **settings).episodes[0]
    assert default.recovered == () and default.failure != "ManipulationPoseUnreachable"
    starved = simulate_experiment(
        tmp_path / "starved", **settings, config=EpisodeConfig(plan_checks=1)
    ).episodes[0]
    assert starved.recovered == ("ManipulationPoseUnreachable",)
    assert starved.failure == "ManipulationPoseUnreachable" and not starved.succeeded


def test_the_command_spreads_experiments_over_processes(tmp_path):
    runner = CliRunner()
    args = [
        "simulate",
        "--episodes",
        "4",
        "--scene",
        "open",
        "--seed",
        "2",
        "--per-experiment",
        "2",
        "--no-bags",
    ]
    one = runner.invoke(app, [*args, "-o", str(tmp_path / "one"), "--workers", "1"])
    two = runner.invoke(app, [*args, "-o", str(tmp_path / "two"), "--workers", "2"])
    assert one.exit_code == 0 and two.exit_code == 0, one.output + two.output
    summary = json.loads((tmp_path / "two" / "truth.json").read_text())
    assert [len(e["episodes"]) for e in summary["experiments"]] == [2, 2]
    assert (tmp_path / "one" / "truth.json").read_bytes() == (
        tmp_path / "two" / "truth.json"
    ).read_bytes()
    for k in range(2):
        name = f"experiment-{k:03d}/tf.json.gz"
        assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "two" / name).read_bytes()
    assert "wrote 2 experiments" in two.stdout


def test_noise_and_jitter_disturb_the_log_not_the_record(tmp_path):
    settings = {"scene": "cluttered", "episodes": 4, "seed": 5, "bags": False}
    clean_folder = simulate_fresh(tmp_path / "clean", **settings)
    noisy_folder = simulate_fresh(tmp_path / "noisy", **settings, noise=0.002, jitter_ms=5)
    buffer, skipped = load_buffer([noisy_folder / "tf.json.gz"])
    assert not skipped  # stamps still run forward on every edge
    errors = []

    def records(folder):
        return [e["record"] for e in json.loads((folder / "truth.json").read_text())["episodes"]]

    for record, clean in zip(records(noisy_folder), records(clean_folder), strict=True):
        positions = np.asarray(record["positions"])
        np.testing.assert_array_equal(positions, np.asarray(clean["positions"]))
        stamps = np.asarray(record["stamps_ns"])
        lo, hi = buffer.time_range()
        inside = stamps[(stamps > lo * 1e9 + 1e7) & (stamps < hi * 1e9 - 1e7)]
        got = buffer.lookup_many_ns("panda_hand", "panda_link0", inside)
        rows = np.searchsorted(stamps, inside)
        errors.append(np.linalg.norm(got[:, :3] - positions[rows], axis=1))
    error = np.concatenate(errors)
    assert 1e-4 < np.median(error) < 0.02  # a few mm of noise through an 8-link chain


@pytest.mark.parametrize("workers", [1, 2])
def test_progress_is_told_of_every_episode_as_it_is_done(tmp_path, workers):
    from robomem.sim.experiment import simulate

    told: list[int] = []
    results = simulate(
        tmp_path / "sim",
        episodes=3,
        scene="open",
        seed=2,
        per_experiment=2,
        workers=workers,
        bags=False,
        progress=told.append,
    )
    # One call an episode, from the worker processes too; not one an experiment.
    assert [n for _, n, _ in results] == [2, 1]
    assert told == [1, 1, 1]
