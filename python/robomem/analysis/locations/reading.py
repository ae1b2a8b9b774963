"""Reading the memories of task logs, and the answer from them (:func:`where`).

:func:`find_task_logs` finds the ``*.owl`` files, :func:`read_memories` reads their
sightings (:class:`NoLocationsError` when none has a pose), :func:`where` reads and
suggests; the rules are in ``docs/locations.md`` ("Reading").
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import replace
from pathlib import Path
from typing import Any

from robomem._skips import SkipCounter, check_on_error, describe_skips
from robomem.analysis.locations.answer import Suggestion
from robomem.analysis.locations.memories import Memories
from robomem.analysis.locations.suggestions import suggest
from robomem.errors import FormatError, InputError, SourceNotFoundError, UsageError
from robomem.io.sightings import read_sightings


class NoLocationsError(InputError):
    """The memories hold no sighting with a pose: no locations can be learned."""


def find_task_logs(paths: Iterable[str | Path]) -> list[Path]:
    """Every ``*.owl`` file named or under the folders named, sorted per argument.

    Parameters
    ----------
    paths : iterable of str or Path
        Files (taken as they are) and folders (searched recursively).

    Returns
    -------
    list of Path
        Without repeats, in argument order; a folder's files sorted by path.

    Raises
    ------
    SourceNotFoundError
        If a path does not exist.
    FormatError
        If a folder holds no ``*.owl`` file.
    UsageError
        If no path is given.
    """
    found: list[Path] = []
    given = list(paths)
    if not given:
        raise UsageError("give at least one task log or folder of task logs")
    for item in given:
        path = Path(item)
        if not path.exists():
            raise SourceNotFoundError("no such file or folder", source=str(item))
        if path.is_dir():
            inside = sorted(p for p in path.rglob("*.owl") if p.is_file())
            if not inside:
                raise FormatError("no task log (*.owl) in this folder", source=str(item))
            found += inside
        else:
            found.append(path)
    return list(dict.fromkeys(found))


def read_memories(paths: Iterable[str | Path], *, on_error: str = "raise") -> Memories:
    """Read the sightings and manipulations of every task log under ``paths``.

    Parameters
    ----------
    paths : iterable of str or Path
        Task logs and folders of them (see :func:`find_task_logs`).
    on_error : {"raise", "skip"}
        Passed to :func:`~robomem.io.sightings.read_sightings`.

    Returns
    -------
    Memories

    Raises
    ------
    NoLocationsError
        If no log has a sighting with a pose, saying what each log holds, e.g.
        ``"…/cram_log.owl: 13 perception results, none with a pose: no locations can
        be learned"``. Raised rather than returned so that a caller (the CLI) cannot
        answer from nothing; it is an :class:`~robomem.errors.InputError`.
    SourceNotFoundError, FormatError, RecordError
        As :func:`find_task_logs` and :func:`~robomem.io.sightings.read_sightings`.
    """
    check_on_error(on_error)
    logs = [read_sightings(path, on_error=on_error) for path in find_task_logs(paths)]
    memories = Memories.from_logs(logs)
    if not memories.sightings:
        tail = "no locations can be learned"
        if len(logs) == 1:
            raise NoLocationsError(f"{logs[0].describe()}: {tail}", source=logs[0].source)
        described = "; ".join(f"{log.source}: {log.describe()}" for log in logs)
        raise NoLocationsError(f"{described}: {tail}")
    return memories


def where(
    paths: Iterable[str | Path],
    query: str,
    *,
    at: float | None = None,
    on_error: str = "raise",
    **options: Any,
) -> Suggestion:
    """Read the memories under ``paths`` and suggest where to search for ``query``.

    Parameters
    ----------
    paths : iterable of str or Path
        Task logs and folders of them.
    query : str
        An object or a kind (see :func:`suggest`).
    at : float, optional
        Use only the memories up to this time.
    on_error : {"raise", "skip"}
        For the readers.
    **options
        Keywords of :func:`suggest` (``same_place``, ``eps``, ``together`` …).

    Returns
    -------
    Suggestion
        ``.render()`` for people, ``.to_dict()`` for JSON.

    Raises
    ------
    NoLocationsError
        If no log has a sighting with a pose.
    """
    memories = read_memories(paths, on_error=on_error)
    skipped = SkipCounter()
    for log in memories.logs:
        skipped.merge(log.skipped)
    answer = suggest(memories, query, at=at, **options)
    if skipped:
        answer = replace(answer, notes=(*answer.notes, describe_skips(skipped.as_dict())))
    return answer
