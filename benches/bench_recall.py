"""Recall: query + adaptation latency against a linear scan, and the two adaptation variants.

**Latency.** A motion KB (``robomem.kb.MotionKB``, a temporary SQLite file) holding
10,000 synthetic stereotypes of 200 points under one key (GRASP, panda_hand in
panda_link0), ``numpy.random.default_rng(0)``: each starts near a home pose
(``(0.31, 0, 0.59) + N(0, 0.03²)`` per axis) and ends anywhere in a Panda-sized
workspace (x 0.2–0.8, y −0.5–0.5, z 0.0–0.5 m), so that ``Δ = |end − start|`` spreads
over about 0.15–1.1 m as real grasps do; the path rises and bends on the way (a sine
bump of 0–0.2 m), with orientations, spread and tube. Then ≥ 1,000 random queries
(start and goal drawn the same way, ``eps_delta = 0.05``, ``limit = 5``), each timed
from the call of ``MotionKB.query`` to the adapted best candidate
(``robomem.recall.adapt``): p50 and p99. The first query (which loads the Δ index) is
timed apart.

The peers, in the same run on the same queries, return the same candidates (checked):

- *SQL scan*: what a KB without the in-memory index does: every query reads the start,
  end and Δ of all 10,000 rows of the key from SQLite, filters and ranks them in
  numpy, then reads the arrays of the chosen and adapts the best, as robomem does;
- *numpy scan*: the 10,000 starts, ends and Δ already in memory, scanned in full per
  query (no bisection): the gain of the sorted index alone.

Target (issue 6): p99 ≤ 1 ms for query + adaptation. The exit status is 1 when it is
missed or when a peer returns other candidates.

**Adaptation variants.** On the bundled simulated episodes (``examples/data/sim``: three
scenes, 12 succeeded GRASPs of panda_hand in panda_link0), grouped by ground-truth
strategy (``truth.json``: above 5, side 4, around 3), leave-one-out: for each episode, the
stereotype (``"warp"``) of the other members of its group, adapted to the held-out
episode's first and last points, is compared to it by DTW (``robomem.shapes.metrics.dtw``, the
motion first resampled by arc length to the held-out episode's number of points, as
``bench_average.py`` does): the unadapted stereotype (baseline), the plain blend
(``rotate=False``) and rotate-then-blend (``rotate=True``); also the angle between the
motion's last orientation and the episode's. ``--simulate N`` repeats it on N freshly
simulated episodes a scene (needs ``robomem[sim]``; seed 5, as ``bench_average.py``).
``--quick``: 2,000 stereotypes, 1,000 queries.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from _common import machine, pin_to_one_core

ROOT = Path(__file__).resolve().parents[1]
SIM = ROOT / "examples" / "data" / "sim"
SCENES = ("open", "cluttered", "shelf")

COUNT = 10_000
QUICK_COUNT = 2_000
POINTS = 200
QUERIES = 2_000
QUICK_QUERIES = 1_000
PEER_QUERIES = 300
EPS = 0.05
LIMIT = 5
TARGET_P99_S = 1e-3

HOME = np.array([0.307, 0.0, 0.59])
LOW = np.array([0.2, -0.5, 0.0])
HIGH = np.array([0.8, 0.5, 0.5])
KEY = {"task": "GRASP", "frame": "panda_hand", "reference": "panda_link0"}


# --- synthetic stereotypes -------------------------------------------------------------


def endpoints(rng: np.random.Generator, count: int) -> tuple[np.ndarray, np.ndarray]:
    starts = HOME + rng.normal(scale=0.03, size=(count, 3))
    goals = rng.uniform(LOW, HIGH, size=(count, 3))
    return starts, goals


def synthetic(rng: np.random.Generator, start: np.ndarray, end: np.ndarray) -> Any:
    from robomem.average import Stereotype

    u = np.linspace(0.0, 1.0, POINTS)[:, np.newaxis]
    ease = 0.5 - 0.5 * np.cos(np.pi * u)  # slow at both ends, as a planned motion
    bump = np.sin(np.pi * u) * (rng.uniform(0, 0.2) * np.array([0, 0, 1.0]))
    sideways = np.sin(np.pi * u) * rng.normal(scale=0.03, size=3)
    positions = start + ease * (end - start) + bump + sideways
    positions[0], positions[-1] = start, end
    angle = rng.uniform(-0.5, 0.5) * u[:, 0]
    # Pointing down, turning about z on the way: (x, y, z, w) of Rx(π) then Rz(angle).
    quats = np.column_stack(
        [np.cos(angle / 2), np.sin(angle / 2), np.zeros(POINTS), np.zeros(POINTS)]
    )
    return Stereotype(
        times=np.linspace(0.0, rng.uniform(3.0, 8.0), POINTS),
        positions=positions,
        orientations=quats,
        std=rng.uniform(0.0, 0.01, (POINTS, 3)),
        tube_radius=rng.uniform(0.0, 0.02, POINTS),
        coverage=0.9,
        member_ids=tuple(f"CRAMAction_{k}" for k in range(int(rng.integers(3, 12)))),
        method="warp",
        params={"method": "warp", "coverage": 0.9},
        success_rate=1.0,
    )


def fill(path: Path, count: int) -> tuple[Any, float]:
    from robomem.kb import MotionKB

    rng = np.random.default_rng(0)
    starts, goals = endpoints(rng, count)
    kb = MotionKB(path)
    begin = time.perf_counter()
    for lo in range(0, count, 1_000):
        kb.add_many(
            [
                {"stereotype": synthetic(rng, starts[i], goals[i]), **KEY}  # type: ignore[typeddict-item]
                for i in range(lo, min(count, lo + 1_000))
            ]
        )
    return kb, time.perf_counter() - begin


# --- the peers -------------------------------------------------------------------------


def norm3(v: np.ndarray) -> np.ndarray:
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return np.sqrt((x * x + y * y) + z * z)


def rank_all(
    ids: np.ndarray, delta: np.ndarray, starts: np.ndarray, ends: np.ndarray, s: Any, g: Any
) -> list[int]:
    """The query's rule applied to every stored motion."""
    given = float(norm3(g - s))
    dd = np.abs(given - delta)
    inside = np.flatnonzero(dd <= EPS)
    score = norm3(starts[inside] - s) + norm3(ends[inside] - g)
    order = np.lexsort((ids[inside], dd[inside], score))[:LIMIT]
    return [int(i) for i in ids[inside][order]]


