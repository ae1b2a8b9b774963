"""Generate sample experiments: a PR2-like robot grasping objects and putting them down.

An experiment is a folder laid out as the CRAM/KnowRob logs of the seed kept them:

``task_log.owl``
    The task log (not named ``cram_log.owl``, so that it is never taken for a recorded
    one), in the vocabulary and layout of CRAM's OWL exporter: one
    ``CRAMAction`` ``ANONYMOUS-TOP-LEVEL`` holding, in order, ``BaseMovement``
    (``REPLACEABLE-FUNCTION-NAVIGATE``) tasks, ``GRASP`` tasks and, after each grasp
    that held, a ``PUTDOWN`` task. A GRASP is a ``WithFailureHandling`` over three
    ``ArmMovement`` steps (approach, grasp, lift), each carried out by a
    ``PerformOnProcessModule``. Start times are floored and end times ceiled to whole
    unix seconds around the motion, as CRAM's timepoints are.
``tf.json.gz``
    The motion log, as CRAM's mongodb logger exported it (one mongoexport JSON
    document per line, frame names with the leading ``/`` of old tf).
``truth.json``
    What was generated: every task with its window and outcome, the approach family of
    each GRASP, and the pose of ``r_wrist_roll_link`` in ``base_link`` at every /tf stamp
    within each GRASP window, computed by forward kinematics straight from the joint
    angles (products of 4x4 homogeneous matrices), independently of any quaternion.

The robot is a kinematic tree with PR2 frame names and rough PR2 joint offsets: the
base (``odom_combined → base_footprint``, planar x, y, yaw), the prismatic torso, the
seven-joint right arm, the head (pan, tilt) and the shoulder of the tucked left arm.
A joint moving a child frame by angle ``q`` about unit axis ``a`` from origin ``p`` gives
the transform ``T(parent ← child) = [[R(a, q), p], [0, 1]]``; its logged quaternion is
``(a sin(q/2), cos(q/2))``. The fixed links (``base_link``, ``r_upper_arm_link``,
``r_forearm_link``) are published once on ``/tf_static`` at the first stamp.

Motion: between tasks the base drives (minimum-jerk in x, y and yaw) to a spot in front
of a table and stands still for at least a second before and after each GRASP, so that
the whole rounded window of a GRASP sees a still base. During a GRASP the arm follows
minimum-jerk joint-space segments ``q(s) = q0 + (q1 - q0)(10 s³ - 15 s⁴ + 6 s⁵)`` from
its tucked pose through an approach configuration to a grasp configuration, then
lifts. The approach configuration comes from one of :data:`APPROACH_FAMILIES` (from the
front, from the side, from above), perturbed per task, so that the wrist paths form
clusters. Some grasps fail with ``ManipulationPoseUnreachable``: either recovered (the
first attempt stops short and is retried, and a ``WithFailureHandling`` catches the
failure) or not (the failure is raised inside the GRASP and nothing catches it, so the
GRASP fails and no PUTDOWN follows).

Logging follows CRAM's logger: the motion is sampled at 50 Hz; every tick at which some
frames moved gives one /tf document with the transforms of the frames that changed, and
once a second the tick's document instead holds every dynamic frame (the logger's
complete dump), so each stamp appears at most once per edge. Stamps are integer
milliseconds (``{"$date": ms}``); ``__recorded`` is the stamp plus a few milliseconds.

Everything is deterministic for a seed: randomness comes from :class:`random.Random`,
floats are computed with the :mod:`math` functions and written with ``repr``, the gzip
header has ``mtime=0``, and nothing reads the clock.
"""

from __future__ import annotations

import bisect
import gzip
import io
import json
import math
import os
import random
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from robomem.errors import UsageError
from robomem.io.writers import OWL_HEADER as _OWL_HEADER
from robomem.io.writers import TASK_LOG

__all__ = [
    "APPROACH_FAMILIES",
    "REFERENCE_FRAME",
    "WRIST_FRAME",
    "SampleTask",
    "SampleTruth",
    "WristSamples",
    "generate_experiment",
]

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

_AXES: dict[str, tuple[float, float, float]] = {
    "x": (1.0, 0.0, 0.0),
    "y": (0.0, 1.0, 0.0),
    "z": (0.0, 0.0, 1.0),
}


