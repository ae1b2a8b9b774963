"""Successful and failed actions: outcomes by task kind, motion clusters and their success.

Two analyses, one on task logs alone and one on the trajectories of an episode store::

    from robomem.analysis.outcomes import group_outcomes, motion_outcomes
    from robomem.io.knowrob import read_tasks

    print(group_outcomes(read_tasks("run/task_log.owl")).render())  # tasks by outcome
    m = motion_outcomes("episodes/")  # one task kind's motions, clustered
    print(m.render())  # the clusters' success rates, the bad motions, the comparison
    labels = m.assign(new_trajectories)  # the cluster of each new motion

:func:`motion_clusters` clusters motions whose outcomes are unknown by shape alone. The
outcome groups, the steps of the motion analysis, the assignment of new motions and the
Wilson interval are defined in ``docs/outcomes.md``. The modules, each importing only
those before it:

- :mod:`~robomem.analysis.outcomes.terms`: the labels, defaults and parameter types.
- :mod:`~robomem.analysis.outcomes.rates`: :func:`wilson_interval`, :class:`SuccessRate`.
- :mod:`~robomem.analysis.outcomes.episodes`: an episode's id and outcome, the one group
  to analyse (:func:`collect_episodes`).
- :mod:`~robomem.analysis.outcomes.table`: tasks by outcome (:func:`group_outcomes`).
- :mod:`~robomem.analysis.outcomes.series`: a motion's reach, its series, in words.
- :mod:`~robomem.analysis.outcomes.clustering`: motions clustered by shape (steps 1 to 3).
- :mod:`~robomem.analysis.outcomes.assign`: new motions assigned by the stereotypes.
- :mod:`~robomem.analysis.outcomes.motions`: :class:`MotionCluster`,
  :class:`FailureMotion`, :class:`MotionOutcomes`.
- :mod:`~robomem.analysis.outcomes.success`: :func:`motion_outcomes`.
- :mod:`~robomem.analysis.outcomes.shapes`: :func:`motion_clusters`, by shape alone.
"""

from __future__ import annotations

from robomem.analysis.outcomes.assign import ASSIGN_REACH as ASSIGN_REACH
from robomem.analysis.outcomes.assign import assign_clusters
from robomem.analysis.outcomes.episodes import (
    Episode,
    EpisodeGroup,
    collect_episodes,
    episode_id,
    episode_outcome,
)
from robomem.analysis.outcomes.motions import FailureMotion, MotionCluster, MotionOutcomes
from robomem.analysis.outcomes.rates import SuccessRate, success_rate, wilson_interval
from robomem.analysis.outcomes.series import describe_motion, pose_series, reach
from robomem.analysis.outcomes.shapes import MotionShapes, ShapeCluster, motion_clusters
from robomem.analysis.outcomes.success import motion_outcomes
from robomem.analysis.outcomes.table import OutcomeGroup, OutcomeTable, group_outcomes
from robomem.analysis.outcomes.table import Status as Status
from robomem.analysis.outcomes.terms import MIN_REACH, ORIENTATION_SCALE
from robomem.analysis.outcomes.terms import NOISE as NOISE
from robomem.analysis.outcomes.terms import NONE as NONE
from robomem.analysis.outcomes.terms import Clusterer as Clusterer
from robomem.analysis.outcomes.terms import FloatArray as FloatArray
from robomem.analysis.outcomes.terms import Shape as Shape
from robomem.analysis.outcomes.terms import Verdict as Verdict

__all__ = [
    "MIN_REACH",
    "ORIENTATION_SCALE",
    "Episode",
    "EpisodeGroup",
    "FailureMotion",
    "MotionCluster",
    "MotionOutcomes",
    "MotionShapes",
    "OutcomeGroup",
    "OutcomeTable",
    "ShapeCluster",
    "SuccessRate",
    "assign_clusters",
    "collect_episodes",
    "describe_motion",
    "episode_id",
    "episode_outcome",
    "group_outcomes",
    "motion_clusters",
    "motion_outcomes",
    "pose_series",
    "reach",
    "success_rate",
    "wilson_interval",
]
