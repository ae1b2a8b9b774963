"""robomem on a Dask cluster of 2 worker processes (loopback): the ε-graph and the DTW
matrix bit for bit those of the local run, ingest the same episodes and learn the same
knowledge base, also when a worker is killed in the middle."""

from __future__ import annotations

import itertools
import os
import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from robomem.errors import UsageError
from robomem.shapes.metrics import dtw_neighbors as local_neighbors

distributed = pytest.importorskip("distributed", reason="the dask extra is not installed")

from robomem.distributed import cdist_dtw, connect, dtw_neighbors, row_blocks  # noqa: E402

SIM = Path(__file__).resolve().parents[1] / "examples" / "data" / "sim"
EXPERIMENTS = sorted(p for p in SIM.iterdir() if p.is_dir())
GRASPS = {"task": "GRASP", "frame": "panda_hand", "reference": "panda_link0"}


@pytest.fixture(scope="module")
def client() -> Iterator[Any]:
    cluster = distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",  # its HTTP server: loopback, any free port
        silence_logs=40,
    )
    with cluster, distributed.Client(cluster) as c:
        yield c


def walks(seed: int, n: int, lengths: tuple[int, int]) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [
        np.cumsum(rng.normal(size=(int(rng.integers(*lengths)), 3)), axis=0) * 0.1 for _ in range(n)
    ]


def assert_same_graph(a: Any, b: Any) -> None:
    assert a.shape == b.shape
    np.testing.assert_array_equal(a.indptr, b.indptr)
    np.testing.assert_array_equal(a.indices, b.indices)
    assert a.data.tobytes() == b.data.tobytes()  # the same doubles, bit for bit


@pytest.mark.parametrize(
    ("options", "blocks"),
    [
        ({}, None),
        ({"sakoe_chiba_radius": 5, "squared": True}, 7),
        ({"weights": [1.0, 2.0, 0.5], "symmetric_bound": False}, 1000),
    ],
)
def test_the_graph_of_the_local_run_bit_for_bit(
    client: Any, options: dict[str, Any], blocks: int | None
) -> None:
    series = walks(0, 600, (20, 80))
    eps = 9.0 if options.get("squared") else 2.5
    here, here_stats = local_neighbors(series, eps, return_stats=True, **options)
    assert here.nnz > 600  # some pairs besides the diagonal
    seen: list[tuple[int, int]] = []
    there, there_stats = dtw_neighbors(
        series,
        eps,
        client=client,
        blocks=blocks,
        on_block=lambda done, total: seen.append((done, total)),
        return_stats=True,
        **options,
    )
    assert_same_graph(here, there)
    assert there_stats == here_stats
    total = len(row_blocks(600, min(blocks or 8, 600)))
    assert seen == [(k, total) for k in range(1, total + 1)]


def test_one_series_and_two(client: Any) -> None:
    for series in ([np.zeros((3, 2))], [np.zeros((3, 2)), np.ones((4, 2)) * 0.1]):
        assert_same_graph(local_neighbors(series, 1.0), dtw_neighbors(series, 1.0, client=client))


class Killer:
    """Kills one worker (SIGKILL) at the first progress call; then waits until it is gone
    and the nanny has started another."""

    def __init__(self, client: Any) -> None:
        self.client = client
        self.victim = sorted(client.run(os.getpid).values())[0]
        self.killed: list[int] = []

    def __call__(self, *args: Any) -> None:
        done = next(a for a in args if isinstance(a, int))
        if not self.killed:
            os.kill(self.victim, signal.SIGKILL)
            self.killed.append(done)

    def wait(self) -> None:
        wait_for_replacement(self.client, self.victim)


def test_a_worker_killed_in_the_middle(client: Any) -> None:
    series = walks(1, 1000, (40, 100))
    here = local_neighbors(series, 3.0)
    kill = Killer(client)
    there = dtw_neighbors(series, 3.0, client=client, blocks=16, on_block=kill)
    assert kill.killed and kill.killed[0] < 16  # killed with blocks still to come
    assert_same_graph(here, there)
    kill.wait()


