"""Stereotypes: which averaging method represents a cluster best, against tslearn's DBA.

Groups of members:

- simulator episodes (``robomem.sim``, generated into a temporary folder: 48 a scene,
  seed 5; panda_hand in panda_link0 over each succeeded GRASP), grouped by scene and
  ground-truth strategy (``truth.json``);
- ArticularyWordRecognition (TRAIN + TEST, 9-D) and LIBRAS (2-D) from
  ``../shared/data/motion``, grouped by class label (times are the sample index).

For each group and each method (the seed's ``union``, ``stretch``, anchored DBA, plain
DBA, ``warp``, ``curve``, and tslearn's ``dtw_barycenter_averaging`` with its defaults,
in the same run):

- *closeness*: the mean DTW distance from the stereotype to its members, the
  stereotype first resampled by arc length to each member's number of points (so that
  a long stereotype is not penalised for its length);
- *start* and *end*: the mean distance of its first (last) point to the members' first
  (last) points;
- *path / members'*: the length of its path over the members' mean path length (a
  jagged average traces a longer path than any member);
- the time it took (one core).

Targets (issue 5): the default method at least 20 % closer than ``union``, no farther
than tslearn's DBA, at least 10× faster than it, and its start and end no farther from
the members' than ``union`` puts them. ``--quick``: the simulator and LIBRAS only.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
import warnings
from collections import defaultdict
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from _common import machine, pin_to_one_core
from robomem.average import DEFAULT_METHOD, stereotype
from robomem.extract import extract_trajectories
from robomem.io.datasets import load_articulary_word_recognition, load_libras
from robomem.io.knowrob import read_tasks
from robomem.io.motion import load_buffer
from robomem.model import Trajectory
from robomem.shapes.metrics import dtw
from robomem.shapes.preprocess import resample_arc_length

ROOT = Path(__file__).resolve().parents[1]
SCENES = ("open", "cluttered", "shelf")
DATA = ROOT.parent / "shared" / "data" / "motion"
TARGET_CLOSER = 0.20
TARGET_SPEED = 10.0

Group = tuple[str, list[Trajectory] | list[np.ndarray]]


def simulated(folder: Path, per_scene: int) -> Path:
    """Simulate ``per_scene`` GRASP episodes in each scene into ``folder`` (no bags)."""
    from robomem.sim.experiment import simulate

    for scene in SCENES:
        simulate(
            folder / scene, episodes=per_scene, scene=scene, seed=5, per_experiment=8, bags=False
        )
    return folder


def sim_groups(folder: Path) -> list[Group]:
    """The succeeded GRASPs, grouped by scene and strategy (groups of at least 3).

    A failed episode may stop before the arm moves (the object not found): it is not a
    motion of its strategy, and no shape clustering would put it with the others.
    """
    groups: list[Group] = []
    for scene in SCENES:
        by: dict[str, list[Trajectory]] = defaultdict(list)
        for experiment in sorted((folder / scene).glob("experiment-*")):
            truth = json.loads((experiment / "truth.json").read_text())
            strategy = {e["task_id"]: e["strategy"] for e in truth["episodes"]}
            buffer, _ = load_buffer(sorted(experiment.glob("tf.json*")))
            grasps = read_tasks(experiment / "task_log.owl").select(
                context="GRASP", outcome="succeeded"
            )
            found = extract_trajectories(
                grasps, buffer, frame=truth["gripper_frame"], reference=truth["reference_frame"]
            )
            for traj in found.trajectories:
                by[strategy[traj.meta["task_id"]]].append(traj)
        groups += [(f"{scene}/{s}", m) for s, m in sorted(by.items()) if len(m) >= 3]
    return groups


def dataset_groups(data: Any) -> list[Group]:
    by: dict[str, list[np.ndarray]] = defaultdict(list)
    for series, label in zip(data.series, data.labels, strict=True):
        by[str(label)].append(np.asarray(series, dtype=np.float64))
    return [(label, members) for label, members in sorted(by.items())]


def positions(member: Trajectory | np.ndarray) -> np.ndarray:
    return member.positions if isinstance(member, Trajectory) else member


def evaluate(average: np.ndarray, members: Sequence[np.ndarray]) -> tuple[float, float, float]:
    """Closeness (mean DTW to the members after arc-length resampling), start, end."""
    close = [
        dtw(resample_arc_length([average], len(m))[0] if len(average) > 1 else average, m)
        for m in members
    ]
    start = [float(np.linalg.norm(average[0] - m[0])) for m in members]
    end = [float(np.linalg.norm(average[-1] - m[-1])) for m in members]
    return float(np.mean(close)), float(np.mean(start)), float(np.mean(end))


def member_times(group: Any) -> list[np.ndarray] | None:
    if isinstance(group[0], Trajectory):
        return [m.times for m in group]
    return None


def path_length(points: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)))


def tslearn_dba(members: Sequence[np.ndarray]) -> np.ndarray:
    from tslearn.barycenters import dtw_barycenter_averaging
    from tslearn.utils import to_time_series_dataset

    return np.asarray(dtw_barycenter_averaging(to_time_series_dataset(list(members))))


def methods() -> dict[str, Callable[[Any], np.ndarray]]:
    return {
        "union": lambda g: stereotype(g, "union").positions,
        "stretch": lambda g: stereotype(g, "stretch").positions,
        "dba (anchored)": lambda g: stereotype(g, "dba", n_jobs=1).positions,
        "dba (plain)": lambda g: stereotype(g, "dba", anchor_ends=False, n_jobs=1).positions,
        "warp": lambda g: stereotype(g, "warp", n_jobs=1).positions,
        "curve": lambda g: stereotype(g, "curve", n_jobs=1).positions,
        # What tslearn computes: positions alone, no orientations to average.
        "curve (positions only)": lambda g: (
            stereotype(
                [positions(m) for m in g], "curve", times=member_times(g), n_jobs=1
            ).positions
        ),
        "tslearn dba": lambda g: tslearn_dba([positions(m) for m in g]),
    }


def table(name: str, groups: list[Group], failures: list[str]) -> dict[str, dict[str, float]]:
    sizes = [len(g) for _, g in groups]
    print(
        f"\n{name}: {len(groups)} groups of {min(sizes)}–{max(sizes)} members ({sum(sizes)} in all)"
    )
    results: dict[str, dict[str, list[float]]] = {}
    for method, run in methods().items():
        acc: dict[str, list[float]] = defaultdict(list)
        # Untimed first call: numba compiles tslearn's kernels, rayon starts its pool.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            run(groups[0][1])
        for _, members in groups:
            plain = [positions(m) for m in members]
            start = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                average = run(members)
            acc["seconds"].append(time.perf_counter() - start)
            close, s, e = evaluate(np.asarray(average), plain)
            acc["path"].append(
                path_length(np.asarray(average)) / np.mean([path_length(p) for p in plain])
            )
            acc["closeness"].append(close)
            acc["start"].append(s)
            acc["end"].append(e)
        results[method] = acc
    union = np.array(results["union"]["closeness"])
    print("| method | closeness | vs union | start | end | path / members' | seconds |")
    print("|---|---|---|---|---|---|---|")
    summary: dict[str, dict[str, float]] = {}
    for method, acc in results.items():
        close = np.array(acc["closeness"])
        gain = float(np.mean(1 - close / union))
        summary[method] = {
            "closeness": float(np.mean(close)),
            "gain": gain,
            "start": float(np.mean(acc["start"])),
            "end": float(np.mean(acc["end"])),
            "path": float(np.mean(acc["path"])),
            "seconds": float(np.sum(acc["seconds"])),
        }
        r = summary[method]
        print(
            f"| {method} | {r['closeness']:.4g} | {100 * gain:+.1f} % | {r['start']:.4g} | "
            f"{r['end']:.4g} | {r['path']:.2f} | {r['seconds']:.3f} |"
        )
    default = {"dba": "dba (anchored)"}.get(DEFAULT_METHOD, DEFAULT_METHOD)
    d, u, t = summary[default], summary["union"], summary["tslearn dba"]
    speed = t["seconds"] / d["seconds"]
    print(
        f"default ({default}): {100 * d['gain']:.1f} % closer than union (target "
        f"{100 * TARGET_CLOSER:.0f} %); closeness {d['closeness'] / t['closeness']:.3f}× "
        f"tslearn's (target ≤ 1); {speed:.1f}× faster than tslearn (target "
        f"{TARGET_SPEED:.0f}×); start {d['start']:.4g} vs union {u['start']:.4g}, end "
        f"{d['end']:.4g} vs union {u['end']:.4g}"
    )
    tiny = 1e-9 * max(u["start"], u["end"], 1e-300)
    checks = [
        (d["gain"] >= TARGET_CLOSER, "not 20 % closer than union"),
        (d["closeness"] <= t["closeness"], "farther than tslearn's DBA"),
        (speed >= TARGET_SPEED, "not 10× faster than tslearn"),
        (d["start"] <= u["start"] + tiny, "start farther than union's"),
        (d["end"] <= u["end"] + tiny, "end farther than union's"),
    ]
    failures += [f"{name}: {why}" for ok, why in checks if not ok]
    return summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="the simulator and LIBRAS only")
    args = parser.parse_args(argv)
    per_scene = 24 if args.quick else 48
    with tempfile.TemporaryDirectory(prefix="robomem-bench-average-") as tmp:
        start = time.perf_counter()
        groups = sim_groups(simulated(Path(tmp), per_scene))
        simulated_s = time.perf_counter() - start
    pinning = pin_to_one_core()
    import tslearn

    info = machine()
    print(
        "bench_average: stereotypes by union, stretch, DBA, warp, curve; tslearn's DBA in the "
        "same run"
    )
    print(
        f"machine: {info.get('Model name', '?')}, {info.get('CPU(s)', '?')} CPUs; "
        f"tslearn {tslearn.__version__}; one core: {pinning}; default method {DEFAULT_METHOD}"
    )
    failures: list[str] = []
    print(f"\nsimulated {per_scene} episodes in each of {', '.join(SCENES)} ({simulated_s:.0f} s)")
    table("simulator (succeeded GRASPs, by scene and strategy)", groups, failures)
    if DATA.is_dir():
        datasets = [load_libras(DATA / "Libras")]
        if not args.quick:
            datasets.insert(0, load_articulary_word_recognition(DATA / "ArticularyWordRecognition"))
        for data in datasets:
            table(f"{data.name} (by label)", dataset_groups(data), failures)
    else:
        print(f"\nmotion datasets skipped: not at {DATA}")
    if failures:
        print("\nmissed: " + "; ".join(failures))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
