"""``robomem tasks``, ``robomem trajectory`` and ``robomem info``: what the logs hold."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from robomem._skips import describe_skips
from robomem.cli._common import (
    _STRICT_HELP,
    OnErrorChoice,
    OutcomeChoice,
    _err,
    _print_columns,
    _quiet,
    _report_reading,
    _run,
    app,
)
from robomem.errors import UsageError

if TYPE_CHECKING:
    from robomem.model import Task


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
        from robomem.ingest import resolve_task_context
        from robomem.io.knowrob import read_tasks

        def note(said: str) -> None:
            _err.print(said, markup=False, highlight=False)

        result = read_tasks(log, on_error=on_error.value, strict=strict)
        spelled = resolve_task_context("--context", context, result.tasks, on_note=note)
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
