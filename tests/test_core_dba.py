"""robomem._core.dba: DTW barycenter averaging in the Rust core, checked against the
DTW of robomem.shapes.metrics, a small numpy reference of the update, tslearn's DBA for one
iteration, and for its input validation."""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from robomem import _core
from robomem.errors import RobomemError, UsageError
from robomem.shapes.metrics import dtw, dtw_path

Array = npt.NDArray[np.float64]
RTOL = 1e-9


def walks(rng: np.random.Generator, count: int, d: int, lo: int, hi: int) -> list[Array]:
    return [
        np.ascontiguousarray(np.cumsum(rng.normal(size=(int(rng.integers(lo, hi + 1)), d)), axis=0))
        for _ in range(count)
    ]


def objective(
    b: Array,
    xs: list[Array],
    weights: npt.ArrayLike | None = None,
    band: int | None = None,
    dim_weights: list[float] | None = None,
) -> float:
    w = np.ones(len(xs)) if weights is None else np.asarray(weights, dtype=np.float64)
    return float(
        sum(
            wk * dtw(b, x, sakoe_chiba_radius=band, weights=dim_weights, squared=True)
            for wk, x in zip(w, xs, strict=True)
        )
    )


def reference(
    xs: list[Array],
    init: Array,
    *,
    weights: npt.ArrayLike | None = None,
    band: int | None = None,
    max_iter: int = 30,
    tol: float = 1e-5,
    anchor_start: list[float] | None = None,
    anchor_end: list[float] | None = None,
) -> tuple[Array, list[float], int, bool]:
    """The DBA loop written from its definition, paths from robomem.shapes.metrics.dtw_path."""
    w = np.ones(len(xs)) if weights is None else np.asarray(weights, dtype=np.float64)
    b = init.copy()
    if anchor_end is not None:
        b[-1] = anchor_end
    if anchor_start is not None:
        b[0] = anchor_start

    def align(b: Array) -> tuple[list[list[tuple[int, int]]], float]:
        paths = [dtw_path(b, x, sakoe_chiba_radius=band)[0] for x in xs]
        return paths, objective(b, xs, w, band)

    paths, cur = align(b)
    history = [cur]
    iterations, converged = 0, cur == 0.0
    while not converged and iterations < max_iter:
        num = np.zeros_like(b)
        den = np.zeros(len(b))
        for wk, x, path in zip(w, xs, paths, strict=True):
            for p, i in path:
                num[p] += wk * x[i]
                den[p] += wk
        new = num / den[:, None]
        if anchor_start is not None:
            new[0] = b[0]
        if anchor_end is not None:
            new[-1] = b[-1]
        b = new
        paths, cur = align(b)
        iterations += 1
        prev = history[-1]
        history.append(cur)
        converged = prev - cur <= tol * prev or cur == 0.0
    return b, history, iterations, converged


def test_returns_what_it_says() -> None:
    rng = np.random.default_rng(1)
    xs = walks(rng, 5, 3, 8, 30)
    init = np.ascontiguousarray(xs[2])
    b, history, iterations, converged, paths = _core.dba(xs, init)
    assert b.shape == init.shape and b.dtype == np.float64
    assert history.dtype == np.float64 and history.shape == (iterations + 1,)
    assert isinstance(iterations, int) and isinstance(converged, bool)
    assert 1 <= iterations <= 30 and converged
    assert len(paths) == len(xs)
    for x, path in zip(xs, paths, strict=True):
        assert path.dtype == np.int64 and path.ndim == 2 and path.shape[1] == 2
        assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (len(b) - 1, len(x) - 1)
        steps = np.diff(path, axis=0)
        assert ((steps >= 0) & (steps <= 1)).all() and (steps.sum(axis=1) > 0).all()
        # The paths are those of the barycenter returned (barycenter index first).
        want, _ = dtw_path(b, x)
        assert [tuple(map(int, pq)) for pq in path] == want
    # The history never rises (up to rounding).
    assert (np.diff(history) <= 1e-12 * history[:-1]).all()


