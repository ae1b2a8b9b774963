"""Clustering trajectories by shape: robomem's estimators against tslearn and aeon.

On ArticularyWordRecognition (TRAIN+TEST: 575 series, 144 × 9, 25 classes) and LIBRAS
(360 series, 45 × 2, 15 classes), from ``../shared/data/motion``: ARI and NMI against
the class labels of

- TrajectoryDBSCAN with ``suggest_eps`` (no labels), and with the knee rule;
- TrajectoryDBSCAN at its best eps on a grid (labels pick the grid point: an oracle);
- TrajectoryOPTICS, TrajectoryHDBSCAN (no labels);
- TrajectoryKMedoids (FasterPAM) with the true number of classes;
- tslearn ``TimeSeriesKMeans(metric="dtw")`` and aeon ``TimeSeriesKMedoids(distance="dtw")``
  with the true number of classes, in the same run (settings and timings printed).

Then the preprocessing options (arc-length resampling, relative to start, inverse-variance
dimension weights), each on and off, on the same algorithms run on one DTW matrix per
option. ``--quick``: LIBRAS only, fewer options, peers capped harder. ``--scale``:
20,000 random-walk 3-D series of length 200 in a few hundred clusters of noisy copies,
clustered with TrajectoryDBSCAN; prints time and peak RSS (target: within 8 GB).
"""

# X (a collection of series) and D (a distance matrix) follow scikit-learn's naming.
# ruff: noqa: N803, N806

from __future__ import annotations

import argparse
import resource
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from sklearn.cluster import HDBSCAN
from sklearn.metrics import adjusted_rand_score, normalized_mutual_info_score

from robomem.io.datasets import MotionDataset, load_articulary_word_recognition, load_libras
from robomem.shapes import (
    TrajectoryDBSCAN,
    TrajectoryHDBSCAN,
    TrajectoryKMedoids,
    TrajectoryOPTICS,
    cluster_motions,
    dbscan_graph,
    suggest_eps,
)
from robomem.shapes.metrics import cdist_dtw
from robomem.shapes.preprocess import Preprocess, inverse_variance_weights

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "motion"
MIN_SAMPLES = 5


def scores(y: Any, labels: Any) -> tuple[float, float]:
    return float(adjusted_rand_score(y, labels)), float(normalized_mutual_info_score(y, labels))


def dbscan_on_matrix(D: np.ndarray, eps: float, min_samples: int) -> np.ndarray:
    import scipy.sparse as sp

    within = eps >= D
    np.fill_diagonal(within, True)
    rows, cols = np.nonzero(within)
    values = D[rows, cols]
    graph = sp.csr_matrix((values, (rows, cols)), shape=D.shape)
    return dbscan_graph(graph, min_samples)[0]


def eps_grid(D: np.ndarray, size: int) -> np.ndarray:
    """``size`` geometric steps up to the 20th percentile of all distances, and ``size``
    quantiles of the k-distances (where DBSCAN's answer changes fastest)."""
    others = D + np.diag(np.full(D.shape[0], np.inf))
    low = float(np.min(others))
    high = float(np.quantile(D[np.triu_indices(D.shape[0], 1)], 0.2))
    kd = np.sort(others, axis=1)[:, MIN_SAMPLES - 2]
    return np.unique(
        np.concatenate(
            [np.geomspace(max(low, 1e-9), high, size), np.quantile(kd, np.linspace(0, 1, size))]
        )
    )


def oracle_eps(D: np.ndarray, y: Any, size: int) -> tuple[float, float]:
    best = (-1.0, 0.0)
    for eps in eps_grid(D, size):
        ari = scores(y, dbscan_on_matrix(D, float(eps), MIN_SAMPLES))[0]
        best = max(best, (ari, float(eps)))
    return best[1], best[0]


def timed(run: Callable[[], Any]) -> tuple[float, Any]:
    start = time.perf_counter()
    out = run()
    return time.perf_counter() - start, out


