"""The memory planner on ROS: robomem ros serve with a robot and a scene, against a real
master. A rospy node publishes the Panda's joint state and goal poses; the
trajectory_msgs/JointTrajectory answers are robomem plan's trajectories point for point
(the CLI keeping its posture memory in a workcell, as the node keeps its own), and a goal
that cannot be planned is answered by an empty trajectory and a logged error."""

from __future__ import annotations

import json
import shutil
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosing import ROBOMEM, ROOT, last_json, ros_env, ros_script, running, why_not

pytestmark = pytest.mark.skipif(why_not() is not None, reason=str(why_not()))
pytest.importorskip("pybullet")

EXPERIMENT = ROOT / "examples" / "data" / "sim" / "experiment-open"
PANDA = ROOT / "examples" / "robots" / "panda.urdf"
HOME = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
FINGERS = ["panda_finger_joint1=0.04", "panda_finger_joint2=0.04"]
CHAIN = {"frame": "panda_hand", "reference": "panda_link0"}

CALLER = """
import json, sys, threading
import rospy
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

asked = json.loads(sys.argv[1])
rospy.init_node("robomem_plan_caller", disable_signals=True)
state = rospy.Publisher("/joint_states", JointState, queue_size=1, latch=True)
goals = rospy.Publisher("/robomem/plan_goal", PoseStamped, queue_size=10)
answers, arrived = [], threading.Condition()

def on_answer(message):
    with arrived:
        answers.append(message)
        arrived.notify_all()

rospy.Subscriber("/robomem/joint_trajectory", JointTrajectory, on_answer)
home = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
js = JointState()
js.name = ["panda_finger_joint1"] + [f"panda_joint{k}" for k in range(7, 0, -1)]
js.position = [0.04] + home[::-1]  # names in another order than the chain's
state.publish(js)
deadline = rospy.get_time() + 60
while goals.get_num_connections() < 1 or state.get_num_connections() < 1:
    if rospy.get_time() > deadline:
        sys.exit("the planner did not subscribe")
    rospy.sleep(0.05)
rospy.sleep(0.5)
out = []
for a in asked:
    goal = PoseStamped()
    goal.header.frame_id = a["frame"]
    p, o = goal.pose.position, goal.pose.orientation
    p.x, p.y, p.z = a["goal"][:3]
    o.x, o.y, o.z, o.w = a["goal"][3:]
    with arrived:
        seen = len(answers)
        goals.publish(goal)
        if not arrived.wait_for(lambda: len(answers) > seen, timeout=120):
            sys.exit("no answer to a goal")
        t = answers[seen]
    out.append({
        "frame": t.header.frame_id,
        "stamp": t.header.stamp.to_nsec(),
        "joints": list(t.joint_names),
        "times": [pt.time_from_start.to_nsec() for pt in t.points],
        "positions": [list(pt.positions) for pt in t.points],
        "velocities": [list(pt.velocities) for pt in t.points],
        "accelerations": [list(pt.accelerations) for pt in t.points],
    })
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def kb(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """GRASP stereotypes learned from the bundled open-table experiment."""
    from robomem.extract import extract_trajectories
    from robomem.io.knowrob import read_tasks
    from robomem.io.motion import load_buffer
    from robomem.kb import MotionKB
    from robomem.learn import learn

    buffer, _ = load_buffer(sorted(EXPERIMENT.glob("tf.json*")))
    tasks = read_tasks(EXPERIMENT / "task_log.owl").select(context="GRASP")
    found = extract_trajectories(tasks, buffer, **CHAIN)
    path = tmp_path_factory.mktemp("kb") / "motions.sqlite"
    with MotionKB(path) as motions:
        learn(found.trajectories, motions, task="GRASP")
        assert len(motions) >= 2
    return path


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("scene") / "empty.json"
    path.write_text(json.dumps({"frame": "panda_link0", "obstacles": []}))
    return path


def goals(kb: Path) -> list[list[float]]:
    """The tip's pose at the end of each stereotype (x y z qx qy qz qw)."""
    from robomem.kb import MotionKB

    with MotionKB(kb, readonly=True) as motions:
        out = []
        for m in motions.list():
            st = motions.get(m.id).stereotype
            q = st.orientations[-1] / np.linalg.norm(st.orientations[-1])
            out.append([*st.positions[-1].tolist(), *q.tolist()])
    return out


