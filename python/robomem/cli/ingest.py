"""``robomem ingest`` (logs into an episode store) and ``robomem simulate``."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.table import Table

from robomem.cli._common import (
    _SCHEDULER_HELP,
    _STRICT_HELP,
    _WORKERS_HELP,
    OnErrorChoice,
    OutcomeChoice,
    _dask_client,
    _err,
    _out,
    _progress,
    _report_reading,
    _run,
    _undo_on_failure,
    app,
)
from robomem.errors import UsageError

# --- ingest ------------------------------------------------------------------------------


class ModeChoice(StrEnum):
    """How to write into an existing episode store."""

    append = "append"
    replace_ = "replace"
    overwrite = "overwrite"
    error = "error"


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