@dataclass(frozen=True, slots=True)
class _Joint:
    child: str
    parent: str
    origin: tuple[float, float, float]
    kind: str  # "planar", "fixed", "prismatic" or "revolute"
    axis: str = "z"
    group: str = ""
    index: int = 0


# Tree order: every parent comes before its children.
_JOINTS: tuple[_Joint, ...] = (
    _Joint("base_footprint", "odom_combined", (0.0, 0.0, 0.0), "planar", group="base"),
    _Joint("base_link", "base_footprint", (0.0, 0.0, 0.051), "fixed"),
    _Joint("torso_lift_link", "base_link", (-0.05, 0.0, 0.739675), "prismatic", "z", "arm", 0),
    _Joint("head_pan_link", "torso_lift_link", (-0.01707, 0.0, 0.38145), "revolute", "z", "head"),
    _Joint("head_tilt_link", "head_pan_link", (0.068, 0.0, 0.0), "revolute", "y", "head", 1),
    _Joint("l_shoulder_pan_link", "torso_lift_link", (0.0, 0.188, 0.0), "revolute", "z", "left"),
    _Joint(
        "l_shoulder_lift_link", "l_shoulder_pan_link", (0.1, 0.0, 0.0), "revolute", "y", "left", 1
    ),
    _Joint("r_shoulder_pan_link", "torso_lift_link", (0.0, -0.188, 0.0), "revolute", "z", "arm", 1),
    _Joint(
        "r_shoulder_lift_link", "r_shoulder_pan_link", (0.1, 0.0, 0.0), "revolute", "y", "arm", 2
    ),
    _Joint(
        "r_upper_arm_roll_link", "r_shoulder_lift_link", (0.0, 0.0, 0.0), "revolute", "x", "arm", 3
    ),
    _Joint("r_upper_arm_link", "r_upper_arm_roll_link", (0.0, 0.0, 0.0), "fixed"),
    _Joint("r_elbow_flex_link", "r_upper_arm_link", (0.4, 0.0, 0.0), "revolute", "y", "arm", 4),
    _Joint("r_forearm_roll_link", "r_elbow_flex_link", (0.0, 0.0, 0.0), "revolute", "x", "arm", 5),
    _Joint("r_forearm_link", "r_forearm_roll_link", (0.0, 0.0, 0.0), "fixed"),
    _Joint("r_wrist_flex_link", "r_forearm_link", (0.321, 0.0, 0.0), "revolute", "y", "arm", 6),
    _Joint("r_wrist_roll_link", "r_wrist_flex_link", (0.0, 0.0, 0.0), "revolute", "x", "arm", 7),
)
_BY_CHILD = {joint.child: joint for joint in _JOINTS}

# Arm configurations: torso lift (m), then the right arm's seven joints (rad): shoulder
# pan, shoulder lift, upper arm roll, elbow flex, forearm roll, wrist flex, wrist roll.
Config = tuple[float, ...]
_TUCKED: Config = (0.20, -0.0236, 1.1073, -1.5567, -2.1244, -1.4175, -1.8417, 0.2144)
_FAMILY_CONFIGS: dict[str, tuple[Config, Config]] = {
    # (approach, grasp), chosen so that the wrist (and the gripper's x axis) goes:
    # front: forward at table height, gripper level, from x 0.50 to 0.71;
    "front": (
        (0.25, 0.137, 0.987, 0.549, -1.658, -2.659, -0.758, 0.0),
        (0.25, -0.137, 0.548, -0.257, -0.631, 0.0, 0.0, 0.0),
    ),
    # side: sideways from the robot's right, gripper level, from y -0.58 to -0.34;
    "side": (
        (0.25, -0.619, 0.338, -0.747, -0.38, -0.748, -0.367, -0.131),
        (0.25, -0.372, 0.515, -0.655, -0.696, -1.29, 0.0, 0.28),
    ),
    # top: down from above, gripper pointing down, from z 1.08 to 0.93.
    "top": (
        (0.30, 0.277, -0.52, -3.9, -1.309, 0.749, -1.07, 0.0),
        (0.30, 0.042, -0.355, -3.34, -1.272, 0.3, -0.683, 0.0),
    ),
}
_PREPLACE: Config = (0.25, -0.333, 0.767, -0.254, -1.685, -2.922, -1.174, 0.0)
_PLACE: Config = (0.25, -0.232, 0.385, -0.69, -0.447, 0.0, 0.0, 0.0)
_LEFT_TUCKED: Config = (0.0616, 1.2488)
_HEAD_FORWARD: Config = (0.0, 0.3)

