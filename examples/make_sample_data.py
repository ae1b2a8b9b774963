"""Regenerate the bundled sample experiment in ``examples/data/pr2-grasp``.

Run from the repository root: ``python examples/make_sample_data.py``. The output is
byte-identical for the parameters below; ``tests/test_samples.py`` checks that the
bundled folder is what they produce.
"""

from __future__ import annotations

from pathlib import Path

from robomem.samples import generate_experiment

#: The parameters of the bundled folder.
N_GRASPS = 9
SEED = 0
OUT_DIR = Path(__file__).resolve().parent / "data" / "pr2-grasp"


def main() -> None:
    """Write the bundled experiment and print what it holds."""
    truth = generate_experiment(OUT_DIR, n_grasps=N_GRASPS, seed=SEED)
    for name in truth.files:
        print(f"{OUT_DIR / name}: {(OUT_DIR / name).stat().st_size} bytes")
    for task in truth.grasps:
        outcome = "succeeded" if task.succeeded else "failed"
        print(f"{task.id}  {task.approach:<5}  {outcome:<9}  {', '.join(task.failures)}")


if __name__ == "__main__":
    main()
