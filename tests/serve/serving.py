"""Helpers of the service tests: a real ``robomem serve`` on 127.0.0.1 on a free port,
stopped at the end (SIGTERM, then SIGKILL if it has not stopped within 20 s)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
SIM = ROOT / "examples" / "data" / "sim"
PANDA = ROOT / "examples" / "robots" / "panda.urdf"
SHELF = ROOT / "examples" / "scenes" / "shelf.json"
EXPERIMENTS = sorted(p for p in SIM.iterdir() if p.name.startswith("experiment-"))
FRAME, REFERENCE = "panda_hand", "panda_link0"


def free_port() -> int:
    """A TCP port nobody listens on now (on 127.0.0.1)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def sim_trajectories() -> list[Any]:
    """The GRASP episodes of the bundled simulated experiments, extracted by the library."""
    from robomem.cli import find_experiments
    from robomem.extract import extract_trajectories
    from robomem.io.knowrob import read_tasks
    from robomem.io.motion import load_buffer

    out = []
    for exp in find_experiments(EXPERIMENTS):
        (log_path,) = exp.task_logs
        log = read_tasks(log_path)
        buffer, _ = load_buffer(exp.motion_logs)
        found = extract_trajectories(
            log.select(context="GRASP"),
            buffer,
            frame=FRAME,
            reference=REFERENCE,
            sources=[str(p) for p in exp.motion_logs],
        )
        out += found.trajectories
    return out


def build_memory(folder: Path) -> tuple[Path, Path]:
    """A KB learned from the bundled experiments, and an episode store holding them."""
    from robomem.io.store import write_episodes
    from robomem.kb import MotionKB
    from robomem.learn import learn

    trajectories = sim_trajectories()
    kb, store = folder / "motions.sqlite", folder / "episodes"
    write_episodes(store, trajectories)
    with MotionKB(kb) as motions:
        learn(trajectories, motions)
    return kb, store


@dataclass
class Server:
    """A ``robomem serve`` process and its tokens (one per scope)."""

    url: str
    process: subprocess.Popen[bytes]
    folder: Path
    kb: Path
    store: Path
    tokens_file: Path
    tokens: dict[str, str] = field(default_factory=dict)
    log: Path | None = None

    def request(
        self,
        method: str,
        path: str,
        *,
        token: str | None = None,
        body: bytes | None = None,
        json_body: Any = None,
        headers: dict[str, str] | None = None,
        timeout: float = 60.0,
    ) -> tuple[int, dict[str, str], bytes]:
        """(status, headers (lower-case names), body) of one request."""
        sent = dict(headers or {})
        if token is not None:
            sent["Authorization"] = f"Bearer {token}"
        if json_body is not None:
            body = json.dumps(json_body).encode()
            sent.setdefault("Content-Type", "application/json")
        req = urllib.request.Request(self.url + path, data=body, method=method, headers=sent)
        try:
            with urllib.request.urlopen(req, timeout=timeout) as answer:
                return (
                    answer.status,
                    {k.lower(): v for k, v in answer.headers.items()},
                    answer.read(),
                )
        except urllib.error.HTTPError as err:
            return err.code, {k.lower(): v for k, v in err.headers.items()}, err.read()

    def stop(self) -> int:
        """SIGTERM, as a service manager stops it; its exit status."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(20)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(10)
        return int(self.process.returncode)


def robomem_command(*args: str) -> list[str]:
    """The ``robomem`` command line run by this interpreter."""
    return [sys.executable, "-c", "from robomem.cli import main; main()", *args]


def launch(
    kb: Path,
    store: Path,
    tokens_file: Path,
    token: str,
    log: Path,
    *,
    extra: Sequence[str] = (),
    timeout: float = 90.0,
) -> tuple[subprocess.Popen[bytes], str]:
    """Start ``robomem serve`` on a free port of 127.0.0.1 (its output appended to
    ``log``) and wait until ``/v1/health`` answers 200 to ``token``; the process and its
    URL. It is killed, and a RuntimeError raised, when it exits or does not answer within
    ``timeout`` seconds."""
    port = free_port()
    command = robomem_command(
        "serve", "--kb", str(kb), "--store", str(store), "--tokens", str(tokens_file),
        "--host", "127.0.0.1", "--port", str(port), *extra,
    )  # fmt: skip
    with log.open("ab") as out:
        process = subprocess.Popen(
            command, stdout=out, stderr=subprocess.STDOUT, env=dict(os.environ)
        )
    url = f"http://127.0.0.1:{port}"
    health = urllib.request.Request(
        url + "/v1/health", headers={"Authorization": f"Bearer {token}"}
    )
    deadline = time.monotonic() + timeout
    while True:
        if process.poll() is not None:
            raise RuntimeError(f"robomem serve exited with {process.returncode}: {log.read_text()}")
        try:
            with urllib.request.urlopen(health, timeout=5) as answer:
                if answer.status == 200:
                    return process, url
        except OSError:  # not listening yet (urllib's HTTPError is an OSError too)
            pass
        if time.monotonic() > deadline:
            process.kill()
            process.wait(30)
            said = log.read_text()
            raise RuntimeError(f"robomem serve did not answer within {timeout:g} s: {said}")
        time.sleep(0.2)


def start_server(
    folder: Path,
    kb: Path,
    store: Path,
    *,
    extra: Sequence[str] = (),
    scopes: Sequence[str] = ("read", "write", "admin"),
) -> Server:
    """Start ``robomem serve`` (the command) on a free port and wait until it answers."""
    from robomem.serve.auth import add_token

    tag = free_port()  # names this server's files apart from others in the folder
    tokens_file = folder / f"tokens-{tag}.json"
    tokens = {scope: add_token(tokens_file, f"test-{scope}", [scope]) for scope in scopes}
    log = folder / f"server-{tag}.log"
    process, url = launch(kb, store, tokens_file, tokens[scopes[0]], log, extra=extra)
    return Server(url, process, folder, kb, store, tokens_file, tokens, log)
