"""The household simulation and the per-strategy slip rate, against their known truth.

One small household simulation (30 episodes in three experiments, no bags) is shared by
most tests; the truth it writes is what the logs are checked against.
"""

from __future__ import annotations

import itertools
import json
import math
import pickle
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("pybullet")
pytest.importorskip("ompl")

from lxml import etree
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from robomem.cli import app
from robomem.errors import UsageError
from robomem.io.knowrob import read_tasks
from robomem.sim.episode import DEFAULT_P_DROP, EpisodeConfig
from robomem.sim.experiment import simulate, simulate_experiment
from robomem.sim.household import (
    COMPANION_GAP,
    Area,
    Arrangement,
    Household,
    in_view,
    make_timeline,
)
from robomem.sim.world import OBJECT_SIZES, Pose

SEED = 11
EPISODES = 30
KNOWROB = "{http://knowrob.org/kb/knowrob.owl#}"
RDF = "{http://www.w3.org/1999/02/22-rdf-syntax-ns#}"


@pytest.fixture(scope="module")
def household(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("household")
    simulate(
        root,
        episodes=EPISODES,
        scene="open",
        seed=SEED,
        per_experiment=10,
        workers=2,
        bags=False,
        household=True,
    )
    return root


def summary(root: Path) -> dict[str, Any]:
    return json.loads((root / "truth.json").read_text())


def experiments(root: Path) -> list[tuple[Path, dict[str, Any]]]:
    return [
        (folder, json.loads((folder / "truth.json").read_text()))
        for folder in sorted(root.glob("experiment-*"))
    ]


def all_episodes(root: Path) -> list[dict[str, Any]]:
    return [ep for _, truth in experiments(root) for ep in truth["episodes"]]


def individuals(path: Path) -> dict[str, etree._Element]:
    parser = etree.XMLParser(no_network=True, load_dtd=True, remove_comments=True)
    root = etree.parse(str(path), parser).getroot()
    return {(e.get(f"{RDF}about") or "").rpartition("#")[2]: e for e in root}


def ref(element: etree._Element, prop: str) -> list[str]:
    return [
        (e.get(f"{RDF}resource") or "").rpartition("#")[2] for e in element.iter(f"{KNOWROB}{prop}")
    ]


def rdf_type(element: etree._Element) -> list[str]:
    return [(e.get(f"{RDF}resource") or "").rpartition("#")[2] for e in element.iter(f"{RDF}type")]


def pose_of(element: etree._Element) -> np.ndarray:
    return np.array(
        [
            [float(element.findtext(f"{KNOWROB}m{r}{c}") or "nan") for c in range(4)]
            for r in range(4)
        ]
    )


# --- the slip rate per strategy ----------------------------------------------------------


def test_the_slip_rate_is_per_strategy(tmp_path: Path) -> None:
    def run(p_drop: dict[str, float], name: str) -> list[tuple[str, str | None, str]]:
        config = EpisodeConfig(p_not_found=0.0, p_drop=p_drop)
        result = simulate_experiment(
            tmp_path / name, episodes=6, seed=2, bags=False, config=config, household=True
        )
        return [(ep.strategy, ep.failure, ep.object_name) for ep in result.episodes]

    side_slips = run({"above": 0.0, "side": 1.0, "around": 0.0}, "side")
    above_slips = run({"above": 1.0, "side": 0.0, "around": 0.0}, "above")
    strategies = {s for s, _, _ in side_slips}
    assert strategies == {"above", "side"}
    # The rates change which lifts fail, never what the seed draws.
    assert [(s, o) for s, _, o in side_slips] == [(s, o) for s, _, o in above_slips]
    lifted: Counter[str] = Counter()
    for (strategy, lost_side, _), (_, lost_above, _) in zip(side_slips, above_slips, strict=True):
        if not {lost_side, lost_above} <= {None, "ObjectLost"}:
            continue  # never lifted (no grasp found)
        lifted[strategy] += 1
        slipping = "side" if strategy == "side" else "above"
        assert (lost_side == "ObjectLost") == (slipping == "side"), (strategy, lost_side)
        assert (lost_above == "ObjectLost") == (slipping == "above"), (strategy, lost_above)
    assert lifted["side"] >= 1 and lifted["above"] >= 1


def test_the_episode_config_checks_and_travels() -> None:
    config = EpisodeConfig()
    assert dict(config.p_drop) == dict(DEFAULT_P_DROP)
    assert max(config.p_drop, key=config.drop_rate) == "side"
    rates = {"above": 0.1, "side": 0.2, "around": 0.3}
    custom = EpisodeConfig(p_drop=rates)
    rates["side"] = 0.9  # the config keeps its own copy
    assert custom.drop_rate("side") == 0.2
    assert pickle.loads(pickle.dumps(custom)) == custom
    assert hash(custom) == hash(EpisodeConfig(p_drop={"around": 0.3, "side": 0.2, "above": 0.1}))
    with pytest.raises(UsageError, match="missing \\['around'\\]"):
        EpisodeConfig(p_drop={"above": 0.1, "side": 0.2})
    with pytest.raises(UsageError, match="unknown \\['sideways'\\]"):
        EpisodeConfig(p_drop={**DEFAULT_P_DROP, "sideways": 0.1})
    with pytest.raises(UsageError, match="p_drop\\['side'\\] must be a probability"):
        EpisodeConfig(p_drop={**DEFAULT_P_DROP, "side": 1.5})
    with pytest.raises(UsageError, match="p_not_found"):
        EpisodeConfig(p_not_found=-0.1)
    budget = EpisodeConfig(plan_checks=500)
    assert pickle.loads(pickle.dumps(budget)).plan_checks == 500
    for bad in (0, -1, 2.5, True):
        with pytest.raises(UsageError, match="plan_checks must be a positive integer"):
            EpisodeConfig(plan_checks=bad)
    with pytest.raises(UsageError, match="unknown strategy"):
        config.drop_rate("below")


# --- the household: arguments ---------------------------------------------------------------


def test_the_household_is_for_the_open_scene(tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="supports the 'open' scene only"):
        simulate_experiment(tmp_path / "x", scene="cluttered", episodes=1, household=True)
    with pytest.raises(UsageError, match="supports the 'open' scene only"):
        simulate(tmp_path / "y", episodes=1, scene="shelf", household=True)
    with pytest.raises(UsageError, match="3 steps for 2 episodes"):
        simulate_experiment(tmp_path / "z", episodes=2, household=make_timeline(3, seed=0))
    result = CliRunner().invoke(
        app, ["simulate", "-o", str(tmp_path / "c"), "--scene", "cluttered", "--household"]
    )
    assert result.exit_code == 1 and "'open' scene only" in result.output
    assert not any(tmp_path.iterdir())


def test_the_household_checks_its_layout() -> None:
    with pytest.raises(UsageError, match="p_move"):
        Household(p_move=1.2)
    with pytest.raises(UsageError, match="must lie on the table"):
        Household(areas=(Area("floor", (1.5, 0.0), 0.08, 1.0), Area("b", (0.8, 0.0), 0.08, 1.0)))
    with pytest.raises(UsageError, match="outside the Panda's reach"):
        Household(areas=(Area("far", (1.1, 0.0), 0.08, 1.0), Area("b", (0.8, 0.0), 0.08, 1.0)))
    with pytest.raises(UsageError, match="unknown objects \\['plate0'\\]"):
        Household(arrangements=(Arrangement("all", ("cup0", "box1", "cube2", "plate0")),))
    with pytest.raises(UsageError, match="exactly one arrangement"):
        Household(arrangements=(Arrangement("some", ("cup0", "box1")),))
    with pytest.raises(UsageError, match="do not fit area"):
        Household(areas=tuple(Area(f"a{k}", (0.8, 0.3 * k - 0.3), 0.02, 1.0) for k in range(3)))
    with pytest.raises(UsageError, match="need as many areas"):
        Household(areas=(Area("only", (0.8, 0.0), 0.08, 1.0),))


# --- determinism ---------------------------------------------------------------------------


def test_the_household_does_not_depend_on_the_workers(tmp_path: Path) -> None:
    args = ["--episodes", "6", "--seed", "3", "--per-experiment", "3", "--no-bags"]
    one = CliRunner().invoke(
        app, ["simulate", *args, "--household", "-o", str(tmp_path / "one"), "--workers", "1"]
    )
    assert one.exit_code == 0, one.output
    assert "household" in one.stdout
    simulate(
        tmp_path / "two",
        episodes=6,
        seed=3,
        per_experiment=3,
        workers=2,
        bags=False,
        household=True,
    )
    files = sorted(p.relative_to(tmp_path / "one") for p in (tmp_path / "one").rglob("*.*"))
    assert len(files) == 1 + 2 * 3  # the summary, and three files per experiment
    for name in files:
        assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "two" / name).read_bytes()


