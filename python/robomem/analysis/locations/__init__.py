"""Where objects are likely to be: search areas and companions learned from sightings.

Read what perception recorded in the task logs, and ask where to search::

    from robomem.analysis.locations import areas, dedupe, read_memories, suggest

    memories = read_memories(["home/"])  # every task log under home/
    answer = suggest(memories, "cup")  # .places, best first
    print(answer.render())  # one line per place, with why
    stays = dedupe(memories.sightings, memories.manipulations)
    found = areas(stays, "cup")  # the search areas of the kind, best first

``where(["home/"], "cup")`` does both steps. The world frame, the identities, stays,
search areas, companions, search suggestions and reading are defined in
``docs/locations.md``. The modules, each importing only those before it:

- :mod:`~robomem.analysis.locations.frames`: the world frame, the identities, shared
  checks.
- :mod:`~robomem.analysis.locations.memories`: :class:`Memories`, the sightings and
  manipulations of task logs.
- :mod:`~robomem.analysis.locations.stays`: :class:`Stay`, :class:`Stays`, :func:`dedupe`.
- :mod:`~robomem.analysis.locations.search_areas`: :class:`Area`, :func:`areas`.
- :mod:`~robomem.analysis.locations.cooccurrence`: :class:`Companion`,
  :class:`CoOccurrence`, :func:`companions`.
- :mod:`~robomem.analysis.locations.answer`: :class:`Place`, :class:`Suggestion`, and how
  they print.
- :mod:`~robomem.analysis.locations.evidence`: the places companion evidence points to.
- :mod:`~robomem.analysis.locations.suggestions`: :func:`suggest`.
- :mod:`~robomem.analysis.locations.reading`: :func:`find_task_logs`,
  :func:`read_memories`, :class:`NoLocationsError`, :func:`where`.
"""

from __future__ import annotations

from robomem.analysis.locations.answer import Place, Suggestion
from robomem.analysis.locations.cooccurrence import Companion, CoOccurrence, companions
from robomem.analysis.locations.frames import FloatArray as FloatArray
from robomem.analysis.locations.frames import Vector3 as Vector3
from robomem.analysis.locations.memories import Memories
from robomem.analysis.locations.reading import (
    NoLocationsError,
    find_task_logs,
    read_memories,
    where,
)
from robomem.analysis.locations.search_areas import Area, areas
from robomem.analysis.locations.stays import Stay, Stays, dedupe
from robomem.analysis.locations.suggestions import suggest

__all__ = [
    "Area",
    "CoOccurrence",
    "Companion",
    "Memories",
    "NoLocationsError",
    "Place",
    "Stay",
    "Stays",
    "Suggestion",
    "areas",
    "companions",
    "dedupe",
    "find_task_logs",
    "read_memories",
    "suggest",
    "where",
]
