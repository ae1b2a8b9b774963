"""The bundled simulated experiments (the demo's data) against their own ground truth.

Reading them needs no simulator: these tests run without the ``sim`` extra.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from robomem.io.knowrob import read_tasks
from robomem.io.motion import load_buffer

SIM = Path(__file__).resolve().parents[1] / "examples" / "data" / "sim"
FOLDERS = sorted(p for p in SIM.iterdir() if p.is_dir())


def test_the_bundled_set_is_small_and_mixed():
    assert [f.name for f in FOLDERS] == [
        "experiment-cluttered",
        "experiment-open",
        "experiment-shelf",
        "household-open",
    ]
    size = sum(p.stat().st_size for p in SIM.rglob("*") if p.is_file())
    assert size <= 10_000_000
    episodes = [e for f in FOLDERS for e in json.loads((f / "truth.json").read_text())["episodes"]]
    assert {e["strategy"] for e in episodes} == {"above", "side", "around"}
    assert {e["outcome"] for e in episodes} == {"succeeded", "failed"}
    assert {e["failure"] for e in episodes} >= {
        None,
        "ManipulationPoseUnreachable",
        "ObjectNotFound",
        "ObjectLost",
    }


@pytest.mark.parametrize("folder", FOLDERS, ids=lambda f: f.name)
def test_ingested_gripper_poses_equal_the_record(folder):
    truth = json.loads((folder / "truth.json").read_text())
    buffer, skipped = load_buffer([folder / "tf.json.gz"])
    assert not skipped
    for ep in truth["episodes"]:
        record = ep["record"]
        poses = buffer.lookup_many_ns(
            truth["gripper_frame"], truth["reference_frame"], np.array(record["stamps_ns"])
        )
        np.testing.assert_allclose(poses[:, :3], record["positions"], rtol=0, atol=1e-6)
        q = poses[:, 3:] * np.sign(poses[:, 6:7])
        np.testing.assert_allclose(q, record["orientations"], rtol=0, atol=1e-6)


@pytest.mark.parametrize("folder", FOLDERS, ids=lambda f: f.name)
def test_task_log_agrees_with_the_truth(folder):
    truth = json.loads((folder / "truth.json").read_text())["episodes"]
    grasps = read_tasks(folder / "task_log.owl").select(context="GRASP")
    assert [g.id for g in grasps] == [e["task_id"] for e in truth]
    for grasp, ep in zip(grasps, truth, strict=True):
        assert grasp.outcome.label == ep["outcome"]
        assert (grasp.start, grasp.end) == pytest.approx((ep["start"], ep["end"]), abs=1e-3)
        if ep["failure"]:
            assert ep["failure"] in grasp.outcome.failures
