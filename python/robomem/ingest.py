"""Ingest: experiments' task and motion logs → per-task trajectories → an episode store.

:func:`ingest` is what ``robomem ingest`` runs. For each experiment
(:func:`robomem.io.experiments.find_experiments`) it reads the task logs
(:func:`robomem.io.knowrob.read_tasks`) and their object sightings, chooses the tasks
(by taskContext, ``rdf:type`` and outcome), or cuts the motion logs into time windows
when there is no task log, rebuilds the transform tree from the motion logs
(:func:`robomem.io.motion.load_buffer`), cuts out the trajectory of ``frame`` in
``reference`` for each task (:func:`robomem.extract.extract_trajectories`), puts in each
its object's pose (:func:`robomem.extract.attach_objects`), and writes the trajectories
into the episode store (:func:`robomem.io.store.write_episodes`).

**On a Dask cluster** (``client=``, the ``dask`` extra): the same work, one task an
experiment. Each task reads the experiment's task logs, chooses its tasks (the
taskContext ``task`` resolved from its own logs), extracts them and writes them as the
experiment's own part of the store, under a name the client chose before
(:func:`robomem.io.store.job_part_names`), staged as a hidden file that readers ignore.
``task`` is matched against the contexts of all the logs, as locally, once every task is
in; an experiment whose own logs resolved it otherwise (a context spelt in several ways
across experiments) is run again with the common one, into the same part. A task whose
worker dies is run again by the scheduler: it writes the same staged name, which
:func:`os.replace` puts in place of any earlier attempt's, so no part is ever there
twice. Once every experiment is in, the client puts the parts in place, removes repeats
across them and applies ``mode`` to the parts that were there before
(:func:`robomem.io.store.finish_split_write`). The episodes read back are those of the
local run, in the same order (parts sort by the experiments' order), and the report is
the same. The workers must see the files at the paths the client names (a shared
filesystem); relative paths are taken from the client's working folder. If the job
fails, what it staged is removed (and a store it created): readers never saw any of it.
"""

from __future__ import annotations

import hashlib
import shutil
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from robomem._skips import SkipCounter, check_on_error, describe_skips
from robomem.errors import StoreError, UsageError
from robomem.io.experiments import LOOSE, Experiment, find_experiments
from robomem.io.store import Written

if TYPE_CHECKING:
    from distributed import Client

    from robomem.io.knowrob import TaskLog
    from robomem.io.sightings import SightingLog
    from robomem.model import Task, Trajectory
    from robomem.timespan import TimeSpec

__all__ = [
    "ExperimentReport",
    "IngestReport",
    "NothingToWriteError",
    "ingest",
    "resolve_context",
    "resolve_task_context",
]

WriteMode = Literal["append", "replace", "overwrite", "error"]
_MODES = ("append", "replace", "overwrite", "error")
_OUTCOMES = ("succeeded", "failed")


@dataclass(frozen=True)
class ExperimentReport:
    """What :func:`ingest` did with one experiment.

    Attributes
    ----------
    name : str
        The experiment (its folder as given, or ``"(files)"``).
    tasks : int
        Tasks chosen (or time windows cut).
    extracted : int
        Trajectories extracted from them.
    notes : tuple of str
        What to tell the user about it (a window clipped to the data).
    """

    name: str
    tasks: int
    extracted: int
    notes: tuple[str, ...] = ()

    @property
    def skipped(self) -> int:
        """Tasks chosen but not extracted (counted by reason in
        :attr:`IngestReport.skipped`)."""
        return self.tasks - self.extracted


@dataclass(frozen=True)
class IngestReport:
    """The outcome of :func:`ingest`.

    Attributes
    ----------
    experiments : tuple of ExperimentReport
        One an experiment, in order.
    written : robomem.io.store.Written
        The store's new parts, and the episodes stored, skipped (already stored, given
        twice) and replaced.
    skipped : dict of str to (int, str)
        Records and tasks skipped while reading and extracting (``on_error="skip"``):
        reason → (count, first location).
    unplaced : dict of str to (int, str)
        Objects seen whose pose the motion logs cannot place: reason → (count, first
        task id); those trajectories have no object.
    incomplete : dict of str to (int, str)
        What the task logs leave out and was read as unknown (a failure without a
        class, a task that never ended: :mod:`robomem.io.knowrob`), kind → (count,
        first file and location); empty with ``strict=True``.
    context : str or None
        The taskContext chosen by, as the logs spell it.
    notes : tuple of str
        What to tell the user (the context matched ignoring case).
    """

    experiments: tuple[ExperimentReport, ...]
    written: Written
    skipped: dict[str, tuple[int, str]] = field(default_factory=dict)
    unplaced: dict[str, tuple[int, str]] = field(default_factory=dict)
    context: str | None = None
    notes: tuple[str, ...] = ()
    incomplete: dict[str, tuple[int, str]] = field(default_factory=dict)