@pytest.mark.parametrize(
    ("band", "dim_weights", "weights"),
    [
        (None, None, None),
        (3, None, np.array([1.0, 0.5, 2.0, 0.0, 1.5, 1.0])),
        (None, [1.0, 0.2, 3.0], [2.0, 1.0, 1.0, 1.0, 1.0, 0.25]),
        (0, [0.5, 0.5, 0.5], None),
    ],
)
def test_objective_is_the_weighted_sum_of_squared_dtw(
    band: int | None, dim_weights: list[float] | None, weights: Array | list[float] | None
) -> None:
    rng = np.random.default_rng(2)
    for _ in range(4):
        xs = walks(rng, 6, 3, 5, 35)
        init = walks(rng, 1, 3, 10, 20)[0]
        b, history, _, _, _ = _core.dba(
            xs, init, weights=weights, band=band, dim_weights=dim_weights, max_iter=10
        )
        want = objective(b, xs, weights, band, dim_weights)
        assert history[-1] == pytest.approx(want, rel=RTOL)
        # Entry 0 is the objective of init itself.
        assert history[0] == pytest.approx(
            objective(init, xs, weights, band, dim_weights), rel=RTOL
        )


@pytest.mark.parametrize("band", [None, 2])
def test_agrees_with_the_numpy_reference(band: int | None) -> None:
    rng = np.random.default_rng(3)
    for trial in range(3):
        xs = walks(rng, 5, 3, 6, 25)
        init = walks(rng, 1, 3, 8, 16)[0]
        weights = rng.uniform(0.2, 2.0, size=len(xs))
        start, end = ([0.0, 0.0, 0.0], [1.0, -2.0, 0.5]) if trial == 2 else (None, None)
        got = _core.dba(
            xs,
            init,
            weights=weights,
            band=band,
            max_iter=12,
            tol=1e-7,
            anchor_start=start,
            anchor_end=end,
        )
        b, history, iterations, converged = reference(
            xs,
            init,
            weights=weights,
            band=band,
            max_iter=12,
            tol=1e-7,
            anchor_start=start,
            anchor_end=end,
        )
        assert (got[2], got[3]) == (iterations, converged)
        np.testing.assert_allclose(got[0], b, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(got[1], history, rtol=RTOL)
        if start is not None:
            assert got[0][0].tolist() == start
            assert got[0][-1].tolist() == end


def tslearn_dba() -> Callable[..., Any]:
    # tslearn.barycenters imports tslearn.bases, which warns when h5py is missing.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        module = pytest.importorskip("tslearn.barycenters")
    fn: Callable[..., Any] = module.dtw_barycenter_averaging
    return fn


@pytest.mark.parametrize("band", [None, 0, 3])
def test_one_iteration_is_tslearns(band: int | None) -> None:
    # tslearn's loop aligns, then updates: with max_iter=1 it returns the barycenter
    # after one update from init, as _core.dba(max_iter=1) does.
    dba_tslearn = tslearn_dba()
    rng = np.random.default_rng(4)
    # tslearn takes the constraint by its name (0.11 no longer takes 0.10's code, 2).
    params = (
        None if band is None else {"global_constraint": "sakoe_chiba", "sakoe_chiba_radius": band}
    )
    for _ in range(4):
        xs = walks(rng, 5, 3, 6, 30)
        init = walks(rng, 1, 3, 6, 30)[0]
        for weights in (None, rng.uniform(0.1, 3.0, size=len(xs))):
            want = dba_tslearn(
                xs,
                barycenter_size=len(init),
                init_barycenter=init,
                max_iter=1,
                weights=weights,
                metric_params=params,
            )
            b, history, iterations, _, _ = _core.dba(
                xs, init, weights=weights, band=band, max_iter=1
            )
            assert iterations == 1 and len(history) == 2
            np.testing.assert_allclose(b, want, rtol=1e-12, atol=1e-12)


def test_bit_identical_for_any_number_of_threads() -> None:
    rng = np.random.default_rng(5)
    xs = walks(rng, 40, 3, 20, 80)
    init = walks(rng, 1, 3, 40, 40)[0]
    weights = rng.uniform(0.0, 1.0, size=len(xs))
    runs = [
        _core.dba(xs, init, weights=weights, band=10, anchor_start=[0.0] * 3, n_jobs=n)
        for n in (1, 2, 0)
    ]
    first = runs[0]
    for other in runs[1:]:
        assert first[0].tobytes() == other[0].tobytes()
        assert first[1].tobytes() == other[1].tobytes()
        assert first[2:4] == other[2:4]
        assert all(np.array_equal(p, q) for p, q in zip(first[4], other[4], strict=True))


def test_identical_members_and_small_cases() -> None:
    rng = np.random.default_rng(6)
    s = walks(rng, 1, 3, 12, 12)[0]
    b, history, iterations, converged, paths = _core.dba([s, s.copy(), s.copy()], s.copy())
    assert np.array_equal(b, s) and history.tolist() == [0.0]
    assert (iterations, converged) == (0, True)
    # 1-D: the 1 of the second member aligns with the first point, (0 + 0 + 1) / 3.
    a, c = np.array([[0.0], [2.0]]), np.array([[0.0], [1.0], [2.0]])
    b, history, iterations, converged, paths = _core.dba([a, c], a.copy())
    assert b[:, 0].tolist() == [1.0 / 3.0, 2.0]
    assert history[0] == 1.0 and history[-1] == pytest.approx(2.0 / 3.0, rel=1e-15)
    assert (iterations, converged) == (2, True)
    assert paths[1].tolist() == [[0, 0], [0, 1], [1, 2]]
    # max_iter=0: init with its alignment, anchors applied.
    b, history, iterations, converged, _ = _core.dba([a, c], a.copy(), max_iter=0, anchor_end=[5.0])
    assert b[:, 0].tolist() == [0.0, 5.0] and (iterations, converged) == (0, False)
    assert history.tolist() == [pytest.approx(objective(b, [a, c]), rel=RTOL)]


def test_a_member_of_weight_zero_is_dropped() -> None:
    rng = np.random.default_rng(7)
    xs = walks(rng, 6, 2, 10, 30)
    init = walks(rng, 1, 2, 15, 15)[0]
    weights = np.array([1.0, 2.0, 0.0, 0.5, 1.0, 1.0])
    with_zero = _core.dba(xs, init, weights=weights)
    without = _core.dba(xs[:2] + xs[3:], init, weights=np.delete(weights, 2))
    assert np.array_equal(with_zero[0], without[0])
    assert np.array_equal(with_zero[1], without[1])


def test_errors_are_usage_errors() -> None:
    rng = np.random.default_rng(8)
    xs = walks(rng, 3, 2, 5, 10)
    init = xs[0].copy()
    cases: list[tuple[dict[str, object], str]] = [
        ({"weights": [1.0, 2.0]}, "weights: 2 values for 3 members"),
        ({"weights": [1.0, -1.0, 1.0]}, r"weights\[1\]: must be finite and >= 0"),
        ({"weights": np.array([1.0, 1.0, np.nan])}, r"weights\[2\]"),
        ({"weights": [0.0, 0.0, 0.0]}, "all zero"),
        ({"dim_weights": [1.0]}, "weights: 1 values for 2 dimensions"),
        ({"dim_weights": [1.0, -1.0]}, r"weights\[1\]"),
        ({"tol": -1e-3}, "tol must be"),
        ({"tol": float("nan")}, "tol must be"),
        ({"anchor_start": [0.0]}, "anchor_start: 1 values for 2 dimensions"),
        ({"anchor_end": [0.0, float("inf")]}, r"anchor_end\[1\]: must be finite"),
    ]
    for kwargs, message in cases:
        with pytest.raises(UsageError, match=message):
            _core.dba(xs, init, **kwargs)  # type: ignore[arg-type]
    with pytest.raises(UsageError, match="members: no series given"):
        _core.dba([], init)
    with pytest.raises(UsageError, match=r"members\[1\]: empty series"):
        _core.dba([xs[0], np.zeros((0, 2))], init)
    with pytest.raises(UsageError, match=r"members\[1\]: 3 dimensions, but members\[0\] has 2"):
        _core.dba([xs[0], np.zeros((4, 3))], init)
    with pytest.raises(UsageError, match=r"members\[0\]: 2 dimensions, but init has 3"):
        _core.dba(xs, np.zeros((4, 3)))
    with pytest.raises(UsageError, match="init"):
        _core.dba(xs, np.zeros((0, 2)))
    fortran = np.asfortranarray(xs[1])  # contiguous, but not row-major
    with pytest.raises(UsageError, match=r"members\[1\]: the array must be C-contiguous"):
        _core.dba([xs[0], fortran], init)
    with pytest.raises(UsageError, match=r"init\[0\]: the array must be C-contiguous"):
        _core.dba(xs, np.asfortranarray(init))
    with pytest.raises(UsageError, match="C-contiguous"):
        _core.dba([xs[0][::2]], init)
    bad = xs[1].copy()
    bad[3, 1] = np.nan
    with pytest.raises(UsageError, match=r"members\[1\]: non-finite value at point 3"):
        _core.dba([xs[0], bad], init)
    with pytest.raises(UsageError, match="single point"):
        _core.dba(xs, init[:1].copy(), anchor_start=[0.0, 0.0], anchor_end=[1.0, 1.0])
    assert issubclass(UsageError, RobomemError)
