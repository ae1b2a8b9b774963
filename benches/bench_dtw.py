"""The full DTW matrix, and the ε-graph: robomem against dtaidistance and tslearn.

Matrix: 300 random walks in 3-D (``numpy.random.default_rng(0)``: lengths
``rng.integers(150, 301, 300)``, each series the cumulative sum of
``rng.standard_normal((length, 3))``), all pairs, no band, on one core:

robomem:     ``robomem.shapes.metrics.cdist_dtw(X, n_jobs=1)`` (the lane kernels of
             ``robomem_core::cdist``: AVX-512, AVX2 or baseline, chosen at run time);
dtaidistance ``dtw_ndim.distance_matrix_fast(X, parallel=False)`` (its C library; the
             bench stops if only the Python fallback is installed);
tslearn      ``tslearn.metrics.cdist_dtw(X, n_jobs=1)`` (numba, compiled before timing).

All three compute the same thing: the square root of the summed squared Euclidean
local costs along the best path, no band; the bench prints their largest relative
difference. Throughput is in *cells per second*, ``Σ_{i<j} len_i · len_j`` over the
time of the matrix (each peer is timed on the same pairs as robomem in the same run),
so the figure does not depend on whether a library fills the symmetric half. Then
robomem on two threads (the process unpinned to two CPUs) against one.

ε-graph: 2,000 random walks of lengths 100–300 (``default_rng(1)``), ``eps`` at the 5th
percentile of their pairwise distances (estimated from a random sample of pairs):
``robomem.shapes.metrics.dtw_neighbors`` against ``cdist_dtw`` of the same series, one core,
each the best of the same number of timings (this virtual machine's speed drifts by
10–15 % between runs of half a minute, more than the margins here).

Precision (issue 21): ``cdist_dtw(X, n_jobs=1)`` in f64 against
``precision="f32"`` on the same series in the same run, alternated, best of the same
number of timings: the matrix's 300 walks and a held-out draw of 300 more
(``default_rng(3)``, the same distribution). It prints both rates, their ratio, which
kernel ran (``Isa::detect``'s rule on the CPU's flags) and the largest observed error of
the squared costs against the a-priori bound of ``robomem.shapes.metrics`` (section
*Precision*), and how far below the bound the errors typically are.

Targets (from the issues): ≥ 1.5e9 cells/s on one core; ≥ 10× dtaidistance; ≥ 25×
tslearn; two threads ≥ 1.8× one; the ε-graph ≥ 5× faster than the full matrix; f32
≥ 1.8× f64 on one thread. The exit status is 1 when one is missed. ``--quick``: fewer
series (100 for the matrix and the precision section, 400 for the ε-graph), one timing
each. ``--precision-only``: the precision section alone.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from _common import best_of, machine, pin_to_one_core

FloatArray = npt.NDArray[np.float64]

MATRIX_SERIES = 300
QUICK_MATRIX_SERIES = 100
GRAPH_SERIES = 2_000
QUICK_GRAPH_SERIES = 400
GRAPH_SAMPLE_PAIRS = 2_000
PERCENTILE = 5.0

TARGET_RATE = 1.5e9
TARGET_DTAIDISTANCE = 10.0
TARGET_TSLEARN = 25.0
TARGET_THREADS = 1.8
TARGET_GRAPH = 5.0
TARGET_F32 = 1.8
HELD_OUT_SEED = 3


def random_walks(seed: int, count: int, low: int, high: int) -> list[FloatArray]:
    """``count`` random walks in 3-D with lengths in ``low ..= high``."""
    rng = np.random.default_rng(seed)
    lengths = rng.integers(low, high + 1, count)
    return [np.cumsum(rng.standard_normal((int(n), 3)), axis=0) for n in lengths]


def pair_cells(series: Sequence[FloatArray]) -> float:
    """``Σ_{i<j} len_i · len_j``: the DP cells of every pair."""
    lengths = np.array([len(s) for s in series], dtype=np.float64)
    return float((lengths.sum() ** 2 - (lengths**2).sum()) / 2)


def max_relative_difference(a: FloatArray, b: FloatArray) -> float:
    """The largest ``|a − b| / |b|`` off the diagonal."""
    off = ~np.eye(a.shape[0], dtype=bool)
    return float(np.max(np.abs(a[off] - b[off]) / np.abs(b[off])))


def set_cpus(cpus: set[int]) -> None:
    """Run this thread, and the threads it starts from now on, on ``cpus``."""
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, cpus)


def rate_line(name: str, cells: float, seconds: float, ratio: str = "") -> str:
    return f"{name:<44} {seconds:>9.3f} {cells / seconds:>12.3e} {ratio:>8}"


def check(name: str, value: float, target: float, failures: list[str]) -> str:
    ok = value >= target
    if not ok:
        failures.append(f"{name}: {value:.3g} < {target:.3g}")
    return "ok" if ok else "MISSED"


def matrix_bench(
    count: int, repeats: int, all_cpus: set[int], pinned: set[int], failures: list[str]
) -> None:
    from dtaidistance import dtw as dtai_dtw
    from dtaidistance import dtw_ndim
    from tslearn.metrics import cdist_dtw as tslearn_cdist

    from robomem.shapes.metrics import cdist_dtw

    if not dtai_dtw.try_import_c(verbose=False):
        raise SystemExit("dtaidistance's C library is not available: the peer would be Python")
    series = random_walks(0, MATRIX_SERIES, 150, 300)[:count]
    cells = pair_cells(series)
    print(
        f"\nmatrix: {count} random walks in 3-D, lengths "
        f"{min(map(len, series))}–{max(map(len, series))}, {count * (count - 1) // 2:,} pairs, "
        f"{cells:.4g} cells; dtaidistance C library: yes"
    )

    cdist_dtw(series[:8], n_jobs=1)
    t_ours, ours = best_of(repeats, lambda: cdist_dtw(series, n_jobs=1))
    t_dtai, dtai = best_of(
        repeats, lambda: np.asarray(dtw_ndim.distance_matrix_fast(series, parallel=False))
    )
    tslearn_cdist(series[:3], n_jobs=1)  # numba compiles here, not in the timing
    t_tsl, tsl = best_of(1, lambda: np.asarray(tslearn_cdist(series, n_jobs=1)))

    set_cpus(all_cpus)
    threads = min(2, len(all_cpus))
    cdist_dtw(series[:8], n_jobs=threads)
    cpu_before, wall_before = time.process_time(), time.perf_counter()
    t_two, two = best_of(repeats, lambda: cdist_dtw(series, n_jobs=threads))
    # CPU seconds per wall second of the threaded runs: below `threads` when other
    # processes hold the CPUs (the ratio then says more about the machine than the code).
    busy = (time.process_time() - cpu_before) / (time.perf_counter() - wall_before)
    set_cpus(pinned)

    header = f"{'matrix, one core unless said':<44} {'seconds':>9} {'cells/s':>12} {'ratio':>8}"
    print(header)
    print("-" * len(header))
    print(rate_line("robomem cdist_dtw", cells, t_ours))
    print(
        rate_line("dtaidistance distance_matrix_fast (C)", cells, t_dtai, f"{t_dtai / t_ours:.1f}x")
    )
    print(rate_line("tslearn cdist_dtw (numba)", cells, t_tsl, f"{t_tsl / t_ours:.1f}x"))
    print(
        rate_line(f"robomem cdist_dtw, {threads} threads", cells, t_two, f"{t_ours / t_two:.2f}x")
    )
    print("ratio = peer seconds / robomem seconds (threads: one-thread seconds / these)")
    print(
        f"{threads} threads kept {busy:.2f} CPUs busy on average (at most {threads}: "
        "a lower figure means other processes held the CPUs)"
    )

    print(
        f"agreement: max relative difference {max_relative_difference(ours, dtai):.2e} "
        f"vs dtaidistance, {max_relative_difference(ours, tsl):.2e} vs tslearn, "
        f"{max_relative_difference(two, ours):.2e} two threads vs one"
    )
    print(
        f"target ≥ {TARGET_RATE:.2g} cells/s/core: "
        f"{check('cells/s', cells / t_ours, TARGET_RATE, failures)}; "
        f"≥ {TARGET_DTAIDISTANCE:g}x dtaidistance: "
        f"{check('vs dtaidistance', t_dtai / t_ours, TARGET_DTAIDISTANCE, failures)}; "
        f"≥ {TARGET_TSLEARN:g}x tslearn: "
        f"{check('vs tslearn', t_tsl / t_ours, TARGET_TSLEARN, failures)}; "
        f"{threads} threads ≥ {TARGET_THREADS:g}x: "
        f"{check('threads', t_ours / t_two, TARGET_THREADS, failures)}"
    )


def graph_bench(count: int, repeats: int, failures: list[str]) -> None:
    from robomem.shapes import metrics

    neighbors: Callable[..., Any] | None = getattr(metrics, "dtw_neighbors", None)
    if neighbors is None:
        print("\nε-graph: skipped (robomem.shapes.metrics.dtw_neighbors does not exist yet)")
        return
    series = random_walks(1, GRAPH_SERIES, 100, 300)[:count]
    rng = np.random.default_rng(2)
    first = rng.integers(0, count, GRAPH_SAMPLE_PAIRS)
    second = (first + rng.integers(1, count, GRAPH_SAMPLE_PAIRS)) % count
    sample = [metrics.dtw(series[i], series[j]) for i, j in zip(first, second, strict=True)]
    eps = float(np.percentile(sample, PERCENTILE))
    print(
        f"\nε-graph: {count} random walks in 3-D, lengths 100–300, eps = {eps:.4g} "
        f"(the {PERCENTILE:g}th percentile of {GRAPH_SAMPLE_PAIRS:,} sampled pairs), one core"
    )
    t_graph, (graph, stats) = best_of(
        repeats, lambda: neighbors(series, eps, n_jobs=1, return_stats=True)
    )
    t_full, full = best_of(repeats, lambda: metrics.cdist_dtw(series, n_jobs=1))
    want = int(np.count_nonzero(full <= eps))
    ratio = t_full / t_graph
    print(f"dtw_neighbors {t_graph:9.3f} s   cdist_dtw {t_full:9.3f} s   ratio {ratio:.1f}x")
    same = "equal" if graph.nnz == want else "DIFFERENT"
    print(f"edges {graph.nnz:,} (cdist_dtw <= eps: {want:,}, {same}); {stats}")
    if graph.nnz != want:
        failures.append("ε-graph differs from cdist_dtw <= eps")
    print(
        f"target ≥ {TARGET_GRAPH:g}x: {check('ε-graph', t_full / t_graph, TARGET_GRAPH, failures)}"
    )


def isa_name() -> str:
    """The lane kernel ``Isa::detect`` picks, by the same rule on /proc/cpuinfo's flags."""
    try:
        with Path("/proc/cpuinfo").open() as f:
            flags = next(
                (line.split(":", 1)[1].split() for line in f if line.startswith("flags")), []
            )
    except OSError:
        return "unknown (no /proc/cpuinfo)"
    if "avx512f" in flags:
        return "AVX-512 (16 f32 / 8 f64 lanes)"
    if "avx2" in flags:
        return "AVX2 (8 f32 / 8 f64 lanes)"
    return "baseline (8 f32 / 4 f64 lanes)"


