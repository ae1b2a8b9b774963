"""Run every fuzz target for a set time; report and keep findings.

    python fuzz/run.py --seconds 600          # make fuzz
    python fuzz/run.py --smoke                # make test's smoke run

The targets: those of ``fuzz/targets.py`` (under atheris, ``fuzz/readers.py``) and the
cargo fuzz targets of the Rust core in ``fuzz/rust`` (``rust-…``: the tf.json reader,
the transform buffer fed arbitrary records, the kinematic chain), built first.
Each target's corpus is ``.fuzz/corpus/<target>`` (not in git), seeded on every run from
small inputs made here: a few written inline, the heads of the bundled examples
(``examples/data``), tiny bags written by robomem's own writer, and, when
``../shared/data`` is beside the checkout, the heads of its logs and datasets. A finding
(libFuzzer's crash, timeout, out-of-memory or leak file) is kept in
``.fuzz/findings/<target>``; the exit status is 1 if any target found one. The targets
run two at a time (this machine's cores), each with ``-timeout=10`` (a hang),
``-rss_limit_mb=2048`` (memory without bound) and ``-max_len`` of its kind.
"""

from __future__ import annotations

import argparse
import gzip
import json
import re
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data"
WORK = ROOT / ".fuzz"
PYTHON_TARGETS = ("owl", "tfjson", "ts", "libras", "bag", "kb_json", "store", "scene")
# cargo fuzz targets of the Rust core (fuzz/rust): built once, run as libFuzzer binaries
RUST_TARGETS = ("rust-tfjson", "rust-tf_buffer", "rust-chain")
TARGETS = PYTHON_TARGETS + RUST_TARGETS
MAX_LEN = {"bag": 16384, "store": 16384, "kb_json": 16384, "rust-tfjson": 16384}
# make test's smoke run: a fixed number of executions from a fixed seed, from the seeds
# in the checkout alone (about 10–30 s a target on the machine of docs/benchmarks.md),
# so that a machine's run explores much what another's does (libFuzzer keeps some
# nondeterminism: the features reached a few per cent apart): found here before CI.
SMOKE_RUNS = {
    "owl": 15_000, "tfjson": 60_000, "ts": 50_000, "libras": 40_000, "bag": 15_000,
    "kb_json": 20_000, "store": 15_000, "scene": 40_000, "rust-tfjson": 150_000,
    "rust-tf_buffer": 500_000, "rust-chain": 600_000,
}  # fmt: skip
RUST_BIN = ROOT / "fuzz" / "rust" / "target" / "x86_64-unknown-linux-gnu" / "release"
HEAD = 8192  # bytes of a large file kept as a seed

TS = b"""# a comment
@problemName Toy
@timeStamps false
@missing false
@univariate false
@dimensions 2
@equalLength true
@seriesLength 3
@classLabel true a b
@data
1,2,3:4,5,6:a
7,8,9:1,1,1:b
"""

OWL = b"""<?xml version="1.0" encoding="utf-8"?>
<!DOCTYPE rdf:RDF [
    <!ENTITY xsd "http://www.w3.org/2001/XMLSchema#" >
    <!ENTITY knowrob "http://knowrob.org/kb/knowrob.owl#" >
    <!ENTITY log "http://knowrob.org/kb/cram_log.owl#" >
]>
<rdf:RDF xmlns:owl="http://www.w3.org/2002/07/owl#"
     xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#"
     xmlns:knowrob="http://knowrob.org/kb/knowrob.owl#">
    <owl:namedIndividual rdf:about="&log;WithFailureHandling_a">
        <rdf:type rdf:resource="&knowrob;CRAMAction"/>
        <knowrob:taskContext rdf:datatype="&xsd;string">GRASP</knowrob:taskContext>
        <knowrob:startTime rdf:resource="&log;timepoint_10"/>
        <knowrob:endTime rdf:resource="&log;timepoint_20.5"/>
        <knowrob:subAction rdf:resource="&log;CRAMAction_b"/>
        <knowrob:caughtFailure rdf:resource="&log;WithFailureHandling_a_failure_1"/>
        <knowrob:objectActedOn rdf:resource="&log;cup_1"/>
    </owl:namedIndividual>
    <owl:namedIndividual rdf:about="&log;CRAMAction_b">
        <rdf:type rdf:resource="&knowrob;CRAMAction"/>
        <knowrob:taskContext rdf:datatype="&xsd;string">REACH</knowrob:taskContext>
        <knowrob:startTime rdf:resource="&log;timepoint_11"/>
        <knowrob:eventFailure rdf:resource="&log;WithFailureHandling_a_failure_1"/>
        <knowrob:taskSuccess rdf:datatype="&xsd;boolean">false</knowrob:taskSuccess>
    </owl:namedIndividual>
</rdf:RDF>
"""

