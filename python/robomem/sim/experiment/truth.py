"""What ``truth.json`` holds of an episode: the strategy, the outcome, the object and base
poses, the GRASP's id and window, the simulator's record of the hand; in a household,
where everything truly stood, what was in view, what was seen and how it was logged.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from robomem.io.writers import LoggedTask
from robomem.sim.episode import SimulatedEpisode
from robomem.sim.experiment.tasks import _Sightings
from robomem.sim.household import HouseholdStep, Timeline


def _episode_truth(ep: SimulatedEpisode, grasp: LoggedTask) -> dict[str, Any]:
    obj = ep.scene.object(ep.object_name)
    rec = ep.record
    return {
        "index": ep.index,
        "task_id": grasp.id,
        "start": grasp.start,
        "end": grasp.end,
        "strategy": ep.strategy,
        "outcome": "succeeded" if ep.succeeded else "failed",
        "failure": ep.failure,
        "recovered": list(ep.recovered),
        "object": {"name": obj.name, "kind": obj.kind, "pose": obj.pose.to_dict()},
        "base": ep.scene.base.to_dict(),
        "record": {
            "stamps_ns": [int(s) for s in rec["stamps"]],
            "positions": rec["positions"].tolist(),
            "orientations": rec["orientations"].tolist(),
        },
    }


def _household_truth(
    timeline: Timeline,
    step: HouseholdStep,
    sightings: _Sightings,
    grasp: LoggedTask,
    others: Sequence[LoggedTask],
) -> dict[str, Any]:
    """Where everything truly stood, what was in view, what was seen and how it was logged."""
    hh = timeline.household
    logged: list[dict[str, Any]] = []
    perceptions = [t for t in grasp.subtasks if t.perception is not None][:1] + list(others)
    observation = sightings.observation
    seen = ([observation.target] if observation.target is not None else []) + list(
        observation.others
    )
    for task, sighting in zip(perceptions, seen, strict=True):
        assert task.perception is not None
        logged.append(
            {
                "object": sighting.object_name,
                "id": task.perception.object_name,
                "task_id": task.id,
                "designator": task.perception.designator_id,
                "position": list(sighting.position),
                "orientation": list(sighting.orientation),
            }
        )
    return {
        "step": step.step,
        "objects": [
            {
                "name": obj.name,
                "kind": obj.kind,
                "id": sightings.object_ids[obj.name],
                "area": area,
                "arrangement": hh.arrangement_of(obj.name).name,
                "pose": obj.pose.to_dict(),
            }
            for obj, area in zip(step.objects, step.areas, strict=True)
        ],
        "in_view": list(observation.in_view),
        "seen": list(observation.seen),
        "sightings": logged,
    }
