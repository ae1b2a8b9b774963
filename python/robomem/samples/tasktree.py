"""The plan of a sample experiment: the task tree and the robot's motion, built together.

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
"""

from __future__ import annotations

import math
import random
from collections.abc import Iterator
from dataclasses import dataclass, field

from robomem.samples.pr2 import (
    _FAMILY_CONFIGS,
    _HEAD_FORWARD,
    _LEFT_TUCKED,
    _PLACE,
    _PREPLACE,
    _TUCKED,
)
from robomem.samples.timeline import Config, _Timeline
from robomem.samples.truth import APPROACH_FAMILIES

_ID_ALPHABET = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789"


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
