"""Ingest and the ε-graph on Dask distributed workers against the local run (issue 21).

On a ``LocalCluster`` of 1 and of 2 worker processes (one thread each, loopback),
against the same work in this process, in the same run:

- **graph**: ``robomem.distributed.dtw_neighbors`` against
  ``robomem.shapes.metrics.dtw_neighbors`` on one thread, on random walks in 3-D of lengths
  100–300 as ``bench_dtw.py`` makes them (``--series``, default 10,000; ``--quick``
  1,000), ``eps`` the 5th percentile of 2,000 sampled pairs' DTW. The graphs must be
  equal bit for bit.
- **ingest**: ``robomem.ingest.ingest(..., client=)`` against ``ingest(...)`` of
  ``--experiments`` experiments (default 200; ``--quick`` 40): the bundled simulated
  ones (``examples/data/sim``) over and over, each under its own folder name (its files
  symbolic links), so every experiment's episodes are distinct. The stores must hold
  the same episodes.

Each is timed from the call to its result (the series' scatter to the workers
included; the cluster's start not). The timings are paired in ``--runs`` rounds, as
this VM drifts by 10–15 % over minutes: each round times the local run (no cluster
alive), then starts a cluster of 1 worker, warms it on a little of the work (its
imports), times it and closes it, then the same with 2 workers. Each round's overhead
and efficiency are printed, then their median and range over the rounds. Each run's
steal is printed too (the CPU time the hypervisor gave to other guests meanwhile, from
``/proc/stat``): on this VM it varies from nothing to a third of the run, and the
overhead at 1 worker follows it (docs/benchmarks.md); the rounds in which no run lost
more than ``QUIET_STEAL`` are listed apart, for information only. The workers
run with Dask's own environment, ``MALLOC_TRIM_THRESHOLD_=65536`` included
(``--drop-trim`` removes it, to compare: docs/development.md).

Targets, on the medians over the rounds: the overhead of going through Dask with
1 worker ≤ 10 % of the local run (``t_1 / t_local − 1``), and the parallel efficiency
on 2 workers ≥ 0.85 (``t_1 / (2 · t_2)``). The exit status is 1 when one is missed or
a result differs.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from _common import machine, steal_seconds
from bench_dtw import random_walks

SIM = Path(__file__).resolve().parents[1] / "examples" / "data" / "sim"

TARGET_OVERHEAD = 0.10
TARGET_EFFICIENCY = 0.85
QUIET_STEAL = 1.0  # CPU-s: a round whose runs lost less to the hypervisor is "quiet"
SAMPLE_PAIRS = 2_000
PERCENTILE = 5.0


STOLEN: list[float] = []  # the steal of each timed run, in order


def timed(work: Callable[[], Any]) -> tuple[float, Any]:
    """``(seconds, work())``; the CPU seconds the hypervisor stole meanwhile go to STOLEN."""
    s0, t0 = steal_seconds(), time.perf_counter()
    out = work()
    seconds, s1 = time.perf_counter() - t0, steal_seconds()
    STOLEN.append(s1 - s0 if s0 is not None and s1 is not None else float("nan"))
    return seconds, out


def stolen() -> str:
    """The last timed run's steal, as printed."""
    return f"steal {STOLEN[-1]:5.2f} CPU-s"