_ID_ALPHABET = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789"


# --------------------------------------------------------------------------- results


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


# --------------------------------------------------------------------------- motion


@dataclass(frozen=True, slots=True)
class _Segment:
    t0: float
    t1: float
    q0: Config
    q1: Config


class _Timeline:
    """Piecewise minimum-jerk motion of each joint group over relative seconds."""

    def __init__(self, initial: Mapping[str, Config]) -> None:
        self.initial = dict(initial)
        self.current = dict(initial)
        self.segments: dict[str, list[_Segment]] = {group: [] for group in initial}
        self._starts: dict[str, list[float]] = {group: [] for group in initial}

    def move(self, group: str, t0: float, duration: float, target: Config) -> float:
        segments = self.segments[group]
        if segments and t0 < segments[-1].t1:
            raise AssertionError(f"overlapping motions of {group}")  # a bug in the plan
        segments.append(_Segment(t0, t0 + duration, self.current[group], target))
        self._starts[group].append(t0)
        self.current[group] = target
        return t0 + duration

    def value(self, group: str, t: float) -> Config:
        position = bisect.bisect_right(self._starts[group], t) - 1
        if position < 0:
            return self.initial[group]
        segment = self.segments[group][position]
        if t >= segment.t1:
            return segment.q1
        s = (t - segment.t0) / (segment.t1 - segment.t0)
        blend = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
        return tuple(a + (b - a) * blend for a, b in zip(segment.q0, segment.q1, strict=True))

    def joints(self, t: float) -> dict[str, Config]:
        return {group: self.value(group, t) for group in self.current}


def _joint_value(joint: _Joint, state: Mapping[str, Config]) -> Config:
    if joint.kind == "planar":
        return state["base"]
    if joint.kind == "fixed":
        return ()
    return (state[joint.group][joint.index],)


def _transform(
    joint: _Joint, value: Config
) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    """Translation and quaternion (x, y, z, w) of ``joint.child`` in ``joint.parent``."""
    ox, oy, oz = joint.origin
    if joint.kind == "planar":
        x, y, yaw = value
        return (x, y, 0.0), (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))
    if joint.kind == "fixed":
        return (ox, oy, oz), (0.0, 0.0, 0.0, 1.0)
    if joint.kind == "prismatic":
        return (ox, oy, oz + value[0]), (0.0, 0.0, 0.0, 1.0)
    half = value[0] / 2.0
    sine = math.sin(half)
    ax, ay, az = _AXES[joint.axis]
    return (ox, oy, oz), (ax * sine, ay * sine, az * sine, math.cos(half))


# --------------------------------------------------------------------------- task tree


@dataclass(eq=False)
class _Failure:
    id: str
    raiser: _Node
    at: float
    catcher: _Node | None = None


@dataclass(eq=False)
class _Node:
    id: str
    type: str
    context: str
    t0: float | None = None
    t1: float | None = None
    children: list[_Node] = field(default_factory=list)
    parent: _Node | None = None
    objects: list[str] = field(default_factory=list)
    extra: list[tuple[str, str]] = field(default_factory=list)
    raised: list[_Failure] = field(default_factory=list)
    caught: list[_Failure] = field(default_factory=list)
    approach: str | None = None

    def add(self, child: _Node) -> _Node:
        child.parent = self
        self.children.append(child)
        return child

    def span(self) -> tuple[float, float]:
        spans = [child.span() for child in self.children]
        if self.t0 is not None and self.t1 is not None:
            spans.append((self.t0, self.t1))
        if not spans:
            raise AssertionError(f"{self.id} has no motion")  # a bug in the plan
        return min(s for s, _ in spans), max(e for _, e in spans)

    def walk(self) -> Iterator[_Node]:
        yield self
        for child in self.children:
            yield from child.walk()

    def post_order(self) -> Iterator[_Node]:
        for child in self.children:
            yield from child.post_order()
        yield self


