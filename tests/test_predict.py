"""Success prediction: features, the decision tree, its JSON model file, predictions."""

from __future__ import annotations

import copy
import json
import math
import re
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from sklearn import metrics

from robomem.analysis.outcomes import motion_outcomes
from robomem.analysis.predict import (
    MODEL_FORMAT,
    OutcomeModel,
    episode_features,
    evaluate,
    from_dict,
    load,
    predict,
    train,
)
from robomem.errors import FormatError, RecordError, SourceNotFoundError, UsageError
from robomem.model import Trajectory

DOWN = Rotation.from_euler("x", 180, degrees=True).as_quat()
TILTED = Rotation.from_euler("xy", [180, 50], degrees=True).as_quat()
START = np.array([0.3, 0.0, 0.6])


def episode(
    ident: str,
    obj: np.ndarray | None,
    ok: bool,
    rng: np.random.Generator,
    *,
    kind: str = "cup",
    turn: np.ndarray = DOWN,
    moved: bool = True,
    failure: str = "ObjectLost",
) -> Trajectory:
    """A GRASP episode: from START over the object, down to it; or standing still."""
    target = obj if obj is not None else np.array([0.6, 0.0, 0.1])
    if moved:
        s = np.linspace(0.0, 1.0, 30)[:, None]
        pre = target + np.array([0.0, 0.0, 0.15])
        path = np.where(
            s < 0.7, START + (pre - START) * s / 0.7, pre + (target - pre) * (s - 0.7) / 0.3
        )
        path = path + rng.normal(0.0, 0.002, path.shape)
    else:
        path = START + rng.normal(0.0, 0.0005, (5, 3))
    meta: dict[str, Any] = {
        "task_id": ident,
        "context": "GRASP",
        "outcome": "succeeded" if ok else "failed",
        "failures": [] if ok else [failure],
        "escaped": [] if ok else [failure],
    }
    if obj is not None:
        meta["object"] = {
            "id": f"{kind}_{ident}",
            "kind": kind,
            "designator": f"designator_{ident}",
            "time": 0.0,
            "position": [float(v) for v in obj],
            "frame": "base",
        }
    return Trajectory(
        np.arange(len(path)) * 0.1,
        path,
        np.tile(turn, (len(path), 1)),
        frame="hand",
        reference="base",
        meta=meta,
    )


def at(distance: float, angle: float, z: float = 0.1) -> np.ndarray:
    a = math.radians(angle)
    return np.array([distance * math.cos(a), distance * math.sin(a), z])


@pytest.fixture(scope="module")
def by_distance() -> list[Trajectory]:
    """80 episodes that fail exactly when the object is farther than 0.7 m."""
    rng = np.random.default_rng(11)
    out = []
    for i in range(80):
        d, a = rng.uniform(0.35, 1.0), rng.uniform(-60.0, 60.0)
        out.append(episode(f"D{i}", at(d, a), d <= 0.7, rng, kind=("cup", "box")[i % 2]))
    return out


@pytest.fixture(scope="module")
def by_approach() -> list[Trajectory]:
    """60 episodes: the tilted approach fails 4 times in 5, the one from above 1 in 10;
    6 more fail before any motion."""
    rng = np.random.default_rng(12)
    out = []
    for i in range(60):
        tilted = i % 2 == 1
        ok = rng.random() >= (0.8 if tilted else 0.1)
        obj = at(rng.uniform(0.4, 0.8), rng.uniform(-30.0, 30.0))
        out.append(episode(f"P{i}", obj, ok, rng, turn=TILTED if tilted else DOWN))
    out += [
        episode(f"S{i}", None, False, rng, moved=False, failure="ObjectNotFound") for i in range(6)
    ]
    return out


@pytest.fixture(scope="module")
def distance_model(by_distance: list[Trajectory]) -> OutcomeModel:
    return train(by_distance[:60], held_out=by_distance[60:])


# ---------------------------------------------------------------- features