def wait_for_replacement(client: Any, victim: int) -> None:
    deadline = time.monotonic() + 60  # gone (once its nanny has reaped it)
    while time.monotonic() < deadline:
        try:
            os.kill(victim, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        raise AssertionError(f"worker {victim} was not killed")
    client.wait_for_workers(2, timeout=60)  # the nanny started another


@pytest.mark.parametrize("options", [{}, {"sakoe_chiba_radius": 4, "squared": True}])
def test_the_dtw_matrix_of_the_local_run_bit_for_bit(client: Any, options: dict[str, Any]) -> None:
    from robomem.shapes.metrics import cdist_dtw as local_cdist

    series = walks(3, 150, (10, 60))
    here = local_cdist(series, **options)
    seen: list[int] = []
    there = cdist_dtw(
        series, client=client, blocks=5, on_block=lambda d, t: seen.append(t), **options
    )
    assert there.tobytes() == here.tobytes()
    assert seen == [5] * 5
    if not options:  # and against a naive DTW of a few pairs (independent of the core)
        for i, j in ((0, 1), (7, 140), (149, 3)):
            assert there[i, j] == pytest.approx(naive_dtw(series[i], series[j]), rel=1e-12)


def naive_dtw(a: np.ndarray, b: np.ndarray) -> float:
    acc = np.full((len(a) + 1, len(b) + 1), np.inf)
    acc[0, 0] = 0.0
    for i in range(1, len(a) + 1):
        for j in range(1, len(b) + 1):
            cost = float(np.sum((a[i - 1] - b[j - 1]) ** 2))
            acc[i, j] = cost + min(acc[i - 1, j], acc[i, j - 1], acc[i - 1, j - 1])
    return float(np.sqrt(acc[-1, -1]))


def test_row_blocks_cover_the_rows_in_even_shares() -> None:
    for n in (1, 2, 5, 17, 1000):
        for k in (1, 2, 3, 8, 50):
            ranges = row_blocks(n, k)
            assert ranges[0][0] == 0 and ranges[-1][1] == n
            assert all(a < b for a, b in ranges)
            assert all(x[1] == y[0] for x, y in itertools.pairwise(ranges))
            assert len(ranges) <= k
            pairs = [sum(n - 1 - i for i in range(a, b)) for a, b in ranges]
            share = n * (n - 1) / 2 / k
            # within a row of the even share (a block ends at the row that reaches it)
            assert max(pairs) <= share + (n - 1) + 1e-9
    assert row_blocks(0, 3) == []
    with pytest.raises(UsageError):
        row_blocks(5, 0)
    with pytest.raises(UsageError):
        dtw_neighbors([np.zeros((3, 2))], 1.0, client=None, blocks=0)  # type: ignore[arg-type]


# --- ingest and learn ----------------------------------------------------------------------


def same_episodes(a: Path, b: Path) -> int:
    from robomem.io.store import read_episodes

    here, there = read_episodes(a), read_episodes(b)
    assert len(here) == len(there)
    for x, y in zip(here, there, strict=True):
        assert x.meta == y.meta
        assert (x.frame, x.reference) == (y.frame, y.reference)
        for name in ("times", "positions", "orientations"):
            assert getattr(x, name).tobytes() == getattr(y, name).tobytes()
    return len(here)


def test_ingest_on_workers_writes_the_episodes_of_the_local_run(
    client: Any, tmp_path: Path
) -> None:
    from robomem.ingest import ingest

    here = ingest(EXPERIMENTS, **GRASPS, output=tmp_path / "here")
    seen: list[tuple[str, int, int]] = []
    there = ingest(
        EXPERIMENTS,
        **GRASPS,
        output=tmp_path / "there",
        client=client,
        on_experiment=lambda exp, done, total: seen.append((exp.name, done, total)),
    )
    assert same_episodes(tmp_path / "here", tmp_path / "there") == here.written.stored > 20
    assert there.experiments == here.experiments
    assert (there.skipped, there.unplaced, there.context) == (
        here.skipped,
        here.unplaced,
        here.context,
    )
    assert (there.written.stored, there.written.points) == (
        here.written.stored,
        here.written.points,
    )
    # one part a experiment with episodes, in the experiments' order; progress for each
    with_episodes = [e for e in here.experiments if e.extracted]
    assert len(there.written) == len(with_episodes) == len(EXPERIMENTS)
    assert [d for _, d, _ in seen] == list(range(1, len(EXPERIMENTS) + 1))
    assert sorted(n for n, _, _ in seen) == sorted(str(p) for p in EXPERIMENTS)

    # again: append skips what is stored, replace replaces it, as locally
    for mode in ("append", "replace"):
        again_here = ingest(EXPERIMENTS, **GRASPS, output=tmp_path / "here", mode=mode)
        again = ingest(EXPERIMENTS, **GRASPS, output=tmp_path / "there", mode=mode, client=client)
        for attr in ("stored", "points", "replaced"):
            assert getattr(again.written, attr) == getattr(again_here.written, attr), (mode, attr)
        assert {k: n for k, (n, _) in again.written.skipped.items()} == {
            k: n for k, (n, _) in again_here.written.skipped.items()
        }
        assert same_episodes(tmp_path / "here", tmp_path / "there") == here.written.stored
    assert again_here.written.replaced == here.written.stored  # replace did replace


def test_a_context_spelt_otherwise_in_some_logs_is_resolved_as_locally(
    client: Any, tmp_path: Path
) -> None:
    from robomem.ingest import ingest

    runs = []  # the first spells GRASP "Grasp"; the others as the bundled logs do
    for k, source in enumerate(EXPERIMENTS[:3]):
        run = tmp_path / f"run-{k}"
        run.mkdir()
        text = (source / "task_log.owl").read_text(encoding="utf-8")
        if k == 0:
            text = text.replace('string">GRASP<', 'string">Grasp<')
        (run / "task_log.owl").write_text(text, encoding="utf-8")
        (run / "tf.json.gz").symlink_to(source / "tf.json.gz")
        runs.append(run)
    for wanted, first in (("GRASP", 0), ("grasp", None), ("Grasp", 8)):
        out = tmp_path / f"{wanted}-here"
        if first is None:  # two spellings match ignoring case: an error either way
            with pytest.raises(UsageError, match="matches 2 contexts") as local:
                ingest(runs, **{**GRASPS, "task": wanted}, output=out)
            with pytest.raises(UsageError) as remote:
                ingest(runs, **{**GRASPS, "task": wanted}, output=out, client=client)
            assert str(remote.value) == str(local.value)
            assert not out.exists()
            continue
        here = ingest(runs, **{**GRASPS, "task": wanted}, output=out)
        there = ingest(runs, **{**GRASPS, "task": wanted}, output=tmp_path / wanted, client=client)
        assert there.experiments == here.experiments and there.context == wanted
        assert here.experiments[0].tasks == first  # "Grasp" only in the first
        assert same_episodes(out, tmp_path / wanted) == here.written.stored
        assert not [
            p for p in (tmp_path / wanted).iterdir() if p.name.startswith(".") and p.name != ".lock"
        ]


def test_ingest_errors_on_workers_are_the_local_ones(client: Any, tmp_path: Path) -> None:
    from robomem.errors import FormatError
    from robomem.ingest import ingest
    from robomem.io.store import check_store

    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "task_log.owl").write_text("<rdf:RDF><unclosed>", encoding="utf-8")
    (bad / "tf.json").symlink_to(EXPERIMENTS[0] / "tf.json.gz")
    with pytest.raises(FormatError) as local:
        ingest([EXPERIMENTS[0], bad], **GRASPS, output=tmp_path / "a")
    with pytest.raises(FormatError) as remote:
        ingest([EXPERIMENTS[0], bad], **GRASPS, output=tmp_path / "b", client=client)
    assert str(remote.value) == str(local.value)
    assert "task_log.owl" in str(remote.value)
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()  # nothing left
    # a bad motion log, found in the second round, into a store that holds episodes
    ingest(EXPERIMENTS[:1], **GRASPS, output=tmp_path / "c")
    before = sorted(p.name for p in (tmp_path / "c").iterdir())
    (bad / "task_log.owl").unlink()
    (bad / "task_log.owl").symlink_to(EXPERIMENTS[1] / "task_log.owl")
    (bad / "tf.json").unlink()
    (bad / "tf.json").write_text('[{"transforms": 3}]', encoding="utf-8")
    with pytest.raises(FormatError) as local:
        ingest([*EXPERIMENTS[2:], bad], **GRASPS, output=tmp_path / "c")
    with pytest.raises(FormatError) as remote:
        ingest([*EXPERIMENTS[2:], bad], **GRASPS, output=tmp_path / "c", client=client)
    assert str(remote.value) == str(local.value) and "tf.json" in str(remote.value)
    # As it was. A task that was still running when the job failed (Dask cannot stop it)
    # may stage its part after the client removed what was staged: a hidden temporary
    # file, never read, removed by the next write (discard_split_write's docstring).
    store = tmp_path / "c"

    def late(name: str) -> bool:  # a hidden staged or temporary file
        return name.startswith(".") and name.endswith((".staged", ".tmp"))

    assert sorted(p.name for p in store.iterdir() if not late(p.name)) == before
    assert check_store(store) == []
    leftovers = [p for p in store.iterdir() if late(p.name)]
    ingest(EXPERIMENTS[:1], **GRASPS, output=store)  # the next write removes them
    assert not any(p.exists() for p in leftovers)


