"""The nouns of robomem: tasks from task logs, trajectories from motion logs, and the
stereotypes (:class:`Stereotype`) that :mod:`robomem.average` makes of trajectories and
:mod:`robomem.kb` stores.

All values are immutable. Times are float64 seconds (unix seconds for real logs,
relative seconds where a simulation log has them); positions are metres; orientations
are unit quaternions in ROS order ``(x, y, z, w)``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field, fields
from types import MappingProxyType
from typing import Any

import numpy as np
import numpy.typing as npt

from robomem._json import plain_json
from robomem.errors import UsageError

__all__ = ["Outcome", "Stereotype", "Task", "Trajectory", "outcome_label"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Outcome:
    """How a task ended.

    Attributes
    ----------
    succeeded : bool or None
        False when a failure was raised inside the task and not recovered, as
        CRAM logs it (``eventFailure``), or when the log says ``taskSuccess false``.
        None when nothing says how it ended (an episode cut from a motion log by a
        time window): the outcome is unknown, :attr:`label` ``"unknown"``.
    failures : tuple of str
        The failure classes seen inside the task, raised or caught
        (``ManipulationPoseUnreachable``, ``ObjectNotFound`` …), in log order,
        without repeats.
    escaped : tuple of str
        The failure classes that escaped the task, i.e. why it failed: raised in it
        or below and caught neither by it nor on the way up to it (the outcome rule
        of :mod:`robomem.io.knowrob`), in the order of ``failures``. A subset of
        ``failures``; always empty when the task succeeded. A failed task with no
        escaped class failed for a reason the log does not name (``taskSuccess
        false``, or an outcome made by hand).

    Raises
    ------
    UsageError
        ``escaped`` names a class that is not in ``failures``, or is not empty
        although the task did not fail.
    """

    succeeded: bool | None
    failures: tuple[str, ...] = ()
    escaped: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        stray = [name for name in self.escaped if name not in self.failures]
        if stray:
            raise UsageError(
                f"escaped failure classes {stray} are not among the failures {list(self.failures)}"
            )
        if self.succeeded is not False and self.escaped:
            what = "succeeded" if self.succeeded else "has an unknown outcome"
            raise UsageError(
                f"a task that {what} has no escaped failures, got {list(self.escaped)}"
            )

    @classmethod
    def unknown(cls) -> Outcome:
        """The outcome of a task nothing says the end of: ``Outcome(succeeded=None)``."""
        return cls(succeeded=None)

    @property
    def known(self) -> bool:
        """Whether the outcome is known (``succeeded`` is True or False)."""
        return self.succeeded is not None

    @property
    def label(self) -> str:
        """``"succeeded"``, ``"failed"`` or ``"unknown"``."""
        if self.succeeded is None:
            return "unknown"
        return "succeeded" if self.succeeded else "failed"

    @property
    def recovered(self) -> tuple[str, ...]:
        """The failure classes caught inside the task: ``failures`` not in ``escaped``.

        A class both caught once and escaping another time counts as escaped only.
        """
        return tuple(name for name in self.failures if name not in self.escaped)


@dataclass(frozen=True, slots=True)
class Task:
    """One task (an action) from a task log.

    Attributes
    ----------
    id : str
        The individual's local name, e.g. ``CRAMAction_487HDNIf``.
    type : str
        Its ``rdf:type`` local name, e.g. ``CRAMAction``.
    context : str or None
        ``taskContext``, e.g. ``GRASP``.
    start, end : float
        Seconds (unix seconds, or relative seconds in simulation logs).
    goal_context : str or None
        ``goalContext`` where the log has one.
    parent : str or None
        The id of the task that lists this one as a ``subAction``.
    subtasks : tuple of str
        Ids of the ``subAction`` children, in log order.
    previous, next : str or None
        ``previousAction`` / ``nextAction``.
    objects : tuple of str
        ``objectActedOn`` designator ids.
    perception_requests, perception_results : tuple of str
        Designator ids of ``perceptionRequest`` / ``perceptionResult``.
    outcome : Outcome
        Succeeded, or failed with the failure classes seen inside the task.
    source : str
        The log file it came from.
    """

    id: str
    type: str
    context: str | None
    start: float
    end: float
    outcome: Outcome
    source: str = ""
    goal_context: str | None = None
    parent: str | None = None
    subtasks: tuple[str, ...] = ()
    previous: str | None = None
    next: str | None = None
    objects: tuple[str, ...] = ()
    perception_requests: tuple[str, ...] = ()
    perception_results: tuple[str, ...] = ()

    @property
    def duration(self) -> float:
        """``end - start`` in seconds."""
        return self.end - self.start


def outcome_label(meta: Mapping[str, Any]) -> str:
    """The outcome an episode's ``meta["outcome"]`` records, as one string.

    ``"succeeded"`` or ``"failed"`` from those strings, a boolean, or a mapping with a
    boolean ``"succeeded"`` entry; ``"unknown"`` when the entry is missing, None,
    ``"unknown"`` or a mapping without that boolean; any other string as it is.

    Examples
    --------
    >>> outcome_label({"outcome": True}), outcome_label({}), outcome_label({"outcome": "failed"})
    ('succeeded', 'unknown', 'failed')
    """
    value = meta.get("outcome")
    if isinstance(value, str):
        return value
    if isinstance(value, Mapping):
        value = value.get("succeeded")
    if isinstance(value, bool):
        return "succeeded" if value else "failed"
    return "unknown"


def _readonly(array: npt.ArrayLike, name: str, width: int | None) -> FloatArray:
    out = np.array(array, dtype=np.float64, copy=True)
    if width is None:
        if out.ndim != 1:
            raise UsageError(f"{name} must have shape (n_points,), got {out.shape}")
    elif out.ndim != 2 or out.shape[1] != width:
        raise UsageError(f"{name} must have shape (n_points, {width}), got {out.shape}")
    if not np.all(np.isfinite(out)):
        raise UsageError(f"{name} contains NaN or infinity")
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)
class Trajectory:
    """The motion of one frame, expressed in a reference frame, over time.

    Parameters
    ----------
    times : array_like of shape (n_points,)
        Seconds, strictly increasing.
    positions : array_like of shape (n_points, 3)
        Metres.
    orientations : array_like of shape (n_points, 4), optional
        Unit quaternions ``(x, y, z, w)``.
    frame : str
        The moving frame, e.g. ``r_wrist_roll_link``.
    reference : str
        The frame the positions are expressed in, e.g. ``base_link``.
    meta : mapping
        What is known of the episode: task id, type, context, start, end, outcome,
        objects, source files. Values are JSON-compatible.
    """

    times: FloatArray
    positions: FloatArray
    orientations: FloatArray | None = None
    frame: str = ""
    reference: str = ""
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        times = _readonly(self.times, "times", None)
        positions = _readonly(self.positions, "positions", 3)
        if positions.shape[0] != times.shape[0]:
            raise UsageError(
                f"positions has {positions.shape[0]} points but times has {times.shape[0]}"
            )
        if times.size > 1 and not np.all(np.diff(times) > 0):
            raise UsageError("times must be strictly increasing")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "positions", positions)
        if self.orientations is not None:
            quats = _readonly(self.orientations, "orientations", 4)
            if quats.shape[0] != times.shape[0]:
                raise UsageError(
                    f"orientations has {quats.shape[0]} points but times has {times.shape[0]}"
                )
            norms = np.linalg.norm(quats, axis=1)
            if norms.size and not np.allclose(norms, 1.0, atol=1e-6):
                worst = float(norms[np.argmax(np.abs(norms - 1.0))])
                raise UsageError(f"orientations must be unit quaternions (a norm is {worst:.6g})")
            object.__setattr__(self, "orientations", quats)
        object.__setattr__(self, "meta", MappingProxyType(dict(self.meta)))

    def __len__(self) -> int:
        return int(self.times.shape[0])

    @property
    def duration(self) -> float:
        """Seconds from the first point to the last (0 for fewer than two points)."""
        return float(self.times[-1] - self.times[0]) if len(self) > 1 else 0.0

    @property
    def length(self) -> float:
        """Path length in metres."""
        if len(self) < 2:
            return 0.0
        return float(np.sum(np.linalg.norm(np.diff(self.positions, axis=0), axis=1)))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Trajectory):
            return NotImplemented
        same_quats = (self.orientations is None and other.orientations is None) or (
            self.orientations is not None
            and other.orientations is not None
            and np.array_equal(self.orientations, other.orientations)
        )
        return (
            self.frame == other.frame
            and self.reference == other.reference
            and np.array_equal(self.times, other.times)
            and np.array_equal(self.positions, other.positions)
            and same_quats
            and _meta_equal(self.meta, other.meta)
        )

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        task = self.meta.get("task_id", "")
        return (
            f"Trajectory({self.frame!r} in {self.reference!r}, {len(self)} points, "
            f"{self.duration:.3f} s{', task ' + str(task) if task else ''})"
        )


def _meta_equal(a: Mapping[str, Any], b: Mapping[str, Any]) -> bool:
    if a.keys() != b.keys():
        return False
    for key in a:
        x, y = a[key], b[key]
        if isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y):
            continue
        if x != y:
            return False
    return True


@dataclass(frozen=True, eq=False)
class Stereotype:
    """A stereotypical motion: the average of a cluster of members.

    Attributes
    ----------
    times : ndarray of shape (n,)
        Seconds from the start, strictly increasing, ``times[0] == 0`` for "union",
        "stretch", "warp" and "curve".
    positions : ndarray of shape (n, d)
        The average motion (``d = 3`` for trajectories).
    orientations : ndarray of shape (n, 4) or None
        Mean unit quaternions ``(x, y, z, w)``, signs consistent from point to point;
        ``None`` unless every member has orientations.
    std : ndarray of shape (n, d)
        The members' (weighted) standard deviation about the mean, per coordinate.
    tube_radius : ndarray of shape (n,)
        At each point, the least radius within which members of total weight at least
        ``coverage`` of all lie (each member represented by its point at that time, or
        in DBA and "curve" by the mean of its points aligned to it).
    coverage : float
        The fraction ``tube_radius`` covers.
    member_ids : tuple of str
        Each member's ``meta["task_id"]``, or its index for arrays.
    method : str
        ``"union"``, ``"stretch"``, ``"dba"``, ``"warp"`` or ``"curve"``.
    params : mapping
        The parameters that produced it (and, for DBA, "warp" and "curve",
        ``iterations``, ``converged`` and the objective ``history``).
    success_rate : float or None
        The (unweighted) fraction of members whose outcome is ``"succeeded"``, among
        the members whose outcome is known (:func:`robomem.model.outcome_label`
        ``"succeeded"`` or ``"failed"``); ``None`` if none is.
    frame, reference : str
        The members' frames, if they all agree (else ``""``).
    processing : tuple of mapping
        What :func:`~robomem.average.smooth` and :func:`~robomem.average.simplify` did to
        it, in order.
    """

    times: FloatArray
    positions: FloatArray
    orientations: FloatArray | None
    std: FloatArray
    tube_radius: FloatArray
    coverage: float
    member_ids: tuple[str, ...]
    method: str
    params: Mapping[str, Any] = field(default_factory=dict)
    success_rate: float | None = None
    frame: str = ""
    reference: str = ""
    processing: tuple[Mapping[str, Any], ...] = ()

    def __post_init__(self) -> None:
        # A value, like Trajectory: read-only copies that no caller can change under it.
        for name in ("times", "positions", "std", "tube_radius", "orientations"):
            value = getattr(self, name)
            if value is not None:
                value = np.array(value, dtype=np.float64, copy=True)
                value.flags.writeable = False
                object.__setattr__(self, name, value)
        n = self.times.shape[0]
        for name in ("positions", "std", "tube_radius", "orientations"):
            value = getattr(self, name)
            if value is not None and value.shape[0] != n:
                raise UsageError(f"{name} has {value.shape[0]} points, times has {n}")
        if n > 1 and not np.all(np.diff(self.times) > 0):
            raise UsageError("a stereotype's times must be strictly increasing")
        object.__setattr__(self, "params", MappingProxyType(dict(self.params)))

    def _replaced(self, **changes: Any) -> Stereotype:
        """This stereotype with some fields replaced, without copies or checks (the new
        values as :meth:`_trusted` requires them): for hot paths only (``adapt``)."""
        names = _STEREOTYPE_FIELDS
        obj = object.__new__(type(self))
        own = self.__dict__
        obj.__dict__.update({name: own[name] for name in names})  # fields only, no caches
        for name, value in changes.items():
            if name not in names:
                raise TypeError(f"Stereotype has no field {name!r}")
            obj.__dict__[name] = value
        return obj

    @classmethod
    def _trusted(cls, **values: Any) -> Stereotype:
        """A stereotype of values the library made itself, without copies or checks.

        For hot paths only (a KB's decode, :func:`robomem.recall.adapt`): every array
        must already be a read-only float64 array that nothing else writes (a view of
        ``bytes``, or a fresh array made read-only), of consistent lengths, ``times``
        strictly increasing; ``params`` a read-only mapping. Missing fields take their
        defaults.
        """
        obj = object.__new__(cls)
        for f in fields(cls):
            if f.name in values:
                value = values.pop(f.name)
            elif f.default is not MISSING:
                value = f.default
            elif f.default_factory is not MISSING:
                value = f.default_factory()
            else:
                raise TypeError(f"Stereotype needs the field {f.name!r}")
            object.__setattr__(obj, f.name, value)
        if values:
            raise TypeError(f"Stereotype has no field {sorted(values)[0]!r}")
        if not isinstance(obj.params, MappingProxyType):
            object.__setattr__(obj, "params", MappingProxyType(dict(obj.params)))
        return obj

    def __len__(self) -> int:
        return int(self.times.shape[0])

    @property
    def start(self) -> FloatArray:
        """The first point."""
        return np.asarray(self.positions[0], dtype=np.float64)

    @property
    def end(self) -> FloatArray:
        """The last point."""
        return np.asarray(self.positions[-1], dtype=np.float64)

    @property
    def delta(self) -> float:
        """``|end − start|``: how far the motion goes, start to end."""
        return float(np.linalg.norm(self.end - self.start))

    @property
    def duration(self) -> float:
        """Seconds from the first point to the last."""
        return float(self.times[-1] - self.times[0])

    def as_trajectory(self) -> Trajectory:
        """The stereotype as a :class:`~robomem.model.Trajectory` (3-D positions only)."""
        if self.positions.shape[1] != 3:
            raise UsageError(
                f"a Trajectory is 3-D, this stereotype has {self.positions.shape[1]} dimensions"
            )
        return Trajectory(
            self.times,
            self.positions,
            self.orientations,
            frame=self.frame,
            reference=self.reference,
            meta={
                "stereotype": self.method,
                "members": list(self.member_ids),
                "success_rate": self.success_rate,
            },
        )

    def to_dict(self) -> dict[str, Any]:
        """The stereotype as plain JSON values, for :meth:`from_dict` to read back.

        Arrays become nested lists of floats (``positions`` a list of ``n`` rows of
        ``d`` numbers), ``orientations`` is ``None`` or ``n`` rows of 4, the mappings of
        ``params`` and ``processing`` become dicts. JSON (``json.dumps``) then carries
        every float exactly, so ``from_dict(json.loads(json.dumps(s.to_dict())))``
        equals ``s`` bit for bit; tuples inside ``params`` come back as lists.

        Raises
        ------
        UsageError
            An array holds NaN or infinity, or ``params`` / ``processing`` hold
            something JSON cannot carry exactly (named, e.g. ``params['weights'][2]``).

        Examples
        --------
        >>> from robomem.average import stereotype
        >>> s = stereotype([np.zeros((2, 3)), np.ones((2, 3))], "union")
        >>> d = s.to_dict()
        >>> d["positions"], d["member_ids"]
        ([[0.5, 0.5, 0.5], [0.5, 0.5, 0.5]], ['0', '1'])
        >>> Stereotype.from_dict(d).positions.tolist() == s.positions.tolist()
        True
        """

        def rows(name: str) -> Any:
            array = getattr(self, name)
            if array is None:
                return None
            if not np.all(np.isfinite(array)):
                raise UsageError(f"{name} holds NaN or infinity: JSON holds finite numbers only")
            return np.asarray(array, dtype=np.float64).tolist()

        return {
            "times": rows("times"),
            "positions": rows("positions"),
            "orientations": rows("orientations"),
            "std": rows("std"),
            "tube_radius": rows("tube_radius"),
            "coverage": plain_json(self.coverage, "coverage"),
            "member_ids": [str(m) for m in self.member_ids],
            "method": self.method,
            "params": plain_json(self.params, "params"),
            "success_rate": plain_json(self.success_rate, "success_rate"),
            "frame": self.frame,
            "reference": self.reference,
            "processing": plain_json(list(self.processing), "processing"),
        }

    @classmethod
    def from_dict(cls, data: Any, *, source: str | None = None, location: str = "$") -> Stereotype:
        """The stereotype that :meth:`to_dict` made ``data`` from, validated.

        Parameters
        ----------
        data : mapping
            Plain JSON values: the keys :meth:`to_dict` writes (``orientations``,
            ``params``, ``success_rate``, ``frame``, ``reference`` and ``processing``
            may be left out; no other key is allowed).
        source : str, optional
            The file ``data`` came from, for error messages.
        location : str
            Where ``data`` sits in it, as a JSON path (``$.motions[3].stereotype``);
            errors name the element below it, e.g. ``$.motions[3].stereotype.times[7]``.

        Raises
        ------
        RecordError
            A missing or unknown key, a value of the wrong type, an array of the wrong
            shape or holding something other than finite numbers, times that do not
            strictly increase, points counts that disagree. The error's ``location``
            is the JSON path of the element.
        """
        from robomem.errors import RecordError

        def fail(where: str, message: str) -> RecordError:
            return RecordError(message, source=source, location=where)

        def number(value: Any, where: str) -> float:
            if type(value) is float or type(value) is int:  # not bool, not str
                out = float(value)
                if np.isfinite(out):
                    return out
            raise fail(where, f"expected a finite number, got {value!r}")

        def vector(value: Any, where: str) -> FloatArray:
            if not isinstance(value, list):
                raise fail(where, f"expected an array of numbers, got {type(value).__name__}")
            return np.array([number(v, f"{where}[{i}]") for i, v in enumerate(value)])

        def matrix(value: Any, where: str, width: int | None) -> FloatArray:
            if not isinstance(value, list) or not value:
                raise fail(where, "expected a non-empty array of arrays of numbers")
            first = value[0]
            expected = width if width is not None else len(first) if isinstance(first, list) else 0
            out = []
            for i, row in enumerate(value):
                if not isinstance(row, list) or len(row) != expected or not row:
                    what = f"{expected} numbers" if expected else "numbers"
                    raise fail(f"{where}[{i}]", f"expected an array of {what}, got {row!r:.60}")
                out.append([number(v, f"{where}[{i}][{j}]") for j, v in enumerate(row)])
            return np.array(out, dtype=np.float64)

        def text(value: Any, where: str) -> str:
            if not isinstance(value, str):
                raise fail(where, f"expected a string, got {value!r:.60}")
            return value

        def obj(value: Any, where: str) -> dict[str, Any]:
            if not isinstance(value, Mapping):
                raise fail(where, f"expected a JSON object, got {type(value).__name__}")
            return dict(value)

        d = obj(data, location)
        required = ("times", "positions", "std", "tube_radius", "coverage", "member_ids", "method")
        optional = ("orientations", "params", "success_rate", "frame", "reference", "processing")
        for key in required:
            if key not in d:
                raise fail(location, f"the stereotype has no {key!r}")
        unknown = sorted(set(d) - set(required) - set(optional))
        if unknown:
            raise fail(f"{location}.{unknown[0]}", f"unknown key (expected {', '.join(required)})")
        at = {key: f"{location}.{key}" for key in (*required, *optional)}
        times = vector(d["times"], at["times"])
        n = times.shape[0]
        if n == 0:
            raise fail(at["times"], "a stereotype has at least one point")
        bad = np.flatnonzero(np.diff(times) <= 0)
        if bad.size:
            raise fail(f"{at['times']}[{bad[0] + 1}]", "times must strictly increase")
        positions = matrix(d["positions"], at["positions"], None)
        dims = positions.shape[1]
        arrays: dict[str, FloatArray | None] = {
            "positions": positions,
            "orientations": None,
            "std": matrix(d["std"], at["std"], dims),
            "tube_radius": vector(d["tube_radius"], at["tube_radius"]),
        }
        if d.get("orientations") is not None:
            arrays["orientations"] = matrix(d["orientations"], at["orientations"], 4)
        for key, array in arrays.items():
            if array is not None and array.shape[0] != n:
                raise fail(at[key], f"has {array.shape[0]} points, times has {n}")
        coverage = number(d["coverage"], at["coverage"])
        if not 0.0 < coverage <= 1.0:
            raise fail(at["coverage"], f"expected a number in (0, 1], got {coverage!r}")
        ids = d["member_ids"]
        if not isinstance(ids, list):
            raise fail(at["member_ids"], "expected an array of strings")
        member_ids = tuple(text(v, f"{at['member_ids']}[{i}]") for i, v in enumerate(ids))
        success = d.get("success_rate")
        if success is not None:
            success = number(success, at["success_rate"])
            if not 0.0 <= success <= 1.0:
                raise fail(
                    at["success_rate"], f"expected null or a number in [0, 1], got {success}"
                )
        steps = d.get("processing", [])
        if not isinstance(steps, list):
            raise fail(at["processing"], "expected an array of objects")
        return cls(
            times=times,
            positions=positions,
            orientations=arrays["orientations"],
            std=np.asarray(arrays["std"]),
            tube_radius=np.asarray(arrays["tube_radius"]),
            coverage=coverage,
            member_ids=member_ids,
            method=text(d["method"], at["method"]),
            params=obj(d.get("params", {}), at["params"]),
            success_rate=success,
            frame=text(d.get("frame", ""), at["frame"]),
            reference=text(d.get("reference", ""), at["reference"]),
            processing=tuple(obj(step, f"{at['processing']}[{i}]") for i, step in enumerate(steps)),
        )

    def __repr__(self) -> str:
        return (
            f"Stereotype({self.method}, {len(self)} points, {self.duration:.3f} s, "
            f"delta {self.delta:.3f}, {len(self.member_ids)} members)"
        )


_STEREOTYPE_FIELDS = frozenset(f.name for f in fields(Stereotype))
"""The fields :meth:`Stereotype._replaced` copies (no cached attribute besides them)."""
