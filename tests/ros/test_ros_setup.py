"""The ROS 1 set-up that tests/ros/ stand on: Debian's rosmaster and rospy, and robomem
importable beside them in .venv-ros (``make test-setup-ros`` makes both)."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import pytest
from rosing import ROS_PYTHON, ros_env, system_state, why_not

import robomem

pytestmark = pytest.mark.skipif(why_not() is not None, reason=str(why_not()))

PROBE = """
import json, sys, time
import rospy, rosgraph
from std_msgs.msg import String
import robomem, robomem._core
from robomem.kb import MotionKB

rospy.init_node("robomem_probe", anonymous=False, disable_signals=True)
publisher = rospy.Publisher("/robomem_probe", String, queue_size=1, latch=True)
publisher.publish(String(data="hello"))
with MotionKB(sys.argv[1]) as kb:
    motions = len(kb)
master = rosgraph.Master("/robomem_probe")
deadline = time.monotonic() + 30
while time.monotonic() < deadline:
    published = {topic: nodes for topic, nodes in master.getSystemState()[0]}
    if "/robomem_probe" in published:
        break
    time.sleep(0.1)
print(json.dumps({"robomem": robomem.__version__, "motions": motions,
                  "publishers": published.get("/robomem_probe", []),
                  "uri": rospy.get_node_uri()}))
rospy.signal_shutdown("done")
"""


def test_a_ros_node_runs_robomem_beside_rospy_on_loopback(
    master: tuple[str, Path], tmp_path: Path
) -> None:
    uri, folder = master
    done = subprocess.run(
        [str(ROS_PYTHON), "-c", PROBE, str(tmp_path / "motions.sqlite")],
        env=ros_env(folder, uri),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    said = json.loads(done.stdout.strip().splitlines()[-1])
    assert said["robomem"] == robomem.__version__  # the same robomem as this checkout's
    assert said["motions"] == 0
    assert said["publishers"] == ["/robomem_probe"]
    assert said["uri"].startswith("http://127.0.0.1:")  # the node serves on loopback
    # Seen from outside (the master's XML-RPC API, the standard library): the node,
    # shut down, has taken its topic back.
    deadline = time.monotonic() + 10
    while True:
        code, _, (publishers, _, _) = system_state(uri)
        assert code == 1
        if "/robomem_probe" not in dict(publishers) or time.monotonic() > deadline:
            break
        time.sleep(0.1)
    assert "/robomem_probe" not in dict(publishers)
