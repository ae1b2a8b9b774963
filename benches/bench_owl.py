"""Parse the pick-and-place CRAM log with robomem and with rdflib, and print the ratio.

Run ``python benches/bench_owl.py``. The log lives outside the repository, in the
project root's sibling ``shared/data``; without it the bench says so and exits 0.
robomem's budget for this 1.1 MB file is 0.2 s.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

LOG = (
    Path(__file__).resolve().parents[1]
    / ".."
    / "shared"
    / "data"
    / "knowrob"
    / "pick-and-place"
    / "cram_log.owl"
)
BUDGET_S = 0.2


def best_of(repeats: int, run: Callable[[], object]) -> float:
    """Return the fastest of ``repeats`` wall-clock timings of ``run()``, in seconds."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return best


def main() -> int:
    if not LOG.is_file():
        print(f"skipped: the shared KnowRob log is not at {LOG.resolve()}")
        return 0

    from robomem.io.knowrob import read_tasks

    size_mb = LOG.stat().st_size / 1e6
    n_tasks = len(read_tasks(LOG).tasks)
    ours = best_of(7, lambda: read_tasks(LOG))
    verdict = "within" if ours <= BUDGET_S else "OVER"
    print(f"{LOG.name}: {size_mb:.2f} MB, {n_tasks} tasks")
    print(
        f"robomem read_tasks : {ours * 1e3:8.1f} ms  ({verdict} the {BUDGET_S * 1e3:.0f} ms budget)"
    )

    try:
        import rdflib
    except ImportError:
        print("rdflib is not installed (a dev dependency): no comparison")
        return 0 if ours <= BUDGET_S else 1

    def parse_rdflib() -> None:
        rdflib.Graph().parse(str(LOG), format="xml")

    n_triples = len(rdflib.Graph().parse(str(LOG), format="xml"))
    theirs = best_of(3, parse_rdflib)
    print(f"rdflib Graph.parse : {theirs * 1e3:8.1f} ms  ({n_triples} triples)")
    print(f"ratio rdflib / robomem: {theirs / ours:.1f}x")
    return 0 if ours <= BUDGET_S else 1


if __name__ == "__main__":
    sys.exit(main())
