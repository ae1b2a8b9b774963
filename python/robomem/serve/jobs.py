"""Learn jobs of ``robomem serve``: one writer thread, their states and results.

A job is queued, then run by the one writer thread (so two learns never write the KB at
once), then ``done`` with what :func:`robomem.kb.learn` reports, or ``failed`` with the
error's message. Each stored motion is committed on its own (as ``robomem learn``
does), so a server killed during a learn keeps every motion it stored; recall goes on
meanwhile from its own read connections (the KB is in WAL mode). Jobs live in memory:
a restarted server knows none of the jobs before it; the newest
:attr:`JobRunner.KEEP` finished jobs are kept.
"""

from __future__ import annotations

import queue
import threading
import uuid
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from robomem.errors import RobomemError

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
    """Runs learn jobs one at a time on a thread of its own.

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
        self._thread = threading.Thread(target=self._work, name="robomem-learn", daemon=True)
        self._thread.start()

    def submit(self, params: dict[str, Any]) -> Job:
        """Queue a learn with :func:`robomem.kb.learn`'s keyword arguments."""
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
        """Run no more jobs; wait up to ``timeout`` seconds for the running one."""
        self._queue.put(None)
        self._thread.join(timeout)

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
        from robomem.errors import UsageError
        from robomem.kb import MotionKB, learn

        with MotionKB(self.kb) as kb:
            report = learn(
                self.store, kb, on_stored=lambda m, *_: job.stored.append(m.id), **job.params
            )
            total = len(kb)
        if not report.groups:
            left = ", ".join(f"{n} {why}" for why, n in sorted(report.ignored.items()))
            raise UsageError(
                "the episode store has no episode to learn from"
                + (f" (left out: {left})" if left else "")
            )
        return learn_result(report, total)