def test_episode_features() -> None:
    rng = np.random.default_rng(0)
    t = episode("x", np.array([0.3, -0.4, 0.12]), True, rng, kind="bowl")
    f = episode_features(t, "2", id="x", succeeded=True)
    assert f.object_distance == pytest.approx(0.5)
    assert f.object_angle == pytest.approx(math.degrees(math.atan2(-0.4, 0.3)))
    assert f.object_height == pytest.approx(0.12)
    assert (f.object_kind, f.approach, f.missing) == ("bowl", "2", None)
    assert f.start == tuple(float(v) for v in t.positions[0])
    assert episode_features(
        Trajectory(
            [0.0], [[1.0, 1.0, 1.0]], reference="b", meta={"object": {"position": [-1, 0, 0]}}
        ),
        "0",
    ).object_angle == pytest.approx(180.0)
    # no object, a position in another frame: missing, and why
    bare = episode_features(episode("y", None, True, rng), "0")
    assert (bare.object_distance, bare.object_kind, bare.missing) == (
        None,
        None,
        "no meta['object']",
    )
    meta = dict(t.meta)
    meta["object"] = {**meta["object"], "frame": "map"}
    moved = Trajectory(
        t.times, t.positions, t.orientations, frame="hand", reference="base", meta=meta
    )
    f = episode_features(moved, "0")
    assert f.object_distance is None and f.object_kind == "bowl"
    assert f.missing == "object position in 'map', not the reference 'base'"


@pytest.mark.parametrize("bad", [[1.0, 2.0], ["a", 1.0, 2.0], [1.0, 2.0, float("nan")], "here"])
def test_episode_features_rejects_bad_positions(bad: Any) -> None:
    t = Trajectory([0.0], [[0.0, 0.0, 0.0]], meta={"object": {"position": bad}})
    with pytest.raises(UsageError, match=r"episode 'e': meta\['object'\]\['position'\]"):
        episode_features(t, "0", id="e")
    with pytest.raises(UsageError, match="must be a mapping"):
        episode_features(Trajectory([0.0], [[0.0, 0, 0]], meta={"object": [1, 2]}), "0")


# ---------------------------------------------------------------- the tree


def test_tree_finds_the_distance_rule(distance_model: OutcomeModel) -> None:
    m = distance_model
    assert m.groups == ("object_pose", "object_kind", "approach", "start")
    cv = m.cross_validation
    assert cv is not None and cv.folds == 5
    assert cv.accuracy > cv.baseline_accuracy + 0.2
    assert cv.balanced_accuracy > 0.85 and cv.baseline_balanced_accuracy == 0.5
    assert cv.brier < cv.baseline_brier_score
    # the root splits on the object's distance, near 0.7 m
    assert m.columns[int(m.tree.feature[0])].name == "object_distance"
    assert float(m.tree.threshold[0]) == pytest.approx(0.7, abs=0.03)
    words = [r.text for r in m.rules()]
    # printed to three significant digits, rounded down (never past the threshold)
    found = re.search(r"the object is at most ([0-9.]+) m away", " ".join(words))
    assert found is not None, words
    threshold = found.group(1)
    step = 10.0 ** -len(threshold.partition(".")[2])
    assert 0 <= float(m.tree.threshold[0]) - float(threshold) < step
    assert any(
        f"the object is farther than {threshold} m" in w and "then fails" in w for w in words
    )
    assert "object_distance" in m.needs()
    # held out: the last 20 episodes
    held = m.held_out
    assert held is not None and held.n == 20
    assert held.accuracy > held.baseline
    assert held.brier < held.baseline_brier
    text = m.render()
    assert "features used: object_pose, object_kind, approach, start" in text
    assert "5-fold cross-validation" in text and "held out (20 episodes)" in text


