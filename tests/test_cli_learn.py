"""`robomem learn` and `robomem recall`, on the bundled simulated episodes; and a kill."""

from __future__ import annotations

import json
import re
import signal
import sqlite3
import subprocess
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from robomem.average import DEFAULT_METHOD
from robomem.cli import app
from robomem.io.store import read_episodes, write_episodes
from robomem.kb import MotionKB
from robomem.learn import learn
from robomem.model import Trajectory

ROOT = Path(__file__).resolve().parents[1]
SIM = ROOT / "examples" / "data" / "sim"
runner = CliRunner()


def run(*args: Any) -> Any:
    return runner.invoke(app, [str(a) for a in args])


def said(text: str) -> str:
    """``text`` with rich's line wrapping undone."""
    return " ".join(text.split())


@pytest.fixture(scope="module")
def episodes(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sim") / "episodes"
    result = run(
        "ingest",
        *sorted(p for p in SIM.iterdir() if p.is_dir()),
        "--task",
        "GRASP",
        "--frame",
        "panda_hand",
        "--reference",
        "panda_link0",
        "-o",
        out,
    )
    assert result.exit_code == 0, result.output
    return out


STORED = re.compile(r"^stored motion (\d+): ")


def failed_in_truth() -> int:
    """Failed episodes of the bundled experiments, by their truth.json."""
    return sum(
        e["outcome"] != "succeeded"
        for f in SIM.iterdir()
        if f.is_dir()
        for e in json.loads((f / "truth.json").read_text())["episodes"]
    )


def test_learn_then_recall_on_the_bundled_episodes(episodes: Path, tmp_path: Path) -> None:
    kb_path = tmp_path / "motions.sqlite"
    result = run("learn", episodes, "--kb", kb_path, "--task", "GRASP", "--min-cluster-size", 3)
    assert result.exit_code == 0, result.output
    lines = [line for line in result.stdout.splitlines() if STORED.match(line)]
    ids = [int(STORED.match(line).group(1)) for line in lines]  # type: ignore[union-attr]
    assert ids and ids == list(range(1, len(ids) + 1))
    assert re.search(
        r"GRASP, panda_hand in panda_link0, (the average of \d+ episodes \(cluster 1\)|one "
        "episode in no cluster)",
        lines[0],
    )
    assert "learned" in result.stdout and f"stored {len(ids)} motions" in result.stdout
    assert f"left out: {failed_in_truth()} outcome not succeeded" in said(result.stderr)

    succeeded = [e for e in read_episodes(episodes) if e.meta["outcome"] == "succeeded"]
    by_id = {(e.meta["sources"][0], e.meta["task_id"]): e for e in succeeded}
    with MotionKB(kb_path, readonly=True) as kb:
        assert [m.id for m in kb.list()] == ids
        members = 0
        for m in (kb.get(i) for i in ids):
            assert (m.task, m.frame, m.reference, m.robot) == (
                "GRASP",
                "panda_hand",
                "panda_link0",
                "",
            )
            assert m.stereotype.method == DEFAULT_METHOD and m.stereotype.success_rate == 1.0
            assert m.sources and all(s.startswith(str(SIM)) for s in m.sources)
            assert m.stereotype.orientations is not None
            members += len(m.stereotype.member_ids)
        assert members <= len(succeeded)

    # Recall for one of the episodes' own start and end.
    episode = next(iter(by_id.values()))
    start, goal = episode.positions[0], episode.positions[-1]
    where = [*("--start", *start), *("--goal", *goal)]
    key = ["--task", "GRASP", "--frame", "panda_hand"]
    result = run("recall", "--kb", kb_path, *where, *key, "--json", "--eps-delta", 0.2)
    assert result.exit_code == 0, result.output
    out = json.loads(result.stdout)
    assert out["delta"] == pytest.approx(float(np.linalg.norm(goal - start)))
    found = out["candidates"]
    assert found and [c["rank"] for c in found] == list(range(1, len(found) + 1))
    assert [c["score"] for c in found] == sorted(c["score"] for c in found)
    for c in found:
        assert c["delta_difference"] <= 0.2
        assert c["path"]["positions"][0] == start.tolist()
        assert c["path"]["positions"][-1] == goal.tolist()
        assert len(c["path"]["orientations"]) == len(c["path"]["times"])
        assert c["id"] in ids and c["member_ids"]
    assert out["discarded"] == []

    text = run("recall", "--kb", kb_path, *where, *key, "--rotate", "--eps-delta", 0.2)
    assert text.exit_code == 0, text.output
    assert "candidates for GRASP, panda_hand" in text.stdout
    assert f"adapted path of motion {found[0]['id']}" in text.stdout
    rows = text.stdout.split("t x y z qx qy qz qw\n", 1)[1].splitlines()
    assert len(rows) == len(found[0]["path"]["times"])
    assert [float(v) for v in rows[-1].split()[1:4]] == pytest.approx(goal.tolist(), abs=1e-6)

    unknown = run("recall", "--kb", kb_path, *where, "--task", "PLACE", "--frame", "panda_hand")
    assert unknown.exit_code == 1
    assert "no motion of task 'PLACE' is stored; known tasks: GRASP" in said(unknown.stderr)
    frame = run("recall", "--kb", kb_path, *where, "--task", "GRASP", "--frame", "tool0")
    assert frame.exit_code == 1 and "known for GRASP: panda_hand in panda_link0" in said(
        frame.stderr
    )
    nan = run("recall", "--kb", kb_path, "--start", 0, "nan", 0, "--goal", 1, 1, 1, *key)
    assert nan.exit_code == 1 and "start must be finite" in said(nan.stderr)
    missing = run("recall", "--kb", tmp_path / "none.sqlite", *where, *key)
    assert missing.exit_code == 1 and "no such motion KB" in said(missing.stderr)
    nothing = run("recall", "--kb", kb_path, "--start", 0, 0, 0, "--goal", 9, 9, 9, *key)
    assert nothing.exit_code == 0 and "no stored motion" in nothing.stdout


def test_recall_checks_paths_by_ik_on_a_urdf(episodes: Path, tmp_path: Path) -> None:
    pybullet_data = pytest.importorskip("pybullet_data")
    import pybullet as p

    urdf = Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"
    kb_path = tmp_path / "motions.sqlite"
    assert run("learn", episodes, "--kb", kb_path).exit_code == 0
    episode = next(e for e in read_episodes(episodes) if e.meta["outcome"] == "succeeded")
    start, goal = episode.positions[0], episode.positions[-1]
    where = [*("--start", *start), *("--goal", *goal), "--task", "GRASP", "--frame", "panda_hand"]
    chain = ["--urdf", urdf, "--base-link", "panda_link0", "--tip-link", "panda_hand"]
    result = run("recall", "--kb", kb_path, *where, *chain, "--eps-delta", 0.2, "--json")
    assert result.exit_code == 0, result.output
    best = json.loads(result.stdout)["candidates"][0]
    check = best["check"]
    assert check["accepted"] and check["unreachable_fraction"] <= 0.25
    # The joint path puts the hand on the adapted path: pybullet's own FK says so.
    client = p.connect(p.DIRECT)
    try:
        robot = p.loadURDF(str(urdf), useFixedBase=True, physicsClientId=client)
        info = [
            p.getJointInfo(robot, j, physicsClientId=client)
            for j in range(p.getNumJoints(robot, physicsClientId=client))
        ]
        joint = {i[1].decode(): i[0] for i in info}
        hand = next(i[0] for i in info if i[12].decode() == "panda_hand")
        arm = [joint[f"panda_joint{k}"] for k in range(1, 8)]
        for q, pos, ok in zip(
            check["joints"], best["path"]["positions"], check["reachable"], strict=True
        ):
            if not ok:
                continue
            for j, v in zip(arm, q, strict=True):
                p.resetJointState(robot, j, v, physicsClientId=client)
            state = p.getLinkState(
                robot, hand, computeForwardKinematics=True, physicsClientId=client
            )
            assert np.linalg.norm(np.subtract(state[4], pos)) < 2e-3
    finally:
        p.disconnect(client)
    # Far outside the arm's reach every candidate is discarded, and the output says so.
    far = [*("--start", 3, 0, 0.5), *("--goal", 3.3, 0.2, 0.3), "--task", "GRASP"]
    text = run("recall", "--kb", kb_path, *far, "--frame", "panda_hand", *chain, "--eps-delta", 1)
    assert text.exit_code == 0, text.output
    assert "discarded, more than 25% of their points out of reach" in said(text.stdout)
    bad = run("recall", "--kb", kb_path, *where, "--urdf", urdf)
    assert bad.exit_code == 1 and "--urdf needs --base-link and --tip-link" in said(bad.stderr)


def test_learn_says_when_there_is_nothing_to_learn(episodes: Path, tmp_path: Path) -> None:
    result = run("learn", episodes, "--kb", tmp_path / "kb.sqlite", "--task", "PLACE")
    assert result.exit_code == 1
    total = len(read_episodes(episodes))
    assert f"no episode to learn from (left out: {total} other task kind)" in said(result.stderr)
    result = run("learn", tmp_path / "nowhere", "--kb", tmp_path / "kb.sqlite")
    assert result.exit_code == 1 and "no such episode store" in said(result.stderr)


def test_learn_in_python(episodes: Path, tmp_path: Path) -> None:
    stored: list[tuple[int, int, int]] = []
    with MotionKB(tmp_path / "kb.sqlite") as kb:
        report = learn(
            episodes,
            kb,
            outcome="any",
            min_cluster_size=3,
            on_stored=lambda m, label, n: stored.append((m.id, label, n)),
        )
        (group,) = report.groups
        assert (group.task, group.frame, group.reference, group.episodes) == (
            "GRASP",
            "panda_hand",
            "panda_link0",
            len(read_episodes(episodes)),
        )
        assert group.clusters >= 1 and group.min_cluster_size == 3
        assert group.clusters + group.singles == len(group.stored) == len(stored)
        # Noise is kept, one motion an episode: every episode is a member of one motion.
        assert group.singles == group.noise
        assert sum(n for _, _, n in stored) == group.episodes
        assert [label for _, label, _ in stored] == [
            *range(group.clusters),
            *[-1] * group.singles,
        ]
        assert [len(kb.get(i).stereotype.member_ids) for i in group.stored] == [
            n for _, _, n in stored
        ]
        assert report.ignored == {}

        # Noise dropped: the members of the stored motions are the rest.
        stored.clear()
        dropped = learn(
            episodes,
            kb,
            outcome="any",
            min_cluster_size=3,
            noise="drop",
            on_stored=lambda m, label, n: stored.append((m.id, label, n)),
        )
        (again,) = dropped.groups
        assert (again.clusters, again.noise, again.singles) == (group.clusters, group.noise, 0)
        assert sum(n for _, _, n in stored) == group.episodes - group.noise

        succeeded = len(read_episodes(episodes)) - failed_in_truth()
        too_few = learn(episodes, kb, min_cluster_size=succeeded + 1, noise="drop")
        assert too_few.groups[0].skipped == (
            f"no cluster of {succeeded + 1} or more among {succeeded} episodes, and noise dropped"
        )
        assert too_few.stored == ()
        assert too_few.ignored == {"outcome not succeeded": failed_in_truth()}
        kept = learn(episodes, kb, min_cluster_size=succeeded + 1)
        assert kept.groups[0].singles == len(kept.stored) == succeeded


# --- a kill in the middle ---------------------------------------------------------------


def synthetic_store(folder: Path, groups: int = 60, per_shape: int = 3) -> Path:
    """``groups`` task kinds, each with two shapes of ``per_shape`` noisy episodes."""
    rng = np.random.default_rng(11)
    u = np.linspace(0, 1, 80)[:, np.newaxis]
    episodes = []
    for g in range(groups):
        for shape in range(2):
            end = np.array([0.5, 0.3 if shape else -0.3, 0.2 + 0.01 * g])
            bend = np.array([0.0, 0.0, 0.3 if shape else -0.3])
            base = u * end + np.sin(np.pi * u) * bend
            episodes.extend(
                Trajectory(
                    np.arange(80) * 0.02,
                    base + rng.normal(scale=0.002, size=base.shape),
                    frame="hand",
                    reference="base",
                    meta={
                        "task_id": f"t{g}_{shape}_{k}",
                        "context": f"TASK{g:02d}",
                        "outcome": "succeeded",
                        "sources": [f"log{g}.owl"],
                    },
                )
                for k in range(per_shape)
            )
    write_episodes(folder, episodes)
    return folder


@pytest.mark.parametrize("after", [1, 4])
def test_a_killed_learn_leaves_a_sound_kb(tmp_path: Path, after: int) -> None:
    store = synthetic_store(tmp_path / "episodes")
    kb_path = tmp_path / "motions.sqlite"
    command = [
        sys.executable,
        "-c",
        "from robomem.cli import main; main()",
        "learn",
        str(store),
        "--kb",
        str(kb_path),
    ]
    proc = subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, bufsize=1
    )
    assert proc.stdout is not None
    reported: list[int] = []
    for line in proc.stdout:
        match = STORED.match(line)
        if match:
            reported.append(int(match.group(1)))
            if len(reported) == after:
                proc.send_signal(signal.SIGKILL)
                break
    rest, err = proc.communicate(timeout=60)
    reported += [int(m.group(1)) for m in map(STORED.match, rest.splitlines()) if m]
    assert proc.returncode == -signal.SIGKILL, err  # killed while still learning
    assert len(reported) >= after

    raw = sqlite3.connect(kb_path)
    assert raw.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
    raw.close()
    with MotionKB(kb_path, readonly=True) as kb:
        assert kb.check() == []
        held = [m.id for m in kb.list()]
        assert set(reported) <= set(held)
        # A group's motions are one transaction: whole groups (two shapes each), and
        # at most the group committed as the process died is not reported.
        assert len(held) - len(reported) <= 2
        assert set(Counter(m.task for m in kb.list()).values()) == {2}
        for i in held:
            st = kb.get(i).stereotype
            assert len(st.member_ids) == 3 and st.positions.shape[1] == 3
    # And it takes more: a second run learns everything.
    with MotionKB(kb_path) as kb:
        report = learn(store, kb)
        assert len(report.stored) == 120
        assert len(kb) == len(held) + 120