def rounds(
    args: argparse.Namespace,
    local: Callable[[], Any],
    on_dask: Callable[[Any], Any],
    warm: Callable[[Any], Any],
    equal: Callable[[Any, Any], bool],
    describe: Callable[[Any], str],
) -> bool:
    """``--runs`` paired rounds (module docstring): the local run, then 1 worker, then
    2, each on a cluster of its own started for it and warmed by ``warm(client)``
    (``warm(None)`` warms this process once, before the first round).
    ``equal(local result, Dask result)`` must hold in every run. True when the medians
    meet both targets and every result was equal."""
    overheads, efficiencies, steals, ok = [], [], [], True
    warm(None)
    for k in range(args.runs):
        t_local, here = timed(local)
        print(f"  round {k + 1}: local {t_local:8.2f} s   {stolen()}   {describe(here)}")
        times = {}
        for workers in (1, 2):
            stack, client, environ = clusters(workers, args)
            with stack:
                if k == 0 and workers == 1:
                    print("    worker environment:", environ)
                warm(client)
                times[workers], there = timed(lambda c=client: on_dask(c))
            same_result = equal(here, there)
            ok &= same_result
            print(
                f"    Dask, {workers} worker{'s' if workers > 1 else ' '} (1 thread) "
                f"{times[workers]:8.2f} s   {stolen()}   {describe(there)}, "
                f"{'the same result' if same_result else 'A DIFFERENT RESULT'}"
            )
        overheads.append(times[1] / t_local - 1.0)
        efficiencies.append(times[1] / (2.0 * times[2]))
        steals.append(max(STOLEN[-3:]))
        print(
            f"    overhead at 1 worker {100 * overheads[-1]:+.1f} %, "
            f"efficiency at 2 workers {efficiencies[-1]:.3f}"
        )
    overhead, efficiency = float(np.median(overheads)), float(np.median(efficiencies))
    print(
        f"  overhead of Dask at 1 worker: median {100 * overhead:+.1f} % "
        f"(range {100 * min(overheads):+.1f} … {100 * max(overheads):+.1f} % over "
        f"{args.runs} round{'s' if args.runs > 1 else ''}; target ≤ +10 %)"
    )
    print(
        f"  parallel efficiency at 2 workers: median {efficiency:.3f} "
        f"(range {min(efficiencies):.3f} … {max(efficiencies):.3f}; target ≥ 0.85)"
    )
    quiet = [k for k, s in enumerate(steals) if s <= QUIET_STEAL]
    if quiet and len(quiet) < len(steals):
        print(
            f"  in the {len(quiet)} round{'s' if len(quiet) > 1 else ''} where no run lost "
            f"more than {QUIET_STEAL:g} CPU-s to the hypervisor: overhead "
            f"{', '.join(f'{100 * overheads[k]:+.1f} %' for k in quiet)}, efficiency "
            f"{', '.join(f'{efficiencies[k]:.3f}' for k in quiet)} (not what is judged)"
        )
    return overhead <= TARGET_OVERHEAD and efficiency >= TARGET_EFFICIENCY and ok


def same(a: Any, b: Any) -> bool:
    return bool(
        np.array_equal(a.indptr, b.indptr)
        and np.array_equal(a.indices, b.indices)
        and a.data.tobytes() == b.data.tobytes()
    )


def clusters(workers: int, args: argparse.Namespace) -> Any:
    """``robomem.distributed.connect(workers=...)``: the local cluster ``--workers`` makes
    (one-thread processes on loopback), and its client; with ``--drop-trim`` and
    ``--profile`` applied to the workers' configuration."""
    import contextlib

    import dask
    import distributed  # noqa: F401  (loads its part of dask.config)

    from robomem.distributed import connect

    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ"))
    if args.drop_trim:
        environ.pop("MALLOC_TRIM_THRESHOLD_", None)
    config: dict[str, Any] = {"distributed.nanny.pre-spawn-environ": environ}
    if args.profile is not None:
        config["distributed.worker.profile.enabled"] = args.profile == "on"
    stack = contextlib.ExitStack()
    stack.enter_context(dask.config.set(config))
    client = stack.enter_context(connect(workers=workers))
    return stack, client, environ


def bench_graph(args: argparse.Namespace) -> bool:
    from robomem import distributed
    from robomem.shapes import metrics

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
        f"{args.runs} paired round{'s' if args.runs > 1 else ''}"
    )
    return rounds(
        args,
        lambda: metrics.dtw_neighbors(series, eps, n_jobs=1),
        lambda client: distributed.dtw_neighbors(series, eps, client=client),
        lambda client: (
            metrics.dtw_neighbors(series[:50], eps, n_jobs=1)
            if client is None
            else distributed.dtw_neighbors(series[:50], eps, client=client)
        ),
        same,
        lambda graph: f"edges {graph.nnz:,}",
    )


