"""The exceptions robomem raises.

Every error a user can cause is a :class:`RobomemError`. Errors about input data name
the source (a file path) and the location in it (a line, a message index, an XML
element) and say what was expected. The Rust core maps each of its error variants to
exactly one class here (``crates/robomem-py/src/errors.rs``).
"""

from __future__ import annotations

__all__ = [
    "ConnectivityError",
    "CycleError",
    "ExtrapolationError",
    "FormatError",
    "InputError",
    "RecordError",
    "RobomemError",
    "SourceNotFoundError",
    "StoreBusyError",
    "StoreError",
    "TimeOrderError",
    "TransformError",
    "UnknownFrameError",
    "UsageError",
]


class RobomemError(Exception):
    """The root of every error robomem raises on purpose."""


class UsageError(RobomemError, ValueError):
    """An argument is out of its allowed range or of the wrong kind."""


class InputError(RobomemError, ValueError):
    """Input data that robomem cannot use.

    Attributes
    ----------
    source : str or None
        The file (or other source) the data came from.
    location : str or None
        Where in the source: ``"line 17"``, ``"message 3"``, ``"element CRAMAction_x"``.
    """

    def __init__(self, message: str, *, source: str | None = None, location: str | None = None):
        self.source = source
        self.location = location
        where = ", ".join(part for part in (source, location) if part)
        super().__init__(f"{where}: {message}" if where else message)


class SourceNotFoundError(InputError, FileNotFoundError):
    """A file or folder that was named does not exist."""


class FormatError(InputError):
    """The data cannot be read as the expected format (bad JSON, XML, gzip, bag)."""


class RecordError(InputError):
    """A record was read but its content is invalid (NaN, non-unit quaternion, …)."""


class TimeOrderError(RecordError):
    """Time runs backwards, or repeats, in a stream that must move forward."""


class TransformError(RobomemError):
    """A transform cannot be looked up."""


class ConnectivityError(TransformError):
    """Two frames are not connected in the transform tree."""


class UnknownFrameError(ConnectivityError, KeyError):
    """A frame that the transform tree has never seen."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class ExtrapolationError(TransformError):
    """A lookup outside the time range that the recorded transforms cover."""


class CycleError(TransformError):
    """The parent links of the transform tree form a cycle."""


class StoreError(RobomemError):
    """An episode store cannot be read or written as asked."""


class StoreBusyError(StoreError):
    """Another process (or thread) is writing the store, and went on longer than this
    writer would wait: nothing was written; try again once it is done."""
