"""Learn jobs of ``robomem serve``: one writer at a time, their states and results.

A job is queued, then run by the one job thread (so two learns never write the KB at
once), then ``done`` with what :func:`robomem.learn.learn` reports, or ``failed`` with the
error's message. The learn itself runs in a child process at a lower priority
(:mod:`robomem.serve.learner`): its clustering and averaging then never hold the
server's GIL, and recalls are answered meanwhile from the server's own read
connections (the KB is in WAL mode). Each stored motion is committed on its own (as
``robomem learn`` does), so a server killed during a learn keeps every motion it
stored, and the child ends with the server. Jobs live in memory: a restarted server
knows none of the jobs before it; the newest :attr:`JobRunner.KEEP` finished jobs are
kept.
"""

from __future__ import annotations

import json
import queue
import subprocess
import sys
import tempfile
import threading
import uuid
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from robomem.errors import RobomemError, UsageError

__all__ = ["Job", "JobRunner", "learn_result"]

State = Literal["queued", "running", "done", "failed"]


@dataclass
class Job:
    """One learn job."""

    id: str
    params: dict[str, Any]
    state: State = "queued"
    result: dict[str, Any] | None = None
    error: str | None = None
    stored: list[int] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        """The job as ``GET /v1/jobs/{id}`` answers."""
        out: dict[str, Any] = {"job": self.id, "state": self.state}
        if self.result is not None:
            out["result"] = self.result
        if self.error is not None:
            out["error"] = self.error
        return out


def learn_result(report: Any, total: int) -> dict[str, Any]:
    """What a learn reports, as JSON: per group, the ids stored, what was left out."""
    return {
        "stored": list(report.stored),
        "groups": [
            {
                "task": g.task,
                "frame": g.frame,
                "reference": g.reference,
                "episodes": g.episodes,
                "clusters": g.clusters,
                "noise": g.noise,
                "singles": g.singles,
                "stored": list(g.stored),
                "skipped": g.skipped,
                "min_cluster_size": g.min_cluster_size,
            }
            for g in report.groups
        ],
        "ignored": dict(report.ignored),
        "motions": total,
    }


class JobRunner:
    """Runs learn jobs one at a time, each in a child process (robomem.serve.learner).

    Parameters
    ----------
    kb, store : Path
        The motion KB written and the episode store read.
    """

    KEEP = 1000

    def __init__(self, kb: Path, store: Path) -> None:
        self.kb = kb
        self.store = store
        self._jobs: OrderedDict[str, Job] = OrderedDict()
        self._lock = threading.Lock()
        self._queue: queue.Queue[Job | None] = queue.Queue()
        self._child: subprocess.Popen[str] | None = None
        self._thread = threading.Thread(target=self._work, name="robomem-learn", daemon=True)
        self._thread.start()

    def submit(self, params: dict[str, Any]) -> Job:
        """Queue a learn with :func:`robomem.learn.learn`'s keyword arguments."""
        job = Job(id=uuid.uuid4().hex, params=dict(params))
        with self._lock:
            self._jobs[job.id] = job
            done = [k for k, j in self._jobs.items() if j.state in ("done", "failed")]
            for k in done[: max(0, len(done) - self.KEEP)]:
                del self._jobs[k]
        self._queue.put(job)
        return job

    def get(self, job_id: str) -> Job | None:
        """The job, or None when there is none of this id."""
        with self._lock:
            return self._jobs.get(job_id)

    def stop(self, timeout: float | None = None) -> None:
        """Run no more jobs; wait up to ``timeout`` seconds for the running one, then
        end its process (what it stored so far stays stored)."""
        self._queue.put(None)
        self._thread.join(timeout)
        with self._lock:
            child = self._child
        if child is not None and child.poll() is None:
            child.terminate()

    def _work(self) -> None:
        while (job := self._queue.get()) is not None:
            job.state = "running"
            try:
                job.result = self._learn(job)
                job.state = "done"
            except RobomemError as exc:
                job.error, job.state = str(exc), "failed"
            except Exception as exc:  # a bug: the job says so; the runner goes on
                job.error, job.state = f"internal error: {type(exc).__name__}: {exc}", "failed"

    def _learn(self, job: Job) -> dict[str, Any]:
        request = {"kb": str(self.kb), "store": str(self.store), "params": job.params}
        with tempfile.TemporaryFile("w+") as errors_file:  # not a pipe: never fills up
            child = subprocess.Popen(  # an argument list: nothing reaches a shell
                [sys.executable, "-m", "robomem.serve.learner"],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=errors_file,
                text=True,
            )
            with self._lock:
                self._child = child
            try:
                result, error = self._follow(child, job, request)
            finally:  # on an error too: no child or pipe is left behind
                if child.poll() is None:
                    child.kill()
                child.wait()
                if child.stdout is not None:
                    child.stdout.close()
                with self._lock:
                    self._child = None
            errors_file.seek(0)
            errors = errors_file.read()
        if error is not None:
            raise UsageError(error)
        if result is None:
            last = errors.strip().splitlines()[-1:] or ["(nothing on its stderr)"]
            raise RobomemError(
                f"the learn process ended with exit status {child.returncode} before its "
                f"result: {last[0]}"
            )
        return result

    @staticmethod
    def _follow(
        child: subprocess.Popen[str], job: Job, request: dict[str, Any]
    ) -> tuple[dict[str, Any] | None, str | None]:
        """Send the request; read the child's lines to its end: (result, error)."""
        assert child.stdin is not None and child.stdout is not None
        child.stdin.write(json.dumps(request))
        child.stdin.close()
        result: dict[str, Any] | None = None
        error: str | None = None
        for line in child.stdout:
            said = json.loads(line)
            if "stored" in said:
                job.stored.append(int(said["stored"]))
            elif "result" in said:
                result = said["result"]
            elif "error" in said:
                error = str(said["error"])
        return result, error