# --- the defaults learn from a robot's first successes (issue 17) -------------------------


def test_the_readme_commands_learn_and_recall(episodes: Path, tmp_path: Path) -> None:
    # The README's own commands, defaults only: the three bundled experiments hold 8
    # succeeded grasps, every one of another object pose.
    kb_path = tmp_path / "motions.sqlite"
    result = run("learn", episodes, "--kb", kb_path)
    assert result.exit_code == 0, result.output
    succeeded = len(read_episodes(episodes)) - failed_in_truth()
    with MotionKB(kb_path, readonly=True) as kb:
        motions = kb.list()
        assert motions and sum(m.n_members for m in motions) == succeeded
    assert "min_cluster_size 2 (automatic)" in said(result.stdout)
    recalled = run(
        "recall", "--kb", kb_path, "--task", "GRASP", "--frame", "panda_hand",
        "--start", 0.31, 0.0, 0.49, "--goal", 0.6, 0.25, 0.3, "--json",
    )  # fmt: skip
    assert recalled.exit_code == 0, recalled.output
    assert json.loads(recalled.stdout)["candidates"]


def test_the_pr2_sample_is_learned_as_its_three_approaches(tmp_path: Path) -> None:
    sample = ROOT / "examples" / "data" / "pr2-grasp"
    store = tmp_path / "episodes"
    ingest = run(
        "ingest", sample, "--task", "GRASP", "--frame", "r_wrist_roll_link",
        "--reference", "base_link", "-o", store,
    )  # fmt: skip
    assert ingest.exit_code == 0, ingest.output
    result = run("learn", store, "--kb", tmp_path / "kb.sqlite")
    assert result.exit_code == 0, result.output
    truth = json.loads((sample / "truth.json").read_text())["tasks"]
    approaches: dict[str, set[str]] = {}
    for t in truth:
        if t["context"] == "GRASP" and t["outcome"] == "succeeded":
            approaches.setdefault(t["approach"], set()).add(t["id"])
    with MotionKB(tmp_path / "kb.sqlite", readonly=True) as kb:
        learned = [set(kb.get(m.id).stereotype.member_ids) for m in kb.list()]
    assert sorted(map(sorted, learned)) == sorted(map(sorted, approaches.values()))


