"""The report's values: the recall tasks it is given and what it says of each group.

:class:`RecallTask` (and :func:`parse_recall_task`, one from six numbers),
:class:`ClusterRow` and :class:`RecallRow` (a row of the cluster and recall tables),
:class:`GroupReport` (one group) and :class:`Report` (what
:func:`robomem.report.build_report` wrote), and the names of the settings.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from robomem.errors import UsageError
from robomem.model import Trajectory

FloatArray = npt.NDArray[np.float64]

Clusterer = Literal["hdbscan", "dbscan"]
OutcomeFilter = Literal["succeeded", "failed", "unknown", "any"]
NoisePolicy = Literal["keep", "drop"]


@dataclass(frozen=True, eq=False)
class RecallTask:
    """A move to recall a motion for: from ``start`` to ``goal``.

    Attributes
    ----------
    start, goal : ndarray of shape (3,)
        In the group's reference frame.
    label : str
        How the report names it.
    actual : Trajectory or None
        What the robot did for it, when it comes from an episode (compared by DTW).
    """

    start: FloatArray
    goal: FloatArray
    label: str
    actual: Trajectory | None = None


@dataclass(frozen=True)
class ClusterRow:
    """One stored stereotype, as the cluster table shows it.

    Attributes
    ----------
    motion_id : int
        Its id in the KB.
    cluster : int
        Its number in the group (0, 1, … in id order: the order learn stored them).
    robot : str
        The KB's robot key.
    n_members : int
        ``len(member_ids)``, as the KB stores it.
    member_ids : tuple of str
        The members' task ids.
    resolved : int
        Members found among the episodes.
    success_rate : float or None
        As stored.
    delta : float
        ``|end − start|`` of the stereotype, metres.
    n_points : int
    duration : float
        Seconds.
    tube_mean, tube_max : float
        Mean and largest tube radius, metres.
    std_mean : float
        Mean over the points of the norm of the per-coordinate standard deviation, metres.
    method : str
    experiments : Mapping[str, int]
        Resolved members per experiment folder.
    """

    motion_id: int
    cluster: int
    robot: str
    n_members: int
    member_ids: tuple[str, ...]
    resolved: int
    success_rate: float | None
    delta: float
    n_points: int
    duration: float
    tube_mean: float
    tube_max: float
    std_mean: float
    method: str
    experiments: Mapping[str, int]


@dataclass(frozen=True)
class RecallRow:
    """One recall example: the task, the best candidate, and how adaptation moved it."""

    label: str
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    delta: float
    candidates: int
    motion_id: int | None
    score: float | None
    delta_difference: float | None
    max_shift: float | None
    dtw_before: float | None
    dtw_after: float | None
    held_out: bool = False  # the start and end of a held-out episode, not a given task


@dataclass(frozen=True)
class GroupReport:
    """What the report says of one group (task kind, frame, reference)."""

    number: int
    task: str
    frame: str
    reference: str
    episodes: int
    learned_from: int
    clusters: tuple[ClusterRow, ...]
    noise: tuple[str, ...]
    held_out: int
    unresolved: tuple[str, ...]
    recomputed_clusters: int | None
    agrees: bool | None
    agreement: str
    k: int | None
    k_distances: tuple[float, ...]
    eps: float | None
    recall: tuple[RecallRow, ...]


@dataclass(frozen=True)
class Report:
    """What :func:`build_report` wrote.

    Attributes
    ----------
    html : Path
        ``index.html``.
    json : Path
        ``report.json``.
    pngs : Mapping[str, Path]
        Figure name (``"1-trajectories"``, …, ``"timings"``) to its PNG file.
    groups : tuple of GroupReport
    timings : tuple of (stage, seconds, measured by)
    figures : Mapping[str, Any]
        The plotly figures by name (for inspection; the page embeds them).
    """

    html: Path
    json: Path
    pngs: Mapping[str, Path]
    groups: tuple[GroupReport, ...]
    timings: tuple[tuple[str, float, str], ...]
    figures: Mapping[str, Any] = field(default_factory=dict)


def parse_recall_task(text: str, label: str | None = None) -> RecallTask:
    """A task from six numbers ``SX SY SZ GX GY GZ`` (separated by commas or spaces).

    Examples
    --------
    >>> t = parse_recall_task("0.3,0,0.59, 0.45 -0.15 0.2")
    >>> t.start.tolist(), t.goal.tolist(), t.label
    ([0.3, 0.0, 0.59], [0.45, -0.15, 0.2], 'given (0.450, -0.150, 0.200)')
    """
    parts = [p for p in re.split(r"[,\s]+", text.strip()) if p]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != 6 or not all(math.isfinite(v) for v in values):
        raise UsageError(
            f"a recall task is six finite numbers, start then goal (SX SY SZ GX GY GZ), "
            f"got {text!r}"
        )
    start, goal = np.array(values[:3]), np.array(values[3:])
    name = label or "given ({:.3f}, {:.3f}, {:.3f})".format(*goal)
    return RecallTask(start=start, goal=goal, label=name)
