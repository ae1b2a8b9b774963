"""generate_experiment: a sample experiment planned, logged and written with its truth."""

from __future__ import annotations

import bisect
import math
import os
import random
from pathlib import Path

from robomem.errors import UsageError
from robomem.io.writers import TASK_LOG
from robomem.samples.logs import _gzip, _owl_text, _tf_lines
from robomem.samples.pr2 import _wrist_truth
from robomem.samples.tasktree import _Failure, _Node, _plan
from robomem.samples.truth import (
    _FILES,
    EPOCH_MS,
    FAILURE_CLASS,
    TICK_MS,
    SampleTask,
    SampleTruth,
    WristSamples,
)


def _outcome(node: _Node, failures: list[_Failure]) -> tuple[bool, tuple[str, ...]]:
    inside = {id(n) for n in node.walk()}
    seen = [f for f in failures if id(f.raiser) in inside]
    succeeded = all(f.catcher is not None and id(f.catcher) in inside for f in seen)
    return succeeded, tuple(dict.fromkeys(FAILURE_CLASS for _ in seen))


def _sample_tasks(top: _Node, failures: list[_Failure], start_ms: int) -> list[SampleTask]:
    epoch = start_ms / 1000.0
    tasks = []
    for node in top.walk():
        t0, t1 = node.span()
        succeeded, seen = _outcome(node, failures)
        tasks.append(
            SampleTask(
                id=node.id,
                type=node.type,
                context=node.context,
                start=math.floor(epoch + t0),
                end=math.ceil(epoch + t1),
                succeeded=succeeded,
                failures=seen,
                approach=node.approach,
                parent=node.parent.id if node.parent is not None else None,
                subtasks=tuple(child.id for child in node.children),
                objects=tuple(node.objects),
                motion_start_ms=start_ms + round(t0 * 1000.0),
                motion_end_ms=start_ms + round(t1 * 1000.0),
            )
        )
    return tasks


def generate_experiment(
    out_dir: str | os.PathLike[str], *, n_grasps: int = 6, seed: int = 0
) -> SampleTruth:
    """Write a sample experiment (task log, motion log, truth) into ``out_dir``.

    Parameters
    ----------
    out_dir : str or path
        The experiment folder; created if missing. ``task_log.owl``, ``tf.json.gz``
        and ``truth.json`` in it are overwritten.
    n_grasps : int, default 6
        How many GRASP tasks. Approach families are dealt out evenly; with two or more
        grasps at least one fails unrecovered, with three or more at least one more
        fails and is recovered.
    seed : int, default 0
        The same seed gives byte-identical files.

    Returns
    -------
    SampleTruth
        The tasks and the wrist's true poses, as written to ``truth.json``.

    Raises
    ------
    UsageError
        If ``n_grasps`` is not a positive integer or ``seed`` is not a non-negative one.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     truth = generate_experiment(folder, n_grasps=2, seed=1)
    >>> [task.context for task in truth.grasps]
    ['GRASP', 'GRASP']
    >>> sorted(task.succeeded for task in truth.grasps)
    [False, True]
    """
    if isinstance(n_grasps, bool) or not isinstance(n_grasps, int) or n_grasps < 1:
        raise UsageError(f"n_grasps must be a positive integer, got {n_grasps!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise UsageError(f"seed must be a non-negative integer, got {seed!r}")
    rng = random.Random(seed)  # noqa: S311 - reproducible across platforms, not secret
    planner, top = _plan(rng, n_grasps)
    start_ms = EPOCH_MS + int(rng.random() * 1000)
    end_ms = start_ms + TICK_MS * math.ceil(planner.t * 1000.0 / TICK_MS)
    lines, stamps = _tf_lines(rng, planner.timeline, start_ms, end_ms)
    tasks = _sample_tasks(top, planner.failures, start_ms)

    wrist: dict[str, WristSamples] = {}
    for task in tasks:
        if task.context == "GRASP":
            low = bisect.bisect_left(stamps, task.start * 1000)
            high = bisect.bisect_right(stamps, task.end * 1000)
            wrist[task.id] = _wrist_truth(planner.timeline, task.id, stamps[low:high], start_ms)

    truth = SampleTruth(
        seed=seed,
        n_grasps=n_grasps,
        start_ms=start_ms,
        end_ms=stamps[-1],
        tasks=tuple(tasks),
        wrist=wrist,
        files=_FILES,
    )
    folder = Path(out_dir)
    folder.mkdir(parents=True, exist_ok=True)
    owl = _owl_text(top, planner.designators, planner.failures, start_ms)
    (folder / TASK_LOG).write_bytes(owl.encode("utf-8"))
    (folder / "tf.json.gz").write_bytes(_gzip(("\n".join(lines) + "\n").encode("utf-8")))
    (folder / "truth.json").write_bytes(truth.to_json().encode("utf-8"))
    return truth