def repeats(n: int, noise: float, seed: int = 5) -> list[Trajectory]:
    """``n`` repeats of one reach, ``noise`` metres apart, as a robot that does the same
    grasp again logs it."""
    rng = np.random.default_rng(seed)
    u = np.linspace(0, 1, 120)[:, np.newaxis]
    base = np.array([0.3, 0.0, 0.5]) + u * [0.3, 0.25, -0.2] + np.sin(np.pi * u) * [0, 0, 0.1]
    return [
        Trajectory(
            np.arange(120) * 0.02,
            base + rng.normal(scale=noise, size=base.shape),
            frame="panda_hand",
            reference="panda_link0",
            meta={"task_id": f"reach{k}", "context": "GRASP", "outcome": "succeeded"},
        )
        for k in range(n)
    ]


@pytest.mark.parametrize("n", [4, 10])
@pytest.mark.parametrize("clusterer", ["hdbscan", "dbscan"])
def test_repeats_of_one_reach_are_one_motion(tmp_path: Path, n: int, clusterer: str) -> None:
    from robomem.shapes import TrajectoryHDBSCAN

    reaches = repeats(n, noise=5e-4)
    # What HDBSCAN alone makes of them: no cluster it can report, or clusters of noise.
    alone = TrajectoryHDBSCAN(min_cluster_size=2).fit(reaches).labels_
    assert set(alone.tolist()) != {0}
    with MotionKB(tmp_path / "kb.sqlite") as kb:
        report = learn(reaches, kb, clusterer=clusterer, noise="drop")  # type: ignore[arg-type]
        (group,) = report.groups
        assert (group.clusters, group.noise, len(group.stored)) == (1, 0, 1)
        assert set(kb.get(group.stored[0]).stereotype.member_ids) == {f"reach{k}" for k in range(n)}


