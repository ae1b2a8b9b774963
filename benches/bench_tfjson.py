"""tf.json → transform buffer → one frame's trajectory: robomem against a plain Python peer.

robomem: ``read_tfjson`` → ``TransformBuffer.extend`` → ``chain_stamps`` and
         ``lookup_many_ns``: the pose of ``r_wrist_roll_link`` in ``base_link`` at every
         stamp where its chain changed over the whole log.
peer:    ``json.loads`` per line, per-edge arrays, pytransform3d's
         ``TemporalTransformManager`` with one ``NumpyTimeseriesTransform`` per dynamic
         edge and a ``StaticTransform`` per static one, then ``get_transform_at_time`` at
         the same times (the union of the chain's dynamic-edge stamps).

The log is a PR2-like CRAM experiment from ``robomem.samples.generate_experiment``
(50 Hz, one mongoexport document a line, frames with a leading '/'), repeated with its
stamps shifted by the log's duration + 1 s per copy until it holds ``--transforms``
transforms (static documents are kept once). The whole process runs on one CPU.

Targets (from the issue): at least 1,000,000 transforms/s on one core, at least 10× the
peer, at most 100 bytes per stored transform. Run ``python benches/bench_tfjson.py``;
``--quick`` makes a 100k-transform log and times each pipeline once.
"""

from __future__ import annotations

import argparse
import gc
import gzip
import json
import math
import re
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from _common import best_of, machine, pin_to_one_core, timed, vm_rss_bytes

FRAME = "r_wrist_roll_link"
REFERENCE = "base_link"
DEFAULT_TRANSFORMS = 1_000_000
QUICK_TRANSFORMS = 100_000
#: Grasps generated for the base log; larger logs repeat it (generation is pure Python).
BASE_GRASPS = 40
#: The peer runs on a prefix of at most this many transforms (it is slow), and the ratio
#: compares per-transform rates on that same prefix.
PEER_TRANSFORMS = 250_000
INT64 = np.iinfo(np.int64)

TARGET_RATE = 1_000_000.0
TARGET_RATIO = 10.0
TARGET_BYTES = 100.0

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
_DATE = re.compile(rb'\{"\$date":(\d+)\}')


# --------------------------------------------------------------------------- the log


@dataclass(frozen=True)
class Log:
    plain: Path
    gz: Path
    transforms: int


def _count(path: Path) -> int:
    from robomem.io.tfjson import read_tfjson

    return len(read_tfjson(path))


def _write(lines: list[bytes], plain: Path) -> Log:
    data = b"\n".join(lines) + b"\n"
    plain.write_bytes(data)
    gz = plain.with_name(plain.name + ".gz")
    gz.write_bytes(gzip.compress(data, compresslevel=6, mtime=0))
    return Log(plain, gz, _count(plain))


def make_log(workdir: Path, n_transforms: int) -> Log:
    """Write ``tf.json`` and ``tf.json.gz`` holding at least ``n_transforms`` transforms."""
    from robomem.io.tfjson import read_tfjson
    from robomem.samples import generate_experiment

    base_dir = workdir / "experiment"
    grasps = 1
    probe = workdir / "probe"
    generate_experiment(probe, n_grasps=2, seed=0)
    per_grasp = _count(probe / "tf.json.gz") / 2
    grasps = max(1, min(BASE_GRASPS, math.ceil(n_transforms / per_grasp)))
    generate_experiment(base_dir, n_grasps=grasps, seed=0)
    records = read_tfjson(base_dir / "tf.json.gz")
    base_lines = gzip.decompress((base_dir / "tf.json.gz").read_bytes()).splitlines()
    base_lines = [line for line in base_lines if line.strip()]
    dynamic_lines = [line for line in base_lines if b'"__topic":"/tf_static"' not in line]
    n_static = int(np.count_nonzero(records.is_static))
    n_dynamic = len(records) - n_static
    copies = max(1, math.ceil((n_transforms - n_static) / n_dynamic))
    stamps = records.stamps
    shift_ms = (int(stamps.max()) - int(stamps.min())) // 1_000_000 + 1000

    lines = list(base_lines)
    for copy in range(1, copies):
        offset = copy * shift_ms

        def shifted(match: re.Match[bytes], offset: int = offset) -> bytes:
            return b'{"$date":%d}' % (int(match.group(1)) + offset)

        lines.extend(_DATE.sub(shifted, line) for line in dynamic_lines)
    log = _write(lines, workdir / "tf.json")
    print(
        f"log: generate_experiment(n_grasps={grasps}, seed=0) = {len(records):,} transforms "
        f"in {len(base_lines):,} lines, ×{copies} with stamps shifted by {shift_ms / 1000:.0f} s "
        f"→ {log.transforms:,} transforms, {log.plain.stat().st_size / 1e6:.0f} MB plain, "
        f"{log.gz.stat().st_size / 1e6:.0f} MB gzip"
    )
    return log


