"""robomem.shapes.metrics.cdist_dtw(precision="f32"): the single-precision lane kernels against
exact float64, within the a-priori error bound of the module docs, and their errors."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pytest

from robomem import _core
from robomem.errors import UsageError
from robomem.shapes.metrics import cdist_dtw, dtw

Array = npt.NDArray[np.float64]

U32 = 2.0**-24
U64 = 2.0**-53


def gamma(k: int, u: float) -> float:
    return k * u / (1 - k * u)


def bound(a: Array, b: Array, weights: Array | None, d64: float) -> float:
    """The bound of ``robomem.shapes.metrics`` (section *Precision*) on ``|D_f32 − D_f64|``,
    written here from the formula: the exact cost is at most ``d64 / (1 − γ64)``, and
    the f64 kernel's own error ``γ64·D`` is added (its inputs are exact)."""
    n, m, d = len(a), len(b), a.shape[1]
    k = n + m + d + 2
    g32, g64 = gamma(k, U32), gamma(k, U64)
    exact = d64 / (1 - g64)
    s = max(float(np.abs(a).max()), float(np.abs(b).max()))
    w = float(d if weights is None else np.sum(weights))
    e = 2 * U32 * s * math.sqrt(w * (n + m - 1))
    return (g32 * exact + (1 + g32) * e * (2 * math.sqrt(exact) + e) + g64 * exact) * (1 + 1e-12)


def naive_f64(a: Array, b: Array, radius: int | None, weights: Array | None) -> float:
    """The textbook recurrence in float64 over the band (tslearn's mask)."""
    n, m = len(a), len(b)
    w = np.ones(a.shape[1]) if weights is None else weights
    acc = np.full((n + 1, m + 1), np.inf)
    acc[0, 0] = 0.0
    for i in range(n):
        for j in range(m):
            if radius is not None:
                lo, hi = (
                    (i - radius, i + (m - n) + radius)
                    if n <= m
                    else (i - (n - m) - radius, i + radius)
                )
                if not lo <= j <= hi:
                    continue
            c = float(np.sum(w * (a[i] - b[j]) ** 2))
            acc[i + 1, j + 1] = c + min(acc[i, j + 1], acc[i + 1, j], acc[i, j])
    return float(acc[n, m])


def walks(
    rng: np.random.Generator, count: int, d: int, lo: int, hi: int, scale: float, offset: float
) -> list[Array]:
    return [
        np.cumsum(rng.normal(size=(int(rng.integers(lo, hi + 1)), d)), axis=0) * scale + offset
        for _ in range(count)
    ]


CASES = [
    (d, scale, offset, radius, weighted)
    for d in (1, 3, 6)
    for scale, offset in ((1.0, 0.0), (1e-3, 0.0), (1e3, 0.0), (1.0, 1e3), (0.01, -5e4))
    for radius in (None, 3)
    for weighted in (False, True)
]


@pytest.mark.parametrize(("d", "scale", "offset", "radius", "weighted"), CASES)
def test_f32_is_within_the_bound_of_f64(
    d: int, scale: float, offset: float, radius: int | None, weighted: bool
) -> None:
    rng = np.random.default_rng(CASES.index((d, scale, offset, radius, weighted)))
    xs = walks(rng, 21, d, 1, 60, scale, offset)
    weights = rng.uniform(0.1, 3.0, d) if weighted else None
    exact = cdist_dtw(xs, sakoe_chiba_radius=radius, weights=weights, squared=True, n_jobs=1)
    f32 = cdist_dtw(
        xs, sakoe_chiba_radius=radius, weights=weights, squared=True, n_jobs=1, precision="f32"
    )
    dist = cdist_dtw(xs, sakoe_chiba_radius=radius, weights=weights, precision="f32")
    assert f32.dtype == np.float64
    ratios = []
    for i in range(len(xs)):
        assert f32[i, i] == 0.0
        for j in range(i + 1, len(xs)):
            b = bound(xs[i], xs[j], weights, exact[i, j])
            err = abs(f32[i, j] - exact[i, j])
            assert err <= b, (i, j, f32[i, j], exact[i, j], err, b)
            assert f32[j, i] == f32[i, j]
            # the distance: within min(√B, B/√D), and the rounding of the square root
            root = math.sqrt(exact[i, j])
            b_dist = min(math.sqrt(b), b / root if root > 0 else math.inf) + 2**-52 * root
            assert abs(dist[i, j] - root) <= b_dist
            ratios.append(err / b)
    # f32 did round here (the comparison is not of f64 with itself), well below the bound
    assert max(ratios) > 0
    assert float(np.median(ratios)) < 0.2
    print(f"error / bound: median {np.median(ratios):.2e}, max {max(ratios):.2e}")


