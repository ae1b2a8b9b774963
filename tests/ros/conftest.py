"""Fixtures of the ROS 1 tests (the helpers are in rosing.py)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from rosing import running_master


@pytest.fixture(scope="module")
def master(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, Path]]:
    """A real ROS master on a free loopback port: (its URI, the folder of its logs)."""
    folder = tmp_path_factory.mktemp("ros")
    with running_master(folder) as uri:
        yield uri, folder
