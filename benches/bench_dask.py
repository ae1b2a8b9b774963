"""The ε-graph on Dask distributed workers against the local run (issue 21).

``robomem.distributed.dtw_neighbors`` on a ``LocalCluster`` of 1 and of 2 worker
processes (one thread each, loopback), against ``robomem.metrics.dtw_neighbors`` on one
thread, the same series in the same run: random walks in 3-D of lengths 100–300 as
``bench_dtw.py`` makes them (``--series``, default 10,000; ``--quick`` 1,000), ``eps``
the 5th percentile of 2,000 sampled pairs' DTW. Each is timed from the call to the
graph (the series' scatter to the workers included; the cluster's start not), the best
of ``--runs``.
The graphs must be equal bit for bit. The workers start without the
``MALLOC_TRIM_THRESHOLD_`` that Dask's nannies set (``--keep-trim`` keeps it): with it,
glibc maps and unmaps the ε-graph's per-row buffers at every row (docs/development.md).

Targets: the overhead of going through Dask with 1 worker ≤ 10 % of the local run
(``t_1 / t_local − 1``), and the parallel efficiency on 2 workers ≥ 0.85
(``t_1 / (2 · t_2)``). The exit status is 1 when one is missed or the graphs differ.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from _common import machine
from bench_dtw import random_walks

TARGET_OVERHEAD = 0.10
TARGET_EFFICIENCY = 0.85
SAMPLE_PAIRS = 2_000
PERCENTILE = 5.0


def best_of(runs: int, work: Callable[[], Any]) -> tuple[float, Any]:
    best, out = float("inf"), None
    for _ in range(runs):
        t0 = time.perf_counter()
        out = work()
        best = min(best, time.perf_counter() - t0)
    return best, out


def same(a: Any, b: Any) -> bool:
    return bool(
        np.array_equal(a.indptr, b.indptr)
        and np.array_equal(a.indices, b.indices)
        and a.data.tobytes() == b.data.tobytes()
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--series", type=int, help="random walks (10,000; --quick 1,000)")
    parser.add_argument("--quick", action="store_true", help="1,000 series")
    parser.add_argument("--runs", type=int, default=1, help="timings of each, the best kept")
    parser.add_argument(
        "--keep-trim",
        action="store_true",
        help="start the workers with Dask's MALLOC_TRIM_THRESHOLD_ (removed by default)",
    )
    args = parser.parse_args(argv)
    from distributed import Client, LocalCluster

    from robomem import distributed, metrics

    for key, value in machine().items():
        print(f"{key}: {value}")
    series = random_walks(1, args.series or (1_000 if args.quick else 10_000), 100, 300)
    rng = np.random.default_rng(2)
    first = rng.integers(0, len(series), SAMPLE_PAIRS)
    second = (first + rng.integers(1, len(series), SAMPLE_PAIRS)) % len(series)
    eps = float(
        np.percentile(
            [metrics.dtw(series[i], series[j]) for i, j in zip(first, second, strict=True)],
            PERCENTILE,
        )
    )
    print(
        f"ε-graph of {len(series):,} random walks (3-D, lengths 100–300), eps {eps:.4g}, "
        f"best of {args.runs}"
    )
    t_local, here = best_of(args.runs, lambda: metrics.dtw_neighbors(series, eps, n_jobs=1))
    print(f"local, 1 thread             {t_local:9.2f} s   edges {here.nnz:,}")
    times, ok = {}, True
    import dask

    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ"))
    if not args.keep_trim:
        environ.pop("MALLOC_TRIM_THRESHOLD_", None)
    print("worker environment:", environ)
    for workers in (1, 2):
        with (
            dask.config.set({"distributed.nanny.pre-spawn-environ": environ}),
            LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
                silence_logs=40,
            ) as cluster,
            Client(cluster) as client,
        ):
            t, there = best_of(
                args.runs, lambda c=client: distributed.dtw_neighbors(series, eps, client=c)
            )
        times[workers] = t
        equal = same(here, there)
        ok &= equal
        print(
            f"Dask, {workers} worker{'s' if workers > 1 else ' '} (1 thread) {t:9.2f} s   "
            f"{'the same graph' if equal else 'A DIFFERENT GRAPH'}"
        )
    overhead = times[1] / t_local - 1.0
    efficiency = times[1] / (2.0 * times[2])
    print(f"overhead of Dask at 1 worker: {100 * overhead:+.1f} % (target ≤ +10 %)")
    print(f"parallel efficiency at 2 workers: {efficiency:.3f} (target ≥ 0.85)")
    ok &= overhead <= TARGET_OVERHEAD and efficiency >= TARGET_EFFICIENCY
    print("targets met" if ok else "a target was missed")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
