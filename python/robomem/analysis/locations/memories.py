"""Memories: the sightings and manipulations of a set of task logs, in time order.

:meth:`Memories.from_logs` merges what :func:`robomem.io.sightings.read_sightings` read
from each log; :meth:`Memories.before` restricts them to a time.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

from robomem.errors import UsageError
from robomem.io.sightings import Manipulation, Sighting, SightingLog


@dataclass(frozen=True)
class Memories:
    """Sightings and manipulations of a set of task logs, in time order.

    Attributes
    ----------
    sightings : tuple of Sighting
        By time (ties: by the order of the logs, then of the log).
    manipulations : tuple of Manipulation
        By start.
    logs : tuple of SightingLog
        One per task log read, in the order read (empty when built from values).
    """

    sightings: tuple[Sighting, ...]
    manipulations: tuple[Manipulation, ...] = ()
    logs: tuple[SightingLog, ...] = ()

    @classmethod
    def from_logs(cls, logs: Iterable[SightingLog]) -> Memories:
        """Merge the logs' sightings and manipulations (stable sort by time).

        Parameters
        ----------
        logs : iterable of SightingLog

        Returns
        -------
        Memories
        """
        logs = tuple(logs)
        sightings = sorted((s for log in logs for s in log.sightings), key=lambda s: s.time)
        manipulations = sorted(
            (m for log in logs for m in log.manipulations), key=lambda m: m.start
        )
        return cls(tuple(sightings), tuple(manipulations), logs)

    @property
    def sources(self) -> tuple[str, ...]:
        """The task logs, in the order read."""
        return tuple(log.source for log in self.logs)

    def before(self, at: float | None) -> Memories:
        """The memories up to ``at`` seconds: sightings at or before it, manipulations
        started at or before it (all of them for ``None``).

        Parameters
        ----------
        at : float or None

        Returns
        -------
        Memories
        """
        if at is None:
            return self
        if not math.isfinite(at):
            raise UsageError(f"at must be finite seconds, got {at!r}")
        return Memories(
            tuple(s for s in self.sightings if s.time <= at),
            tuple(m for m in self.manipulations if m.start <= at),
            self.logs,
        )

    def kinds(self) -> list[str]:
        """The kinds seen, sorted."""
        return sorted({s.kind for s in self.sightings})
