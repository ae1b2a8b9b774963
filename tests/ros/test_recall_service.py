"""Recall as the standard nav_msgs/GetPlan service, called with rospy against a real
master: the paths are robomem.recall's, start and end at the given poses, and an answer
where nothing fits is an empty path."""

from __future__ import annotations

import json
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosing import ROBOMEM, ROOT, last_json, ros_env, ros_script, running, why_not

pytestmark = pytest.mark.skipif(why_not() is not None, reason=str(why_not()))

EXPERIMENT = ROOT / "examples" / "data" / "sim" / "experiment-open"
KEY = {"task": "GRASP", "frame": "panda_hand", "reference": "panda_link0"}
GOALS = [
    ([0.31, 0.0, 0.49], [0.6, 0.25, 0.3]),
    ([0.31, 0.0, 0.59], [0.45, -0.15, 0.2]),
    ([0.3, 0.05, 0.5], [0.55, 0.1, 0.25]),
]

CALLER = """
import json, sys
import rospy
from geometry_msgs.msg import PoseStamped
from nav_msgs.srv import GetPlan

asked = json.loads(sys.argv[1])
rospy.init_node("robomem_caller", disable_signals=True)
rospy.wait_for_service("/robomem/recall", timeout=60)
call = rospy.ServiceProxy("/robomem/recall", GetPlan)

def pose(xyz, q, frame):
    p = PoseStamped()
    p.header.frame_id = frame
    p.pose.position.x, p.pose.position.y, p.pose.position.z = xyz
    p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z, p.pose.orientation.w = q
    return p

out = []
for a in asked:
    start, goal = pose(a["start"], a["q"], a["frame"]), pose(a["goal"], a["q"], a["frame"])
    plan = call(start, goal, 0.0).plan
    out.append({
        "frame": plan.header.frame_id,
        "positions": [[q.pose.position.x, q.pose.position.y, q.pose.position.z]
                      for q in plan.poses],
        "orientations": [[p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z,
                          p.pose.orientation.w] for p in plan.poses],
        "stamps": [p.header.stamp.to_nsec() for p in plan.poses],
    })
print(json.dumps(out))
"""


SAME_BYTES = """
import io, json, sys
import numpy as np
import rospy
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from nav_msgs.srv import GetPlanResponse
from robomem.ros.recall_service import packed_plan
rng = np.random.default_rng(0)
for n, frame in ((174, "panda_link0"), (1, "base"), (3, "bäse/ö"), (0, "x")):
    t = np.cumsum(rng.uniform(0.001, 0.3, n)) + rng.uniform(0, 5)
    xyz, q = rng.normal(size=(n, 3)), rng.normal(size=(n, 4))
    now = rospy.Time(1767225600 + int(rng.integers(0, 10**6)), int(rng.integers(0, 10**9)))
    plan = Path(); plan.header.frame_id, plan.header.stamp = frame, now
    for k in range(n):
        p = PoseStamped(); p.header.frame_id = frame
        p.header.stamp = now + rospy.Duration.from_sec(float(t[k]) - float(t[0]))
        p.pose.position.x, p.pose.position.y, p.pose.position.z = map(float, xyz[k])
        o = p.pose.orientation; o.x, o.y, o.z, o.w = map(float, q[k])
        plan.poses.append(p)
    a, b = io.BytesIO(), io.BytesIO()
    GetPlanResponse(plan=plan).serialize(a)
    packed_plan(frame, now.to_nsec(), t, xyz, q).serialize(b)
    assert a.getvalue() == b.getvalue(), (n, frame)
    back = GetPlanResponse(); back.deserialize(b.getvalue())
    assert len(back.plan.poses) == n
print("same bytes")
"""


def test_the_packed_answer_is_the_bytes_genpy_writes(master: tuple[str, Path]) -> None:
    # packed_plan writes the poses at once with numpy: the bytes must be genpy's for the
    # same Path, message by message (with a unicode frame, one pose and none)
    uri, folder = master
    assert "same bytes" in ros_script(ros_env(folder, uri), SAME_BYTES)


