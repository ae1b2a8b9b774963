"""Learn jobs run in a child process: what it answers, and that it ends with the job."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from robomem.serve.jobs import JobRunner

LEARNER = [sys.executable, "-m", "robomem.serve.learner"]


def _wait(runner: JobRunner, job_id: str, seconds: float = 60.0) -> str:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        job = runner.get(job_id)
        assert job is not None
        if job.state in ("done", "failed"):
            return job.state
        time.sleep(0.05)
    raise AssertionError(f"job {job_id} still {job.state} after {seconds} s")


def test_an_unreadable_request_is_refused_with_status_2(tmp_path: Path) -> None:
    for given in ("not json", json.dumps({"kb": "x"}), json.dumps([1, 2])):
        done = subprocess.run(LEARNER, input=given, capture_output=True, text=True, timeout=60)
        assert done.returncode == 2, done
        assert "unreadable request" in done.stderr
        assert done.stdout == ""


def test_an_empty_store_is_a_failed_job_saying_why(tmp_path: Path) -> None:
    from robomem.io.store import write_episodes

    write_episodes(tmp_path / "episodes", [])
    runner = JobRunner(tmp_path / "motions.sqlite", tmp_path / "episodes")
    try:
        job = runner.submit({"task": None})
        assert _wait(runner, job.id) == "failed"
        assert "no episode to learn from" in (runner.get(job.id).error or "")  # type: ignore[union-attr]
    finally:
        runner.stop(timeout=5)


def test_the_learner_runs_at_a_lower_priority_and_its_prints_stay_off_the_answers(
    tmp_path: Path,
) -> None:
    from robomem.io.store import write_episodes
    from robomem.serve.learner import NICE

    write_episodes(tmp_path / "episodes", [])
    request = {"kb": str(tmp_path / "m.sqlite"), "store": str(tmp_path / "episodes"), "params": {}}
    probe = (
        "import os, sys; import robomem.serve.learner as l; "
        "l.run = lambda r, p: (print('noise'), {'nice': os.nice(0)})[1]; "
        "sys.exit(l.main())"
    )
    done = subprocess.run(
        [sys.executable, "-c", probe],
        input=json.dumps(request),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    lines = [json.loads(x) for x in done.stdout.splitlines()]
    assert lines == [{"result": {"nice": min(19, os.nice(0) + NICE)}}]
    assert "noise" in done.stderr


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the parent-death signal")
def test_the_learner_ends_when_its_parent_is_killed(tmp_path: Path) -> None:
    # A parent that starts the learner on a request that blocks (stdin left open), prints
    # the child's pid, and waits: killed with SIGKILL, its child must end too.
    parent_code = (
        "import subprocess, sys, time; "
        "c = subprocess.Popen([sys.executable, '-m', 'robomem.serve.learner'], "
        "stdin=subprocess.PIPE); print(c.pid, flush=True); time.sleep(120)"
    )
    parent = subprocess.Popen(
        [sys.executable, "-c", parent_code], stdout=subprocess.PIPE, text=True
    )
    assert parent.stdout is not None
    child = int(parent.stdout.readline())
    parent.stdout.close()
    time.sleep(1.0)  # the child is past its prctl
    parent.kill()
    parent.wait(timeout=10)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        try:
            os.kill(child, 0)
        except ProcessLookupError:
            return
        stat = Path(f"/proc/{child}/stat")  # a zombie until init reaps it
        if not stat.exists() or stat.read_text().split()[2] in ("Z", "X"):
            return
        time.sleep(0.1)
    os.kill(child, 9)
    raise AssertionError("the learner outlived its parent by 10 s")