def experiments(folder: Path, count: int) -> list[Path]:
    """``count`` experiment folders: the bundled ones in turn, under names of their own."""
    bundled = sorted(p for p in SIM.iterdir() if p.is_dir() and (p / "task_log.owl").exists())
    made = []
    for k in range(count):
        run = folder / f"run-{k:04d}"
        run.mkdir(parents=True)
        for child in bundled[k % len(bundled)].iterdir():
            (run / child.name).symlink_to(child)
        made.append(run)
    return made


def same_store(a: Path, b: Path) -> bool:
    from robomem.io.store import read_episodes

    here, there = read_episodes(a), read_episodes(b)
    return len(here) == len(there) and all(
        x.meta == y.meta and x.positions.tobytes() == y.positions.tobytes()
        for x, y in zip(here, there, strict=True)
    )


def bench_ingest(args: argparse.Namespace) -> bool:
    from robomem.ingest import ingest

    count = args.experiments or (40 if args.quick else 200)
    options = {"task": "GRASP", "frame": "panda_hand", "reference": "panda_link0"}
    with tempfile.TemporaryDirectory(prefix="bench-dask-") as tmp:
        root = Path(tmp)
        runs = experiments(root / "runs", count)
        print(
            f"ingest of {count} experiments (the bundled ones in turn), "
            f"{args.runs} paired round{'s' if args.runs > 1 else ''}"
        )
        stores = iter(range(10_000))

        def fresh() -> Path:
            return root / f"store-{next(stores)}"

        def run(client: Any = None, some: list[Path] = runs) -> Any:
            out = fresh()
            return out, ingest(some, **options, output=out, client=client)

        return rounds(
            args,
            run,
            run,
            lambda client: run(client, runs[:4]),
            lambda a, b: same_store(a[0], b[0]),
            lambda done: (
                f"{done[1].written.stored:,} episodes, {len(done[1].written)} "
                f"part{'s' if len(done[1].written) != 1 else ''}"
            ),
        )


def _noop(x: int) -> int:
    return x


def bench_overhead(args: argparse.Namespace) -> bool:
    """Dask's own costs, for the cost model of docs/benchmarks.md: a task's round trip
    (no-op tasks on 1 and 2 workers) and the broadcast of the series to every worker."""
    print("Dask's own costs (for the cost model)")
    for workers in (1, 2):
        stack, client, _ = clusters(workers, args)
        with stack:
            client.gather(client.map(_noop, range(200), pure=False))  # warm
            count = 2_000
            t0 = time.perf_counter()
            client.gather(client.map(_noop, range(count), pure=False))
            t = time.perf_counter() - t0
            print(f"  {workers} worker(s): {1e3 * t / count:.3f} ms a no-op task ({count:,} tasks)")
            series = random_walks(3, 2_000, 100, 300)
            size = sum(x.nbytes for x in series)
            t0 = time.perf_counter()
            [shared] = client.scatter([series], broadcast=True, hash=False)
            t = time.perf_counter() - t0
            client.cancel([shared])
            print(
                f"  {workers} worker(s): broadcast of {size / 1e6:.1f} MB of series in "
                f"{t:.2f} s ({size / 1e6 / t:.0f} MB/s to each)"
            )
    return True


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--only", choices=["graph", "ingest", "overhead"], help="one of the benches"
    )
    parser.add_argument("--series", type=int, help="random walks (10,000; --quick 1,000)")
    parser.add_argument("--experiments", type=int, help="experiments (200; --quick 40)")
    parser.add_argument("--quick", action="store_true", help="1,000 series, 40 experiments")
    parser.add_argument("--runs", type=int, default=1, help="paired rounds (module docstring)")
    parser.add_argument(
        "--drop-trim",
        action="store_true",
        help="start the workers without Dask's MALLOC_TRIM_THRESHOLD_",
    )
    parser.add_argument(
        "--profile",
        choices=["on", "off"],
        help="Dask's statistical profiler in the workers (default: as connect() sets it)",
    )
    args = parser.parse_args(argv)
    for key, value in machine().items():
        print(f"{key}: {value}")
    ok = True
    if args.only in (None, "ingest"):
        ok &= bench_ingest(args)
    if args.only in (None, "graph"):
        ok &= bench_graph(args)
    if args.only in (None, "overhead"):
        ok &= bench_overhead(args)
    print("targets met" if ok else "a target was missed")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
