"""The motion the motion writers take: transforms in /tf messages, checked on construction.

Motion (:class:`MotionLog`)
    A list of ``/tf`` messages ``(stamp_ns, transforms)`` in time order, and the static
    edges, published once on ``/tf_static`` at the first message's stamp. Stamps are
    integer nanoseconds since the epoch; every transform of a message holds at the
    message's stamp (its header stamp). A transform is ``T(parent ← child)``: a
    translation in metres and a unit quaternion ``(x, y, z, w)``. Per edge
    ``(parent, child)`` the stamps increase strictly.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from robomem.io.writers.values import _UNIT_TOLERANCE, Quaternion, Vector3, _floats


@dataclass(frozen=True, slots=True)
class TransformSample:
    """One transform ``T(parent ← child)``, as one entry of a tf message.

    Attributes
    ----------
    parent, child : str
        Frame names without a leading ``/`` (the tf.json writer adds it).
    translation : tuple of 3 float
        Metres: the child's origin in the parent frame.
    rotation : tuple of 4 float
        The unit quaternion ``(x, y, z, w)`` rotating child axes into the parent's.

    Raises
    ------
    ValueError
        On construction, if a frame name is empty, starts with ``/`` or equals the
        other, or a value is missing or not finite. (The unit norm is checked by
        :class:`MotionLog`, which knows the stamp.)
    """

    parent: str
    child: str
    translation: Vector3
    rotation: Quaternion

    def __post_init__(self) -> None:
        edge = self.edge
        for name in (self.parent, self.child):
            if not isinstance(name, str) or not name or name.startswith("/") or name.isspace():
                raise ValueError(
                    f"edge {edge}: frame names must be non-empty and without a leading '/', "
                    f"got {name!r}"
                )
        if self.parent == self.child:
            raise ValueError(f"edge {edge}: a frame cannot be its own parent")
        # Normalise lists, ints and numpy scalars to tuples of Python floats.
        where = f"edge {edge}"
        object.__setattr__(self, "translation", _floats(self.translation, 3, "translation", where))
        object.__setattr__(self, "rotation", _floats(self.rotation, 4, "rotation", where))

    @property
    def edge(self) -> str:
        """``"parent -> child"``, as error messages name the edge."""
        return f"{self.parent} -> {self.child}"


@dataclass(frozen=True, slots=True)
class MotionLog:
    """A motion log: static edges and /tf messages in time order.

    Attributes
    ----------
    static : tuple of TransformSample
        Published once on ``/tf_static``, at the first message's stamp.
    messages : tuple of (int, tuple of TransformSample)
        ``/tf`` messages ``(stamp_ns, transforms)``: integer nanoseconds since the epoch,
        non-decreasing from message to message.

    Raises
    ------
    ValueError
        On construction (see :meth:`check`).

    Examples
    --------
    >>> edge = TransformSample("map", "base", (1.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    >>> log = MotionLog(static=(), messages=((1_000_000_000, (edge,)),))
    >>> log.n_transforms
    1
    """

    static: tuple[TransformSample, ...]
    messages: tuple[tuple[int, tuple[TransformSample, ...]], ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "static", tuple(self.static))
        object.__setattr__(
            self,
            "messages",
            tuple((_stamp(stamp), tuple(items)) for stamp, items in self.messages),
        )
        self.check()

    @property
    def n_transforms(self) -> int:
        """How many transforms, static ones included."""
        return len(self.static) + sum(len(items) for _, items in self.messages)

    @property
    def static_stamp(self) -> int | None:
        """The stamp of the /tf_static message (the first /tf stamp), or None if empty."""
        return self.messages[0][0] if self.messages else None

    def check(self) -> None:
        """Validate the log.

        Raises
        ------
        ValueError
            Naming the edge and the stamp: a stamp that is not a non-negative integer,
            messages out of time order, an empty message, a stamp that does not increase
            strictly on its edge (a repeated edge in one message included), a
            quaternion whose norm is off 1 by more than 1e-9, a static edge given twice,
            or static edges without any message to take the stamp from.
        """
        for item in self.static:
            if not isinstance(item, TransformSample):
                raise ValueError(f"static: expected TransformSample, got {type(item).__name__}")
        if self.static and not self.messages:
            raise ValueError("static edges need at least one /tf message to take its stamp")
        last: dict[tuple[str, str], int] = {}
        previous = -1
        for stamp, items in self.messages:
            if isinstance(stamp, bool) or not isinstance(stamp, int) or stamp < 0:
                raise ValueError(f"message stamp {stamp!r}: expected a non-negative int of ns")
            if not items:
                raise ValueError(f"message at stamp {stamp} ns has no transforms")
            if stamp < previous:
                raise ValueError(
                    f"edge {items[0].edge} at stamp {stamp} ns: messages out of time order "
                    f"(the previous message is at {previous} ns)"
                )
            previous = stamp
            for item in items:
                if not isinstance(item, TransformSample):
                    raise ValueError(
                        f"message at stamp {stamp} ns: expected TransformSample, "
                        f"got {type(item).__name__}"
                    )
                key = (item.parent, item.child)
                before = last.get(key)
                if before is not None and stamp <= before:
                    raise ValueError(
                        f"edge {item.edge} at stamp {stamp} ns: stamps must increase strictly "
                        f"on an edge (previous {before} ns)"
                    )
                last[key] = stamp
                _check_unit(item, stamp)
        stamp0 = self.static_stamp
        seen: set[tuple[str, str]] = set()
        for item in self.static:
            key = (item.parent, item.child)
            if key in seen:
                raise ValueError(f"edge {item.edge} (static, stamp {stamp0} ns): given twice")
            seen.add(key)
            _check_unit(item, stamp0)

    def _all(self) -> Iterator[tuple[str, int, tuple[TransformSample, ...]]]:
        """(topic, stamp, transforms) in publishing order: /tf_static first."""
        if self.static and self.messages:
            yield "/tf_static", self.messages[0][0], self.static
        for stamp, items in self.messages:
            yield "/tf", stamp, items


def _stamp(stamp: Any) -> Any:
    """Integers of any kind (numpy's included) as int; anything else left for check()."""
    if isinstance(stamp, bool):
        return stamp
    try:
        return operator.index(stamp)
    except TypeError:
        return stamp


def _check_unit(item: TransformSample, stamp: int | None) -> None:
    norm = math.sqrt(math.fsum(v * v for v in item.rotation))
    if abs(norm - 1.0) > _UNIT_TOLERANCE:
        raise ValueError(
            f"edge {item.edge} at stamp {stamp} ns: rotation {item.rotation!r} is not a unit "
            f"quaternion (norm {norm!r})"
        )
