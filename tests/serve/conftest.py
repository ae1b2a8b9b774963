"""Fixtures of the service tests (the helpers are in serving.py)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

pytest.importorskip("fastapi")
pytest.importorskip("uvicorn")

from serving import Server, build_memory, start_server


@pytest.fixture(scope="module")
def memory(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """(folder, kb, store): a KB and store of the bundled experiments, in a tmp folder."""
    folder = tmp_path_factory.mktemp("served")
    kb, store = build_memory(folder)
    return folder, kb, store


@pytest.fixture(scope="module")
def server(memory: tuple[Path, Path, Path]) -> Iterator[Server]:
    """A server without a robot (plan answers 409)."""
    folder, kb, store = memory
    running = start_server(folder, kb, store)
    yield running
    running.stop()
