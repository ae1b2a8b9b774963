"""Reading /tf from ROS bags: robomem against rosbags itself, in the same run.

robomem: ``read_bag_tf`` + building a ``TransformBuffer`` from the records.
peer:    ``rosbags.highlevel.AnyReader``, deserialising every message on /tf and
         /tf_static and reading each transform's stamp, frames, translation and rotation.

Both read the same sample bags from ``../shared/data/bags`` (skipped when absent). Each
timing is the best of several interleaved repeats; the ratio is robomem / peer (the target
is at most 1.5).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

BAGS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "bags"
SAMPLES = ("tf_example.bag", "tf_example", "nav2_turtlebot.mcap")
TOPICS = ("/tf", "/tf_static")
REPEATS = 7


def run_robomem(path: Path) -> int:
    from robomem._core import TransformBuffer
    from robomem.io import bags

    # Cold: the peer cannot reuse generated deserialisers across runs, so neither do we.
    bags._typestore_for.cache_clear()
    records = bags.read_bag_tf(path)
    buffer = TransformBuffer()
    buffer.extend(records)
    return len(records)


def run_rosbags(path: Path) -> int:
    from rosbags.highlevel import AnyReader

    count = 0
    checksum = 0.0
    with AnyReader([path]) as reader:
        connections = [c for c in reader.connections if c.topic in TOPICS]
        for connection, _, raw in reader.messages(connections):
            message = reader.deserialize(raw, connection.msgtype)
            for item in message.transforms:  # type: ignore[attr-defined]
                stamp = item.header.stamp.sec * 1_000_000_000 + item.header.stamp.nanosec
                _ = (item.header.frame_id, item.child_frame_id, stamp)
                t = item.transform.translation
                q = item.transform.rotation
                checksum += t.x + t.y + t.z + q.x + q.y + q.z + q.w
                count += 1
    return count


def best_of(funcs: dict[str, Callable[[Path], int]], path: Path) -> dict[str, float]:
    best = dict.fromkeys(funcs, float("inf"))
    for _ in range(REPEATS):
        for name, func in funcs.items():
            start = time.perf_counter()
            func(path)
            best[name] = min(best[name], time.perf_counter() - start)
    return best


def main() -> int:
    if not BAGS.is_dir():
        print(f"bench_bags: skipped, sample bags not found at {BAGS}")
        return 0
    funcs: dict[str, Callable[[Path], int]] = {"robomem": run_robomem, "rosbags": run_rosbags}
    print(f"{'bag':<22} {'transforms':>10} {'robomem ms':>11} {'rosbags ms':>11} {'ratio':>6}")
    worst = 0.0
    for name in SAMPLES:
        path = BAGS / name
        if not path.exists():
            print(f"{name:<22} (missing)")
            continue
        n_ours, n_peer = run_robomem(path), run_rosbags(path)  # warm-up and a sanity check
        if n_ours != n_peer:
            print(f"{name:<22} transform counts differ: robomem {n_ours}, rosbags {n_peer}")
            return 1
        best = best_of(funcs, path)
        ratio = best["robomem"] / best["rosbags"]
        worst = max(worst, ratio)
        print(
            f"{name:<22} {n_ours:>10} {best['robomem'] * 1e3:>11.2f} "
            f"{best['rosbags'] * 1e3:>11.2f} {ratio:>6.2f}"
        )
    print(f"worst ratio robomem/rosbags: {worst:.2f} (target <= 1.5)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
