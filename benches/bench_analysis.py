"""Learning more from memories (issue 8), measured on simulated episodes with known truth.

``python benches/bench_analysis.py [--quick]``:

1. **Outcomes and the success model.** 200 open-table GRASP episodes (seed 5, 20
   experiments of 10) at the simulator's default slip rates (side 65 %, above 3 %),
   ingested as ``robomem ingest`` does. Printed: how well the motion clusters follow
   the true strategies (adjusted Rand index, DTW on positions alone and on poses), the
   failure-prone clusters and their strategies, and the decision tree against its peer,
   the majority-class baseline (scikit-learn's ``DummyClassifier``), by 5-fold
   cross-validation on the training part and on the later experiments held back
   (trained on the first 8, 12, 16 experiments).
2. **Where objects are.** Household simulations (40 episodes each, seeds 0 to 4): per
   object kind, whether the best search area is the area where the kind was seen most
   often by the truth's record, and, over every case where an arrangement moved and a
   companion was seen at the new place before the object itself, whether the first
   suggestion lies within 0.15 m of the object's new area.

``--quick``: 100 episodes and two household seeds.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np


def experiment_of(traj: Any) -> int:
    """The number of the experiment folder a trajectory was ingested from."""
    for source in traj.meta["sources"]:
        for parent in Path(source).parents:
            if parent.name.startswith("experiment-"):
                return int(parent.name.removeprefix("experiment-"))
    raise ValueError(f"no experiment folder in {traj.meta['sources']}")


def outcomes_part(root: Path, episodes: int) -> None:
    from sklearn.metrics import adjusted_rand_score
    from typer.testing import CliRunner

    from robomem.analysis.outcomes import episode_id, motion_outcomes
    from robomem.analysis.predict import train
    from robomem.cli import app
    from robomem.io.store import read_episodes
    from robomem.sim.experiment import simulate

    t0 = time.perf_counter()
    simulate(root / "sim", episodes=episodes, scene="open", seed=5, bags=False)
    folders = sorted(str(p) for p in (root / "sim").glob("experiment-*"))
    result = CliRunner().invoke(
        app,
        ["ingest", *folders, "--task", "GRASP", "--frame", "panda_hand",
         "--reference", "panda_link0", "-o", str(root / "store")],
    )  # fmt: skip
    if result.exit_code != 0:
        sys.exit(result.output)
    trajs = read_episodes(root / "store")
    print(f"{len(trajs)} episodes simulated and ingested in {time.perf_counter() - t0:.1f} s")
    strategy: dict[tuple[int, str], str] = {}
    for truth in (root / "sim").glob("experiment-*/truth.json"):
        k = int(truth.parent.name.removeprefix("experiment-"))
        for ep in json.loads(truth.read_text())["episodes"]:
            strategy[(k, ep["task_id"])] = ep["strategy"]

    def truth_of(i: int) -> str:
        t = trajs[i]
        return strategy[(experiment_of(t), t.meta["task_id"])]

    print("\nmotion clusters against the true strategies (episodes that moved):")
    for shape in ("positions", "pose"):
        t0 = time.perf_counter()
        m = motion_outcomes(trajs, shape=shape)  # type: ignore[arg-type]
        seconds = time.perf_counter() - t0
        ids = [episode_id(t, i) for i, t in enumerate(trajs)]
        moved = [i for i, ident in enumerate(ids) if m.labels[ident] != "none"]
        labels = [m.labels[ids[i]] for i in moved]
        ari = adjusted_rand_score([truth_of(i) for i in moved], labels)
        # Purity: episodes whose cluster's majority strategy is their own (noise apart).
        pure = sum(
            Counter(
                truth_of(j) for j, lab in zip(moved, labels, strict=True) if lab == label
            ).most_common(1)[0][1]
            for label in set(labels) - {"noise"}
        )
        clustered = sum(lab != "noise" for lab in labels)
        print(
            f"  DTW on {shape:<9}: {len(m.clusters)} groups, ARI {ari:.2f}, purity "
            f"{pure / max(clustered, 1):.2f} of {clustered} clustered ({seconds:.1f} s)"
        )
    m = motion_outcomes(trajs)
    ids = [episode_id(t, i) for i, t in enumerate(trajs)]
    where = {ident: i for i, ident in enumerate(ids)}
    for c in m.by_rate():
        kinds = Counter(truth_of(where[ident]) for ident in c.member_ids)
        print(f"  {c.label:>5}: {c.rate}, {c.verdict:<6} strategies {dict(kinds)}")

    print("\nsuccess model (depth 2) against the majority class:")
    print("trained on  episodes  CV acc  baseline  | held out  acc    baseline  Brier  baseline")
    n_exp = math.ceil(episodes / 10)
    for cut in sorted({round(n_exp * f) for f in (0.4, 0.6, 0.8)}):
        first = [t for t in trajs if experiment_of(t) < cut]
        last = [t for t in trajs if experiment_of(t) >= cut]
        model = train(first, held_out=last)
        cv, held = model.cross_validation, model.held_out
        assert cv is not None and held is not None
        print(
            f"{cut:>3} exps   {len(first):>8}  {cv.accuracy:.3f}   {cv.baseline_accuracy:.3f}     "
            f"| {held.n:>8}  {held.accuracy:.3f}  {held.baseline:.3f}     {held.brier:.3f}  "
            f"{held.baseline_brier:.3f}"
        )
    print("\nthe rules learned on every episode:")
    for rule in train(trajs).rules():
        print(f"  {rule.text}")


def locations_part(root: Path, seeds: list[int]) -> None:
    from robomem.analysis.locations import areas, dedupe, read_memories, suggest
    from robomem.sim.experiment import simulate

    firsts = kinds = cases = right = 0
    for seed in seeds:
        out = root / f"household-{seed}"
        simulate(out, episodes=40, scene="open", household=True, bags=False, seed=seed)
        truth = json.loads((out / "truth.json").read_text())
        memories = read_memories([out])
        stays = dedupe(memories.sightings, memories.manipulations)
        centres = {a["name"]: np.array(a["centre"][:2]) for a in truth["household"]["areas"]}
        episodes = sorted(
            (ep for exp in truth["experiments"] for ep in exp["episodes"]),
            key=lambda ep: ep["step"],
        )
        seen: Counter[tuple[str, str]] = Counter()
        for ep in episodes:
            area_of = {o["name"]: (o["kind"], o["area"]) for o in ep["objects"]}
            seen.update(area_of[s["object"]] for s in ep["sightings"])
        for kind in sorted({k for k, _ in seen}):
            found = areas(stays, kind)
            if not found:
                continue
            best = found[0].centre[:2]
            name = min(centres, key=lambda n: float(np.linalg.norm(centres[n] - best)))
            most = max(n for (k, _), n in seen.items() if k == kind)
            kinds += 1
            firsts += seen[(kind, name)] == most
        by_designator = {s.designator: s for s in memories.sightings}
        ids = {o["name"]: o["id"] for o in truth["household"]["objects"]}
        for move in truth["moves"]:
            if move["from"] == move["to"] or len(move["objects"]) < 2:
                continue
            start = move["between"][1]
            ends = [
                m["between"][1]
                for m in truth["moves"]
                if m["arrangement"] == move["arrangement"] and m["between"][1] > start
            ]
            steps = [ep for ep in episodes if start <= ep["step"] < min(ends, default=10**9)]
            for name in move["objects"]:
                for ep in steps:
                    if any(s["object"] == name for s in ep["sightings"]):
                        break
                    companion = [s for s in ep["sightings"] if s["object"] in move["objects"]]
                    if companion:
                        at = by_designator[companion[0]["designator"]].time
                        answer = suggest(memories, ids[name], at=at)
                        cases += 1
                        if answer.best is not None:
                            gap = np.subtract(answer.best.centre[:2], centres[move["to"]])
                            right += float(np.linalg.norm(gap)) <= 0.15
                        break
    print(f"best search area = the area the kind was seen in most: {firsts} of {kinds} kinds")
    print(
        f"moved with its arrangement, companion seen first: {cases} cases; the first "
        f"suggestion within 0.15 m of the new area in {right}"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        print("\n== outcomes and the success model ==")
        outcomes_part(root, 100 if args.quick else 200)
        print("\n== where objects are ==")
        locations_part(root, [0, 1] if args.quick else [0, 1, 2, 3, 4])


if __name__ == "__main__":
    main()