def test_evaluate_against_the_training_majority(
    distance_model: OutcomeModel, by_distance: list[Trajectory]
) -> None:
    ev = evaluate(distance_model, by_distance[60:])
    truth = [t.meta["outcome"] == "succeeded" for t in by_distance[60:]]
    majority = distance_model.majority
    assert ev.baseline == pytest.approx(np.mean([t == majority for t in truth]))
    assert ev.succeeded == tuple(truth)
    assert ev == distance_model.held_out
    # The scores against scikit-learn's, from the probabilities and outcomes alone: the
    # tree predicts success where p > 0.5, the baseline the training majority, and the
    # baseline's probability is the training success rate.
    y = np.array(ev.succeeded)
    p = np.array(ev.p_success)
    guess = p > 0.5
    base = np.full(len(y), majority)
    rate = distance_model.training["succeeded"] / distance_model.training["episodes"]
    assert ev.accuracy == pytest.approx(metrics.accuracy_score(y, guess), abs=1e-15)
    assert ev.baseline == pytest.approx(metrics.accuracy_score(y, base), abs=1e-15)
    assert ev.balanced_accuracy == pytest.approx(
        metrics.balanced_accuracy_score(y, guess), abs=1e-15
    )
    assert ev.baseline_balanced == pytest.approx(
        metrics.balanced_accuracy_score(y, base), abs=1e-15
    )
    assert ev.brier == pytest.approx(metrics.brier_score_loss(y, p), abs=1e-15)
    assert ev.baseline_brier == pytest.approx(
        metrics.brier_score_loss(y, np.full(len(y), rate)), abs=1e-15
    )
    assert 0.5 < ev.accuracy < 1.0  # both outcomes, and not all of them right


def test_cross_validation_scores_are_scikit_learns(
    distance_model: OutcomeModel, by_distance: list[Trajectory]
) -> None:
    # The folds redone with scikit-learn's own cross_validate and scorers, on the
    # features the model encodes, with the tree settings the model records.
    from sklearn.model_selection import StratifiedKFold, cross_validate
    from sklearn.tree import DecisionTreeClassifier

    from robomem.analysis.outcomes import collect_episodes

    m = distance_model
    params = m.params
    motions = motion_outcomes(
        by_distance[:60],
        clusterer=params["clusterer"],
        min_cluster_size=params["min_cluster_size"],
        min_reach=m.min_reach,
    )
    feats = [
        episode_features(e.trajectory, motions.labels[e.id], id=e.id, succeeded=e.succeeded)
        for e in collect_episodes(by_distance[:60]).episodes
    ]
    assert len(feats) == m.training["episodes"]
    x = m.encode(feats)
    y = np.array([int(bool(f.succeeded)) for f in feats])
    scores = cross_validate(
        DecisionTreeClassifier(
            max_depth=params["max_depth"],
            min_samples_leaf=params["min_samples_leaf"],
            class_weight=params["class_weight"],
            random_state=params["random_state"],
        ),
        x,
        y,
        cv=StratifiedKFold(5, shuffle=True, random_state=params["random_state"]),
        scoring=("accuracy", "balanced_accuracy", "neg_brier_score"),
    )
    cv = m.cross_validation
    assert cv is not None
    np.testing.assert_allclose(cv.tree, scores["test_accuracy"], atol=1e-15)
    np.testing.assert_allclose(cv.tree_balanced, scores["test_balanced_accuracy"], atol=1e-15)
    np.testing.assert_allclose(cv.tree_brier, -scores["test_neg_brier_score"], atol=1e-15)


