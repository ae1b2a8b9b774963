"""The main job on the bundled simulated experiments, as `make demo` runs it.

ingest → learn (cluster, average, store in the motion KB) → recall for new grasp tasks →
outcomes (motion clusters with their success rates, a success model) → predict → where
(where the cup is likely to be) → report, each stage the ``robomem`` command itself (run in
this process, so that Python starts once), each timed. Outputs go to ``demo-output/``
(git-ignored):

- ``episodes/``: the episode store (the GRASP trajectories of ``panda_hand`` in
  ``panda_link0`` of the four experiments in ``examples/data/sim/``: open table, clutter,
  shelf, and the household, where someone else moves the objects between episodes);
- ``motions.sqlite``: the motion KB, learned anew from the succeeded episodes;
- ``recall-N.json``: what ``robomem recall --json`` answered for each new task;
- ``success-model.json``: the decision tree ``robomem outcomes`` trained (JSON);
- ``timings.json``: the seconds of each stage before the report;
- ``report/``: ``index.html`` (open it in a browser; it needs no network), the same
  figures as PNG files, and ``report.json``.

The new tasks: every episode starts at the arm's home pose; the made-up goals
(:data:`NEW_GOALS`) are grasp points for objects put where none of the bundled episodes
put one. The report also recalls for the start and end of each held-out episode that
moved (the failed ones: learn learns from the succeeded), and compares the adapted
motion with what the robot did. Recall uses ``--eps-delta 0.15``: the bundled
stereotypes cover Δ = 0.43 and 0.46 m, the new and held-out tasks 0.41 to 0.59 m.
"""

from __future__ import annotations

import argparse
import io
import json
import shlex
import sys
import time
from collections.abc import Sequence
from contextlib import redirect_stdout
from pathlib import Path

import numpy as np

from robomem.cli import app
from robomem.kb import MotionKB

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "examples" / "data" / "sim"
EXPERIMENTS = ("experiment-open", "experiment-cluttered", "experiment-shelf", "household-open")
HOUSEHOLD = DATA / "household-open"
KEY = ("--task", "GRASP", "--frame", "panda_hand")
EPS_DELTA = 0.15
NEW_GOALS = ((0.45, -0.15, 0.20), (0.55, 0.10, 0.18), (0.62, 0.30, 0.24))
"""Grasp points (m, in panda_link0) of made-up new object positions on the table."""


def robomem(*args: object, stdout: Path | None = None) -> None:
    """Run one ``robomem`` command in this process; stop the demo if it fails."""
    argv = [str(a) for a in args]
    print(f"\n$ robomem {shlex.join(argv)}", flush=True)
    if stdout is None:
        code = app(argv, standalone_mode=False)
    else:
        buffer = io.StringIO()
        with redirect_stdout(buffer):
            code = app(argv, standalone_mode=False)
        stdout.write_text(buffer.getvalue(), encoding="utf-8")
    if code not in (None, 0):
        sys.exit(f"robomem {argv[0]} failed (exit status {code})")


def main(argv: Sequence[str] | None = None) -> None:
    """Run the demo (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--output", type=Path, default=ROOT / "demo-output")
    args = parser.parse_args(argv)
    out: Path = args.output
    out.mkdir(parents=True, exist_ok=True)
    episodes, kb, report = out / "episodes", out / "motions.sqlite", out / "report"
    for stale in (kb, kb.with_name(kb.name + "-wal"), kb.with_name(kb.name + "-shm")):
        stale.unlink(missing_ok=True)  # learn adds to a KB: start it afresh
    t_all = time.perf_counter()
    timings: dict[str, float] = {}

    robomem("tasks", DATA / "experiment-open" / "task_log.owl", "--context", "GRASP")

    t0 = time.perf_counter()
    robomem(
        "ingest",
        *(DATA / name for name in EXPERIMENTS),
        "--task",
        "GRASP",
        "--frame",
        "panda_hand",
        "--reference",
        "panda_link0",
        "-o",
        episodes,
        "--mode",
        "overwrite",
    )
    timings[f"ingest (robomem ingest, {len(EXPERIMENTS)} experiments)"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    robomem("learn", episodes, "--kb", kb, "--task", "GRASP")
    timings["learn: cluster, average, store (robomem learn)"] = time.perf_counter() - t0

    with MotionKB(kb, readonly=True) as motions:
        home = np.mean([m.start for m in motions.list()], axis=0)
    t0 = time.perf_counter()
    tasks = []
    for n, goal in enumerate(NEW_GOALS, 1):
        answer = out / f"recall-{n}.json"
        start = [f"{round(float(v), 4) + 0.0:.4f}" for v in home]
        robomem(
            "recall", "--kb", kb, *KEY, "--start", *start, "--goal", *goal,
            "--eps-delta", EPS_DELTA, "--json", stdout=answer,
        )  # fmt: skip
        found = json.loads(answer.read_text(encoding="utf-8"))["candidates"]
        best = f"motion {found[0]['id']} (score {found[0]['score']:.3f} m)" if found else "none"
        print(f"{len(found)} candidates, best {best}; written to {answer}")
        tasks.append(" ".join([*start, *(str(v) for v in goal)]))
    timings[f"recall (robomem recall, {len(tasks)} new tasks)"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    model = out / "success-model.json"
    robomem("outcomes", episodes, "--task", "GRASP", "-o", model)
    timings["outcomes: motion clusters, success model (robomem outcomes)"] = (
        time.perf_counter() - t0
    )
    robomem(
        "predict", "--model", model, "--object-distance", 0.55, "--object-angle", 15,
        "--object-height", 0.05, "--object-kind", "Cup",
        "--start", " ".join(f"{v:.4f}" for v in home),
    )  # fmt: skip
    t0 = time.perf_counter()
    robomem("where", "cup", "--memories", HOUSEHOLD)
    timings["where is the cup (robomem where)"] = time.perf_counter() - t0
    (out / "timings.json").write_text(json.dumps(timings, indent=1) + "\n", encoding="utf-8")

    recall_options = [option for task in tasks for option in ("--recall-task", task)]
    robomem(
        "report", episodes, "--kb", kb, "-o", report, *recall_options,
        "--eps-delta", EPS_DELTA, "--timings", out / "timings.json", "--memories", HOUSEHOLD,
        "--title", "robomem demo: GRASP on the bundled simulated experiments",
    )  # fmt: skip
    total = time.perf_counter() - t_all
    print(f"\nthe demo took {total:.1f} s (ingest to report, after set-up)")
    print(f"report: {report / 'index.html'}  (open it in a browser; PNG files beside it)")


if __name__ == "__main__":
    main()
