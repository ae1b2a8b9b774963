"""Regenerate the bundled simulated experiments in ``examples/data/sim``.

Run from the repository root, with the ``sim`` extra installed:
``python examples/make_sim_data.py`` (``--output DIR`` writes elsewhere). One experiment
per scene kind, each of :data:`EPISODES` GRASP episodes of a Franka Panda (see
:mod:`robomem.sim`), and one household experiment (:data:`HOUSEHOLD`: the open scene,
the same objects throughout, moved between episodes by someone else and logged as
sightings; see :mod:`robomem.sim.household`). The household folder is not named
``experiment-*``, so that what globs the scene experiments leaves it out. The motion is
kept as tf.json only (no bags) to keep the folder small; ``robomem simulate`` writes the
bags too.
"""

from __future__ import annotations

import argparse
import collections
import time
from collections.abc import Sequence
from pathlib import Path

from robomem.sim.experiment import ExperimentResult, simulate_experiment

#: The parameters of the bundled folder: scene kind → seed.
SCENES = {"open": 21, "cluttered": 21, "shelf": 24}
EPISODES = 8
#: The household experiment: folder name, seed and episodes (20 keep it below 4 MB).
#: The seed was picked by looking at timelines alone (``make_timeline``, before any
#: episode ran) for one whose areas hold objects in the order of their weights and whose
#: arrangements each move to another area several times, so that the demo's sightings
#: map shows what the household is.
HOUSEHOLD = {"folder": "household-open", "seed": 22, "episodes": 20}
EPOCH_S = 1_767_225_600
OUT_DIR = Path(__file__).resolve().parent / "data" / "sim"


def _describe(result: ExperimentResult, seconds: float) -> None:
    folder = result.folder
    size = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
    print(f"{folder}: {size / 1e6:.2f} MB, {seconds:.1f} s")
    counts = collections.Counter(
        (ep.strategy, "succeeded" if ep.succeeded else ep.failure) for ep in result.episodes
    )
    for (strategy, outcome), n in sorted(counts.items(), key=str):
        print(f"  {strategy:<7} {outcome:<28} {n}")
    if result.timeline is None:
        return
    truth = result.truth
    sightings = sum(len(ep["sightings"]) for ep in truth["episodes"])
    moved = [m for m in truth["moves"] if m["from"] != m["to"]]
    print(
        f"  household: {sightings} sightings, {len(truth['moves'])} moves "
        f"({len(moved)} to another area)"
    )
    for area, n in sorted(truth["area_usage"].items(), key=lambda kv: -kv[1]):
        weight = next(a["weight"] for a in truth["household"]["areas"] if a["name"] == area)
        print(f"    {area:<13} weight {weight:.2f}  object-episodes {n}")


def main(argv: Sequence[str] | None = None) -> None:
    """Write the bundled experiments and print what they hold."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--output", type=Path, default=OUT_DIR, help="default: %(default)s")
    out: Path = parser.parse_args(argv).output
    for k, (scene, seed) in enumerate(SCENES.items()):
        t0 = time.perf_counter()
        result = simulate_experiment(
            out / f"experiment-{scene}",
            scene=scene,
            episodes=EPISODES,
            seed=seed,
            start_s=EPOCH_S + 3600 * k,
            bags=False,
        )
        _describe(result, time.perf_counter() - t0)
    t0 = time.perf_counter()
    result = simulate_experiment(
        out / str(HOUSEHOLD["folder"]),
        scene="open",
        episodes=int(HOUSEHOLD["episodes"]),
        seed=int(HOUSEHOLD["seed"]),
        start_s=EPOCH_S + 3600 * len(SCENES),
        bags=False,
        household=True,
    )
    _describe(result, time.perf_counter() - t0)


if __name__ == "__main__":
    main()
