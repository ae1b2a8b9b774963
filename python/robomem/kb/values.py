"""What a motion KB hands out and takes: a stored motion (:class:`StoredMotion`), its
summary without arrays (:class:`MotionSummary`), a query's candidate (:class:`Candidate`)
and the arguments of one motion to store (:class:`MotionEntry`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import NotRequired, Required, TypedDict

from robomem.model import Stereotype

__all__ = ["Candidate", "MotionEntry", "MotionSummary", "StoredMotion"]


@dataclass(frozen=True, eq=False)
class StoredMotion:
    """A stereotype as the KB holds it.

    Attributes
    ----------
    id : int
        Its row id, never reused.
    task, frame, reference, robot : str
        Its key.
    stereotype : Stereotype
        The motion, as it was stored (bit for bit).
    sources : tuple of str
        The logs its members came from.
    created : datetime
        When it was stored (UTC).
    """

    id: int
    task: str
    frame: str
    reference: str
    robot: str
    stereotype: Stereotype
    sources: tuple[str, ...]
    created: datetime

    def __repr__(self) -> str:
        return (
            f"StoredMotion({self.id}, {self.task!r}, {self.frame!r} in {self.reference!r}"
            f"{f', robot {self.robot!r}' if self.robot else ''}, {self.stereotype!r})"
        )


@dataclass(frozen=True)
class MotionSummary:
    """What :meth:`~robomem.kb.MotionKB.list` says of a stored motion, without reading
    its arrays."""

    id: int
    task: str
    frame: str
    reference: str
    robot: str
    delta: float
    start: tuple[float, float, float]
    end: tuple[float, float, float]
    n_points: int
    n_members: int
    method: str
    success_rate: float | None
    created: datetime


@dataclass(frozen=True, eq=False)
class Candidate:
    """A stored motion that a query found.

    Attributes
    ----------
    motion : StoredMotion
        The motion, with its arrays.
    score : float
        ``start_distance + end_distance`` (lower is better).
    delta : float
        The stored motion's ``|end − start|``.
    delta_difference : float
        ``|Δ − delta|`` for the query's ``Δ = |goal − start|``.
    start_distance, end_distance : float
        ``|s' − start|`` and ``|e' − goal|``.
    """

    motion: StoredMotion
    score: float
    delta: float
    delta_difference: float
    start_distance: float
    end_distance: float

    @property
    def id(self) -> int:
        """The stored motion's id."""
        return self.motion.id


class MotionEntry(TypedDict):
    """One motion for :meth:`~robomem.kb.MotionKB.add_many`: the arguments of
    :meth:`~robomem.kb.MotionKB.add`."""

    stereotype: Required[Stereotype]
    task: Required[str]
    frame: Required[str]
    reference: Required[str]
    robot: NotRequired[str]
    sources: NotRequired[Sequence[str]]
