"""The README's commands and Python examples run as shown (examples/readme_walkthrough.py)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from robomem.kb import MotionKB

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "examples"))

import readme_walkthrough  # noqa: E402


def test_the_walkthrough_finds_every_command_of_the_readme() -> None:
    # An independent count: the README's lines that start a robomem command inside a
    # fenced shell block, and its python blocks.
    commands = 0
    inside: str | None = None
    for line in (ROOT / "README.md").read_text(encoding="utf-8").splitlines():
        if line.startswith("```"):
            inside = None if inside is not None else line[3:].strip()
        elif inside in ("", "sh") and line.startswith("robomem "):
            commands += 1
    blocks = (ROOT / "README.md").read_text(encoding="utf-8").count("```python")
    found = readme_walkthrough.steps()
    assert sum(s.kind == "command" for s in found) == commands > 10
    assert sum(s.kind == "python" for s in found) == blocks >= 4
    assert [s.line for s in found] == sorted(s.line for s in found)


def test_a_command_is_found_with_its_line(tmp_path: Path) -> None:
    readme = tmp_path / "README.md"
    readme.write_text("x\n```sh\nrobomem tasks no-such.owl\n```\n", encoding="utf-8")
    (step,) = readme_walkthrough.steps(readme)
    assert (step.kind, step.line, step.text) == ("command", 3, "robomem tasks no-such.owl")


@pytest.mark.skipif(
    not Path(sys.executable).with_name("robomem").is_file(), reason="no robomem command installed"
)
def test_every_command_of_the_readme_runs_as_shown(tmp_path: Path) -> None:
    done = subprocess.run(
        [
            sys.executable,
            str(ROOT / "examples" / "readme_walkthrough.py"),
            "--keep",
            tmp_path / "w",
        ],
        capture_output=True,
        text=True,
        check=False,
        timeout=900,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert "ran as shown" in done.stdout
    # What the README promises a new user: learn stores motions, and recall finds one
    # that the shipped Panda can follow.
    with MotionKB(tmp_path / "w" / "motions.sqlite", readonly=True) as kb:
        assert len(kb) >= 1
    found = readme_walkthrough.steps()
    (n,) = [k for k, s in enumerate(found, 1) if s.text.startswith("robomem recall ")]
    answer = json.loads((tmp_path / "w" / "walkthrough-output" / f"{n:02d}.out").read_text())
    assert answer["candidates"] and all(c["check"]["accepted"] for c in answer["candidates"])