def f32_bounds(series: Sequence[FloatArray], exact: FloatArray) -> FloatArray:
    """The a-priori bound on ``|D_f32 − D_f64|`` of every pair (no weights), from the
    f64 squared costs ``exact``: robomem.shapes.metrics' formula with ``D ≤ D_f64 / (1 − γ64)``,
    plus the f64 kernel's own ``γ64·D``."""
    lengths = np.array([len(s) for s in series], dtype=np.float64)
    scale = np.array([np.abs(s).max() for s in series])
    d = series[0].shape[1]
    n, m = lengths[:, None], lengths[None, :]
    k = n + m + d + 2
    g32 = k * 2.0**-24 / (1 - k * 2.0**-24)
    g64 = k * 2.0**-53 / (1 - k * 2.0**-53)
    big = exact / (1 - g64)
    e = 2 * 2.0**-24 * np.maximum(scale[:, None], scale[None, :]) * np.sqrt(d * (n + m - 1))
    bounds: FloatArray = g32 * big + (1 + g32) * e * (2 * np.sqrt(big) + e) + g64 * big
    return bounds


def precision_bench(count: int, repeats: int, failures: list[str]) -> None:
    from robomem.shapes.metrics import cdist_dtw

    print(f"\nprecision: cdist_dtw(X, n_jobs=1), f64 against precision='f32'; kernel {isa_name()}")
    header = (
        f"{'series':<26} {'f64 cells/s':>12} {'f32 cells/s':>12} {'ratio':>6} {'max err/bound':>14}"
    )
    print(header)
    print("-" * len(header))
    for name, series in (
        ("the matrix's walks", random_walks(0, MATRIX_SERIES, 150, 300)[:count]),
        ("held out (default_rng(3))", random_walks(HELD_OUT_SEED, MATRIX_SERIES, 150, 300)[:count]),
    ):
        cells = pair_cells(series)
        cdist_dtw(series[:8], n_jobs=1, precision="f32")
        t64 = t32 = float("inf")
        for _ in range(max(1, repeats)):  # alternated, so that drift hits both alike
            t64 = min(t64, best_of(1, lambda s=series: cdist_dtw(s, n_jobs=1))[0])
            t32 = min(t32, best_of(1, lambda s=series: cdist_dtw(s, n_jobs=1, precision="f32"))[0])
        exact = cdist_dtw(series, n_jobs=1, squared=True)
        single = cdist_dtw(series, n_jobs=1, squared=True, precision="f32")
        off = ~np.eye(len(series), dtype=bool)
        bounds = f32_bounds(series, exact)[off]
        errors = np.abs(single - exact)[off]
        ratio = errors / bounds
        within = bool(np.all(errors <= bounds))
        print(
            f"{name:<26} {cells / t64:>12.3e} {cells / t32:>12.3e} {t64 / t32:>5.2f}x "
            f"{ratio.max():>14.3g}"
        )
        print(
            f"  {count} series, {cells:.4g} cells; f64 {t64:.3f} s, f32 {t32:.3f} s; "
            f"max |D_f32 - D_f64| {errors.max():.3g} (relative {np.max(errors / exact[off]):.2e}); "
            f"error/bound median {np.median(ratio):.2e}, max {ratio.max():.2e}; "
            f"{'all within the bound' if within else 'BOUND EXCEEDED'}"
        )
        if not within:
            failures.append(f"f32 error beyond the bound on {name}")
        print(
            f"  target f32 ≥ {TARGET_F32:g}x f64: "
            f"{check(f'f32 on {name}', t64 / t32, TARGET_F32, failures)}"
        )
    print(f"load average after: {os.getloadavg()[0]:.2f} (2 CPUs)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer series, one timing each")
    parser.add_argument("--repeats", type=int, default=None, help="best of N timings")
    parser.add_argument(
        "--precision-only", action="store_true", help="only the f32 against f64 section"
    )
    args = parser.parse_args(argv)

    all_cpus = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else {0}
    pinning = pin_to_one_core()
    pinned = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else {0}
    repeats = args.repeats or (1 if args.quick else 3)

    import dtaidistance
    import tslearn

    info = machine()
    print("bench_dtw: the full DTW matrix and the ε-graph")
    print(
        f"machine: {info.get('Model name', '?')}, {info.get('CPU(s)', '?')} CPUs, "
        f"{info['Memory']}; Python {info['Python']}, numpy {np.__version__}, "
        f"dtaidistance {dtaidistance.__version__}, tslearn {tslearn.__version__}, "
        f"{info['rustc']}"
    )
    print(f"one core: {pinning}; best of {repeats}")

    failures: list[str] = []
    matrix_count = QUICK_MATRIX_SERIES if args.quick else MATRIX_SERIES
    print(f"load average before: {os.getloadavg()[0]:.2f} (2 CPUs)")
    if not args.precision_only:
        matrix_bench(matrix_count, repeats, all_cpus, pinned, failures)
        graph_bench(QUICK_GRAPH_SERIES if args.quick else GRAPH_SERIES, repeats, failures)
    precision_bench(matrix_count, repeats, failures)
    if failures:
        print("\nmissed: " + "; ".join(failures))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