def estimators_table(data: MotionDataset, quick: bool) -> None:
    X, y = list(data.series), data.labels
    k = len(data.classes)
    print(f"\n{data.name}: {len(X)} series of shape {X[0].shape}, {k} classes")
    rows: list[tuple[str, float, float, float, str]] = []

    seconds, D = timed(lambda: cdist_dtw(X))
    print(f"cdist_dtw (robomem, all cores): {seconds:.1f} s")
    t_eps, eps = timed(lambda: suggest_eps(D, MIN_SAMPLES, metric="precomputed"))
    knee = suggest_eps(D, MIN_SAMPLES, metric="precomputed", method="knee")
    best_eps, _ = oracle_eps(D, y, 60 if quick else 120)
    for name, e in (
        ("DBSCAN, suggest_eps (silhouette)", eps),
        ("DBSCAN, k-distance knee", knee),
        ("DBSCAN, best eps on grid (oracle)", best_eps),
    ):
        sec, model = timed(lambda e=e: TrajectoryDBSCAN(eps=e, min_samples=MIN_SAMPLES).fit(X))
        note = f"eps={e:.4g}, {model.n_clusters_} clusters, noise {np.mean(model.labels_ < 0):.0%}"
        if name.startswith("DBSCAN, suggest"):
            note += f", suggest_eps {t_eps:.1f} s on the matrix"
        rows.append((name, *scores(y, model.labels_), sec, note))
    sec, model = timed(lambda: TrajectoryOPTICS(min_samples=MIN_SAMPLES).fit(X))
    rows.append(
        (
            "OPTICS (xi=0.05)",
            *scores(y, model.labels_),
            sec,
            f"noise {np.mean(model.labels_ < 0):.0%}",
        )
    )
    sec, model = timed(lambda: TrajectoryHDBSCAN(min_cluster_size=MIN_SAMPLES).fit(X))
    rows.append(
        (
            "HDBSCAN (min_cluster_size=5)",
            *scores(y, model.labels_),
            sec,
            f"noise {np.mean(model.labels_ < 0):.0%}",
        )
    )
    sec, found = timed(lambda: cluster_motions(X))
    rows.append(
        (
            f"cluster_motions (learn's defaults: mcs {found.min_cluster_size}, tol 0.01)",
            *scores(y, found.labels),
            sec,
            f"noise {np.mean(found.labels < 0):.0%}, {found.joined} joined by the tolerance",
        )
    )
    sec, model = timed(lambda: TrajectoryKMedoids(n_clusters=k, random_state=0).fit(X))
    rows.append((f"KMedoids FasterPAM (k={k})", *scores(y, model.labels_), sec, "true k"))

    from aeon.clustering import TimeSeriesKMedoids
    from tslearn.clustering import TimeSeriesKMeans

    cube = np.stack(X)  # both datasets are equal-length
    iters, bary = (5, 5) if quick else (10, 10)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sec, labels = timed(
            lambda: TimeSeriesKMeans(
                n_clusters=k,
                metric="dtw",
                max_iter=iters,
                max_iter_barycenter=bary,
                n_init=1,
                random_state=0,
                n_jobs=-1,
            ).fit_predict(cube)
        )
    rows.append(
        (
            f"tslearn TimeSeriesKMeans dtw (k={k})",
            *scores(y, labels),
            sec,
            f"true k, max_iter={iters}, max_iter_barycenter={bary}, n_init=1",
        )
    )
    aeon_iter = 10 if quick else 30
    sec, labels = timed(
        lambda: TimeSeriesKMedoids(
            n_clusters=k,
            distance="dtw",
            method="pam",
            n_init=1,
            max_iter=aeon_iter,
            random_state=0,
        ).fit_predict(np.transpose(cube, (0, 2, 1)))
    )
    rows.append(
        (
            f"aeon TimeSeriesKMedoids dtw (k={k})",
            *scores(y, labels),
            sec,
            f"true k, method=pam, max_iter={aeon_iter}, n_init=1",
        )
    )

    print(f"{'estimator':<40} {'ARI':>6} {'NMI':>6} {'fit s':>7}  notes")
    for name, ari, nmi, sec, note in rows:
        print(f"{name:<40} {ari:6.3f} {nmi:6.3f} {sec:7.1f}  {note}")


