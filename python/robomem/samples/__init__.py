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

Everything is deterministic for a seed: randomness comes from :class:`random.Random`,
floats are computed with the :mod:`math` functions and written with ``repr``, the gzip
header has ``mtime=0``, and nothing reads the clock.

Its modules, bottom to top (the robot, its motion and the logging are described in the
docstrings of :mod:`~robomem.samples.pr2`, :mod:`~robomem.samples.tasktree` and
:mod:`~robomem.samples.logs`):

- :mod:`~robomem.samples.truth`: what is generated (:class:`SampleTask`,
  :class:`WristSamples`, :class:`SampleTruth`, ``truth.json``) and the constants;
- :mod:`~robomem.samples.timeline`: the joint groups' piecewise minimum-jerk motion;
- :mod:`~robomem.samples.pr2`: the robot: its joints, poses and forward kinematics;
- :mod:`~robomem.samples.tasktree`: the plan: the task tree and the motion built together;
- :mod:`~robomem.samples.logs`: the logs' text: the tf.json lines, the task log's OWL;
- :mod:`~robomem.samples.generate`: :func:`generate_experiment`.
"""

from __future__ import annotations

from robomem.samples.generate import generate_experiment
from robomem.samples.truth import (
    APPROACH_FAMILIES,
    REFERENCE_FRAME,
    WRIST_FRAME,
    SampleTask,
    SampleTruth,
    WristSamples,
)

__all__ = [
    "APPROACH_FAMILIES",
    "REFERENCE_FRAME",
    "WRIST_FRAME",
    "SampleTask",
    "SampleTruth",
    "WristSamples",
    "generate_experiment",
]