def test_the_tree_uses_the_approach_and_predicts_best_first(by_approach: list[Trajectory]) -> None:
    m = train(by_approach)
    # the six that did not move are left out: their 'none' would give them away
    assert m.training["excluded"] == {
        "did not move (the leakage rule: the approach is a feature)": 6
    }
    assert m.training["episodes"] == 60
    assert "none" not in m.approaches
    assert any(n.startswith("approach=") for n in m.needs())
    motions = motion_outcomes(by_approach)
    tilted = {t.meta["task_id"] for t in by_approach if np.allclose(t.orientations[0], TILTED)}
    worst = motions.by_rate()[0]
    assert set(worst.member_ids) <= tilted
    answer = predict(m, object_distance=0.6, object_angle=0.0, object_kind="cup", start=START)
    assert len(answer.candidates) == len([a for a in m.approaches if a != "noise"])
    ps = [c.p_success for c in answer.candidates]
    assert ps == sorted(ps, reverse=True)
    assert answer.best.cluster != worst.label
    assert answer.candidates[-1].cluster == worst.label
    assert answer.candidates[-1].p_success < 0.5
    one = predict(
        m,
        object_distance=0.6,
        object_angle=0.0,
        cluster=worst.label,
        object_kind="cup",
        start=START,
    )
    assert [c.cluster for c in one.candidates] == [worst.label]
    assert "approach" in json.dumps(one.to_dict())
    assert f"approach {worst.label}: p(success)" in one.render()


def test_situation_only_model_keeps_the_episodes_that_did_not_move(
    by_approach: list[Trajectory],
) -> None:
    rng = np.random.default_rng(2)
    # give the still ones an object pose, far away: the object was out of reach
    far = [episode(f"F{i}", at(1.2, 0.0), False, rng, moved=False) for i in range(8)]
    m = train([*by_approach[:60], *far], features=["object_pose"])
    assert m.groups == ("object_pose",)
    assert m.training["episodes"] == 68
    assert m.unused["approach"] == "not asked for"
    answer = predict(m, object_distance=1.2, object_angle=0.0, cluster="0")
    assert answer.best.cluster is None and answer.best.p_success < 0.2
    assert any("cluster" in why for why in answer.ignored)


def test_missing_object_poses_are_not_used(by_approach: list[Trajectory]) -> None:
    rng = np.random.default_rng(4)
    bare = [
        *by_approach[:40],
        episode("nopose1", None, True, rng),
        episode("nopose2", None, False, rng),
    ]
    m = train(bare)
    assert "object_pose" not in m.groups and "object_kind" not in m.groups
    assert m.unused["object_pose"] == "2 of 42 episodes lack it (no meta['object'] 2)"
    assert m.unused["object_kind"] == "2 of 42 episodes lack it"
    answer = predict(m, object_distance=0.5, start=START)
    assert any(
        why.startswith("object_distance (the model has no object pose") for why in answer.ignored
    )
    # asked for, the episodes without a pose are excluded and counted
    asked = train(bare, features=["object_pose", "approach"])
    assert asked.training["excluded"] == {"no object_pose": 2}


def test_train_errors(by_distance: list[Trajectory]) -> None:
    near = [t for t in by_distance if t.meta["outcome"] == "succeeded"]
    with pytest.raises(UsageError, match="episodes succeeded: a success model needs both"):
        train(near)
    with pytest.raises(UsageError, match="unknown feature groups"):
        train(by_distance, features=["colour"])
    with pytest.raises(UsageError, match="max_depth"):
        train(by_distance, max_depth=0)
    with pytest.raises(UsageError, match="class_weight"):
        train(by_distance, class_weight="auto")  # type: ignore[arg-type]


def test_cross_validation_needs_two_of_each(by_distance: list[Trajectory]) -> None:
    rng = np.random.default_rng(6)
    one_failure = [*(t for t in by_distance[:20] if t.meta["outcome"] == "succeeded")]
    one_failure.append(episode("bad", at(0.9, 0.0), False, rng))
    m = train(one_failure, min_samples_leaf=1)
    assert m.cross_validation is None
    assert m.cv_skipped == "the rarer outcome has 1 episode(s); cross-validation needs 2"


# ---------------------------------------------------------------- predict


