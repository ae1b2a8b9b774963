"""The report for machines, ``report.json``: every number the page shows, as plain JSON."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from robomem.report.groups import Group
from robomem.report.model import ClusterRow, GroupReport, RecallRow
from robomem.report.style import png_size

if TYPE_CHECKING:
    from robomem.report.analysis import Analysis


def _png_entry(name: str, path: Path, groups: Sequence[Group]) -> dict[str, Any]:
    kind = name.split("-", 1)[-1]
    n = 0
    if kind == "recall":
        number = int(name.split("-", 1)[0])
        n = len(next(g for g in groups if g.number == number).recall)
    w, h = png_size(kind, n)
    return {"file": path.name, "width": w, "height": h}


def report_json(
    title: str,
    created: str,
    episodes: str,
    kb: str,
    settings: Mapping[str, Any],
    reports: Sequence[GroupReport],
    stages: Sequence[tuple[str, float, str]],
    pngs: Mapping[str, Path],
    groups: Sequence[Group],
    section: Analysis | None = None,
) -> dict[str, Any]:
    def row(r: ClusterRow) -> dict[str, Any]:
        return {
            "motion_id": r.motion_id,
            "cluster": r.cluster,
            "robot": r.robot,
            "n_members": r.n_members,
            "member_ids": list(r.member_ids),
            "resolved": r.resolved,
            "success_rate": r.success_rate,
            "delta": r.delta,
            "n_points": r.n_points,
            "duration": r.duration,
            "tube_mean": r.tube_mean,
            "tube_max": r.tube_max,
            "std_mean": r.std_mean,
            "method": r.method,
            "experiments": dict(r.experiments),
        }

    def recall_row(r: RecallRow) -> dict[str, Any]:
        return {
            "label": r.label,
            "start": list(r.start),
            "goal": list(r.goal),
            "delta": r.delta,
            "candidates": r.candidates,
            "motion_id": r.motion_id,
            "score": r.score,
            "delta_difference": r.delta_difference,
            "max_shift": r.max_shift,
            "dtw_before": r.dtw_before,
            "dtw_after": r.dtw_after,
            "held_out": r.held_out,
        }

    return {
        "title": title,
        "created": created,
        "episodes": episodes,
        "kb": kb,
        "settings": dict(settings),
        "groups": [
            {
                "number": g.number,
                "task": g.task,
                "frame": g.frame,
                "reference": g.reference,
                "episodes": g.episodes,
                "learned_from": g.learned_from,
                "held_out": g.held_out,
                "noise": len(g.noise),
                "unresolved_member_ids": list(g.unresolved),
                "recomputed_clusters": g.recomputed_clusters,
                "agrees_with_kb": g.agrees,
                "agreement": g.agreement,
                "k": g.k,
                "k_distances": list(g.k_distances),
                "eps": g.eps,
                "clusters": [row(r) for r in g.clusters],
                "recall": [recall_row(r) for r in g.recall],
            }
            for g in reports
        ],
        "timings": [{"stage": s, "seconds": t, "measured_by": by} for s, t, by in stages],
        "figures": {name: _png_entry(name, path, groups) for name, path in pngs.items()},
        "analysis": None if section is None else section.to_dict(),
    }
