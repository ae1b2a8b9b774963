"""The service answers what the library answers in process: recall, uploads, learn, plan."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from serving import EXPERIMENTS, FRAME, PANDA, REFERENCE, SHELF, Server, start_server

from robomem.client import Client, ServiceError

CLI = [sys.executable, "-c", "from robomem.cli import main; main()"]
GOALS = [
    ([0.31, 0.0, 0.49], [0.6, 0.25, 0.3]),
    ([0.31, 0.0, 0.59], [0.45, -0.15, 0.2]),
    ([0.3, 0.05, 0.5], [0.55, 0.1, 0.25]),
]


def client(server: Server, scope: str = "admin") -> Client:
    return Client(server.url, server.tokens[scope])


def test_recall_over_http_is_recall_in_process(server: Server) -> None:
    from robomem.kb import MotionKB
    from robomem.recall import recall

    memory = client(server, "read")
    with MotionKB(server.kb, readonly=True) as kb:
        for start, goal in GOALS:
            for rotate in (False, True):
                asked = {"task": "GRASP", "frame": FRAME, "rotate": rotate, "eps_delta": 0.2}
                here = recall(kb, start, goal, **asked)  # type: ignore[arg-type]
                there = memory.recall(start, goal, **asked)  # type: ignore[arg-type]
                assert [c["id"] for c in there["candidates"]] == [r.candidate.id for r in here]
                assert here, "the bundled KB recalls something for these goals"
                for mine, theirs in zip(here, there["candidates"], strict=True):
                    path = theirs["path"]
                    np.testing.assert_allclose(
                        path["positions"], mine.motion.positions, rtol=0, atol=1e-12
                    )
                    np.testing.assert_allclose(path["times"], mine.motion.times, atol=1e-12)
                    assert theirs["score"] == pytest.approx(mine.candidate.score, abs=1e-12)
    # The same as `robomem recall --json` prints.
    start, goal = GOALS[0]
    printed = subprocess.run(
        [
            *CLI,
            "recall",
            "--kb",
            str(server.kb),
            "--task",
            "GRASP",
            "--frame",
            FRAME,
            "--json",
            "--start",
            *map(str, start),
            "--goal",
            *map(str, goal),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    answer = memory.recall(start, goal, task="GRASP", frame=FRAME)
    assert answer == json.loads(printed.stdout)
    with pytest.raises(ServiceError) as err:
        memory.recall(start, goal, task="NO-SUCH-TASK", frame=FRAME)
    assert err.value.status == 404 and "GRASP" in err.value.detail


def test_the_kb_over_http(server: Server) -> None:
    from robomem.kb import MotionKB

    memory = client(server, "read")
    with MotionKB(server.kb, readonly=True) as kb:
        keys = kb.keys()
        summaries = kb.list()
        first = kb.get(summaries[0].id)
    assert {
        (k["task"], k["frame"], k["reference"], k["robot"]): k["motions"]
        for k in memory.keys()  # noqa: SIM118
    } == keys
    assert [m["id"] for m in memory.motions()] == [s.id for s in summaries]
    assert memory.motions(task="NONE") == []
    one = memory.motion(first.id)
    assert one["stereotype"]["positions"] == first.stereotype.positions.tolist()
    exported = server.folder / "exported.json"
    with MotionKB(server.kb, readonly=True) as kb:
        kb.export_json(exported)
    assert memory.export() == json.loads(exported.read_text())
    assert memory.version()["kb_schema"] == 3
    with pytest.raises(ServiceError) as err:
        memory.motion(10**9)
    assert err.value.status == 404


@pytest.fixture(scope="module")
def empty(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """A server with an empty KB and an empty store."""
    from robomem.kb import MotionKB

    folder = tmp_path_factory.mktemp("empty")
    kb = folder / "motions.sqlite"
    MotionKB(kb).close()
    running = start_server(folder, kb, folder / "episodes")
    yield running
    running.stop()


def _comparable(t: Any) -> tuple[Any, ...]:
    meta = {k: v for k, v in t.meta.items() if k != "sources"}
    q = None if t.orientations is None else t.orientations.tolist()
    return (t.frame, t.reference, t.times.tolist(), t.positions.tolist(), q, meta)


def test_an_upload_stores_what_ingest_stores(empty: Server, tmp_path: Path) -> None:
    from robomem.io.store import read_episodes

    experiment = EXPERIMENTS[1]
    ingested = tmp_path / "ingested"
    subprocess.run(
        [
            *CLI,
            "ingest",
            str(experiment),
            "--frame",
            FRAME,
            "--reference",
            REFERENCE,
            "--task",
            "GRASP",
            "-o",
            str(ingested),
        ],
        capture_output=True,
        check=True,
    )
    memory = client(empty, "write")
    answer = memory.upload_logs(
        experiment / "task_log.owl",
        [experiment / "tf.json.gz"],
        frame=FRAME,
        reference=REFERENCE,
        task="GRASP",
    )
    expected = read_episodes(ingested)
    stored = read_episodes(empty.store)
    assert [_comparable(t) for t in stored] == [_comparable(t) for t in expected]
    assert answer == {"stored": [t.meta["task_id"] for t in expected], "skipped": []}
    for t in stored:
        assert all(s.startswith("upload:sha256:") for s in t.meta["sources"])
    # The same upload again is the same episodes: skipped, said so.
    again = memory.upload_logs(
        experiment / "task_log.owl", [experiment / "tf.json.gz"], frame=FRAME,
        reference=REFERENCE, task="GRASP",
    )  # fmt: skip
    assert again["stored"] == []
    assert [s["id"] for s in again["skipped"]] == answer["stored"]
    assert {s["why"] for s in again["skipped"]} == {"already in the store"}
    assert len(read_episodes(empty.store)) == len(expected)
    assert not any(p.name.startswith(".upload-") for p in empty.store.iterdir())


def test_learn_is_a_job_and_recall_goes_on_meanwhile(empty: Server) -> None:
    from serving import sim_trajectories

    from robomem.kb import MotionKB

    memory = client(empty, "write")
    for experiment in EXPERIMENTS:
        memory.upload_logs(
            experiment / "task_log.owl", [experiment / "tf.json.gz"], frame=FRAME,
            reference=REFERENCE, task="GRASP",
        )  # fmt: skip
    memory.upload_trajectories(sim_trajectories()[:2])  # the same episodes, other sources
    with MotionKB(empty.kb, readonly=True) as kb:
        before = len(kb)
    job = memory.learn(task="GRASP")
    answers: list[int] = []
    errors: list[BaseException] = []
    done = threading.Event()

    def recalling() -> None:
        reader = client(empty, "read")
        while not done.is_set():
            try:
                reader.health()
                reader.keys()
                answers.append(1)
            except BaseException as exc:
                errors.append(exc)
                return

    thread = threading.Thread(target=recalling)
    thread.start()
    states = set()
    try:
        while True:
            state = memory.job(job)
            states.add(state["state"])
            if state["state"] in ("done", "failed"):
                break
    finally:
        done.set()
        thread.join(30)
    assert state["state"] == "done", state
    assert not errors and answers
    result = state["result"]
    with MotionKB(empty.kb, readonly=True) as kb:
        ids = [s.id for s in kb.list()]
    assert result["stored"] and len(ids) == before + len(result["stored"])
    assert set(result["stored"]) <= set(ids)
    assert result["motions"] == len(ids)
    # Recall now finds what learn stored.
    start, goal = GOALS[0]
    found = memory.recall(start, goal, task="GRASP", frame=FRAME)
    assert {c["id"] for c in found["candidates"]} <= set(result["stored"])
    assert memory.wait(job) == state
    with pytest.raises(ServiceError) as err:
        memory.job("no-such-job")
    assert err.value.status == 404


def test_plan_answers_with_a_robot_and_409_without(server: Server) -> None:
    pytest.importorskip("pybullet")
    start = [0, -0.785, 0, -2.356, 0, 1.571, 0.785]
    goal = [0.532, 0.064, 0.204, -0.3472, -0.8566, 0.0017, -0.3817]
    with pytest.raises(ServiceError) as err:
        client(server, "read").plan(start, goal)
    assert err.value.status == 409
    extra = ["--urdf", str(PANDA), "--base-link", "panda_link0", "--tip-link", "panda_hand"]
    planning = start_server(
        server.folder, server.kb, server.store, extra=[*extra, "--scene", str(SHELF)]
    )
    try:
        answer = client(planning, "read").plan(start, goal, fallback="none")
        printed = subprocess.run(
            [
                *CLI,
                "plan",
                "--kb",
                str(server.kb),
                "--urdf",
                str(PANDA),
                "--base-link",
                "panda_link0",
                "--tip-link",
                "panda_hand",
                "--scene",
                str(SHELF),
                "--fallback",
                "none",
                "--start-joints",
                " ".join(map(str, start)),
                "--goal",
                *map(str, goal),
                "--json",
            ],
            capture_output=True,
            text=True,
        )
        if printed.returncode == 0:
            expected = json.loads(printed.stdout)
            assert answer["source"] == expected["source"] and answer["path"] == expected["path"]
        else:
            assert answer["path"] is None
        assert answer["joints"] == [f"panda_joint{k}" for k in range(1, 8)]
        with pytest.raises(ServiceError) as err:
            client(planning, "read").plan(start[:3], goal)
        assert err.value.status == 422 and "7 joints" in err.value.detail
    finally:
        planning.stop()


def test_the_readme_client_example_runs_as_shown(tmp_path: Path) -> None:
    # The README's client block, its URL and token the only things replaced, run from the
    # repository's root against a server on an empty KB and store.
    import re

    from serving import ROOT

    text = (ROOT / "README.md").read_text(encoding="utf-8")
    (block,) = re.findall(r"```py\n(.*?)```", text, flags=re.S)
    assert 'Client("http://127.0.0.1:8765", token="rm_...")' in block
    running = start_server(tmp_path, tmp_path / "motions.sqlite", tmp_path / "episodes")
    try:
        code = block.replace("http://127.0.0.1:8765", running.url).replace(
            "rm_...", running.tokens["write"]
        )
        code += "\nprint(json.dumps([c['id'] for c in found['candidates']]))\n"
        done = subprocess.run(
            [sys.executable, "-c", "import json\n" + code],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert done.returncode == 0, done.stderr
        ids = json.loads(done.stdout.splitlines()[-1])
    finally:
        running.stop()
    from robomem.kb import MotionKB

    with MotionKB(tmp_path / "motions.sqlite", readonly=True) as kb:
        stored = {m.id for m in kb.list(task="GRASP")}
    assert ids and set(ids) <= stored
