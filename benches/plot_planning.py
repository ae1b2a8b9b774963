"""The README's plot of the planning benchmark, from ``bench_planning.py --json FILE``.

``python benches/plot_planning.py FILE [-o docs/img/planning.png]``: for each scene, the
fraction of the problems each method had solved (an executable, collision-free path the
referee accepted) against the time spent, log scale; a failure never counts as solved.
The top row is the time to a path (planning alone); the bottom row, where the bench
post-processed the paths (its default), the time to the task done: planning, the shared
post-processing and the execution of the timed trajectory.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

NAMES = {
    "rrt": "OMPL RRTConnect, from scratch",
    "prm": "OMPL PRM, roadmap reused",
    "robomem": "robomem: recall, adapt, check",
}
COLOURS = {"rrt": "#7f7f7f", "prm": "#1f77b4", "robomem": "#d62728"}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", type=Path, help="the JSON file bench_planning.py wrote")
    parser.add_argument("-o", "--output", type=Path, default=Path("docs/img/planning.png"))
    args = parser.parse_args(argv)
    data = json.loads(args.results.read_text())
    scenes = list(data)
    done = all(
        "duration" in r
        for scene in scenes
        for rs in data[scene]["runs"].values()
        for r in rs
        if not r["verdict"]
    )
    rows = 2 if done else 1
    fig, axes = plt.subplots(
        rows, len(scenes), figsize=(4.2 * len(scenes), 3.4 * rows), sharey=True, squeeze=False
    )
    for col, scene in enumerate(scenes):
        runs = data[scene]["runs"]
        for row in range(rows):
            ax = axes[row, col]
            for method, name in NAMES.items():
                if method not in runs:
                    continue
                results = runs[method]
                if row == 0:
                    times = [1000.0 * r["seconds"] for r in results if not r["verdict"]]  # ms
                else:
                    times = [
                        r["seconds"] + r["post_seconds"] + r["duration"]
                        for r in results
                        if not r["verdict"]
                    ]
                solved = np.sort(times)
                fraction = np.arange(1, solved.size + 1) / len(results)
                ax.step(solved, fraction, where="post", color=COLOURS[method], label=name, lw=2)
            if row == 0:
                ax.set_xscale("log")
                ax.set_title(scene.replace("open", "open table"))
            ax.set_xlabel(
                "time to a collision-free path (ms)"
                if row == 0
                else "task done: plan + post-process + execute (s)"
            )
            ax.grid(True, which="both", alpha=0.3)
            ax.set_ylim(0, 1.02)
            if col == 0:
                ax.set_ylabel("problems solved" if row == 0 else "tasks done")
    axes[0, 0].legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    args.output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.output, dpi=110)
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
