"""The task log of an episode, as CRAM logs it: the BaseMovement, the GRASP with its
perception, failure handling and arm movements, and (households) a UIMAPerception for
every other object seen; individuals get CRAM-style ids.
"""

from __future__ import annotations

import string
import zlib
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from robomem.io.writers import LoggedFailure, LoggedTask, Perception
from robomem.sim.episode import SimulatedEpisode
from robomem.sim.experiment.motion import NS
from robomem.sim.household import Observation, Sighting
from robomem.sim.scenes import OBJECT_TYPES

# --- the task log --------------------------------------------------------------------------


class _Ids:
    """CRAM-style individual ids: the type and eight random letters and digits."""

    def __init__(self, seed: int, scene: str) -> None:
        # The scene is mixed in: experiments of different scenes with one seed (the
        # bundled open and cluttered ones) must not share task ids.
        self.rng = np.random.default_rng([seed, zlib.crc32(scene.encode())])
        self.alphabet = np.array(list(string.ascii_letters + string.digits))

    def __call__(self, kind: str) -> str:
        return f"{kind}_{''.join(self.rng.choice(self.alphabet, 8))}"


def _s(ns: int) -> float:
    return ns / NS


@dataclass(frozen=True)
class _Sightings:
    """A household episode's perception, with the objects' stable individuals."""

    observation: Observation
    object_ids: Mapping[str, str]


def _perception_of(
    ids: _Ids, sighting: Sighting, object_ids: Mapping[str, str], time: float
) -> Perception:
    return Perception(
        ids("designator"),
        object_ids[sighting.object_name],
        OBJECT_TYPES.get(sighting.kind, "Object"),
        sighting.position,
        sighting.orientation,
        time,
    )


def _episode_tasks(
    ep: SimulatedEpisode, ids: _Ids, sightings: _Sightings | None = None
) -> tuple[LoggedTask, tuple[LoggedTask, ...], LoggedTask]:
    """The BaseMovement, the perceptions of other objects (household) and the GRASP.

    Without ``sightings`` the target is logged at its true pose as an object individual
    of its own (``<Type>_object_<8>``), as before households existed; with them, each
    sighting names the object's stable individual and carries the noisy position.
    """
    w = ep.windows
    drive = LoggedTask(
        ids("BaseMovement"),
        "BaseMovement",
        "REPLACEABLE-FUNCTION-NAVIGATE",
        _s(w["drive"][0]),
        _s(w["drive"][1]),
    )
    grasp_id = ids("CRAMAction")
    obj = ep.scene.object(ep.object_name)
    designator = ids("designator")
    object_type = OBJECT_TYPES.get(obj.kind, "Object")
    p0, p1 = w["perceive"]
    failure_cls = ep.failure
    perceived = failure_cls != "ObjectNotFound"
    # Ids are drawn in the order the log has always drawn them (task, object, failure),
    # so the logs of a seed stay the same.
    perception_id = ids("UIMAPerception")
    seen: Perception | None = None
    if sightings is None:
        if perceived:
            seen = Perception(
                designator,
                ids(f"{object_type}_object"),
                object_type,
                obj.pose.position,
                obj.pose.orientation,
                _s(p1),
            )
    elif sightings.observation.target is not None:
        t = sightings.observation.target
        seen = Perception(
            designator,
            sightings.object_ids[t.object_name],
            object_type,
            t.position,
            t.orientation,
            _s(p1),
        )
    perception = LoggedTask(
        perception_id,
        "UIMAPerception",
        "UIMA-PERCEIVE",
        _s(p0),
        _s(p1),
        perception=seen,
        failures_raised=()
        if perceived
        else (LoggedFailure(ids("UIMAPerception") + "_failure_0", "ObjectNotFound", _s(p1)),),
    )
    subtasks = [perception]
    end = p1
    for name in ("approach", "grasp", "lift"):
        if name not in w:
            continue
        a, b = w[name]
        end = b
        raised: list[LoggedFailure] = []
        caught: list[str] = []
        attempts: list[LoggedTask] = []
        if name == "approach" and ep.recovered:
            first = ids("PerformOnProcessModule")
            failure = LoggedFailure(first + "_failure_0", ep.recovered[0], _s(a))
            attempts.append(
                LoggedTask(
                    first,
                    "PerformOnProcessModule",
                    "GOAL-PERFORM-ON-PROCESS-MODULE",
                    _s(a),
                    _s(a),
                    failures_raised=(failure,),
                )
            )
            caught.append(failure.id)
        final = ids("PerformOnProcessModule")
        last_phase = (
            name == "lift"
            or (name == "grasp" and "lift" not in w)
            or (name == "approach" and "grasp" not in w)
        )
        if failure_cls and failure_cls != "ObjectNotFound" and last_phase:
            raised.append(LoggedFailure(final + "_failure_0", failure_cls, _s(b)))
        attempts.append(
            LoggedTask(
                final,
                "PerformOnProcessModule",
                "GOAL-PERFORM-ON-PROCESS-MODULE",
                _s(a),
                _s(b),
                failures_raised=tuple(raised),
            )
        )
        arm = LoggedTask(
            ids("ArmMovement"),
            "ArmMovement",
            "VOLUNTARY-BODY-MOVEMENT-ARMS",
            _s(a),
            _s(b),
            subtasks=tuple(attempts),
        )
        subtasks.append(
            LoggedTask(
                ids("WithFailureHandling"),
                "WithFailureHandling",
                "WITH-FAILURE-HANDLING",
                _s(a),
                _s(b),
                subtasks=(arm,),
                failures_caught=tuple(caught),
            )
        )
    if failure_cls in ("ManipulationPoseUnreachable",) and not any(
        n in w for n in ("approach", "grasp", "lift")
    ):
        # No IK solution or no plan before anything moved: the arm movement fails at once.
        final = ids("PerformOnProcessModule")
        failing = LoggedTask(
            final,
            "PerformOnProcessModule",
            "GOAL-PERFORM-ON-PROCESS-MODULE",
            _s(p1),
            _s(p1),
            failures_raised=(LoggedFailure(final + "_failure_0", failure_cls, _s(p1)),),
        )
        subtasks.append(
            LoggedTask(
                ids("ArmMovement"),
                "ArmMovement",
                "VOLUNTARY-BODY-MOVEMENT-ARMS",
                _s(p1),
                _s(p1),
                subtasks=(failing,),
            )
        )
    grasp = LoggedTask(
        grasp_id,
        "CRAMAction",
        "GRASP",
        _s(p0),
        _s(end),
        subtasks=tuple(subtasks),
        objects=(designator,),
    )
    # The other objects seen: one UIMAPerception each (a request and a result, as CRAM
    # logs a perception), in the perceive window, before the GRASP.
    others: list[LoggedTask] = []
    for other in sightings.observation.others if sightings is not None else ():
        assert sightings is not None
        task_id = ids("UIMAPerception")
        seen_other = _perception_of(ids, other, sightings.object_ids, _s(p1))
        others.append(
            LoggedTask(
                task_id, "UIMAPerception", "UIMA-PERCEIVE", _s(p0), _s(p1), perception=seen_other
            )
        )
    return drive, tuple(others), grasp