def test_f32_agrees_with_a_naive_float64_reference() -> None:
    """A few pairs against the textbook recurrence in numpy float64 (independent of the
    core), offsets included, with a band and weights."""
    rng = np.random.default_rng(7)
    for offset, radius, weights in ((0.0, None, None), (1e3, 2, np.array([0.5, 2.0, 1.0]))):
        xs = walks(rng, 5, 3, 5, 30, 1.0, offset)
        f32 = cdist_dtw(
            xs, sakoe_chiba_radius=radius, weights=weights, squared=True, precision="f32"
        )
        for i in range(len(xs)):
            for j in range(i + 1, len(xs)):
                want = naive_f64(xs[i], xs[j], radius, weights)
                err = abs(f32[i, j] - want)
                assert err <= bound(xs[i], xs[j], weights, want) * (1 + 1e-9)
                assert err > 0 or want == 0  # single precision, not the exact kernel


def test_cross_matrix_and_one_point_series() -> None:
    rng = np.random.default_rng(3)
    xs = [*walks(rng, 7, 2, 1, 20, 1.0, 10.0), np.array([[10.0, 10.0]])]
    ys = walks(rng, 19, 2, 1, 20, 1.0, 10.0)
    exact = cdist_dtw(xs, ys, squared=True)
    f32 = cdist_dtw(xs, ys, squared=True, precision="f32")
    assert f32.shape == (8, 19)
    for i, a in enumerate(xs):
        for j, b in enumerate(ys):
            assert abs(f32[i, j] - exact[i, j]) <= bound(a, b, None, exact[i, j])


def test_f64_stays_the_exact_default() -> None:
    rng = np.random.default_rng(5)
    xs = walks(rng, 9, 3, 3, 25, 1.0, 100.0)
    default = cdist_dtw(xs)
    assert np.array_equal(default, cdist_dtw(xs, precision="f64"))
    for i in range(len(xs)):
        for j in range(len(xs)):
            assert default[i, j] == dtw(xs[i], xs[j])
    assert not np.array_equal(default, cdist_dtw(xs, precision="f32"))


@pytest.mark.parametrize("precision", ["f16", "F32", "float32", "", None, 32])
def test_unknown_precision_is_a_usage_error(precision: object) -> None:
    with pytest.raises(UsageError, match="precision must be 'f64' or 'f32'"):
        cdist_dtw([[0.0, 1.0], [1.0]], precision=precision)  # type: ignore[arg-type]
    with pytest.raises(UsageError, match='precision must be "f64" or "f32"'):
        _core.cdist_dtw([np.zeros((2, 1))], precision=str(precision))


def test_values_beyond_float32_are_an_error() -> None:
    ok = [[0.0, 1.0]]
    with pytest.raises(UsageError, match=r"Y\[0\]: value 1e39 at point 1 is beyond single"):
        cdist_dtw(ok, [[2.0, 1e39]], precision="f32")
    # the same input is fine in f64
    assert math.isfinite(cdist_dtw(ok, [[2.0, 1e39]])[0, 0])


def test_a_cost_overflowing_float32_is_an_error_not_inf() -> None:
    xs = [[0.0, 1.0], [1e20, 1e20], [3.0]]
    with pytest.raises(UsageError, match=r"X\[0\] and X\[1\] overflows single precision"):
        cdist_dtw(xs, precision="f32")
    assert np.isfinite(cdist_dtw(xs)).all()
    # large but representable costs are fine, and within the bound
    big = [np.array([[1e17], [-1e17]]), np.array([[0.0]])]
    got = cdist_dtw(big, squared=True, precision="f32")[0, 1]
    want = cdist_dtw(big, squared=True)[0, 1]
    assert abs(got - want) <= bound(big[0], big[1], None, want)


def test_non_finite_input_is_rejected_before_any_kernel() -> None:
    for bad in (np.nan, np.inf):
        with pytest.raises(UsageError, match="non-finite value"):
            cdist_dtw([[0.0, bad], [1.0]], precision="f32")
