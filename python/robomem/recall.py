"""Recalling a remembered motion for a new start and goal: find, adapt, check.

:func:`recall` asks a :class:`~robomem.kb.MotionKB` for the stored stereotypes that fit
a move from ``start`` to ``goal`` (:meth:`~robomem.kb.MotionKB.query`), moves each onto
the new start and goal (:func:`adapt`), and, given a kinematic solver, keeps those the
robot can follow (:func:`robomem.kinematics.validate_path`, imported only when a solver is
given).

**Adaptation** (the seed's transformation). A stored motion ``P_0 … P_{n−1}`` starts at
``s = P_0`` and ends at ``e = P_{n−1}``. With the translations ``T_start = start − s``
and ``T_end = goal − e``, every point moves by

    ``P_i' = P_i + p_i · T_end + (1 − p_i) · T_start``

where ``p_i`` (:func:`progress`) is the fraction of the path's length covered at
``P_i``: ``p_i = L_i / L`` with ``L_i = Σ_{j<i} |P_{j+1} − P_j|`` and ``L = L_{n−1}``
(one cumulative pass; a path of zero length uses the index fraction ``i / (n − 1)``, and
a single point has ``p = 0``). The seed's four cases are this one formula: neither point
differs (both translations 0: unchanged), only the start (``T_end = 0``: the start moves
fully, the end not at all, the points between by ``1 − p_i``), only the end, or both.
The first and last points are then set to ``start`` and ``goal`` exactly (the formula
gives them up to rounding). Orientations, times, the spread and the tube are kept.

**Rotate, then blend** (``rotate=True``). First the motion is rotated about its start
``s`` by the minimal rotation ``R`` that turns the direction ``e − s`` into the
direction ``goal − start`` (about the axis ``(e − s) × (goal − start)``, by the angle
between them; by π about an axis perpendicular to ``e − s`` when they are opposite; no
rotation when either is shorter than :data:`MIN_DIRECTION` metres). Orientations turn
with it (``q_i' = q_R ⊗ q_i``). Then the same blend, from the rotated end. A rotation
keeps path lengths, so ``p_i`` is the same.

Which fits real motions better was measured by ``benches/bench_recall.py``
(leave-one-out on simulated GRASPs: the stereotype of the other episodes of a strategy,
adapted to the held-out episode's start and end, against it by DTW). Both bring it
about 30 % closer than the unadapted stereotype, and neither wins clearly: on the 12
bundled episodes the plain blend is closer (mean DTW 1.94 against 2.00; unadapted
2.85), on 83 freshly simulated ones rotating first is (2.39 against 2.43; unadapted
3.41), better on straight-down grasps and worse on the others. Rotating also turns the
gripper's orientation, which the episodes did not (the last orientation is 4–8° farther
from the held-out episode's). So ``rotate=False`` is the default.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, overload

import numpy as np
import numpy.typing as npt

from robomem import _core
from robomem.errors import UsageError
from robomem.kb import check_point
from robomem.model import Stereotype, Trajectory
from robomem.shapes.preprocess import progress

if TYPE_CHECKING:
    from robomem.kb import Candidate, MotionKB
    from robomem.kinematics import CollisionChecker, PathCheck, Reachability

__all__ = [
    "MIN_DIRECTION",
    "RecallResult",
    "Recalled",
    "adapt",
    "progress",
    "recall",
    "recall_json",
]

FloatArray = npt.NDArray[np.float64]

MIN_DIRECTION = 1e-9
"""Metres: a start-to-end distance below this has no direction to rotate."""


# --- adaptation --------------------------------------------------------------------------


def _minimal_rotation(u: FloatArray, v: FloatArray) -> FloatArray | None:
    """The rotation vector of the least rotation turning direction ``u`` into ``v``;
    None when either is too short to have a direction."""
    nu, nv = float(np.linalg.norm(u)), float(np.linalg.norm(v))
    if nu < MIN_DIRECTION or nv < MIN_DIRECTION:
        return None
    a, b = u / nu, v / nv
    axis = np.cross(a, b)
    sin = float(np.linalg.norm(axis))
    cos = float(np.clip(a @ b, -1.0, 1.0))
    angle = float(np.arctan2(sin, cos))
    if sin > 1e-12:
        return np.asarray(axis / sin * angle, dtype=np.float64)
    if cos > 0:
        return np.zeros(3)
    # Opposite: half a turn about an axis perpendicular to a (the least aligned basis axis).
    other = np.zeros(3)
    other[int(np.argmin(np.abs(a)))] = 1.0
    perpendicular = np.cross(a, other)
    return np.asarray(perpendicular / np.linalg.norm(perpendicular) * np.pi, dtype=np.float64)


def _rotation_parts(rotvec: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The matrix and the unit quaternion ``(x, y, z, w)`` of a rotation vector."""
    angle = float(np.linalg.norm(rotvec))
    if angle == 0.0:
        return np.eye(3), np.array([0.0, 0.0, 0.0, 1.0])
    k = rotvec / angle
    cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    matrix = np.eye(3) + np.sin(angle) * cross + (1.0 - np.cos(angle)) * (cross @ cross)
    quat = np.concatenate([k * np.sin(angle / 2), [np.cos(angle / 2)]])
    return matrix, quat