class NothingToWriteError(UsageError):
    """No trajectory to write: no task matched, or none could be extracted. Nothing was
    written; :attr:`experiments` says what each experiment gave."""

    def __init__(self, message: str, experiments: Sequence[ExperimentReport]) -> None:
        super().__init__(message)
        self.experiments = tuple(experiments)


# ------------------------------------------------------------------ the work


@dataclass
class _Logs:
    """An experiment's task logs, read."""

    logs: list[tuple[Path, TaskLog, SightingLog]]

    def contexts(self) -> tuple[Counter[str], int]:
        tasks = [t for _, log, _ in self.logs for t in log.tasks]
        return Counter(t.context for t in tasks if t.context is not None), len(tasks)


@dataclass(frozen=True)
class _Job:
    """What every experiment is extracted with."""

    frame: str
    reference: str
    context: str | None  # the taskContext to select by (as given, until resolved)
    resolved: bool  # context is the one of all the logs (else: resolve per experiment)
    type: str | None
    outcome: str | None
    windows: tuple[tuple[str, TimeSpec, TimeSpec], ...]
    window_context: str | None
    lookback: float
    rate: float | None
    on_error: str
    strict: bool  # what a task log leaves out is a bad record (else read as unknown)
    base: Path  # the client's working folder: relative paths are taken from it
    options: dict[str, str]

    def option(self, name: str) -> str:
        """How messages name the parameter ``name``."""
        return self.options.get(name, name)


@dataclass
class _Extracted:
    """An experiment extracted: its report row, trajectories and counts."""

    report: ExperimentReport
    trajectories: list[Trajectory]
    skipped: dict[str, tuple[int, str]]
    unplaced: dict[str, tuple[int, str]]
    incomplete: dict[str, tuple[int, str]]


def _here(path: Path, base: Path) -> Path:
    """``path`` to open in this process: as given when this process works in ``base``
    (then messages name it as the user did), else taken from ``base``."""
    if path.is_absolute() or Path.cwd() == base:
        return path
    return base / path


def _read_logs(exp: Experiment, job: _Job) -> _Logs:
    from robomem.io.knowrob import read_tasks
    from robomem.io.sightings import read_sightings

    read = []
    for path in exp.task_logs:
        here = _here(path, job.base)
        tasks = read_tasks(here, on_error=job.on_error, strict=job.strict)
        read.append((path, tasks, read_sightings(here, on_error=job.on_error)))
    return _Logs(read)


def _seconds_text(t: float) -> str:
    return f"{t:.6f}".rstrip("0").rstrip(".")


def _window_tasks(
    windows: Sequence[tuple[float, float]],
    context: str | None,
    motion_logs: Sequence[Path],
    base: Path,
) -> list[Task]:
    """Tasks for time windows of motion logs: of an unknown outcome (nothing says how they
    ended), with ids unique per source and the same at every ingest:
    ``<first log's stem>-<hash of the logs' resolved paths>@<start>-<end>``."""
    from robomem.model import Outcome, Task

    stem = motion_logs[0].name.split(".")[0] or motion_logs[0].name
    where = "\n".join(str((base / p).resolve()) for p in motion_logs)
    digest = hashlib.sha256(where.encode("utf-8")).hexdigest()[:8]
    return [
        Task(
            id=f"{stem}-{digest}@{_seconds_text(a)}-{_seconds_text(b)}",
            type="TimeWindow",
            context=context,
            start=a,
            end=b,
            outcome=Outcome.unknown(),
        )
        for a, b in windows
    ]