def prefix_log(log: Log, n_transforms: int) -> Log:
    """The first lines of ``log`` holding about ``n_transforms`` transforms."""
    kept: list[bytes] = []
    count = 0
    with log.plain.open("rb") as f:
        for line in f:
            if count >= n_transforms:
                break
            kept.append(line.rstrip(b"\n"))
            count += line.count(b'"child_frame_id"')
    return _write(kept, log.plain.with_name("tf-prefix.json"))


# --------------------------------------------------------------------------- pipelines


@dataclass
class Trajectory:
    transforms: int
    times_ns: IntArray
    matrices: FloatArray  # shape (n_times, 4, 4): FRAME in REFERENCE


def run_robomem(path: Path) -> Trajectory:
    from robomem._core import TransformBuffer
    from robomem.io.tfjson import read_tfjson

    records = read_tfjson(path)
    buffer = TransformBuffer()
    buffer.extend(records)
    stamps = buffer.chain_stamps(FRAME, REFERENCE, int(INT64.min), int(INT64.max))
    poses = buffer.lookup_many_ns(FRAME, REFERENCE, stamps)
    return Trajectory(len(records), stamps, poses)


def robomem_stages(path: Path) -> dict[str, float]:
    """Seconds of each stage of ``run_robomem``, for finding where the time goes."""
    from robomem._core import TransformBuffer
    from robomem.io.tfjson import read_tfjson

    t_read, records = timed(lambda: read_tfjson(path))
    buffer = TransformBuffer()
    t_extend, _ = timed(lambda: buffer.extend(records))
    t_stamps, stamps = timed(
        lambda: buffer.chain_stamps(FRAME, REFERENCE, int(INT64.min), int(INT64.max))
    )
    t_lookup, _ = timed(lambda: buffer.lookup_many_ns(FRAME, REFERENCE, stamps))
    return {
        "read_tfjson": t_read,
        "extend": t_extend,
        "chain_stamps": t_stamps,
        f"lookup_many_ns ({len(stamps):,} poses)": t_lookup,
    }


def run_peer(path: Path) -> Trajectory:
    """The straightforward Python pipeline: json + pytransform3d."""
    from pytransform3d.transform_manager import (
        NumpyTimeseriesTransform,
        StaticTransform,
        TemporalTransformManager,
    )
    from pytransform3d.transformations import transform_from_pq

    opener: Any = gzip.open if path.suffix == ".gz" else open
    series: dict[tuple[str, str], tuple[list[int], list[list[float]]]] = {}
    statics: dict[tuple[str, str], list[float]] = {}
    count = 0
    with opener(path, "rb") as f:
        for line in f:
            if not line.strip():
                continue
            doc = json.loads(line)
            is_static = doc.get("__topic") == "/tf_static"
            for t in doc["transforms"]:
                header = t["header"]
                key = (t["child_frame_id"].lstrip("/"), header["frame_id"].lstrip("/"))
                tr = t["transform"]["translation"]
                ro = t["transform"]["rotation"]
                # pytransform3d's pq is (x, y, z, qw, qx, qy, qz); ROS gives x, y, z, w.
                pq = [tr["x"], tr["y"], tr["z"], ro["w"], ro["x"], ro["y"], ro["z"]]
                count += 1
                if is_static:
                    statics[key] = pq
                    continue
                entry = series.get(key)
                if entry is None:
                    entry = series[key] = ([], [])
                entry[0].append(header["stamp"]["$date"])
                entry[1].append(pq)

    manager = TemporalTransformManager()
    times_s: dict[tuple[str, str], FloatArray] = {}
    for (child, parent), (stamps_ms, pqs) in series.items():
        times = np.asarray(stamps_ms, dtype=np.float64) / 1e3
        times_s[child, parent] = times
        # add_transform(A, B, A2B): the ROS transform is child2parent.
        manager.add_transform(child, parent, NumpyTimeseriesTransform(times, np.asarray(pqs)))
    for (child, parent), pq in statics.items():
        manager.add_transform(child, parent, StaticTransform(transform_from_pq(np.asarray(pq))))

    # The query times: every stamp of a dynamic edge between the two frames.
    parent_of = dict([*series, *statics])

    def ancestry(frame: str) -> list[str]:
        up = [frame]
        while up[-1] in parent_of:
            up.append(parent_of[up[-1]])
        return up

    up_frame, up_reference = ancestry(FRAME), ancestry(REFERENCE)
    common = next(a for a in up_frame if a in up_reference)
    chain = up_frame[: up_frame.index(common)] + up_reference[: up_reference.index(common)]
    dynamic = [times_s[c, parent_of[c]] for c in chain if (c, parent_of[c]) in times_s]
    query = np.unique(np.concatenate(dynamic))
    matrices = manager.get_transform_at_time(FRAME, REFERENCE, query)
    return Trajectory(count, np.rint(query * 1e9).astype(np.int64), matrices)