def _left_multiply(q: FloatArray, quats: FloatArray) -> FloatArray:
    """``q ⊗ quats[i]`` for every row (Hamilton product, ``(x, y, z, w)``)."""
    qv, qw = q[:3], q[3]
    bv, bw = quats[:, :3], quats[:, 3:]
    v = qw * bv + bw * qv + np.cross(qv, bv)
    w = qw * bw - (bv @ qv)[:, np.newaxis]
    return np.asarray(np.concatenate([v, w], axis=1), dtype=np.float64)


@overload
def adapt(
    motion: Stereotype, start: npt.ArrayLike, goal: npt.ArrayLike, *, rotate: bool = ...
) -> Stereotype: ...
@overload
def adapt(
    motion: Trajectory, start: npt.ArrayLike, goal: npt.ArrayLike, *, rotate: bool = ...
) -> Trajectory: ...
def adapt(
    motion: Stereotype | Trajectory,
    start: npt.ArrayLike,
    goal: npt.ArrayLike,
    *,
    rotate: bool = False,
) -> Stereotype | Trajectory:
    """``motion`` moved to begin at ``start`` and end at ``goal`` (module docstring).

    Parameters
    ----------
    motion : Stereotype or Trajectory
        A 3-D motion.
    start, goal : array_like of shape (3,)
        The new first and last points, finite.
    rotate : bool
        First rotate the motion about its start so that its start-to-end direction is
        ``goal − start`` (orientations too), then blend.

    Returns
    -------
    Stereotype or Trajectory
        Of the type given, with new positions (and orientations when rotated) and a
        report appended to ``processing`` (``meta["processing"]`` of a trajectory):
        ``{"step": "adapt", "start", "goal", "rotate", "rotation"`` (the rotation
        vector, radians, or None), ``"translation_start"``, ``"translation_end"``,
        ``"max_shift"`` (the farthest any point moved)``}``.

    Examples
    --------
    Only the end moves, by ``(0, 1, 0)``; the middle point, halfway along the path,
    moves half as far:

    >>> from robomem.model import Trajectory
    >>> path = Trajectory([0.0, 1.0, 2.0], [[0, 0, 0], [1, 0, 0], [2, 0, 0]])
    >>> adapt(path, [0, 0, 0], [2, 1, 0]).positions.tolist()
    [[0.0, 0.0, 0.0], [1.0, 0.5, 0.0], [2.0, 1.0, 0.0]]
    """
    if not isinstance(motion, Stereotype | Trajectory):
        raise UsageError(f"expected a Stereotype or a Trajectory, got {type(motion).__name__}")
    original = np.ascontiguousarray(motion.positions, dtype=np.float64)
    p = original
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] == 0:
        raise UsageError(f"adapt needs 3-D positions, got shape {p.shape}")
    new_start, new_goal = check_point(start, "start"), check_point(goal, "goal")
    quats = None if motion.orientations is None else np.array(motion.orientations)
    s = p[0].copy()
    rotvec = None
    if rotate:
        rotvec = _minimal_rotation(p[-1] - s, new_goal - new_start)
        if rotvec is not None:
            matrix, q_rot = _rotation_parts(rotvec)
            p = s + (p - s) @ matrix.T
            if quats is not None:
                quats = _left_multiply(q_rot, quats)
    t_start = new_start - s
    t_end = new_goal - p[-1]
    # the blend and the largest shift in one pass of the core, to the last bit what
    # p + frac * t_end + (1 - frac) * t_start with frac = progress(p) computes
    adapted, max_shift = _core.recall_blend(
        p, original, tuple(new_start.tolist()), tuple(new_goal.tolist())
    )
    report = {
        "step": "adapt",
        "start": new_start.tolist(),
        "goal": new_goal.tolist(),
        "rotate": bool(rotate),
        "rotation": None if rotvec is None else [float(v) for v in rotvec],
        "translation_start": t_start.tolist(),
        "translation_end": t_end.tolist(),
        "max_shift": max_shift,
    }
    if isinstance(motion, Stereotype):
        # New arrays of the motion's own lengths, made read-only here: the stereotype
        # needs no copy and no second check (its times are the motion's own).
        adapted.flags.writeable = False
        if quats is not None:
            quats.flags.writeable = False
        return motion._replaced(
            positions=adapted, orientations=quats, processing=(*motion.processing, report)
        )
    meta: dict[str, Any] = dict(motion.meta)
    meta["processing"] = [*meta.get("processing", []), report]
    return Trajectory(
        motion.times,
        adapted,
        quats,
        frame=motion.frame,
        reference=motion.reference,
        meta=meta,
    )