class _Ids:
    def __init__(self, rng: random.Random) -> None:
        self._rng = rng
        self._seen: set[str] = set()

    def _token(self, length: int) -> str:
        while True:
            token = "".join(
                _ID_ALPHABET[int(self._rng.random() * len(_ID_ALPHABET))] for _ in range(length)
            )
            if token not in self._seen:
                self._seen.add(token)
                return token

    def task(self, kind: str) -> str:
        return f"{kind}_{self._token(8)}"

    def designator(self) -> str:
        return f"designator_{self._token(14)}"


def _uniform(rng: random.Random, low: float, high: float) -> float:
    return low + (high - low) * rng.random()


def _perturb(rng: random.Random, config: Config, offset: Config, spread: float) -> Config:
    return tuple(
        q + d + (_uniform(rng, -spread, spread) if i else 0.0)
        for i, (q, d) in enumerate(zip(config, offset, strict=True))
    )


def _offset(rng: random.Random, spread: float) -> Config:
    return (_uniform(rng, -0.02, 0.02), *(_uniform(rng, -spread, spread) for _ in range(7)))


def _blend(a: Config, b: Config, fraction: float) -> Config:
    return tuple(x + (y - x) * fraction for x, y in zip(a, b, strict=True))


class _Planner:
    """Builds the timeline and the task tree together, advancing a clock."""

    def __init__(self, rng: random.Random, ids: _Ids) -> None:
        self.rng = rng
        self.ids = ids
        self.timeline = _Timeline(
            {
                "base": (0.0, 0.0, 0.0),
                "arm": _TUCKED,
                "head": _HEAD_FORWARD,
                "left": _LEFT_TUCKED,
            }
        )
        self.designators: list[str] = []
        self.failures: list[_Failure] = []
        self.t = 0.0

    def designator(self) -> str:
        name = self.ids.designator()
        self.designators.append(name)
        return name

    def arm_movement(self, parent: _Node, target: Config, duration: float) -> _Node:
        """An ArmMovement performed on the process module, moving the arm to ``target``."""
        movement = parent.add(
            _Node(self.ids.task("ArmMovement"), "ArmMovement", "VOLUNTARY-BODY-MOVEMENT-ARMS")
        )
        movement.extra.append(("voluntaryMovementDetails", self.designator()))
        perform = movement.add(
            _Node(
                self.ids.task("PerformOnProcessModule"),
                "PerformOnProcessModule",
                "GOAL-PERFORM-ON-PROCESS-MODULE",
            )
        )
        t0 = self.t
        self.t = self.timeline.move("arm", t0, duration, target)
        perform.t0, perform.t1 = t0, self.t
        return perform

    def handling(self, parent: _Node) -> _Node:
        """A WithFailureHandling block under ``parent``."""
        kind = "WithFailureHandling"
        node = parent.add(_Node(self.ids.task(kind), kind, "WITH-FAILURE-HANDLING"))
        node.extra.append(("failureHandlingClauses", self.designator()))
        return node

    def fail(self, perform: _Node) -> _Failure:
        failure = _Failure(f"{perform.id}_failure_0", perform, self.t)
        perform.raised.append(failure)
        self.failures.append(failure)
        return failure

    def pause(self, low: float, high: float) -> None:
        self.t += _uniform(self.rng, low, high)

    def navigate(self, top: _Node, target: Config) -> None:
        node = top.add(
            _Node(self.ids.task("BaseMovement"), "BaseMovement", "REPLACEABLE-FUNCTION-NAVIGATE")
        )
        node.extra.append(("goalLocation", self.designator()))
        t0 = self.t
        self.timeline.move("head", t0, 0.8, _HEAD_FORWARD)
        self.t = self.timeline.move("base", t0, _uniform(self.rng, 4.5, 6.5), target)
        node.t0, node.t1 = t0, self.t
        # Stand still for over a second, so that no rounded task window sees the base move.
        self.pause(1.05, 1.6)

    def look(self, pan: float, tilt: float) -> None:
        self.timeline.move("head", self.t, _uniform(self.rng, 0.7, 1.0), (pan, tilt))

    def grasp(self, top: _Node, family: str, kind: str) -> tuple[_Node, str, bool]:
        rng = self.rng
        node = top.add(_Node(self.ids.task("CRAMAction"), "CRAMAction", "GRASP"))
        node.approach = family
        obj = self.designator()
        node.objects.append(obj)
        body = self.handling(node)
        approach_base, grasp_base = _FAMILY_CONFIGS[family]
        offset = _offset(rng, 0.06)
        approach = _perturb(rng, approach_base, offset, 0.02)
        grasp = _perturb(rng, grasp_base, offset, 0.02)

        self.look(_uniform(rng, -0.25, 0.05), _uniform(rng, 0.6, 0.8))
        self.arm_movement(body, approach, _uniform(rng, 2.4, 3.2))
        self.pause(0.2, 0.5)
        retry = self.handling(body)
        if kind in ("recovered", "unrecovered"):
            short = _blend(approach, grasp, _uniform(rng, 0.3, 0.45))
            attempt = self.arm_movement(retry, short, _uniform(rng, 0.7, 1.0))
            failure = self.fail(attempt)
            if kind == "unrecovered":
                return node, obj, False
            # The handler backs off to the approach pose and tries again.
            self.t = self.timeline.move("arm", self.t, _uniform(rng, 0.6, 0.8), approach)
            failure.catcher = retry
            retry.caught.append(failure)
            self.pause(0.2, 0.4)
        self.arm_movement(retry, grasp, _uniform(rng, 1.4, 1.9))
        self.pause(0.4, 0.7)  # the gripper closes
        lift = list(grasp)
        lift[2] -= 0.25
        lift[4] -= 0.10
        self.arm_movement(body, tuple(lift), _uniform(rng, 1.1, 1.4))
        return node, obj, True

    def putdown(self, top: _Node, obj: str) -> None:
        rng = self.rng
        node = top.add(_Node(self.ids.task("CRAMAction"), "CRAMAction", "PUTDOWN"))
        node.objects.append(obj)
        node.extra.append(("putdownLocation", self.designator()))
        body = self.handling(node)
        offset = _offset(rng, 0.05)
        self.look(_uniform(rng, -0.2, 0.2), _uniform(rng, 0.6, 0.8))
        self.arm_movement(body, _perturb(rng, _PREPLACE, offset, 0.02), _uniform(rng, 2.0, 2.6))
        self.pause(0.1, 0.3)
        self.arm_movement(body, _perturb(rng, _PLACE, offset, 0.02), _uniform(rng, 1.2, 1.6))
        self.pause(0.3, 0.6)  # the gripper opens
        self.arm_movement(body, _TUCKED, _uniform(rng, 2.0, 2.6))

    def park(self) -> None:
        """Tuck the arm after a failed grasp (not a logged task)."""
        self.pause(0.3, 0.6)
        self.t = self.timeline.move("arm", self.t, _uniform(self.rng, 1.8, 2.4), _TUCKED)
        self.pause(0.3, 0.6)


