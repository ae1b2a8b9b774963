"""``robomem report``: the visual report of what robomem learned."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from robomem.cli._common import (
    ClustererChoice,
    LearnOutcomeChoice,
    NoiseChoice,
    _out,
    _progress,
    _run,
    _undo_on_failure,
    app,
)
from robomem.errors import SourceNotFoundError, UsageError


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
