"""Helpers of the ROS 1 tests: the ROS venv, a real master on loopback, their environment.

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
from contextlib import contextmanager
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
ROS_PYTHON = ROOT / ".venv-ros" / "bin" / "python"


def why_not() -> str | None:
    """Why the ROS tests cannot run here (None: they can)."""
    if shutil.which("rosmaster") is None:
        return "no rosmaster (Debian's ros-core; make test-setup-ros installs it)"
    if not ROS_PYTHON.is_file():
        return "no .venv-ros (make test-setup-ros makes it)"
    return None


def free_port() -> int:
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


def system_state(uri: str) -> Any:
    """The master's getSystemState (its XML-RPC API): [code, message, state]."""
    with xmlrpc.client.ServerProxy(uri) as proxy:
        return proxy.getSystemState("/test")


@contextmanager
def running_master(folder: Path) -> Iterator[str]:
    """A ROS master on a free loopback port while the block runs: its URI."""
    port = free_port()
    uri = f"http://127.0.0.1:{port}"
    log_path = folder / "rosmaster.log"
    with log_path.open("wb") as log:
        core = subprocess.Popen(
            ["rosmaster", "--core", "-p", str(port)],
            env=ros_env(folder, uri),
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # its own process group, ended below
        )
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                if system_state(uri)[0] == 1:
                    break
            except OSError:
                pass
            if core.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"rosmaster did not come up: {log_path.read_text()[-2000:]}")
            time.sleep(0.2)
        yield uri
    finally:
        os.killpg(core.pid, signal.SIGINT)
        try:
            core.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(core.pid, signal.SIGKILL)
            core.wait(timeout=10)


#: ``robomem`` (its command line) run by the ROS venv's Python.
ROBOMEM = [str(ROS_PYTHON), "-c", "from robomem.cli import main; main()"]


@contextmanager
def running(
    argv: list[str], env: dict[str, str], log: Path, *, stop: int = signal.SIGTERM
) -> Iterator[subprocess.Popen[bytes]]:
    """A ROS process while the block runs, its output appended to ``log``; ``stop`` sent
    at the end (SIGKILL after 60 s)."""
    with log.open("ab") as out:
        process = subprocess.Popen(argv, env=env, stdout=out, stderr=subprocess.STDOUT)
    try:
        yield process
    finally:
        if process.poll() is None:
            process.send_signal(stop)
        try:
            process.wait(timeout=60)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=10)


def ros_script(
    env: dict[str, str],
    code: str,
    *args: str,
    timeout: float = 120,
    input: str | None = None,
    log: Path | None = None,
) -> str:
    """Run ``code`` in the ROS venv's Python; its stdout. A failure is an assertion with
    its stderr (and the end of ``log``, a node's log, when given)."""
    done = subprocess.run(
        [str(ROS_PYTHON), "-c", code, *args],
        env=env, input=input, capture_output=True, text=True, timeout=timeout,
    )  # fmt: skip
    seen = log.read_text(errors="replace")[-3000:] if log is not None and log.exists() else ""
    assert done.returncode == 0, done.stderr[-3000:] + seen
    return done.stdout


def last_json(stdout: str) -> Any:
    """The JSON of a script's last line of output."""
    return json.loads(stdout.strip().splitlines()[-1])
