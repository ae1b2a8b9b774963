"""The learning pipeline moved from robomem.kb to robomem.learn (issue 23): the old paths
still work for one release, with a warning, and the store no longer imports learning."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

import robomem.kb
import robomem.learn

MOVED = (
    "Clusterer",
    "LearnReport",
    "LearnedGroup",
    "NoisePolicy",
    "OutcomeFilter",
    "check_clustering",
    "group_episodes",
    "learn",
    "task_kind",
)


@pytest.mark.parametrize("name", MOVED)
def test_the_old_path_warns_and_gives_the_same_object(name: str) -> None:
    with pytest.warns(DeprecationWarning, match=rf"robomem\.learn\.{name}\b") as got:
        old = getattr(robomem.kb, name)
    assert got[0].filename == __file__  # it points at the caller, not at robomem.kb
    assert old is getattr(robomem.learn, name)


def test_from_import_of_the_old_path_warns() -> None:
    with pytest.warns(DeprecationWarning, match=r"robomem\.learn\.learn") as got:
        from robomem.kb import learn
    assert got[0].filename == __file__
    assert learn is robomem.learn.learn


def test_the_store_names_stay_and_do_not_warn() -> None:
    from robomem.kb import (  # noqa: F401
        EXPORT_VERSION,
        KB_FORMAT,
        MIGRATIONS,
        SCHEMA_VERSION,
        Candidate,
        Migration,
        MotionEntry,
        MotionKB,
        MotionSummary,
        StoredMotion,
        UnknownKeyError,
        check_point,
        export_record,
    )

    assert not set(MOVED) & set(robomem.kb.__all__)
    with pytest.raises(AttributeError, match="no attribute 'nothing_here'"):
        robomem.kb.nothing_here  # noqa: B018


def test_importing_the_store_imports_no_learning() -> None:
    code = (
        "import json, sys\n"
        "import robomem.kb\n"
        "print(json.dumps(sorted(m for m in sys.modules if m.startswith('robomem'))))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    loaded = set(json.loads(out.stdout))
    assert "robomem.kb.store" in loaded
    for module in (
        "robomem.learn",
        "robomem.shapes",
        "robomem.cluster",
        "robomem.average",
        "robomem.preprocess",
        "robomem.metrics",
        "robomem.distributed",
    ):
        assert module not in loaded, module
