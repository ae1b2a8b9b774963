"""Write simulated episodes as a CRAM/ROS robot logs them: tf.json, ROS bags, cram_log.owl.

The writers take plain values (the frozen dataclasses below) and know nothing of the
simulator. Each writes atomically (a temporary file, or folder, beside the target,
then :func:`os.replace`) and deterministically.

Its modules, bottom to top (each format is described in its writer's module docstring):

- :mod:`~robomem.io.writers.values`: the checks the values share (tuples of finite floats);
- :mod:`~robomem.io.writers.atomic`: files and folders replaced atomically;
- :mod:`~robomem.io.writers.motion_log`: the motion, :class:`TransformSample` and
  :class:`MotionLog`;
- :mod:`~robomem.io.writers.mongoexport`: :func:`write_tfjson` (``tf.json``);
- :mod:`~robomem.io.writers.tfbags`: :func:`write_bag` (ROS 1 bags, ROS 2 MCAP and
  sqlite3);
- :mod:`~robomem.io.writers.task_log`: the tasks, :class:`LoggedTask`,
  :class:`LoggedFailure` and :class:`Perception`; :func:`failure_label` and
  :func:`timepoint_name`;
- :mod:`~robomem.io.writers.owl`: :func:`write_owl` (``cram_log.owl``), :data:`OWL_HEADER`
  and :data:`TASK_LOG`;
- :mod:`~robomem.io.writers.truth`: :func:`write_truth` (``truth.json``).
"""

from __future__ import annotations

from robomem.io.writers.mongoexport import write_tfjson
from robomem.io.writers.motion_log import MotionLog, TransformSample
from robomem.io.writers.owl import OWL_HEADER, write_owl
from robomem.io.writers.owl import TASK_LOG as TASK_LOG
from robomem.io.writers.task_log import (
    LoggedFailure,
    LoggedTask,
    Perception,
    failure_label,
    timepoint_name,
)
from robomem.io.writers.tfbags import BagKind, write_bag
from robomem.io.writers.truth import write_truth

__all__ = [
    "OWL_HEADER",
    "BagKind",
    "LoggedFailure",
    "LoggedTask",
    "MotionLog",
    "Perception",
    "TransformSample",
    "failure_label",
    "timepoint_name",
    "write_bag",
    "write_owl",
    "write_tfjson",
    "write_truth",
]