# --- recall ------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Recalled:
    """One recalled motion.

    Attributes
    ----------
    candidate : Candidate
        What the KB returned (the stored motion, its score, Δ, distances).
    motion : Stereotype
        The stored stereotype adapted to the start and goal.
    check : PathCheck or None
        The solver's verdict on ``motion``; None when no solver was given.
    """

    candidate: Candidate
    motion: Stereotype
    check: PathCheck | None

    @property
    def accepted(self) -> bool:
        """True without a check, else the check's verdict."""
        return self.check is None or bool(self.check.accepted)


class RecallResult(list[Recalled]):
    """The recalled motions the check accepted, best first (a list).

    Attributes
    ----------
    discarded : tuple of Recalled
        The candidates whose adapted motion the check rejected, best first, with their
        checks (why). Nothing is dropped silently: ``len(result) + len(result.discarded)``
        is the number of candidates the KB returned.
    """

    def __init__(self, kept: Iterable[Recalled], discarded: Iterable[Recalled] = ()) -> None:
        super().__init__(kept)
        self.discarded: tuple[Recalled, ...] = tuple(discarded)

    @property
    def considered(self) -> int:
        """Candidates returned by the KB: kept and discarded."""
        return len(self) + len(self.discarded)

    def summary(self) -> Mapping[str, int]:
        """``{"candidates": …, "accepted": …, "discarded": …}``."""
        return {
            "candidates": self.considered,
            "accepted": len(self),
            "discarded": len(self.discarded),
        }

    def __repr__(self) -> str:
        return f"RecallResult({len(self)} accepted, {len(self.discarded)} discarded)"


