"""robomem.shapes.preprocess against direct computations."""

# X (a collection of series) and D (a distance matrix) follow scikit-learn's naming.
# ruff: noqa: N806

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robomem.errors import UsageError
from robomem.model import Trajectory
from robomem.shapes.preprocess import (
    Preprocess,
    as_series,
    inverse_variance_weights,
    relative_to_start,
    resample_arc_length,
)


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(2, 30), m=st.integers(2, 40), d=st.integers(1, 4))
def test_resampled_points_are_equally_spaced_along_the_path(seed, n, m, d):
    rng = np.random.default_rng(seed)
    path = rng.normal(size=(n, d))
    out = resample_arc_length([path], m)[0]
    assert out.shape == (m, d)
    np.testing.assert_allclose(out[0], path[0])
    np.testing.assert_allclose(out[-1], path[-1], atol=1e-9)
    # Each output point lies on the path at arc length i·L/(m−1): check by walking it.
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(steps)])
    for i, target in enumerate(np.linspace(0.0, s[-1], m)):
        k = min(int(np.searchsorted(s, target, side="right")) - 1, n - 2)
        while k > 0 and steps[k] == 0:
            k -= 1
        t = (target - s[k]) / steps[k] if steps[k] > 0 else 0.0
        np.testing.assert_allclose(out[i], path[k] + t * (path[k + 1] - path[k]), atol=1e-9)


def test_zero_length_path_repeats_the_point_and_single_points_too():
    still = np.tile([[1.0, 2.0, 3.0]], (5, 1))
    np.testing.assert_array_equal(resample_arc_length([still], 4)[0], np.tile(still[:1], (4, 1)))
    np.testing.assert_array_equal(
        resample_arc_length([still[:1]], 3)[0], np.tile(still[:1], (3, 1))
    )
    with pytest.raises(UsageError, match="n_points"):
        resample_arc_length([still], 1)


def test_relative_to_start_and_trajectories():
    traj = Trajectory(
        times=[0.0, 1.0, 2.0], positions=[[1.0, 1.0, 1.0], [2.0, 1.0, 1.0], [2.0, 3.0, 1.0]]
    )
    out = relative_to_start([traj])[0]
    np.testing.assert_array_equal(out, [[0, 0, 0], [1, 0, 0], [1, 2, 0]])
    assert Preprocess(n_points=5, relative=True)([traj])[0][2].tolist() == [1.0, 0.5, 0.0]


def test_inverse_variance_weights_equalise_the_dimensions():
    rng = np.random.default_rng(0)
    X = [rng.normal(scale=[1.0, 10.0], size=(50, 2)) for _ in range(4)]
    w = inverse_variance_weights(X)
    pooled = np.concatenate(X)
    np.testing.assert_allclose(w * pooled.var(axis=0), np.full(2, (w * pooled.var(axis=0))[0]))
    assert w.mean() == pytest.approx(1.0)
    np.testing.assert_array_equal(inverse_variance_weights([np.ones((3, 2))]), [1.0, 1.0])


def test_as_series_forms_and_errors():
    assert [s.shape for s in as_series(np.zeros((3, 7, 2)))] == [(7, 2)] * 3
    assert [s.shape for s in as_series(np.zeros((3, 7)))] == [(7, 1)] * 3
    with pytest.raises(UsageError, match="NaN"):
        as_series([np.array([[np.nan]])])
    with pytest.raises(UsageError, match="dimensions"):
        as_series([np.zeros((2, 2)), np.zeros((2, 3))])
    with pytest.raises(UsageError, match="empty"):
        as_series([np.zeros((0, 2))])
    with pytest.raises(UsageError, match="at least 1"):
        as_series([])