def test_tolerance_zero_keeps_repeats_apart_and_noise_is_kept(tmp_path: Path) -> None:
    reaches = repeats(4, noise=5e-4)
    with MotionKB(tmp_path / "kb.sqlite") as kb:
        (group,) = learn(reaches, kb, tolerance=0.0).groups
        # HDBSCAN reports no cluster of the four; each is kept as a motion of its own.
        assert (group.clusters, group.noise, group.singles) == (0, 4, 4)
        assert [kb.get(i).stereotype.member_ids for i in group.stored] == [
            (f"reach{k}",) for k in range(4)
        ]


def test_nothing_stored_says_why_and_leaves_no_kb(episodes: Path, tmp_path: Path) -> None:
    kb_path = tmp_path / "kb.sqlite"
    result = run("learn", episodes, "--kb", kb_path, "--noise", "drop", "--min-cluster-size", 9)
    assert result.exit_code == 1
    succeeded = len(read_episodes(episodes)) - failed_in_truth()
    assert (
        f"nothing stored (GRASP, panda_hand in panda_link0: no cluster of 9 or more among "
        f"{succeeded} episodes, and noise dropped): keep such episodes as motions of their own "
        "with --noise keep" in said(result.stderr)
    )
    assert not kb_path.exists() and list(tmp_path.iterdir()) == []


