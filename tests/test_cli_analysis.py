"""`robomem outcomes`, `robomem predict` and `robomem where` on the bundled episodes.

The numbers are checked against the bundled experiments' own truth.json files, never
against what the commands printed elsewhere.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from robomem.analysis.predict import load, predict
from robomem.cli import app

ROOT = Path(__file__).resolve().parents[1]
SIM = ROOT / "examples" / "data" / "sim"
HOUSEHOLD = SIM / "household-open"
PICK_AND_PLACE = ROOT.parent / "shared" / "data" / "knowrob" / "pick-and-place"
runner = CliRunner()


def run(*args: Any) -> Any:
    return runner.invoke(app, [str(a) for a in args])


def said(text: str) -> str:
    """``text`` with rich's line wrapping undone."""
    return " ".join(text.split())


def truth() -> list[dict[str, Any]]:
    return [
        e
        for folder in sorted(p for p in SIM.iterdir() if p.is_dir())
        for e in json.loads((folder / "truth.json").read_text())["episodes"]
    ]


needs_shared = pytest.mark.skipif(
    not PICK_AND_PLACE.is_dir(), reason="../shared/data/knowrob is absent"
)


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("analysis") / "episodes"
    folders = sorted(p for p in SIM.iterdir() if p.is_dir())
    result = run(
        "ingest", *folders, "--task", "GRASP", "--frame", "panda_hand",
        "--reference", "panda_link0", "-o", out,
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    return out


@pytest.fixture(scope="module")
def model(store: Path) -> tuple[Path, dict[str, Any]]:
    path = store.parent / "success-model.json"
    result = run("outcomes", store, "-o", path, "--json")
    assert result.exit_code == 0, result.output
    return path, json.loads(result.stdout)


def test_outcomes_groups_the_episodes_as_the_truth_has_them(
    model: tuple[Path, dict[str, Any]],
) -> None:
    _, doc = model
    counts: dict[tuple[str, str | None], int] = {}
    for g in doc["outcomes"]["groups"]:
        key = (g["status"], g["classes"][0] if g["status"] == "failed" else None)
        counts[key] = counts.get(key, 0) + g["count"]
    expected: dict[tuple[str, str | None], int] = {}
    for e in truth():
        if e["outcome"] == "failed":
            key = ("failed", e["failure"])
        else:
            key = ("recovered" if e["recovered"] else "succeeded", None)
        expected[key] = expected.get(key, 0) + 1
    assert counts == expected
    # Every episode is in one motion cluster, the noise, or "did not move".
    motions = doc["motions"]
    groups = [*motions["clusters"], *([motions["did_not_move"]] if motions["did_not_move"] else [])]
    assert sum(c["members"] for c in groups) == len(truth())


def test_outcomes_writes_a_json_model_that_loads_and_says_its_rules(
    store: Path, model: tuple[Path, dict[str, Any]]
) -> None:
    path, doc = model
    loaded = load(path)
    assert loaded.to_dict() == doc["model"]
    assert json.loads(path.read_text())["format"] == "robomem-outcome-model"
    result = run("outcomes", store)
    assert result.exit_code == 0, result.output
    text = result.stdout
    assert "cross-validation" in text and "majority class" in text and "rules:" in text
    assert "if the " in text and "p(success)" in text


def test_predict_answers_with_a_probability_for_every_approach(
    model: tuple[Path, dict[str, Any]],
) -> None:
    path, _ = model
    fitted = load(path)
    args = ["--object-distance", 0.55, "--object-angle", 15, "--object-height", 0.05,
            "--object-kind", fitted.kinds[0], "--start", "0.307 0 0.59"]  # fmt: skip
    result = run("predict", "--model", path, *args, "--json")
    assert result.exit_code == 0, result.output
    answer = json.loads(result.stdout)
    p = [c["p_success"] for c in answer["candidates"]]
    assert p == sorted(p, reverse=True) and all(0.0 <= v <= 1.0 for v in p)
    # The same answers as the library gives on the model as loaded from the file.
    direct = predict(
        load(path), object_distance=0.55, object_angle=15, object_height=0.05,
        object_kind=fitted.kinds[0], start=(0.307, 0.0, 0.59),
    )  # fmt: skip
    assert [(c["cluster"], c["p_success"]) for c in answer["candidates"]] == [
        (c.cluster, c.p_success) for c in direct.candidates
    ]
    text = run("predict", "--model", path, *args)
    assert text.exit_code == 0 and "p(success)" in text.stdout


def test_predict_says_what_is_wrong(model: tuple[Path, dict[str, Any]], tmp_path: Path) -> None:
    path, _ = model
    fitted = load(path)
    result = run("predict", "--model", tmp_path / "none.json", "--object-distance", 0.5)
    assert result.exit_code == 1 and "no such model file" in said(result.stderr)
    if "object_kind" in fitted.groups:
        result = run(
            "predict", "--model", path, "--object-distance", 0.5, "--object-angle", 0,
            "--object-height", 0.05, "--object-kind", "Teapot", "--start", "0.3 0 0.6",
        )  # fmt: skip
        assert result.exit_code == 1 and "Teapot" in said(result.stderr)
    result = run("predict", "--model", path, "--start", "1 2")
    assert result.exit_code == 1 and "--start takes 'X Y Z'" in said(result.stderr)
    broken = tmp_path / "broken.json"
    broken.write_text('{"format": "robomem-outcome-model", "version": 1}')
    result = run("predict", "--model", broken, "--object-distance", 0.5)
    assert result.exit_code == 1 and "broken.json" in said(result.stderr)


def test_where_ranks_the_household_areas_and_names_the_best(tmp_path: Path) -> None:
    data = json.loads((HOUSEHOLD / "truth.json").read_text())
    result = run("where", "cup", "--memories", HOUSEHOLD, "--json")
    assert result.exit_code == 0, result.output
    answer = json.loads(result.stdout)
    assert answer["kind"] == "Cup" and answer["places"]
    assert [p["rank"] for p in answer["places"]] == list(range(1, len(answer["places"]) + 1))
    # The best place is one of the household's placement areas, and the cup's truth
    # puts it there most often of all areas it was seen in.
    centres = {a["name"]: np.array(a["centre"][:2]) for a in data["household"]["areas"]}
    best = np.array(answer["places"][0]["centre"][:2])
    name = min(centres, key=lambda n: float(np.linalg.norm(centres[n] - best)))
    assert float(np.linalg.norm(centres[name] - best)) < 0.1
    cup = next(o["id"] for o in data["household"]["objects"] if o["kind"] == "cup")
    seen_in: dict[str, int] = {}
    for e in data["episodes"]:
        area = next(o["area"] for o in e["objects"] if o["id"] == cup)
        if any(s["id"] == cup for s in e["sightings"]):
            seen_in[area] = seen_in.get(area, 0) + 1
    assert seen_in[name] == max(seen_in.values())
    text = run("where", "cup", "--memories", HOUSEHOLD)
    assert text.exit_code == 0 and "1. (" in text.stdout and "last seen" in text.stdout


def test_where_says_when_nothing_matches_or_there_is_no_pose() -> None:
    result = run("where", "teapot", "--memories", HOUSEHOLD)
    assert result.exit_code == 1 and "kinds seen: Box, Cube, Cup" in said(result.stdout)
    result = run("where", "cup", "--memories", HOUSEHOLD / "nothing-here")
    assert result.exit_code == 1 and "nothing-here" in said(result.stderr)


@needs_shared
def test_on_the_real_pr2_log_outcomes_work_and_where_says_no_pose_was_found(
    tmp_path: Path,
) -> None:
    result = run("outcomes", PICK_AND_PLACE, "--task", "GRASP")
    assert result.exit_code == 0, result.output
    assert "GRASP" in result.stdout and "no episode store given" in said(result.stdout)
    result = run("outcomes", PICK_AND_PLACE, "--json")
    doc = json.loads(result.stdout)
    grasps = [g for g in doc["outcomes"]["groups"] if g["kind"] == "GRASP"]
    assert sum(g["count"] for g in grasps) == 3  # the log's three GRASP CRAMActions
    result = run("outcomes", PICK_AND_PLACE, "-o", tmp_path / "m.json")
    assert result.exit_code == 1 and "needs trajectories" in said(result.stderr)
    result = run("where", "cup", "--memories", PICK_AND_PLACE)
    assert result.exit_code == 1
    assert "13 perception results, none with a pose" in said(result.stderr)