def test_the_timeline_comes_from_the_seed_and_continues(household: Path) -> None:
    timeline = make_timeline(EPISODES, seed=SEED)
    whole = summary(household)
    assert whole["moves"] == [m.to_dict() for m in timeline.moves]
    assert whole["household"] == timeline.to_dict()["household"]
    episodes = all_episodes(household)
    assert [ep["step"] for ep in episodes] == list(range(EPISODES))
    moved_into = {m["between"][1] for m in whole["moves"]}
    parts = experiments(household)
    assert len(parts) == 3
    for (_, before), (_, after) in itertools.pairwise(parts):
        last, first = before["episodes"][-1], after["episodes"][0]
        assert after["steps"][0] == last["step"] + 1 == first["step"]
        if first["step"] not in moved_into:  # nobody moved anything in between
            assert first["objects"] == last["objects"]
    # Every move is in the truth of the experiment whose episode it leads into.
    assert [m for _, t in parts for m in t["moves"]] == whole["moves"]
    for _, truth in parts:
        steps = range(*truth["steps"])
        assert all(m["between"][1] in steps for m in truth["moves"])


def test_moves_agree_with_the_object_poses(household: Path) -> None:
    whole = summary(household)
    areas = {a["name"]: a for a in whole["household"]["areas"]}
    arrangements = {a["name"]: a["objects"] for a in whole["household"]["arrangements"]}
    episodes = all_episodes(household)
    moves = {(m["between"][1], m["arrangement"]): m for m in whole["moves"]}
    assert any(m["from"] != m["to"] for m in moves.values())
    for ep in episodes:
        objects = {o["name"]: o for o in ep["objects"]}
        for obj in objects.values():
            area = areas[obj["area"]]
            xy = np.asarray(obj["pose"]["position"][:2])
            assert np.linalg.norm(xy - area["centre"][:2]) <= area["radius"] + 1e-9
        for names in arrangements.values():
            assert len({objects[n]["area"] for n in names}) == 1  # kept together
            for a, b in [(a, b) for a in names for b in names if a < b]:
                gap = np.linalg.norm(
                    np.subtract(objects[a]["pose"]["position"], objects[b]["pose"]["position"])
                )
                footprints = sum(
                    0.5 * math.hypot(*OBJECT_SIZES[objects[n]["kind"]][:2]) for n in (a, b)
                )
                assert gap >= footprints + COMPANION_GAP - 1e-9
        # Arrangements never share an area.
        held = {objects[names[0]]["area"] for names in arrangements.values()}
        assert len(held) == len(arrangements)
    for before, after in itertools.pairwise(episodes):
        was = {o["name"]: o for o in before["objects"]}
        now = {o["name"]: o for o in after["objects"]}
        for group, names in arrangements.items():
            move = moves.get((after["step"], group))
            if move is None:
                assert all(now[n] == was[n] for n in names), (after["step"], group)
            else:
                assert move["objects"] == names
                assert all(was[n]["area"] == move["from"] for n in names)
                assert all(now[n]["area"] == move["to"] for n in names)
                assert all(now[n]["pose"] != was[n]["pose"] for n in names)


