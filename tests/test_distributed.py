"""The ε-graph on a Dask cluster of 2 worker processes (loopback): the same graph as the
local run, bit for bit, also when a worker is killed in the middle."""

from __future__ import annotations

import itertools
import os
import signal
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from robomem.errors import UsageError
from robomem.metrics import dtw_neighbors as local_neighbors

distributed = pytest.importorskip("distributed", reason="the dask extra is not installed")

from robomem.distributed import dtw_neighbors, row_blocks  # noqa: E402


@pytest.fixture(scope="module")
def client() -> Iterator[Any]:
    cluster = distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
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


def test_a_worker_killed_in_the_middle(client: Any) -> None:
    series = walks(1, 1000, (40, 100))
    here = local_neighbors(series, 3.0)
    pids = client.run(os.getpid)
    victim = sorted(pids.values())[0]
    killed: list[int] = []

    def kill_once(done: int, total: int) -> None:
        if not killed:
            os.kill(victim, signal.SIGKILL)
            killed.append(done)

    there = dtw_neighbors(series, 3.0, client=client, blocks=16, on_block=kill_once)
    assert killed and killed[0] < 16  # killed with blocks still to come
    assert_same_graph(here, there)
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