def _plan_kinds(rng: random.Random, n_grasps: int) -> list[tuple[str, str]]:
    families = [APPROACH_FAMILIES[i % len(APPROACH_FAMILIES)] for i in range(n_grasps)]
    rng.shuffle(families)
    n_unrecovered = max(1, round(n_grasps / 4)) if n_grasps >= 2 else 0
    n_recovered = max(1, round(n_grasps / 5)) if n_grasps >= 3 else 0
    kinds = (
        ["unrecovered"] * n_unrecovered
        + ["recovered"] * n_recovered
        + ["clean"] * (n_grasps - n_unrecovered - n_recovered)
    )
    rng.shuffle(kinds)
    return list(zip(families, kinds, strict=True))


def _plan(rng: random.Random, n_grasps: int) -> tuple[_Planner, _Node]:
    ids = _Ids(rng)
    planner = _Planner(rng, ids)
    top = _Node(ids.task("CRAMAction"), "CRAMAction", "ANONYMOUS-TOP-LEVEL")
    planner.t = _uniform(rng, 1.2, 1.8)
    for i, (family, kind) in enumerate(_plan_kinds(rng, n_grasps)):
        lane = -0.6 + 1.2 * ((i * 0.618034) % 1.0)
        spot = (
            _uniform(rng, 0.55, 0.70),
            lane + _uniform(rng, -0.05, 0.05),
            _uniform(rng, -0.1, 0.1),
        )
        planner.navigate(top, spot)
        _, obj, held = planner.grasp(top, family, kind)
        if not held:
            planner.pause(1.05, 1.4)
            planner.park()
            continue
        planner.pause(1.05, 1.4)
        place = (
            _uniform(rng, -0.70, -0.55),
            _uniform(rng, -0.5, 0.5),
            math.pi + _uniform(rng, -0.1, 0.1),
        )
        planner.navigate(top, place)
        planner.putdown(top, obj)
        planner.pause(1.05, 1.4)
    planner.pause(1.0, 1.5)
    return planner, top


