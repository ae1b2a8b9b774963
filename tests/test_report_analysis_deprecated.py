"""The old path of the report's analysis section, ``robomem.report_analysis``: kept for one
release, it warns on import and gives the objects of ``robomem.report.analysis``."""

from __future__ import annotations

import subprocess
import sys

import pytest

import robomem.report.analysis as new


def test_importing_the_old_module_warns_and_gives_the_same_objects() -> None:
    sys.modules.pop("robomem.report_analysis", None)  # imported afresh: the warning again
    with pytest.warns(DeprecationWarning, match=r"import from robomem\.report\.analysis") as got:
        import robomem.report_analysis as old
    assert got[0].filename == __file__  # it points at the import, not at the shim
    assert old.__all__ == new.__all__ == ["Analysis", "KindAreas", "build_analysis"]
    for name in new.__all__:
        assert getattr(old, name) is getattr(new, name)


def test_a_fresh_interpreter_warns_too() -> None:
    done = subprocess.run(
        [sys.executable, "-W", "error::DeprecationWarning", "-c", "import robomem.report_analysis"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode != 0
    assert "robomem.report_analysis is deprecated" in done.stderr
    assert "robomem.report.analysis" in done.stderr
    quiet = subprocess.run(
        [sys.executable, "-W", "error::DeprecationWarning", "-c", "import robomem.report"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert quiet.returncode == 0, quiet.stderr