SCENE_JSON = b"""{"frame": "base", "obstacles": [
  {"name": "table", "shape": "box", "size": [1.0, 0.6, 0.05], "position": [0.6, 0, 0.4]},
  {"name": "post", "shape": "cylinder", "radius": 0.05, "length": 1.0,
   "position": [0.3, 0.3, 0.5], "orientation": [0, 0, 0, 1]}]}
"""

SCENE_YAML = b"""frame: base
obstacles:
  - {name: ball, shape: sphere, radius: 0.1, position: [0.5, 0.0, 0.6]}
"""


def _head(path: Path, n: int = HEAD) -> bytes:
    with path.open("rb") as f:
        return f.read(n)


def seeds(*, shared: bool = True) -> dict[str, list[bytes]]:
    """Each target's seed inputs (made afresh, small); ``shared``: with the heads of
    ``../shared/data`` when it is there."""
    import numpy as np

    from robomem.average import stereotype
    from robomem.io.store import write_episodes
    from robomem.io.writers import MotionLog, TransformSample, write_bag
    from robomem.kb import MotionKB
    from robomem.model import Trajectory

    out: dict[str, list[bytes]] = {t: [] for t in TARGETS}
    out["owl"].append(OWL)
    out["ts"].append(TS)
    out["libras"].append(b",".join(b"%.4f" % (0.1 * k) for k in range(90)) + b",3\n")
    out["scene"] += [SCENE_JSON, SCENE_YAML]
    bundled = ROOT / "examples" / "data"
    for owl in sorted(bundled.rglob("*.owl"))[:3]:
        out["owl"].append(_head(owl))
    for tf in sorted(bundled.rglob("tf.json.gz"))[:2]:
        with gzip.open(tf, "rb") as f:
            lines = f.read(64 * 1024).split(b"\n")[:3]
        plain = b"\n".join(lines) + b"\n"
        out["tfjson"] += [plain, gzip.compress(plain)]
    tmp = WORK / "seed-files"
    tmp.mkdir(parents=True, exist_ok=True)
    edge = TransformSample("map", "base", (1.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    arm = TransformSample("base", "hand", (0.0, 0.5, 0.2), (0.0, 0.0, 0.6, 0.8))
    log = MotionLog(static=(arm,), messages=((1_700_000_000_000_000_001, (edge,)),))
    for kind, name, tag in (("rosbag1", "s.bag", b"0"), ("mcap", "s.mcap", b"1"),
                            ("sqlite3", "s.db3", b"2")):  # fmt: skip
        path = write_bag(tmp / name, log, kind=kind)
        out["bag"].append(tag + path.read_bytes())
    traj = Trajectory(
        np.array([0.0, 0.5, 1.0]),
        np.array([[0.0, 0, 0], [0.1, 0, 0.05], [0.3, 0, 0.4]]),
        frame="hand",
        reference="base",
        meta={"task_id": "a", "context": "GRASP", "outcome": "succeeded", "sources": ["x"]},
    )
    store = tmp / "store"
    [part] = write_episodes(store, [traj], mode="overwrite")
    out["store"].append(part.read_bytes())
    kb_path = tmp / "seed.sqlite"
    kb_path.unlink(missing_ok=True)
    with MotionKB(kb_path) as kb:
        kb.add(stereotype([traj, traj], "union"), task="GRASP", frame="hand", reference="base")
        kb.export_json(tmp / "export.json")
    out["kb_json"].append((tmp / "export.json").read_bytes())
    out["rust-tfjson"] = list(out["tfjson"])
    rng = np.random.default_rng(5)  # rows of the tf_buffer target (67 bytes each)
    out["rust-tf_buffer"] = [rng.integers(0, 256, 67 * k, dtype=np.uint8).tobytes() for k in (3, 9)]
    # a chain: 3 joints (the codes), then their origins, axes and limits, a tool, a
    # configuration and a target, as little-endian doubles
    joint = [0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, -2.0, 2.0]
    doubles = np.array(joint * 3 + [0, 0, 0.1, 0, 0, 0, 1] + [0.1, 0.2, 0.3] + [0.2, 0.1, 0.5, 1])
    out["rust-chain"] = [bytes([2, 0, 0, 2]) + doubles.astype("<f8").tobytes()]
    if shared and SHARED.is_dir():
        for owl in sorted((SHARED / "knowrob").rglob("*.owl")):
            out["owl"].append(_head(owl))
        for ts in sorted((SHARED / "motion").rglob("*.ts"))[:1]:
            out["ts"].append(_head(ts, 4096))
        for data in sorted((SHARED / "motion").rglob("*.data"))[:1]:
            out["libras"].append(b"".join(_head(data, 8192).splitlines(keepends=True)[:3]))
    return out


def build_rust() -> None:
    """The Rust targets, with cargo fuzz (``CARGO_FUZZ``, by default the one ``make``
    installs in ``.cargo-tools``): libFuzzer's coverage, no sanitizer (the core's only
    unsafe code, the SIMD kernels, is not reached by these targets)."""
    import os

    cargo_fuzz = os.environ.get("CARGO_FUZZ", str(ROOT / ".cargo-tools" / "bin" / "cargo-fuzz"))
    command = [cargo_fuzz, "fuzz", "build", "--fuzz-dir", str(ROOT / "fuzz" / "rust"), "-O",
               "--sanitizer", "none"]  # fmt: skip
    subprocess.run(command, check=True, cwd=ROOT, timeout=1800)


def _write_seeds(target: str, items: list[bytes], *, fresh: bool) -> Path:
    """The target's corpus folder with the seeds in it; ``fresh``: the seeds alone
    (what earlier runs added is dropped), as the smoke run starts."""
    import shutil

    corpus = WORK / ("smoke" if fresh else "corpus") / target
    if fresh:
        shutil.rmtree(corpus, ignore_errors=True)
    corpus.mkdir(parents=True, exist_ok=True)
    for k, data in enumerate(items):
        (corpus / f"seed-{k:02d}").write_bytes(data)
    return corpus


def run(target: str, corpus: Path, seconds: int, smoke: bool) -> dict[str, object]:
    findings = WORK / "findings" / target
    findings.mkdir(parents=True, exist_ok=True)
    earlier = {p.name for p in findings.iterdir()}  # kept from earlier runs, not this one's
    log = WORK / f"{target}.log"
    if target in RUST_TARGETS:
        start = [str(RUST_BIN / target.removeprefix("rust-"))]
    else:
        start = [sys.executable, str(ROOT / "fuzz" / "readers.py"), target]
    command = [
        *start,
        str(corpus),
        *([f"-runs={SMOKE_RUNS[target]}", "-seed=1"] if smoke else [f"-max_total_time={seconds}"]),
        "-timeout=10",
        "-rss_limit_mb=2048",
        f"-max_len={MAX_LEN.get(target, 8192)}",
        f"-artifact_prefix={findings}/",
        "-print_final_stats=1",
    ]
    import os

    env = {**os.environ, "PYTHONHASHSEED": "0"} if smoke else None
    t0 = time.monotonic()
    with log.open("w") as out:
        done = subprocess.run(
            command,
            stdout=out,
            stderr=subprocess.STDOUT,
            timeout=seconds + 600,
            check=False,
            env=env,
        )
    text = log.read_text(errors="replace")
    # "Done N runs" when the time ran out; libFuzzer's final stats when a finding ended it
    runs = re.findall(r"Done (\d+) runs in", text) or re.findall(
        r"stat::number_of_executed_units: (\d+)", text
    )
    cov = re.findall(r"cov: (\d+) ft: (\d+)", text)
    found = sorted(p.name for p in findings.iterdir() if p.name not in earlier)
    return {
        "target": target,
        "seconds": round(time.monotonic() - t0, 1),
        "executions": int(runs[-1]) if runs else None,
        "coverage_edges": int(cov[-1][0]) if cov else None,
        "features": int(cov[-1][1]) if cov else None,
        "corpus": len(list(corpus.iterdir())),
        "exit": done.returncode,
        "findings": found,
        "log": str(log),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=int, default=600, help="each target's time")
    parser.add_argument(
        "--smoke",
        action="store_true",
        help="make test's run: fixed executions from a fixed seed, no ../shared seeds",
    )
    parser.add_argument("--only", nargs="*", choices=TARGETS, help="these targets only")
    parser.add_argument("--jobs", type=int, default=2, help="targets at once")
    args = parser.parse_args(argv)
    chosen = args.only or list(TARGETS)
    if any(t in RUST_TARGETS for t in chosen):
        build_rust()
    made = seeds(shared=not args.smoke)
    corpora = {t: _write_seeds(t, made[t], fresh=args.smoke) for t in chosen}
    with ThreadPoolExecutor(args.jobs) as pool:
        results = list(pool.map(lambda t: run(t, corpora[t], args.seconds, args.smoke), chosen))
    bad = False
    for r in results:
        finding = r["findings"] or (r["exit"] != 0)
        bad |= bool(finding)
        print(
            f"{r['target']:14s} {r['executions'] or 0:>9,} executions in {r['seconds']:6.1f} s, "
            f"coverage {r['coverage_edges']} edges / {r['features']} features, "
            f"corpus {r['corpus']}: "
            + (f"FINDING {r['findings']} (exit {r['exit']}, {r['log']})" if finding else "none")
        )
    (WORK / "report.json").write_text(json.dumps(results, indent=2) + "\n")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
