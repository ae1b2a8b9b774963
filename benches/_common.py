"""Helpers shared by the benches: timing, pinning to one core, memory and the machine."""

from __future__ import annotations

import contextlib
import os
import platform
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

T = TypeVar("T")


def pin_to_one_core() -> str:
    """Run this process (and any thread pool it starts) on one CPU; say which.

    ``RAYON_NUM_THREADS`` only takes effect if set before the Rust extension starts a
    pool, so call this before importing ``robomem``.
    """
    for var in ("RAYON_NUM_THREADS", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
        os.environ[var] = "1"
    if not hasattr(os, "sched_setaffinity"):
        return "RAYON_NUM_THREADS=1 (no sched_setaffinity on this platform: not pinned)"
    cpu = min(os.sched_getaffinity(0))
    # Every thread already running (numpy's BLAS pool starts at import), then the
    # process: threads started later inherit the mask.
    tasks = Path("/proc/self/task")
    for tid in sorted(int(t.name) for t in tasks.iterdir()) if tasks.is_dir() else []:
        with contextlib.suppress(OSError):
            os.sched_setaffinity(tid, {cpu})
    os.sched_setaffinity(0, {cpu})
    try:  # numpy's BLAS pool started before the variables were set: shrink it too
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)
    except ImportError:
        pass
    return (
        f"every thread pinned to CPU {cpu} (sched_setaffinity), "
        "RAYON_NUM_THREADS=OPENBLAS_NUM_THREADS=1"
    )


def timed(run: Callable[[], T]) -> tuple[float, T]:
    """Return ``(seconds, result)`` of one wall-clock run of ``run()``."""
    start = time.perf_counter()
    result = run()
    return time.perf_counter() - start, result


def best_of(repeats: int, run: Callable[[], T]) -> tuple[float, T]:
    """Return the fastest of ``repeats`` timings of ``run()`` and the last result."""
    best = float("inf")
    result: T | None = None
    for _ in range(max(1, repeats)):
        seconds, result = timed(run)
        best = min(best, seconds)
    assert result is not None
    return best, result


def steal_seconds() -> float | None:
    """CPU seconds the hypervisor has taken from this VM since boot, summed over its
    CPUs (the ``steal`` column of ``/proc/stat``); None where there is no such file."""
    try:
        fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()
    except OSError:
        return None
    if fields[0] != "cpu" or len(fields) < 9:
        return None
    return int(fields[8]) / os.sysconf("SC_CLK_TCK")


def vm_rss_bytes() -> int:
    """Resident set size of this process now, from /proc/self/status (0 if unknown)."""
    try:
        text = Path("/proc/self/status").read_text()
    except OSError:
        return 0
    for line in text.splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    return 0


def _command_output(*args: str) -> str:
    try:
        out = subprocess.run(args, capture_output=True, text=True, check=False, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"
    return out.stdout.strip() or "unknown"


def machine() -> dict[str, str]:
    """The machine and toolchain the figures were measured on."""
    info: dict[str, str] = {}
    lscpu = _command_output("lscpu")
    for line in lscpu.splitlines():
        key, _, value = line.partition(":")
        if key.strip() in {"Model name", "CPU(s)", "Thread(s) per core", "Core(s) per socket"}:
            info[key.strip()] = value.strip()
    try:
        pages = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        info["Memory"] = f"{pages / 2**30:.1f} GiB"
    except (ValueError, OSError):
        info["Memory"] = "unknown"
    info["OS"] = platform.platform()
    info["Python"] = platform.python_version()
    info["rustc"] = _command_output("rustc", "--version")
    return info
