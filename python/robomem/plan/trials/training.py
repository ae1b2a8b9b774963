"""What the robot of a trial remembers: simulated grasps, their reaches learned, one KB a
scene kind."""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from robomem.plan.trials.settings import KEY


def train(
    folder: Path,
    episodes: int,
    scenes: Sequence[str] = ("open", "cluttered", "shelf"),
    *,
    seed: int = 0,
    p_drop: float = 0.04,
    min_cluster_size: int = 2,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Simulate, ingest and learn, one KB a scene kind; return the KBs and what happened.

    Per scene kind: ``episodes`` GRASP episodes simulated into ``folder / kind``
    (``simulate(…, seed=seed, per_experiment=10)``, every strategy slipping at
    ``p_drop``), ingested as ``robomem ingest`` does, each succeeded GRASP up to the end
    of its first arm movement (the reach from home to the pre-grasp pose), and learned
    into ``folder / f"motions-{kind}.sqlite"`` (HDBSCAN with ``min_cluster_size``, its
    clusters only). A ``folder`` trained before (its ``training.json``) is reused."""
    from robomem.extract import extract_trajectories
    from robomem.io.knowrob import read_tasks
    from robomem.io.motion import load_buffer
    from robomem.io.store import write_episodes
    from robomem.kb import MotionKB
    from robomem.learn import learn
    from robomem.sim.episode import STRATEGIES, EpisodeConfig
    from robomem.sim.experiment import simulate

    saved = folder / "training.json"
    if saved.exists():
        kept: dict[str, Any] = json.loads(saved.read_text())
        return {k: MotionKB(folder / f"motions-{k}.sqlite") for k in kept["scenes"]}, kept
    info: dict[str, Any] = {"scenes": {}}
    kbs = {}
    begin = time.perf_counter()
    for kind in scenes:
        simulate(
            folder / kind,
            episodes=episodes,
            scene=kind,
            seed=seed,
            per_experiment=10,
            bags=False,
            config=EpisodeConfig(p_drop=dict.fromkeys(STRATEGIES, p_drop)),
        )
        trajectories = []
        for exp in sorted((folder / kind).glob("experiment-*")):
            log = read_tasks(exp / "task_log.owl")
            ids = log.by_id()
            reaches = []
            for grasp in log.select(context="GRASP", outcome="succeeded"):
                moves = [
                    ids[s] for s in grasp.subtasks if ids[s].context == "WITH-FAILURE-HANDLING"
                ]
                reaches.append(replace(grasp, end=moves[0].end))
            buffer, _ = load_buffer(sorted(exp.glob("tf.json*")))
            found = extract_trajectories(
                reaches,
                buffer,
                frame=KEY["frame"],
                reference=KEY["reference"],
                sources=[str(exp / "tf.json.gz")],
            )
            trajectories += found.trajectories
        write_episodes(folder / f"episodes-{kind}", trajectories)
        kb = MotionKB(folder / f"motions-{kind}.sqlite")
        report = learn(
            folder / f"episodes-{kind}",
            kb,
            task="GRASP",
            frame=KEY["frame"],
            reference=KEY["reference"],
            min_cluster_size=min_cluster_size,
            # The settings docs/benchmarks.md's figures were measured with: HDBSCAN's
            # clusters only (storing its noise as one-member motions made planning slower).
            tolerance=0.0,
            noise="drop",
        )
        kbs[kind] = kb
        info["scenes"][kind] = {
            "episodes": len(trajectories),
            "stored": len(report.stored),
            "noise": sum(g.noise for g in report.groups),
        }
    info["seconds"] = time.perf_counter() - begin
    saved.write_text(json.dumps(info))
    return kbs, info
