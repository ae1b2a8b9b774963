"""What the commands share: the typer ``app`` they register with, the consoles,
``_run`` (robomem's errors as a message and exit status 1), progress bars, undoing what
a failed command made, and the choices, options and parsers of several commands.

The command modules import from here, never from each other; this module imports none
of them.
"""

from __future__ import annotations

import json
import shutil
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from robomem._skips import describe_incomplete, describe_skips
from robomem.errors import RobomemError

app = typer.Typer(
    name="robomem",
    help="Robots learning from their own episodic memories.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    # Help texts are plain text: rich markup would eat every [bracketed] word in them.
    rich_markup_mode=None,
)
# Messages carry users' text and values (paths, arrays): never read them as markup.
_err = Console(stderr=True, markup=False, soft_wrap=True)  # messages whole: paths unbroken
_out = Console(soft_wrap=True, highlight=False, markup=False)


def _show_version(value: bool) -> None:
    if value:
        from robomem import __version__

        print(f"robomem {__version__}")
        raise typer.Exit()


@app.callback()
def _robomem(
    version: Annotated[
        bool,
        typer.Option(
            "--version", help="Print the version and exit.", is_eager=True, callback=_show_version
        ),
    ] = False,
) -> None:
    """Robots learning from their own episodic memories."""


class OnErrorChoice(StrEnum):
    """What to do with a bad record."""

    raise_ = "raise"
    skip = "skip"


class OutcomeChoice(StrEnum):
    """A task outcome."""

    succeeded = "succeeded"
    failed = "failed"


T = TypeVar("T")


def _run(action: Callable[[], T]) -> T:
    """Runs a command body, turning robomem's errors into a message and exit code 1."""
    import numpy as np

    try:
        with np.printoptions(precision=6, suppress=True):
            return action()
    except RobomemError as err:
        _err.print(f"[bold red]error:[/] {escape(str(err))}", markup=True, highlight=False)
        raise typer.Exit(1) from None


@contextmanager
def _progress() -> Iterator[Progress]:
    bar = Progress(
        TextColumn("{task.description}", markup=False),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=_err,
        transient=True,
        disable=not _err.is_terminal,
    )
    with bar:
        yield bar


@contextmanager
def _quiet() -> Iterator[None]:
    yield


def _new_root(path: Path) -> Path | None:
    """The topmost of ``path`` and its parents that does not exist yet, or None."""
    if path.exists() or path.is_symlink():
        return None
    top = path
    while top.parent != top and not top.parent.exists():
        top = top.parent
    return top


@contextmanager
def _undo_on_failure(*paths: Path | None, inside: Path | None = None) -> Iterator[None]:
    """Remove what a failed command created: each of ``paths`` that did not exist before
    (with the parent folders made for it), and the new entries of the folder ``inside``.

    Only what is new is removed; nothing that was there before the command is touched.
    """
    roots = [root for p in paths if p is not None and (root := _new_root(p)) is not None]
    before: set[Path] | None = None
    if inside is not None and inside.is_dir():
        before = set(inside.iterdir())
    elif inside is not None and (root := _new_root(inside)) is not None:
        roots.append(root)
    try:
        yield
    except BaseException:
        if inside is not None and before is not None and inside.is_dir():
            roots += [entry for entry in inside.iterdir() if entry not in before]
        for root in roots:
            if root.is_dir() and not root.is_symlink():
                shutil.rmtree(root, ignore_errors=True)
            else:
                root.unlink(missing_ok=True)
        raise


# --- reading logs -----------------------------------------------------------------------


_STRICT_HELP = (
    "Treat what a task log leaves out (a failure without a class, a task without a type "
    "or an end) as a bad record, instead of reading it as unknown."
)


def _report_reading(
    skipped: Mapping[str, tuple[int, str]] | None,
    incomplete: Mapping[str, tuple[int, str]] | None,
    name: str | None = None,
) -> None:
    """What reading skipped, and what it read as unknown, on stderr (``name:`` first)."""
    said = f"{name}: " if name else ""
    if skipped:
        _err.print(said + describe_skips(skipped), markup=False, highlight=False)
    if incomplete:
        _err.print(said + describe_incomplete(incomplete), markup=False, highlight=False)


# --- printing ---------------------------------------------------------------------------


def _print_columns(header: Sequence[str], rows: Sequence[Sequence[str]]) -> None:
    widths = [max([len(h), *(len(r[i]) for r in rows)]) for i, h in enumerate(header)]
    for row in [list(header), *rows]:
        print("  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip())


def _print_json(value: Any) -> None:
    sys.stdout.write(json.dumps(value, indent=1, allow_nan=False) + "\n")


# --- Dask -------------------------------------------------------------------------------


_SCHEDULER_HELP = (
    "Run on the Dask cluster of this scheduler (tcp://host:8786); needs robomem[dask]."
)
_WORKERS_HELP = (
    "Run on a local Dask cluster of this many worker processes (one thread each, on "
    "loopback); needs robomem[dask]."
)


@contextmanager
def _dask_client(scheduler: str | None, workers: int | None) -> Iterator[Any]:
    """The Dask client that --scheduler or --workers ask for, or None."""
    if scheduler is None and workers is None:
        yield None
        return
    from robomem.distributed import connect

    with connect(scheduler=scheduler, workers=workers) as client:
        yield client


# --- learning ---------------------------------------------------------------------------


class ClustererChoice(StrEnum):
    """How a group of episodes is clustered by shape."""

    hdbscan = "hdbscan"
    dbscan = "dbscan"


class NoiseChoice(StrEnum):
    """What becomes of episodes in no cluster."""

    keep = "keep"
    drop = "drop"


class LearnOutcomeChoice(StrEnum):
    """Which episodes to learn from."""

    succeeded = "succeeded"
    failed = "failed"
    unknown = "unknown"
    any = "any"


# --- numbers of options -----------------------------------------------------------------


def _number_parser(fields: str, count: str, unit: str = "") -> Callable[[str], float]:
    """The parser of one of the numbers of an option of several, e.g. --start X Y Z.

    Parameters
    ----------
    fields : str
        The numbers' names, e.g. ``"X Y Z"``.
    count : str
        How many they are, in words (``"three"``).
    unit : str
        Said after the names when a word is not a number (``", metres"``).

    Returns
    -------
    callable
        ``str -> float``, raising :class:`typer.BadParameter` on a word that is not a
        number: an option name there means a number was left out, and says so.
    """

    def parse(text: str) -> float:
        try:
            return float(text)
        except ValueError:
            if text.startswith("-"):
                raise typer.BadParameter(
                    f"{text!r} is an option, not a number: give {count} numbers, {fields}"
                ) from None
            raise typer.BadParameter(f"{text!r} is not a number ({fields}{unit})") from None

    return parse


# --- planning ---------------------------------------------------------------------------


class FallbackChoice(StrEnum):
    """What plans where memory falls short."""

    rrtconnect = "rrtconnect"
    none = "none"


# The options `robomem plan` and `robomem ros serve` share.
_FallbackOption = Annotated[
    FallbackChoice, typer.Option(help="What plans where memory falls short (the sim extra).")
]
_TimeLimitOption = Annotated[
    float, typer.Option(help="Seconds the fallback planner may take.", min=0)
]
_FixedJointOption = Annotated[
    list[str] | None,
    typer.Option(help="A joint off the chain held at a value, NAME=VALUE (repeatable)."),
]


def _fixed_joints(items: Sequence[str]) -> dict[str, float]:
    from robomem.plan.robot import parse_fixed_joints

    return parse_fixed_joints(items)
