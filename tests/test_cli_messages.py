"""What the command says: every word of it, in terms a user can act on (issue 17)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from robomem.cli import app
from robomem.kb import MotionKB

ROOT = Path(__file__).resolve().parents[1]
PR2_ARM = ROOT / "examples" / "robots" / "pr2_right_arm.urdf"
SIM = ROOT / "examples" / "data" / "sim"
runner = CliRunner()


def run(*args: Any) -> Any:
    return runner.invoke(app, [str(a) for a in args])


def said(text: str) -> str:
    """``text`` with rich's line wrapping undone."""
    return " ".join(text.split())


def empty_kb(tmp_path: Path) -> Path:
    path = tmp_path / "motions.sqlite"
    MotionKB(path).close()
    return path


# --- square brackets are words, not console markup --------------------------------------


def test_an_error_keeps_its_brackets(tmp_path: Path) -> None:
    kb = empty_kb(tmp_path)
    move = ["--task", "GRASP", "--frame", "panda_hand", "--goal", 0.6, 0.25, 0.3]
    result = run("recall", "--kb", kb, "--start", "nan", 0, 0.49, *move)
    assert result.exit_code == 1
    assert "start must be finite, got [nan, 0.0, 0.49]" in said(result.stderr)
    # A user's path with brackets in it is named as given.
    missing = tmp_path / "[sim]" / "cram_log.owl"
    result = run("tasks", missing)
    assert result.exit_code == 1
    assert "[sim]" in result.stderr and str(missing) in said(result.stderr).replace(" ", "")


def test_a_help_text_keeps_its_brackets() -> None:
    result = run("simulate", "--help")
    assert result.exit_code == 0
    assert "pip install 'robomem[sim]'" in said(result.stdout)


# --- --start X Y Z and the IK chain ----------------------------------------------------------


def test_the_numbers_of_an_option_have_one_parser() -> None:
    import typer

    from robomem.cli import _number_parser

    parse = _number_parser("A B", "two", ", metres")
    assert parse("1.5") == 1.5 and parse("-2") == -2.0
    with pytest.raises(typer.BadParameter, match="'--x' is an option, not a number: give two"):
        parse("--x")
    with pytest.raises(typer.BadParameter, match=r"^'a' is not a number \(A B, metres\)$"):
        parse("a")


def test_a_pose_number_left_out_is_named_not_swallowed(tmp_path: Path) -> None:
    kb = empty_kb(tmp_path)
    chain = ["--urdf", "u.urdf", "--base-link", "b", "--tip-link", "t", "--scene", "s.json"]
    start = ["--start-joints", "0 0"]
    result = run("plan", "--kb", kb, *chain, *start, "--goal", 0.5, 0, 0.3, 1, 0, 0, "--json")
    assert result.exit_code == 2
    text = said(result.output)
    assert "'--json' is an option, not a number: give seven numbers, X Y Z QX QY QZ QW" in text
    result = run("plan", "--kb", kb, *chain, *start, "--goal", 0.5, 0, "z", 1, 0, 0, 0)
    assert result.exit_code == 2
    assert "'z' is not a number (X Y Z QX QY QZ QW)" in said(result.output)


def test_a_coordinate_left_out_is_named_not_swallowed(tmp_path: Path) -> None:
    kb = empty_kb(tmp_path)
    move = ["--task", "GRASP", "--frame", "panda_hand"]
    result = run("recall", "--kb", kb, *move, "--start", 0.3, 0, "--goal", 0.6, 0.25, 0.3)
    assert result.exit_code == 2
    text = said(result.output)
    assert "'--start'" in text and "'--goal' is an option, not a number" in text
    assert "three numbers" in text
    result = run("recall", "--kb", kb, *move, "--start", 0.3, "x", 0, "--goal", 0.6, 0.25, 0.3)
    assert result.exit_code == 2 and "'x' is not a number" in said(result.output)
    # Negative numbers are numbers.
    result = run("recall", "--kb", kb, *move, "--start", -0.3, 0, 0.4, "--goal", 0.6, -0.25, 0.3)
    assert "not a number" not in result.output


