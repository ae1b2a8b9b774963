"""The memory service when it is killed: ``kill -9`` and SIGTERM during uploads (issue 19).

Each run starts ``robomem serve`` as a user does (a subprocess on 127.0.0.1 at a free
port, a token made by ``robomem serve token add``) over one episode store and one motion
KB, starts a learn job (so that the KB is being written too), and uploads episodes from
three client threads: JSON trajectories cut from the bundled simulated experiment
(``examples/data/sim/experiment-open``), each upload under task ids of its own. At a
random moment the server is killed. Afterwards, independently of the server:

- the store is read by the library's own reader (``read_episodes``) and the KB passes
  its own check (``MotionKB.check``, every motion loads);
- every upload the server acknowledged (a 2xx answer reached the client) is in the
  store, point for point as it was sent;
- no upload is there in part: its task ids are all in the store or none is.

``kill -9`` is repeated ``ROBOMEM_FAULT_RUNS`` times (default 10) over the same store and
KB, each run restarting the server on what the last one left; the moments are drawn
from ``random.Random(ROBOMEM_FAULT_SEED)`` (default 19). SIGTERM, on its own: the server
exits by itself within a few seconds, and nothing is left half-written (no part file or
folder of an upload in the store beyond the parts of the episodes, which are whole).
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from serving import SIM, launch, robomem_command

httpx = pytest.importorskip("httpx")
pytest.importorskip("fastapi")

RUNS = int(os.environ.get("ROBOMEM_FAULT_RUNS", "10"))
SEED = int(os.environ.get("ROBOMEM_FAULT_SEED", "19"))
PER_UPLOAD = 4
THREADS = 3
START_TIMEOUT_S = 60.0
TERM_EXIT_S = 10.0

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def episodes() -> list[Any]:
    """The bundled experiment's episodes (every task) of panda_hand in panda_link0."""
    from robomem.extract import extract_trajectories
    from robomem.io.knowrob import read_tasks
    from robomem.io.motion import load_buffer

    folder = SIM / "experiment-open"
    truth = json.loads((folder / "truth.json").read_text())
    buffer, _ = load_buffer(sorted(folder.glob("tf.json*")))
    found = extract_trajectories(
        read_tasks(folder / "task_log.owl").select(),
        buffer,
        frame=truth["gripper_frame"],
        reference=truth["reference_frame"],
    )
    # Not the one of 1,726 points: uploads of tens of kB, so that many are in flight.
    return [t for t in found.trajectories if 2 <= len(t) <= 400]


@dataclass
class Served:
    """A store and KB served by ``robomem serve``, with a token of scope write."""

    folder: Path
    token: str
    store: Path
    kb: Path
    tokens: Path
    log: Path

    def start(self) -> tuple[subprocess.Popen[bytes], str]:
        return launch(
            self.kb, self.store, self.tokens, self.token, self.log, timeout=START_TIMEOUT_S
        )

    @property
    def headers(self) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.token}"}