def _extract(exp: Experiment, read: _Logs, job: _Job) -> _Extracted:
    """One experiment, its logs read: choose its tasks, read its motion logs, cut out and
    place the trajectories (the same in-process and on a worker)."""
    from robomem.extract import attach_objects, extract_trajectories
    from robomem.io.motion import load_buffer
    from robomem.timespan import resolve_window

    skipped, incomplete = SkipCounter(), SkipCounter()
    chosen: list[Task] = []
    seen: list[tuple[SightingLog, dict[str, Task]]] = []
    for path, log, sightings in read.logs:
        skipped.merge(log.skipped)
        for kind, (count, where) in log.incomplete.items():
            incomplete.add(kind, f"{path}, {where}", count)
        chosen += log.select(type=job.type, context=job.context, outcome=job.outcome)
        skipped.merge(sightings.skipped)
        seen.append((sightings, log.by_id()))
    if not job.windows and not chosen:  # nothing to cut: the motion logs need not be read
        report = ExperimentReport(exp.name, 0, 0)
        return _Extracted(report, [], skipped.as_dict(), {}, incomplete.as_dict())
    motion_logs = [_here(p, job.base) for p in exp.motion_logs]
    buffer, motion_skips = load_buffer(motion_logs, on_error=job.on_error)
    skipped.merge(motion_skips.as_dict())
    notes: list[str] = []
    if job.windows:
        cut = []
        files = ", ".join(str(path) for path in exp.motion_logs)
        named = files if exp.name == LOOSE else exp.name
        for text, a, b in job.windows:
            label = f"{named}: {job.option('window')} {text}"
            win = resolve_window(buffer, job.frame, job.reference, a, b, label=label)
            if win.clipped:
                notes.append(win.describe_clipping())
            cut.append((win.start, win.end))
        chosen = _window_tasks(cut, job.window_context, exp.motion_logs, job.base)
    result = extract_trajectories(
        chosen,
        buffer,
        frame=job.frame,
        reference=job.reference,
        lookback=job.lookback,
        rate=job.rate,
        sources=[str(p) for p in exp.motion_logs],
        on_error=job.on_error,
    )
    skipped.merge(result.skipped)
    placed, unplaced = attach_objects(result.trajectories, seen, buffer, lookback=job.lookback)
    report = ExperimentReport(exp.name, len(chosen), len(result.trajectories), tuple(notes))
    return _Extracted(report, placed, skipped.as_dict(), unplaced, incomplete.as_dict())


def _context_here(wanted: str | None, contexts: Counter[str]) -> str | None:
    """The taskContext one experiment's logs resolve ``wanted`` to, as
    :func:`resolve_context` does for all of them (``wanted`` itself when none or several
    of its contexts match it ignoring case: then it selects nothing here)."""
    if wanted is None or wanted in contexts:
        return wanted
    folded = [c for c in contexts if c.casefold() == wanted.casefold()]
    return folded[0] if len(folded) == 1 else wanted


@dataclass
class _Sent:
    """What a worker sends back for one experiment: all but its trajectories."""

    extracted: _Extracted
    written: Any  # write_named_part's answer
    context: str | None  # the taskContext it selected by
    contexts: Counter[str]
    tasks: int


def _ingest_one(
    exp: Experiment, job: _Job, store: Path, name: str, exclude: frozenset[Any]
) -> _Sent:
    """One experiment on a worker: its logs read, its taskContext resolved from them
    (unless the job's is), extracted, and staged as its own part."""
    from robomem.io.store import write_named_part

    read = _read_logs(exp, job)
    contexts, count = read.contexts()
    context = job.context if job.resolved else _context_here(job.context, contexts)
    done = _extract(exp, read, replace(job, context=context))
    written = write_named_part(_here(store, job.base), done.trajectories, name, exclude=exclude)
    done.trajectories = []  # written: not sent back
    return _Sent(done, written, context, contexts, count)


# ------------------------------------------------------------------------- public