@pytest.fixture(scope="module")
def node(master: tuple[str, Path], kb: Path, scene: Path) -> Iterator[subprocess.Popen[bytes]]:
    uri, folder = master
    command = [*ROBOMEM, "ros", "serve", f"--kb={kb}", "--task=GRASP"]
    command += [f"--{k}={v}" for k, v in CHAIN.items()]
    command += [f"--urdf={PANDA}", f"--scene={scene}", "--fallback=none"]
    command += [f"--fixed-joint={f}" for f in FINGERS]
    with running(command, ros_env(folder, uri), folder / "planner.log") as process:
        yield process


def ask(master: tuple[str, Path], asked: list[dict[str, Any]]) -> list[dict[str, Any]]:
    uri, folder = master
    out = ros_script(
        ros_env(folder, uri), CALLER, json.dumps(asked), timeout=300, log=folder / "planner.log"
    )
    return list(last_json(out))


def cli_plans(kb: Path, scene: Path, wanted: list[list[float]], folder: Path) -> list[Any]:
    """robomem plan's answers to the same goals in turn, from the same start; its
    posture memory kept in a workcell of a copy of the KB, as the node keeps its own."""
    from typer.testing import CliRunner

    from robomem.cli import app

    copy = folder / "plan-motions.sqlite"
    shutil.copyfile(kb, copy)
    out = []
    for goal in wanted:
        args = ["plan", "--kb", copy, "--urdf", PANDA, "--base-link", CHAIN["reference"]]
        args += ["--tip-link", CHAIN["frame"], "--scene", scene, "--fallback", "none"]
        args += ["--start-joints", " ".join(map(str, HOME)), "--goal", *goal]
        args += [x for f in FINGERS for x in ("--fixed-joint", f)]
        args += ["--workcell", "test", "--json"]
        result = CliRunner().invoke(app, [str(a) for a in args])
        out.append(json.loads(result.stdout) if result.exit_code == 0 else None)
    return out


def test_joint_trajectories_are_robomem_plans(
    master: tuple[str, Path], kb: Path, scene: Path, node: subprocess.Popen[bytes],
    tmp_path: Path,
) -> None:  # fmt: skip
    wanted = goals(kb)
    answers = ask(master, [{"goal": g, "frame": "panda_link0"} for g in wanted])
    expected = cli_plans(kb, scene, wanted, tmp_path)
    assert any(e is not None for e in expected)
    joints = [f"panda_joint{k}" for k in range(1, 8)]
    for got, want in zip(answers, expected, strict=True):
        assert got["frame"] == "panda_link0" and got["stamp"] == 0 and got["joints"] == joints
        if want is None:
            assert got["positions"] == []
            continue
        tr = want["trajectory"]
        times = np.array(tr["times"])  # to the nanosecond of ROS durations
        offsets = np.rint((times - times[0]) * 1e9).astype(np.int64)
        assert np.max(np.abs(np.array(got["times"], dtype=np.int64) - offsets)) <= 1
        for key in ("positions", "velocities", "accelerations"):
            np.testing.assert_array_equal(np.array(got[key]), np.array(tr[key]))
        np.testing.assert_allclose(got["positions"][0], HOME, rtol=0, atol=1e-12)


SERVICE_CALLER = """
import json, sys
import rospy
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState
from robomem.ros.joint_planner import plan_service

asked = json.loads(sys.argv[1])
rospy.init_node("robomem_plan_service_caller", disable_signals=True)
rospy.wait_for_service("/robomem/plan", timeout=60)
call = rospy.ServiceProxy("/robomem/plan", plan_service())
out = []
for a in asked:
    start = JointState()
    start.name = [f"panda_joint{k}" for k in range(1, 8)]
    start.position = a["start"]
    goal = PoseStamped()
    goal.header.frame_id = a["frame"]
    p, o = goal.pose.position, goal.pose.orientation
    p.x, p.y, p.z = a["goal"][:3]
    o.x, o.y, o.z, o.w = a["goal"][3:]
    t = call(start, goal)
    out.append({"error": t.error, "joints": list(t.trajectory.joint_names),
                "times": [pt.time_from_start.to_nsec() for pt in t.trajectory.points],
                "positions": [list(pt.positions) for pt in t.trajectory.points]})
print(json.dumps(out))
"""