def preprocessing_table(data: MotionDataset, quick: bool) -> None:
    X, y = list(data.series), data.labels
    k = len(data.classes)
    length = X[0].shape[0]
    options: dict[str, tuple[Preprocess, bool]] = {
        "raw": (Preprocess(), False),
        f"arc-length resample ({length})": (Preprocess(n_points=length), False),
        "relative to start": (Preprocess(relative=True), False),
        "inverse-variance weights": (Preprocess(), True),
    }
    if not quick:
        options["arc-length + relative"] = (Preprocess(n_points=length, relative=True), False)
        options["arc-length + weights"] = (Preprocess(n_points=length), True)
    print(f"\n{data.name}: preprocessing (ARI; DBSCAN min_samples={MIN_SAMPLES})")
    header = ("option", "DBSCAN sugg", "DBSCAN best", "HDBSCAN", f"KMedoids k={k}")
    print(f"{header[0]:<30} " + " ".join(f"{h:>13}" for h in header[1:]))
    for name, (step, weighted) in options.items():
        series = step(X)
        weights = inverse_variance_weights(series) if weighted else None
        D = cdist_dtw(series, weights=weights)
        eps = suggest_eps(D, MIN_SAMPLES, metric="precomputed")
        sugg = scores(y, dbscan_on_matrix(D, eps, MIN_SAMPLES))[0]
        _, best = oracle_eps(D, y, 60 if quick else 120)
        hdb = HDBSCAN(min_cluster_size=MIN_SAMPLES, metric="precomputed", copy=True).fit(D)
        import kmedoids

        km = kmedoids.fasterpam(D, k, random_state=0)
        row = (sugg, best, scores(y, hdb.labels_)[0], scores(y, km.labels)[0])
        print(f"{name:<30} " + " ".join(f"{v:13.3f}" for v in row))


def scale(n_series: int, length: int, n_clusters: int) -> None:
    rng = np.random.default_rng(0)
    steps = 0.1 * rng.standard_normal((n_clusters, length, 3))
    bases = np.cumsum(steps, axis=1)
    member = rng.integers(0, n_clusters, n_series)
    noise = 0.01
    X = bases[member] + noise * rng.standard_normal((n_series, length, 3))
    # Two noisy copies differ by N(0, 2 noise²) in each of 3 × length coordinates.
    typical = noise * np.sqrt(2 * 3 * length)
    eps = 1.5 * typical
    print(
        f"\nscale: {n_series} random-walk series of shape ({length}, 3), {n_clusters} "
        f"clusters of noisy copies (σ={noise}); eps={eps:.3f}"
    )
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    seconds, model = timed(lambda: TrajectoryDBSCAN(eps=eps, min_samples=MIN_SAMPLES).fit(X))
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    ari = adjusted_rand_score(member, model.labels_)
    print(
        f"TrajectoryDBSCAN: {seconds:.1f} s, {model.n_clusters_} clusters, ARI {ari:.3f}, "
        f"{model.n_edges_} edges, mean degree {model.mean_degree_:.1f}"
    )
    print(f"pruning: {model.pruning_stats_}")
    print(
        f"peak RSS {peak / 2**20:.2f} GiB (before fit {rss_before / 2**20:.2f} GiB); "
        f"target 8 GiB: {'met' if peak < 8 * 2**20 else 'MISSED'}"
    )
    if peak >= 8 * 2**20:
        sys.exit(1)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="LIBRAS only, fewer options")
    parser.add_argument("--scale", action="store_true", help="only the 20,000-series run")
    args = parser.parse_args(argv)
    if args.scale:
        scale(20_000, 200, 300)
        return 0
    if not DATA.is_dir():
        print(f"skipped: the motion datasets are not at {DATA} (../shared/data/motion)")
        return 0
    datasets = [load_libras(DATA / "Libras")]
    if not args.quick:
        datasets.insert(0, load_articulary_word_recognition(DATA / "ArticularyWordRecognition"))
    for data in datasets:
        if data.skipped:
            print(f"{data.name}: skipped lines {dict(data.skipped)}")
        estimators_table(data, args.quick)
        preprocessing_table(data, args.quick)
    return 0


if __name__ == "__main__":
    sys.exit(main())
