"""Run every ``benches/bench_*.py`` in turn, each in its own process, and report.

``python benches/run.py [--quick] [bench names…]``: options after the names (``--quick``)
are passed to every bench. Each bench runs as ``python benches/bench_x.py`` with this
interpreter, so one bench's imports, allocator state or thread pools cannot colour the
next one's figures. Exit status 0 when every bench exited 0; otherwise 1 (a bench
crashed, or reported a missed target by a non-zero exit status, as bench_owl and
bench_tfjson do).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

BENCHES = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="benches to run (default: all), e.g. tfjson")
    parser.add_argument("--quick", action="store_true", help="passed on to every bench")
    args = parser.parse_args(argv)

    found = sorted(BENCHES.glob("bench_*.py"))
    if args.names:
        wanted = {n.removeprefix("bench_").removesuffix(".py") for n in args.names}
        found = [p for p in found if p.stem.removeprefix("bench_") in wanted]
        missing = wanted - {p.stem.removeprefix("bench_") for p in found}
        if missing:
            print(f"no such bench: {', '.join(sorted(missing))}", file=sys.stderr)
            return 1
    passthrough = ["--quick"] if args.quick else []

    outcomes: list[tuple[str, int, float]] = []
    for path in found:
        print(f"\n{'=' * 78}\n{path.name}\n{'=' * 78}", flush=True)
        start = time.perf_counter()
        rc = subprocess.run([sys.executable, str(path), *passthrough], check=False).returncode
        outcomes.append((path.name, rc, time.perf_counter() - start))

    print(f"\n{'=' * 78}\nsummary\n{'=' * 78}")
    for name, rc, seconds in outcomes:
        if rc == 0:
            what = "ok"
        elif rc > 0:
            what = f"FAILED: exit status {rc} (a crash, or a missed target: see its output)"
        else:
            what = f"FAILED: killed by signal {-rc}"
        print(f"{name:<24} {seconds:7.1f} s  {what}")
    return 0 if all(rc == 0 for _, rc, _ in outcomes) else 1


if __name__ == "__main__":
    sys.exit(main())
