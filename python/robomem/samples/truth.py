"""What a sample experiment holds: the generated tasks and wrist poses, and the constants."""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from robomem.errors import UsageError
from robomem.io.writers import TASK_LOG

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: The approach families a GRASP draws from, in the order they are cycled through.
APPROACH_FAMILIES: tuple[str, ...] = ("front", "side", "top")
#: The frame whose motion the truth records.
WRIST_FRAME = "r_wrist_roll_link"
#: The frame the truth expresses it in.
REFERENCE_FRAME = "base_link"

EPOCH_MS = 1_396_512_400_000
"""Unix milliseconds of the first stamp (April 2014, as the seed's PR2 logs)."""
TICK_MS = 20
DUMP_EVERY_MS = 1000
HOST = "pr2"
_FILES = (TASK_LOG, "tf.json.gz", "truth.json")
FAILURE_CLASS = "ManipulationPoseUnreachable"
FAILURE_LABEL = "CRAM-PLAN-FAILURES:MANIPULATION-POSE-UNREACHABLE"


@dataclass(frozen=True, slots=True)
class SampleTask:
    """One generated task, as the task log states it.

    Attributes
    ----------
    id : str
        The individual's local name, e.g. ``CRAMAction_k3Jd9aQx``.
    type : str
        Its ``rdf:type`` local name (``CRAMAction``, ``ArmMovement`` …).
    context : str
        Its ``taskContext`` (``GRASP``, ``PUTDOWN``, ``VOLUNTARY-BODY-MOVEMENT-ARMS`` …).
    start, end : int
        Whole unix seconds: the motion's start floored and its end ceiled.
    succeeded : bool
        False when a failure was raised inside the task and not caught inside it.
    failures : tuple of str
        Failure classes raised inside the task (caught or not), without repeats.
    approach : str or None
        The approach family of a GRASP, else None.
    parent : str or None
        Id of the task listing this one as a ``subAction``.
    subtasks : tuple of str
        Ids of the ``subAction`` children, in log order.
    objects : tuple of str
        ``objectActedOn`` designator ids.
    motion_start_ms, motion_end_ms : int
        The exact span of the motion (or the instant of the failure) behind the task.
    """

    id: str
    type: str
    context: str
    start: int
    end: int
    succeeded: bool
    failures: tuple[str, ...]
    approach: str | None
    parent: str | None
    subtasks: tuple[str, ...]
    objects: tuple[str, ...]
    motion_start_ms: int
    motion_end_ms: int

    def to_dict(self) -> dict[str, Any]:
        """The task as JSON-compatible values."""
        return {
            "id": self.id,
            "type": self.type,
            "context": self.context,
            "start": self.start,
            "end": self.end,
            "outcome": "succeeded" if self.succeeded else "failed",
            "failures": list(self.failures),
            "approach": self.approach,
            "parent": self.parent,
            "subtasks": list(self.subtasks),
            "objects": list(self.objects),
            "motion_start_ms": self.motion_start_ms,
            "motion_end_ms": self.motion_end_ms,
        }


@dataclass(frozen=True, eq=False)
class WristSamples:
    """The true pose of :data:`WRIST_FRAME` in :data:`REFERENCE_FRAME` during one GRASP.

    Attributes
    ----------
    task_id : str
        The GRASP task.
    stamps_ms : ndarray of shape (n_points,)
        The /tf stamps (unix milliseconds) within the task's window, increasing.
    positions : ndarray of shape (n_points, 3)
        Metres.
    orientations : ndarray of shape (n_points, 4)
        Unit quaternions ``(x, y, z, w)`` with ``w >= 0``.
    """

    task_id: str
    stamps_ms: IntArray
    positions: FloatArray
    orientations: FloatArray

    def __len__(self) -> int:
        return int(self.stamps_ms.shape[0])


