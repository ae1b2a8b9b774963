"""The stores under faults: kill -9 at random moments, two writers at once, a full disk.

``kill -9`` runs: ``ROBOMEM_FAULT_RUNS`` each (10 in ``make test``, 50 in
``make test-faults``) of ingest, learn and KB import, each in a process of its own
killed at a moment drawn (seeded) uniformly over the time a whole run takes (measured
first) in half the runs, and in the other half over where the writing is: the last
fifth of the run for ingest and import, the time from its first stored motion to its
end for learn. Each failure names its run and moment. After each kill, every store
opens, passes its own consistency check and holds everything the process had reported
written.

The full disk is ``RLIMIT_FSIZE``: the kernel refuses to let the process grow any file
past the limit (Python ignores the SIGXFSZ that comes with it, so the write fails with
EFBIG), which is what a full disk does to a write.
"""

from __future__ import annotations

import json
import os
import random
import resource
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from robomem.errors import StoreBusyError
from robomem.io.store import check_store, read_episodes, write_episodes, writing
from robomem.kb import MotionKB
from robomem.model import Trajectory

ROOT = Path(__file__).resolve().parents[1]
SIM = ROOT / "examples" / "data" / "sim"
RUNS = int(os.environ.get("ROBOMEM_FAULT_RUNS", "10"))
INGEST = ["--task", "GRASP", "--frame", "panda_hand", "--reference", "panda_link0"]
CLI = [sys.executable, "-c", "from robomem.cli import main; main()"]


def experiments() -> list[str]:
    return [str(p) for p in sorted(SIM.iterdir()) if (p / "task_log.owl").exists()]


def episodes(n: int, *, groups: int = 1, seed: int = 0) -> list[Trajectory]:
    """``n`` noisy straight reaches a group, with outcomes and sources."""
    rng = np.random.default_rng(seed)
    u = np.linspace(0, 1, 60)[:, np.newaxis]
    out = []
    for g in range(groups):
        for k in range(n):
            end = np.array([0.4, 0.1 * (k % 2), 0.2 + 0.01 * g])
            out.append(
                Trajectory(
                    np.arange(60) * 0.02,
                    u * end + rng.normal(scale=0.001, size=(60, 3)),
                    frame="hand",
                    reference="base",
                    meta={
                        "task_id": f"g{g}-{k}",
                        "context": f"TASK{g:02d}",
                        "outcome": "succeeded",
                        "sources": [f"log{g}.owl"],
                    },
                )
            )
    return out


def moments(rng: random.Random, whole: float) -> list[float]:
    """When to kill each run: over the whole job, then over its last fifth, in turn."""
    return [
        rng.uniform(0.0, whole) if run % 2 == 0 else rng.uniform(0.8 * whole, 1.02 * whole)
        for run in range(RUNS)
    ]


def timed(command: list[str], **kwargs: Any) -> tuple[float, subprocess.CompletedProcess[str]]:
    t0 = time.monotonic()
    done = subprocess.run(command, capture_output=True, text=True, timeout=600, **kwargs)
    return time.monotonic() - t0, done


def killed_at(command: list[str], delay: float, *, after: str | None = None) -> str:
    """Run ``command``, SIGKILL it ``delay`` seconds after it starts (or after it prints
    a line starting with ``after``) if it is still running; its stdout."""
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    assert proc.stdout is not None
    seen = ""
    if after is not None:
        for line in proc.stdout:
            seen += line
            if line.startswith(after):
                break
    try:
        proc.wait(timeout=delay)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGKILL)
    out, _ = proc.communicate(timeout=60)
    return seen + out


# --- kill -9 ------------------------------------------------------------------------------


def test_ingest_killed_at_random_moments(tmp_path: Path) -> None:
    whole, done = timed([*CLI, "ingest", *experiments(), *INGEST, "-o", tmp_path / "whole"])
    assert done.returncode == 0, done.stderr
    want = {t.meta["task_id"]: t for t in read_episodes(tmp_path / "whole")}
    outcomes = {"nothing": 0, "all": 0}
    for run, delay in enumerate(moments(random.Random(21), whole)):
        store = tmp_path / f"run-{run}"
        said = killed_at([*CLI, "ingest", *experiments(), *INGEST, "-o", str(store)], delay)
        where = f"run {run}, killed after {delay:.2f} s"
        if not (store / "_robomem_store.json").exists():
            assert "wrote" not in said, where
            outcomes["nothing"] += 1
            continue
        assert check_store(store) == [], where
        got = {t.meta["task_id"]: t for t in read_episodes(store)}
        # one ingest is one part: all of it or none of it, and all of it if it said so
        assert len(got) in (0, len(want)), where
        if f"wrote {len(want)} trajectories" in said:
            assert len(got) == len(want), where
        for key, t in got.items():
            assert np.array_equal(t.positions, want[key].positions), where
        outcomes["all" if got else "nothing"] += 1
    print(f"ingest killed {RUNS} times: {outcomes}")