@pytest.fixture
def served(tmp_path: Path, episodes: list[Any]) -> Served:
    """An episode store and a KB learned from it by the library; a token of scope write."""
    from robomem.io.store import write_episodes
    from robomem.kb import MotionKB
    from robomem.learn import learn

    store, kb, tokens = tmp_path / "episodes", tmp_path / "motions.sqlite", tmp_path / "t.json"
    write_episodes(store, episodes)
    with MotionKB(kb) as motions:
        learn(store, motions, task="GRASP")
        assert len(motions) > 0
    out = subprocess.run(
        robomem_command(
            "serve", "token", "add", "faults", "--scope", "write", "--tokens", str(tokens)
        ),
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    return Served(tmp_path, out.stdout.strip(), store, kb, tokens, tmp_path / "server.log")


@dataclass
class Upload:
    ids: list[str]
    body: dict[str, Any]
    status: int | None = None  # None: no answer reached the client
    answer: Any = None


@dataclass
class Uploader:
    """Client threads that upload until told to stop or the server goes away."""

    url: str
    headers: dict[str, str]
    episodes: list[Any]
    tag: str
    uploads: list[Upload] = field(default_factory=list)
    first_acked: threading.Event = field(default_factory=threading.Event)
    stop: threading.Event = field(default_factory=threading.Event)
    lock: threading.Lock = field(default_factory=threading.Lock)
    count: int = 0

    def payload(self) -> Upload:
        with self.lock:
            n = self.count
            self.count += 1
        many = len(self.episodes)
        chosen = [self.episodes[(n * PER_UPLOAD + k) % many] for k in range(PER_UPLOAD)]
        ids = [f"{self.tag}-u{n}-{k}" for k in range(len(chosen))]
        body = {
            "trajectories": [
                {
                    "times": t.times.tolist(),
                    "positions": t.positions.tolist(),
                    "orientations": None if t.orientations is None else t.orientations.tolist(),
                    "frame": t.frame,
                    "reference": t.reference,
                    "meta": {**t.meta, "task_id": task_id},
                }
                for t, task_id in zip(chosen, ids, strict=True)
            ]
        }
        return Upload(ids, body)

    def run(self) -> None:
        with httpx.Client(base_url=self.url, headers=self.headers, timeout=30.0) as client:
            while not self.stop.is_set():
                upload = self.payload()
                with self.lock:
                    self.uploads.append(upload)
                try:
                    answer = client.post("/v1/episodes", json=upload.body)
                except httpx.HTTPError:
                    return  # the server is gone: no acknowledgement for this one
                upload.status = answer.status_code
                if answer.status_code // 100 == 2:
                    upload.answer = answer.json()
                    self.first_acked.set()
                elif answer.status_code != 503:  # 503: refused while shutting down
                    upload.answer = answer.text
                    return

    def start(self) -> list[threading.Thread]:
        threads = [threading.Thread(target=self.run, daemon=True) for _ in range(THREADS)]
        for t in threads:
            t.start()
        return threads


def start_learn(url: str, headers: dict[str, str]) -> None:
    """A learn job of the store's GRASPs (a few tenths of a second): the KB is written."""
    answer = httpx.post(f"{url}/v1/learn", json={"task": "GRASP"}, headers=headers, timeout=30.0)
    assert answer.status_code == 202, answer.text


def check_consistent(served: Served, uploads: list[Upload]) -> dict[str, int]:
    """The store and the KB by the library's readers; every acknowledged upload whole."""
    from robomem.io.store import read_episodes
    from robomem.kb import MotionKB

    with MotionKB(served.kb, readonly=True) as kb:
        assert kb.check() == []
        for summary in kb.list():
            assert len(kb.get(summary.id).stereotype) == summary.n_points
    stored: dict[str, list[Any]] = {}
    for t in read_episodes(served.store):
        stored.setdefault(str(t.meta.get("task_id")), []).append(t)
    acked = partial = 0
    for upload in uploads:
        present = [i for i in upload.ids if i in stored]
        assert len(present) in (0, len(upload.ids)), f"an upload stored in part: {present}"
        if upload.status is not None and upload.status // 100 == 2:
            acked += 1
            assert present == upload.ids, f"acknowledged ({upload.status}) but not stored"
            assert sorted(upload.answer["stored"]) == sorted(upload.ids), upload.answer
            for sent, task_id in zip(upload.body["trajectories"], upload.ids, strict=True):
                (got,) = stored[task_id]
                assert np.array_equal(got.times, np.array(sent["times"]))
                assert np.array_equal(got.positions, np.array(sent["positions"]))
        elif present:
            partial += 1  # written, but the answer did not reach the client: allowed
    return {"acknowledged": acked, "unacknowledged but stored": partial}


def test_kill_9_during_uploads_loses_nothing_acknowledged(
    served: Served, episodes: list[Any]
) -> None:
    rng = random.Random(SEED)
    every: list[Upload] = []
    totals = {"acknowledged": 0, "unacknowledged but stored": 0}
    for run in range(RUNS):
        proc, url = served.start()
        try:
            start_learn(url, served.headers)
            uploader = Uploader(url, served.headers, episodes, f"kill{run}")
            threads = uploader.start()
            # The first upload waits for the lazy imports and the learn job (one writer):
            # kill at a moment in the flow of uploads that follows.
            assert uploader.first_acked.wait(timeout=60), served.log.read_text()[-3000:]
            time.sleep(rng.uniform(0.0, 1.0))
        finally:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)
        uploader.stop.set()
        for t in threads:
            t.join(timeout=60)
            assert not t.is_alive()
        assert proc.returncode == -signal.SIGKILL
        every.extend(uploader.uploads)
        found = check_consistent(served, every)  # every run's uploads, not only this one's
        totals = found
    # The test must have seen uploads acknowledged, or it checked nothing.
    assert totals["acknowledged"] > 0, totals
    # A server started on what the last kill left answers and stores again.
    proc, url = served.start()
    try:
        after = Uploader(url, served.headers, episodes, "after")
        upload = after.payload()
        answer = httpx.post(f"{url}/v1/episodes", json=upload.body, headers=served.headers)
        assert answer.status_code // 100 == 2, answer.text
        upload.status, upload.answer = answer.status_code, answer.json()
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    check_consistent(served, [*every, upload])


def test_sigterm_during_uploads_exits_and_keeps_what_it_acknowledged(
    served: Served, episodes: list[Any]
) -> None:
    before = {p.name for p in served.store.iterdir()}
    proc, url = served.start()
    try:
        start_learn(url, served.headers)
        uploader = Uploader(url, served.headers, episodes, "term")
        threads = uploader.start()
        assert uploader.first_acked.wait(timeout=60), served.log.read_text()[-3000:]
        time.sleep(0.5)
        sent = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=TERM_EXIT_S)
        except subprocess.TimeoutExpired:
            pytest.fail(f"the server was still running {TERM_EXIT_S:g} s after SIGTERM")
        exited = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
    uploader.stop.set()
    for t in threads:
        t.join(timeout=60)
        assert not t.is_alive()
    # uvicorn shuts down, then raises the signal it caught again: -SIGTERM is its way out.
    assert proc.returncode in (0, -signal.SIGTERM), served.log.read_text()[-3000:]
    found = check_consistent(served, uploader.uploads)
    assert found["acknowledged"] > 0, found
    # Nothing half-written: beside what was there, only whole part files of the store.
    from robomem.io.store import list_parts

    parts = {p.name for p in list_parts(served.store)}
    left = {p.name for p in served.store.iterdir()} - before - parts
    assert left == set(), f"left in the store after a graceful shutdown: {sorted(left)}"
    assert exited < TERM_EXIT_S
