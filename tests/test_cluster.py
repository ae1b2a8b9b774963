"""robomem.shapes' clustering: DBSCAN on the ε-graph against full-matrix references, the other
estimators against the libraries they wrap, eps suggestion, and scikit-learn's checks."""

# X (a collection of series) and D (a distance matrix) follow scikit-learn's naming.
# ruff: noqa: N803, N806

from __future__ import annotations

import itertools

import matplotlib
import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.cluster import DBSCAN, HDBSCAN, OPTICS
from sklearn.utils._param_validation import InvalidParameterError
from sklearn.utils.estimator_checks import parametrize_with_checks

from robomem.model import Trajectory
from robomem.shapes import (
    TrajectoryDBSCAN,
    TrajectoryHDBSCAN,
    TrajectoryKMedoids,
    TrajectoryOPTICS,
    dbscan_graph,
    k_distances,
    knee_index,
    plot_k_distance,
    suggest_eps,
)
from robomem.shapes.metrics import cdist_dtw

matplotlib.use("Agg")


def random_series(seed: int, n: int, d: int = 2) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    centres = rng.normal(scale=3.0, size=(max(1, n // 4), 1, d))
    return [
        centres[rng.integers(len(centres))] + rng.normal(size=(int(rng.integers(3, 9)), d))
        for _ in range(n)
    ]


def reference_dbscan(D: np.ndarray, eps: float, min_samples: int) -> np.ndarray:
    """DBSCAN on the full matrix by breadth-first search, with the documented border rule."""
    n = D.shape[0]
    neighbours = [np.flatnonzero(D[i] <= eps) for i in range(n)]
    core = np.array([len(set(nb) | {i}) >= min_samples for i, nb in enumerate(neighbours)])
    labels = np.full(n, -1)
    next_label = 0
    for start in range(n):  # by increasing index: clusters numbered by smallest member
        if not core[start] or labels[start] >= 0:
            continue
        labels[start] = next_label
        queue = [start]
        while queue:
            i = queue.pop()
            for j in neighbours[i]:
                if core[j] and labels[j] < 0:
                    labels[j] = next_label
                    queue.append(j)
        next_label += 1
    out = labels.copy()
    for i in np.flatnonzero(~core):
        candidates = [(D[i, j], labels[j]) for j in neighbours[i] if core[j] and j != i]
        if candidates:
            out[i] = min(candidates)[1]
    return out


def canonical(labels: np.ndarray) -> list[frozenset[int]]:
    """The partition as a set of clusters (noise as singletons marked negative)."""
    groups: dict[int, set[int]] = {}
    for i, label in enumerate(labels):
        groups.setdefault(int(label) if label >= 0 else -1 - i, set()).add(i)
    return sorted((frozenset(g) for g in groups.values()), key=min)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    n=st.integers(1, 30),
    quantile=st.floats(0.0, 1.0),
    min_samples=st.integers(1, 7),
)
def test_dbscan_on_the_graph_equals_dbscan_on_the_full_matrix(seed, n, quantile, min_samples):
    X = random_series(seed, n)
    D = cdist_dtw(X)
    eps = float(np.quantile(D, quantile)) or 0.5
    model = TrajectoryDBSCAN(eps=eps, min_samples=min_samples).fit(X)
    expected = reference_dbscan(D, eps, min_samples)
    np.testing.assert_array_equal(model.labels_, expected)

    # scikit-learn agrees on the core series, on noise, and on how cores are grouped
    # (not on borders: it gives a border to whichever cluster reaches it first).
    sk = DBSCAN(eps=eps, min_samples=min_samples, metric="precomputed").fit(D)
    np.testing.assert_array_equal(model.core_sample_indices_, sk.core_sample_indices_)
    np.testing.assert_array_equal(model.labels_ == -1, sk.labels_ == -1)
    core = model.core_sample_indices_
    assert canonical(model.labels_[core]) == canonical(sk.labels_[core])
    assert model.n_clusters_ == len(set(sk.labels_) - {-1})


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(2, 30), min_samples=st.integers(1, 5))
def test_labels_are_deterministic_and_independent_of_input_order(seed, n, min_samples):
    X = random_series(seed, n)
    D = cdist_dtw(X)
    eps = float(np.median(D))
    first = TrajectoryDBSCAN(eps=eps, min_samples=min_samples).fit(X).labels_
    again = TrajectoryDBSCAN(eps=eps, min_samples=min_samples).fit(X).labels_
    np.testing.assert_array_equal(first, again)
    perm = np.random.default_rng(seed).permutation(n)
    permuted = TrajectoryDBSCAN(eps=eps, min_samples=min_samples).fit([X[i] for i in perm]).labels_
    back = np.empty_like(permuted)
    back[perm] = permuted  # back[i]: label of series i in the permuted run
    assert canonical(back) == canonical(first)
    # Clusters are numbered by their smallest core member (borders may come earlier).
    model = TrajectoryDBSCAN(eps=eps, min_samples=min_samples).fit(X)
    core = np.zeros(n, dtype=bool)
    core[model.core_sample_indices_] = True
    labels = model.labels_
    firsts = [int(np.flatnonzero((labels == c) & core)[0]) for c in range(labels.max() + 1)]
    assert firsts == sorted(firsts)


def test_border_goes_to_the_nearest_core_and_ties_to_the_smaller_label():
    # 0-3 and 5-8 are core 4-cliques (min_samples 4); 4 touches 3 and 5 only: a border.
    n = 9
    D = np.full((n, n), 10.0)
    for group in ([0, 1, 2, 3], [5, 6, 7, 8]):
        for a, b in itertools.combinations(group, 2):
            D[a, b] = D[b, a] = 1.0
    np.fill_diagonal(D, 0.0)
    for left, right in ((2.0, 1.5), (1.5, 2.0), (2.0, 2.0)):
        D[4, 3] = D[3, 4] = left
        D[4, 5] = D[5, 4] = right
        graph = sp.csr_matrix(np.where(D <= 2.0, D, 0.0))
        graph.setdiag(0.0)  # explicit zeros stay stored
        labels, core = dbscan_graph(graph, 4)
        assert core.tolist() == [0, 1, 2, 3, 5, 6, 7, 8]
        assert labels[[0, 1, 2, 3, 5, 6, 7, 8]].tolist() == [0] * 4 + [1] * 4
        assert labels[4] == (1 if right < left else 0)
        np.testing.assert_array_equal(labels, reference_dbscan(D, 2.0, 4))


def test_explicit_zero_distances_count_as_neighbours():
    X = [np.zeros((4, 2))] * 3 + [np.ones((4, 2)) * 50]
    model = TrajectoryDBSCAN(eps=0.5, min_samples=3).fit(X)
    assert model.labels_.tolist() == [0, 0, 0, -1]
    assert model.n_edges_ == 3
    assert model.mean_degree_ == pytest.approx(6 / 4)


def test_inputs_trajectories_3d_arrays_and_preprocess():
    rng = np.random.default_rng(5)
    base = [np.cumsum(rng.normal(size=(12, 3)), axis=0) for _ in range(2)]
    arrays = [base[i % 2] + 0.01 * rng.normal(size=(12, 3)) for i in range(10)]
    trajs = [Trajectory(times=np.arange(12.0), positions=a) for a in arrays]
    a = TrajectoryDBSCAN(eps=1.0, min_samples=3).fit(arrays).labels_
    b = TrajectoryDBSCAN(eps=1.0, min_samples=3).fit(trajs).labels_
    c = TrajectoryDBSCAN(eps=1.0, min_samples=3).fit(np.stack(arrays)).labels_
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)
    assert a.tolist() == [0, 1] * 5
    # A shifted copy of each series is its own cluster unless only shape is compared.
    shifted = [*arrays, *(x + 100.0 for x in arrays)]
    assert TrajectoryDBSCAN(eps=1.0, min_samples=3).fit(shifted).n_clusters_ == 4
    shape_only = TrajectoryDBSCAN(
        eps=1.0, min_samples=3, preprocess=lambda xs: [x - x[0] for x in xs]
    ).fit(shifted)
    assert shape_only.n_clusters_ == 2