# --- what the robot did and saw ----------------------------------------------------------


def test_the_areas_are_within_reach(household: Path) -> None:
    episodes = all_episodes(household)
    outcomes = Counter(ep["failure"] for ep in episodes)
    configured = outcomes[None] + outcomes["ObjectLost"] + outcomes["ObjectNotFound"]
    assert outcomes[None] >= len(episodes) // 2
    assert configured >= 0.8 * len(episodes), outcomes
    for ep in episodes:
        base = np.asarray(ep["base"]["position"])
        target = np.asarray(ep["object"]["pose"]["position"])
        assert 0.35 <= np.linalg.norm((target - base)[:2]) <= 0.75
        assert ep["object"]["name"] in {o["name"] for o in ep["objects"]}
    assert len({ep["object"]["name"] for ep in episodes}) == 3


def test_the_view_rule_and_occlusion(household: Path) -> None:
    hh = Household()
    occluded = 0
    for ep in all_episodes(household):
        base = Pose.from_dict(ep["base"])
        view = [o["name"] for o in ep["objects"] if in_view(base, o["pose"]["position"], hh)]
        assert ep["in_view"] == view
        target = ep["object"]["name"]
        assert target in view
        assert (target in ep["seen"]) == (ep["failure"] != "ObjectNotFound")
        assert set(ep["seen"]) <= set(view)
        occluded += len(set(view) - set(ep["seen"]) - {target})
        assert [s["object"] for s in ep["sightings"]] == ep["seen"]
    assert occluded > 0


