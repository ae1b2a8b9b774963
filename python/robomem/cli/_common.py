"""The ``robomem`` command.

Every command is a thin layer over the Python API: what it prints, the API returns.
Errors a user can cause end the command with a one-line message and exit status 1,
never a traceback; progress bars go to stderr, results to stdout.
"""

from __future__ import annotations

import json
import math
import shutil
import sys
from collections import Counter
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, TypeVar

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from robomem._skips import describe_incomplete, describe_skips
from robomem.errors import RobomemError, SourceNotFoundError, UsageError

# A command imports what it needs in its body: numpy, scipy, pyarrow and the readers
# take over a second to import, which --help and --version should not wait for.
if TYPE_CHECKING:
    from robomem.model import Task

__all__ = ["Experiment", "app", "find_experiments", "main"]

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


class ModeChoice(StrEnum):
    """How to write into an existing episode store."""

    append = "append"
    replace_ = "replace"
    overwrite = "overwrite"
    error = "error"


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


def _resolve_context(option: str, wanted: str | None, tasks: Sequence[Task]) -> str | None:
    """The taskContext to select by: ``wanted`` as the logs spell it, else the one context
    that matches it ignoring case (said on stderr); UsageError naming the contexts there
    are when none, or several, match (:func:`robomem.ingest.resolve_context`)."""
    from robomem.ingest import resolve_context

    contexts = Counter(t.context for t in tasks if t.context is not None)
    context, said = resolve_context(option, wanted, contexts)
    if said is not None:
        _err.print(said, markup=False, highlight=False)
    return context


# --- tasks -------------------------------------------------------------------------------


def _fmt_time(t: float) -> str:
    return f"{t:.3f}"


def _task_record(task: Task) -> dict[str, Any]:
    return {
        "id": task.id,
        "type": task.type,
        "context": task.context,
        "start": task.start,
        "end": task.end,
        "outcome": task.outcome.label,
        "failures": list(task.outcome.failures),
        "parent": task.parent,
    }


_STRICT_HELP = (
    "Treat what a task log leaves out (a failure without a class, a task without a type "
    "or an end) as a bad record, instead of reading it as unknown."
)


@app.command()
def tasks(
    log: Annotated[Path, typer.Argument(help="A KnowRob/CRAM task log (cram_log.owl).")],
    as_json: Annotated[bool, typer.Option("--json", help="One JSON object a line.")] = False,
    type_: Annotated[str | None, typer.Option("--type", help="Only this rdf:type.")] = None,
    context: Annotated[str | None, typer.Option(help="Only this taskContext, e.g. GRASP.")] = None,
    outcome: Annotated[OutcomeChoice | None, typer.Option(help="Only this outcome.")] = None,
    on_error: Annotated[OnErrorChoice, typer.Option(help="Stop at, or skip, bad tasks.")] = (
        OnErrorChoice.raise_
    ),
    strict: Annotated[bool, typer.Option(help=_STRICT_HELP)] = False,
) -> None:
    """List the tasks of a task log, one a line.

    Columns: id, type, context, start, end (seconds), outcome, failure classes, parent.
    What the log leaves out (a failure it names but never defines, a task that never
    ended) is read as unknown and counted on stderr; ``--strict`` stops at it instead.
    """

    def body() -> None:
        from robomem.io.knowrob import read_tasks

        result = read_tasks(log, on_error=on_error.value, strict=strict)
        spelled = _resolve_context("--context", context, result.tasks)
        chosen = result.select(
            type=type_, context=spelled, outcome=outcome.value if outcome else None
        )
        if not chosen:
            raise UsageError(f"{log}: {_no_task_matches(len(result), type_, spelled, outcome)}")
        if as_json:
            for task in chosen:
                print(json.dumps(_task_record(task)))
        else:
            rows = [
                [
                    t.id,
                    t.type,
                    t.context or "-",
                    _fmt_time(t.start),
                    _fmt_time(t.end),
                    t.outcome.label,
                    ",".join(t.outcome.failures) or "-",
                    t.parent or "-",
                ]
                for t in chosen
            ]
            header = ["id", "type", "context", "start", "end", "outcome", "failures", "parent"]
            _print_columns(header, rows)
        _report_reading(result.skipped, result.incomplete)

    _run(body)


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


def _no_task_matches(
    n_tasks: int, type_: str | None, context: str | None, outcome: OutcomeChoice | None
) -> str:
    """Why no task was chosen, in words."""
    wanted = [
        f"{name} {value}"
        for name, value in (("--type", type_), ("--context", context), ("--outcome", outcome))
        if value is not None
    ]
    if not wanted:
        return "the log holds no task"
    return f"none of its {n_tasks} tasks matches {' '.join(wanted)}"