def test_predict_errors(distance_model: OutcomeModel) -> None:
    with pytest.raises(UsageError, match="unknown object kind 'bowl'; the model knows: box, cup"):
        predict(distance_model, object_distance=0.5, object_angle=0.0, object_kind="bowl")
    known = ", ".join(distance_model.approaches)
    with pytest.raises(
        UsageError, match=f"unknown approach cluster '99'; the model knows: {known}"
    ):
        predict(distance_model, object_distance=0.5, cluster=99)
    with pytest.raises(UsageError, match="'none' .* is no approach"):
        predict(distance_model, object_distance=0.5, cluster="none")
    with pytest.raises(UsageError, match="the model's rules use object_distance"):
        predict(distance_model, object_angle=0.0)
    with pytest.raises(UsageError, match="object_distance must be a finite number"):
        predict(distance_model, object_distance=float("inf"))
    with pytest.raises(UsageError, match="start must be three"):
        predict(distance_model, object_distance=0.5, start=[1.0, 2.0])


def test_predict_follows_the_rule(distance_model: OutcomeModel) -> None:
    near = predict(distance_model, object_distance=0.5, object_angle=10.0, object_kind="cup")
    far = predict(distance_model, object_distance=0.9, object_angle=10.0, object_kind="cup")
    assert near.p_success == 1.0 and near.best.succeeds
    assert far.p_success == 0.0 and not far.best.succeeds
    # the rules do not depend on the approach: one answer, for any approach
    assert [c.cluster for c in near.candidates] == [None]
    assert "the approach: the rules do not depend on it" in near.ignored
    assert "farther than" in far.render()


# ---------------------------------------------------------------- the model file


def test_json_round_trip(
    distance_model: OutcomeModel, by_distance: list[Trajectory], tmp_path: Path
) -> None:
    path = distance_model.save(tmp_path / "models" / "grasp.json")
    assert path.is_file() and not list(path.parent.glob(".*.tmp"))
    doc = json.loads(path.read_text())
    assert (doc["format"], doc["version"]) == (MODEL_FORMAT, 1)
    loaded = load(path)
    assert loaded.estimator is None
    assert loaded.to_dict() == distance_model.to_dict()
    assert [r.text for r in loaded.rules()] == [r.text for r in distance_model.rules()]
    # the loaded model walks its JSON tree: the same probabilities as scikit-learn's
    motions = motion_outcomes(by_distance[:60])
    feats = [episode_features(t, motions.labels[t.meta["task_id"]]) for t in by_distance[:60]]
    x = distance_model.encode(feats)
    expected = distance_model.estimator.predict_proba(x)[:, 1]
    assert np.array_equal(loaded.probability(x), expected)
    rng = np.random.default_rng(0)
    noise = x + rng.normal(0.0, 0.3, x.shape)
    assert np.array_equal(
        loaded.probability(noise), distance_model.estimator.predict_proba(noise)[:, 1]
    )
    assert evaluate(loaded, by_distance[60:]) == evaluate(distance_model, by_distance[60:])


def _broken(model: OutcomeModel, tmp_path: Path, change: Any) -> Path:
    doc = copy.deepcopy(model.to_dict())
    change(doc)
    path = tmp_path / "broken.json"
    path.write_text(json.dumps(doc))
    return path


def _set(*keys: Any, value: Any) -> Any:
    def change(doc: Any) -> None:
        for key in keys[:-1]:
            doc = doc[key]
        doc[keys[-1]] = value

    return change


