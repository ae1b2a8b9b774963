"""What every test shares: in CI, the data beside the checkout is required.

Tests that read ``../shared/data`` skip, saying "../shared", when what they need is
not there. In CI (``CI=true``) with ``../shared/data`` beside the checkout, such a skip
means a path or the data went wrong: it is reported as a failure instead. Where CI has
no ``../shared/data`` at all (a clone on its own), the skips stay skips and the summary
says so in one line.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")
_MARK = "../shared"
_skipped_for_shared: list[str] = []


def _shared_skip(report: pytest.TestReport) -> str | None:
    """The reason of a skip for missing ../shared data, or None."""
    if not report.skipped or not isinstance(report.longrepr, tuple):
        return None
    reason = str(report.longrepr[2])
    return reason if _MARK in reason else None


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[Any]) -> Iterator[Any]:
    report: pytest.TestReport = yield
    reason = _shared_skip(report) if _CI else None
    if reason is not None:
        if SHARED_DATA.is_dir():
            report.outcome = "failed"
            report.longrepr = f"CI=true and {SHARED_DATA} exists, yet this skipped: {reason}"
        else:
            _skipped_for_shared.append(item.nodeid)
    return report


def pytest_terminal_summary(terminalreporter: Any) -> None:
    if _skipped_for_shared:
        terminalreporter.write_line(
            f"CI=true without {SHARED_DATA}: {len(_skipped_for_shared)} tests that need it skipped",
            yellow=True,
        )