SRV_MD5 = """
import genmsg, genmsg.gentools, genmsg.msg_loader
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
from robomem.ros.joint_planner import PLAN_SRV, plan_service

# genmsg's own MD5 of the .srv text, its dependencies loaded from the messages' full texts
context = genmsg.MsgContext.create_default()
for cls in (JointState, PoseStamped, JointTrajectory):
    sections = cls._full_text.split("\\n" + "=" * 80 + "\\n")
    found = [(cls._type, sections[0])]
    for section in sections[1:]:
        head, _, body = section.partition("\\n")
        found.append((head.removeprefix("MSG: ").strip(), body))
    for name, text in reversed(found):
        if not context.is_registered(name):
            spec = genmsg.msg_loader.load_msg_from_string(context, text, name)
            context.register(name, spec)
spec = genmsg.msg_loader.load_srv_from_string(context, PLAN_SRV, "robomem/PlanJointTrajectory")
service = plan_service()
assert genmsg.gentools.compute_md5(context, spec) == service._md5sum
assert genmsg.gentools.compute_md5(context, spec.request) == service._request_class._md5sum
assert genmsg.gentools.compute_md5(context, spec.response) == service._response_class._md5sum
print("same md5")
"""


def test_the_plan_service_type_has_the_md5_genmsg_gives_its_srv(master: tuple[str, Path]) -> None:
    uri, folder = master
    assert "same md5" in ros_script(ros_env(folder, uri), SRV_MD5)


def test_the_plan_service_answers_a_start_and_a_goal(
    master: tuple[str, Path], kb: Path, node: subprocess.Popen[bytes]
) -> None:
    # The node's posture memory has seen these goals by now (the topic's test), so the
    # paths need not be the CLI's: each must start at the start given and put the hand
    # at the goal (by the chain's FK), timed from 0.
    from robomem.kinematics import SerialChain

    uri, folder = master
    wanted = goals(kb)
    called = [*({"goal": g, "frame": "panda_link0"} for g in wanted)]
    called.append({"goal": wanted[0], "frame": "map"})
    asked = json.dumps([{**a, "start": HOME} for a in called])
    answers = last_json(ros_script(ros_env(folder, uri), SERVICE_CALLER, asked, timeout=300))
    chain = SerialChain.from_urdf(PANDA, "panda_link0", "panda_hand")
    planned = 0
    for goal, got in zip(wanted, answers, strict=False):
        assert got["joints"] == [f"panda_joint{k}" for k in range(1, 8)]
        if not got["positions"]:
            assert got["error"].startswith("no path to the goal")
            continue
        assert got["error"] == ""
        assert got["times"][0] == 0 and all(np.diff(got["times"]) > 0)
        np.testing.assert_allclose(got["positions"][0], HOME, rtol=0, atol=1e-9)
        p, _ = chain.fk(got["positions"][-1])
        assert np.linalg.norm(np.asarray(p) - goal[:3]) < 1e-3
        planned += 1
    assert planned >= 1
    assert answers[-1]["positions"] == []
    assert answers[-1]["error"] == "the goal is in 'map', not 'panda_link0'"


def test_a_goal_not_planned_is_an_empty_trajectory_and_a_logged_error(
    master: tuple[str, Path], node: subprocess.Popen[bytes]
) -> None:
    _, folder = master
    far = {"goal": [3.0, 0.0, 0.5, 0.0, 0.0, 0.0, 1.0], "frame": "panda_link0"}
    elsewhere = {"goal": [0.5, 0.0, 0.5, 0.0, 0.0, 0.0, 1.0], "frame": "map"}
    answers = ask(master, [far, elsewhere])
    assert [a["positions"] for a in answers] == [[], []]
    assert all(len(a["joints"]) == 7 for a in answers)
    deadline, logged = time.monotonic() + 10, ""
    while time.monotonic() < deadline:
        logged = "".join(
            p.read_text(errors="replace") for p in (folder / "log").rglob("robomem*.log")
        )
        if "reach" in logged and "'map'" in logged:
            break
        time.sleep(0.2)
    assert "plan: the goal is in 'map', not 'panda_link0'" in logged
    assert "reach" in logged, logged[-2000:]
    assert node.poll() is None  # it plans on