def sql_scan(kb: Any) -> Callable[[np.ndarray, np.ndarray], list[int]]:
    from robomem.recall import adapt

    conn = kb._conn  # the same connection, as a KB without the index would use it

    def run(s: np.ndarray, g: np.ndarray) -> list[int]:
        rows = conn.execute(
            "SELECT id, delta, start_x, start_y, start_z, end_x, end_y, end_z FROM motions "
            "WHERE task = ? AND frame = ? AND reference = ? AND robot = ''",
            (KEY["task"], KEY["frame"], KEY["reference"]),
        ).fetchall()
        table = np.array(rows, dtype=np.float64)
        chosen = rank_all(
            table[:, 0].astype(np.int64), table[:, 1], table[:, 2:5], table[:, 5:8], s, g
        )
        motions = [kb.get(i) for i in chosen]
        if motions:
            adapt(motions[0].stereotype, s, g)
        return chosen

    return run


def numpy_scan(kb: Any) -> Callable[[np.ndarray, np.ndarray], list[int]]:
    from robomem.recall import adapt

    summary = kb.list(**KEY)
    ids = np.array([m.id for m in summary], dtype=np.int64)
    delta = np.array([m.delta for m in summary])
    starts = np.array([m.start for m in summary])
    ends = np.array([m.end for m in summary])

    def run(s: np.ndarray, g: np.ndarray) -> list[int]:
        chosen = rank_all(ids, delta, starts, ends, s, g)
        loaded = kb._load(chosen)
        if chosen:
            adapt(loaded[chosen[0]].stereotype, s, g)
        return chosen

    return run


def ours(kb: Any) -> Callable[[np.ndarray, np.ndarray], list[int]]:
    from robomem.recall import adapt

    def run(s: np.ndarray, g: np.ndarray) -> list[int]:
        found = kb.query(s, g, eps_delta=EPS, limit=LIMIT, task="GRASP", frame="panda_hand")
        if found:
            adapt(found[0].motion.stereotype, s, g)
        return [c.id for c in found]

    return run


