"""Counting what was skipped, so that nothing is dropped silently.

A skip report maps a reason (``"malformed JSON"``) to ``(count, first_location)``,
the same shape the Rust core returns.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from robomem.errors import UsageError

__all__ = [
    "ON_ERROR_CHOICES",
    "SkipCounter",
    "check_on_error",
    "describe_incomplete",
    "describe_skips",
]

ON_ERROR_CHOICES = ("raise", "skip")

SkipReport = Mapping[str, tuple[int, str]]


def check_on_error(on_error: str) -> str:
    """Return ``on_error`` if it is ``"raise"`` or ``"skip"``, else raise UsageError."""
    if on_error not in ON_ERROR_CHOICES:
        raise UsageError(f"on_error must be 'raise' or 'skip', got {on_error!r}")
    return on_error


class SkipCounter:
    """Accumulates skipped records by reason, keeping the first location of each."""

    def __init__(self) -> None:
        self._counts: dict[str, list[int | str]] = {}

    def add(self, reason: str, location: str, count: int = 1) -> None:
        entry = self._counts.get(reason)
        if entry is None:
            self._counts[reason] = [count, location]
        else:
            entry[0] = int(entry[0]) + count

    def merge(self, report: SkipReport) -> None:
        for reason, (count, location) in report.items():
            self.add(reason, location, count)

    @property
    def total(self) -> int:
        return sum(int(entry[0]) for entry in self._counts.values())

    def as_dict(self) -> dict[str, tuple[int, str]]:
        return {reason: (int(c), str(loc)) for reason, (c, loc) in sorted(self._counts.items())}

    def __bool__(self) -> bool:
        return bool(self._counts)

    def __str__(self) -> str:
        """What was skipped, in words: ``skipped 3 records: 2 malformed JSON (first at …)``."""
        return describe_skips(self.as_dict())

    def __repr__(self) -> str:
        return f"SkipCounter({self.as_dict()!r})"


def _counted(reports: SkipReport | Iterable[SkipReport]) -> SkipCounter:
    counter = SkipCounter()
    if isinstance(reports, Mapping):
        counter.merge(reports)
    else:
        for report in reports:
            counter.merge(report)
    return counter


def _parts(counter: SkipCounter) -> str:
    return "; ".join(
        f"{count} {reason} (first at {loc})" for reason, (count, loc) in counter.as_dict().items()
    )


def describe_skips(reports: SkipReport | Iterable[SkipReport]) -> str:
    """One human sentence: ``skipped 3 records: 2 malformed JSON (first at …), …``."""
    counter = _counted(reports)
    if not counter:
        return "skipped no records"
    noun = "record" if counter.total == 1 else "records"
    return f"skipped {counter.total} {noun}: {_parts(counter)}"


def describe_incomplete(reports: SkipReport | Iterable[SkipReport]) -> str:
    """What a reader took as unknown, as one sentence (the same shape as a skip report):
    ``read 5 things the log leaves out as unknown: 5 failures without a class … (first
    at …)``."""
    counter = _counted(reports)
    if not counter:
        return "read nothing as unknown"
    noun = "thing" if counter.total == 1 else "things"
    verb = "leaves" if counter.total == 1 else "leave"
    return f"read {counter.total} {noun} the logs {verb} out as unknown: {_parts(counter)}"
