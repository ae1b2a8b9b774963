"""What the success model reads from an episode: its features, and the model's columns.

:func:`episode_features` reads one episode's :class:`EpisodeFeatures` (the object's
distance, bearing, height and kind, the approach cluster, the start) from its trajectory
and ``meta["object"]``; a :class:`Column` is one column of the model's feature matrix,
named after its feature group (:data:`FEATURE_GROUPS`). The features, the leakage rule
and what happens to missing features are defined in ``docs/prediction.md``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from robomem.analysis.outcomes import NONE
from robomem.errors import UsageError
from robomem.model import Trajectory

#: The feature groups, in column order.
FEATURE_GROUPS = ("object_pose", "object_kind", "approach", "start")
_POSE_COLUMNS = ("object_distance", "object_angle", "object_height")
_START_COLUMNS = ("start_x", "start_y", "start_z")
_ONE_HOT = {"object_kind": "kind", "approach": "approach"}

#: Why an episode that did not move is left out where the approach is a feature.
_LEAKAGE = "did not move (the leakage rule: the approach is a feature)"


@dataclass(frozen=True)
class EpisodeFeatures:
    """The features of one episode (``docs/prediction.md``), None where missing.

    Attributes
    ----------
    id : str
    succeeded : bool or None
        None for a situation to predict.
    approach : str
        The motion cluster label, ``"none"`` if it did not move.
    object_distance, object_angle, object_height : float or None
        Metres, degrees, metres.
    object_kind : str or None
    start : tuple of 3 float or None
    missing : str or None
        Why the object pose is missing, if it is.
    """

    id: str
    succeeded: bool | None
    approach: str
    object_distance: float | None = None
    object_angle: float | None = None
    object_height: float | None = None
    object_kind: str | None = None
    start: tuple[float, float, float] | None = None
    missing: str | None = None

    def has(self, group: str) -> bool:
        """Whether the episode has the feature group."""
        if group == "object_pose":
            return self.object_distance is not None
        if group == "object_kind":
            return self.object_kind is not None
        if group == "approach":
            return self.approach != NONE
        return self.start is not None


def _finite(value: Any) -> bool:
    return (
        not isinstance(value, bool)
        and isinstance(value, int | float | np.integer | np.floating)
        and math.isfinite(float(value))
    )


def episode_features(
    trajectory: Trajectory,
    approach: str,
    *,
    id: str = "",
    succeeded: bool | None = None,
) -> EpisodeFeatures:
    """Read the features of one episode from its trajectory and meta.

    Parameters
    ----------
    trajectory : Trajectory
        ``meta["object"]`` (optional) is ``{"kind", "position": [x, y, z], "frame", …}``.
    approach : str
        Its motion cluster label.
    id : str
    succeeded : bool, optional

    Returns
    -------
    EpisodeFeatures

    Raises
    ------
    UsageError
        ``meta["object"]`` is not a mapping, or its position is not three finite
        numbers (the message names the episode).

    Examples
    --------
    >>> from robomem.model import Trajectory
    >>> t = Trajectory([0.0, 1.0], [[0.3, 0.0, 0.5], [0.5, 0.5, 0.1]], reference="base",
    ...                meta={"object": {"kind": "cup", "position": [0.5, 0.5, 0.1],
    ...                                 "frame": "base"}})
    >>> f = episode_features(t, "0")
    >>> round(f.object_distance, 4), round(f.object_angle, 1), f.object_height, f.object_kind
    (0.7071, 45.0, 0.1, 'cup')
    """
    obj = trajectory.meta.get("object")
    start = tuple(float(v) for v in trajectory.positions[0]) if len(trajectory) else None
    where = f"episode {id!r}" if id else "the episode"
    if obj is None:
        return EpisodeFeatures(
            id, succeeded, approach, start=_xyz(start), missing="no meta['object']"
        )
    if not isinstance(obj, Mapping):
        raise UsageError(f"{where}: meta['object'] must be a mapping, not {type(obj).__name__}")
    kind = obj.get("kind")
    kind = kind if isinstance(kind, str) and kind else None
    position = obj.get("position")
    missing: str | None = None
    distance = angle = height = None
    if position is None:
        missing = "no meta['object'] position"
    elif not (
        isinstance(position, list | tuple) and len(position) == 3 and all(map(_finite, position))
    ):
        raise UsageError(
            f"{where}: meta['object']['position'] must be three finite numbers [x, y, z], "
            f"not {position!r:.80}"
        )
    else:
        frame = obj.get("frame")
        if (
            isinstance(frame, str)
            and frame
            and trajectory.reference
            and (frame.lstrip("/") != trajectory.reference.lstrip("/"))
        ):
            missing = f"object position in {frame!r}, not the reference {trajectory.reference!r}"
        else:
            x, y, z = (float(v) for v in position)
            distance = math.hypot(x, y)
            angle = math.degrees(math.atan2(y, x))
            if angle == -180.0:
                angle = 180.0
            height = z
    return EpisodeFeatures(
        id, succeeded, approach, distance, angle, height, kind, _xyz(start), missing
    )


def _xyz(values: tuple[float, ...] | None) -> tuple[float, float, float] | None:
    if values is None or len(values) != 3:
        return None
    return (values[0], values[1], values[2])


@dataclass(frozen=True)
class Column:
    """One column of the model's feature matrix.

    Attributes
    ----------
    name : str
        ``object_distance``, ``kind=cup``, ``approach=2``, ``start_x`` ….
    group : str
        One of :data:`FEATURE_GROUPS`.
    value : str or None
        The one-hot value (kind or cluster label), None for numbers.
    """

    name: str
    group: str
    value: str | None = None

    def of(self, f: EpisodeFeatures) -> float:
        """The column's value for an episode (0 where the group is missing)."""
        if self.group == "object_pose":
            v = getattr(f, self.name)
            return float(v) if v is not None else 0.0
        if self.group == "start":
            return f.start[_START_COLUMNS.index(self.name)] if f.start else 0.0
        if self.group == "object_kind":
            return 1.0 if f.object_kind == self.value else 0.0
        return 1.0 if f.approach == self.value else 0.0


def _columns(groups: Sequence[str], kinds: Sequence[str], labels: Sequence[str]) -> list[Column]:
    out: list[Column] = []
    for group in FEATURE_GROUPS:
        if group not in groups:
            continue
        if group == "object_pose":
            out += [Column(name, group) for name in _POSE_COLUMNS]
        elif group == "start":
            out += [Column(name, group) for name in _START_COLUMNS]
        elif group == "object_kind":
            out += [Column(f"kind={k}", group, k) for k in kinds]
        else:
            out += [Column(f"approach={c}", group, c) for c in labels]
    return out


def _label_order(label: str) -> tuple[int, int, str]:
    if label.isdigit():
        return (0, int(label), label)
    return (1, 0, label)