def recall(
    kb: MotionKB,
    start: npt.ArrayLike,
    goal: npt.ArrayLike,
    *,
    task: str,
    frame: str,
    reference: str | None = None,
    robot: str | None = None,
    eps_delta: float = 0.05,
    limit: int = 5,
    rotate: bool = False,
    solver: Reachability | None = None,
    collision: CollisionChecker | None = None,
    max_unreachable: float = 0.25,
    seed: npt.ArrayLike | None = None,
) -> RecallResult:
    """Motions for a move from ``start`` to ``goal``, remembered and adapted.

    The KB's candidates (:meth:`~robomem.kb.MotionKB.query` with ``task``, ``frame``,
    ``reference``, ``robot``, ``eps_delta``, ``limit``) are each adapted
    (:func:`adapt`, with ``rotate``). With a ``solver`` (a
    :class:`robomem.kinematics.Reachability`), each adapted path is checked
    (:func:`robomem.kinematics.validate_path` with ``collision``, ``max_unreachable``
    and ``seed``) and those not accepted move to :attr:`RecallResult.discarded`.

    Returns
    -------
    RecallResult
        The accepted, best first (all of them without a solver); ``.discarded`` the
        rest.

    Raises
    ------
    UsageError
        Bad coordinates or arguments, ``collision`` without a ``solver``.
    UnknownKeyError
        Nothing is stored under the key.
    """
    if solver is not None and not callable(getattr(solver, "solve", None)):
        raise UsageError(f"solver must have a solve() method, got {type(solver).__name__}")
    if collision is not None:
        if solver is None:
            raise UsageError("collision needs a solver: there are no joints to check without")
        if not callable(getattr(collision, "in_collision", None)):
            raise UsageError(
                f"collision must have an in_collision() method, got {type(collision).__name__}"
            )
    if not (0.0 <= float(max_unreachable) <= 1.0):
        raise UsageError(f"max_unreachable must be in [0, 1], not {max_unreachable!r}")
    s, g = check_point(start, "start"), check_point(goal, "goal")
    candidates = kb.query(
        s,
        g,
        task=task,
        frame=frame,
        reference=reference,
        robot=robot,
        eps_delta=eps_delta,
        limit=limit,
    )
    if solver is not None:
        from robomem.kinematics import validate_path
    kept: list[Recalled] = []
    discarded: list[Recalled] = []
    for candidate in candidates:
        adapted = adapt(candidate.motion.stereotype, s, g, rotate=rotate)
        check = None
        if solver is not None:
            check = validate_path(
                adapted.positions,
                solver,
                orientations=adapted.orientations,
                seed=seed,
                max_unreachable=float(max_unreachable),
                collision=collision,
            )
        item = Recalled(candidate=candidate, motion=adapted, check=check)
        (kept if item.accepted else discarded).append(item)
    return RecallResult(kept, discarded)


# --- the answer as JSON ------------------------------------------------------------------


def _recalled_record(rank: int, item: Any, *, arrays: bool = False) -> dict[str, Any]:
    def out(a: Any) -> Any:  # numpy arrays as they are (for orjson), or lists (for json)
        return a if arrays else a.tolist()

    c, m, st = item.candidate, item.candidate.motion, item.motion
    record: dict[str, Any] = {
        "rank": rank,
        "id": m.id,
        "score": c.score,
        "delta": c.delta,
        "delta_difference": c.delta_difference,
        "start_distance": c.start_distance,
        "end_distance": c.end_distance,
        "task": m.task,
        "frame": m.frame,
        "reference": m.reference,
        "robot": m.robot,
        "method": st.method,
        "member_ids": list(st.member_ids),
        "success_rate": st.success_rate,
        "sources": list(m.sources),
        "created": m.created.isoformat(),
        "path": {
            "times": out(st.times),
            "positions": out(st.positions),
            "orientations": None if st.orientations is None else out(st.orientations),
        },
    }
    if item.check is not None:
        record["check"] = {
            "accepted": bool(item.check.accepted),
            "unreachable_fraction": float(item.check.unreachable_fraction),
            "in_collision": int(item.check.in_collision),
            "seconds": float(item.check.seconds),
            "reachable": [bool(v) for v in item.check.reachable],
            "joints": None
            if not np.all(np.isfinite(item.check.joints))
            else out(item.check.joints),
        }
    return record


def recall_json(
    found: Any,
    task: str,
    frame: str,
    reference: str | None,
    robot: str | None,
    start: Any,
    goal: Any,
    eps_delta: float,
    rotate: bool,
    *,
    arrays: bool = False,
) -> dict[str, Any]:
    """What ``robomem recall --json`` prints (and ``POST /v1/recall`` answers); with
    ``arrays``, the paths stay numpy arrays (for an encoder that writes them, orjson)."""
    s, g = np.asarray(start, dtype=np.float64), np.asarray(goal, dtype=np.float64)
    return {
        "task": task,
        "frame": frame,
        "reference": reference,
        "robot": robot,
        "start": s.tolist(),
        "goal": g.tolist(),
        "delta": float(np.linalg.norm(g - s)),
        "eps_delta": eps_delta,
        "rotate": rotate,
        "candidates": [_recalled_record(k, r, arrays=arrays) for k, r in enumerate(found, 1)],
        "discarded": [_recalled_record(0, r, arrays=arrays) for r in found.discarded],
    }
