"""The old paths of the shapes (issue 23): ``robomem.metrics``, ``robomem.preprocess`` and
``robomem.cluster`` are kept for one release; each warns on import and gives the objects of
its new place in ``robomem.shapes``. ``robomem.average`` (now a package) and
``robomem.distributed`` keep their names without a warning."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys

import pytest

import robomem.average
import robomem.distributed
import robomem.model
import robomem.shapes
import robomem.shapes.clustering
import robomem.shapes.dbscan
import robomem.shapes.distributed
import robomem.shapes.eps
import robomem.shapes.estimators
import robomem.shapes.metrics
import robomem.shapes.preprocess

# old module → (its __all__, the public names beside it, where each name lives now)
MOVED = {
    "robomem.metrics": (
        ["PruningStats", "cdist_dtw", "dtw", "dtw_neighbors", "dtw_path"],
        ["DatasetLike", "PRECISIONS", "SeriesLike"],
        "robomem.shapes.metrics",
    ),
    "robomem.preprocess": (
        [
            "Preprocess",
            "SeriesInput",
            "as_series",
            "inverse_variance_weights",
            "progress",
            "relative_to_start",
            "resample_arc_length",
        ],
        ["PreprocessFn"],
        "robomem.shapes.preprocess",
    ),
    "robomem.cluster": (
        [
            "TrajectoryDBSCAN",
            "TrajectoryHDBSCAN",
            "TrajectoryKMedoids",
            "TrajectoryOPTICS",
            "auto_min_cluster_size",
            "cluster_motions",
            "dbscan_graph",
            "k_distances",
            "knee_index",
            "plot_k_distance",
            "suggest_eps",
        ],
        ["MotionClusters"],
        "robomem.shapes",
    ),
}

HOMES = {
    "TrajectoryDBSCAN": robomem.shapes.estimators,
    "TrajectoryHDBSCAN": robomem.shapes.estimators,
    "TrajectoryKMedoids": robomem.shapes.estimators,
    "TrajectoryOPTICS": robomem.shapes.estimators,
    "auto_min_cluster_size": robomem.shapes.clustering,
    "cluster_motions": robomem.shapes.clustering,
    "MotionClusters": robomem.shapes.clustering,
    "dbscan_graph": robomem.shapes.dbscan,
    "k_distances": robomem.shapes.eps,
    "knee_index": robomem.shapes.eps,
    "plot_k_distance": robomem.shapes.eps,
    "suggest_eps": robomem.shapes.eps,
}


def _import_afresh(name: str) -> object:
    sys.modules.pop(name, None)  # imported again: the warning again
    __import__(name)  # as an import statement does: the warning points here
    return sys.modules[name]


@pytest.mark.parametrize("old_name", sorted(MOVED))
def test_the_old_module_warns_and_gives_the_same_objects(old_name: str) -> None:
    names, extra, new_name = MOVED[old_name]
    new = importlib.import_module(new_name)
    with pytest.warns(DeprecationWarning, match=rf"import from {new_name}\b") as got:
        old = _import_afresh(old_name)
    assert f"{old_name} is deprecated" in str(got[0].message)
    assert got[0].filename == __file__  # it points at the import, not at the shim
    assert old.__all__ == names  # type: ignore[attr-defined]
    for name in [*names, *extra]:
        assert getattr(old, name) is getattr(new, name), name
        if old_name == "robomem.cluster":
            assert getattr(old, name) is getattr(HOMES[name], name), name


def test_a_fresh_interpreter_warns_for_each_old_path() -> None:
    for old_name, (_, _, new_name) in MOVED.items():
        done = subprocess.run(
            [sys.executable, "-W", "error::DeprecationWarning", "-c", f"import {old_name}"],
            capture_output=True,
            text=True,
            check=False,
        )
        assert done.returncode != 0, old_name
        assert f"{old_name} is deprecated" in done.stderr
        assert new_name in done.stderr
    quiet = subprocess.run(
        [
            sys.executable,
            "-W",
            "error::DeprecationWarning",
            "-c",
            "import robomem.shapes.metrics, robomem.shapes.preprocess, robomem.shapes.estimators,"
            " robomem.shapes.eps, robomem.shapes.clustering, robomem.average, robomem.distributed,"
            " robomem.learn",
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert quiet.returncode == 0, quiet.stderr


def test_the_shapes_package_gives_its_names_lazily() -> None:
    assert sorted(robomem.shapes.__all__) == robomem.shapes.__all__
    for name in robomem.shapes.__all__:
        home = importlib.import_module(robomem.shapes._LAZY[name])
        assert getattr(robomem.shapes, name) is getattr(home, name), name
    with pytest.raises(AttributeError, match="no attribute 'nothing_here'"):
        robomem.shapes.nothing_here  # noqa: B018
    # DTW without scikit-learn: importing the metrics imports no estimator.
    code = (
        "import json, sys\n"
        "import robomem.shapes.metrics, robomem.shapes.preprocess, robomem.recall\n"
        "print(json.dumps(sorted(m for m in sys.modules if m.startswith(('robomem', 'sklearn')))))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    loaded = set(json.loads(out.stdout))
    assert "robomem.shapes.metrics" in loaded
    assert not {m for m in loaded if m.startswith("sklearn")}
    assert "robomem.shapes.estimators" not in loaded


def test_average_is_a_package_with_the_same_names() -> None:
    assert robomem.average.__all__ == [
        "DEFAULT_METHOD",
        "Member",
        "Stereotype",
        "quaternion_mean",
        "simplify",
        "smooth",
        "stereotype",
    ]
    for name in robomem.average.__all__:
        assert hasattr(robomem.average, name), name
    assert robomem.average.Stereotype is robomem.model.Stereotype
    assert callable(robomem.average.stereotype)
    assert robomem.average.DEFAULT_METHOD == "curve"


def test_distributed_gives_the_shapes_functions() -> None:
    for name in ("cdist_dtw", "dtw_neighbors", "row_blocks", "BLOCKS_PER_THREAD"):
        assert getattr(robomem.distributed, name) is getattr(robomem.shapes.distributed, name)
    assert robomem.distributed.__all__ == [
        "cdist_dtw",
        "connect",
        "dtw_neighbors",
        "on_worker",
        "row_blocks",
    ]
