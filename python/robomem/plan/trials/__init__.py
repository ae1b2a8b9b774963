"""Planning trials in the simulator: the memory planner against OMPL on grasp approaches.

What ``benches/bench_planning.py`` runs (its docstring says how, in full), as library
code a user can run on other seeds, scenes and settings (the ``sim`` extra):

- ``settings``: :class:`TrialSettings`, what every method shares, and :data:`KEY`;
- ``training``: :func:`train`, simulated grasps ingested and learned, one KB a scene;
- ``problems``: :class:`Problem` and :func:`make_problems`, grasp approaches in a
  workcell, and :func:`goal_ik`;
- ``methods``: :class:`Outcome`, (a) :func:`run_rrt`, (b) :func:`run_prm`,
  (c) :class:`MemoryMethod`;
- ``figures``: the :func:`referee`, the shared post-processing's figures, and
  :func:`summarize` of a :class:`SceneResult`;
- ``run``: :func:`run_scene`, every method on a scene's problems, and the experience
  batch (:func:`second_batch`).
"""

from robomem.plan.trials.figures import (
    SceneResult,
    path_figures,
    percentile,
    post_processed,
    referee,
    runs_json,
    summarize,
)
from robomem.plan.trials.methods import MemoryMethod, Outcome, run_prm, run_rrt
from robomem.plan.trials.problems import Problem, goal_ik, make_problems, relative
from robomem.plan.trials.run import METHODS, run_batch, run_scene, second_batch
from robomem.plan.trials.settings import KEY, TrialSettings
from robomem.plan.trials.training import train

__all__ = [
    "KEY",
    "METHODS",
    "MemoryMethod",
    "Outcome",
    "Problem",
    "SceneResult",
    "TrialSettings",
    "goal_ik",
    "make_problems",
    "path_figures",
    "percentile",
    "post_processed",
    "referee",
    "relative",
    "run_batch",
    "run_prm",
    "run_rrt",
    "run_scene",
    "runs_json",
    "second_batch",
    "summarize",
    "train",
]