def resolve_context(
    option: str, wanted: str | None, contexts: Counter[str]
) -> tuple[str | None, str | None]:
    """The taskContext to select by among the logs' ``contexts`` (context → tasks):
    ``wanted`` as the logs spell it, else the one context that matches it ignoring case,
    with a note saying so (else None); UsageError naming the contexts there are when
    none, or several, match. ``option`` is how messages name the parameter.

    >>> from collections import Counter
    >>> resolve_context("--task", "grasp", Counter({"GRASP": 8, "NAVIGATE": 8}))
    ('GRASP', '--task grasp: using the context GRASP (the logs spell it so)')
    """
    if wanted is None:
        return None, None
    if wanted in contexts:
        return wanted, None
    folded = sorted(c for c in contexts if c.casefold() == wanted.casefold())
    if len(folded) == 1:
        return folded[0], f"{option} {wanted}: using the context {folded[0]} (the logs spell it so)"
    if folded:
        raise UsageError(
            f"{option} {wanted!r} matches {len(folded)} contexts ignoring case "
            f"({', '.join(folded)}): give one as the logs spell it"
        )
    known = ", ".join(f"{c} ({n})" for c, n in sorted(contexts.items())) or "none"
    raise UsageError(
        f"{option} {wanted!r}: no task of that context in the task logs; "
        f"their contexts (tasks): {known}"
    )


def resolve_task_context(
    option: str,
    wanted: str | None,
    tasks: Sequence[Task],
    *,
    on_note: Callable[[str], None] | None = None,
) -> str | None:
    """The taskContext to select ``tasks`` by: ``wanted`` as the logs spell it, else the one
    context that matches it ignoring case (said to ``on_note``); UsageError naming the
    contexts there are when none, or several, match (:func:`resolve_context`)."""
    contexts = Counter(t.context for t in tasks if t.context is not None)
    context, said = resolve_context(option, wanted, contexts)
    if said is not None and on_note is not None:
        on_note(said)
    return context


def ingest(
    sources: Sequence[str | Path],
    *,
    frame: str,
    reference: str,
    output: str | Path,
    task: str | None = None,
    type: str | None = None,
    outcome: Literal["succeeded", "failed"] | None = None,
    windows: Sequence[str] = (),
    lookback: float = 1.0,
    rate: float | None = None,
    mode: WriteMode = "append",
    on_error: Literal["raise", "skip"] = "raise",
    strict: bool = False,
    client: Client | None = None,
    on_experiment: Callable[[ExperimentReport, int, int], None] | None = None,
    on_note: Callable[[str], None] | None = None,
    option_names: Mapping[str, str] | None = None,
) -> IngestReport:
    """Extract the trajectory of ``frame`` in ``reference`` for each chosen task of the
    experiments in ``sources`` into the episode store ``output`` (module docstring).

    Parameters
    ----------
    sources : sequence of path-like
        Experiment folders (task logs and motion logs), or files: task logs with the
        motion logs they go with, or motion logs alone with ``windows``
        (:func:`robomem.io.experiments.find_experiments`).
    frame, reference : str
        The moving frame, and the frame to express it in.
    output : path-like
        The episode store folder (created when missing).
    task : str, optional
        Only tasks of this taskContext (matched ignoring case when the logs spell it
        otherwise, which is noted); with ``windows``, the context given to the windows'
        episodes.
    type : str, optional
        Only tasks of this ``rdf:type``.
    outcome : {"succeeded", "failed"}, optional
        Only tasks of this outcome.
    windows : sequence of str
        ``"START:END"`` seconds (:func:`robomem.timespan.parse_window`), for motion logs
        without a task log: each window of each experiment becomes an episode.
    lookback, rate
        As in :func:`robomem.extract.extract_trajectories`.
    mode : {"append", "replace", "overwrite", "error"}
        As in :func:`robomem.io.store.write_episodes`.
    on_error : {"raise", "skip"}
        Stop at a bad record, or skip and count it (:attr:`IngestReport.skipped`).
    strict : bool
        Treat what a task log leaves out (a failure without a class, a task without a
        type or an end) as a bad record, instead of reading it as unknown and counting
        it in :attr:`IngestReport.incomplete` (:mod:`robomem.io.knowrob`).
    client : distributed.Client, optional
        Run on this Dask cluster (module docstring); None: in this process.
    on_experiment : callable, optional
        Called as ``on_experiment(report, done, total)`` as each experiment is
        extracted (a progress bar).
    on_note : callable, optional
        Called with each note as it arises (else they are only in the report).
    option_names : mapping of str to str, optional
        How messages name a parameter (the CLI's: ``{"task": "--task", …}``); by
        default by its name here.

    Returns
    -------
    IngestReport

    Raises
    ------
    UsageError
        Bad arguments, a task log with ``windows`` or an experiment with neither, or
        nothing to write (no task matches, or none could be extracted; the report's
        reasons are in the message). Nothing is written.
    RobomemError
        What the readers and the extraction raise (a bad record with
        ``on_error="raise"``, frames not in one tree). Nothing is written.
    """
    from robomem.timespan import parse_window

    check_on_error(on_error)
    if mode not in _MODES:
        raise UsageError(f"mode must be one of {', '.join(map(repr, _MODES))}, got {mode!r}")
    if outcome is not None and outcome not in _OUTCOMES:
        raise UsageError(f"outcome must be 'succeeded', 'failed' or None, not {outcome!r}")
    options = dict(option_names or {})

    def option(name: str) -> str:
        return options.get(name, name)

    parsed = tuple((text, *parse_window(text)) for text in windows)
    if parsed and outcome is not None:
        raise UsageError(
            f"{option('outcome')} selects tasks of a task log by outcome; episodes cut by "
            f"{option('window')} have an unknown outcome"
        )
    experiments = find_experiments([Path(s) for s in sources])
    for exp in experiments:
        if exp.task_logs and parsed:
            raise UsageError(
                f"{exp.name}: has a task log; {option('window')} is for motion logs without one"
            )
        if not exp.task_logs and not parsed:
            raise UsageError(
                f"{exp.name}: no task log (*.owl); give {option('window')} START:END to cut "
                "the motion log into episodes"
            )
    base = Path.cwd()
    notes: list[str] = []

    def note(text: str) -> None:
        notes.append(text)
        if on_note is not None:
            on_note(text)

    def resolve(job: _Job, contexts: Counter[str]) -> _Job:
        """The job with its taskContext resolved from the logs' ``contexts``."""
        if job.resolved:
            return job
        context, said = resolve_context(option("task"), job.context, contexts)
        if said is not None:
            note(said)
        return replace(job, context=context, resolved=True)

    job = _Job(
        frame=frame,
        reference=reference,
        context=None if parsed else task,
        resolved=bool(parsed) or task is None,
        type=type,
        outcome=outcome,
        windows=parsed,
        window_context=task if parsed else None,
        lookback=lookback,
        rate=rate,
        on_error=on_error,
        strict=strict,
        base=base,
        options=options,
    )
    store = Path(output)
    if client is None:
        return _ingest_here(experiments, store, mode, job, resolve, on_experiment, notes)
    return _ingest_on(client, experiments, store, mode, job, resolve, on_experiment, notes)