def test_ik_on_another_link_than_the_motions_is_refused_unless_forced(tmp_path: Path) -> None:
    kb = empty_kb(tmp_path)
    move = ["--start", 0.3, 0, 0.5, "--goal", 0.6, 0.25, 0.3, "--task", "GRASP"]
    pr2 = ["--urdf", PR2_ARM, "--base-link", "torso_lift_link", "--tip-link", "r_wrist_roll_link"]
    result = run("recall", "--kb", kb, *move, "--frame", "panda_hand", *pr2)
    assert result.exit_code == 1
    text = said(result.stderr)
    assert "--tip-link r_wrist_roll_link is not the motions' frame panda_hand" in text
    assert "--force-chain" in text
    # The tip is the frame, but the motions asked for are in another frame than the base.
    wrist = ["--frame", "r_wrist_roll_link", "--reference", "base_link"]
    result = run("recall", "--kb", kb, *move, *wrist, *pr2)
    assert result.exit_code == 1
    assert "--base-link torso_lift_link is not the motions' reference base_link" in said(
        result.stderr
    )
    # Told to, it checks on the links given: the empty KB is what stops it then.
    result = run("recall", "--kb", kb, *move, "--frame", "panda_hand", *pr2, "--force-chain")
    assert "not the motions'" not in said(result.output)


# --- the ingest table -----------------------------------------------------------------------


def test_the_ingest_table_shows_what_tells_experiments_apart(tmp_path: Path) -> None:
    deep = tmp_path / "a-robot-lab" / "recorded-in-the-kitchen-during-the-winter-of-2026"
    deep.mkdir(parents=True)
    names = ["experiment-cluttered", "experiment-open", "experiment-shelf"]
    for name in names:
        (deep / name).symlink_to(SIM / name, target_is_directory=True)
    args = ["--task", "GRASP", "--frame", "panda_hand", "--reference", "panda_link0"]
    result = run("ingest", *(deep / n for n in names), *args, "-o", tmp_path / "episodes")
    assert result.exit_code == 0, result.output
    rows = [line for line in result.stdout.splitlines() if line.startswith("│")]
    assert [row.split("│")[1].strip() for row in rows] == names
    # The folder they share is said once, above the table.
    assert str(deep) in said(result.stdout).replace(" ", "")


# --- reprs, --version, start-up ----------------------------------------------------------------


def test_a_skip_count_prints_as_what_was_skipped() -> None:
    from robomem._skips import SkipCounter

    skipped = SkipCounter()
    assert str(skipped) == "skipped no records" and repr(skipped) == "SkipCounter({})"
    skipped.add("malformed JSON", "tf.json:3")
    skipped.add("malformed JSON", "tf.json:9")
    skipped.add("no transforms", "tf.json:5")
    assert str(skipped) == (
        "skipped 3 records: 2 malformed JSON (first at tf.json:3); "
        "1 no transforms (first at tf.json:5)"
    )
    assert repr(skipped) == (
        "SkipCounter({'malformed JSON': (2, 'tf.json:3'), 'no transforms': (1, 'tf.json:5')})"
    )


def test_version() -> None:
    from importlib.metadata import version

    result = run("--version")
    assert result.exit_code == 0
    assert result.stdout == f"robomem {version('robomem')}\n"


HEAVY = (
    "numpy", "scipy", "pyarrow", "lxml", "sklearn", "matplotlib", "plotly",
    "fastapi", "starlette", "uvicorn", "pydantic",
)  # fmt: skip


def test_the_command_and_the_package_import_only_what_is_used() -> None:
    code = "import sys, {0}; print(' '.join(m for m in {1!r} if m in sys.modules))"
    for module in ("robomem", "robomem.cli", "robomem.client", "robomem.serve.auth"):
        out = subprocess.run(
            [sys.executable, "-c", code.format(module, HEAVY)],
            capture_output=True,
            text=True,
            check=True,
        )
        assert out.stdout.split() == [], f"import {module} imports {out.stdout}"
    # What the package offers is still there, imported when first used.
    out = subprocess.run(
        [sys.executable, "-c", "import robomem; print(robomem.read_tasks.__module__)"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert out.stdout.strip() == "robomem.io.knowrob"


def test_the_commands_default_averaging_is_the_librarys() -> None:
    from robomem.average import DEFAULT_METHOD
    from robomem.cli import _DEFAULT_METHOD

    assert _DEFAULT_METHOD.value == DEFAULT_METHOD


# --- what the README says of `where` on real logs ---------------------------------------------


def test_the_readme_says_what_where_says_on_the_real_logs() -> None:
    shared = ROOT.parent / "shared" / "data" / "knowrob"
    log = shared / "pick-and-place" / "cram_log.owl"
    if not log.exists():
        pytest.skip(f"{log} is absent (../shared is not beside this checkout)")
    readme = said((ROOT / "README.md").read_text(encoding="utf-8"))
    result = run("where", "cup", "--memories", log)
    assert result.exit_code == 1
    assert "13 perception results, none with a pose" in said(result.stderr)
    assert '"13 perception results, none with a pose"' in readme
    for other in ("pancakemaking/pf_1.owl", "tablesetting/sim_exp1.owl"):
        result = run("where", "cup", "--memories", shared / other)
        assert result.exit_code == 1 and "no perception results:" in said(result.stderr)
    assert '("no perception results")' in readme
