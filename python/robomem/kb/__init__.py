"""The motion knowledge base: stereotypes remembered in one SQLite file, and recalled.

A :class:`MotionKB` is an embedded SQLite database (the standard library's
:mod:`sqlite3`; nothing to install, nothing to run). It stores
:class:`~robomem.model.Stereotype` values with their provenance (the member ids and
the parameters are the stereotype's own; the source logs and the time it was stored are
kept beside it), keyed by

- ``task``: the task kind, e.g. ``GRASP``;
- ``frame``: the moving frame, e.g. ``panda_hand``;
- ``reference``: the frame its positions are in, e.g. ``panda_link0``;
- ``robot``: which robot, a free string (``""`` when it does not matter).

The package is the store alone: what it stores is made by :mod:`robomem.learn` (episodes
grouped, clustered, averaged, stored) and read back by :mod:`robomem.recall`; it
imports neither, nor the clustering or the averaging. Its modules, bottom to top:

- :mod:`~robomem.kb.schema`: the tables, the schema versions and their migrations;
- :mod:`~robomem.kb.values`: what a KB hands out and takes (:class:`StoredMotion`,
  :class:`MotionSummary`, :class:`Candidate`, :class:`MotionEntry`);
- :mod:`~robomem.kb.query`: the query (the Δ window, the score, the tie rule), its
  index and ranking;
- :mod:`~robomem.kb.codec`: motions to rows and back (the columns, the BLOBs), the JSON
  export's records and documents;
- :mod:`~robomem.kb.connection`: the file (WAL, a transaction per write, the process's
  locks; opened, checked and upgraded);
- :mod:`~robomem.kb.store`: :class:`MotionKB`.

The names of the learning pipeline (:func:`~robomem.learn.learn`,
:func:`~robomem.learn.task_kind`, :class:`~robomem.learn.LearnedGroup`, …) moved to
:mod:`robomem.learn`; imported from here they still work for one release, with a
:class:`DeprecationWarning` (and :mod:`robomem.learn` is imported only then, when one of
them is asked for).
"""

from __future__ import annotations

import warnings
from importlib import import_module
from typing import Any

from robomem.kb.codec import export_record
from robomem.kb.query import UnknownKeyError
from robomem.kb.query import check_point as check_point
from robomem.kb.schema import EXPORT_VERSION, KB_FORMAT, SCHEMA_VERSION
from robomem.kb.schema import MIGRATIONS as MIGRATIONS
from robomem.kb.schema import Migration as Migration
from robomem.kb.store import MotionKB
from robomem.kb.values import Candidate, MotionEntry, MotionSummary, StoredMotion

__all__ = [
    "EXPORT_VERSION",
    "KB_FORMAT",
    "SCHEMA_VERSION",
    "Candidate",
    "MotionEntry",
    "MotionKB",
    "MotionSummary",
    "StoredMotion",
    "UnknownKeyError",
    "export_record",
]

# Names that moved to robomem.learn (issue 23): importable from here, with a warning, for
# one release. Imported when asked for, so that importing robomem.kb never imports the
# learning pipeline (nor the clustering and averaging it uses).
_MOVED = frozenset(
    {
        "Clusterer",
        "LearnReport",
        "LearnedGroup",
        "NoisePolicy",
        "OutcomeFilter",
        "check_clustering",
        "group_episodes",
        "learn",
        "task_kind",
    }
)


def __getattr__(name: str) -> Any:
    if name in _MOVED:
        warnings.warn(
            f"robomem.kb.{name} moved to robomem.learn.{name}; import it from there "
            "(the old path goes in the next release)",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(import_module("robomem.learn"), name)
    raise AttributeError(f"module 'robomem.kb' has no attribute {name!r}")