def _nothing_to_write(
    store: Path,
    job: _Job,
    contexts: tuple[Counter[str], int],
    rows: Sequence[ExperimentReport],
    skipped: SkipCounter,
) -> NothingToWriteError:
    chosen = sum(r.tasks for r in rows)
    if chosen == 0:
        wanted = " ".join(
            f"{job.option(name)} {value}"
            for name, value in (("task", job.context), ("type", job.type), ("outcome", job.outcome))
            if value is not None
        )
        why = f"none of the {contexts[1]} tasks of the task logs matches {wanted}"
    else:
        why = f"none of the {chosen} tasks chosen could be extracted"
        if skipped:
            why += f" ({describe_skips(skipped.as_dict())})"
    return NothingToWriteError(f"nothing to write to {store}: {why}", rows)


def _merge(results: Iterable[_Extracted]) -> tuple[SkipCounter, SkipCounter, SkipCounter]:
    skipped, unplaced, incomplete = SkipCounter(), SkipCounter(), SkipCounter()
    for done in results:
        skipped.merge(done.skipped)
        unplaced.merge(done.unplaced)
        incomplete.merge(done.incomplete)
    return skipped, unplaced, incomplete


def _ingest_here(
    experiments: list[Experiment],
    store: Path,
    mode: WriteMode,
    job: _Job,
    resolve: Callable[[_Job, Counter[str]], _Job],
    on_experiment: Callable[[ExperimentReport, int, int], None] | None,
    notes: list[str],
) -> IngestReport:
    from robomem.io.store import write_episodes

    logs = [_read_logs(exp, job) for exp in experiments]
    contexts: Counter[str] = Counter()
    count = 0
    for read in logs:
        found, n = read.contexts()
        contexts.update(found)
        count += n
    job = resolve(job, contexts)
    results = []
    for k, (exp, read) in enumerate(zip(experiments, logs, strict=True), 1):
        done = _extract(exp, read, job)
        results.append(done)
        if on_experiment is not None:
            on_experiment(done.report, k, len(experiments))
    skipped, unplaced, incomplete = _merge(results)
    rows = [done.report for done in results]
    trajectories = [t for done in results for t in done.trajectories]
    if not trajectories:
        raise _nothing_to_write(store, job, (contexts, count), rows, skipped)
    written = write_episodes(store, trajectories, mode=mode)
    return IngestReport(
        tuple(rows),
        written,
        skipped.as_dict(),
        unplaced.as_dict(),
        job.context,
        tuple(notes),
        incomplete.as_dict(),
    )