LEARN = textwrap.dedent(
    """
    import sys
    from robomem.kb import MotionKB
    from robomem.learn import learn
    with MotionKB(sys.argv[2]) as kb:
        learn(sys.argv[1], kb, on_stored=lambda m, label, n: print("stored", m.id, m.task,
              flush=True))
    """
)


def test_learn_killed_at_random_moments(tmp_path: Path) -> None:
    store = tmp_path / "episodes"
    write_episodes(store, episodes(6, groups=40))
    # The whole job, and how long it stores for (from its first motion to its end).
    t0 = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-c", LEARN, str(store), str(tmp_path / "whole.sqlite")],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    first = next(line for line in proc.stdout if line.startswith("stored"))
    t1 = time.monotonic()
    proc.communicate(timeout=300)
    whole, storing = time.monotonic() - t0, time.monotonic() - t1
    assert proc.returncode == 0 and first
    with MotionKB(tmp_path / "whole.sqlite", readonly=True) as kb:
        per_group = {m.task: 0 for m in kb.list()}
        for m in kb.list():
            per_group[m.task] += 1
    groups_held: list[int] = []
    rng = random.Random(22)
    for run in range(RUNS):
        # in turn: over the whole job, and over the time it stores (after its first motion)
        after = None if run % 2 == 0 else "stored"
        delay = rng.uniform(0.0, whole if after is None else storing)
        path = tmp_path / f"run-{run}.sqlite"
        said = killed_at([sys.executable, "-c", LEARN, str(store), str(path)], delay, after=after)
        where = f"run {run}, killed {delay:.2f} s after {after or 'its start'}"
        reported = {int(line.split()[1]) for line in said.splitlines() if line.startswith("stored")}
        if not path.exists():
            assert not reported, where
            groups_held.append(0)
            continue
        with MotionKB(path, readonly=True) as kb:
            assert kb.check() == [], where
            held = kb.list()
            assert reported <= {m.id for m in held}, where
            counts: dict[str, int] = {}
            for m in held:
                counts[m.task] = counts.get(m.task, 0) + 1
            # whole groups only: each as many motions as the whole run stored for it
            assert all(per_group[task] == n for task, n in counts.items()), where
            groups_held.append(len(counts))
    print(f"learn killed {RUNS} times: groups held {groups_held} of {len(per_group)}")


IMPORT = textwrap.dedent(
    """
    import sys
    from robomem.kb import MotionKB
    with MotionKB(sys.argv[2]) as kb:
        ids = kb.import_json(sys.argv[1])
        print("imported", len(ids), flush=True)
    """
)


def test_import_killed_at_random_moments(tmp_path: Path) -> None:
    store = tmp_path / "episodes"
    write_episodes(store, episodes(4, groups=40))
    from robomem.learn import learn

    with MotionKB(tmp_path / "source.sqlite") as kb:
        learn(store, kb)
        exported = tmp_path / "export.json"
        n = kb.export_json(exported)
    assert n > 0
    whole, done = timed([sys.executable, "-c", IMPORT, str(exported), str(tmp_path / "w.sqlite")])
    assert done.returncode == 0, done.stderr
    outcomes = {"nothing": 0, "all": 0}
    for run, delay in enumerate(moments(random.Random(23), whole)):
        path = tmp_path / f"run-{run}.sqlite"
        MotionKB(path).close()  # an empty KB, before the import
        said = killed_at([sys.executable, "-c", IMPORT, str(exported), str(path)], delay)
        where = f"run {run}, killed after {delay:.2f} s"
        with MotionKB(path, readonly=True) as kb:
            assert kb.check() == [], where
            assert len(kb) in (0, n), where  # one transaction: all or nothing
            if f"imported {n}" in said:
                assert len(kb) == n, where
            outcomes["all" if len(kb) else "nothing"] += 1
    print(f"import of {n} motions killed {RUNS} times: {outcomes}")


# --- two writers at once ------------------------------------------------------------------