def test_weights_reach_the_metric():
    X = [np.array([[0.0, 0.0]]), np.array([[0.0, 3.0]]), np.array([[1.0, 0.0]])]
    # Dimension 1 weighted 0: series 0 and 1 coincide.
    model = TrajectoryDBSCAN(eps=0.5, min_samples=2, weights=[1.0, 0.0]).fit(X)
    assert model.labels_.tolist() == [0, 0, -1]
    np.testing.assert_array_equal(model.weights_, [1.0, 0.0])
    with pytest.raises(ValueError, match="weights"):
        TrajectoryDBSCAN(eps=0.5, weights=[1.0]).fit(X)


def test_parameters_are_validated_in_fit_not_init():
    model = TrajectoryDBSCAN(eps=-1.0)  # no error yet
    with pytest.raises(InvalidParameterError, match="eps"):
        model.fit([[0.0, 1.0]])
    with pytest.raises(InvalidParameterError, match="method"):
        TrajectoryKMedoids(method="nope").fit([[0.0], [1.0]])


def test_k_distances_and_knee_against_brute_force():
    X = random_series(3, 20)
    D = cdist_dtw(X)
    for min_samples in (2, 4, 6):
        expected = [sorted(np.delete(D[i], i))[min_samples - 2] for i in range(len(X))]
        np.testing.assert_allclose(k_distances(X, min_samples), expected)
        np.testing.assert_allclose(k_distances(D, min_samples, metric="precomputed"), expected)
    # The knee of a curve that is flat, then steep, is the last flat point.
    curve = np.concatenate([np.linspace(1.0, 1.2, 30), np.linspace(3.0, 9.0, 10)])
    assert knee_index(curve) == 29
    # Points on a line at 0, 1, …, 9 and then 20, 40: 1-distances 1 (x10), 11, 20.
    points = np.array([*range(10), 20.0, 40.0])
    D1 = np.abs(np.subtract.outer(points, points))
    np.testing.assert_allclose(
        np.sort(k_distances(D1, 2, metric="precomputed")), [1.0] * 10 + [11.0, 20.0]
    )
    assert suggest_eps(D1, 2, metric="precomputed", method="knee") == 1.0