def test_ingest_with_a_worker_killed_writes_each_part_once(client: Any, tmp_path: Path) -> None:
    from robomem.ingest import ingest

    folders = []  # 12 experiments: the bundled ones under other names
    for k in range(12):
        folder = tmp_path / "runs" / f"run-{k:02d}"
        folder.mkdir(parents=True)
        for child in EXPERIMENTS[k % len(EXPERIMENTS)].iterdir():
            (folder / child.name).symlink_to(child)
        folders.append(folder)
    here = ingest(folders, **GRASPS, output=tmp_path / "here")
    kill = Killer(client)
    there = ingest(folders, **GRASPS, output=tmp_path / "there", client=client, on_experiment=kill)
    assert kill.killed and kill.killed[0] < 12  # killed with experiments still to come
    assert same_episodes(tmp_path / "here", tmp_path / "there") == here.written.stored
    parts = sorted(p.name for p in (tmp_path / "there").iterdir() if p.suffix == ".parquet")
    assert len(parts) == 12 and [p.name for p in there.written] == parts
    assert not [
        p for p in (tmp_path / "there").iterdir() if p.name.startswith(".") and p.name != ".lock"
    ]
    kill.wait()


def test_learn_on_workers_stores_the_knowledge_base_of_the_local_run(
    client: Any, tmp_path: Path
) -> None:
    from robomem.ingest import ingest

    ingest(EXPERIMENTS, **GRASPS, output=tmp_path / "e")
    for name, episodes in (("bundled", tmp_path / "e"), ("synthetic", synthetic_episodes())):
        assert_learned_alike(client, tmp_path / name, episodes)