def timings(
    run: Callable[[np.ndarray, np.ndarray], list[int]], starts: np.ndarray, goals: np.ndarray
) -> tuple[np.ndarray, list[list[int]]]:
    seconds = np.empty(len(starts))
    results = []
    for k, (s, g) in enumerate(zip(starts, goals, strict=True)):
        begin = time.perf_counter()
        results.append(run(s, g))
        seconds[k] = time.perf_counter() - begin
    return seconds, results


def latency_bench(count: int, queries: int, failures: list[str]) -> None:
    with tempfile.TemporaryDirectory(prefix="robomem-bench-recall-") as tmp:
        kb, fill_s = fill(Path(tmp) / "motions.sqlite", count)
        size = (Path(tmp) / "motions.sqlite").stat().st_size
        deltas = np.array([m.delta for m in kb.list()])
        q = np.quantile(deltas, [0.0, 0.05, 0.5, 0.95, 1.0])
        print(
            f"\nKB: {count:,} stereotypes of {POINTS} points under one key, stored in "
            f"{fill_s:.1f} s ({count // 1000} transactions), {size / 2**20:.0f} MiB; "
            f"Δ min/5 %/50 %/95 %/max = {' / '.join(f'{v:.3f}' for v in q)} m"
        )
        rng = np.random.default_rng(1)
        starts, goals = endpoints(rng, queries)
        run = ours(kb)
        cold, _ = timings(run, starts[:1], goals[:1])
        kb._invalidate()
        cold, _ = timings(run, starts[:1], goals[:1])
        seconds, found = timings(run, starts, goals)
        window = np.array(
            [
                np.sum(np.abs(norm3(g - s) - deltas) <= EPS)
                for s, g in zip(starts, goals, strict=True)
            ]
        )
        hits = np.mean([bool(f) for f in found])
        print(
            f"{queries:,} queries (eps_delta {EPS} m, limit {LIMIT}): {100 * hits:.1f} % found "
            f"a candidate; mean {window.mean():.0f} stereotypes within eps of Δ "
            f"(max {window.max()}); first query, loading the Δ index: {1e3 * cold[0]:.1f} ms"
        )
        peers = {"SQL scan": sql_scan(kb), "numpy scan": numpy_scan(kb)}
        n_peer = min(PEER_QUERIES, queries)
        rows = [("robomem query + adapt", seconds, "")]
        for name, peer in peers.items():
            peer_s, peer_found = timings(peer, starts[:n_peer], goals[:n_peer])
            same = peer_found == found[:n_peer]
            if not same:
                failures.append(f"{name} returned other candidates than the query")
            ratio = np.percentile(peer_s, 50) / np.percentile(seconds[:n_peer], 50)
            rows.append((f"{name} over all {count:,} + adapt", peer_s, f"{ratio:.1f}×"))
            print(f"{name}: the same candidates as robomem on {n_peer} queries: {same}")
        print("| | queries | p50 ms | p99 ms | mean ms | peer p50 / robomem p50 |")
        print("|---|---:|---:|---:|---:|---:|")
        for name, s, ratio in rows:
            print(
                f"| {name} | {len(s):,} | {1e3 * np.percentile(s, 50):.3f} | "
                f"{1e3 * np.percentile(s, 99):.3f} | {1e3 * s.mean():.3f} | {ratio} |"
            )
        p99 = float(np.percentile(seconds, 99))
        ok = p99 <= TARGET_P99_S
        verdict = "met" if ok else "MISSED"
        print(f"target p99 ≤ {1e3 * TARGET_P99_S:g} ms: {1e3 * p99:.3f} ms, {verdict}")
        if not ok:
            failures.append(f"p99 {1e3 * p99:.3f} ms > {1e3 * TARGET_P99_S:g} ms")
        kb.close()


# --- adaptation variants ---------------------------------------------------------------


def grasp_groups(folders: Sequence[Path]) -> dict[str, list[Any]]:
    """Succeeded GRASPs of panda_hand in panda_link0, by ground-truth strategy."""
    from robomem.extract import extract_trajectories
    from robomem.io.knowrob import read_tasks
    from robomem.io.motion import load_buffer

    by: dict[str, list[Any]] = defaultdict(list)
    for folder in folders:
        truth = json.loads((folder / "truth.json").read_text())
        strategy = {e["task_id"]: e["strategy"] for e in truth["episodes"]}
        buffer, _ = load_buffer(sorted(folder.glob("tf.json*")))
        grasps = read_tasks(folder / "task_log.owl").select(context="GRASP", outcome="succeeded")
        found = extract_trajectories(
            grasps, buffer, frame=truth["gripper_frame"], reference=truth["reference_frame"]
        )
        for traj in found.trajectories:
            by[strategy[traj.meta["task_id"]]].append(traj)
    return dict(sorted(by.items()))


