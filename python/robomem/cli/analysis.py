"""``robomem outcomes``, ``robomem predict`` and ``robomem where``: what the memories
say of outcomes and of where objects are."""

from __future__ import annotations

import math
import sys
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from robomem.cli._common import (
    _STRICT_HELP,
    ClustererChoice,
    OnErrorChoice,
    _print_json,
    _report_reading,
    _run,
    _undo_on_failure,
    app,
)
from robomem.errors import UsageError

if TYPE_CHECKING:
    from robomem.model import Task


# --- outcomes, predict, where ---------------------------------------------------------------


def _is_store(path: Path) -> bool:
    from robomem.io.store import MANIFEST_NAME

    return path.is_dir() and (path / MANIFEST_NAME).is_file()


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