def synthetic_episodes() -> list[Any]:
    """3 task kinds, each 2 shapes of 6 noisy repeats of lengths 50–90 (with
    orientations), and 2 episodes unlike any other."""
    from robomem.model import Trajectory

    rng = np.random.default_rng(4)
    episodes = []
    for g in range(3):
        for shape in range(2):
            for k in range(6):
                n = int(rng.integers(50, 90))
                u = np.linspace(0.0, 1.0, n)[:, None]
                end = np.array([0.5, 0.3 if shape else -0.3, 0.2 + 0.05 * g])
                path = u * end + np.sin(np.pi * u) * np.array([0.0, 0.0, 0.3 - 0.6 * shape])
                yaw = 0.5 * u[:, 0] + rng.normal(scale=0.01, size=n)
                quat = np.stack([0 * yaw, 0 * yaw, np.sin(yaw / 2), np.cos(yaw / 2)], axis=1)
                episodes.append(
                    Trajectory(
                        np.arange(n) * 0.02,
                        path + rng.normal(scale=0.003, size=path.shape),
                        quat,
                        frame="hand",
                        reference="base",
                        meta={"task_id": f"t{g}{shape}{k}", "context": f"TASK{g}"},
                    )
                )
    for k in range(2):
        path = rng.normal(size=(40, 3)).cumsum(axis=0) * 0.05
        episodes.append(
            Trajectory(
                np.arange(40) * 0.02,
                path,
                frame="hand",
                reference="base",
                meta={"task_id": f"odd{k}", "context": "TASK0"},
            )
        )
    return episodes