# --------------------------------------------------------------------------- kinematics


def _stack(*rows: Sequence[FloatArray]) -> FloatArray:
    return np.stack([np.stack(list(row), axis=-1) for row in rows], axis=-2)


def _joint_matrices(joint: _Joint, values: FloatArray) -> FloatArray:
    """Homogeneous transforms ``T(parent ← child)``, shape (n, 4, 4), from joint values (n,)."""
    n = values.shape[0]
    zero, one = np.zeros(n), np.ones(n)
    ox, oy, oz = (np.full(n, c) for c in joint.origin)
    if joint.kind == "fixed":
        return _stack(
            (one, zero, zero, ox),
            (zero, one, zero, oy),
            (zero, zero, one, oz),
            (zero, zero, zero, one),
        )
    if joint.kind == "prismatic":
        return _stack(
            (one, zero, zero, ox),
            (zero, one, zero, oy),
            (zero, zero, one, oz + values),
            (zero, zero, zero, one),
        )
    c = np.array([math.cos(v) for v in values.tolist()])
    s = np.array([math.sin(v) for v in values.tolist()])
    if joint.axis == "x":
        rows = ((one, zero, zero), (zero, c, -s), (zero, s, c))
    elif joint.axis == "y":
        rows = ((c, zero, s), (zero, one, zero), (-s, zero, c))
    else:
        rows = ((c, -s, zero), (s, c, zero), (zero, zero, one))
    return _stack((*rows[0], ox), (*rows[1], oy), (*rows[2], oz), (zero, zero, zero, one))


def _compose(a: FloatArray, b: FloatArray) -> FloatArray:
    """Batched ``a @ b`` of shape (n, 4, 4), summed in a fixed order (no BLAS, no FMA)."""
    out = a[:, :, 0:1] * b[:, 0:1, :]
    for k in range(1, 4):
        out = out + a[:, :, k : k + 1] * b[:, k : k + 1, :]
    return out


def _quaternion_from_matrix(rotation: FloatArray) -> FloatArray:
    """Unit quaternions (x, y, z, w) with w >= 0 from rotation matrices (n, 3, 3)."""
    out = np.empty((rotation.shape[0], 4))
    for i, m in enumerate(rotation):
        trace = m[0, 0] + m[1, 1] + m[2, 2]
        if trace > 0.0:
            r = math.sqrt(1.0 + trace) * 2.0
            q = ((m[2, 1] - m[1, 2]) / r, (m[0, 2] - m[2, 0]) / r, (m[1, 0] - m[0, 1]) / r, r / 4)
        elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
            r = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2.0
            q = (r / 4, (m[0, 1] + m[1, 0]) / r, (m[0, 2] + m[2, 0]) / r, (m[2, 1] - m[1, 2]) / r)
        elif m[1, 1] > m[2, 2]:
            r = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2.0
            q = ((m[0, 1] + m[1, 0]) / r, r / 4, (m[1, 2] + m[2, 1]) / r, (m[0, 2] - m[2, 0]) / r)
        else:
            r = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2.0
            q = ((m[0, 2] + m[2, 0]) / r, (m[1, 2] + m[2, 1]) / r, r / 4, (m[1, 0] - m[0, 1]) / r)
        norm = math.sqrt(sum(v * v for v in q))
        sign = -1.0 if q[3] < 0.0 else 1.0
        out[i] = [sign * v / norm for v in q]
    return out


def _chain(frame: str, reference: str) -> list[_Joint]:
    joints: list[_Joint] = []
    while frame != reference:
        joint = _BY_CHILD[frame]
        joints.append(joint)
        frame = joint.parent
    return joints[::-1]


