"""build_report: the episodes and the KB read, each group computed, and the report's
files written (``index.html``, the PNG files, ``report.json``); see :mod:`robomem.report`."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from robomem.errors import UsageError
from robomem.model import Trajectory
from robomem.report.figures import (
    clustering_figure,
    recall_figure,
    timings_figure,
    trajectory_figure,
)
from robomem.report.groups import (
    Clock,
    Group,
    cluster_rows,
    episode_name,
    group_report,
    held_out_tasks,
    recall_for,
    recompute,
    resolve_members,
    select_group,
)
from robomem.report.model import Clusterer, NoisePolicy, OutcomeFilter, RecallTask, Report
from robomem.report.page import render_page
from robomem.report.png import clustering_png, recall_png, timings_png, trajectory_png
from robomem.report.summary import report_json

if TYPE_CHECKING:
    from robomem.kb import MotionKB


def build_report(
    episodes: str | os.PathLike[str] | Iterable[Trajectory],
    kb: str | os.PathLike[str] | MotionKB,
    output: str | os.PathLike[str],
    *,
    task: str | None = None,
    frame: str | None = None,
    reference: str | None = None,
    robot: str | None = None,
    clusterer: Clusterer = "hdbscan",
    min_cluster_size: int | None = None,
    tolerance: float = 0.01,
    noise: NoisePolicy = "keep",
    outcome: OutcomeFilter = "succeeded",
    recall_tasks: Sequence[RecallTask] = (),
    held_out: bool = True,
    max_held_out: int = 6,
    eps_delta: float = 0.05,
    timings: Sequence[tuple[str, float]] | Mapping[str, float] | None = None,
    title: str = "robomem report",
    memories: Sequence[str | os.PathLike[str]] | None = None,
    analysis: bool = True,
    progress: Callable[[str], None] | None = None,
) -> Report:
    """Write the report on ``episodes`` and the motion KB ``kb`` into the folder ``output``.

    Parameters
    ----------
    episodes : path or iterable of Trajectory
        The episode store the KB was learned from (or its trajectories, in store order).
    kb : path or MotionKB
        The motion KB; every stored motion (under the filters) appears in the report.
    output : path
        The folder (created once the episodes and the KB are read and found to match:
        nothing is written before); ``index.html``, ``report.json`` and the PNG files are
        written into it, other files are left alone.
    task, frame, reference, robot : str, optional
        Only the KB's motions under this key (``None``: any).
    clusterer, min_cluster_size, tolerance, noise, outcome
        The settings ``robomem learn`` was run with (:func:`robomem.learn.learn`'s
        defaults by default), for the recomputed clustering (:mod:`robomem.report`) and
        to tell the episodes learned from from the held-out ones.
    recall_tasks : sequence of RecallTask
        Moves to recall motions for, in every group (besides the held-out ones).
    held_out : bool
        Also recall for the start and end of each held-out episode that moved (at most
        ``max_held_out`` per group): the episodes not learned from, e.g. the failed.
    eps_delta : float
        The recall tolerance on ``|Δ − Δ'|`` (metres), as ``robomem recall --eps-delta``.
    timings : mapping or sequence of (stage, seconds), optional
        Stages measured before the report (e.g. ingest, learn), shown with its own.
    title : str
        The page's title.
    memories : sequence of path, optional
        Task logs (or folders of them) with perception results: the sightings map, the
        search areas and the companions of the analysis section.
    analysis : bool
        Add the analysis section (:mod:`robomem.report.analysis`): tasks by outcome,
        motion clusters with success rates and the stereotypical bad motions, and where
        objects are (with ``memories``).
    progress : callable, optional
        Called with the name of each step as it starts.

    Returns
    -------
    Report
    """
    from robomem.io.store import iter_episodes
    from robomem.kb import MotionKB
    from robomem.learn import check_clustering

    check_clustering(clusterer, min_cluster_size, tolerance, noise)
    if outcome not in ("succeeded", "failed", "unknown", "any"):
        raise UsageError(
            f"outcome must be 'succeeded', 'failed', 'unknown' or 'any', not {outcome!r}"
        )
    if not (isinstance(eps_delta, int | float) and math.isfinite(eps_delta) and eps_delta >= 0):
        raise UsageError(f"eps_delta must be a finite number >= 0, not {eps_delta!r}")
    say = progress or (lambda _: None)
    clock = Clock()
    before: list[tuple[str, float, str]] = []
    if timings is not None:
        items = timings.items() if isinstance(timings, Mapping) else timings
        for stage, seconds in items:
            before.append((str(stage), float(seconds), "before the report"))
    out = Path(output)
    if out.exists() and not out.is_dir():
        raise UsageError(f"{out} is not a folder; the report is written into a folder")

    say("reading episodes")
    with clock.stage("read episodes"):
        if isinstance(episodes, str | os.PathLike):
            trajs = list(iter_episodes(episodes))
            episodes_name = str(episodes)
        else:
            trajs = list(episodes)
            episodes_name = f"{len(trajs)} trajectories"
        for i, t in enumerate(trajs):
            if not isinstance(t, Trajectory):
                raise UsageError(f"episode {i} is a {type(t).__name__}, not a Trajectory")
        if not trajs:
            raise UsageError(f"{episodes_name}: no episode in it, nothing to report on")

    say("reading the KB")
    own_kb = not isinstance(kb, MotionKB)
    with clock.stage("read the KB"):
        motions_kb = MotionKB(cast(Any, kb), readonly=True) if own_kb else cast(MotionKB, kb)
    try:
        with clock.stage("read the KB"):
            summaries = motions_kb.list(task=task, frame=frame, reference=reference, robot=robot)
            stored = [motions_kb.get(s.id) for s in summaries]
        if not stored:
            what = ", ".join(
                f"{n} {v!r}"
                for n, v in (
                    ("task", task),
                    ("frame", frame),
                    ("reference", reference),
                    ("robot", robot),
                )
                if v is not None
            )
            raise UsageError(
                f"{motions_kb.path}: no stored motion"
                + (f" with {what}" if what else "")
                + " to report on"
            )
        keys = sorted({(m.task, m.frame, m.reference) for m in stored})
        groups: list[Group] = []
        for number, (kind, fr, ref) in enumerate(keys, 1):
            say(f"group {number}: {kind}, {fr} in {ref}")
            motions = [m for m in stored if (m.task, m.frame, m.reference) == (kind, fr, ref)]
            group, chosen = select_group(trajs, kind, fr, ref, outcome)
            with clock.stage("match KB members to episodes"):
                members, missing = resolve_members(motions, trajs, group, chosen)
            clustered = {i for idx in members.values() for i in idx}
            learned = set(chosen)
            g = Group(
                number=number,
                task=kind,
                frame=fr,
                reference=ref,
                motions=motions,
                group=group,
                chosen=chosen,
                members=members,
                missing=missing,
                noise=[i for i in chosen if i not in clustered],
                held=[i for i in group if i not in learned and i not in clustered],
            )
            g.labels = {i: k for k, m in enumerate(motions) for i in members[m.id]}
            g.noise_names = [episode_name(trajs[i], i) for i in g.noise]
            recompute(g, trajs, clusterer, min_cluster_size, tolerance, noise, clock)
            g.rows = cluster_rows(g, trajs)
            tasks = list(recall_tasks)
            if held_out:
                tasks = held_out_tasks(trajs, g.held)[: max(0, max_held_out)] + tasks
            with clock.stage(f"recall ({len(tasks)} tasks)" if len(keys) == 1 else "recall"):
                recall_for(g, motions_kb, tasks, float(eps_delta), robot)
            groups.append(g)
        if not any(idx for g in groups for idx in g.members.values()):
            named = sorted({mid for m in stored for mid in m.stereotype.member_ids})
            raise UsageError(
                f"{motions_kb.path}: none of the {len(named)} episodes its motions were "
                f"learned from (e.g. {', '.join(named[:3]) or 'none named'}) is in "
                f"{episodes_name}: give the episode store the KB was learned from"
            )
    finally:
        if own_kb:
            motions_kb.close()
    # Only now, with something to report on, is anything written.
    out.mkdir(parents=True, exist_ok=True)

    section = None
    if analysis:
        from robomem.report.analysis import build_analysis

        say("analysis: outcomes and locations")
        with clock.stage("analysis (outcomes, locations)"):
            section = build_analysis(
                trajs,
                [(g.task, g.frame, g.reference) for g in groups],
                out,
                memories=memories,
                clusterer=clusterer,
                **({} if min_cluster_size is None else {"min_cluster_size": min_cluster_size}),
            )

    say("plotly figures")
    figures: dict[str, Any] = {}
    with clock.stage("figures (plotly)"):
        for g in groups:
            figures[f"{g.number}-trajectories"] = trajectory_figure(g, trajs)
            fig = clustering_figure(g, trajs, clusterer)
            if fig is not None:
                figures[f"{g.number}-clustering"] = fig
            fig = recall_figure(g)
            if fig is not None:
                figures[f"{g.number}-recall"] = fig
    say("PNG files")
    pngs: dict[str, Path] = {}
    with clock.stage("PNG files (matplotlib)"):
        for g in groups:
            name = f"{g.number}-trajectories"
            say(f"PNG files: {name}.png")
            pngs[name] = trajectory_png(g, trajs, out / f"{name}.png")
            if g.kdist is not None:
                name = f"{g.number}-clustering"
                say(f"PNG files: {name}.png")
                pngs[name] = clustering_png(g, clusterer, out / f"{name}.png")
            if g.recall:
                name = f"{g.number}-recall"
                say(f"PNG files: {name}.png")
                pngs[name] = recall_png(g, out / f"{name}.png")
    if section is not None:
        pngs.update(section.pngs)
    stages = (*before, *clock.stages)
    figures["timings"] = timings_figure(stages)
    pngs["timings"] = timings_png(stages, out / "timings.png")

    say("writing")
    reports = tuple(group_report(g) for g in groups)
    settings = {
        "clusterer": clusterer,
        "min_cluster_size": "auto" if min_cluster_size is None else min_cluster_size,
        "tolerance": float(tolerance),
        "noise": noise,
        "outcome": outcome,
        "eps_delta": float(eps_delta),
        "task": task,
        "frame": frame,
        "reference": reference,
        "robot": robot,
    }
    created = datetime.now(UTC).isoformat(timespec="seconds")
    kb_name = str(motions_kb.path)
    page = render_page(
        title,
        created,
        episodes_name,
        kb_name,
        settings,
        groups,
        reports,
        figures,
        stages,
        pngs,
        float(eps_delta),
        section,
    )
    html_path = out / "index.html"
    html_path.write_text(page, encoding="utf-8")
    json_path = out / "report.json"
    json_path.write_text(
        json.dumps(
            report_json(
                title,
                created,
                episodes_name,
                kb_name,
                settings,
                reports,
                stages,
                pngs,
                groups,
                section,
            ),
            indent=1,
            allow_nan=False,
        )
        + "\n",
        encoding="utf-8",
    )
    return Report(
        html=html_path,
        json=json_path,
        pngs=pngs,
        groups=reports,
        timings=tuple(stages),
        figures=figures,
    )
