"""robomem: robots learning from their own episodic memories.

Read a robot's task logs (KnowRob/CRAM OWL) and motion logs (tf.json, ROS 1 and
ROS 2 bags), rebuild its transform tree over time, and cut out, for every task of a
kind, the trajectory of a frame in a reference frame, annotated with the task::

    log = robomem.read_tasks("run/cram_log.owl")
    buffer, skipped = robomem.load_buffer(["run/tf.json.gz"])
    episodes = robomem.extract_trajectories(
        log.select(context="GRASP"), buffer, frame="r_wrist_roll_link", reference="base_link"
    )
    robomem.write_episodes("episodes/", episodes.trajectories)

Then, in submodules: :mod:`robomem.shapes` (exact DTW and clustering by shape),
:mod:`robomem.average` (stereotypical motions),
:mod:`robomem.kb` (the motion knowledge base), :mod:`robomem.learn` (episodes learned
into it), :mod:`robomem.recall` (query, adapt, validate), :mod:`robomem.kinematics`
(inverse kinematics from a URDF), :mod:`robomem.analysis` (outcomes and failure
clusters, the success model, where objects are: :mod:`~robomem.analysis.outcomes`,
:mod:`~robomem.analysis.predict`, :mod:`~robomem.analysis.locations`; sightings read by
:mod:`robomem.io.sightings`) and :mod:`robomem.report` (the visual report).
"""

from importlib import import_module
from typing import TYPE_CHECKING, Any

from robomem._core import TransformBuffer, TransformRecords, __version__
from robomem.errors import (
    ConnectivityError,
    CycleError,
    ExtrapolationError,
    FormatError,
    InputError,
    RecordError,
    RobomemError,
    SourceNotFoundError,
    StoreBusyError,
    StoreError,
    TimeOrderError,
    TransformError,
    UnknownFrameError,
    UsageError,
)

if TYPE_CHECKING:
    from robomem.extract import Extraction, extract_trajectories
    from robomem.io.bags import read_bag_tf
    from robomem.io.knowrob import TaskLog, read_tasks
    from robomem.io.motion import load_buffer, read_motion
    from robomem.io.store import iter_episodes, read_episodes, write_episodes
    from robomem.io.tfjson import read_tfjson
    from robomem.model import Outcome, Task, Trajectory

# Imported when first used (PEP 562): numpy, scipy and pyarrow take a second to import,
# which `import robomem` (and every command's start) should not wait for.
_LAZY = {
    "Extraction": "robomem.extract",
    "extract_trajectories": "robomem.extract",
    "read_bag_tf": "robomem.io.bags",
    "TaskLog": "robomem.io.knowrob",
    "read_tasks": "robomem.io.knowrob",
    "load_buffer": "robomem.io.motion",
    "read_motion": "robomem.io.motion",
    "iter_episodes": "robomem.io.store",
    "read_episodes": "robomem.io.store",
    "write_episodes": "robomem.io.store",
    "read_tfjson": "robomem.io.tfjson",
    "Outcome": "robomem.model",
    "Task": "robomem.model",
    "Trajectory": "robomem.model",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:  # a submodule, as `import robomem; robomem.io.store` had them
        try:
            return import_module(f"robomem.{name}")
        except ModuleNotFoundError as err:
            if err.name != f"robomem.{name}":
                raise
        raise AttributeError(f"module 'robomem' has no attribute {name!r}")
    value = getattr(import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


__all__ = [
    "ConnectivityError",
    "CycleError",
    "Extraction",
    "ExtrapolationError",
    "FormatError",
    "InputError",
    "Outcome",
    "RecordError",
    "RobomemError",
    "SourceNotFoundError",
    "StoreBusyError",
    "StoreError",
    "Task",
    "TaskLog",
    "TimeOrderError",
    "Trajectory",
    "TransformBuffer",
    "TransformError",
    "TransformRecords",
    "UnknownFrameError",
    "UsageError",
    "__version__",
    "extract_trajectories",
    "iter_episodes",
    "load_buffer",
    "read_bag_tf",
    "read_episodes",
    "read_motion",
    "read_tasks",
    "read_tfjson",
    "write_episodes",
]
