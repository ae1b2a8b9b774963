"""Outcomes: the Wilson interval, outcome groups, motion clusters with success rates."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from robomem.analysis.outcomes import (
    MIN_REACH,
    episode_outcome,
    group_outcomes,
    motion_clusters,
    motion_outcomes,
    pose_series,
    reach,
    success_rate,
    wilson_interval,
)
from robomem.errors import UsageError
from robomem.io.knowrob import read_tasks
from robomem.model import Outcome, Task, Trajectory

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "knowrob"
PICK_AND_PLACE = DATA / "pick-and-place" / "cram_log.owl"
TABLESETTING = DATA / "tablesetting" / "sim_exp1.owl"
PANCAKE = DATA / "pancakemaking" / "pf_1.owl"


def _needs(path: Path) -> Path:
    if not path.is_file():
        pytest.skip(f"shared KnowRob data not found at {path.resolve()} (../shared is absent)")
    return path


# ---------------------------------------------------------------- the Wilson interval


def test_wilson_hand_worked() -> None:
    # 8 of 10, 95 %: z = 1.959964, z² = 3.841459, p̂ = 0.8
    # denominator 1 + z²/n = 1.384146
    # centre (0.8 + 3.841459 / 20) / 1.384146 = 0.992073 / 1.384146 = 0.716740
    # half   1.959964 / 1.384146 · sqrt(0.8 · 0.2 / 10 + 3.841459 / 400)
    #      = 1.416010 · sqrt(0.016 + 0.009604) = 1.416010 · 0.160012 = 0.226578
    # interval [0.490162, 0.943318] (the tables' 0.4902, 0.9433)
    low, high = wilson_interval(8, 10)
    assert low == pytest.approx(0.490162, abs=1e-6)
    assert high == pytest.approx(0.943318, abs=1e-6)
    # 0 of 10: centre = half = (z²/20) / 1.384146 = 0.138766 → [0, 0.277533]
    assert wilson_interval(0, 10) == (0.0, pytest.approx(0.277533, abs=1e-6))
    # 5 of 5: centre (1 + z²/10) / (1 + z²/5) = 1.384146 / 1.768292 = 0.782759,
    # half 1.959964 / 1.768292 · sqrt(z² / 100) = 0.217241 → [0.565518, 1]
    assert wilson_interval(5, 5) == (pytest.approx(0.565518, abs=1e-6), 1.0)


def test_wilson_formula_by_hand_at_other_confidences() -> None:
    for k, n, confidence, z in ((3, 12, 0.90, 1.6448536269514722), (7, 9, 0.99, 2.5758293035489)):
        p = k / n
        d = 1 + z * z / n
        centre = (p + z * z / (2 * n)) / d
        half = z / d * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
        low, high = wilson_interval(k, n, confidence)
        assert low == pytest.approx(centre - half, abs=1e-12)
        assert high == pytest.approx(centre + half, abs=1e-12)
    assert wilson_interval(3, 12, 0.90)[1] < wilson_interval(3, 12, 0.95)[1]


def test_success_rate_value() -> None:
    rate = success_rate(3, 12)
    assert (rate.successes, rate.n, rate.rate) == (3, 12, 0.25)
    assert (rate.low, rate.high) == wilson_interval(3, 12)
    assert str(rate) == "3/12 = 0.25 [0.09, 0.53] (95 %)"
    assert json.loads(json.dumps(rate.to_dict()))["high"] == rate.high


@pytest.mark.parametrize(
    ("k", "n", "confidence", "match"),
    [
        (0, 0, 0.95, "at least one trial"),
        (4, 3, 0.95, r"in \[0, n = 3\]"),
        (-1, 3, 0.95, r"in \[0, n = 3\]"),
        (True, 3, 0.95, "integer"),
        (1, 2.0, 0.95, "integer"),
        (1, 2, 1.0, "confidence"),
        (1, 2, 0.0, "confidence"),
    ],
)
def test_wilson_errors(k: Any, n: Any, confidence: float, match: str) -> None:
    with pytest.raises(UsageError, match=match):
        wilson_interval(k, n, confidence)


# ---------------------------------------------------------------- outcome groups


def _task(ident: str, outcome: Outcome, context: str | None = "GRASP") -> Task:
    return Task(ident, "CRAMAction", context, 0.0, 1.0, outcome)


def test_group_outcomes_of_tasks() -> None:
    tasks = [
        _task("a", Outcome(True)),
        _task("b", Outcome(True, ("ManipulationPoseUnreachable",))),
        _task("c", Outcome(False, ("ObjectLost",), ("ObjectLost",))),
        _task("d", Outcome(False, ("ObjectNotFound", "ObjectLost"), ("ObjectLost",))),
        _task("e", Outcome(True)),
        _task("f", Outcome(False)),  # taskSuccess false: no class
        _task("g", Outcome(True, ("TFCacheError", "ObjectNotFound"))),
        _task("h", Outcome(True), context=None),  # kind: the type
    ]
    table = group_outcomes(tasks)
    rows = [(g.kind, g.status, g.classes, g.task_ids) for g in table.groups]
    assert rows == [
        ("GRASP", "succeeded", (), ("a", "e")),
        ("GRASP", "recovered", ("ManipulationPoseUnreachable",), ("b",)),
        ("GRASP", "recovered", ("ObjectNotFound", "TFCacheError"), ("g",)),
        ("GRASP", "failed", ("ObjectLost",), ("c", "d")),
        ("GRASP", "failed", (), ("f",)),
        ("CRAMAction", "succeeded", (), ("h",)),
    ]
    assert table.kinds()["GRASP"] == {"tasks": 7, "succeeded": 2, "recovered": 2, "failed": 3}
    assert table.failure_classes("GRASP") == {
        "ManipulationPoseUnreachable": {"failed": 0, "recovered": 1},
        "ObjectLost": {"failed": 2, "recovered": 0},
        "ObjectNotFound": {"failed": 0, "recovered": 1},
        "TFCacheError": {"failed": 0, "recovered": 1},
    }
    text = table.render()
    assert "succeeded after recovering from ObjectNotFound, TFCacheError" in text
    assert "failed: ObjectLost (29 %)" in text
    assert "failed (no failure class logged)" in text
    assert json.loads(json.dumps(table.to_dict()))["groups"][3]["task_ids"] == ["c", "d"]
    assert [g.kind for g in group_outcomes(tasks, kind="CRAMAction").groups] == ["CRAMAction"]


def _traj(meta: dict[str, Any], *, still: bool = False) -> Trajectory:
    points = np.zeros((3, 3)) if still else np.array([[0.0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]])
    return Trajectory([0.0, 1.0, 2.0], points, frame="hand", reference="base", meta=meta)


def test_group_outcomes_of_episodes() -> None:
    episodes = [
        _traj({"task_id": "a", "context": "GRASP", "outcome": "succeeded", "failures": []}),
        _traj(
            {
                "task_id": "b",
                "context": "GRASP",
                "outcome": "failed",
                "failures": ["ManipulationPoseUnreachable", "ObjectLost"],
                "escaped": ["ObjectLost"],
            }
        ),
        # a store written before "escaped": every failure counts as escaped
        _traj(
            {"task_id": "c", "context": "GRASP", "outcome": "failed", "failures": ["ObjectLost"]}
        ),
        _traj({"task_id": "d", "context": "GRASP"}),  # no outcome: ignored, and counted
        _traj({"task_id": "e", "task_type": "CRAMAction", "outcome": True}),
    ]
    table = group_outcomes(episodes)
    rows = [(g.kind, g.status, g.classes, g.task_ids) for g in table.groups]
    assert rows == [
        ("GRASP", "succeeded", (), ("a",)),
        ("GRASP", "failed", ("ObjectLost",), ("b", "c")),
        ("CRAMAction", "succeeded", (), ("e",)),
    ]
    assert table.ignored == {"no outcome in meta": 1}
    assert "ignored: 1 (no outcome in meta)" in table.render()
    assert episode_outcome(episodes[1]) == (
        False,
        ("ManipulationPoseUnreachable", "ObjectLost"),
        ("ObjectLost",),
    )
    with pytest.raises(UsageError, match="item 1 is a str"):
        group_outcomes([episodes[0], "GRASP"])  # type: ignore[list-item]


def test_group_outcomes_of_the_real_logs() -> None:
    log = read_tasks(_needs(PICK_AND_PLACE))
    table = group_outcomes(log)
    assert sum(g.count for g in table.groups) == len(log.tasks) == 1427
    # the hand reading of tests/io/test_knowrob.py::test_pick_and_place_escaped_and_recovered
    assert [(g.status, g.classes, g.task_ids) for g in table.of("GRASP")] == [
        ("succeeded", (), ("CRAMAction_487HDNIf", "CRAMAction_b4J5EATJ", "CRAMAction_Q3WbLQFi"))
    ]
    assert [(g.status, g.classes, g.task_ids) for g in table.of("PUTDOWN")] == [
        ("succeeded", (), ("CRAMAction_RSBNbTVb",)),
        (
            "recovered",
            ("ManipulationPoseUnreachable", "TFCacheError"),
            ("CRAMAction_c379i19Q", "CRAMAction_DCyoz5pF"),
        ),
        ("recovered", ("ManipulationPoseUnreachable",), ("CRAMAction_AsmN7uyN",)),
    ]
    # WithFailureHandling_mXYhOhlR (line 9178) is a retry that failed
    failed = [g for g in table.of("WITH-FAILURE-HANDLING") if g.status == "failed"]
    assert any("WithFailureHandling_mXYhOhlR" in g.task_ids for g in failed)
    assert {c for g in failed for c in g.classes} <= {
        "ManipulationPoseUnreachable",
        "ObjectNotFound",
        "TFCacheError",
    }
    for path in (TABLESETTING, PANCAKE):  # taskSuccess true on every task
        other = group_outcomes(read_tasks(_needs(path)))
        assert sum(g.count for g in other.groups) == 14
        assert {g.status for g in other.groups} == {"succeeded"}


# ---------------------------------------------------------------- motion clusters

DOWN = Rotation.from_euler("x", 180, degrees=True)
TILTED = Rotation.from_euler("xy", [180, 50], degrees=True)
START = np.array([0.3, 0.0, 0.6])
OBJECT = np.array([0.6, 0.0, 0.1])


def _motion(kind: str, rng: np.random.Generator, n: int = 40) -> tuple[np.ndarray, np.ndarray]:
    """Positions (n, 3) and quaternions (n, 4) of one of two approach shapes."""
    s = np.linspace(0.0, 1.0, n)[:, None]
    target = OBJECT + rng.normal(0.0, 0.01, 3)
    if kind == "above":  # over the object, then straight down
        pre = target + np.array([0.0, 0.0, 0.15])
        path = np.where(
            s < 0.7, START + (pre - START) * s / 0.7, pre + (target - pre) * (s - 0.7) / 0.3
        )
        turn = DOWN
    else:  # a detour to the side, then in from there
        pre = target + np.array([0.0, 0.25, 0.05])
        mid = (START + pre) / 2 + [0.0, 0.2, 0.0]
        path = np.where(
            s < 0.7,
            (1 - s / 0.7) ** 2 * START + 2 * (1 - s / 0.7) * (s / 0.7) * mid + (s / 0.7) ** 2 * pre,
            pre + (target - pre) * (s - 0.7) / 0.3,
        )
        turn = TILTED
    # turn from pointing down to the approach's orientation over the first half
    weights = np.minimum(1.0, s.ravel() / 0.5)
    quats = Slerp([0.0, 1.0], Rotation.concatenate([DOWN, turn]))(weights).as_quat()
    return path + rng.normal(0.0, 0.002, path.shape), quats


def _episode(
    ident: str, kind: str, ok: bool, rng: np.random.Generator, *, orientations: bool = True
) -> Trajectory:
    positions, quats = _motion(kind, rng)
    cls = [] if ok else ["ObjectLost"]
    meta = {
        "task_id": ident,
        "context": "GRASP",
        "outcome": "succeeded" if ok else "failed",
        "failures": cls,
        "escaped": cls,
        "strategy": kind,
    }
    return Trajectory(
        np.arange(len(positions)) * 0.1,
        positions,
        quats if orientations else None,
        frame="hand",
        reference="base",
        meta=meta,
    )


def _still(ident: str, rng: np.random.Generator) -> Trajectory:
    points = START + rng.normal(0.0, 0.001, (5, 3))
    meta = {
        "task_id": ident,
        "context": "GRASP",
        "outcome": "failed",
        "failures": ["ObjectNotFound"],
        "escaped": ["ObjectNotFound"],
    }
    quats = np.tile(DOWN.as_quat(), (5, 1))
    return Trajectory(np.arange(5) * 0.1, points, quats, frame="hand", reference="base", meta=meta)


@pytest.fixture(scope="module")
def two_shapes() -> list[Trajectory]:
    """12 'above' episodes (11 succeed), 12 'side' (3 succeed), 4 that did not move."""
    rng = np.random.default_rng(7)
    out = [_episode(f"A{i}", "above", i != 5, rng) for i in range(12)]
    out += [_episode(f"B{i}", "side", i in (2, 6, 9), rng) for i in range(12)]
    out += [_still(f"S{i}", rng) for i in range(4)]
    order = rng.permutation(len(out))
    return [out[i] for i in order]


def test_clusters_and_their_success_rates(two_shapes: list[Trajectory]) -> None:
    m = motion_outcomes(two_shapes)
    assert (m.task, m.frame, m.reference, m.shape) == ("GRASP", "hand", "base", "pose")
    strategy = {t.meta["task_id"]: t.meta.get("strategy") for t in two_shapes}
    numbered = [c for c in m.clusters if c.label != "noise"]
    assert len(numbered) == 2
    by_kind = {}
    for c in numbered:
        kinds = {strategy[i] for i in c.member_ids}
        assert len(kinds) == 1, (c.label, kinds)
        by_kind[kinds.pop()] = c
    assert not [c for c in m.clusters if c.label == "noise"]
    above, side = by_kind["above"], by_kind["side"]
    assert (above.rate.successes, above.rate.n) == (11, 12)
    assert (side.rate.successes, side.rate.n) == (3, 12)
    assert (side.rate.low, side.rate.high) == wilson_interval(3, 12)
    assert side.failures == {"ObjectLost": 9}
    # overall 14/24 = 0.583: side's interval [0.089, 0.532] lies below, above's
    # [0.646, 0.985] above it
    assert m.overall is not None and m.overall.rate == pytest.approx(14 / 24)
    assert (side.verdict, above.verdict) == ("below", "above")
    assert m.failure_prone() == [side]
    assert side.stereotype is not None and side.stereotype.success_rate == 0.25
    assert side.radius > 0


def test_episodes_that_did_not_move(two_shapes: list[Trajectory]) -> None:
    m = motion_outcomes(two_shapes)
    still = m.did_not_move
    assert still is not None and still.label == "none"
    assert sorted(still.member_ids) == ["S0", "S1", "S2", "S3"]
    assert (still.rate.successes, still.rate.n) == (0, 4)
    assert still.failures == {"ObjectNotFound": 4}
    assert still.stereotype is None
    assert all(m.labels[f"S{i}"] == "none" for i in range(4))
    # nobody is dropped: every episode has a label
    assert len(m.labels) == len(two_shapes)
    assert m.total is not None and m.total.n == 28
    assert "did not move: 4 episodes" in "\n".join(m.comparison())
    assert reach(two_shapes[0]) >= 0.0 and MIN_REACH == 0.02


def test_stereotypical_bad_motions(two_shapes: list[Trajectory]) -> None:
    m = motion_outcomes(two_shapes)
    side = next(c for c in m.clusters if c.verdict == "below")
    assert len(m.failure_motions) >= 1
    bad = max(m.failure_motions, key=lambda f: len(f.member_ids))
    # HDBSCAN keeps the densest failures of the side shape (4 of its 9 here), the rest
    # are reported as failures in no failure cluster
    assert set(bad.member_ids) <= set(side.member_ids)
    assert len(bad.member_ids) >= 3
    assert len(bad.member_ids) + len(m.failure_noise) == 10
    assert bad.failures == {"ObjectLost": len(bad.member_ids)}
    assert bad.nearest == side.label
    assert bad.stereotype.success_rate == 0.0
    # the one failed 'above' attempt is in no failure cluster, and said so
    assert "A5" in m.failure_noise or any("A5" in f.member_ids for f in m.failure_motions)
    text = m.render()
    assert "stereotypical bad motions" in text
    assert f"is nearest to cluster {side.label}" in text
    doc = json.loads(json.dumps(m.to_dict()))
    assert doc["failure_motions"][0]["nearest"] == bad.nearest
    assert doc["params"]["shape"] == "pose"
    full = json.loads(json.dumps(m.to_dict(stereotypes=True)))
    assert len(full["clusters"][0]["stereotype"]["positions"]) > 1


def test_assign_new_motions(two_shapes: list[Trajectory]) -> None:
    m = motion_outcomes(two_shapes)
    rng = np.random.default_rng(99)
    side = next(c for c in m.clusters if c.verdict == "below").label
    above = next(c for c in m.clusters if c.verdict == "above").label
    far = Trajectory(
        [0.0, 1.0, 2.0],
        [[2.0, 2.0, 2.0], [2.5, 2.0, 2.0], [3.0, 2.0, 2.0]],
        np.tile(DOWN.as_quat(), (3, 1)),
        frame="hand",
        reference="base",
    )
    new = [_episode("n1", "side", True, rng), _episode("n2", "above", True, rng), _still("n3", rng)]
    assert m.assign([*new, far]) == [side, above, "none", "noise"]


def test_poses_tell_apart_what_positions_do_not() -> None:
    # the same paths, turned differently: only the pose shape sees two approaches
    rng = np.random.default_rng(3)
    eps = []
    for i in range(16):
        t = _episode(f"E{i}", "above", i % 2 == 0, rng)
        turn = DOWN if i % 2 == 0 else TILTED
        eps.append(
            Trajectory(
                t.times,
                t.positions,
                np.tile(turn.as_quat(), (len(t), 1)),
                frame="hand",
                reference="base",
                meta=t.meta,
            )
        )
    pose = motion_outcomes(eps)
    assert sorted(c.rate.rate for c in pose.clusters) == [0.0, 1.0]
    positions = motion_outcomes(eps, shape="positions")
    assert positions.shape == "positions"
    assert all(0.0 < c.rate.rate < 1.0 for c in positions.clusters)


def test_without_orientations_positions_are_compared(two_shapes: list[Trajectory]) -> None:
    rng = np.random.default_rng(5)
    eps = [_episode(f"P{i}", "above", True, rng, orientations=False) for i in range(4)]
    assert motion_outcomes(eps).shape == "positions"
    with pytest.raises(UsageError, match="shape='pose' needs orientations"):
        motion_outcomes(eps, shape="pose")


def test_pose_series() -> None:
    q = Rotation.from_euler("z", 90, degrees=True).as_quat()
    out = pose_series([[0.0, 0.0, 0.0]], [q], "pose", 2.0)
    assert out.shape == (1, 12)
    assert np.allclose(out[0, 3:].reshape(3, 3), 2.0 * Rotation.from_quat(q).as_matrix())
    # q and −q are the same rotation
    assert np.allclose(pose_series([[0.0, 0, 0]], [-q], "pose", 2.0), out)


def test_too_few_to_cluster() -> None:
    rng = np.random.default_rng(1)
    eps = [_episode("a", "above", True, rng), _episode("b", "side", False, rng), _still("c", rng)]
    m = motion_outcomes(eps)
    assert m.skipped is not None and "fewer than min_cluster_size 3" in m.skipped
    assert [c.label for c in m.clusters] == ["noise"]
    assert m.clusters[0].rate.n == 2
    assert m.failures_skipped is not None
    assert m.failure_noise == ("b",)
    assert m.labels == {"a": "noise", "b": "noise", "c": "none"}


def test_motion_outcomes_errors(two_shapes: list[Trajectory]) -> None:
    other = Trajectory(
        [0.0, 1.0],
        [[0, 0, 0], [1, 0, 0]],
        frame="wrist",
        reference="base",
        meta={"outcome": True, "context": "GRASP"},
    )
    with pytest.raises(UsageError, match=r"of 2 groups .*frame 'wrist'"):
        motion_outcomes([*two_shapes, other])
    assert motion_outcomes([*two_shapes, other], frame="hand").ignored == {
        "other frame or reference": 1
    }
    with pytest.raises(UsageError, match="appears twice"):
        motion_outcomes([two_shapes[0], two_shapes[0]])
    with pytest.raises(UsageError, match="no episodes of task 'PUTDOWN'"):
        motion_outcomes(two_shapes, task="PUTDOWN")
    with pytest.raises(UsageError, match="min_cluster_size"):
        motion_outcomes(two_shapes, min_cluster_size=1)
    with pytest.raises(UsageError, match="min_reach"):
        motion_outcomes(two_shapes, min_reach=-1.0)
    with pytest.raises(UsageError, match="records an outcome"):
        motion_outcomes([_traj({"task_id": "x", "context": "GRASP"})])


def test_unknown_outcomes_are_named_and_still_clustered_by_shape(
    two_shapes: list[Trajectory],
) -> None:
    from dataclasses import replace

    unknown = [
        replace(t, meta={**t.meta, "outcome": "unknown", "failures": [], "escaped": []})
        for t in two_shapes
    ]
    table = group_outcomes([*unknown, _task("t", Outcome.unknown())])
    assert table.groups == () and table.ignored == {"outcome unknown": len(unknown) + 1}
    with pytest.raises(UsageError, match="motion_clusters"):
        motion_outcomes(unknown)
    shapes = motion_clusters(unknown)
    known = motion_outcomes(two_shapes)  # the same motions with their outcomes
    assert [(c.label, c.member_ids) for c in shapes.clusters] == [
        (c.label, c.member_ids) for c in known.clusters
    ]
    assert shapes.did_not_move is not None and known.did_not_move is not None
    assert shapes.did_not_move.member_ids == known.did_not_move.member_ids
    assert shapes.labels == known.labels
    assert shapes.outcomes == {"unknown": len(unknown)}
    assert "motion clusters by shape" in shapes.render()
    json.dumps(shapes.to_dict(), allow_nan=False)


def test_an_unknown_outcome() -> None:
    unknown = Outcome.unknown()
    assert (unknown.succeeded, unknown.label, unknown.known) == (None, "unknown", False)
    assert Outcome(False).known and Outcome(True).label == "succeeded"
    with pytest.raises(UsageError, match="unknown outcome has no escaped"):
        Outcome(None, ("ObjectLost",), ("ObjectLost",))


def test_clusters_are_numbered_from_1_and_said_to_be_not_the_kbs(
    two_shapes: list[Trajectory],
) -> None:
    m = motion_outcomes(two_shapes)
    numbered = [c.label for c in m.clusters if c.label != "noise"]
    assert numbered == [str(k) for k in range(1, len(numbered) + 1)]
    assert [f.label for f in m.failure_motions] == [
        f"F{k}" for k in range(1, len(m.failure_motions) + 1)
    ]
    assert set(m.labels.values()) <= {*numbered, "noise", "none"}
    text = m.render()
    assert "numbered from 1; not the KB's motions" in text