@pytest.mark.parametrize(
    ("change", "location", "message"),
    [
        (_set("tree", "threshold", 0, value="x"), "$.tree.threshold[0]", "finite number"),
        (_set("tree", "left", 0, value=99), "$.tree.left[0]", "node index"),
        (_set("tree", "left", 0, value=0), "$.tree.left[0]", "node index"),
        (_set("tree", "feature", 0, value=999), "$.tree.feature[0]", "column index"),
        (_set("tree", "n_samples", 0, value=0), "$.tree.n_samples[0]", ">= 1"),
        (_set("tree", "value", 1, value=[0.5]), "$.tree.value[1]", "expected 2 elements"),
        (_set("columns", 0, "group", value="colour"), "$.columns[0].group", "expected one of"),
        (_set("columns", 3, "name", value="kind=bowl"), "$.columns[3].name", "expected 'kind=box'"),
        (_set("clusters", 0, "radius", value=-1.0), "$.clusters[0].radius", ">= 0"),
        (
            _set("clusters", 0, "orientations", 0, value=[0.0, 0.0, 0.0, 2.0]),
            "$.clusters[0].orientations[0]",
            "unit quaternion",
        ),
        (_set("training", "succeeded", value=1), "$.training", "is not episodes"),
        (_set("shape", value="points"), "$.shape", "'pose' or 'positions'"),
        (_set("extra", value=1), "$", r"unknown keys \['extra'\]"),
    ],
)
def test_load_errors_name_the_json_path(
    distance_model: OutcomeModel, tmp_path: Path, change: Any, location: str, message: str
) -> None:
    path = _broken(distance_model, tmp_path, change)
    with pytest.raises(RecordError, match=message) as err:
        load(path)
    assert err.value.location == location
    assert err.value.source == str(path)


