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


def _readme_tables() -> dict[str, list[tuple[str, str, str, int]]]:
    """The sim/ section's tables of examples/data/README.md: (experiment, strategy,
    outcome, episodes) rows, by table, an empty experiment cell continuing the last."""
    text = (SIM.parent / "README.md").read_text(encoding="utf-8")
    section = text[text.index("## `sim/`") : text.index("## `pr2-grasp/`")]
    tables: dict[str, list[tuple[str, str, str, int]]] = {}
    experiment = ""
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if not line.startswith("|") or len(cells) != 4 or not cells[3].isdigit():
            continue
        experiment = cells[0].split(" (")[0] or experiment
        tables.setdefault(experiment, []).append((experiment, cells[1], cells[2], int(cells[3])))
    return tables


def _folder_of(name: str) -> Path:
    return SIM / (name if name.startswith("household") else f"experiment-{name}")


def test_the_readme_tables_are_the_truth_and_the_task_logs():
    """examples/data/README.md once said 12 of 24 succeeded, 4 by side: the logs say 8."""
    tables = _readme_tables()
    assert sorted(_folder_of(name) for name in tables) == FOLDERS
    text = " ".join((SIM.parent / "README.md").read_text(encoding="utf-8").split())
    for name, rows in tables.items():
        folder = _folder_of(name)
        truth = json.loads((folder / "truth.json").read_text())
        counts: dict[tuple[str, str], int] = {}
        for e in truth["episodes"]:
            key = (e["strategy"], "succeeded" if e["outcome"] == "succeeded" else e["failure"])
            counts[key] = counts.get(key, 0) + 1
        assert {(s, o): n for _, s, o, n in rows} == counts, name
        assert f"{name} ({truth['seed']})" in text
        # The task log's GRASP outcomes, by class, are the table's too.
        logged: dict[str, int] = {}
        for task in read_tasks(folder / "task_log.owl").select(context="GRASP"):
            key = "succeeded" if task.outcome.succeeded else task.outcome.failures[-1]
            logged[key] = logged.get(key, 0) + 1
        by_outcome: dict[str, int] = {}
        for _, _, outcome, n in rows:
            by_outcome[outcome] = by_outcome.get(outcome, 0) + n
        assert logged == by_outcome, name
    # The sentences under the tables add them up.
    scenes = [r for name, rows in tables.items() if not name.startswith("household") for r in rows]
    total = sum(r[3] for r in scenes)
    won = sum(r[3] for r in scenes if r[2] == "succeeded")
    by = {s: sum(r[3] for r in scenes if r[1] == s) for s in ("above", "side", "around")}
    assert f"In all: {total} episodes, {won} succeeded" in text
    assert f"strategies above {by['above']}, side {by['side']}, around {by['around']}" in text
    side_won = sum(r[3] for r in scenes if r[1] == "side" and r[2] == "succeeded")
    assert side_won == 0 and "(none by the side approach)" in text
