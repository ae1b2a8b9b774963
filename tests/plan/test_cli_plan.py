"""`robomem plan`: a joint path from memory for a URDF robot among a scene file's obstacles."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

pytest.importorskip("pybullet")

from robomem.cli import app

ROOT = Path(__file__).resolve().parents[2]
SIM = ROOT / "examples" / "data" / "sim"
PANDA = ROOT / "examples" / "robots" / "panda.urdf"
HOME = "0 -0.785 0 -2.356 0 1.571 0.785"
FINGERS = ["--fixed-joint", "panda_finger_joint1=0.04", "--fixed-joint", "panda_finger_joint2=0.04"]
runner = CliRunner()


def run(*args: Any) -> Any:
    return runner.invoke(app, [str(a) for a in args])


def said(text: str) -> str:
    return " ".join(text.split())


@pytest.fixture(scope="module")
def kb(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("plan")
    experiments = sorted(p for p in SIM.iterdir() if p.name.startswith("experiment-"))
    key = ["--frame", "panda_hand", "--reference", "panda_link0"]
    ingest = run("ingest", *experiments, "--task", "GRASP", *key, "-o", folder / "episodes")
    assert ingest.exit_code == 0, ingest.output
    learn = run("learn", folder / "episodes", "--kb", folder / "motions.sqlite")
    assert learn.exit_code == 0, learn.output
    return folder / "motions.sqlite"


@pytest.fixture(scope="module")
def empty_scene(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("scene") / "empty.json"
    path.write_text(json.dumps({"frame": "panda_link0", "obstacles": []}))
    return path


def goals(kb: Path) -> list[list[float]]:
    from robomem.kb import MotionKB

    with MotionKB(kb, readonly=True) as motions:
        out = []
        for m in motions.list():
            st = motions.get(m.id).stereotype
            q = st.orientations[-1] / np.linalg.norm(st.orientations[-1])
            out.append([*st.positions[-1].tolist(), *q.tolist()])
    return out


def velocity_limits() -> np.ndarray:
    import xml.etree.ElementTree as ET

    joints = {j.get("name"): j for j in ET.parse(PANDA).getroot().iter("joint")}
    return np.array(
        [float(joints[f"panda_joint{k}"].find("limit").get("velocity")) for k in range(1, 8)]
    )


def hand_pose(q: Any) -> tuple[np.ndarray, np.ndarray]:
    """panda_hand in panda_link0 by pybullet's own FK (the planner's IK is the Rust chain)."""
    import pybullet as pb
    import pybullet_data

    # pybullet_data's own copy (byte for byte the shipped one) has the visual meshes too.
    urdf = Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"
    client = pb.connect(pb.DIRECT)
    try:
        robot = pb.loadURDF(str(urdf), useFixedBase=True, physicsClientId=client)
        names = {
            pb.getJointInfo(robot, j, physicsClientId=client)[12].decode(): j
            for j in range(pb.getNumJoints(robot, physicsClientId=client))
        }
        for k, value in enumerate(q):
            joint = names[f"panda_link{k + 1}"]
            pb.resetJointState(robot, joint, value, physicsClientId=client)
        state = pb.getLinkState(robot, names["panda_hand"], physicsClientId=client)
        return np.array(state[4]), np.array(state[5])
    finally:
        pb.disconnect(client)


def test_plan_from_memory_reaches_the_goal(kb: Path, empty_scene: Path) -> None:
    common = ["--kb", kb, "--urdf", PANDA, "--base-link", "panda_link0", "--tip-link", "panda_hand"]
    reached = 0
    for goal in goals(kb):
        result = run(
            "plan", *common, "--scene", empty_scene, "--start-joints", HOME, "--goal", *goal,
            *FINGERS, "--fallback", "none", "--json",
        )  # fmt: skip
        if result.exit_code != 0:
            assert "no path to the goal" in said(result.stderr)
            continue
        answer = json.loads(result.stdout)
        assert answer["source"] == "memory" and answer["joints"][0] == "panda_joint1"
        path = np.array(answer["path"])
        assert np.allclose(path[0], [float(v) for v in HOME.split()])
        p, q = hand_pose(path[-1])
        assert np.linalg.norm(p - goal[:3]) < 1e-3
        assert 2 * math.acos(min(1.0, abs(float(q @ goal[3:])))) < 1e-2
        # The timed trajectory: from the start to the path's end, within the URDF's
        # velocity limits (read here with the standard library's XML parser).
        tr = answer["trajectory"]
        times, positions = np.array(tr["times"]), np.array(tr["positions"])
        assert np.all(np.diff(times) > 0) and tr["duration"] == pytest.approx(times[-1])
        assert np.allclose(positions[0], path[0]) and np.allclose(positions[-1], path[-1])
        assert np.all(np.abs(np.array(tr["velocities"])) <= 1.02 * velocity_limits())
        reached += 1
    assert reached >= 1


def test_plan_keeps_the_posture_memory_of_a_workcell(
    kb: Path, empty_scene: Path, tmp_path: Path
) -> None:
    from robomem.kb import MotionKB

    common = ["--urdf", PANDA, "--base-link", "panda_link0", "--tip-link", "panda_hand"]
    copy = tmp_path / "kb.sqlite"
    with MotionKB(kb, readonly=True) as source:
        source.export_json(tmp_path / "kb.json")
    with MotionKB(copy) as target:
        target.import_json(tmp_path / "kb.json")
    goal = goals(copy)[0]
    result = run(
        "plan", "--kb", copy, *common, "--scene", empty_scene, "--start-joints", HOME,
        "--goal", *goal, *FINGERS, "--fallback", "none", "--workcell", "bench 1", "--json",
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    end = json.loads(result.stdout)["path"][-1]
    with MotionKB(copy, readonly=True) as motions:
        (kept,) = motions.postures(workcell="bench 1")
        assert np.allclose(kept, end)
        assert motions.joint_paths(workcell="bench 1", task="GRASP") == []  # no --remember
    # With --remember the joint path goes into the path memory too, and the same goal is
    # then answered from it.
    again = [
        "plan", "--kb", copy, *common, "--scene", empty_scene, "--start-joints", HOME,
        "--goal", *goal, *FINGERS, "--fallback", "none", "--workcell", "bench 1", "--json",
    ]  # fmt: skip
    assert run(*again, "--remember").exit_code == 0
    with MotionKB(copy, readonly=True) as motions:
        (path,) = motions.joint_paths(workcell="bench 1", task="GRASP")
        assert np.allclose(path[-1], end, atol=1e-6)
    answer = run(*again)
    assert answer.exit_code == 0, answer.output
    assert json.loads(answer.stdout)["how"] == "remembered"


def test_bad_input_is_a_clear_error(kb: Path, empty_scene: Path) -> None:
    common = ["--kb", kb, "--urdf", PANDA, "--base-link", "panda_link0", "--tip-link", "panda_hand"]
    goal = ["0.5", "0", "0.3", "1", "0", "0", "0"]
    short = run("plan", *common, "--scene", empty_scene, "--start-joints", "0 0 0", "--goal", *goal)
    assert short.exit_code == 1 and "gives 3 values" in said(short.stderr)
    assert "has 7 joints" in said(short.stderr)
    bad = run(
        "plan", *common, "--scene", empty_scene, "--start-joints", HOME, "--goal", *goal,
        "--fixed-joint", "finger",
    )  # fmt: skip
    assert bad.exit_code == 1 and "expected NAME=VALUE" in said(bad.stderr)
    cut = run("plan", *common, "--scene", empty_scene, "--start-joints", HOME, "--goal", *goal[:6])
    assert cut.exit_code == 2
    text = run("plan", *common, "--scene", empty_scene, "--start-joints", "a b", "--goal", *goal)
    assert text.exit_code == 1 and "expected joint values in radians" in said(text.stderr)
    unit = run(
        "plan", *common, "--scene", empty_scene, "--start-joints", HOME,
        "--goal", "0.5", "0", "0.3", "2", "0", "0", "0",
    )  # fmt: skip
    assert unit.exit_code == 1 and "unit quaternion" in said(unit.stderr)
    missing = run("plan", *common, "--scene", empty_scene.with_name("nope.json"), "--start-joints",
                  HOME, "--goal", *goal)  # fmt: skip
    assert missing.exit_code == 1 and "nope.json" in said(missing.stderr)
    far = ["3", "0", "0.3", "1", "0", "0", "0"]
    out = run("plan", *common, "--scene", empty_scene, "--start-joints", HOME, "--goal", *far)
    assert out.exit_code == 1 and "out of the reach of the chain" in said(out.stderr)
    # A box where the arm is at home: the start is in collision.
    boxed = empty_scene.with_name("boxed.json")
    pose = {"position": [0.3, 0.0, 0.55], "orientation": [0, 0, 0, 1]}
    box = {"name": "crate", "shape": "box", "size": [0.3, 0.3, 0.3], "pose": pose}
    boxed.write_text(json.dumps({"frame": "panda_link0", "obstacles": [box]}))
    inside = run("plan", *common, "--scene", boxed, "--start-joints", HOME, "--goal", *goal)
    assert inside.exit_code == 1, inside.output
    assert "start_joints" in said(inside.stderr) and "in collision" in said(inside.stderr)
    upside = [a if a != "panda_link0" else "panda_hand" for a in common]
    upside[upside.index("panda_hand", upside.index("--tip-link"))] = "panda_link0"
    wrong = run("plan", *upside, "--scene", empty_scene, "--start-joints", HOME, "--goal", *goal)
    assert wrong.exit_code == 1 and "is not below 'panda_hand'" in said(wrong.stderr)


def test_a_yaml_scene_file(kb: Path, tmp_path: Path) -> None:
    common = ["--kb", kb, "--urdf", PANDA, "--base-link", "panda_link0", "--tip-link", "panda_hand"]
    goal = ["0.5", "0", "0.3", "1", "0", "0", "0"]
    bad = tmp_path / "bad.yml"
    bad.write_text("frame: panda_link0\nobstacles:\n  - {name: b, shape: cone, pose: {}}\n")
    result = run("plan", *common, "--scene", bad, "--start-joints", HOME, "--goal", *goal)
    assert result.exit_code == 1
    message = f"{bad}, line 3, obstacle 0 'b': unknown shape 'cone'; expected one of box,"
    assert message.replace(" ", "") in result.stderr.replace(" ", "").replace("\n", "")


def test_plan_remembers_what_the_fallback_found(empty_scene: Path, tmp_path: Path) -> None:
    pytest.importorskip("ompl")
    from robomem.io.store import read_episodes
    from robomem.kb import MotionKB

    kb_path = tmp_path / "first-time.sqlite"
    common = ["--urdf", PANDA, "--base-link", "panda_link0", "--tip-link", "panda_hand"]
    goal = ["0.45", "0.2", "0.35", "1", "0", "0", "0"]
    args = ["plan", "--kb", kb_path, *common, "--scene", empty_scene, "--start-joints", HOME]
    first = run(
        *args, "--goal", *goal, *FINGERS, "--remember", "--store", tmp_path / "ep", "--json"
    )
    assert first.exit_code == 0, first.output
    answer = json.loads(first.stdout)
    assert answer["source"] == "planner" and answer["remembered"] == 1
    assert len(read_episodes(tmp_path / "ep")) == 1
    again = run(*args, "--goal", *goal, *FINGERS, "--json")
    assert again.exit_code == 0, again.output
    assert json.loads(again.stdout)["source"] == "memory"
    with MotionKB(kb_path, readonly=True) as kb:
        assert len(kb) == 1
    lonely = run(*args, "--goal", *goal, *FINGERS, "--store", tmp_path / "x")
    assert lonely.exit_code == 1 and "give --remember too" in said(lonely.stderr)
    # A failed plan leaves no KB of its own behind.
    nowhere = tmp_path / "never.sqlite"
    bad = ["plan", "--kb", nowhere, *common, "--scene", empty_scene, "--start-joints", HOME]
    failed = run(*bad, "--goal", "9", "9", "9", "1", "0", "0", "0", *FINGERS, "--remember")
    assert failed.exit_code == 1 and not nowhere.exists()