def test_sightings_are_logged_within_noise_of_the_truth(household: Path) -> None:
    errors = []
    for folder, truth in experiments(household):
        owl = individuals(folder / "task_log.owl")
        for ep in truth["episodes"]:
            objects = {o["name"]: o for o in ep["objects"]}
            for s in ep["sightings"]:
                designator = owl[s["designator"]]
                (pose_id,) = ref(designator, "eventOccursAt")
                pose = owl[pose_id]
                assert pose.findtext(f"{KNOWROB}relativeTo") == "map"
                m = pose_of(pose)
                true = objects[s["object"]]["pose"]
                np.testing.assert_allclose(m[:3, 3], s["position"], rtol=0, atol=1e-12)
                errors.append(m[:3, 3] - true["position"])
                rotation = Rotation.from_quat(true["orientation"]).as_matrix()
                np.testing.assert_allclose(m[:3, :3], rotation, rtol=0, atol=1e-12)
    error = np.concatenate(errors)
    assert len(errors) > 40
    assert np.max(np.abs(error)) < 5 * 0.01  # σ = 0.01 m on each coordinate
    assert 0.005 < np.std(error) < 0.015


def test_each_object_is_one_individual_throughout(household: Path) -> None:
    whole = summary(household)
    ids = {o["name"]: o["id"] for o in whole["household"]["objects"]}
    assert sorted(i.split("_")[0] for i in ids.values()) == ["Box", "Cube", "Cup"]
    for folder, truth in experiments(household):
        owl = individuals(folder / "task_log.owl")
        objects = [k for k, e in owl.items() if ref(e, "designator")]
        assert sorted(objects) == sorted(
            {s["id"] for ep in truth["episodes"] for s in ep["sightings"]}
        )
        assert set(objects) <= set(ids.values())
        for ep in truth["episodes"]:
            for s in ep["sightings"]:
                assert s["id"] == ids[s["object"]]
                assert s["designator"] in ref(owl[s["id"]], "designator")
                designator = owl[s["designator"]]
                assert rdf_type(owl[s["id"]]) == [
                    designator.findtext(f"{KNOWROB}designatorObjectType")
                ]
                assert len(ref(designator, "equationTime")) == 1
        designators = [d for e in objects for d in ref(owl[e], "designator")]
        assert (
            len(designators)
            == len(set(designators))
            == sum(len(ep["sightings"]) for ep in truth["episodes"])
        )


def test_the_task_log_reads_with_one_perception_a_sighting(household: Path) -> None:
    for folder, truth in experiments(household):
        log = read_tasks(folder / "task_log.owl")
        by_id = log.by_id()
        grasps = log.select(context="GRASP")
        assert [g.id for g in grasps] == [ep["task_id"] for ep in truth["episodes"]]
        (top,) = [t for t in log.tasks if t.parent is None]
        order = list(by_id[top.id].subtasks)
        for grasp, ep in zip(grasps, truth["episodes"], strict=True):
            assert grasp.outcome.label == ep["outcome"]
            target = [s for s in ep["sightings"] if s["object"] == ep["object"]["name"]]
            inner = [by_id[c] for c in grasp.subtasks if by_id[c].context == "UIMA-PERCEIVE"]
            assert len(inner) == 1
            if target:
                assert inner[0].perception_results == (target[0]["designator"],)
                assert grasp.objects == (target[0]["designator"],)
            else:
                assert inner[0].perception_results == ()
            for s in ep["sightings"]:
                task = by_id[s["task_id"]]
                assert task.type == "UIMAPerception"
                assert task.perception_results == (s["designator"],)
                assert len(task.perception_requests) == 1
                if s["object"] != ep["object"]["name"]:
                    assert task.parent == top.id
                    assert order.index(task.id) < order.index(grasp.id)
                    assert grasp.start <= task.start <= task.end <= grasp.end
