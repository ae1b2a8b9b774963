"""``robomem learn`` (an episode store into a motion KB) and ``robomem recall``."""

from __future__ import annotations

import json
import sys
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from robomem.cli._common import (
    _SCHEDULER_HELP,
    _WORKERS_HELP,
    ClustererChoice,
    LearnOutcomeChoice,
    NoiseChoice,
    _dask_client,
    _err,
    _number_parser,
    _out,
    _print_columns,
    _progress,
    _run,
    _undo_on_failure,
    app,
)
from robomem.errors import UsageError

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


_MIN_CLUSTER_HELP = (
    "The fewest episodes of a cluster (at least 2); by default a tenth of the group's "
    "episodes, between 2 and 5."
)
_TOLERANCE_HELP = (
    "Episodes at most this far apart (metres, RMS along their DTW alignment) are one motion."
)
_NOISE_HELP = "Episodes in no cluster: keep each as a motion of its own (one member), or drop them."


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
    from robomem.recall import recall, recall_json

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
            out = recall_json(found, task, frame, reference, robot, s, g, eps_delta, rotate)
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