def end_angle(a: np.ndarray | None, b: np.ndarray | None) -> float:
    if a is None or b is None:
        return float("nan")
    return float(np.degrees(2 * np.arccos(np.clip(abs(float(a[-1] @ b[-1])), 0.0, 1.0))))


def variants_bench(name: str, groups: dict[str, list[Any]]) -> None:
    from robomem.average import stereotype
    from robomem.recall import adapt
    from robomem.shapes.metrics import dtw
    from robomem.shapes.preprocess import resample_arc_length

    sizes = {k: len(v) for k, v in groups.items()}
    print(f"\n{name}: leave-one-out within strategy groups {sizes}")
    results: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for strategy, members in groups.items():
        if len(members) < 3:
            continue
        for k, held in enumerate(members):
            others = [m for j, m in enumerate(members) if j != k]
            st = stereotype(others, "warp", n_jobs=1)
            s, g = held.positions[0], held.positions[-1]
            motions = {
                "unadapted stereotype": st,
                "plain blend": adapt(st, s, g),
                "rotate, then blend": adapt(st, s, g, rotate=True),
            }
            for variant, m in motions.items():
                path = resample_arc_length([m.positions], len(held))[0]
                results[variant]["dtw"].append(dtw(path, held.positions))
                results[variant]["end"].append(float(np.linalg.norm(m.positions[-1] - g)))
                results[variant]["angle"].append(end_angle(m.orientations, held.orientations))
                results[variant][f"dtw {strategy}"].append(results[variant]["dtw"][-1])
    base = np.mean(results["unadapted stereotype"]["dtw"])
    n = len(results["plain blend"]["dtw"])
    strategies = [s for s in groups if len(groups[s]) >= 3]
    print(
        f"| variant ({n} held out) | mean DTW | vs unadapted | "
        + " | ".join(f"DTW {s}" for s in strategies)
        + " | end error m | end orientation error ° |"
    )
    print("|---|---:|---:|" + "---:|" * len(strategies) + "---:|---:|")
    for variant, r in results.items():
        mean = float(np.mean(r["dtw"]))
        print(
            f"| {variant} | {mean:.4f} | {100 * (1 - mean / base):+.1f} % | "
            + " | ".join(f"{np.mean(r[f'dtw {s}']):.4f}" for s in strategies)
            + f" | {np.mean(r['end']):.4f} | {np.nanmean(r['angle']):.1f} |"
        )


def simulated(folder: Path, per_scene: int) -> list[Path]:
    from robomem.sim.experiment import simulate

    for scene in SCENES:
        simulate(
            folder / scene, episodes=per_scene, scene=scene, seed=5, per_experiment=8, bags=False
        )
    return sorted(folder.glob("*/experiment-*"))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2,000 stereotypes, 1,000 queries")
    parser.add_argument(
        "--simulate", type=int, default=0, metavar="N", help="also N simulated episodes a scene"
    )
    args = parser.parse_args(argv)
    sim_folders: list[Path] = []
    tmp = tempfile.TemporaryDirectory(prefix="robomem-bench-recall-sim-")
    if args.simulate:
        sim_folders = simulated(Path(tmp.name), args.simulate)
    pinning = pin_to_one_core()
    import sqlite3

    info = machine()
    print("bench_recall: query + adaptation against linear scans; the adaptation variants")
    print(
        f"machine: {info.get('Model name', '?')}, {info.get('CPU(s)', '?')} CPUs, "
        f"{info['Memory']}; Python {info['Python']}, numpy {np.__version__}, "
        f"SQLite {sqlite3.sqlite_version}"
    )
    print(f"one core: {pinning}")
    failures: list[str] = []
    latency_bench(
        QUICK_COUNT if args.quick else COUNT, QUICK_QUERIES if args.quick else QUERIES, failures
    )
    variants_bench("bundled sim episodes", grasp_groups(sorted(SIM.glob("experiment-*"))))
    if sim_folders:
        variants_bench(
            f"simulated, {args.simulate} episodes a scene (seed 5)", grasp_groups(sim_folders)
        )
    tmp.cleanup()
    if failures:
        print("\nmissed: " + "; ".join(failures))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
