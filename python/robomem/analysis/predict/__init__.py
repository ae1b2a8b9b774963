"""Success prediction: features of an episode's situation → a decision tree, kept as JSON.

Train a model on an episode store (or trajectories), save it, and ask it about a new
situation::

    from robomem.analysis.predict import load, predict, train

    model = train("episodes/", held_out="later-episodes/")
    print(model.render())  # the training set, the scores, the rules in words
    model.save("grasp-model.json")
    answer = predict(load("grasp-model.json"), object_distance=0.55, object_angle=15.0)
    print(answer.render())  # one line per approach cluster, best first

The features, the leakage rule, missing features, the tree and its evaluation, and the
model file are defined in ``docs/prediction.md``. The modules, each importing only
those before it:

- :mod:`~robomem.analysis.predict.features`: an episode's features, the model's columns.
- :mod:`~robomem.analysis.predict.tree`: the fitted tree as arrays, walked to predict.
- :mod:`~robomem.analysis.predict.clusters`: what the model keeps of the motion clusters.
- :mod:`~robomem.analysis.predict.scores`: accuracy, balanced accuracy and Brier score
  against the baseline; the cross-validation.
- :mod:`~robomem.analysis.predict.rules`: the tree's leaves in words.
- :mod:`~robomem.analysis.predict.model`: :class:`OutcomeModel` and its JSON document.
- :mod:`~robomem.analysis.predict.heldout`: :func:`evaluate` on other episodes.
- :mod:`~robomem.analysis.predict.training`: :func:`train`.
- :mod:`~robomem.analysis.predict.prediction`: :func:`predict`.
- :mod:`~robomem.analysis.predict.persist`: :func:`from_dict`, :func:`load` (validated).
"""

from __future__ import annotations

from robomem.analysis.predict.clusters import ClusterSummary
from robomem.analysis.predict.features import (
    FEATURE_GROUPS,
    Column,
    EpisodeFeatures,
    episode_features,
)
from robomem.analysis.predict.heldout import evaluate
from robomem.analysis.predict.model import MODEL_FORMAT, MODEL_VERSION, OutcomeModel
from robomem.analysis.predict.persist import from_dict, load
from robomem.analysis.predict.prediction import Prediction, Predictions, predict
from robomem.analysis.predict.rules import Rule
from robomem.analysis.predict.scores import CrossValidation, Evaluation
from robomem.analysis.predict.training import train
from robomem.analysis.predict.tree import TreeArrays

__all__ = [
    "FEATURE_GROUPS",
    "MODEL_FORMAT",
    "MODEL_VERSION",
    "ClusterSummary",
    "Column",
    "CrossValidation",
    "EpisodeFeatures",
    "Evaluation",
    "OutcomeModel",
    "Prediction",
    "Predictions",
    "Rule",
    "TreeArrays",
    "episode_features",
    "evaluate",
    "from_dict",
    "load",
    "predict",
    "train",
]