@pytest.fixture(scope="module")
def kb(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """GRASP stereotypes learned from the bundled open-table experiment."""
    from robomem.extract import extract_trajectories
    from robomem.io.knowrob import read_tasks
    from robomem.io.motion import load_buffer
    from robomem.kb import MotionKB
    from robomem.learn import learn

    truth = json.loads((EXPERIMENT / "truth.json").read_text())
    buffer, _ = load_buffer(sorted(EXPERIMENT.glob("tf.json*")))
    tasks = read_tasks(EXPERIMENT / "task_log.owl")
    found = extract_trajectories(
        tasks.select(), buffer, frame=truth["gripper_frame"], reference=truth["reference_frame"]
    )
    path = tmp_path_factory.mktemp("kb") / "motions.sqlite"
    with MotionKB(path) as motions:
        learn(found.trajectories, motions, task="GRASP")
        assert len(motions) >= 1
    return path


@pytest.fixture(scope="module")
def node(master: tuple[str, Path], kb: Path) -> Iterator[subprocess.Popen[bytes]]:
    uri, folder = master
    # robomem ros serve, the command, run by the ROS venv's Python
    options = [f"--{k}={v}" for k, v in KEY.items()]
    command = [*ROBOMEM, "ros", "serve", f"--kb={kb}", *options, "--eps-delta=0.2"]
    with running(command, ros_env(folder, uri), folder / "node.log") as process:
        yield process


def call(master: tuple[str, Path], asked: list[dict[str, Any]]) -> list[dict[str, Any]]:
    uri, folder = master
    return list(last_json(ros_script(ros_env(folder, uri), CALLER, json.dumps(asked))))


def test_getplan_answers_robomem_recall(
    master: tuple[str, Path], kb: Path, node: subprocess.Popen[bytes]
) -> None:
    from robomem.kb import MotionKB
    from robomem.recall import recall

    q = [0.0, 0.0, 0.0, 1.0]
    asked = [{"start": s, "goal": g, "q": q, "frame": KEY["reference"]} for s, g in GOALS]
    plans = call(master, asked)
    with MotionKB(kb, readonly=True) as motions:
        for (start, goal), plan in zip(GOALS, plans, strict=True):
            (best,) = recall(motions, start, goal, eps_delta=0.2, limit=1, **KEY)
            here = best.motion
            assert plan["frame"] == KEY["reference"]
            positions = np.array(plan["positions"])
            assert positions.shape == here.positions.shape
            np.testing.assert_array_equal(positions, here.positions)  # float64 both ways
            np.testing.assert_array_equal(positions[0], start)
            np.testing.assert_array_equal(positions[-1], goal)
            if here.orientations is not None:
                np.testing.assert_array_equal(np.array(plan["orientations"]), here.orientations)
            # stamped by the stereotype's own times, to the nanosecond of ROS time
            stamps = np.array(plan["stamps"], dtype=np.int64)
            offsets = np.rint((here.times - here.times[0]) * 1e9).astype(np.int64)
            assert np.max(np.abs((stamps - stamps[0]) - offsets)) <= 1


def test_nothing_fits_is_an_empty_path_and_a_logged_error(
    master: tuple[str, Path], node: subprocess.Popen[bytes]
) -> None:
    _, folder = master
    q = [0.0, 0.0, 0.0, 1.0]
    far = {"start": [0.0, 0.0, 0.0], "goal": [5.0, 5.0, 5.0], "q": q, "frame": KEY["reference"]}
    elsewhere = {**far, "goal": [0.5, 0.1, 0.3], "frame": "map"}
    plans = call(master, [far, elsewhere])
    assert [len(p["positions"]) for p in plans] == [0, 0]
    deadline = time.monotonic() + 10
    logged = ""
    while time.monotonic() < deadline:
        logs = list((folder / "log").rglob("robomem*.log"))
        logged = "".join(p.read_text(errors="replace") for p in logs)
        if "covers about" in logged and "'map'" in logged:
            break
        time.sleep(0.2)
    assert "no stored GRASP motion of panda_hand covers about 8.660 m" in logged
    assert "the start is in 'map', not 'panda_link0'" in logged
    assert node.poll() is None  # it answers on


DECODE = """
import io, json
import numpy as np
import rospy
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from robomem.errors import FormatError
from robomem.ros.recall_client import decode_path
rng = np.random.default_rng(3)
# one frame for every pose (a recalled path's), frames of other lengths, unicode, none
for n, frames in ((174, ["panda_link0"]), (5, ["a", "base", "bäse/ö"]), (1, [""]), (0, ["x"])):
    plan = Path()
    plan.header.frame_id = "top"
    plan.header.stamp = rospy.Time(1767225600, 123)
    for k in range(n):
        p = PoseStamped()
        p.header.frame_id = frames[k % len(frames)]
        p.header.stamp = rospy.Time(1767225600 + k, int(rng.integers(0, 10**9)))
        p.pose.position.x, p.pose.position.y, p.pose.position.z = map(float, rng.normal(size=3))
        o = p.pose.orientation
        o.x, o.y, o.z, o.w = map(float, rng.normal(size=4))
        plan.poses.append(p)
    b = io.BytesIO()
    plan.serialize(b)
    got = decode_path(b.getvalue())
    assert got.frame == "top" and got.stamp_ns == plan.header.stamp.to_nsec()
    assert len(got) == n and got.frames == tuple(p.header.frame_id for p in plan.poses)
    assert got.stamps_ns.tolist() == [p.header.stamp.to_nsec() for p in plan.poses]
    assert got.positions.tolist() == [[p.pose.position.x, p.pose.position.y,
                                       p.pose.position.z] for p in plan.poses]
    assert got.orientations.tolist() == [[p.pose.orientation.x, p.pose.orientation.y,
                                          p.pose.orientation.z, p.pose.orientation.w]
                                         for p in plan.poses]
    data = b.getvalue()
    # cut short, followed by more, and a count of poses the bytes cannot hold
    at = 16 + len("top")
    many = data[:at] + (2**32 - 1).to_bytes(4, "little") + data[at + 4 :]
    for bad in (data[:-1], data + b"\\0", many):
        try:
            decode_path(bad)
        except FormatError as exc:
            assert "byte" in str(exc), exc
        else:
            raise AssertionError(f"{len(bad)} bytes of a {len(data)}-byte path were read")
print("decoded")
"""


def test_decode_path_reads_what_genpy_wrote(master: tuple[str, Path]) -> None:
    uri, folder = master
    assert "decoded" in ros_script(ros_env(folder, uri), DECODE)


CLIENT = """
import json, sys
import rospy
from geometry_msgs.msg import PoseStamped
from nav_msgs.srv import GetPlan
from robomem.ros.recall_client import RecallClient

asked = json.loads(sys.argv[1])
rospy.init_node("robomem_client", disable_signals=True)
out = []
with RecallClient("/robomem/recall", timeout=60) as recall:
    for start, goal in asked:
        path = recall(start, goal)
        out.append({"frame": path.frame, "frames": sorted(set(path.frames)),
                    "positions": path.positions.tolist(),
                    "orientations": path.orientations.tolist(),
                    "stamps": path.stamps_ns.tolist()})
print(json.dumps(out))
"""


def test_recall_client_gets_what_rospy_decodes(
    master: tuple[str, Path], node: subprocess.Popen[bytes]
) -> None:
    uri, folder = master
    far = ([0.0, 0.0, 0.0], [5.0, 5.0, 5.0])
    asked = [*GOALS, far]
    got = last_json(ros_script(ros_env(folder, uri), CLIENT, json.dumps(asked)))
    q = [0.0, 0.0, 0.0, 1.0]
    plans = call(master, [{"start": s, "goal": g, "q": q, "frame": ""} for s, g in asked])
    for mine, theirs in zip(got, plans, strict=True):
        assert mine["frame"] == theirs["frame"] == KEY["reference"]
        assert mine["positions"] == theirs["positions"]
        assert mine["orientations"] == theirs["orientations"]
        stamps, others = np.array(mine["stamps"]), np.array(theirs["stamps"])
        assert len(stamps) == len(others)  # stamped at the time of each answer: offsets
        assert (stamps - stamps[:1]).tolist() == (others - others[:1]).tolist()
    assert got[-1]["positions"] == [] and len(got[0]["positions"]) > 1
    assert got[0]["frames"] == [KEY["reference"]]