# --- unknown outcomes; nothing left behind ----------------------------------------------

PR2 = ROOT / "examples" / "data" / "pr2-grasp"


@pytest.fixture(scope="module")
def windows(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Episodes cut from the bundled PR2 motion log by time windows: outcomes unknown."""
    out = tmp_path_factory.mktemp("windows") / "episodes"
    cuts = [f"{t}:{t + 5}" for t in range(1396512401, 1396512461, 6)]
    result = run(
        "ingest",
        PR2 / "tf.json.gz",
        *(arg for cut in cuts for arg in ("--window", cut)),
        "--task",
        "REACH",
        "--frame",
        "r_wrist_roll_link",
        "--reference",
        "base_link",
        "-o",
        out,
    )
    assert result.exit_code == 0, result.output
    return out


def test_learn_leaves_unknown_outcomes_out_and_names_the_option(
    windows: Path, tmp_path: Path
) -> None:
    kb = tmp_path / "motions.sqlite"
    refused = run("learn", windows, "--kb", kb)
    assert refused.exit_code == 1
    assert "left out: 10 outcome unknown (--outcome unknown or --outcome any" in said(
        refused.stderr
    )
    assert not kb.exists()
    for choice in ("unknown", "any"):
        result = run("learn", windows, "--kb", tmp_path / f"{choice}.sqlite", "--outcome", choice)
        assert result.exit_code == 0, result.output
        # Every one of the 10 episodes is learned from (noise kept as one-member motions).
        with MotionKB(tmp_path / f"{choice}.sqlite", readonly=True) as learned:
            motions = learned.list()
            assert {m.task for m in motions} == {"REACH"}
            assert sum(m.n_members for m in motions) == 10
    with MotionKB(tmp_path / "py.sqlite") as motions:
        report = learn(windows, motions, outcome="unknown")
    assert report.ignored == {} and report.groups[0].episodes == 10


def test_learn_on_a_folder_that_is_not_a_store_makes_no_kb(tmp_path: Path) -> None:
    folder = tmp_path / "notes"
    folder.mkdir()
    (folder / "a.txt").write_text("not episodes")
    kb = tmp_path / "motions.sqlite"
    result = run("learn", folder, "--kb", kb)
    assert result.exit_code == 1 and "not a robomem episode store" in said(result.stderr)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes"]


def test_outcomes_of_unknown_outcomes_still_clusters_the_motions(
    windows: Path, tmp_path: Path
) -> None:
    result = run("outcomes", windows, "--json")
    assert result.exit_code == 0, result.output
    answer = json.loads(result.stdout)
    assert answer["model"] is None
    motions = answer["motions"]
    assert motions["outcomes"] == {"unknown": 10}
    clustered = sum(c["members"] for c in motions["clusters"])
    still = motions["did_not_move"]["members"] if motions["did_not_move"] else 0
    assert clustered + still == 10
    assert answer["outcomes"]["ignored"] == {"outcome unknown": 10}
    text = run("outcomes", windows)
    assert text.exit_code == 0, text.output
    assert "motion clusters by shape" in text.stdout
    assert "nothing to predict" in said(text.stdout)
    model = tmp_path / "model.json"
    refused = run("outcomes", windows, "-o", model)
    assert refused.exit_code == 1 and "no success model to write" in said(refused.stderr)
    assert not model.exists()


def test_the_readme_recall_with_the_shipped_panda_urdf(episodes: Path, tmp_path: Path) -> None:
    """The README's --urdf panda.urdf was in no folder: the Panda's URDF ships with it."""
    urdf = ROOT / "examples" / "robots" / "panda.urdf"
    readme = said((ROOT / "README.md").read_text(encoding="utf-8"))
    assert "--urdf examples/robots/panda.urdf --base-link panda_link0 --tip-link panda_hand" in (
        readme
    )
    assert (
        (ROOT / "examples" / "robots" / "panda.LICENSE.txt")
        .read_text()
        .lstrip()
        .startswith("Apache License")
    )
    kb_path = tmp_path / "motions.sqlite"
    assert run("learn", episodes, "--kb", kb_path).exit_code == 0
    move = ["--start", 0.31, 0.0, 0.49, "--goal", 0.6, 0.25, 0.3, "--json"]
    chain = ["--urdf", urdf, "--base-link", "panda_link0", "--tip-link", "panda_hand"]
    result = run("recall", "--kb", kb_path, "--task", "GRASP", "--frame", "panda_hand", *move,
                 *chain)  # fmt: skip
    assert result.exit_code == 0, result.output
    found = json.loads(result.stdout)
    assert found["candidates"] and all(c["check"]["accepted"] for c in found["candidates"])
    # It is pybullet's own Panda, the robot the bundled episodes were simulated with.
    pybullet_data = pytest.importorskip("pybullet_data")
    theirs = Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"
    assert urdf.read_bytes() == theirs.read_bytes()
