"""The ROS 1 set-up that tests/ros/ stand on: Debian's roscore and rospy, and robomem
importable beside them in .venv-ros (``make test-setup-ros`` makes both).

The master is Debian's ``rosmaster --core`` (roscore's master without its rosout node,
whose roscpp XML-RPC server would listen on every interface), on a free port of
loopback only (ROS_IP and ROS_HOSTNAME name 127.0.0.1, so rosgraph binds there, and the
rospy nodes too), its logs in the test's folder; it is stopped at the end.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import time
import xmlrpc.client
from collections.abc import Iterator
from pathlib import Path

import pytest

import robomem

ROOT = Path(__file__).resolve().parents[2]
ROS_PYTHON = ROOT / ".venv-ros" / "bin" / "python"

pytestmark = [
    pytest.mark.skipif(
        shutil.which("rosmaster") is None, reason="no rosmaster (make test-setup-ros)"
    ),
    pytest.mark.skipif(not ROS_PYTHON.is_file(), reason="no .venv-ros (make test-setup-ros)"),
]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def ros_env(folder: Path, master: str) -> dict[str, str]:
    """The environment of a ROS process of these tests: loopback, logs in ``folder``."""
    return {
        **os.environ,
        "ROS_MASTER_URI": master,
        "ROS_IP": "127.0.0.1",
        "ROS_HOSTNAME": "127.0.0.1",
        "ROS_HOME": str(folder),
        "ROS_LOG_DIR": str(folder / "log"),
        "PYTHONPATH": str(ROOT / "python"),
    }


def _system_state(uri: str) -> list:  # type: ignore[type-arg]
    """The master's getSystemState (its XML-RPC API): [code, message, state]."""
    with xmlrpc.client.ServerProxy(uri) as proxy:
        return proxy.getSystemState("/test")  # type: ignore[no-any-return]


@pytest.fixture(scope="module")
def master(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, Path]]:
    """A real ROS master on a free loopback port: (its URI, the folder of its logs)."""
    folder = tmp_path_factory.mktemp("ros")
    port = _free_port()
    uri = f"http://127.0.0.1:{port}"
    with (folder / "rosmaster.log").open("wb") as log:
        core = subprocess.Popen(
            ["rosmaster", "--core", "-p", str(port)],
            env=ros_env(folder, uri),
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # its own process group, ended below
        )
    deadline = time.monotonic() + 60
    while True:
        try:
            if _system_state(uri)[0] == 1:
                break
        except OSError:
            pass
        if core.poll() is not None or time.monotonic() > deadline:
            os.killpg(core.pid, signal.SIGKILL)
            said = (folder / "rosmaster.log").read_text()[-2000:]
            pytest.fail(f"rosmaster did not come up: {said}")
        time.sleep(0.2)
    yield uri, folder
    os.killpg(core.pid, signal.SIGINT)
    try:
        core.wait(timeout=20)
    except subprocess.TimeoutExpired:
        os.killpg(core.pid, signal.SIGKILL)
        core.wait(timeout=10)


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
        code, _, (publishers, _, _) = _system_state(uri)
        assert code == 1
        if "/robomem_probe" not in dict(publishers) or time.monotonic() > deadline:
            break
        time.sleep(0.1)
    assert "/robomem_probe" not in dict(publishers)
