"""Regenerate the bundled simulated experiments in ``examples/data/sim``.

Run from the repository root, with the ``sim`` extra installed:
``python examples/make_sim_data.py``. One experiment per scene kind, each of
:data:`EPISODES` GRASP episodes of a Franka Panda (see :mod:`robomem.sim`). The motion is
kept as tf.json only (no bags) to keep the folder small; ``robomem simulate`` writes the
bags too.
"""

from __future__ import annotations

import collections
from pathlib import Path

from robomem.sim.experiment import simulate_experiment

#: The parameters of the bundled folder: scene kind → seed.
SCENES = {"open": 21, "cluttered": 21, "shelf": 24}
EPISODES = 8
OUT_DIR = Path(__file__).resolve().parent / "data" / "sim"


def main() -> None:
    """Write the bundled experiments and print what they hold."""
    for k, (scene, seed) in enumerate(SCENES.items()):
        folder = OUT_DIR / f"experiment-{scene}"
        result = simulate_experiment(
            folder,
            scene=scene,
            episodes=EPISODES,
            seed=seed,
            start_s=1_767_225_600 + 3600 * k,
            bags=False,
        )
        counts = collections.Counter(
            (ep.strategy, "succeeded" if ep.succeeded else ep.failure) for ep in result.episodes
        )
        size = sum(p.stat().st_size for p in folder.iterdir() if p.is_file())
        print(f"{folder}: {size / 1e6:.2f} MB")
        for (strategy, outcome), n in sorted(counts.items()):
            print(f"  {strategy:<7} {outcome:<28} {n}")


if __name__ == "__main__":
    main()