def matrices_from_poses(poses: FloatArray) -> FloatArray:
    """4x4 matrices, shape (n, 4, 4), from robomem poses (n, 7) ``[x, y, z, qx, qy, qz, qw]``."""
    from pytransform3d.trajectories import transforms_from_pqs

    pqs = np.concatenate([poses[:, :3], poses[:, 6:7], poses[:, 3:6]], axis=1)
    return np.asarray(transforms_from_pqs(pqs))


# --------------------------------------------------------------------------- memory


def memory_probe(path: Path) -> dict[str, float]:
    """Memory of a buffer built from ``path``, in a process that did nothing else."""
    from robomem._core import TransformBuffer
    from robomem.io.tfjson import read_tfjson

    gc.collect()
    rss_before = vm_rss_bytes()
    records = read_tfjson(path)
    buffer = TransformBuffer()
    buffer.extend(records)
    n_records = len(records)
    del records
    gc.collect()
    rss_after = vm_rss_bytes()
    return {
        "records": n_records,
        "stored": len(buffer),
        "memory_bytes": buffer.memory_bytes(),
        "rss_growth": rss_after - rss_before,
        # VmHWM, not ru_maxrss: the latter can carry the parent's peak across the spawn.
        "max_rss": _vm_hwm_bytes(),
    }


def _vm_hwm_bytes() -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
    return 0


def measure_memory(path: Path) -> dict[str, float]:
    out = subprocess.run(
        [sys.executable, __file__, "--memory-probe", str(path)],
        capture_output=True,
        text=True,
        check=True,
    )
    result: dict[str, float] = json.loads(out.stdout)
    return result


# --------------------------------------------------------------------------- report


def verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def compare(ours: Trajectory, peer: Trajectory, log: Log) -> tuple[float, float, float]:
    """Max |difference| of the translations (m) and rotation matrices, overall and at
    the once-a-second complete dumps (where no edge is interpolated)."""
    # The peer's times are float seconds (≈ 0.2 µs resolution at unix times of 2014).
    same = len(ours.times_ns) == len(peer.times_ns) and np.allclose(
        ours.times_ns, peer.times_ns, rtol=0, atol=1_000
    )
    if not same:
        raise RuntimeError(
            f"query times differ: robomem {len(ours.times_ns)}, peer {len(peer.times_ns)}"
        )
    if ours.transforms != peer.transforms:
        raise RuntimeError(f"transform counts differ: {ours.transforms} vs {peer.transforms}")
    diff = np.abs(ours.matrices - peer.matrices)
    translation = float(diff[:, :3, 3].max())
    rotation = float(diff[:, :3, :3].max())
    # Complete dumps are at whole seconds of the generator's clock (1000 ms apart).
    dumps = np.flatnonzero((ours.times_ns - ours.times_ns[0]) % 1_000_000_000 == 0)
    at_dumps = float(diff[dumps].max()) if dumps.size else float("nan")
    return translation, rotation, at_dumps


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--transforms", type=int, default=None, help="log size (≈ 1,000,000)")
    parser.add_argument("--quick", action="store_true", help="100k transforms, one repeat")
    parser.add_argument("--repeats", type=int, default=None, help="best of N timings")
    parser.add_argument(
        "--peer-transforms",
        type=int,
        default=PEER_TRANSFORMS,
        help="run the peer on a prefix of this many transforms (0: the whole log)",
    )
    parser.add_argument("--memory-probe", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)

    pinning = pin_to_one_core()
    if args.memory_probe is not None:
        print(json.dumps(memory_probe(args.memory_probe)))
        return 0

    n_transforms = args.transforms or (QUICK_TRANSFORMS if args.quick else DEFAULT_TRANSFORMS)
    repeats = args.repeats or (1 if args.quick else 3)
    import pytransform3d

    info = machine()
    print("bench_tfjson: tf.json → TransformBuffer → trajectory of", FRAME, "in", REFERENCE)
    print(
        f"machine: {info.get('Model name', '?')}, {info.get('CPU(s)', '?')} CPUs, "
        f"{info['Memory']}; Python {info['Python']}, numpy {np.__version__}, "
        f"pytransform3d {pytransform3d.__version__}, {info['rustc']}"
    )
    print(f"one core: {pinning}; best of {repeats}")

    with tempfile.TemporaryDirectory(prefix="robomem-bench-tfjson-") as tmp:
        log = make_log(Path(tmp), n_transforms)
        rows: list[tuple[str, int, float]] = []

        for label, path in (("plain", log.plain), ("gzip", log.gz)):
            run_robomem(path)  # warm the page cache and the allocator
            seconds, ours = best_of(repeats, lambda path=path: run_robomem(path))
            rows.append((f"robomem, {label}", ours.transforms, seconds))
        stages = robomem_stages(log.plain)

        peer_log = log
        if 0 < args.peer_transforms < log.transforms:
            peer_log = prefix_log(log, args.peer_transforms)
        peer_rows: dict[str, tuple[int, float, float]] = {}
        checks: list[tuple[float, float, float]] = []
        for label, path in (("plain", peer_log.plain), ("gzip", peer_log.gz)):
            peer_seconds, peer = timed(lambda path=path: run_peer(path))
            ours_seconds, ours = best_of(repeats, lambda path=path: run_robomem(path))
            ours.matrices = matrices_from_poses(ours.matrices)
            checks.append(compare(ours, peer, peer_log))
            peer_rows[label] = (peer.transforms, peer_seconds, ours_seconds)
        memory = measure_memory(log.plain)

    print()
    print("stages of robomem on the plain log (one run):")
    for name, seconds in stages.items():
        print(f"  {name:<32} {seconds:8.3f} s  ({log.transforms / seconds:>13,.0f} transforms/s)")

    prefix_note = "" if peer_log is log else " (prefix)"
    print()
    header = f"{'pipeline':<34} {'transforms':>11} {'seconds':>9} {'transforms/s':>13} {'ratio':>7}"
    print(header)
    print("-" * len(header))
    ratios: list[float] = []
    for name, n, seconds in rows:
        print(f"{name:<34} {n:>11,} {seconds:>9.3f} {n / seconds:>13,.0f} {'':>7}")
    for label, (n, peer_seconds, ours_seconds) in peer_rows.items():
        ratio = peer_seconds / ours_seconds
        ratios.append(ratio)
        print(
            f"{'robomem, ' + label + prefix_note:<34} {n:>11,} {ours_seconds:>9.3f} "
            f"{n / ours_seconds:>13,.0f} {ratio:>6.1f}x"
        )
        print(
            f"{'json+pytransform3d, ' + label + prefix_note:<34} {n:>11,} {peer_seconds:>9.3f} "
            f"{n / peer_seconds:>13,.0f} {1.0:>6.1f}x"
        )
    print("ratio = peer seconds / robomem seconds on the same file in this run")

    print()
    for (translation, rotation, at_dumps), label in zip(checks, peer_rows, strict=True):
        print(
            f"robomem vs pytransform3d ({label}): max |Δ| translation {translation:.2e} m, "
            f"rotation matrix {rotation:.2e}; at complete dumps {at_dumps:.2e}"
        )
    print("  (between an edge's stamps robomem lerps + slerps, pytransform3d uses ScLERP)")

    stored = memory["stored"]
    bytes_per = memory["memory_bytes"] / stored
    rss_per = memory["rss_growth"] / stored
    print()
    print(
        f"memory: {stored:,.0f} stored transforms ({memory['records']:,.0f} records); "
        f"memory_bytes {memory['memory_bytes'] / 1e6:.1f} MB = {bytes_per:.1f} B/transform; "
        f"RSS growth (records freed) {memory['rss_growth'] / 1e6:.1f} MB = "
        f"{rss_per:.1f} B/transform; peak RSS {memory['max_rss'] / 1e6:.0f} MB"
    )

    # The targets are set for tf.json as the seed logged it (plain text); gzip input is
    # measured against the same figures and reported, but does not decide the verdict.
    plain_rate = next(n / s for name, n, s in rows if name.endswith("plain"))
    gzip_rate = next(n / s for name, n, s in rows if name.endswith("gzip"))
    plain_ratio, gzip_ratio = ratios
    worst_bytes = max(bytes_per, rss_per)
    results = [
        (f"≥ {TARGET_RATE:,.0f} transforms/s on one core", plain_rate >= TARGET_RATE),
        (f"≥ {TARGET_RATIO:.0f}× json+pytransform3d", plain_ratio >= TARGET_RATIO),
        (f"≤ {TARGET_BYTES:.0f} bytes per stored transform", worst_bytes <= TARGET_BYTES),
    ]
    print()
    print("targets (plain tf.json):")
    figures = [f"{plain_rate:,.0f}/s", f"{plain_ratio:.1f}×", f"worst {worst_bytes:.1f} B"]
    for (target, ok), figure in zip(results, figures, strict=True):
        print(f"  {target:<44} {figure:>18}  {verdict(ok)}")
    print(
        f"gzip input, same figures: {gzip_rate:,.0f}/s "
        f"({verdict(gzip_rate >= TARGET_RATE)}), {gzip_ratio:.1f}× "
        f"({verdict(gzip_ratio >= TARGET_RATIO)}); reported, not a verdict"
    )
    return 0 if all(ok for _, ok in results) else 1


if __name__ == "__main__":
    sys.exit(main())
