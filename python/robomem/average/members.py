"""The members of an average, read and checked: times (from each member's start),
positions, orientations, weights, ids, success rate, frame and reference."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TypeAlias

import numpy as np
import numpy.typing as npt

from robomem.errors import UsageError
from robomem.model import Trajectory, outcome_label

FloatArray = npt.NDArray[np.float64]
Member: TypeAlias = "Trajectory | npt.ArrayLike"
"""A member: a :class:`~robomem.model.Trajectory`, or an array ``(n_points, d)``."""

_SUCCESS = "succeeded"


@dataclass(frozen=True)
class _Members:
    times: list[FloatArray]  # relative to each member's start
    positions: list[FloatArray]
    orientations: list[FloatArray] | None
    weights: FloatArray
    ids: tuple[str, ...]
    success_rate: float | None
    frame: str
    reference: str


def _members(
    members: Sequence[Member],
    times: Sequence[npt.ArrayLike] | None,
    weights: npt.ArrayLike | None,
) -> _Members:
    if isinstance(members, Trajectory) or len(members) == 0:
        raise UsageError("members must be a non-empty sequence of trajectories or arrays")
    if times is not None and len(times) != len(members):
        raise UsageError(f"times has {len(times)} entries for {len(members)} members")
    ts: list[FloatArray] = []
    ps: list[FloatArray] = []
    qs: list[FloatArray] | None = []
    ids: list[str] = []
    outcomes: list[bool] = []
    frames: set[str] = set()
    references: set[str] = set()
    for i, m in enumerate(members):
        if isinstance(m, Trajectory):
            if times is not None:
                raise UsageError(f"member {i} is a Trajectory: it has its own times")
            t, p = m.times, m.positions
            q = m.orientations
            ids.append(str(m.meta.get("task_id", i)))
            label = outcome_label(m.meta)
            if label in (_SUCCESS, "failed"):  # an unknown outcome is neither
                outcomes.append(label == _SUCCESS)
            frames.add(m.frame)
            references.add(m.reference)
        else:
            try:
                p = np.asarray(m, dtype=np.float64)
            except (TypeError, ValueError) as err:
                raise UsageError(f"member {i} is not an array of numbers: {err}") from None
            if p.ndim == 1:
                p = p[:, np.newaxis]
            if p.ndim != 2 or p.shape[0] == 0 or p.shape[1] == 0:
                raise UsageError(f"member {i} must have shape (n_points, d), got {p.shape}")
            if not np.all(np.isfinite(p)):
                raise UsageError(f"member {i} contains NaN or infinity")
            if times is None:
                t = np.arange(p.shape[0], dtype=np.float64)
            else:
                t = np.asarray(times[i], dtype=np.float64)
                if t.shape != (p.shape[0],):
                    raise UsageError(
                        f"times[{i}] has shape {t.shape}, member {i} has {p.shape[0]} points"
                    )
                if not np.all(np.isfinite(t)) or (t.size > 1 and not np.all(np.diff(t) > 0)):
                    raise UsageError(f"times[{i}] must be finite and strictly increasing")
            q = None
            ids.append(str(i))
            frames.add("")
            references.add("")
        if ps and p.shape[1] != ps[0].shape[1]:
            raise UsageError(
                f"member {i} has {p.shape[1]} dimensions, member 0 has {ps[0].shape[1]}"
            )
        ts.append(np.asarray(t - t[0], dtype=np.float64))
        ps.append(np.ascontiguousarray(p, dtype=np.float64))
        if q is None:
            qs = None
        elif qs is not None:
            qs.append(np.asarray(q, dtype=np.float64))
    if weights is None:
        w = np.ones(len(ps))
    else:
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != (len(ps),):
            raise UsageError(f"weights has shape {w.shape}, expected ({len(ps)},)")
        bad = np.flatnonzero(~(np.isfinite(w) & (w >= 0)))
        if bad.size:
            raise UsageError(f"weights[{bad[0]}] must be finite and >= 0, not {w[bad[0]]}")
        if not np.any(w > 0):
            raise UsageError("weights are all 0: no member to average")
    return _Members(
        times=ts,
        positions=ps,
        orientations=qs,
        weights=w,
        ids=tuple(ids),
        success_rate=float(np.mean(outcomes)) if outcomes else None,
        frame=frames.pop() if len(frames) == 1 else "",
        reference=references.pop() if len(references) == 1 else "",
    )