def test_load_format_errors(distance_model: OutcomeModel, tmp_path: Path) -> None:
    with pytest.raises(SourceNotFoundError):
        load(tmp_path / "nothing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(FormatError, match="not JSON") as err:
        load(bad)
    assert err.value.location == "line 1 column 2"
    bad.write_text('{"threshold": NaN}')
    with pytest.raises(FormatError, match="NaN is not a JSON number"):
        load(bad)
    with pytest.raises(FormatError, match="not a robomem outcome model"):
        load(_broken(distance_model, tmp_path, _set("format", value="something")))
    with pytest.raises(FormatError, match="version 2; this robomem reads version 1"):
        load(_broken(distance_model, tmp_path, _set("version", value=2)))
    with pytest.raises(FormatError, match="expected a JSON object"):
        from_dict([1, 2])

    # a tree whose node is reached twice is no tree
    def twice(doc: Any) -> None:
        doc["tree"]["right"][0] = doc["tree"]["left"][0]

    with pytest.raises(RecordError, match="node 1 has 2 parents; a tree node has one") as err:
        load(_broken(distance_model, tmp_path, twice))
    assert err.value.location == "$.tree"


# ---------------------------------------------------------------- the simulator's truth


@pytest.fixture(scope="module")
def simulated(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[Trajectory], dict[str, str]]:
    """80 open-scene episodes in 8 experiments; the 'side' approach slips 4 times in 5.

    The simulator's default (side 65 %, above 3 %) makes side grasps that moved succeed
    about a third of the time, but 60 training episodes hold only 20 to 30 of them and
    their rate wanders (0.52 in the first 60 of seed 0); at 80 % the truth is clear
    enough for a test of this size. docs/benchmarks.md has the default rates on 200.
    """
    pytest.importorskip("pybullet")
    pytest.importorskip("ompl")
    from robomem.sim.episode import EpisodeConfig

    config = EpisodeConfig(p_drop={"above": 0.03, "side": 0.8, "around": 0.06})
    from typer.testing import CliRunner

    from robomem.cli import app
    from robomem.io.store import read_episodes
    from robomem.sim.experiment import simulate

    root = tmp_path_factory.mktemp("sim")
    simulate(root / "sim", episodes=80, scene="open", bags=False, config=config, workers=2)
    experiments = sorted(str(p) for p in (root / "sim").glob("experiment-*"))
    result = CliRunner().invoke(
        app,
        [
            "ingest",
            *experiments,
            "--frame",
            "panda_hand",
            "--reference",
            "panda_link0",
            "--task",
            "GRASP",
            "-o",
            str(root / "store"),
        ],
    )
    assert result.exit_code == 0, result.output
    strategy = {}
    for truth in (root / "sim").glob("experiment-*/truth.json"):
        for ep in json.loads(truth.read_text())["episodes"]:
            strategy[ep["task_id"]] = ep["strategy"]
    return read_episodes(root / "store"), strategy


@pytest.mark.slow
def test_truth_the_failure_prone_strategy_is_found(
    simulated: tuple[list[Trajectory], dict[str, str]],
) -> None:
    episodes, strategy = simulated
    m = motion_outcomes(episodes)
    clusters = [c for c in m.clusters if c.label != "noise" and c.rate.n >= 5]
    worst = min(clusters, key=lambda c: c.rate.rate)
    kinds = Counter(strategy[i] for i in worst.member_ids)
    assert kinds["side"] >= 0.8 * len(worst.member_ids), kinds
    best = max(clusters, key=lambda c: c.rate.rate)
    assert Counter(strategy[i] for i in best.member_ids).most_common(1)[0][0] == "above"
    # the stereotypical bad motions are side motions too
    assert m.failure_motions
    for f in m.failure_motions:
        assert Counter(strategy[i] for i in f.member_ids)["side"] >= 0.8 * len(f.member_ids)


@pytest.mark.slow
def test_truth_the_tree_beats_the_baseline_on_later_experiments(
    simulated: tuple[list[Trajectory], dict[str, str]],
) -> None:
    episodes, _ = simulated

    # train on the first six experiments, test on the last two
    def experiment(t: Trajectory) -> int:
        (name,) = {
            p.name
            for s in t.meta["sources"]
            for p in Path(s).parents
            if p.name.startswith("experiment-")
        }
        return int(name.removeprefix("experiment-"))

    first = [t for t in episodes if experiment(t) < 6]
    last = [t for t in episodes if experiment(t) >= 6]
    assert len(first) == 60 and len(last) == 20
    m = train(first, held_out=last)
    held = m.held_out
    assert held is not None
    assert held.accuracy > held.baseline
    assert held.balanced_accuracy > held.baseline_balanced
    assert held.brier < held.baseline_brier


# ---------------------------------------------------------------- a model by hand


def hand_model() -> dict[str, Any]:
    """A model document written by hand: distance splits, then two approach clusters."""
    leaves = {1: (10, 9), 4: (10, 1), 6: (5, 5), 7: (5, 0), 8: (5, 4)}
    n = {**leaves, 5: (10, 4), 3: (15, 9), 2: (25, 10), 0: (35, 19)}
    feature = [0, -2, 0, 3, -2, 4, -2, -2, -2]
    return {
        "format": MODEL_FORMAT,
        "version": 1,
        "task": "GRASP",
        "frame": "hand",
        "reference": "base",
        "columns": [
            {"name": "object_distance", "group": "object_pose", "value": None},
            {"name": "object_angle", "group": "object_pose", "value": None},
            {"name": "object_height", "group": "object_pose", "value": None},
            {"name": "approach=0", "group": "approach", "value": "0"},
            {"name": "approach=1", "group": "approach", "value": "1"},
        ],
        "groups": ["object_pose", "approach"],
        "unused": {"object_kind": "by hand", "start": "by hand"},
        "tree": {
            "feature": feature,
            "threshold": [0.5, -2.0, 0.8, 0.5, -2.0, 0.5, -2.0, -2.0, -2.0],
            "left": [1, -1, 3, 5, -1, 7, -1, -1, -1],
            "right": [2, -1, 4, 6, -1, 8, -1, -1, -1],
            "value": [[float(n[i][0] - n[i][1]), float(n[i][1])] for i in range(9)],
            "n_samples": [n[i][0] for i in range(9)],
            "n_succeeded": [n[i][1] for i in range(9)],
        },
        "clusters": [
            {
                "label": label,
                "members": 10,
                "successes": 7,
                "low": 0.4,
                "high": 0.9,
                "description": f"shape {label}",
                "positions": [[0.0, 0.0, 0.0], [1.0, float(label), 0.0]],
                "orientations": None,
                "radius": 0.5,
            }
            for label in ("0", "1")
        ],
        "min_reach": 0.02,
        "shape": "positions",
        "orientation_scale": 0.5,
        "training": {"episodes": 35, "succeeded": 19, "failed": 16, "excluded": {}},
        "params": {},
        "cross_validation": None,
        "cv_skipped": "by hand",
        "held_out": None,
    }


def test_rules_in_words_by_hand() -> None:
    m = from_dict(hand_model())
    assert [r.text for r in m.rules()] == [
        "if the object is at most 0.50 m away then succeeds, p(success) = 0.90, 10 episodes "
        "(9 succeeded)",
        "if the object is farther than 0.50 m and at most 0.799 m away and the approach is none "
        "of clusters 0, 1 then fails, p(success) = 0.00, 5 episodes (0 succeeded)",
        "if the object is farther than 0.50 m and at most 0.799 m away and the approach is "
        "cluster 1 (shape 1) then succeeds, p(success) = 0.80, 5 episodes (4 succeeded)",
        "if the object is farther than 0.50 m and at most 0.799 m away and the approach is "
        "cluster 0 (shape 0) then succeeds, p(success) = 1.00, 5 episodes (5 succeeded)",
        "if the object is farther than 0.799 m then fails, p(success) = 0.10, 10 episodes "
        "(1 succeeded)",
    ]
    assert m.needs() == ("object_distance", "approach=0", "approach=1")
    answer = predict(m, object_distance=0.6)
    assert [(c.cluster, c.p_success) for c in answer.candidates] == [("0", 1.0), ("1", 0.8)]
    assert predict(m, object_distance=0.9).p_success == pytest.approx(0.1)
    assert predict(m, object_distance=0.6, cluster=1).p_success == pytest.approx(0.8)
    # the float32 rounding scikit-learn applies: 0.5 + 1e-12 is 0.5 as float32, so left
    assert predict(m, object_distance=0.5 + 1e-12, cluster="0").p_success == pytest.approx(0.9)
    assert m.to_dict() == {**hand_model(), "rules": [r.text for r in m.rules()]}


def test_a_rule_prints_its_threshold_as_the_tree_compares_it() -> None:
    """0.0466 printed as 0.05 read "at most 0.05 m ... succeeds" while 0.05 went right."""
    doc = hand_model()
    doc["tree"]["threshold"][0] = 0.0466
    m = from_dict(doc)
    first = m.rules()[0].text
    number = re.fullmatch(r"if the object is at most ([0-9.]+) m away then succeeds.*", first)
    assert number is not None, first
    shown = number.group(1)
    step = 10.0 ** -len(shown.partition(".")[2])  # the precision it is printed to
    # What the rule says of the number it prints, and of the next one, the tree does.
    assert predict(m, object_distance=float(shown), cluster="0").p_success == pytest.approx(0.9)
    assert predict(m, object_distance=float(shown) + step, cluster="0").p_success == 1.0
    assert f"farther than {shown} m" in m.rules()[1].text
    # A threshold a float32 value exceeds: 0.8 is 0.800000012 as float32, so 0.8 goes right.
    assert predict(m, object_distance=0.8, cluster="0").p_success == pytest.approx(0.1)


def test_episodes_without_task_ids(by_approach: list[Trajectory]) -> None:
    bare = [
        Trajectory(
            t.times,
            t.positions,
            t.orientations,
            frame=t.frame,
            reference=t.reference,
            meta={k: v for k, v in t.meta.items() if k != "task_id"},
        )
        for t in by_approach
    ]
    m = train(bare)
    assert m.training["episodes"] == 60
    assert m.training["excluded"] == {
        "did not move (the leakage rule: the approach is a feature)": 6
    }


def test_a_model_prints_in_one_short_line() -> None:
    m = from_dict(hand_model())
    text = repr(m)
    assert text == (
        "OutcomeModel(GRASP: hand in base; 35 episodes, 19 succeeded; 5 rules on "
        "object_distance, approach=0, approach=1; 2 clusters)"
    )
