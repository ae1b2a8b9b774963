"""The motion of a sample experiment: each joint group's piecewise minimum-jerk segments."""

from __future__ import annotations

import bisect
from collections.abc import Mapping
from dataclasses import dataclass

#: A joint group's configuration: its joint values, in the group's order.
Config = tuple[float, ...]


@dataclass(frozen=True, slots=True)
class _Segment:
    t0: float
    t1: float
    q0: Config
    q1: Config


class _Timeline:
    """Piecewise minimum-jerk motion of each joint group over relative seconds."""

    def __init__(self, initial: Mapping[str, Config]) -> None:
        self.initial = dict(initial)
        self.current = dict(initial)
        self.segments: dict[str, list[_Segment]] = {group: [] for group in initial}
        self._starts: dict[str, list[float]] = {group: [] for group in initial}

    def move(self, group: str, t0: float, duration: float, target: Config) -> float:
        segments = self.segments[group]
        if segments and t0 < segments[-1].t1:
            raise AssertionError(f"overlapping motions of {group}")  # a bug in the plan
        segments.append(_Segment(t0, t0 + duration, self.current[group], target))
        self._starts[group].append(t0)
        self.current[group] = target
        return t0 + duration

    def value(self, group: str, t: float) -> Config:
        position = bisect.bisect_right(self._starts[group], t) - 1
        if position < 0:
            return self.initial[group]
        segment = self.segments[group][position]
        if t >= segment.t1:
            return segment.q1
        s = (t - segment.t0) / (segment.t1 - segment.t0)
        blend = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
        return tuple(a + (b - a) * blend for a, b in zip(segment.q0, segment.q1, strict=True))

    def joints(self, t: float) -> dict[str, Config]:
        return {group: self.value(group, t) for group in self.current}