def _wrist_truth(
    timeline: _Timeline, task_id: str, stamps: list[int], start_ms: int
) -> WristSamples:
    states = [timeline.joints((ms - start_ms) / 1000.0) for ms in stamps]
    pose = np.broadcast_to(np.eye(4), (len(stamps), 4, 4)).copy()
    for joint in _chain(WRIST_FRAME, REFERENCE_FRAME):
        values = np.array([(_joint_value(joint, state) or (0.0,))[0] for state in states])
        pose = _compose(pose, _joint_matrices(joint, values))
    return WristSamples(
        task_id=task_id,
        stamps_ms=np.array(stamps, dtype=np.int64),
        positions=np.ascontiguousarray(pose[:, :3, 3]),
        orientations=_quaternion_from_matrix(pose[:, :3, :3]),
    )


# --------------------------------------------------------------------------- writers


def _tf_entry(joint: _Joint, value: Config, seq: int, stamp_ms: int) -> dict[str, Any]:
    (tx, ty, tz), (qx, qy, qz, qw) = _transform(joint, value)
    return {
        "header": {"seq": seq, "stamp": {"$date": stamp_ms}, "frame_id": "/" + joint.parent},
        "child_frame_id": "/" + joint.child,
        "transform": {
            "translation": {"x": tx, "y": ty, "z": tz},
            "rotation": {"x": qx, "y": qy, "z": qz, "w": qw},
        },
    }


class _ObjectIds:
    """Mongo ObjectIds: 4 bytes of seconds, 5 bytes of process identity, 3 of counter."""

    def __init__(self, rng: random.Random) -> None:
        self._process = "".join(f"{int(rng.random() * 256):02x}" for _ in range(5))
        self._counter = int(rng.random() * 0x7FFFFF)

    def next(self, recorded_ms: int) -> str:
        self._counter = (self._counter + 1) & 0xFFFFFF
        return f"{recorded_ms // 1000:08x}{self._process}{self._counter:06x}"


def _tf_lines(
    rng: random.Random, timeline: _Timeline, start_ms: int, end_ms: int
) -> tuple[list[str], list[int]]:
    """The tf.json lines and the stamps of the /tf documents."""
    oids = _ObjectIds(rng)
    lines: list[str] = []
    stamps: list[int] = []

    def document(transforms: list[dict[str, Any]], stamp_ms: int, topic: str) -> str:
        recorded = stamp_ms + 1 + int(rng.random() * 4)
        doc = {
            "_id": {"$oid": oids.next(recorded)},
            "transforms": transforms,
            "__recorded": {"$date": recorded},
            "__topic": topic,
            "__host": HOST,
        }
        return json.dumps(doc, separators=(",", ":"))

    static = [joint for joint in _JOINTS if joint.kind == "fixed"]
    dynamic = [joint for joint in _JOINTS if joint.kind != "fixed"]
    lines.append(document([_tf_entry(j, (), 0, start_ms) for j in static], start_ms, "/tf_static"))
    last: dict[str, Config] = {}
    seq = 0
    for ms in range(start_ms, end_ms + 1, TICK_MS):
        state = timeline.joints((ms - start_ms) / 1000.0)
        dump = (ms - start_ms) % DUMP_EVERY_MS == 0
        moved = []
        for joint in dynamic:
            value = _joint_value(joint, state)
            if dump or last.get(joint.child) != value:
                moved.append(joint)
                last[joint.child] = value
        if not moved:
            continue
        entries = [_tf_entry(j, _joint_value(j, state), seq, ms) for j in moved]
        lines.append(document(entries, ms, "/tf"))
        stamps.append(ms)
        seq += 1
    return lines, stamps


def _gzip(data: bytes) -> bytes:
    buffer = io.BytesIO()
    with gzip.GzipFile(filename="", mode="wb", fileobj=buffer, compresslevel=9, mtime=0) as out:
        out.write(data)
    return buffer.getvalue()


_OWL_PROPERTIES = (
    "startTime",
    "endTime",
    "previousAction",
    "nextAction",
    "subAction",
    "objectActedOn",
    "eventFailure",
    "caughtFailure",
    "designator",
    "taskContext",
    "goalLocation",
    "putdownLocation",
    "voluntaryMovementDetails",
    "failureHandlingClauses",
)
_OWL_CLASSES = (
    "WithFailureHandling",
    "ArmMovement",
    "PerformOnProcessModule",
    "BaseMovement",
    "CRAMAction",
    "TimePoint",
)