def assert_learned_alike(client: Any, folder: Path, episodes: Any) -> None:
    from robomem.kb import MotionKB
    from robomem.learn import learn

    folder.mkdir()
    with MotionKB(folder / "here.sqlite") as a, MotionKB(folder / "there.sqlite") as b:
        here = learn(episodes, a, outcome="any")
        there = learn(episodes, b, outcome="any", client=client)
        assert [(g.episodes, g.clusters, g.noise, g.stored) for g in there.groups] == [
            (g.episodes, g.clusters, g.noise, g.stored) for g in here.groups
        ]
        assert sum(g.clusters for g in here.groups) >= 2
        motions_a, motions_b = a.list(), b.list()
        assert len(motions_a) == len(motions_b) == len(here.stored)
        for x, y in zip(motions_a, motions_b, strict=True):
            sx, sy = a.get(x.id), b.get(y.id)
            assert (sx.task, sx.frame, sx.reference, sx.sources) == (
                sy.task,
                sy.frame,
                sy.reference,
                sy.sources,
            )
            u, v = sx.stereotype, sy.stereotype
            for name in ("member_ids", "method", "params", "success_rate", "processing"):
                assert getattr(u, name) == getattr(v, name), name
            assert v.coverage == pytest.approx(u.coverage, abs=1e-12)
            for name in ("times", "positions", "orientations", "std", "tube_radius"):
                if getattr(u, name) is None:
                    assert getattr(v, name) is None
                else:
                    np.testing.assert_allclose(getattr(v, name), getattr(u, name), atol=1e-12)


def test_the_command_line_runs_on_a_local_cluster(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from robomem.cli import app

    runner = CliRunner()
    common = ["--task", "GRASP", "--frame", "panda_hand", "--reference", "panda_link0"]
    local = runner.invoke(
        app, ["ingest", *map(str, EXPERIMENTS[:2]), *common, "-o", str(tmp_path / "a")]
    )
    assert local.exit_code == 0, local.output
    on_dask = runner.invoke(
        app,
        [
            "ingest",
            *map(str, EXPERIMENTS[:2]),
            *common,
            "-o",
            str(tmp_path / "b"),
            "--workers",
            "1",
        ],
    )
    assert on_dask.exit_code == 0, on_dask.output
    assert "(2 parts)" in on_dask.stdout
    assert same_episodes(tmp_path / "a", tmp_path / "b") > 10
    learned = runner.invoke(
        app, ["learn", str(tmp_path / "b"), "--kb", str(tmp_path / "kb.sqlite"), "--workers", "1"]
    )
    assert learned.exit_code == 0, learned.output
    assert "stored motion 1:" in learned.stdout
    both = runner.invoke(
        app,
        [
            "learn",
            str(tmp_path / "b"),
            "--kb",
            str(tmp_path / "k2.sqlite"),
            "--workers",
            "1",
            "--scheduler",
            "tcp://127.0.0.1:1",
        ],
    )
    assert (
        both.exit_code == 1 and "either a scheduler address or a number of workers" in both.output
    )


def test_connect_says_what_is_wrong() -> None:
    with pytest.raises(UsageError, match="either a scheduler"), connect():
        pass
    with pytest.raises(UsageError, match="workers must be an integer"), connect(workers=0):
        pass
    with (
        pytest.raises(UsageError, match=r"cannot reach the Dask scheduler at tcp://127.0.0.1:1"),
        connect(scheduler="tcp://127.0.0.1:1"),  # nothing listens there (10 s)
    ):
        pass
