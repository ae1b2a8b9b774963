"""The CI rule of conftest.py, run on a test of its own in a pytest of its own."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent

CASE = """
import pytest
from pathlib import Path

def test_needs_shared():
    path = Path("{missing}")
    if not path.exists():
        pytest.skip(f"{{path}} is absent (../shared is not beside this checkout)")

def test_other_skip():
    pytest.skip("no chromium")
"""


def _run(tmp_path: Path, ci: str | None) -> subprocess.CompletedProcess[str]:
    folder = tmp_path / "repo" / "tests"  # conftest.py looks for tmp_path/shared/data
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(HERE / "conftest.py", folder / "conftest.py")
    (folder / "test_case.py").write_text(CASE.format(missing=tmp_path / "nowhere.owl"))
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    if ci is not None:
        env["CI"] = ci
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(folder)],
        capture_output=True,
        text=True,
        env=env,
        cwd=folder.parent,
        timeout=120,
        check=False,
    )


def test_in_ci_a_missing_shared_file_fails_when_the_shared_data_exists(tmp_path: Path) -> None:
    (tmp_path / "shared" / "data").mkdir(parents=True)
    here = _run(tmp_path, None)
    assert here.returncode == 0, here.stdout
    assert "2 skipped" in here.stdout
    ci = _run(tmp_path, "true")
    assert ci.returncode == 1, ci.stdout
    assert "1 failed" in ci.stdout and "1 skipped" in ci.stdout
    assert "CI=true and" in ci.stdout and "nowhere.owl is absent" in ci.stdout


def test_in_ci_without_any_shared_data_the_skips_stay_and_are_counted(tmp_path: Path) -> None:
    ci = _run(tmp_path, "true")
    assert ci.returncode == 0, ci.stdout
    assert "2 skipped" in ci.stdout
    assert "CI=true without" in ci.stdout and "1 tests that need it skipped" in ci.stdout