def _owl_text(top: _Node, designators: list[str], failures: list[_Failure], start_ms: int) -> str:
    epoch = start_ms / 1000.0
    timepoints: list[int] = []
    seen: set[int] = set()

    def timepoint(second: int) -> str:
        if second not in seen:
            seen.add(second)
            timepoints.append(second)
        return f"&log;timepoint_{second}"

    out = [_OWL_HEADER, "    <!-- Property Definitions -->\n"]
    out += [f'    <owl:ObjectProperty rdf:about="&knowrob;{name}"/>\n' for name in _OWL_PROPERTIES]
    out.append("    <!-- Class Definitions -->\n")
    out += [f'    <owl:Class rdf:about="&knowrob;{name}"/>\n' for name in _OWL_CLASSES]
    out.append("    <!-- Event Individuals -->\n")
    for node in top.post_order():
        t0, t1 = node.span()
        lines = [
            f'    <owl:namedIndividual rdf:about="&log;{node.id}">',
            f'        <rdf:type rdf:resource="&knowrob;{node.type}"/>',
            f'        <knowrob:taskContext rdf:datatype="&xsd;string">{node.context}'
            "</knowrob:taskContext>",
            f'        <knowrob:startTime rdf:resource="{timepoint(math.floor(epoch + t0))}"/>',
            f'        <knowrob:endTime rdf:resource="{timepoint(math.ceil(epoch + t1))}"/>',
        ]
        lines += [
            f'        <knowrob:subAction rdf:resource="&log;{child.id}"/>'
            for child in node.children
        ]
        if node.parent is not None:
            siblings = node.parent.children
            position = siblings.index(node)
            if position > 0:
                previous = siblings[position - 1].id
                lines.append(f'        <knowrob:previousAction rdf:resource="&log;{previous}"/>')
            if position + 1 < len(siblings):
                following = siblings[position + 1].id
                lines.append(f'        <knowrob:nextAction rdf:resource="&log;{following}"/>')
        lines += [
            f'        <knowrob:objectActedOn rdf:resource="&log;{obj}"/>' for obj in node.objects
        ]
        lines += [
            f'        <knowrob:{prop} rdf:resource="&log;{res}"/>' for prop, res in node.extra
        ]
        lines += [
            f'        <knowrob:eventFailure rdf:resource="&log;{f.id}"/>' for f in node.raised
        ]
        lines += [
            f'        <knowrob:caughtFailure rdf:resource="&log;{f.id}"/>' for f in node.caught
        ]
        lines.append("    </owl:namedIndividual>\n")
        out.append("\n".join(lines) + "\n")
    out.append("    <!-- Designator Individuals -->\n")
    for name in designators:
        out.append(
            f'    <owl:namedIndividual rdf:about="&log;{name}">\n'
            '        <rdf:type rdf:resource="&knowrob;CRAMDesignator"/>\n'
            "    </owl:namedIndividual>\n\n"
        )
    out.append("    <!-- Failure Individuals -->\n")
    for failure in failures:
        at = timepoint(math.floor(epoch + failure.at))
        out.append(
            f'    <owl:namedIndividual rdf:about="&log;{failure.id}">\n'
            f'        <rdf:type rdf:resource="&knowrob;{FAILURE_CLASS}"/>\n'
            f'        <rdfs:label rdf:datatype="&xsd;string">{FAILURE_LABEL}</rdfs:label>\n'
            f'        <knowrob:startTime rdf:resource="{at}"/>\n'
            "    </owl:namedIndividual>\n\n"
        )
    out.append("    <!-- Timepoint Individuals -->\n")
    for second in timepoints:
        out.append(
            f'    <owl:NamedIndividual rdf:about="&log;timepoint_{second}">\n'
            '        <rdf:type rdf:resource="&knowrob;TimePoint"/>\n'
            "    </owl:NamedIndividual>\n\n"
        )
    out.append("</rdf:RDF>\n")
    return "\n".join(part.rstrip("\n") + "\n" for part in out)


# --------------------------------------------------------------------------- truth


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