def test_suggest_eps_separates_well_separated_groups():
    rng = np.random.default_rng(7)
    X = [c + 0.1 * rng.normal(size=(10, 2)) for c in (0.0, 5.0, 10.0) for _ in range(12)]
    eps = suggest_eps(X, 5)
    D = cdist_dtw(X)
    within = max(
        D[i, j]
        for g in range(3)
        for i in range(12 * g, 12 * g + 12)
        for j in range(12 * g, 12 * g + 12)
    )
    assert eps < D[:12, 12:].min()
    model = TrajectoryDBSCAN(eps="auto", min_samples=5).fit(X)
    assert model.eps_ == pytest.approx(eps)
    assert model.n_clusters_ == 3 and within > 0


def test_plot_k_distance_marks_the_eps():
    D = np.abs(np.subtract.outer(np.arange(10.0), np.arange(10.0)))
    ax = plot_k_distance(D, 3, eps=2.5, metric="precomputed")
    lines = ax.get_lines()
    np.testing.assert_allclose(
        lines[0].get_ydata(), np.sort(k_distances(D, 3, metric="precomputed"))
    )
    assert any(np.allclose(line.get_ydata(), 2.5) for line in lines[1:])


def test_optics_on_the_sparse_graph_equals_optics_on_the_full_matrix():
    X = random_series(11, 40)
    D = cdist_dtw(X)
    max_eps = float(np.quantile(D, 0.2))
    ours = TrajectoryOPTICS(min_samples=4, max_eps=max_eps).fit(X)
    ref = OPTICS(min_samples=4, max_eps=max_eps, metric="precomputed").fit(D)
    np.testing.assert_array_equal(ours.labels_, ref.labels_)
    np.testing.assert_array_equal(ours.ordering_, ref.ordering_)
    np.testing.assert_allclose(ours.reachability_, ref.reachability_)
    np.testing.assert_allclose(ours.core_distances_, ref.core_distances_)
    assert np.isinf(ours.core_distances_).any()  # some rows needed padding


def test_hdbscan_and_kmedoids_on_the_dtw_matrix():
    X = random_series(13, 30)
    D = cdist_dtw(X)
    ours = TrajectoryHDBSCAN(min_cluster_size=4).fit(X)
    ref = HDBSCAN(min_cluster_size=4, metric="precomputed", copy=True).fit(D)
    np.testing.assert_array_equal(ours.labels_, ref.labels_)
    np.testing.assert_allclose(ours.probabilities_, ref.probabilities_)
    km = TrajectoryKMedoids(n_clusters=4, random_state=0).fit(X)
    medoids = km.medoid_indices_
    assert len(set(medoids.tolist())) == 4
    nearest = D[:, medoids].min(axis=1)
    np.testing.assert_allclose(D[np.arange(30), medoids[km.labels_]], nearest)
    assert km.inertia_ == pytest.approx(nearest.sum())
    again = TrajectoryKMedoids(n_clusters=4, random_state=0).fit(X)
    np.testing.assert_array_equal(again.labels_, km.labels_)


# The checks that assume something no series clusterer can honour; the rest run, with a
# 2-D X of shape (n_samples, n_features) read as n_samples univariate series.
EXPECTED_FAILED = {
    "check_n_features_in": "series have lengths, not features: n_features_in_ is not set",
    "check_n_features_in_after_fitting": "likewise: no n_features_in_, no feature count check",
    "check_dtype_object": "object arrays are read as sequences of series",
}

OPTICS_FAILED = {
    "check_clustering": "xi-steep OPTICS leaves most of the check's 3-blob data as noise "
    "(ARI < 0.4), as sklearn's OPTICS would on the same DTW distances",
    "check_clustering(readonly_memmap=True)": "the same",
}


@parametrize_with_checks(
    [
        TrajectoryDBSCAN(eps=1.0, min_samples=3),
        TrajectoryOPTICS(min_samples=3),
        TrajectoryHDBSCAN(min_cluster_size=3),
        TrajectoryKMedoids(n_clusters=3, random_state=0),
    ],
    expected_failed_checks=lambda est: (
        {**EXPECTED_FAILED, **OPTICS_FAILED}
        if isinstance(est, TrajectoryOPTICS)
        else EXPECTED_FAILED
    ),
)
def test_sklearn_estimator_checks(estimator, check):
    check(estimator)
