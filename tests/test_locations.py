"""robomem.analysis.locations: stays, search areas, companions and search suggestions.

Hand-built stories where the answer is known, the bundled simulated experiment for the
object a task acted on (checked against its truth.json by an independent computation),
and the real KnowRob logs, which have no poses.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from robomem.analysis.locations import (
    Memories,
    NoLocationsError,
    areas,
    companions,
    dedupe,
    find_task_logs,
    read_memories,
    suggest,
    where,
)
from robomem.errors import FormatError, SourceNotFoundError, UsageError
from robomem.extract import attach_objects, task_object, task_sighting
from robomem.io.knowrob import read_tasks
from robomem.io.motion import load_buffer
from robomem.io.sightings import Manipulation, Sighting, read_sightings
from robomem.io.writers import LoggedTask, Perception, write_owl
from robomem.model import Outcome, Task

ROOT = Path(__file__).resolve().parents[1]
SIM_OPEN = ROOT / "examples" / "data" / "sim" / "experiment-open"
KNOWROB = ROOT.parent / "shared" / "data" / "knowrob"


def seen(
    obj: str,
    t: float,
    pos: tuple[float, float, float],
    *,
    kind: str | None = None,
    frame: str = "map",
    designator: str | None = None,
    task: str = "",
) -> Sighting:
    return Sighting(
        object=obj,
        kind=kind if kind is not None else obj.split("_")[0],
        time=float(t),
        position=tuple(float(v) for v in pos),  # type: ignore[arg-type]
        orientation=(0.0, 0.0, 0.0, 1.0),
        frame=frame,
        designator=designator or f"designator_{obj}_{t}",
        task=task,
        source="story",
    )


def moved(obj: str, start: float, end: float, context: str = "GRASP") -> Manipulation:
    return Manipulation(f"CRAMAction_{obj}_{start}", context, (obj,), start, end, "story")


def near(a, b, tol: float) -> bool:
    return math.dist(a, b) <= tol


# ---------------------------------------------------------------- dedupe


def test_repeated_sightings_of_an_unmoved_object_are_one_stay() -> None:
    a = (0.5, 0.0, 0.75)
    sightings = [
        seen("Cup_1", 10, a),
        seen("Cup_1", 20, (0.52, 0.0, 0.75)),
        seen("Cup_1", 30, (0.54, 0.0, 0.75)),  # 0.04 from the first, 0.02 from the last
        seen("Cup_1", 40, (0.56, 0.0, 0.75)),  # 0.06 from the first: a new stay
    ]
    stays = dedupe(sightings, same_place=0.05)
    assert stays.identities == "object" and stays.frame == "map"
    first, second = stays.stays
    assert (first.count, first.first_seen, first.last_seen) == (3, 10.0, 30.0)
    np.testing.assert_allclose(first.position, (0.52, 0.0, 0.75))
    assert (second.count, second.first_seen) == (1, 40.0)
    assert first.designators == (
        "designator_Cup_1_10",
        "designator_Cup_1_20",
        "designator_Cup_1_30",
    )


def test_a_manipulation_between_sightings_breaks_the_stay() -> None:
    a = (0.5, 0.0, 0.75)
    sightings = [seen("Cup_1", t, a) for t in (10, 20, 30, 40)]
    # The grasp started before the sighting at 20 (it perceives its object first) and
    # ended between 20 and 30: the cup may have moved and come back.
    stays = dedupe(sightings, [moved("Cup_1", 15, 25)])
    assert [(s.first_seen, s.count) for s in stays] == [(10.0, 2), (30.0, 2)]
    # A manipulation of another object, or one that ends at a sighting, breaks nothing.
    assert len(dedupe(sightings, [moved("Box_1", 15, 25), moved("Cup_1", 12, 20)])) == 1


def test_identities_fall_back_to_kind_and_place() -> None:
    # Every sighting its own designator and object: identities are not stable.
    a, b = (0.5, 0.0, 0.75), (1.0, 0.5, 0.75)
    sightings = [
        seen("d1", 10, a, kind="Cup"),
        seen("d2", 20, (0.51, 0.0, 0.75), kind="Cup"),
        seen("d3", 20.5, (0.51, 0.0, 0.75), kind="Box"),  # another kind: apart
        seen("d4", 30, b, kind="Cup"),
        seen("d5", 40, a, kind="Cup"),
        seen("d6", 50, a, kind="Cup"),
    ]
    stays = dedupe(sightings, [moved("d5", 41, 45)])
    assert stays.identities == "place"
    summary = [(s.kind, s.first_seen, s.count, s.objects) for s in stays]
    assert summary == [
        ("Cup", 10.0, 3, ("d1", "d2", "d5")),
        ("Box", 20.5, 1, ("d3",)),
        ("Cup", 30.0, 1, ("d4",)),
        ("Cup", 50.0, 1, ("d6",)),  # d5 was grasped after it was seen
    ]
    # asked for explicitly, object identities keep them apart
    assert len(dedupe(sightings, identities="object")) == 6


def test_other_frames_are_counted_never_mixed() -> None:
    sightings = [
        seen("Cup_1", 10, (0.5, 0, 0.75)),
        seen("Cup_1", 11, (0.5, 0, 0.75)),
        seen("Cup_1", 12, (0.5, 0, 0.75), frame="odom"),
    ]
    stays = dedupe(sightings)
    assert stays.frame == "map" and stays.other_frames == {"odom": 1}
    assert [s.count for s in stays] == [2]
    odom = dedupe(sightings, frame="/odom")
    assert odom.frame == "odom" and odom.other_frames == {"map": 2}
    with pytest.raises(UsageError):
        dedupe(sightings, same_place=0)
    with pytest.raises(UsageError):
        dedupe(sightings, identities="name")


# ---------------------------------------------------------------- areas


def household_story(seed: int = 0):
    """Cups put at three areas with weights 0.5 / 0.3 / 0.2, seen 1 to 4 times each.

    Returns the sightings, the manipulations (a grasp after each placement's last
    sighting) and, per area, its centre and how often it was used.
    """
    rng = np.random.default_rng(seed)
    centres = np.array([[0.6, -0.3, 0.75], [0.9, 0.2, 0.75], [0.5, 0.45, 0.75]])
    weights = [0.5, 0.3, 0.2]
    sightings, manipulations, used = [], [], [0, 0, 0]
    t = 1767225600.0
    for _ in range(60):
        k = int(rng.choice(3, p=weights))
        used[k] += 1
        where_ = centres[k] + rng.normal(0, 0.02, 3) * [1, 1, 0]
        for _ in range(int(rng.integers(1, 5))):
            t += 30
            sightings.append(seen("Cup_Ab3dE9xQ", t, tuple(where_ + rng.normal(0, 0.002, 3))))
        t += 30
        manipulations.append(moved("Cup_Ab3dE9xQ", t - 40, t))
    # a plate, elsewhere, and one cup left once far from everything
    sightings += [seen("Plate_1", 1767225600.0 + 5 * i, (1.5, 1.5, 0.75)) for i in range(3)]
    sightings.append(seen("Cup_Ab3dE9xQ", t + 30, (2.0, -1.0, 0.75)))
    return sightings, manipulations, centres, used


def test_areas_are_found_and_ranked_by_how_often_they_were_used() -> None:
    sightings, manipulations, centres, used = household_story()
    stays = dedupe(sightings, manipulations)
    found = areas(stays, "cup")  # "cup" finds "Cup"
    clustered = [a for a in found if a.clustered]
    assert len(clustered) == 3
    order = np.argsort(used)[::-1]
    assert [a.count for a in clustered] == sorted(used, reverse=True)
    for area, k in zip(clustered, order, strict=True):
        assert near(area.centre, centres[k], 0.02)
        assert area.kind == "Cup" and area.objects == ("Cup_Ab3dE9xQ",)
        assert 0 < area.spread < 0.05
        assert area.sightings >= area.count
    # the lone stay is an area of its own, ranked last
    lone = found[-1]
    assert (lone.clustered, lone.count, lone.spread) == (False, 1, 0.0)
    assert near(lone.centre, (2.0, -1.0, 0.75), 1e-9)
    assert len(found) == 4
    # every stay of the kind is in exactly one area
    assert sum(a.count for a in found) == sum(1 for s in stays if s.kind == "Cup")
    assert [a.kind for a in areas(stays, "PLATE")] == ["Plate"]
    assert areas(stays, "mug") == []


def test_areas_rank_ties_by_the_last_time_seen() -> None:
    sightings = [
        seen("Cup_1", 10, (0.0, 0.0, 0.0)),
        seen("Cup_1", 20, (1.0, 0.0, 0.0)),
        seen("Cup_1", 30, (0.01, 0.0, 0.0)),
        seen("Cup_1", 40, (1.01, 0.0, 0.0)),
    ]
    found = areas(dedupe(sightings), "Cup", eps=0.05)
    assert [a.count for a in found] == [2, 2]
    assert found[0].last_seen == 40.0 and near(found[0].centre, (1.005, 0, 0), 1e-9)
    with pytest.raises(UsageError):
        areas(dedupe(sightings), "Cup", eps=-1)
    with pytest.raises(UsageError):
        areas(dedupe(sightings), "Cup", min_samples=0)


# ---------------------------------------------------------------- companions and suggestions


A_CUP = (0.50, 0.00, 0.75)
A_BOX = (0.65, 0.00, 0.75)
B_BOX = (1.20, 0.60, 0.75)


def cup_and_box_story() -> list[Sighting]:
    """Cup and box together at A five times, a plate alone; then the box alone at B."""
    out = []
    for k in range(5):
        t = 1767225600.0 + 100 * k
        out += [
            seen("Cup_1", t, A_CUP),
            seen("Box_1", t + 0.5, A_BOX),
            seen("Plate_1", t + 0.7, (0.5, 1.5, 0.75)),  # in the scene, far away
        ]
    out.append(seen("Box_1", 1767225600.0 + 680, B_BOX))
    return out


def test_companions_are_objects_seen_together() -> None:
    co = companions(cup_and_box_story(), together=0.3, window=2.0)
    assert co.by == "object" and co.scenes == 6
    (pair,) = co.pairs  # the plate was in every scene, but never near
    assert (pair.a, pair.b, pair.together, pair.scenes_a, pair.scenes_b) == (
        "Box_1",
        "Cup_1",
        5,
        6,
        5,
    )
    assert pair.strength == 1.0
    np.testing.assert_allclose(pair.offset, np.subtract(A_CUP, A_BOX), atol=1e-12)
    assert co.of("Cup_1") == [pair] and co.of("Plate_1") == []
    # a window shorter than the gap inside a scene splits it: nothing together
    assert companions(cup_and_box_story(), window=0.1).pairs == ()


def test_a_companion_seen_elsewhere_is_searched_first() -> None:
    memories = Memories(tuple(cup_and_box_story()))
    answer = suggest(memories, "cup")
    best = answer.best
    assert best is not None and best.basis == "companion"
    expected = np.add(A_CUP, np.subtract(B_BOX, A_BOX))
    assert near(best.centre, expected, 1e-9)
    assert "Box_1, seen with the cup Cup_1 in 5 of 5 scenes" in best.reason
    assert "was seen at (1.200, 0.600, 0.750) 5 min after the cup Cup_1" in best.reason
    # then where the cup used to be: area A, with its 5 stays... here one stay
    assert answer.places[1].basis in ("area", "lone")
    assert near(answer.places[1].centre, A_CUP, 1e-9)
    assert answer.last_seen == (("Cup_1", 1767225600.0 + 400, A_CUP),)
    # before the box was seen at B there is no evidence: A comes first
    before = suggest(memories, "Cup_1", at=1767225600.0 + 600)
    assert before.best is not None and near(before.best.centre, A_CUP, 1e-9)
    assert all(p.basis != "companion" for p in before.places)
    # a companion must be strong enough
    weak = suggest(memories, "cup", min_scenes=6)
    assert all(p.basis != "companion" for p in weak.places)


def test_a_rigid_arrangement_turned_and_moved_is_followed() -> None:
    # Cup, box and plate always stand in one shape: seen so at two places first.
    rot = Rotation.from_euler("z", 90, degrees=True)
    layout = {"Cup_1": (0.0, 0.0, 0.0), "Box_1": (0.2, 0.0, 0.0), "Plate_1": (0.0, 0.2, 0.0)}
    first, second = np.array([0.5, 0.0, 0.75]), np.array([0.5, -0.6, 0.75])
    story = []
    for k in range(4):
        origin = first if k < 2 else second
        t = 1000.0 + 60 * k
        story += [
            seen(name, t + 0.3 * i, tuple(origin + offset))
            for i, (name, offset) in enumerate(layout.items())
        ]
    # then turned by 90 degrees about the cup and shifted: the box and plate seen there
    shift = np.array([0.8, 0.4, 0.0])

    def moved_to(name: str):
        return tuple(rot.apply(layout[name]) + second + shift)

    story += [
        seen("Box_1", 2000.0, moved_to("Box_1")),
        seen("Plate_1", 2000.4, moved_to("Plate_1")),
    ]
    answer = suggest(Memories(tuple(story)), "cup")
    assert answer.best is not None and answer.best.basis == "companion"
    assert near(answer.best.centre, second + shift, 1e-6)
    assert set(answer.best.objects) == {"Box_1", "Plate_1"}
    assert "keeps its shape with them" in answer.best.reason and "a turn" in answer.best.reason
    # times that are not unix seconds print as seconds
    assert "t=2000.400 s" in answer.render()


def test_a_loose_arrangement_points_to_an_area() -> None:
    # The box is put down beside the cup in a new spot each time, in two areas; then
    # the box alone is seen in the second area, where the cup was put before.
    rng = np.random.default_rng(5)
    areas_ = [np.array([0.8, -0.3, 0.75]), np.array([0.8, 0.3, 0.75])]
    story, t = [], 1767225600.0
    for k in range(8):
        centre = areas_[k % 2]
        cup = centre + np.append(rng.uniform(-0.05, 0.05, 2), 0)
        angle = rng.uniform(0, 2 * np.pi)
        box = cup + 0.12 * np.array([np.cos(angle), np.sin(angle), 0])
        story += [seen("Cup_1", t, tuple(cup)), seen("Box_1", t + 0.5, tuple(box))]
        t += 100
    # the cup was last seen in area 0 (k = 6); the box turns up in area 1
    box = areas_[1] + np.array([0.04, -0.06, 0])
    story.append(seen("Box_1", t + 50, tuple(box)))
    answer = suggest(Memories(tuple(story)), "cup")
    best = answer.best
    assert best is not None and best.basis == "companion"
    cup_area = [a for a in areas(dedupe(story), "cup") if near(a.centre, areas_[1], 0.08)]
    assert len(cup_area) == 1 and near(best.centre, cup_area[0].centre, 1e-9)
    assert "not in one shape; the area there is at" in best.reason
    assert best.occasions == 4 and best.count == 4  # the cup's area there, merged in
    # the cup's area where it was last seen follows
    assert near(answer.places[1].centre, areas_[0], 0.06)


def test_answers_render_and_serialise() -> None:
    memories = Memories(tuple(cup_and_box_story()))
    answer = suggest(memories, "cup")
    plain = json.loads(json.dumps(answer.to_dict()))
    assert plain["query"] == "cup" and plain["kind"] == "Cup" and plain["frame"] == "map"
    assert [p["rank"] for p in plain["places"]] == [1, 2]
    assert plain["places"][0]["basis"] == "companion"
    assert plain["places"][0]["last_seen_iso"] == "2026-01-01T00:11:20Z"
    text = answer.render()
    assert text.splitlines()[0] == "where to search for 'cup', positions in 'map':"
    assert "1. (1.050, 0.600, 0.750)" in text
    nothing = suggest(memories, "mug")
    assert nothing.places == () and nothing.kind is None
    assert "nothing seen matches 'mug' (kinds seen: Box, Cup, Plate)" in nothing.notes
    assert "no place to suggest" in nothing.render()
    with pytest.raises(UsageError):
        suggest(memories, " ")


# ---------------------------------------------------------------- files


def grasp_episode(k: int, t: float, cup: tuple[float, float, float]) -> LoggedTask:
    perception = Perception(f"designator_{k}", f"Cup_object_{k}", "Cup", cup, (0, 0, 0, 1), t + 0.5)
    return LoggedTask(
        f"CRAMAction_g{k}",
        "CRAMAction",
        "GRASP",
        t,
        t + 5,
        objects=(f"designator_{k}",),
        subtasks=(
            LoggedTask(
                f"UIMAPerception_{k}",
                "UIMAPerception",
                "UIMA-PERCEIVE",
                t,
                t + 0.5,
                perception=perception,
            ),
        ),
    )


def test_memories_from_folders(tmp_path: Path) -> None:
    for e in range(2):
        episodes = tuple(
            grasp_episode(10 * e + k, 1767225600.0 + 100 * (10 * e + k), (0.5 + 0.001 * k, 0, 0.75))
            for k in range(3)
        )
        top = LoggedTask(
            f"CRAMAction_top{e}",
            "CRAMAction",
            "TOP",
            1767225600.0 + 1000 * e,
            1767225600.0 + 1000 * e + 900,
            subtasks=episodes,
        )
        write_owl(tmp_path / f"experiment-{e}" / "task_log.owl", top)
    (tmp_path / "notes.txt").write_text("not a log")
    logs = find_task_logs([tmp_path])
    assert logs == [
        tmp_path / "experiment-0" / "task_log.owl",
        tmp_path / "experiment-1" / "task_log.owl",
    ]
    memories = read_memories([tmp_path])
    assert memories.sources == tuple(str(p) for p in logs)
    assert len(memories.sightings) == 6 and len(memories.manipulations) == 6
    # each sighting its own object: identities by place; every grasp breaks the stay
    answer = where([tmp_path], "cup")
    assert answer.best is not None and answer.best.count == 6
    assert near(answer.best.centre, (0.501, 0, 0.75), 1e-9)
    with pytest.raises(SourceNotFoundError):
        find_task_logs([tmp_path / "absent"])
    with pytest.raises(FormatError, match=r"no task log \(\*\.owl\)"):
        find_task_logs([_empty(tmp_path)])
    with pytest.raises(UsageError):
        find_task_logs([])


def _empty(tmp_path: Path) -> Path:
    folder = tmp_path / "empty"
    folder.mkdir(exist_ok=True)
    return folder


def test_no_poses_is_a_clear_error(tmp_path: Path) -> None:
    top = LoggedTask("CRAMAction_a", "CRAMAction", "GRASP", 1.0, 2.0)
    path = write_owl(tmp_path / "log.owl", top)
    with pytest.raises(
        NoLocationsError, match="no perception results: no locations can be learned"
    ):
        read_memories([path])


def test_the_real_logs_have_no_poses() -> None:
    folder = KNOWROB / "pick-and-place"
    if not folder.is_dir():
        pytest.skip(f"{folder} is absent (../shared is not beside this checkout)")
    given = "../shared/data/knowrob/pick-and-place"
    here = Path.cwd()
    relative = Path(given) if (here / given).is_dir() else folder
    with pytest.raises(NoLocationsError) as info:
        read_memories([relative])
    assert str(info.value) == (
        f"{relative / 'cram_log.owl'}: 13 perception results, none with a pose: "
        "no locations can be learned"
    )
    with pytest.raises(NoLocationsError, match="pf_1.owl: no perception results; .*13 perception"):
        read_memories([KNOWROB])


# ---------------------------------------------------------------- the task's object


def _task(ident: str, *, objects=(), subtasks=(), start=0.0, end=10.0) -> Task:
    return Task(
        ident, "CRAMAction", "GRASP", start, end, Outcome(True), objects=objects, subtasks=subtasks
    )


def test_the_sighting_of_a_task_object() -> None:
    a = seen("Cup_1", 2, (0, 0, 0), designator="d_a", task="P_1")
    b = seen("Cup_1", 4, (0, 0, 0), designator="d_b", task="P_2")
    c = seen("Box_1", 6, (0, 0, 0), designator="d_c", task="P_3")
    later = seen("Cup_1", 20, (0, 0, 0), designator="d_late", task="P_9")
    log = [a, b, c, later]
    tasks = {
        t.id: t for t in [_task("P_1"), _task("P_2"), _task("Sub", subtasks=("P_3",)), _task("P_9")]
    }
    assert task_sighting(_task("G", objects=("d_a",)), log, tasks) is a
    assert task_sighting(_task("G", objects=("Cup_1",)), log, tasks) is b  # latest up to the end
    assert task_sighting(_task("G", subtasks=("P_1", "Sub")), log, tasks) is c  # subtree, latest
    assert task_sighting(_task("G"), log, tasks) is None


def test_ingest_puts_the_object_into_each_trajectory(tmp_path: Path) -> None:
    from robomem.cli import app
    from robomem.io.store import read_episodes

    out = tmp_path / "episodes"
    result = CliRunner().invoke(
        app,
        [
            "ingest",
            str(SIM_OPEN),
            "--task",
            "GRASP",
            "--frame",
            "panda_hand",
            "--reference",
            "panda_link0",
            "-o",
            str(out),
        ],
    )
    assert result.exit_code == 0, result.output
    truth = {e["task_id"]: e for e in json.loads((SIM_OPEN / "truth.json").read_text())["episodes"]}
    episodes = read_episodes(out)
    assert len(episodes) == len(truth)
    with_object = 0
    for ep in episodes:
        t = truth[ep.meta["task_id"]]
        obj = ep.meta.get("object")
        if t["failure"] == "ObjectNotFound":
            assert obj is None
            continue
        with_object += 1
        # independent: p_base = R_base⁻¹ (p_map - t_base), from the truth's own poses
        base = Rotation.from_quat(t["base"]["orientation"])
        expected = base.inv().apply(
            np.subtract(t["object"]["pose"]["position"], t["base"]["position"])
        )
        np.testing.assert_allclose(obj["position"], expected, rtol=0, atol=1e-6)
        assert obj["frame"] == "panda_link0"
        assert obj["kind"].lower() == t["object"]["kind"]
        q = (base.inv() * Rotation.from_quat(t["object"]["pose"]["orientation"])).as_quat()
        assert abs(abs(float(np.dot(q, obj["orientation"]))) - 1) < 1e-9
        assert set(obj) == {"id", "kind", "designator", "time", "position", "orientation", "frame"}
    assert with_object == 7


def test_objects_that_cannot_be_placed_are_counted() -> None:
    log = read_tasks(SIM_OPEN / "task_log.owl")
    sightings = read_sightings(SIM_OPEN / "task_log.owl")
    buffer, _ = load_buffer([SIM_OPEN / "tf.json.gz"])
    grasp = log.select(context="GRASP")[0]
    tasks = log.by_id()
    placed = task_object(grasp, sightings, buffer, reference="panda_link0", tasks=tasks)
    assert placed is not None and placed["frame"] == "panda_link0"
    elsewhere = [replace(s, frame="odom") for s in sightings.sightings]
    from robomem._skips import SkipCounter

    counter = SkipCounter()
    assert (
        task_object(grasp, elsewhere, buffer, reference="panda_link0", tasks=tasks, skipped=counter)
        is None
    )
    assert counter.as_dict() == {
        "object's frame not connected to the reference in the motion log": (1, grasp.id)
    }
    late = [replace(s, time=s.time + 1e6) for s in sightings.sightings]
    counter = SkipCounter()
    assert (
        task_object(grasp, late, buffer, reference="panda_link0", tasks=tasks, skipped=counter)
        is None
    )
    assert list(counter.as_dict()) == ["object's sighting time not covered by the motion log"]
    # in its own frame no lookup is needed
    same = task_object(grasp, sightings, buffer, reference="/map", tasks=tasks)
    assert same is not None and same["position"] == list(sightings.sightings[0].position)
    # attach_objects leaves trajectories without a task alone and reports what it missed
    from robomem.model import Trajectory

    trajectories = [
        Trajectory(
            [0.0, 1.0], [[0, 0, 0], [0, 0, 0]], reference="panda_link0", meta={"task_id": grasp.id}
        ),
        Trajectory(
            [0.0, 1.0],
            [[0, 0, 0], [0, 0, 0]],
            reference="panda_link0",
            meta={"task_id": "elsewhere"},
        ),
    ]
    out, missed = attach_objects(trajectories, [(sightings, tasks)], buffer)
    assert out[0].meta["object"] == placed and "object" not in out[1].meta and missed == {}


# ---------------------------------------------------------------- the simulated household


@pytest.fixture(scope="module")
def household(tmp_path_factory: pytest.TempPathFactory):
    """40 household episodes (seed 9), simulated once: the memories and the truth."""
    pytest.importorskip("pybullet")
    pytest.importorskip("ompl")
    from robomem.sim.experiment import simulate

    out = tmp_path_factory.mktemp("household")
    simulate(out, episodes=40, scene="open", household=True, bags=False, workers=2, seed=9)
    truth = json.loads((out / "truth.json").read_text())
    return read_memories([out]), truth


def _episodes(truth):
    return sorted(
        (ep for exp in truth["experiments"] for ep in exp["episodes"]), key=lambda ep: ep["step"]
    )


def test_household_areas_are_found_and_ranked_by_use(household) -> None:
    """Areas per kind against the truth: where each kind stood, how often it was seen.

    The robot sees only what is near the area it works at, so how often it saw a kind
    in an area (the areas' rank) follows how long the kind stood there (the truth's
    usage) only roughly; it follows the truth's own record of the sightings exactly.
    """
    memories, truth = household
    centres = {a["name"]: np.array(a["centre"]) for a in truth["household"]["areas"]}
    radius = max(a["radius"] for a in truth["household"]["areas"])
    used: dict[tuple[str, str], int] = {}
    sighted: dict[tuple[str, str], int] = {}
    for ep in _episodes(truth):
        where_ = {o["name"]: (o["kind"], o["area"]) for o in ep["objects"]}
        for o in ep["objects"]:
            used[(o["kind"], o["area"])] = used.get((o["kind"], o["area"]), 0) + 1
        for s in ep["sightings"]:
            key = where_[s["object"]]
            sighted[key] = sighted.get(key, 0) + 1
    stays = dedupe(memories.sightings, memories.manipulations)
    assert stays.identities == "object" and stays.frame == "map" and not stays.other_frames
    concordant = pairs = firsts = 0
    for kind in ("cup", "box", "cube"):
        # eps between the spread of placements in an area (discs 0.16 m across) and
        # the gap between areas (0.14 m edge to edge)
        found = areas(stays, kind, eps=0.14)
        clustered = [a for a in found if a.clustered]
        names = []
        for a in clustered:
            name = min(centres, key=lambda n: float(np.linalg.norm(centres[n][:2] - a.centre[:2])))
            assert np.linalg.norm(centres[name][:2] - a.centre[:2]) <= radius + 0.03
            assert used.get((kind, name), 0) > 0
            names.append(name)
        assert len(set(names)) == len(names), f"{kind}: an area found twice: {names}"
        for name in centres:
            if used.get((kind, name), 0) >= 8:
                assert name in names, f"{kind} stood in {name} for {used[(kind, name)]} episodes"
        # every sighting of the kind is one occasion of one area
        assert sum(a.occasions for a in found) == sum(
            n for (k, _), n in sighted.items() if k == kind
        )
        # ranked by how often the kind was seen there, as the truth recorded it
        seen_there = [sighted.get((kind, n), 0) for n in names]
        assert [a.occasions for a in clustered] == seen_there
        assert seen_there == sorted(seen_there, reverse=True)
        uses = [used[(kind, n)] for n in names]
        firsts += uses[0] == max(n for (k, _), n in used.items() if k == kind)
        for i in range(len(uses)):
            for j in range(i + 1, len(uses)):
                if uses[i] != uses[j]:
                    pairs += 1
                    concordant += uses[i] > uses[j]
    assert firsts >= 2
    assert concordant >= 0.8 * pairs


def _companion_cases(memories, truth):
    """Moves of an arrangement after which a companion was seen at the new place
    before the object itself was (not seen at all since the move, the companion's
    sighting being the first of the arrangement there)."""
    by_designator = {s.designator: s for s in memories.sightings}
    ids = {o["name"]: o["id"] for o in truth["household"]["objects"]}
    centres = {a["name"]: a["centre"] for a in truth["household"]["areas"]}
    episodes = _episodes(truth)
    cases = []
    for move in truth["moves"]:
        if move["from"] == move["to"] or len(move["objects"]) < 2:
            continue
        arrived = move["between"][1]
        later = [
            m["between"][1]
            for m in truth["moves"]
            if m["arrangement"] == move["arrangement"] and m["between"][1] > arrived
        ]
        until = min(later, default=math.inf)
        for name in move["objects"]:
            for ep in episodes:
                if not arrived <= ep["step"] < until:
                    continue
                seen_now = {s["object"] for s in ep["sightings"]}
                if name in seen_now:
                    break
                others = [s for s in ep["sightings"] if s["object"] in move["objects"]]
                if others:
                    true = next(o for o in ep["objects"] if o["name"] == name)
                    cases.append(
                        {
                            "object": ids[name],
                            "at": by_designator[others[0]["designator"]].time,
                            "area": centres[true["area"]],
                            "position": true["pose"]["position"],
                            "from": centres[move["from"]],
                        }
                    )
                    break
    return cases


def test_household_companions_point_to_a_moved_object(household) -> None:
    memories, truth = household
    co = companions(memories.sightings)
    ids = {o["name"]: o["id"] for o in truth["household"]["objects"]}
    (pair,) = [p for p in co.pairs if {p.a, p.b} == {ids["cup0"], ids["box1"]}]
    assert pair.strength >= 0.8  # kept together, seen together unless one was missed
    assert all(p.strength < 0.5 for p in co.of(ids["cube2"]))  # the cube stands alone
    cases = _companion_cases(memories, truth)
    assert len(cases) >= 1
    right = 0
    for case in cases:
        answer = suggest(memories, case["object"], at=case["at"])
        best = answer.best
        assert best is not None and best.basis == "companion", answer.render()
        assert np.linalg.norm(np.subtract(best.centre, case["from"])[:2]) > 0.15
        right += bool(np.linalg.norm(np.subtract(best.centre, case["area"])[:2]) <= 0.15)
    assert right >= 0.8 * len(cases), f"{right} of {len(cases)} right"