def _print_columns(header: Sequence[str], rows: Sequence[Sequence[str]]) -> None:
    widths = [max([len(h), *(len(r[i]) for r in rows)]) for i, h in enumerate(header)]
    for row in [list(header), *rows]:
        print("  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip())


# --- trajectory --------------------------------------------------------------------------


@app.command()
def trajectory(
    sources: Annotated[
        list[Path], typer.Argument(help="Motion logs: tf.json (plain or gzip), .bag, ROS 2 bag.")
    ],
    frame: Annotated[str, typer.Option(help="The moving frame, e.g. r_wrist_roll_link.")],
    reference: Annotated[str, typer.Option(help="The frame to express it in, e.g. base_link.")],
    start: Annotated[
        str | None,
        typer.Option(
            "--from",
            help="Start, seconds: an absolute stamp (1396512410.5), or with a leading + "
            "seconds after the log's first stamp (+10).",
        ),
    ] = None,
    end: Annotated[
        str | None, typer.Option("--to", help="End, seconds, as --from (e.g. +20).")
    ] = None,
    rate: Annotated[float | None, typer.Option(help="Resample at this many Hz.")] = None,
    csv: Annotated[bool, typer.Option("--csv", help="Comma-separated, full precision.")] = False,
    on_error: Annotated[OnErrorChoice, typer.Option(help="Stop at, or skip, bad records.")] = (
        OnErrorChoice.raise_
    ),
) -> None:
    """Print the trajectory of FRAME in REFERENCE: one row a stamp, t,x,y,z,qx,qy,qz,qw.

    Rows are at the stamps at which the chain between the frames changed (or at RATE
    Hz), from --from to --to (default: the time the whole chain has data). A plain
    number is an absolute stamp in the log's clock; +10 is 10 s after the log's first
    stamp (`robomem info LOG` shows the span). A window reaching outside the chain's
    data is clipped to it, saying so on stderr.
    """

    def body() -> None:
        from robomem.extract import sample_stamps_ns
        from robomem.io.motion import load_buffer
        from robomem.timespan import parse_time, resolve_window

        t_from = parse_time(start) if start is not None else None
        t_to = parse_time(end) if end is not None else None
        with _err.status("reading motion logs", spinner="dots") if _err.is_terminal else _quiet():
            buffer, skipped = load_buffer(sources, on_error=on_error.value)
        label = " ".join(
            f"{flag} {value}" for flag, value in (("--from", start), ("--to", end)) if value
        )
        win = resolve_window(buffer, frame, reference, t_from, t_to, label=label or None)
        if win.clipped:
            _err.print(win.describe_clipping(), markup=False, highlight=False)
        stamps = sample_stamps_ns(buffer, frame, reference, win.start_ns, win.end_ns, rate=rate)
        poses = buffer.lookup_many_ns(frame, reference, stamps)
        times = stamps / 1e9
        header = "t,x,y,z,qx,qy,qz,qw"
        lines = [header if csv else header.replace(",", " ")]
        for t, pose in zip(times, poses, strict=True):
            if csv:
                lines.append(",".join([repr(float(t)), *(repr(float(v)) for v in pose)]))
            else:
                lines.append(" ".join([f"{t:.6f}", *(f"{v:.6f}" for v in pose)]))
        sys.stdout.write("\n".join(lines) + "\n")
        if skipped:
            _err.print(describe_skips(skipped.as_dict()), highlight=False)

    _run(body)


# --- info --------------------------------------------------------------------------------


def _span_text(start: float | None, end: float | None) -> str:
    if start is None or end is None:
        return "none (every edge static)"
    return f"{start:.3f} to {end:.3f} ({end - start:.3f} s)"


def _info_lines(info: Any) -> list[str]:
    """What `robomem info` prints for one log (a MotionLogInfo or a TaskLogInfo)."""
    if info.kind == "motion":
        kinds = {
            "tfjson": "tf.json",
            "rosbag1": "ROS 1 bag",
            "rosbag2": "ROS 2 bag",
            "mcap": "MCAP, ROS 2",
            "sqlite3": "sqlite3, ROS 2",
        }
        static = sum(e.static for e in info.edges)
        roots = {0: "no root", 1: "root "}.get(len(info.roots), "roots ") + ", ".join(info.roots)
        lines = [
            f"{info.source}: motion log ({kinds.get(info.format, info.format)})",
            f"time span: {_span_text(info.start, info.end)}",
            f"{info.messages} tf message{'' if info.messages == 1 else 's'}, "
            f"{info.transforms} transforms; {len(info.frames)} frames, {len(info.edges)} "
            f"edges ({static} static, {len(info.edges) - static} moving); {roots}",
        ]
        if info.topics:
            lines.append("topics:")
            width = max(len(t.topic) for t in info.topics)
            for t in info.topics:
                noun = "message" if t.messages == 1 else "messages"
                lines.append(f"  {t.topic.ljust(width)}  {t.messages} {noun} ({t.type})")
        lines.append("frames:")
        lines += [f"  {line}" for line in info.tree_lines()]
    else:
        outcomes = ", ".join(f"{n} {label}" for label, n in info.outcomes.items())
        lines = [
            f"{info.source}: task log (KnowRob OWL)",
            f"time span: {_span_text(info.start, info.end)}",
            f"{info.tasks} tasks" + (f": {outcomes}" if outcomes else ""),
        ]
        if info.failures:
            lines.append(
                "failures that escaped tasks: "
                + ", ".join(f"{name} {n}" for name, n in info.failures.items())
            )
        labels = list(info.outcomes)
        rows = [
            [g.context or "-", g.type, str(g.tasks), *(str(g.outcomes.get(k, 0)) for k in labels)]
            for g in info.groups
        ]
        header = ["context", "type", "tasks", *labels]
        widths = [max([len(h), *(len(r[i]) for r in rows)]) for i, h in enumerate(header)]
        for row in [header, *rows]:
            cells = zip(row, widths, strict=True)
            lines.append("  " + "  ".join(cell.ljust(w) for cell, w in cells).rstrip())
    return lines


@app.command()
def info(
    logs: Annotated[
        list[Path],
        typer.Argument(
            help="Logs: tf.json (plain or gzip), .bag, ROS 2 bag (folder, .db3, .mcap), "
            "or a KnowRob/CRAM task log (.owl); told apart by content."
        ),
    ],
    as_json: Annotated[bool, typer.Option("--json", help="One JSON object a log.")] = False,
    on_error: Annotated[OnErrorChoice, typer.Option(help="Stop at, or skip, bad records.")] = (
        OnErrorChoice.raise_
    ),
) -> None:
    """Say what each log holds.

    A motion log: its time span (absolute stamps, and as a duration), tf messages and
    transforms, the topics of a bag, and the frame tree, each edge static or moving with
    its transforms and mean rate. A task log: its time span, and its tasks by context
    and type, counted by outcome, with the failure classes that escaped tasks.
    """
    from robomem.io.info import describe

    def body() -> None:
        for k, path in enumerate(logs):
            described = describe(path, on_error=on_error.value)
            if as_json:
                print(json.dumps(described.to_json()))
            else:
                if k:
                    print()
                print("\n".join(_info_lines(described)))
            _report_reading(described.skipped, getattr(described, "incomplete", None), str(path))

    _run(body)


# --- ingest ------------------------------------------------------------------------------

# Experiment discovery is the library's (robomem.io.experiments); kept importable here.
from robomem.io.experiments import Experiment, find_experiments  # noqa: E402


def _short_names(names: Sequence[str]) -> tuple[dict[str, str], str | None]:
    """Experiment folders as the ingest table shows them: relative to the folder they
    share (returned too, or None) when there are several, so that the part that tells
    them apart is what is shown."""
    import os

    folders = [n for n in names if n != "(files)"]
    shown = {n: n for n in names}
    if len(set(folders)) < 2:
        return shown, None
    full = {n: Path(n).absolute() for n in folders}
    base = Path(os.path.commonpath(list(full.values())))
    if base == Path(base.anchor):
        return shown, None
    for n in folders:
        shown[n] = str(full[n].relative_to(base))
    if Path(folders[0]).is_absolute():
        return shown, str(base)
    return shown, os.path.relpath(base)


def _ingest_table(experiments: Sequence[Any]) -> Table:
    names, base = _short_names([exp.name for exp in experiments])
    title = f"ingested (experiments in {base})" if base else "ingested"
    table = Table("experiment", "tasks", "extracted", "skipped", title=title)
    table.columns[0].overflow = "fold"  # never cut: what tells experiments apart may be last
    for exp in experiments:
        table.add_row(names[exp.name], str(exp.tasks), str(exp.extracted), str(exp.skipped))
    return table


@contextmanager
def _table_on(error: type[Exception]) -> Iterator[None]:
    """Print the ingest table of an ingest that had nothing to write, then fail."""
    try:
        yield
    except error as exc:
        _out.print(_ingest_table(getattr(exc, "experiments", ())))
        raise


_INGEST_OPTIONS = {
    "task": "--task",
    "type": "--type",
    "outcome": "--outcome",
    "window": "--window",
}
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


@app.command()
def ingest(
    sources: Annotated[
        list[Path],
        typer.Argument(
            help="Experiment folders (task log + motion logs), or a bag plus an OWL log, "
            "or a bag alone with --window."
        ),
    ],
    frame: Annotated[str, typer.Option(help="The moving frame, e.g. r_wrist_roll_link.")],
    reference: Annotated[str, typer.Option(help="The frame to express it in, e.g. base_link.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="The episode store folder.")],
    task: Annotated[
        str | None, typer.Option(help="Only tasks of this taskContext, e.g. GRASP.")
    ] = None,
    type_: Annotated[str | None, typer.Option("--type", help="Only this rdf:type.")] = None,
    outcome: Annotated[OutcomeChoice | None, typer.Option(help="Only this outcome.")] = None,
    window: Annotated[
        list[str] | None,
        typer.Option(
            help="START:END seconds, for motion logs without a task log; repeatable. A plain "
            "number is an absolute stamp, a leading + seconds after the log's first stamp "
            "(+10:+20). Clipped to the data, saying so."
        ),
    ] = None,
    lookback: Annotated[
        float, typer.Option(help="Seconds an edge's latest transform stays in force.")
    ] = 1.0,
    rate: Annotated[float | None, typer.Option(help="Resample at this many Hz.")] = None,
    mode: Annotated[
        ModeChoice,
        typer.Option(
            help="How to write into an existing store: append skips the episodes it holds "
            "already, replace replaces them, overwrite empties it first, error refuses."
        ),
    ] = ModeChoice.append,
    on_error: Annotated[OnErrorChoice, typer.Option(help="Stop at, or skip, bad records.")] = (
        OnErrorChoice.raise_
    ),
    strict: Annotated[bool, typer.Option(help=_STRICT_HELP)] = False,
    scheduler: Annotated[str | None, typer.Option(help=_SCHEDULER_HELP)] = None,
    workers: Annotated[int | None, typer.Option(help=_WORKERS_HELP, min=1)] = None,
) -> None:
    """Extract per-task trajectories of FRAME in REFERENCE into an episode store."""

    def body() -> None:
        from robomem.ingest import NothingToWriteError
        from robomem.ingest import ingest as run_ingest

        def note(text: str) -> None:
            _err.print(text, markup=False, highlight=False)

        with _progress() as bar, _dask_client(scheduler, workers) as client:
            job = bar.add_task("ingesting", total=None)

            def advance(exp: Any, done: int, total: int) -> None:
                for text in exp.notes:
                    note(text)
                bar.update(job, completed=done, total=total, description=f"read {exp.name}")

            with _undo_on_failure(output), _table_on(NothingToWriteError):
                report = run_ingest(
                    sources,
                    frame=frame,
                    reference=reference,
                    output=output,
                    task=task,
                    type=type_,
                    outcome=outcome.value if outcome else None,
                    windows=window or (),
                    lookback=lookback,
                    rate=rate,
                    mode=mode.value,
                    on_error=on_error.value,
                    strict=strict,
                    client=client,
                    on_experiment=advance,
                    on_note=note,
                    option_names=_INGEST_OPTIONS,
                )
        _out.print(_ingest_table(report.experiments))
        written = report.written
        where = (
            f"{output} ({len(written)} parts)"
            if len(written) > 1
            else str(written[0] if written else output)
        )
        line = f"wrote {written.stored} trajectories ({written.points} points) to {where}"
        repeated = written.skipped.get("given more than once")
        if repeated:
            line += f"; {repeated[0]} given more than once, written once"
        stored_before = written.skipped.get("already in the store")
        if stored_before:
            line += (
                f"; skipped {stored_before[0]} already in the store (--mode replace replaces them)"
            )
        if written.replaced:
            line += f"; replaced {written.replaced} stored before"
        _out.print(line, markup=False)
        _report_reading(report.skipped, report.incomplete)
        if report.unplaced:
            parts = [f"{n} {why} (first at {at})" for why, (n, at) in report.unplaced.items()]
            total = sum(n for n, _ in report.unplaced.values())
            _err.print(
                f"{total} trajectories without their object's pose: " + "; ".join(parts),
                highlight=False,
            )

    _run(body)


# --- simulate ----------------------------------------------------------------------------


class SceneChoice(StrEnum):
    """A simulated scene."""

    open = "open"
    cluttered = "cluttered"
    shelf = "shelf"


@app.command()
def simulate(
    output: Annotated[Path, typer.Option("-o", "--output", help="Folder for the experiments.")],
    episodes: Annotated[int, typer.Option(help="How many GRASP episodes.", min=1)] = 20,
    scene: Annotated[SceneChoice, typer.Option(help="The scene.")] = SceneChoice.open,
    seed: Annotated[int, typer.Option(help="Everything random derives from it.", min=0)] = 0,
    per_experiment: Annotated[
        int, typer.Option(help="Episodes per experiment folder.", min=1)
    ] = 10,
    workers: Annotated[
        int | None, typer.Option(help="Processes (default: one a core).", min=1)
    ] = None,
    bags: Annotated[bool, typer.Option(help="Also write each motion as .mcap and .bag.")] = True,
    noise: Annotated[
        float, typer.Option(help="Std. dev. (m) of noise on logged translations.", min=0)
    ] = 0.0,
    jitter: Annotated[
        int, typer.Option(help="Logged stamps up to this many ms off their tick.", min=0, max=9)
    ] = 0,
    household: Annotated[
        bool,
        typer.Option(
            help="The same objects throughout, moved between episodes by someone else and "
            "seen together (open scene only)."
        ),
    ] = False,
) -> None:
    """Simulate GRASP episodes of a Franka Panda and log them as a CRAM robot would.

    Writes OUTPUT/experiment-NNN/ folders (task_log.owl, tf.json.gz, bags/, truth.json)
    and OUTPUT/truth.json. With --household, the objects keep their identities, someone
    else moves them between placement areas, and every object in view is logged as a
    sighting. Needs the optional extra: pip install 'robomem[sim]'.
    """

    def body() -> None:
        try:
            from robomem.sim.experiment import simulate as run
        except ImportError as err:
            raise UsageError(
                f"robomem simulate needs the optional extra 'sim' ({err.name} is missing): "
                "pip install 'robomem[sim]'"
            ) from None
        with _progress() as bar, _undo_on_failure(inside=output):
            job = bar.add_task("simulating", total=episodes)
            results = run(
                output,
                episodes=episodes,
                scene=scene.value,
                seed=seed,
                per_experiment=per_experiment,
                workers=workers,
                bags=bags,
                noise=noise,
                jitter_ms=jitter,
                household=household,
                progress=lambda n: bar.advance(job, n),
            )
        title = f"simulated ({scene.value}{', household' if household else ''})"
        table = Table("strategy", "outcome", "episodes", title=title)
        totals: dict[str, int] = {}
        for _, _, counts in results:
            for key, n in counts.items():
                totals[key] = totals.get(key, 0) + n
        for key in sorted(totals):
            strategy, outcome = key.split("/", 1)
            table.add_row(strategy, outcome, str(totals[key]))
        _out.print(table)
        _out.print(f"wrote {len(results)} experiments to {output} (truth in {output}/truth.json)")

    _run(body)


# --- learn and recall --------------------------------------------------------------------


class MethodChoice(StrEnum):
    """How a cluster is averaged (robomem.average.stereotype)."""

    union = "union"
    stretch = "stretch"
    dba = "dba"
    warp = "warp"
    curve = "curve"


# robomem.average.DEFAULT_METHOD, which imports scipy (a test checks that they agree).
_DEFAULT_METHOD = MethodChoice.curve


class ClustererChoice(StrEnum):
    """How a group of episodes is clustered by shape."""

    hdbscan = "hdbscan"
    dbscan = "dbscan"


class NoiseChoice(StrEnum):
    """What becomes of episodes in no cluster."""

    keep = "keep"
    drop = "drop"


_MIN_CLUSTER_HELP = (
    "The fewest episodes of a cluster (at least 2); by default a tenth of the group's "
    "episodes, between 2 and 5."
)
_TOLERANCE_HELP = (
    "Episodes at most this far apart (metres, RMS along their DTW alignment) are one motion."
)
_NOISE_HELP = "Episodes in no cluster: keep each as a motion of its own (one member), or drop them."


class LearnOutcomeChoice(StrEnum):
    """Which episodes to learn from."""

    succeeded = "succeeded"
    failed = "failed"
    unknown = "unknown"
    any = "any"


_UNKNOWN_HINT = " (--outcome unknown or --outcome any learns from them)"


@app.command("learn")
def learn_command(
    episodes: Annotated[
        Path, typer.Argument(help="An episode store folder (as `robomem ingest -o` writes).")
    ],
    kb: Annotated[Path, typer.Option("--kb", help="The motion KB, a SQLite file (created).")],
    task: Annotated[
        str | None, typer.Option(help="Only this task kind (taskContext), e.g. GRASP.")
    ] = None,
    frame: Annotated[str | None, typer.Option(help="Only episodes of this moving frame.")] = None,
    reference: Annotated[
        str | None, typer.Option(help="Only episodes in this reference frame.")
    ] = None,
    robot: Annotated[str, typer.Option(help="The robot to store the motions under.")] = "",
    method: Annotated[MethodChoice, typer.Option(help="How a cluster is averaged.")] = (
        _DEFAULT_METHOD
    ),
    clusterer: Annotated[ClustererChoice, typer.Option(help="How a group is clustered.")] = (
        ClustererChoice.hdbscan
    ),
    min_cluster_size: Annotated[
        int | None, typer.Option(help=_MIN_CLUSTER_HELP, min=2, show_default="auto")
    ] = None,
    tolerance: Annotated[float, typer.Option(help=_TOLERANCE_HELP, min=0)] = 0.01,
    noise: Annotated[NoiseChoice, typer.Option(help=_NOISE_HELP)] = NoiseChoice.keep,
    outcome: Annotated[
        LearnOutcomeChoice,
        typer.Option(
            help="Learn from episodes of this outcome (unknown: those cut by --window, or "
            "whose log does not say)."
        ),
    ] = LearnOutcomeChoice.succeeded,
    scheduler: Annotated[str | None, typer.Option(help=_SCHEDULER_HELP)] = None,
    workers: Annotated[int | None, typer.Option(help=_WORKERS_HELP, min=1)] = None,
) -> None:
    """Learn stereotypical motions from an episode store into a motion KB.

    Episodes are grouped by task kind, frame and reference, each group clustered by
    shape (DTW; episodes within --tolerance of each other are one motion) and each
    cluster averaged into one stereotype; an episode in no cluster is kept as a motion
    of its own (--noise keep). Each is stored in its own transaction: a line is printed
    for each once it is committed.
    """
    from robomem.io.store import list_parts
    from robomem.kb import MotionKB, StoredMotion
    from robomem.learn import learn

    def body() -> None:
        list_parts(episodes)  # not an episode store: fail before the KB file is made
        sidecars = [kb.with_name(kb.name + end) for end in ("-wal", "-shm", "-journal")]
        with _undo_on_failure(kb, *sidecars):
            _learn()

    def _learn() -> None:
        with (
            MotionKB(kb) as motions,
            _progress() as bar,
            _dask_client(scheduler, workers) as client,
        ):
            job = bar.add_task("learning", total=None)

            def stored(motion: StoredMotion, label: int, members: int) -> None:
                st = motion.stereotype
                what = (
                    "one episode in no cluster"
                    if label < 0
                    else f"the average of {members} episodes (cluster {label + 1})"
                )
                _out.print(
                    f"stored motion {motion.id}: {motion.task}, {motion.frame} in "
                    f"{motion.reference}, {what}, {len(st)} points, Δ {st.delta:.3f} m"
                )
                _out.file.flush()

            report = learn(
                episodes,
                motions,
                task=task,
                frame=frame,
                reference=reference,
                robot=robot,
                method=method.value,
                clusterer=clusterer.value,
                min_cluster_size=min_cluster_size,
                tolerance=tolerance,
                noise=noise.value,
                outcome=outcome.value,
                on_stored=stored,
                on_group=lambda _: bar.advance(job),
                on_groups=lambda n: bar.update(job, total=n),
                client=client,
            )
            total = len(motions)
        ignored = ", ".join(
            f"{n} {why}" + (_UNKNOWN_HINT if why == "outcome unknown" else "")
            for why, n in sorted(report.ignored.items())
        )
        if not report.groups:
            raise UsageError(
                f"{episodes}: no episode to learn from"
                + (f" (left out: {ignored})" if ignored else "")
            )
        table = Table(
            "task", "frame", "reference", "episodes", "clusters", "noise", "stored", title="learned"
        )
        for g in report.groups:
            table.add_row(
                g.task,
                g.frame,
                g.reference,
                str(g.episodes),
                str(g.clusters),
                f"{g.noise} (kept)" if g.singles else f"{g.noise} (dropped)" if g.noise else "0",
                ", ".join(map(str, g.stored)) or "-",
            )
        _out.print(table)
        singles = sum(g.singles for g in report.groups)
        sizes = sorted({g.min_cluster_size for g in report.groups})
        _out.print(
            f"clustered by {clusterer.value}, min_cluster_size "
            + ", ".join(map(str, sizes))
            + (" (automatic)" if min_cluster_size is None else "")
            + f", tolerance {tolerance:g} m"
        )
        if ignored:
            _err.print(f"left out: {ignored}", highlight=False)
        if not report.stored:
            reasons = "; ".join(
                f"{g.task}, {g.frame} in {g.reference}: {g.skipped}" for g in report.groups
            )
            raise UsageError(
                f"nothing stored ({reasons}): keep such episodes as motions of their own with "
                "--noise keep, or lower --min-cluster-size, or raise --tolerance"
            )
        _out.print(
            f"stored {len(report.stored)} motions in {kb} ({total} in all)"
            + (f", {singles} of them one episode in no cluster each" if singles else "")
        )

    _run(body)


def _recalled_record(rank: int, item: Any, *, arrays: bool = False) -> dict[str, Any]:
    import numpy as np

    def out(a: Any) -> Any:  # numpy arrays as they are (for orjson), or lists (for json)
        return a if arrays else a.tolist()

    c, m, st = item.candidate, item.candidate.motion, item.motion
    record: dict[str, Any] = {
        "rank": rank,
        "id": m.id,
        "score": c.score,
        "delta": c.delta,
        "delta_difference": c.delta_difference,
        "start_distance": c.start_distance,
        "end_distance": c.end_distance,
        "task": m.task,
        "frame": m.frame,
        "reference": m.reference,
        "robot": m.robot,
        "method": st.method,
        "member_ids": list(st.member_ids),
        "success_rate": st.success_rate,
        "sources": list(m.sources),
        "created": m.created.isoformat(),
        "path": {
            "times": out(st.times),
            "positions": out(st.positions),
            "orientations": None if st.orientations is None else out(st.orientations),
        },
    }
    if item.check is not None:
        record["check"] = {
            "accepted": bool(item.check.accepted),
            "unreachable_fraction": float(item.check.unreachable_fraction),
            "in_collision": int(item.check.in_collision),
            "seconds": float(item.check.seconds),
            "reachable": [bool(v) for v in item.check.reachable],
            "joints": None
            if not np.all(np.isfinite(item.check.joints))
            else out(item.check.joints),
        }
    return record


def _recall_json(
    found: Any,
    task: str,
    frame: str,
    reference: str | None,
    robot: str | None,
    start: Any,
    goal: Any,
    eps_delta: float,
    rotate: bool,
    *,
    arrays: bool = False,
) -> dict[str, Any]:
    """What ``robomem recall --json`` prints (and ``POST /v1/recall`` answers); with
    ``arrays``, the paths stay numpy arrays (for an encoder that writes them, orjson)."""
    import numpy as np

    s, g = np.asarray(start, dtype=np.float64), np.asarray(goal, dtype=np.float64)
    return {
        "task": task,
        "frame": frame,
        "reference": reference,
        "robot": robot,
        "start": s.tolist(),
        "goal": g.tolist(),
        "delta": float(np.linalg.norm(g - s)),
        "eps_delta": eps_delta,
        "rotate": rotate,
        "candidates": [_recalled_record(k, r, arrays=arrays) for k, r in enumerate(found, 1)],
        "discarded": [_recalled_record(0, r, arrays=arrays) for r in found.discarded],
    }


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


#: One of the numbers of --start / --goal X Y Z (recall).
_coordinate = _number_parser("X Y Z", "three", ", metres")


def _check_chain(frame: str, reference: str | None, base_link: str, tip_link: str) -> str:
    """The reference to recall in, once the IK chain is known to be the motions' own."""
    if tip_link != frame:
        raise UsageError(
            f"--tip-link {tip_link} is not the motions' frame {frame}: the IK check would "
            f"move {tip_link} along {frame}'s path; give --tip-link {frame} (or --force-chain)"
        )
    if reference is not None and reference != base_link:
        raise UsageError(
            f"--base-link {base_link} is not the motions' reference {reference}: the IK check "
            f"would read their positions in the wrong frame; give --base-link {reference} "
            "(or --force-chain)"
        )
    return base_link


@app.command("recall")
def recall_command(
    kb: Annotated[Path, typer.Option("--kb", help="The motion KB (SQLite file).")],
    start: Annotated[
        tuple[float, float, float],
        typer.Option(help="Where the motion starts: X Y Z.", parser=_coordinate),
    ],
    goal: Annotated[
        tuple[float, float, float], typer.Option(help="Where it ends: X Y Z.", parser=_coordinate)
    ],
    task: Annotated[str, typer.Option(help="The task kind, e.g. GRASP.")],
    frame: Annotated[str, typer.Option(help="The moving frame, e.g. panda_hand.")],
    reference: Annotated[
        str | None, typer.Option(help="The reference frame (default: any).")
    ] = None,
    robot: Annotated[str | None, typer.Option(help="The robot (default: any).")] = None,
    rotate: Annotated[
        bool, typer.Option("--rotate", help="Rotate to the new direction, then blend.")
    ] = False,
    eps_delta: Annotated[
        float, typer.Option(help="Tolerance on |Δ − Δ'| in metres (Δ = |goal − start|).", min=0)
    ] = 0.05,
    limit: Annotated[int, typer.Option(help="At most this many candidates.", min=1)] = 5,
    urdf: Annotated[
        Path | None,
        typer.Option(help="Check every adapted path by IK on this robot (URDF file)."),
    ] = None,
    base_link: Annotated[
        str | None, typer.Option(help="With --urdf: the chain's base link, e.g. panda_link0.")
    ] = None,
    tip_link: Annotated[
        str | None,
        typer.Option(help="With --urdf: the chain's tip link; must be --frame, e.g. panda_hand."),
    ] = None,
    force_chain: Annotated[
        bool,
        typer.Option(
            "--force-chain",
            help="With --urdf: check on --tip-link and --base-link even where they are not "
            "--frame and the motions' reference.",
        ),
    ] = False,
    max_unreachable: Annotated[
        float,
        typer.Option(help="With --urdf: discard paths with more unreachable points.", min=0, max=1),
    ] = 0.25,
    as_json: Annotated[bool, typer.Option("--json", help="One JSON object, full precision.")] = (
        False
    ),
) -> None:
    """Recall the stored motions that fit a move from START to GOAL, adapted to them.

    Candidates are the motions under the key that cover about the same distance
    (|Δ − Δ'| ≤ eps), ranked by |s' − start| + |e' − goal|; each is moved onto START and
    GOAL. With --urdf (and --base-link, --tip-link) every adapted path is checked by
    inverse kinematics along it, positions and orientations, and discarded when more
    than --max-unreachable of its points are out of reach. The path is that of --frame
    in the motion's reference, so the tip link must be --frame and only motions in the
    base link are checked (--reference defaults to it); --force-chain checks other
    links, e.g. a tool rigidly fixed to the tip. Prints the candidates and the
    best one's adapted path (t x y z qx qy qz qw); --json prints every candidate with its
    adapted path (and, checked, its joint path).
    """
    from robomem.kb import MotionKB
    from robomem.recall import recall

    def body() -> None:
        import numpy as np

        s, g = np.array(start, dtype=np.float64), np.array(goal, dtype=np.float64)
        solver = None
        where = reference
        if urdf is not None:
            if base_link is None or tip_link is None:
                raise UsageError("--urdf needs --base-link and --tip-link")
            if not force_chain:
                where = _check_chain(frame, reference, base_link, tip_link)
            from robomem.kinematics import SerialChain

            solver = SerialChain.from_urdf(urdf, base_link, tip_link)
        elif base_link is not None or tip_link is not None:
            raise UsageError("--base-link and --tip-link need --urdf")
        with MotionKB(kb, readonly=True) as motions:
            found = recall(
                motions,
                s,
                g,
                task=task,
                frame=frame,
                reference=where,
                robot=robot,
                eps_delta=eps_delta,
                limit=limit,
                rotate=rotate,
                solver=solver,
                max_unreachable=max_unreachable,
            )
        delta = float(np.linalg.norm(g - s))
        if as_json:
            out = _recall_json(found, task, frame, reference, robot, s, g, eps_delta, rotate)
            print(json.dumps(out, allow_nan=False))
            return
        if not found:
            why = f"covers Δ {delta:.3f} m within {eps_delta} m"
            if found.discarded:
                why += (
                    f" and is reachable: {len(found.discarded)} discarded, more than "
                    f"{max_unreachable:.0%} of their points out of reach"
                )
            _out.print(f"no stored motion of {task}, {frame} {why}")
            return
        _out.print(
            f"{len(found)} candidates for {task}, {frame} (Δ {delta:.4f} m, eps {eps_delta} m):"
        )
        header = ["rank", "id", "score", "delta", "|Δ-Δ'|", "start", "end", "points", "method"]
        if solver is not None:
            header.append("unreachable")
        rows = []
        for k, item in enumerate(found, 1):
            c, st = item.candidate, item.motion
            row = [
                str(k),
                str(c.id),
                f"{c.score:.4f}",
                f"{c.delta:.4f}",
                f"{c.delta_difference:.4f}",
                f"{c.start_distance:.4f}",
                f"{c.end_distance:.4f}",
                str(len(st)),
                st.method,
            ]
            if item.check is not None:
                row.append(f"{item.check.unreachable_fraction:.1%}")
            rows.append(row)
        sys.stdout.flush()
        _print_columns(header, rows)
        for item in found:
            ids = item.motion.member_ids
            print(f"members of {item.candidate.id} ({len(ids)}): {', '.join(ids)}")
        best = found[0].motion
        _out.print(f"adapted path of motion {found[0].candidate.id} ({len(best)} points):")
        q = best.orientations
        lines = ["t x y z" + (" qx qy qz qw" if q is not None else "")]
        for i, (t, p) in enumerate(zip(best.times, best.positions, strict=True)):
            values = [*p, *(q[i] if q is not None else ())]
            lines.append(" ".join([f"{t:.6f}", *(f"{v:.6f}" for v in values)]))
        sys.stdout.write("\n".join(lines) + "\n")

    _run(body)


# --- report ------------------------------------------------------------------------------


def _read_timings(path: Path) -> list[tuple[str, float]]:
    """Stages measured before the report: a JSON object ``{"stage": seconds, ...}``."""
    if not path.is_file():
        raise SourceNotFoundError("no such timings file", source=str(path))
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UsageError(f"{path}: not a JSON object of stage: seconds ({exc})") from None
    if not isinstance(data, dict) or not all(
        isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
        for v in data.values()
    ):
        raise UsageError(f"{path}: expected a JSON object of stage: seconds (finite numbers)")
    return [(str(k), float(v)) for k, v in data.items()]


# --- plan ----------------------------------------------------------------------------------


class FallbackChoice(StrEnum):
    """What plans where memory falls short."""

    rrtconnect = "rrtconnect"
    none = "none"


#: One of the numbers of --goal X Y Z QX QY QZ QW (plan).
_pose_number = _number_parser("X Y Z QX QY QZ QW", "seven")


def _joint_values(text: str, option: str) -> list[float]:
    """The numbers of a quoted, space- or comma-separated list of joint values."""
    words = text.replace(",", " ").split()
    try:
        values = [float(w) for w in words]
    except ValueError:
        raise UsageError(
            f"{option} {text!r}: expected joint values in radians, e.g. '0 -0.78 0'"
        ) from None
    if not values or not all(math.isfinite(v) for v in values):
        raise UsageError(f"{option} {text!r}: expected finite joint values in radians")
    return values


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


def _plan_record(found: Any, joint_names: Sequence[str], kept: int | None) -> dict[str, Any]:
    """What ``robomem plan --json`` prints of a PlanResult (and ``POST /v1/plan`` answers)."""
    import numpy as np

    path = None if found.path is None else np.asarray(found.path)
    return {
        "source": found.source,
        "how": found.how,
        "tried": found.tried,
        "seconds": found.seconds,
        "stages": found.stages,
        "joints": list(joint_names),
        "path": None if path is None else path.tolist(),
        "trajectory": None
        if found.trajectory is None
        else {
            "times": found.trajectory.times.tolist(),
            "positions": found.trajectory.positions.tolist(),
            "velocities": found.trajectory.velocities.tolist(),
            "accelerations": found.trajectory.accelerations.tolist(),
            "duration": found.trajectory.duration,
            "interpolation": found.trajectory.interpolation,
        },
        "remembered": kept,
    }


@app.command("plan")
def plan_command(
    kb: Annotated[Path, typer.Option("--kb", help="The motion KB (SQLite file).")],
    urdf: Annotated[Path, typer.Option(help="The robot (URDF with its collision geometry).")],
    base_link: Annotated[str, typer.Option(help="The chain's base link: the motions' reference.")],
    tip_link: Annotated[str, typer.Option(help="The chain's tip link: the motions' frame.")],
    scene: Annotated[
        Path,
        typer.Option(
            help="The obstacles: a JSON or YAML (.yaml/.yml) scene file in the base link's frame."
        ),
    ],
    start_joints: Annotated[
        str, typer.Option(help="The start configuration: joint values (rad), quoted, base to tip.")
    ],
    goal: Annotated[
        tuple[float, float, float, float, float, float, float],
        typer.Option(
            help="The tip's goal pose in the base link: X Y Z QX QY QZ QW.", parser=_pose_number
        ),
    ],
    task: Annotated[str, typer.Option(help="The task kind of the motions to recall.")] = "GRASP",
    robot: Annotated[str | None, typer.Option(help="Only motions of this robot.")] = None,
    workcell: Annotated[
        str | None,
        typer.Option(
            help="Keep the posture memory (the goal configurations of plans) in the KB under "
            "this name; without it, nothing is written."
        ),
    ] = None,
    fallback: _FallbackOption = FallbackChoice.rrtconnect,
    time_limit: _TimeLimitOption = 5.0,
    fixed_joint: _FixedJointOption = None,
    padding: Annotated[
        float, typer.Option(help="Clearance (m) the robot keeps from obstacles.", min=0)
    ] = 0.0,
    seed: Annotated[int, typer.Option(help="Seed of the fallback planner.")] = 0,
    timing: Annotated[
        bool,
        typer.Option(
            help="Shortcut, smooth and time the path (TOPP-RA, the URDF's velocity limits)."
        ),
    ] = True,
    max_acceleration: Annotated[
        float | None,
        typer.Option(
            help="Joint acceleration limit (rad/s², every joint); the Panda's default is its "
            "datasheet's, other robots need it for --timing.",
            min=0,
        ),
    ] = None,
    remember: Annotated[
        bool,
        typer.Option(
            "--remember", help="Keep the path found as a motion of the KB, recalled next time."
        ),
    ] = False,
    store: Annotated[
        Path | None,
        typer.Option(help="With --remember, also write its trajectory into this episode store."),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="One JSON object.")] = False,
) -> None:
    """Plan a collision-free joint path from START_JOINTS to the GOAL pose from memory.

    The KB's motions of TASK for the tip link in the base link are recalled, adapted and
    followed by IK, checked against the scene's obstacles and the robot itself; where no
    remembered motion is free, the fallback planner (OMPL's RRTConnect) plans the rest.
    Prints where the path came from, what was tried, and the waypoints.
    """

    def body() -> None:
        import numpy as np

        from robomem.kb import MotionKB
        from robomem.plan.robot import PlanningRobot

        q0 = _joint_values(start_joints, "--start-joints")
        if store is not None and not remember:
            raise UsageError("--store is where --remember writes: give --remember too")
        arm = PlanningRobot.from_urdf(
            urdf, base_link, tip_link, scene, fixed_joints=_fixed_joints(fixed_joint or ()),
            padding=padding, timing=timing, max_acceleration=max_acceleration,
        )  # fmt: skip
        arm.check_start(q0, "--start-joints")
        writes = workcell is not None or remember
        sidecars = [kb.with_name(kb.name + end) for end in ("-wal", "-shm", "-journal")]
        existed = kb.exists()
        with (
            _undo_on_failure(*([kb, *sidecars] if writes else [])),
            MotionKB(kb, readonly=not writes) as motions,
        ):
            planner = arm.planner(
                motions, fallback=fallback.value, time_limit=time_limit, workcell=workcell,
                robot=robot or "",
            )  # fmt: skip
            found = planner.plan(
                q0, goal[:3], goal[3:], task=task, frame=tip_link, reference=base_link,
                robot=robot, seed=seed,
            )  # fmt: skip
            kept = None
            if remember and found.path is not None:
                kept = planner.remember(
                    found, task=task, frame=tip_link, reference=base_link, robot=robot or "",
                    store=store,
                )  # fmt: skip
        path = None if found.path is None else np.asarray(found.path)
        record = _plan_record(found, arm.joint_names, kept)
        if as_json:
            _print_json(record)
        else:
            post = found.stages.get("post-process", 0.0)
            _out.print(
                f"{found.source}: {found.how}, planned in {1e3 * (found.seconds - post):.1f} ms"
                + (f", {len(path)} waypoints" if path is not None else "")
                + (f"; post-processed in {1e3 * post:.0f} ms" if post else "")
            )
            for line in found.tried:
                _out.print(f"  tried {line}")
            if found.trajectory is not None:
                tr = found.trajectory
                _out.print(
                    f"trajectory: {len(tr.times)} samples every {tr.dt:g} s, {tr.duration:.2f} s "
                    f"to execute ({tr.interpolation}); --json gives it"
                )
            if kept is not None:
                _out.print(f"remembered as motion {kept} of {kb}")
            if path is not None:
                _out.print(" ".join(arm.joint_names))
                for q in path:
                    _out.print(" ".join(f"{v:.6f}" for v in q))
        if path is None:
            if writes and not existed:  # a failed plan leaves no KB of its own behind
                for leftover in (kb, *sidecars):
                    leftover.unlink(missing_ok=True)
            raise UsageError(f"no path to the goal: {found.how}")

    _run(body)


@app.command("report")
def report_command(
    episodes: Annotated[Path, typer.Argument(help="The episode store the KB was learned from.")],
    kb: Annotated[Path, typer.Option("--kb", help="The motion KB (SQLite file).")],
    output: Annotated[
        Path, typer.Option("-o", "--output", help="Folder for index.html, the PNGs, report.json.")
    ],
    task: Annotated[str | None, typer.Option(help="Only motions of this task kind.")] = None,
    frame: Annotated[str | None, typer.Option(help="Only motions of this moving frame.")] = None,
    reference: Annotated[
        str | None, typer.Option(help="Only motions in this reference frame.")
    ] = None,
    robot: Annotated[str | None, typer.Option(help="Only motions of this robot.")] = None,
    clusterer: Annotated[
        ClustererChoice, typer.Option(help="As given to robomem learn (to recompute).")
    ] = ClustererChoice.hdbscan,
    min_cluster_size: Annotated[
        int | None, typer.Option(help="As given to robomem learn.", min=2, show_default="auto")
    ] = None,
    tolerance: Annotated[float, typer.Option(help="As given to robomem learn.", min=0)] = 0.01,
    noise: Annotated[
        NoiseChoice, typer.Option(help="As given to robomem learn.")
    ] = NoiseChoice.keep,
    outcome: Annotated[
        LearnOutcomeChoice, typer.Option(help="As given to robomem learn.")
    ] = LearnOutcomeChoice.succeeded,
    recall_task: Annotated[
        list[str] | None,
        typer.Option(
            help="A new task to recall a motion for: 'SX SY SZ GX GY GZ' (start, goal; repeatable)."
        ),
    ] = None,
    held_out: Annotated[
        bool,
        typer.Option(help="Also recall for the start and end of each held-out episode that moved."),
    ] = True,
    eps_delta: Annotated[
        float, typer.Option(help="Recall tolerance on |Δ − Δ'| in metres.", min=0)
    ] = 0.05,
    timings: Annotated[
        Path | None,
        typer.Option(help="A JSON object of earlier stages' seconds, shown with the report's."),
    ] = None,
    title: Annotated[str, typer.Option(help="The page's title.")] = "robomem report",
    memories: Annotated[
        list[Path] | None,
        typer.Option(
            help="Task logs (*.owl) or folders of them with perception results: the "
            "sightings map and search areas. Repeatable."
        ),
    ] = None,
    analysis: Annotated[
        bool, typer.Option(help="Add the section on outcomes, failure clusters and locations.")
    ] = True,
) -> None:
    """Write a visual report of what robomem learned: OUTPUT/index.html and PNG files.

    One self-contained HTML page (plotly.js inline: nothing is fetched when it is
    opened): the trajectories in 3-D coloured by the KB's clusters, the stereotypes in
    their tubes, the clustering (k-distances; eps or the HDBSCAN tree), a table per
    cluster, recall examples before and after adaptation; then the tasks by outcome, the
    motion clusters with their success rates and the stereotypical bad motions, the
    sightings map with the search areas (with --memories), and the timings; the same
    figures as PNG files, and report.json with every number.
    """
    import time

    from robomem.report import build_report, parse_recall_task

    def body() -> None:
        t0 = time.perf_counter()
        tasks = [parse_recall_task(text) for text in recall_task or ()]
        before = _read_timings(timings) if timings is not None else None
        with _progress() as bar, _undo_on_failure(inside=output):
            job = bar.add_task("report", total=None)
            report = build_report(
                episodes,
                kb,
                output,
                task=task,
                frame=frame,
                reference=reference,
                robot=robot,
                clusterer=clusterer.value,
                min_cluster_size=min_cluster_size,
                tolerance=tolerance,
                noise=noise.value,
                outcome=outcome.value,
                recall_tasks=tasks,
                held_out=held_out,
                eps_delta=eps_delta,
                timings=before,
                title=title,
                memories=memories,
                analysis=analysis,
                progress=lambda step: bar.update(job, description=step),
            )
        for g in report.groups:
            table = Table(
                "motion",
                "members",
                "success",
                "Δ (m)",
                "tube mean (m)",
                "tube max (m)",
                title=f"{g.task}: {g.frame} in {g.reference} ({g.episodes} episodes, "
                f"{g.learned_from} learned from, {len(g.noise)} noise)",
            )
            for r in g.clusters:
                table.add_row(
                    str(r.motion_id),
                    str(r.n_members),
                    "-" if r.success_rate is None else f"{r.success_rate:.0%}",
                    f"{r.delta:.3f}",
                    f"{r.tube_mean:.3f}",
                    f"{r.tube_max:.3f}",
                )
            _out.print(table)
            _out.print(g.agreement)
            found = sum(1 for r in g.recall if r.motion_id is not None)
            held = sum(1 for r in g.recall if r.held_out)
            given = len(g.recall) - held
            what = [f"{given} given"] if given else []
            if held:
                what.append(
                    f"{held} added from held-out episodes, each one's start and end "
                    "(--no-held-out leaves them out)"
                )
            _out.print(
                f"recall: {found} of {len(g.recall)} tasks found a motion"
                + (f": {', '.join(what)}" if what else "")
            )
        pngs = ", ".join(p.name for p in report.pngs.values())
        _out.print(f"PNG files: {pngs}")
        _out.print(
            f"report: {report.html} ({report.html.stat().st_size / 1e6:.1f} MB, "
            f"{time.perf_counter() - t0:.1f} s)"
        )

    _run(body)


# --- outcomes, predict, where ---------------------------------------------------------------


def _is_store(path: Path) -> bool:
    from robomem.io.store import MANIFEST_NAME

    return path.is_dir() and (path / MANIFEST_NAME).is_file()


def _print_json(value: Any) -> None:
    sys.stdout.write(json.dumps(value, indent=1, allow_nan=False) + "\n")


@app.command("outcomes")
def outcomes_command(
    sources: Annotated[
        list[Path],
        typer.Argument(
            help="Episode stores (robomem ingest -o) and/or task logs (*.owl, or folders of "
            "them: outcome groups only)."
        ),
    ],
    output: Annotated[
        Path | None,
        typer.Option("-o", "--output", help="Write the success model here (JSON)."),
    ] = None,
    task: Annotated[str | None, typer.Option(help="Only this task kind, e.g. GRASP.")] = None,
    frame: Annotated[str | None, typer.Option(help="Only episodes of this moving frame.")] = None,
    reference: Annotated[
        str | None, typer.Option(help="Only episodes in this reference frame.")
    ] = None,
    clusterer: Annotated[ClustererChoice, typer.Option(help="How motions are clustered.")] = (
        ClustererChoice.hdbscan
    ),
    min_cluster_size: Annotated[
        int, typer.Option(help="The fewest episodes a cluster has.", min=2)
    ] = 3,
    max_depth: Annotated[int, typer.Option(help="Of the decision tree.", min=1)] = 2,
    min_samples_leaf: Annotated[
        int, typer.Option(help="The fewest episodes a rule (leaf) covers.", min=1)
    ] = 5,
    folds: Annotated[int, typer.Option(help="Cross-validation folds.", min=2)] = 5,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of text.")] = False,
    on_error: Annotated[
        OnErrorChoice, typer.Option(help="Stop at, or skip, bad tasks in the task logs.")
    ] = OnErrorChoice.raise_,
    strict: Annotated[bool, typer.Option(help=_STRICT_HELP)] = False,
) -> None:
    """Outcomes of the remembered tasks: groups, motion clusters, a success model.

    Tasks are grouped by outcome (succeeded; succeeded after recovering from failures
    caught inside; failed, by the failure classes that escaped). With an episode store,
    the motions of one task kind are clustered by shape with each cluster's success rate
    and its 95 % Wilson interval, the failed attempts are averaged into stereotypical bad
    motions, and a decision tree learns to predict success (cross-validated against the
    majority class; its rules printed in words). ``-o MODEL`` saves it for
    ``robomem predict``. Give a run once: as its episode store or as its task logs (both
    would count its tasks twice).
    """
    from robomem.analysis.locations import find_task_logs
    from robomem.analysis.outcomes import (
        episode_outcome,
        group_outcomes,
        motion_clusters,
        motion_outcomes,
    )
    from robomem.analysis.predict import train
    from robomem.io.knowrob import read_tasks
    from robomem.io.store import read_episodes
    from robomem.learn import group_episodes
    from robomem.model import Trajectory, outcome_label

    def body() -> None:
        with _undo_on_failure(output):
            _outcomes()

    def _outcomes() -> None:
        stores = [p for p in sources if _is_store(p)]
        others = [p for p in sources if not _is_store(p)]
        logs = find_task_logs(others) if others else []
        if others and not logs:
            raise UsageError(
                f"{', '.join(map(str, others))}: neither an episode store nor task logs (*.owl)"
            )
        items: list[Task | Trajectory] = []
        for log_path in logs:
            read = read_tasks(log_path, on_error=on_error.value, strict=strict)
            _report_reading(read.skipped, read.incomplete, str(log_path))
            items += read.tasks
        episodes: list[Trajectory] = []
        for store in stores:
            episodes += read_episodes(store)
        items += episodes
        table = group_outcomes(items, kind=task)
        result: dict[str, Any] = {"outcomes": table.to_dict()}
        texts = [table.render()]
        groups, _ = group_episodes(episodes, task=task, frame=frame, reference=reference)
        members = [t for g in groups.values() for t in g]
        if len(groups) == 1 and not any(episode_outcome(t) is not None for t in members):
            # Nothing to predict: the motions are still clustered, by shape alone.
            counts = Counter(outcome_label(t.meta) for t in members)
            said = ", ".join(f"{n} {label}" for label, n in sorted(counts.items()))
            why = f"none of the {len(members)} episodes has a known outcome ({said})"
            if output is not None:
                raise UsageError(f"no success model to write to {output}: {why}")
            shapes = motion_clusters(
                episodes,
                task=task,
                frame=frame,
                reference=reference,
                clusterer=clusterer.value,
                min_cluster_size=min_cluster_size,
            )
            result["motions"] = shapes.to_dict()
            result["model"] = None
            texts += [shapes.render(), f"no success model: {why}, there is nothing to predict"]
        elif episodes:
            motions = motion_outcomes(
                episodes,
                task=task,
                frame=frame,
                reference=reference,
                clusterer=clusterer.value,
                min_cluster_size=min_cluster_size,
            )
            model = train(
                episodes,
                motions=motions,
                task=task,
                frame=frame,
                reference=reference,
                max_depth=max_depth,
                min_samples_leaf=min_samples_leaf,
                folds=folds,
                clusterer=clusterer.value,
                min_cluster_size=min_cluster_size,
            )
            result["motions"] = motions.to_dict()
            result["model"] = model.to_dict()
            texts += [motions.render(), model.render()]
            if output is not None:
                written = model.save(output)
                result["model_file"] = str(written)
                texts.append(f"wrote the success model to {written}")
        elif output is not None:
            raise UsageError(
                "a success model needs trajectories: give an episode store "
                "(robomem ingest -o STORE) as well as task logs"
            )
        else:
            texts.append(
                "no episode store given: motion clusters and the success model need "
                "trajectories (robomem ingest)"
            )
        if as_json:
            _print_json(result)
        else:
            sys.stdout.write("\n\n".join(t.rstrip("\n") for t in texts) + "\n")

    _run(body)


def _start_option(text: str | None) -> tuple[float, float, float] | None:
    if text is None:
        return None
    try:
        values = tuple(float(v) for v in text.replace(",", " ").split())
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise UsageError(f"--start takes 'X Y Z' in metres, got {text!r}")
    return (values[0], values[1], values[2])


@app.command("predict")
def predict_command(
    model: Annotated[
        Path, typer.Option("--model", help="A success model (robomem outcomes -o MODEL).")
    ],
    object_distance: Annotated[
        float | None,
        typer.Option(help="Metres, horizontal, from the reference frame's origin to the object."),
    ] = None,
    object_angle: Annotated[
        float | None, typer.Option(help="Degrees, atan2(y, x) of the object in the reference.")
    ] = None,
    object_height: Annotated[
        float | None, typer.Option(help="Metres, the object's z in the reference.")
    ] = None,
    object_kind: Annotated[str | None, typer.Option(help="The object's kind, e.g. Cup.")] = None,
    cluster: Annotated[
        str | None,
        typer.Option(help="The approach (motion cluster); by default every one, best first."),
    ] = None,
    start: Annotated[
        str | None, typer.Option(help="The gripper's start 'X Y Z' in the reference (m).")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of text.")] = False,
) -> None:
    """The probability that a task succeeds in a new situation, from a success model.

    Only the features the model's rules use must be given (it says which are missing).
    Without --cluster, every approach the model knows is tried, best first.
    """
    from robomem.analysis.predict import load, predict

    def body() -> None:
        fitted = load(model)
        answer = predict(
            fitted,
            object_distance=object_distance,
            object_angle=object_angle,
            object_height=object_height,
            object_kind=object_kind,
            cluster=cluster,
            start=_start_option(start),
        )
        if as_json:
            _print_json(answer.to_dict())
        else:
            sys.stdout.write(answer.render().rstrip("\n") + "\n")

    _run(body)


@app.command("where")
def where_command(
    query: Annotated[str, typer.Argument(help="An object kind (cup) or an object's id.")],
    memories: Annotated[
        list[Path],
        typer.Option("--memories", help="Task logs (*.owl) or folders of them. Repeatable."),
    ],
    at: Annotated[
        float | None,
        typer.Option(help="Answer as at this time (seconds, as the logs): later memories unused."),
    ] = None,
    eps: Annotated[
        float, typer.Option(help="Metres: sightings this close form one search area.", min=0)
    ] = 0.12,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of text.")] = False,
    on_error: Annotated[OnErrorChoice, typer.Option(help="Stop at, or skip, bad records.")] = (
        OnErrorChoice.raise_
    ),
) -> None:
    """Where to search for an object: areas where it was seen, best first.

    Sightings (perception results with a pose) are read from the task logs; repeated
    sightings of an object that has not moved count once; the places where the kind
    stands are density clusters ranked by how often it was seen there. A companion
    (an object often seen with it) seen since somewhere else is listed first. Exits
    with status 1 when there is no place to suggest (nothing seen matches).
    """
    from robomem.analysis.locations import where

    def body() -> None:
        answer = where(memories, query, at=at, on_error=on_error.value, eps=eps)
        if as_json:
            _print_json(answer.to_dict())
        else:
            sys.stdout.write(answer.render().rstrip("\n") + "\n")
        if not answer.places:
            # Nothing to search: a script must be able to tell (exit status 1).
            raise typer.Exit(1)

    _run(body)


# --- serve ---------------------------------------------------------------------------------

serve_app = typer.Typer(
    help="Serve the motion memory over HTTP (JSON, bearer tokens), and manage its tokens.",
    invoke_without_command=True,
    no_args_is_help=False,
    rich_markup_mode=None,
)
token_app = typer.Typer(help="The tokens of the service (hashed in the token file).")
serve_app.add_typer(token_app, name="token")
app.add_typer(serve_app, name="serve")


class ScopeChoice(StrEnum):
    """What a token may do: admin ⊇ write ⊇ read."""

    read = "read"
    write = "write"
    admin = "admin"


def _is_loopback(host: str) -> bool:
    """Whether ``host`` is a loopback address (127.0.0.0/8, ::1) or ``localhost``."""
    import ipaddress

    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:  # a host name: it may resolve to anything
        return False


@serve_app.callback()
def serve_command(
    ctx: typer.Context,
    kb: Annotated[
        Path | None, typer.Option("--kb", help="The motion KB (SQLite file; created).")
    ] = None,
    store: Annotated[
        Path | None, typer.Option(help="The episode store folder uploads go into (created).")
    ] = None,
    tokens: Annotated[
        Path | None, typer.Option(help="The token file (robomem serve token add makes it).")
    ] = None,
    host: Annotated[
        str, typer.Option(help="The address to listen on; loopback unless told otherwise.")
    ] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="The port.", min=0, max=65535)] = 8765,
    urdf: Annotated[Path | None, typer.Option(help="The robot POST /v1/plan plans for.")] = None,
    base_link: Annotated[str | None, typer.Option(help="With --urdf: the chain's base.")] = None,
    tip_link: Annotated[str | None, typer.Option(help="With --urdf: the chain's tip.")] = None,
    scene: Annotated[Path | None, typer.Option(help="With --urdf: the obstacles.")] = None,
    max_body_mb: Annotated[
        float, typer.Option(help="The largest request body, MiB (413 beyond).", min=0)
    ] = 64.0,
    max_unpacked_mb: Annotated[
        float, typer.Option(help="The most a gzip upload may unpack to, MiB.", min=0)
    ] = 1024.0,
    timeout: Annotated[
        float, typer.Option(help="Seconds a request may take (503 beyond).", min=0.001)
    ] = 30.0,
    plan_time_limit: Annotated[
        float, typer.Option(help="Seconds the fallback planner may take in a plan.", min=0)
    ] = 5.0,
    cors_origin: Annotated[
        list[str] | None,
        typer.Option(help="An origin browsers may call from (repeatable); CORS is off without."),
    ] = None,
) -> None:
    """Serve the motion KB and the episode store over HTTP until stopped (SIGTERM or
    Ctrl-C finish the requests in flight).

    Every request needs a bearer token (robomem serve token add). It listens on
    127.0.0.1 unless --host says otherwise; put TLS in front (a reverse proxy) when it
    listens on a network.
    """
    if ctx.invoked_subcommand is not None:
        return

    def body() -> None:
        missing = [
            n for n, v in (("--kb", kb), ("--store", store), ("--tokens", tokens)) if v is None
        ]
        if missing:
            raise UsageError(f"robomem serve needs {', '.join(missing)}")
        robot = (urdf, base_link, tip_link, scene)
        if any(v is not None for v in robot) and not all(v is not None for v in robot):
            raise UsageError("plans need all of --urdf, --base-link, --tip-link and --scene")
        assert kb is not None and store is not None and tokens is not None
        try:
            import uvicorn

            from robomem.serve import ServeConfig, create_app
        except ImportError as exc:
            raise UsageError(
                f"robomem serve needs the serve extra: pip install 'robomem[serve]' ({exc})"
            ) from None
        config = ServeConfig(
            kb=kb,
            store=store,
            tokens=tokens,
            max_body_bytes=int(max_body_mb * 2**20),
            max_unpacked_bytes=int(max_unpacked_mb * 2**20),
            timeout=timeout,
            urdf=urdf,
            base_link=base_link,
            tip_link=tip_link,
            scene=scene,
            plan_time_limit=plan_time_limit,
            cors_origins=tuple(cors_origin or ()),
        )
        service = create_app(config)
        if not _is_loopback(host):
            _err.print(
                f"warning: listening on {host}, not loopback: tokens and data cross the network "
                "in the clear unless TLS is in front (a reverse proxy; README, Serving a fleet)",
                markup=False,
                highlight=False,
            )
        uvicorn.run(
            service,
            host=host,
            port=port,
            log_level="warning",
            access_log=False,  # not logged at "warning" anyway: nor formatted
            timeout_graceful_shutdown=max(1, math.ceil(timeout)),
        )

    _run(body)


@token_app.command("add")
def token_add(
    name: Annotated[str, typer.Argument(help="Who the token is for, e.g. robot-7.")],
    scope: Annotated[list[ScopeChoice], typer.Option(help="read, write or admin (repeatable).")],
    tokens: Annotated[Path, typer.Option(help="The token file (created).")],
) -> None:
    """Make a token: printed once on stdout, only its hash kept."""

    def body() -> None:
        from robomem.serve.auth import add_token

        print(add_token(tokens, name, [s.value for s in scope]))

    _run(body)


@token_app.command("list")
def token_list(
    tokens: Annotated[Path, typer.Option(help="The token file.")],
    as_json: Annotated[bool, typer.Option("--json", help="One JSON object a line.")] = False,
) -> None:
    """The tokens: name, id, scopes, created (never a secret)."""

    def body() -> None:
        from robomem.serve.auth import list_tokens

        found = list_tokens(tokens)
        if as_json:
            for item in found:
                print(json.dumps(item))
            return
        _print_columns(
            ["name", "id", "scopes", "created"],
            [[t["name"], t["id"], ",".join(t["scopes"]), t["created"]] for t in found],
        )

    _run(body)


@token_app.command("remove")
def token_remove(
    name: Annotated[str, typer.Argument(help="The token's name.")],
    tokens: Annotated[Path, typer.Option(help="The token file.")],
) -> None:
    """Remove a token; a server stops taking it within a second."""

    def body() -> None:
        from robomem.serve.auth import remove_token

        remove_token(tokens, name)
        _err.print(f"removed the token {name} from {tokens}", markup=False, highlight=False)

    _run(body)


# --- ros ----------------------------------------------------------------------------------

ros_app = typer.Typer(
    help="robomem on a ROS 1 robot: nodes that need rospy (docs/development.md says how).",
    no_args_is_help=True,
)
app.add_typer(ros_app, name="ros")


@ros_app.command("serve")
def ros_serve(
    kb: Annotated[Path, typer.Option(help="The motion KB (read-only; re-read as it changes).")],
    task: Annotated[str, typer.Option(help="The task kind recalled, e.g. GRASP.")],
    frame: Annotated[str, typer.Option(help="The moving frame, e.g. panda_hand.")],
    reference: Annotated[str, typer.Option(help="The frame of the poses and the path.")],
    robot: Annotated[str | None, typer.Option(help="Also match the robot.")] = None,
    eps_delta: Annotated[
        float, typer.Option(help="The tolerance on the start-to-goal distance, metres.")
    ] = 0.05,
    rotate: Annotated[bool, typer.Option(help="Turn the motion to the new direction.")] = False,
    name: Annotated[str, typer.Option(help="The node's name; the service is NAME/recall.")] = (
        "robomem"
    ),
    urdf: Annotated[
        Path | None,
        typer.Option(
            help="With --scene, also plan joint trajectories: the robot, REFERENCE its "
            "chain's base link, FRAME its tip."
        ),
    ] = None,
    scene: Annotated[
        Path | None, typer.Option(help="The obstacles (JSON or YAML scene file) for plans.")
    ] = None,
    fallback: _FallbackOption = FallbackChoice.rrtconnect,
    time_limit: _TimeLimitOption = 5.0,
    max_acceleration: Annotated[
        float | None,
        typer.Option(help="Joint acceleration limit (rad/s²) of the timing, as in plan.", min=0),
    ] = None,
    joint_states: Annotated[
        str, typer.Option(help="The topic of the robot's sensor_msgs/JointState: the start.")
    ] = "joint_states",
    fixed_joint: _FixedJointOption = None,
) -> None:
    """Offer recall as the ROS service NAME/recall (nav_msgs/GetPlan) until stopped.

    With --urdf and --scene, also plan: a geometry_msgs/PoseStamped goal on
    NAME/plan_goal is answered on NAME/joint_trajectory (trajectory_msgs/JointTrajectory)
    from the latest joint state (robomem.ros.joint_planner says how).
    """

    params: dict[str, Any] = {"kb": kb.absolute(), "task": task, "frame": frame}
    params |= {"reference": reference, "eps_delta": eps_delta, "rotate": str(rotate).lower()}
    if robot is not None:
        params["robot"] = robot

    def check() -> None:  # clear errors before the node starts
        if (urdf is None) != (scene is None):
            raise UsageError("plans need both --urdf and --scene")
        _fixed_joints(fixed_joint or ())

    _run(check)
    if urdf is not None and scene is not None:
        params |= {"urdf": urdf.absolute(), "scene": scene.absolute()}
        params |= {"fallback": fallback.value, "time_limit": time_limit}
        params["joint_states"] = joint_states
        if fixed_joint:
            params["fixed_joints"] = ",".join(fixed_joint)
        if max_acceleration is not None:
            params["max_acceleration"] = max_acceleration
    _ros_node("robomem.ros.recall_service", name, params)


@ros_app.command("record")
def ros_record(
    store: Annotated[Path, typer.Option(help="The episode store written (created if missing).")],
    frame: Annotated[str, typer.Option(help="The moving frame, e.g. panda_hand.")],
    reference: Annotated[str, typer.Option(help="The frame it is expressed in.")],
    context: Annotated[
        list[str] | None, typer.Option(help="Record only tasks of this kind (repeatable).")
    ] = None,
    events: Annotated[
        str, typer.Option(help="The task events' topic (std_msgs/String, JSON).")
    ] = "/robomem/task_events",
    task_log: Annotated[
        Path | None,
        typer.Option(
            help="CRAM's task log (OWL), written at the end of a run: its tasks are recorded "
            "too, once it appears or changes."
        ),
    ] = None,
    keep: Annotated[
        float | None,
        typer.Option(
            help="Seconds of transforms kept for the task log's tasks.",
            min=0,
            show_default="3600 with --task-log, else 0",
        ),
    ] = None,
    name: Annotated[str, typer.Option(help="The node's name.")] = "robomem_record",
) -> None:
    """Record each finished task's trajectory from /tf into the store, as it happens."""
    params: dict[str, Any] = {"store": store.absolute(), "frame": frame}
    params |= {"reference": reference, "events": events}
    if task_log is not None:
        params["task_log"] = task_log.absolute()
    if keep is not None:
        params["keep"] = keep
    if context:
        params["contexts"] = ",".join(context)
    _ros_node("robomem.ros.record", name, params)


def _ros_node(module: str, name: str, params: dict[str, Any]) -> None:
    """Run a ROS node of robomem.ros with private parameters; exit with its status."""

    def body() -> int:
        import importlib

        try:
            import rospy  # noqa: F401
        except ImportError:
            raise UsageError(
                "robomem ros needs rospy and the ROS messages: run it with a Python that "
                "has ROS 1 (on Debian, a venv of /usr/bin/python3 with "
                "--system-site-packages; docs/development.md)"
            ) from None
        node = importlib.import_module(module)
        args = [f"_{k}:={v}" for k, v in params.items()]
        return int(node.main(["robomem", f"__name:={name}", *args]))

    code = _run(body)
    if code:
        raise typer.Exit(code)


def main() -> None:
    """Entry point of the ``robomem`` script."""
    app()