@dataclass(frozen=True, eq=False)
class SampleTruth:
    """What :func:`generate_experiment` generated.

    Attributes
    ----------
    seed, n_grasps : int
        The parameters.
    start_ms, end_ms : int
        The first and last /tf stamps.
    tasks : tuple of SampleTask
        Every task, parents before children (the top-level task first).
    wrist : mapping of str to WristSamples
        For each GRASP id, the wrist's true pose at every /tf stamp in its window.
    files : tuple of str
        The file names written, e.g. ``("task_log.owl", "tf.json.gz", "truth.json")``.
    """

    seed: int
    n_grasps: int
    start_ms: int
    end_ms: int
    tasks: tuple[SampleTask, ...]
    wrist: Mapping[str, WristSamples] = field(default_factory=dict)
    files: tuple[str, ...] = ()

    @property
    def grasps(self) -> tuple[SampleTask, ...]:
        """The GRASP tasks, in time order."""
        return tuple(task for task in self.tasks if task.context == "GRASP")

    def task(self, task_id: str) -> SampleTask:
        """The task with this id.

        Raises
        ------
        UsageError
            If there is no such task.
        """
        for task in self.tasks:
            if task.id == task_id:
                return task
        raise UsageError(f"no generated task has the id {task_id!r}")

    def to_json(self) -> str:
        """The truth as compact JSON (``truth.json``), floats written exactly."""
        body: dict[str, Any] = {
            "format": "robomem-sample-truth/1",
            "seed": self.seed,
            "n_grasps": self.n_grasps,
            "start_ms": self.start_ms,
            "end_ms": self.end_ms,
            "wrist_frame": WRIST_FRAME,
            "reference_frame": REFERENCE_FRAME,
            "tasks": [task.to_dict() for task in self.tasks],
            "wrist": {
                task_id: {
                    "stamps_ms": samples.stamps_ms.tolist(),
                    "positions": samples.positions.tolist(),
                    "orientations": samples.orientations.tolist(),
                }
                for task_id, samples in self.wrist.items()
            },
        }
        lines = ["{"]
        items = list(body.items())
        for position, (key, value) in enumerate(items):
            comma = "," if position < len(items) - 1 else ""
            lines.append(f"{json.dumps(key)}:{json.dumps(value, separators=(',', ':'))}{comma}")
        lines.append("}")
        return "\n".join(lines) + "\n"

    @classmethod
    def from_json(cls, text: str) -> SampleTruth:
        """Read back what :meth:`to_json` wrote.

        Raises
        ------
        UsageError
            If ``text`` is not a sample truth.
        """
        try:
            body = json.loads(text)
            if body.get("format") != "robomem-sample-truth/1":
                raise UsageError("not a robomem sample truth (no 'format' of version 1)")
            tasks = tuple(
                SampleTask(
                    id=item["id"],
                    type=item["type"],
                    context=item["context"],
                    start=item["start"],
                    end=item["end"],
                    succeeded=item["outcome"] == "succeeded",
                    failures=tuple(item["failures"]),
                    approach=item["approach"],
                    parent=item["parent"],
                    subtasks=tuple(item["subtasks"]),
                    objects=tuple(item["objects"]),
                    motion_start_ms=item["motion_start_ms"],
                    motion_end_ms=item["motion_end_ms"],
                )
                for item in body["tasks"]
            )
            wrist = {
                task_id: WristSamples(
                    task_id=task_id,
                    stamps_ms=np.array(item["stamps_ms"], dtype=np.int64).reshape(-1),
                    positions=np.array(item["positions"], dtype=np.float64).reshape(-1, 3),
                    orientations=np.array(item["orientations"], dtype=np.float64).reshape(-1, 4),
                )
                for task_id, item in body["wrist"].items()
            }
            return cls(
                seed=body["seed"],
                n_grasps=body["n_grasps"],
                start_ms=body["start_ms"],
                end_ms=body["end_ms"],
                tasks=tasks,
                wrist=wrist,
                files=_FILES,
            )
        except (ValueError, KeyError, TypeError, AttributeError) as error:
            if isinstance(error, UsageError):
                raise
            raise UsageError(f"not a robomem sample truth: {error}") from error
