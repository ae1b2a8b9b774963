"""Many experiments in parallel, one a process: a simulation of any number of episodes as
experiments of a few each, its household's timeline sliced among them, and the
simulation's summary ``truth.json``.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import queue
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from robomem.errors import UsageError
from robomem.io.writers import write_truth
from robomem.sim.episode import EpisodeConfig
from robomem.sim.experiment.single import EPOCH_S, _timeline_for, simulate_experiment
from robomem.sim.household import Timeline
from robomem.sim.scenes import SCENE_KINDS

__all__ = ["simulate"]


# --- many experiments in parallel ----------------------------------------------------------


@dataclass(frozen=True)
class _Job:
    """One experiment of a simulation, as a worker process gets it (picklable)."""

    folder: str
    scene: str
    episodes: int
    seed: int
    start_s: int
    bags: bool
    noise: float
    jitter_ms: int
    config: EpisodeConfig | None
    timeline: Timeline | None


#: In a worker process: where it reports each finished episode (see :func:`simulate`).
_EPISODES_DONE: Any = None


def _report_to(queue: Any) -> None:
    """A worker process's initializer: report finished episodes to ``queue``."""
    global _EPISODES_DONE
    _EPISODES_DONE = queue


def _run_one(
    job: _Job, on_episode: Callable[[int], None] | None = None
) -> tuple[str, int, dict[str, int]]:
    if on_episode is None and _EPISODES_DONE is not None:
        sink = _EPISODES_DONE

        def on_episode(_: int) -> None:
            sink.put(1)

    result = simulate_experiment(
        job.folder,
        scene=job.scene,
        episodes=job.episodes,
        seed=job.seed,
        start_s=job.start_s,
        config=job.config,
        bags=job.bags,
        noise=job.noise,
        jitter_ms=job.jitter_ms,
        household=job.timeline if job.timeline is not None else False,
        on_episode=on_episode,
    )
    counts: dict[str, int] = {}
    for ep in result.episodes:
        key = f"{ep.strategy}/{'succeeded' if ep.succeeded else ep.failure}"
        counts[key] = counts.get(key, 0) + 1
    return job.folder, len(result.episodes), counts


def simulate(
    out: str | os.PathLike[str],
    *,
    episodes: int,
    scene: str = "open",
    seed: int = 0,
    per_experiment: int = 10,
    workers: int | None = None,
    bags: bool = True,
    noise: float = 0.0,
    jitter_ms: int = 0,
    household: bool = False,
    config: EpisodeConfig | None = None,
    progress: Callable[[int], None] | None = None,
) -> list[tuple[str, int, dict[str, int]]]:
    """Simulate ``episodes`` episodes as experiments of ``per_experiment`` each, in parallel.

    Experiment ``k`` is written to ``out/experiment-<k>`` with seed
    ``SeedSequence(seed).spawn`` ``k``, so the result does not depend on ``workers``.
    ``progress`` is called with 1 as each episode is simulated (from worker processes
    too: they report through a queue);
    ``noise``, ``jitter_ms`` and ``config`` are as in :func:`simulate_experiment`.

    With ``household`` (the ``"open"`` scene only) the household's timeline for all
    ``episodes`` is drawn from ``seed`` first (:func:`~robomem.sim.household.make_timeline`)
    and experiment ``k`` gets its slice, so it continues where experiment ``k - 1`` left
    off; the objects keep their identities across experiments.

    Returns
    -------
    list of (folder, episodes, counts)
        ``counts`` maps ``strategy/outcome`` to a number of episodes.

    Raises
    ------
    UsageError
        Fewer than one episode or per experiment, or a household in another scene.
    """
    if episodes < 1 or per_experiment < 1:
        raise UsageError("episodes and per_experiment must be at least 1")
    if scene not in SCENE_KINDS:
        raise UsageError(f"scene must be one of {', '.join(SCENE_KINDS)}, got {scene!r}")
    timeline = _timeline_for(household, scene, episodes, seed)
    root = Path(out)
    n_exp = math.ceil(episodes / per_experiment)
    seeds = [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(n_exp)]
    jobs = []
    for k in range(n_exp):
        first = k * per_experiment
        count = min(per_experiment, episodes - first)
        jobs.append(
            _Job(
                str(root / f"experiment-{k:03d}"),
                scene,
                count,
                seeds[k],
                EPOCH_S + 3600 * k,
                bags,
                noise,
                jitter_ms,
                config,
                timeline.slice(first, first + count) if timeline is not None else None,
            )
        )
    workers = workers or os.cpu_count() or 1
    results: list[tuple[str, int, dict[str, int]]] = []
    if workers == 1 or n_exp == 1:
        tick = (lambda _: progress(1)) if progress else None
        results = [_run_one(job, tick) for job in jobs]
    else:
        results = _run_parallel(jobs, min(workers, n_exp), progress)
    _write_summary(root, scene, seed, [Path(folder) for folder, _, _ in results], timeline)
    return results


def _run_parallel(
    jobs: Sequence[_Job], workers: int, progress: Callable[[int], None] | None
) -> list[tuple[str, int, dict[str, int]]]:
    """The jobs in worker processes, in order; ``progress(1)`` for each episode done."""
    if progress is None:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            return list(pool.map(_run_one, jobs))
    context = multiprocessing.get_context()
    done = context.Queue()
    with ProcessPoolExecutor(
        max_workers=workers, mp_context=context, initializer=_report_to, initargs=(done,)
    ) as pool:
        futures = [pool.submit(_run_one, job) for job in jobs]
        told = 0
        while not all(f.done() for f in futures):
            try:
                progress(done.get(timeout=0.2))
                told += 1
            except queue.Empty:
                pass
        results = [f.result() for f in futures]
        # The last reports may still be on their way through the queue.
        while told < sum(n for _, n, _ in results):
            try:
                progress(done.get(timeout=5))
                told += 1
            except queue.Empty:
                break
    done.close()
    return results


def _write_summary(
    root: Path, scene: str, seed: int, folders: Sequence[Path], timeline: Timeline | None
) -> None:
    """``truth.json`` of a whole simulation: every episode, without the motion records."""
    experiments = []
    for folder in folders:
        truth = json.loads((folder / "truth.json").read_text())
        episodes = [{k: v for k, v in ep.items() if k != "record"} for ep in truth["episodes"]]
        experiments.append({"folder": folder.name, "seed": truth["seed"], "episodes": episodes})
    summary: dict[str, Any] = {"scene": scene, "seed": seed, "experiments": experiments}
    if timeline is not None:
        summary.update(timeline.to_dict())
    write_truth(root / "truth.json", summary)