def _ingest_on(
    client: Client,
    experiments: list[Experiment],
    store: Path,
    mode: WriteMode,
    job: _Job,
    resolve: Callable[[_Job, Counter[str]], _Job],
    on_experiment: Callable[[ExperimentReport, int, int], None] | None,
    notes: list[str],
) -> IngestReport:
    """:func:`ingest` on Dask: one task an experiment (module docstring). Each resolves
    the taskContext from its own logs; the few experiments where that differs from the
    resolution over all the logs (a context spelt in several ways) are run again with it,
    into the same part."""
    from distributed import as_completed

    from robomem.distributed import on_worker
    from robomem.io.store import (
        discard_split_write,
        finish_split_write,
        job_part_names,
        list_parts,
        stored_keys,
        writing,
    )

    cluster: Any = client  # distributed's API is untyped
    created = not store.exists()
    with writing(store):  # one writer at a time (robomem.io.store), to the end
        before = [p.name for p in list_parts(store)] if store.is_dir() and not created else []
        if mode == "error" and before:
            raise StoreError(f"{store} already holds {len(before)} part file(s) and mode='error'")
        names = job_part_names(store, len(experiments))
        futures: list[Any] = []
        finishing = False
        try:
            exclude = stored_keys(store) if mode == "append" and before else frozenset()
            [shared] = cluster.scatter([exclude], broadcast=True, hash=False)
            futures.append(shared)
            absolute = store if store.is_absolute() else job.base / store

            def run(k: int, with_job: _Job) -> Any:
                return cluster.submit(
                    on_worker,
                    _ingest_one,
                    experiments[k],
                    with_job,
                    absolute,
                    names[k],
                    shared,
                    pure=False,
                )

            tasks = {run(k, job): k for k in range(len(experiments))}
            futures += tasks
            sent: dict[int, _Sent] = {}
            for done, future in enumerate(as_completed(tasks), 1):  # type: ignore[no-untyped-call]
                k = tasks[future]
                sent[k] = future.result()
                if on_experiment is not None:
                    on_experiment(sent[k].extracted.report, done, len(tasks))
            contexts: Counter[str] = Counter()
            for one in sent.values():
                contexts.update(one.contexts)
            resolved = resolve(job, contexts)
            again = [
                k
                for k, one in sent.items()
                if one.context != resolved.context
                and (one.context in one.contexts or resolved.context in one.contexts)
            ]
            reruns = [run(k, resolved) for k in again]
            futures += reruns
            sent.update(zip(again, cluster.gather(reruns), strict=True))
            results = [sent[k] for k in range(len(experiments))]
            extracted = [one.extracted for one in results]
            skipped, unplaced, incomplete = _merge(extracted)
            rows = [done.report for done in extracted]
            if not any(row.extracted for row in rows):
                count = sum(one.tasks for one in results)
                raise _nothing_to_write(store, resolved, (contexts, count), rows, skipped)
            finishing = True  # from here a failure leaves both copies, never neither
            total = finish_split_write(
                store, names, [one.written for one in results], before=before, mode=mode
            )
        except BaseException:
            if finishing:
                raise
            discard_split_write(store, names)  # what this job staged: readers never saw it
            if created and store.is_dir():
                shutil.rmtree(store, ignore_errors=True)
            raise
        finally:
            cluster.cancel(futures)
    return IngestReport(
        tuple(rows),
        total,
        skipped.as_dict(),
        unplaced.as_dict(),
        resolved.context,
        tuple(notes),
        incomplete.as_dict(),
    )
