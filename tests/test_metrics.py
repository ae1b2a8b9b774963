"""robomem.shapes.metrics: exact DTW against a naive reference and two peers, lower bounds, the
pruned ε-graph, and input validation."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from robomem import _core
from robomem.errors import UsageError
from robomem.model import Trajectory
from robomem.shapes.metrics import PruningStats, cdist_dtw, dtw, dtw_neighbors, dtw_path

Array = npt.NDArray[np.float64]
RTOL = 1e-9


# --- the reference: the textbook recurrence over a full (n + 1) × (m + 1) matrix --------


def band_mask(n: int, m: int, radius: int | None) -> npt.NDArray[np.bool_]:
    """The allowed cells, written from the definition in docs/dtw.md."""
    i = np.arange(n)[:, None]
    j = np.arange(m)[None, :]
    if radius is None:
        return np.ones((n, m), dtype=bool)
    if n <= m:
        return (j >= i - radius) & (j <= i + (m - n) + radius)
    return (j >= i - (n - m) - radius) & (j <= i + radius)


def naive_matrix(
    a: Array, b: Array, radius: int | None = None, weights: Array | None = None
) -> Array:
    n, m = len(a), len(b)
    w = np.ones(a.shape[1]) if weights is None else weights
    mask = band_mask(n, m, radius)
    acc = np.full((n + 1, m + 1), np.inf)
    acc[0, 0] = 0.0
    for i in range(n):
        for j in range(m):
            if mask[i, j]:
                c = float(np.sum(w * (a[i] - b[j]) ** 2))
                acc[i + 1, j + 1] = c + min(acc[i, j + 1], acc[i + 1, j], acc[i, j])
    return acc[1:, 1:]


def naive(a: Array, b: Array, radius: int | None = None, weights: Array | None = None) -> float:
    return float(naive_matrix(a, b, radius, weights)[-1, -1])


def random_series(rng: np.random.Generator, count: int, d: int, lo: int, hi: int) -> list[Array]:
    return [
        np.cumsum(rng.normal(size=(int(rng.integers(lo, hi + 1)), d)), axis=0) for _ in range(count)
    ]


def close(got: float, want: float) -> bool:
    return math.isclose(got, want, rel_tol=RTOL, abs_tol=1e-300)


# --- the definition ---------------------------------------------------------------------


def test_agrees_with_the_naive_recurrence() -> None:
    rng = np.random.default_rng(1)
    for _ in range(60):
        d = int(rng.integers(1, 5))
        a, b = random_series(rng, 2, d, 1, 25)
        w = rng.uniform(0, 2, size=d) if rng.random() < 0.5 else None
        for radius in (None, 0, 1, 3, 40):
            want = naive(a, b, radius, w)
            got = dtw(a, b, sakoe_chiba_radius=radius, weights=w, squared=True)
            assert close(got, want)
            assert close(dtw(a, b, sakoe_chiba_radius=radius, weights=w), math.sqrt(want))


def test_hand_worked_values() -> None:
    assert dtw([0.0, 1.0, 2.0], [0.0, 2.0], squared=True) == 1.0
    assert dtw([[0.0, 0.0, 0.0]], [[1.0, 2.0, 2.0]]) == 3.0
    # A zero weight ignores a dimension entirely.
    assert dtw([[0.0, 5.0]], [[0.0, -5.0]], weights=[1.0, 0.0]) == 0.0
    assert dtw([1.0, 2.0, 3.0], [1.0, 2.0, 3.0], sakoe_chiba_radius=0) == 0.0


def test_input_forms_agree() -> None:
    rng = np.random.default_rng(2)
    a, b = random_series(rng, 2, 3, 5, 9)
    want = dtw(a, b)
    assert dtw(a.tolist(), b.tolist()) == want
    assert dtw(np.asfortranarray(a), b[::1]) == want
    ta = Trajectory(times=np.arange(len(a), dtype=float), positions=a)
    assert dtw(ta, b) == want
    assert dtw(a[:, 0], b[:, 0]) == dtw(a[:, :1], b[:, :1])
    same = rng.normal(size=(4, 7, 3))
    assert np.array_equal(cdist_dtw(same), cdist_dtw(list(same)))
    flat = rng.normal(size=(4, 7))
    assert np.array_equal(cdist_dtw(flat), cdist_dtw([row[:, None] for row in flat]))


def test_symmetric_in_its_arguments() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        a, b = random_series(rng, 2, 3, 1, 30)
        for radius in (None, 0, 2):
            assert dtw(a, b, sakoe_chiba_radius=radius) == dtw(b, a, sakoe_chiba_radius=radius)


# --- peers ------------------------------------------------------------------------------


def test_band_is_tslearns_sakoe_chiba_mask() -> None:
    tsm = pytest.importorskip("tslearn.metrics")
    for n in range(1, 12):
        for m in range(1, 12):
            for radius in range(5):
                want = np.asarray(tsm.sakoe_chiba_mask(n, m, radius)).astype(bool)
                # tslearn marks the allowed cells True (its docstring example).
                assert np.array_equal(band_mask(n, m, radius), want), (n, m, radius)


def test_agrees_with_tslearn() -> None:
    tsm = pytest.importorskip("tslearn.metrics")
    rng = np.random.default_rng(4)
    for _ in range(40):
        a, b = random_series(rng, 2, 3, 2, 40)
        assert close(dtw(a, b), float(tsm.dtw(a, b)))
        for radius in (0, 1, 5):
            want = float(tsm.dtw(a, b, global_constraint="sakoe_chiba", sakoe_chiba_radius=radius))
            assert close(dtw(a, b, sakoe_chiba_radius=radius), want)


def test_cdist_agrees_with_tslearn() -> None:
    tsm = pytest.importorskip("tslearn.metrics")
    tsu = pytest.importorskip("tslearn.utils")
    rng = np.random.default_rng(5)
    xs = random_series(rng, 9, 3, 3, 20)
    ys = random_series(rng, 4, 3, 3, 20)
    padded_x = tsu.to_time_series_dataset(xs)  # tslearn pads with NaN; robomem never does
    padded_y = tsu.to_time_series_dataset(ys)
    for radius in (None, 2):
        kw = {} if radius is None else {"global_constraint": "sakoe_chiba"}
        want = tsm.cdist_dtw(padded_x, sakoe_chiba_radius=radius, **kw)
        np.testing.assert_allclose(cdist_dtw(xs, sakoe_chiba_radius=radius), want, rtol=RTOL)
        want_xy = tsm.cdist_dtw(padded_x, padded_y, sakoe_chiba_radius=radius, **kw)
        got_xy = cdist_dtw(xs, ys, sakoe_chiba_radius=radius)
        np.testing.assert_allclose(got_xy, want_xy, rtol=RTOL)


def test_path_agrees_with_tslearn_where_unique() -> None:
    tsm = pytest.importorskip("tslearn.metrics")
    rng = np.random.default_rng(6)
    for _ in range(40):
        a, b = random_series(rng, 2, 3, 2, 30)
        for radius in (None, 0, 3):
            kw = {} if radius is None else {"global_constraint": "sakoe_chiba"}
            want_path, want = tsm.dtw_path(a, b, sakoe_chiba_radius=radius, **kw)
            path, got = dtw_path(a, b, sakoe_chiba_radius=radius)
            assert close(got, float(want))
            # Continuous random data: ties have probability 0, and both use the same rule.
            assert path == [tuple(map(int, p)) for p in want_path]


def test_agrees_with_dtaidistance() -> None:
    # dtaidistance's dtw_ndim uses the same local cost (squared Euclidean, summed, then
    # the square root). Its `window` is an exclusive bound on |i - j| around the two
    # diagonals: window = r + 1 allows what tslearn's radius r allows (checked on random
    # unequal lengths). Its `window` and our radius are compared only in that form.
    dnd = pytest.importorskip("dtaidistance.dtw_ndim")
    rng = np.random.default_rng(7)
    for _ in range(40):
        a, b = random_series(rng, 2, 3, 2, 40)
        assert close(dtw(a, b), float(dnd.distance(a, b)))
        for radius in (0, 1, 4):
            want = float(dnd.distance(a, b, window=radius + 1))
            assert close(dtw(a, b, sakoe_chiba_radius=radius), want)


# --- the path ---------------------------------------------------------------------------


def test_path_is_monotone_contiguous_and_optimal() -> None:
    rng = np.random.default_rng(8)
    for _ in range(40):
        d = int(rng.integers(1, 4))
        a, b = random_series(rng, 2, d, 1, 25)
        w = rng.uniform(0.1, 2, size=d)
        for radius in (None, 0, 2):
            path, dist = dtw_path(a, b, sakoe_chiba_radius=radius, weights=w)
            assert path[0] == (0, 0)
            assert path[-1] == (len(a) - 1, len(b) - 1)
            steps = np.diff(np.asarray(path), axis=0)
            assert all(tuple(s) in {(0, 1), (1, 0), (1, 1)} for s in steps)
            mask = band_mask(len(a), len(b), radius)
            assert all(mask[i, j] for i, j in path)
            along = sum(float(np.sum(w * (a[i] - b[j]) ** 2)) for i, j in path)
            assert close(math.sqrt(along), dist)
            assert dist == dtw(a, b, sakoe_chiba_radius=radius, weights=w)


def test_path_ties_prefer_the_diagonal() -> None:
    path, dist = dtw_path([1.0, 1.0, 1.0], [1.0, 1.0, 1.0, 1.0, 1.0])
    assert dist == 0.0
    assert path == [(0, 0), (0, 1), (0, 2), (1, 3), (2, 4)]


# --- the matrix -------------------------------------------------------------------------


def test_cdist_matches_pairwise_dtw() -> None:
    rng = np.random.default_rng(9)
    xs = random_series(rng, 12, 3, 1, 30)
    ys = random_series(rng, 5, 3, 1, 30)
    for radius in (None, 0, 3):
        full = cdist_dtw(xs, sakoe_chiba_radius=radius, n_jobs=2)
        assert full.shape == (12, 12)
        assert np.array_equal(full, full.T)
        assert np.all(np.diag(full) == 0)
        want = np.array([[dtw(a, b, sakoe_chiba_radius=radius) for b in xs] for a in xs])
        np.testing.assert_allclose(full, want, rtol=1e-12)
        xy = cdist_dtw(xs, ys, sakoe_chiba_radius=radius, squared=True, n_jobs=1)
        want_xy = [[dtw(a, b, sakoe_chiba_radius=radius, squared=True) for b in ys] for a in xs]
        np.testing.assert_allclose(xy, want_xy, rtol=1e-12)


def test_lane_matrix_agrees_with_the_scalar_one() -> None:
    rng = np.random.default_rng(10)
    xs = random_series(rng, 40, 3, 5, 60)
    for radius in (None, 4):
        for w in (None, [1.0, 0.5, 2.0]):
            lanes = _core.cdist_dtw(xs, band=radius, weights=w)
            scalar = _core.cdist_dtw_scalar(xs, band=radius, weights=w)
            np.testing.assert_allclose(lanes, scalar, rtol=1e-12)


# --- lower bounds and the ε-graph (properties) ------------------------------------------

dims = st.integers(1, 3)


@st.composite
def series_pair(draw: st.DrawFn) -> tuple[Array, Array, int | None, list[float] | None]:
    d = draw(dims)
    elements = st.floats(-10, 10, allow_nan=False, allow_infinity=False, width=64)
    a = draw(hnp.arrays(np.float64, (draw(st.integers(1, 15)), d), elements=elements))
    b = draw(hnp.arrays(np.float64, (draw(st.integers(1, 15)), d), elements=elements))
    radius = draw(st.none() | st.integers(0, 6))
    weights = draw(st.none() | st.lists(st.floats(0, 3), min_size=d, max_size=d))
    return a, b, radius, weights


@settings(max_examples=300, deadline=None)
@given(series_pair())
def test_lower_bounds_never_exceed_the_squared_cost(
    case: tuple[Array, Array, int | None, list[float] | None],
) -> None:
    a, b, radius, weights = case
    cost = dtw(a, b, sakoe_chiba_radius=radius, weights=weights, squared=True)
    kim, env, env_reverse = _core.dtw_lower_bounds(a, b, band=radius, weights=weights)
    # Exact in floating point (see docs/dtw.md): no tolerance.
    assert kim <= cost
    assert env <= cost
    assert env_reverse <= cost
    assert close(cost, naive(a, b, radius, None if weights is None else np.asarray(weights)))


@st.composite
def series_sets(draw: st.DrawFn) -> tuple[list[Array], int | None, float, bool]:
    d = draw(dims)
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    count = draw(st.integers(1, 14))
    xs = random_series(rng, count, d, 1, 20)
    if count > 2 and draw(st.booleans()):
        xs[1] = xs[0].copy()  # a duplicate: distance 0 off the diagonal
    radius = draw(st.none() | st.integers(0, 4))
    full = cdist_dtw(xs, sakoe_chiba_radius=radius)
    off = full[np.triu_indices(count, 1)]
    if off.size and draw(st.booleans()):
        eps = float(draw(st.sampled_from(sorted(off.tolist()))))  # exactly on a pair
    else:
        top = float(off.max()) if off.size else 1.0
        eps = draw(st.floats(0, 1.2 * top + 1e-9))
    return xs, radius, eps, draw(st.booleans())


def assert_same_sum(got: float, want: float, cells: int) -> None:
    """The graph's distance of a pair is ``dtw``'s, or (swept from the pair's end) the same
    costs summed in the other order: within 4·(n + m) units of the last place."""
    assert got == want or abs(got - want) <= 4 * cells * np.finfo(float).eps * want, (got, want)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(series_sets())
def test_eps_graph_equals_the_thresholded_matrix(
    case: tuple[list[Array], int | None, float, bool],
) -> None:
    xs, radius, eps, symmetric = case
    full = cdist_dtw(xs, sakoe_chiba_radius=radius)
    graph, stats = dtw_neighbors(
        xs, eps, sakoe_chiba_radius=radius, symmetric_bound=symmetric, return_stats=True
    )
    n = len(xs)
    assert graph.shape == (n, n)
    want = full <= eps
    np.fill_diagonal(want, True)
    stored = np.zeros((n, n), dtype=bool)
    coo = graph.tocoo()
    stored[coo.row, coo.col] = True
    assert np.array_equal(stored, want)
    # The same distances (the lane kernel may differ from the scalar one in the last ulps).
    np.testing.assert_allclose(graph.toarray()[want], full[want], rtol=1e-12)
    assert graph.nnz == int(want.sum())
    assert np.all(np.diff(graph.indptr) >= 1)
    for i in range(n):
        row = graph.indices[graph.indptr[i] : graph.indptr[i + 1]]
        assert np.all(np.diff(row) > 0)
    assert stats.pairs == n * (n - 1) // 2
    assert stats.accepted == (int(want.sum()) - n) // 2
    parts = stats.pruned + stats.rejected + stats.accepted
    assert parts == stats.pairs


def test_eps_graph_is_sparse_and_prunes() -> None:
    rng = np.random.default_rng(11)
    xs = random_series(rng, 150, 3, 20, 60)
    full = cdist_dtw(xs)
    eps = float(np.quantile(full[np.triu_indices(150, 1)], 0.05))
    graph, stats = dtw_neighbors(xs, eps, return_stats=True, n_jobs=2)
    assert isinstance(stats, PruningStats)
    assert stats.pruned > stats.pairs // 2
    want = full <= eps
    np.fill_diagonal(want, True)
    assert np.array_equal(graph.toarray() != 0, want & (full != 0))
    assert graph.nnz == int(want.sum())
    squared, _ = dtw_neighbors(xs, eps**2, squared=True, return_stats=True)
    assert abs(squared.nnz - graph.nnz) <= 2  # eps**2 rounds; the boundary may move


def test_eps_graph_with_band_and_weights() -> None:
    rng = np.random.default_rng(12)
    xs = random_series(rng, 30, 3, 5, 25)
    w = [1.0, 0.0, 3.0]
    full = cdist_dtw(xs, sakoe_chiba_radius=2, weights=w)
    eps = float(np.median(full))
    graph = dtw_neighbors(xs, eps, sakoe_chiba_radius=2, weights=w)
    want = full <= eps
    np.fill_diagonal(want, True)
    stored = np.zeros_like(want)
    coo = graph.tocoo()
    stored[coo.row, coo.col] = True
    assert np.array_equal(stored, want)


@pytest.mark.parametrize("radius", [None, 0, 3])
@pytest.mark.parametrize("weights", [None, [0.5, 2.0, 1.0]])
def test_eps_graph_in_lane_groups_is_exact(radius: int | None, weights: list[float] | None) -> None:
    # Enough series that rows hand many survivors to the abandoning lane kernel, in full
    # and partial groups of mixed lengths; eps exactly on pair distances (inclusive).
    rng = np.random.default_rng(13)
    xs = [np.cumsum(rng.standard_normal((int(n), 3)), axis=0) for n in rng.integers(8, 40, 70)]
    full = cdist_dtw(xs, sakoe_chiba_radius=radius, weights=weights)
    off = np.sort(full[np.triu_indices(len(xs), 1)])
    for q in (0.0, 0.05, 0.3, 1.0):
        eps = float(off[int(q * (off.size - 1))])
        graph, stats = dtw_neighbors(
            xs, eps, sakoe_chiba_radius=radius, weights=weights, return_stats=True
        )
        want = full <= eps
        np.fill_diagonal(want, True)
        stored = np.zeros_like(want)
        coo = graph.tocoo()
        stored[coo.row, coo.col] = True
        assert np.array_equal(stored, want)
        for i, j, d in zip(coo.row, coo.col, coo.data, strict=True):
            if i != j:
                want_d = dtw(xs[i], xs[j], sakoe_chiba_radius=radius, weights=weights)
                assert_same_sum(d, want_d, len(xs[i]) + len(xs[j]))
        assert stats.pruned + stats.rejected + stats.accepted == stats.pairs


@pytest.mark.parametrize("radius", [None, 2, 9])
def test_eps_graph_with_cell_pruning_is_exact(radius: int | None) -> None:
    # Long series at small eps: the lanes skip the cells whose cost plus the
    # remaining-rows bound exceeds the threshold (PrunedDTW), inside the rows that are not
    # abandoned; unequal lengths in a group make the per-lane band masks differ.
    rng = np.random.default_rng(21)
    xs = random_series(rng, 60, 3, 40, 120)
    w = [0.5, 0.0, 2.5]
    full = cdist_dtw(xs, sakoe_chiba_radius=radius, weights=w)
    off = np.sort(full[np.triu_indices(len(xs), 1)])
    for q in (0.01, 0.05, 0.2):
        eps = float(off[int(q * (off.size - 1))])
        for symmetric in (False, True):
            graph, stats = dtw_neighbors(
                xs,
                eps,
                sakoe_chiba_radius=radius,
                weights=w,
                symmetric_bound=symmetric,
                return_stats=True,
            )
            want = full <= eps
            np.fill_diagonal(want, True)
            stored = np.zeros_like(want)
            coo = graph.tocoo()
            stored[coo.row, coo.col] = True
            assert np.array_equal(stored, want)
            for i, j, d in zip(coo.row, coo.col, coo.data, strict=True):
                if i != j:
                    want_d = dtw(xs[i], xs[j], sakoe_chiba_radius=radius, weights=w)
                    assert_same_sum(d, want_d, len(xs[i]) + len(xs[j]))
            assert stats.pruned + stats.rejected + stats.accepted == stats.pairs
            assert stats.abandoned > 0


# --- bad input --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: dtw([], [1.0]), "x: empty"),
        (lambda: dtw([1.0], np.zeros((0, 3))), "y: empty"),
        (lambda: dtw([[1.0, 2.0]], [[1.0, 2.0, 3.0]]), "dimensions"),
        (lambda: dtw([1.0, float("nan")], [1.0]), "x: non-finite value at point 1"),
        (lambda: dtw([1.0], [float("inf")]), "y: non-finite value at point 0"),
        (lambda: dtw([[1.0, 2.0], [3.0]], [1.0]), "x: not an array"),
        (lambda: dtw(np.zeros((2, 2, 2)), [1.0]), "x: expected shape"),
        (lambda: dtw([1.0], [1.0], weights=[-1.0]), r"weights\[0\]"),
        (lambda: dtw([[1.0, 1.0]], [[1.0, 1.0]], weights=[1.0]), "weights: expected shape"),
        (lambda: dtw([1.0], [1.0], weights=[float("nan")]), r"weights\[0\]"),
        (lambda: dtw([1.0], [1.0], sakoe_chiba_radius=-1), "sakoe_chiba_radius"),
        (lambda: dtw([1.0], [1.0], sakoe_chiba_radius=1.5), "sakoe_chiba_radius"),  # type: ignore[arg-type]
        (lambda: dtw([1.0], [1.0], sakoe_chiba_radius=True), "sakoe_chiba_radius"),
        (lambda: dtw_path([1.0], [1.0], sakoe_chiba_radius=-2), "sakoe_chiba_radius"),
        (lambda: cdist_dtw([np.zeros((3, 3)), np.zeros((3, 2))]), r"X\[1\]: 2 dimensions"),
        (lambda: cdist_dtw([np.zeros((3, 3)), np.zeros((0, 3))]), r"X\[1\]: empty"),
        (lambda: cdist_dtw([[1.0, 2.0], [1.0, np.nan]]), r"X\[1\]: non-finite value at point 1"),
        (lambda: cdist_dtw([]), "X: no series"),
        (lambda: cdist_dtw([[1.0]], [np.zeros((2, 3))]), "Y has 3"),
        (lambda: cdist_dtw([[1.0]], n_jobs=0), "n_jobs"),
        (lambda: cdist_dtw([[1.0]], weights=[-0.5]), r"weights\[0\]"),
        (lambda: dtw_neighbors([[1.0], [np.inf]], 1.0), r"X\[1\]: non-finite value at point 0"),
        (lambda: dtw_neighbors([[1.0], [2.0]], -1.0), "eps"),
        (lambda: dtw_neighbors([[1.0], [2.0]], float("nan")), "eps"),
        (lambda: dtw_neighbors([[1.0], [2.0]], 1.0, sakoe_chiba_radius=-1), "sakoe"),
        (lambda: dtw_neighbors([np.zeros((2, 2)), np.zeros((2, 3))], 1.0), r"X\[1\]"),
    ],
)
def test_bad_input_raises_usage_error(call: object, message: str) -> None:
    with pytest.raises(UsageError, match=message):
        call()  # type: ignore[operator]