def test_two_ingests_into_one_store_take_turns(tmp_path: Path) -> None:
    store = tmp_path / "episodes"
    command = [*CLI, "ingest", *experiments(), *INGEST, "-o", str(store)]
    procs = [
        subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [err for _, err in outs]
    assert check_store(store) == []
    _, alone = timed([*CLI, "ingest", *experiments(), *INGEST, "-o", str(tmp_path / "alone")])
    assert alone.returncode == 0, alone.stderr
    want = sorted(t.meta["task_id"] for t in read_episodes(tmp_path / "alone"))
    assert sorted(t.meta["task_id"] for t in read_episodes(store)) == want  # each once
    said = " ".join(" ".join(out.split()) for out, _ in outs)
    # one wrote them all; the other found them stored (it waited, then read the store)
    assert said.count(f"wrote {len(want)} trajectories") == 1
    assert f"skipped {len(want)} already in the store" in said


def test_a_writer_that_waits_too_long_is_told_the_store_is_busy(tmp_path: Path) -> None:
    store = tmp_path / "episodes"
    write_episodes(store, episodes(2))
    before = sorted(p.name for p in store.iterdir())
    script = textwrap.dedent(
        f"""
        import sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from test_store_faults import episodes
        from robomem.errors import StoreBusyError
        from robomem.io.store import write_episodes
        try:
            write_episodes({str(store)!r}, episodes(3, seed=1, groups=2), timeout=0.3)
        except StoreBusyError as exc:
            print(exc)
        """
    )
    with writing(store):  # this process is writing it
        done = subprocess.run(
            [sys.executable, "-c", script], capture_output=True, text=True, timeout=120
        )
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f"{store} is busy: another process is writing it (waited 0.3 s")
    assert "nothing was written" in done.stdout
    assert sorted(p.name for p in store.iterdir()) == before
    with pytest.raises(StoreBusyError):  # the same from another thread of this process
        import threading

        ready, release = threading.Event(), threading.Event()

        def hold() -> None:
            with writing(store):
                ready.set()
                release.wait(30)

        holder = threading.Thread(target=hold)
        holder.start()
        ready.wait(30)
        try:
            write_episodes(store, episodes(1, seed=2), timeout=0.2)
        finally:
            release.set()
            holder.join()


def test_two_learns_into_one_kb_both_finish_whole(tmp_path: Path) -> None:
    store = tmp_path / "episodes"
    write_episodes(store, episodes(6, groups=20))
    path = tmp_path / "kb.sqlite"
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", LEARN, str(store), str(path)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(2)
    ]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [err for _, err in outs]
    reported = [
        [int(line.split()[1]) for line in out.splitlines() if line.startswith("stored")]
        for out, _ in outs
    ]
    with MotionKB(path, readonly=True) as kb:
        assert kb.check() == []
        held = sorted(m.id for m in kb.list())
    # Both learned everything, nothing lost or stored twice: each run's ids, disjoint,
    # make up the KB, and each run stored as many as the other.
    assert len(reported[0]) == len(reported[1]) > 0
    assert not set(reported[0]) & set(reported[1])
    assert sorted(reported[0] + reported[1]) == held


def test_a_kb_writer_that_waits_too_long_is_told_it_is_busy(tmp_path: Path) -> None:
    path = tmp_path / "kb.sqlite"
    MotionKB(path).close()
    import sqlite3

    holder = sqlite3.connect(path, isolation_level=None)
    holder.execute("BEGIN IMMEDIATE")  # another writer, in the middle of its transaction
    try:
        from robomem.average import stereotype

        with MotionKB(path, timeout=0.2) as kb:
            before = len(kb)
            with pytest.raises(StoreBusyError, match=r"is busy: .*waited 0.2 s.*nothing"):
                kb.add(stereotype(episodes(2), "union"), task="T", frame="hand", reference="base")
    finally:
        holder.execute("ROLLBACK")
        holder.close()
    with MotionKB(path, readonly=True) as kb:
        assert len(kb) == before


# --- a full disk --------------------------------------------------------------------------


def _limit_files(limit: int) -> Any:
    def apply() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return apply


def test_ingest_on_a_full_disk_leaves_the_store_as_it_was(tmp_path: Path) -> None:
    store = tmp_path / "episodes"
    write_episodes(store, episodes(3))
    before = {p.name: p.read_bytes() for p in store.iterdir()}
    done = subprocess.run(
        [*CLI, "ingest", *experiments(), *INGEST, "-o", str(store)],
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=_limit_files(20_000),  # the new part needs about 200 kB
    )
    assert done.returncode == 1, done.stdout
    said = " ".join(done.stderr.split())
    assert said.startswith(
        f"error: cannot write the episode store {store}: [Errno 27] File too large"
    )
    assert {p.name: p.read_bytes() for p in store.iterdir()} == before
    assert check_store(store) == []


def test_kb_import_on_a_full_disk_leaves_the_kb_as_it_was(tmp_path: Path) -> None:
    write_episodes(tmp_path / "episodes", episodes(4, groups=30))
    from robomem.learn import learn

    with MotionKB(tmp_path / "source.sqlite") as kb:
        learn(tmp_path / "episodes", kb)
        kb.export_json(tmp_path / "export.json")
    path = tmp_path / "kb.sqlite"
    MotionKB(path).close()
    size = path.stat().st_size
    script = textwrap.dedent(
        f"""
        from robomem.errors import StoreError
        from robomem.kb import MotionKB
        with MotionKB({str(path)!r}) as kb:
            try:
                kb.import_json({str(tmp_path / "export.json")!r})
            except StoreError as exc:
                print(type(exc).__name__, exc)
        """
    )
    done = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        timeout=120,
        preexec_fn=_limit_files(size + 8192),
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f"StoreError {path}: cannot be written ("), done.stdout
    with MotionKB(path, readonly=True) as kb:
        assert kb.check() == [] and len(kb) == 0
    assert json.loads((tmp_path / "export.json").read_text())["motions"]
