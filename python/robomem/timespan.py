"""Times as users give them, and windows resolved against the data of a motion log.

A time is given in seconds, one of two ways that cannot be mistaken for each other:

- a plain number is an absolute stamp, in the log's own clock: ``1396512410.5`` (unix
  seconds in a real robot's log), ``930`` (seconds of simulated time in a bag recorded
  with ``use_sim_time``);
- a number with a leading ``+`` is seconds after the log's first stamp: ``+10`` is ten
  seconds into the log. The log's first stamp is the earliest stamp of any moving
  (non-static) edge of the transform tree.

A window is ``START:END`` with each side either way (``+10:+20``, ``930:940.5``).

A window is resolved for one chain (a frame in a reference frame): the chain has data
from the latest first stamp to the earliest last stamp of its moving edges (before or
after that, a lookup would extrapolate). A window that reaches outside that span is
clipped to it, and the :class:`Window` says by how much; a window entirely outside it
is an error that gives the log's time span, absolute and as a duration, and how to
give relative times.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from robomem._core import TransformBuffer
from robomem.errors import UsageError
from robomem.extract import check_frames

__all__ = [
    "Span",
    "TimeSpec",
    "Window",
    "chain_span",
    "log_span",
    "parse_time",
    "parse_window",
    "resolve_window",
]

_NS = 1_000_000_000
_FAR = 2**62
_HOW = (
    "a plain number is an absolute stamp; a leading '+' means seconds after the log's first stamp"
)


@dataclass(frozen=True)
class TimeSpec:
    """A time as given: absolute seconds, or seconds after the log's first stamp.

    Attributes
    ----------
    seconds : float
        Finite seconds.
    relative : bool
        True for seconds after the log's first stamp (written with a leading ``+``).
    """

    seconds: float
    relative: bool = False

    def __post_init__(self) -> None:
        if not math.isfinite(self.seconds):
            raise UsageError(f"a time must be finite seconds, got {self.seconds}")

    def __str__(self) -> str:
        number = f"{self.seconds:.6f}".rstrip("0").rstrip(".")
        return f"+{number}" if self.relative else number

    def to_ns(self, origin_ns: int | None) -> int:
        """The absolute stamp in integer nanoseconds.

        Parameters
        ----------
        origin_ns : int or None
            The log's first stamp (ns); needed when the time is relative.

        Raises
        ------
        UsageError
            A relative time without an origin (a log with no moving frame).
        """
        offset = round(self.seconds * 1e6) * 1000  # whole microseconds, as extraction does
        if not self.relative:
            return offset
        if origin_ns is None:
            raise UsageError(
                f"time {self}: the log has no moving frame, so it has no first stamp to "
                "count from; give an absolute stamp"
            )
        return origin_ns + offset


def parse_time(text: str) -> TimeSpec:
    """Read a time: ``"+10"`` (seconds after the log's first stamp) or ``"930.5"`` (absolute).

    Parameters
    ----------
    text : str
        A finite number of seconds, optionally with a leading ``+``.

    Returns
    -------
    TimeSpec

    Raises
    ------
    UsageError
        Not a finite number (``"ten"``, ``"nan"``, ``"++1"``).

    Examples
    --------
    >>> parse_time("+10"), parse_time("1396512410.5")
    (TimeSpec(seconds=10.0, relative=True), TimeSpec(seconds=1396512410.5, relative=False))
    """
    raw = text.strip()
    relative = raw.startswith("+")
    number = raw[1:] if relative else raw
    try:
        if relative and number[:1] in ("+", "-"):
            raise ValueError(number)  # "++1", "+-1": not one way or the other
        seconds = float(number)
    except ValueError:
        raise UsageError(f"expected a time in seconds ({_HOW}, e.g. +10), got {text!r}") from None
    if not math.isfinite(seconds):
        raise UsageError(f"expected a finite time in seconds, got {text!r}")
    return TimeSpec(seconds, relative)


def parse_window(text: str) -> tuple[TimeSpec, TimeSpec]:
    """Read a window ``START:END``; each side as :func:`parse_time` reads it.

    Raises
    ------
    UsageError
        Not two times separated by ``:``, or, both sides given the same way, an end
        before the start.

    Examples
    --------
    >>> parse_window("+10:+20")
    (TimeSpec(seconds=10.0, relative=True), TimeSpec(seconds=20.0, relative=True))
    """
    parts = text.split(":")
    if len(parts) != 2:
        raise UsageError(f"a window is START:END in seconds ({_HOW}, e.g. +10:+20), got {text!r}")
    try:
        start, end = parse_time(parts[0]), parse_time(parts[1])
    except UsageError as err:
        raise UsageError(f"window {text!r}: {err}") from None
    if start.relative == end.relative and end.seconds < start.seconds:
        raise UsageError(f"window {text!r}: expected START <= END")
    return start, end


@dataclass(frozen=True)
class Span:
    """A stretch of time with data, in integer nanoseconds, ends included."""

    first_ns: int
    last_ns: int

    @property
    def first(self) -> float:
        """The first stamp in float seconds."""
        return self.first_ns / _NS

    @property
    def last(self) -> float:
        """The last stamp in float seconds."""
        return self.last_ns / _NS

    @property
    def duration(self) -> float:
        """Seconds from the first stamp to the last."""
        return (self.last_ns - self.first_ns) / _NS

    def __str__(self) -> str:
        return f"{self.first:.3f} to {self.last:.3f} ({self.duration:.3f} s)"


def log_span(buffer: TransformBuffer) -> Span | None:
    """The first and last stamp of any moving edge: the log's time span.

    Returns
    -------
    Span or None
        None when the tree has no moving (non-static) edge.
    """
    first, last = None, None
    for child in buffer.frames:
        parent = buffer.parent(child)
        if parent is None or buffer.is_static(child):
            continue
        stamps = buffer.chain_stamps(child, parent, -_FAR, _FAR)
        if len(stamps):
            lo, hi = int(stamps[0]), int(stamps[-1])
            first = lo if first is None else min(first, lo)
            last = hi if last is None else max(last, hi)
    return None if first is None or last is None else Span(first, last)


def chain_span(buffer: TransformBuffer, frame: str, reference: str) -> Span | None:
    """When the chain between two frames has data: every moving edge of it, at once.

    Returns
    -------
    Span or None
        From the latest first stamp to the earliest last stamp of the chain's moving
        edges; None when every edge between the frames is static (they hold always).

    Raises
    ------
    UnknownFrameError, ConnectivityError
        The frames are not both in one tree.
    UsageError
        The moving edges have no time in common.
    """
    check_frames(buffer, frame, reference)
    first, last = -_FAR, _FAR
    moving = False
    for parent, child in buffer.chain(frame, reference):
        if buffer.is_static(child):
            continue
        stamps = buffer.chain_stamps(child, parent, -_FAR, _FAR)
        first, last = max(first, int(stamps[0])), min(last, int(stamps[-1]))
        moving = True
    if not moving:
        return None
    if first > last:
        raise UsageError(f"the edges between '{frame}' and '{reference}' have no time in common")
    return Span(first, last)


@dataclass(frozen=True)
class Window:
    """A window resolved against the data of a chain.

    Attributes
    ----------
    start_ns, end_ns : int
        The window, absolute integer nanoseconds, clipped to the data.
    clipped_start, clipped_end : float
        Seconds cut off the start (before the chain's first stamp) and off the end
        (after its last stamp); 0.0 when nothing was cut.
    given : str
        The window as given, e.g. ``"window +10:+20"``, for messages.
    chain : str
        The chain it was resolved for, e.g. ``"'base_link' in 'odom'"``, for messages.
    data : Span or None
        The span of the chain's data (None: every edge static).
    """

    start_ns: int
    end_ns: int
    clipped_start: float = 0.0
    clipped_end: float = 0.0
    given: str = ""
    chain: str = ""
    data: Span | None = None

    @property
    def start(self) -> float:
        """The start in float seconds, rounded up to a whole microsecond.

        Extraction works in whole microseconds; rounding inwards keeps a start clipped to
        a nanosecond first stamp from falling before it.
        """
        return -(-self.start_ns // 1000) / 1e6

    @property
    def end(self) -> float:
        """The end in float seconds, rounded down to a whole microsecond."""
        return max(self.end_ns // 1000, -(-self.start_ns // 1000)) / 1e6

    @property
    def clipped(self) -> bool:
        """True when the window reached outside the data and was cut."""
        return self.clipped_start > 0 or self.clipped_end > 0

    def describe_clipping(self) -> str:
        """One sentence on what was cut, e.g. for stderr; empty when nothing was."""
        if not self.clipped:
            return ""
        cuts = []
        if self.clipped_start > 0:
            cuts.append(f"began {self.clipped_start:.3f} s before its first stamp")
        if self.clipped_end > 0:
            cuts.append(f"ended {self.clipped_end:.3f} s after its last stamp")
        return (
            f"{self.given} clipped to the data of {self.chain}, {self.start_ns / _NS:.3f} "
            f"to {self.end_ns / _NS:.3f}: it {' and '.join(cuts)}"
        )


def _span_words(log: Span | None, data: Span | None, frame: str, reference: str) -> str:
    words = f"the log spans {log}" if log is not None else "the log has no moving frame"
    if data is not None and data != log:
        words += f"; '{frame}' in '{reference}' has data from {data}"
    return words


def resolve_window(
    buffer: TransformBuffer,
    frame: str,
    reference: str,
    start: TimeSpec | None = None,
    end: TimeSpec | None = None,
    *,
    label: str | None = None,
) -> Window:
    """Resolve a window for the chain ``frame`` in ``reference``, clipped to its data.

    Parameters
    ----------
    buffer : TransformBuffer
        The motion log(s); relative times count from its first stamp (:func:`log_span`).
    frame, reference : str
        The chain whose data the window is clipped to (:func:`chain_span`).
    start, end : TimeSpec, optional
        The window; a side not given is the chain's first (last) stamp.
    label : str, optional
        How the window was given, for messages (default ``"window START:END"``).

    Returns
    -------
    Window
        Within the chain's data; ``clipped_start`` / ``clipped_end`` say what was cut.

    Raises
    ------
    UsageError
        The window ends before it starts, or lies entirely outside the chain's data
        (the message gives the log's span, absolute and as a duration, and how to give
        relative times); or a side is missing while every edge of the chain is static.
    UnknownFrameError, ConnectivityError
        The frames are not both in one tree.
    """
    data = chain_span(buffer, frame, reference)
    need_origin = any(t is not None and t.relative for t in (start, end))
    log = log_span(buffer) if need_origin or data is not None else None
    origin = log.first_ns if log is not None else None
    given = label or f"window {start if start is not None else ''}:{end if end is not None else ''}"
    chain = f"'{frame.lstrip('/')}' in '{reference.lstrip('/')}'"
    if data is None:
        if start is None or end is None:
            raise UsageError(
                f"every edge between '{frame}' and '{reference}' is static, so the log "
                "gives no window: give its start and end (--from and --to, or START:END)"
            )
        t0, t1 = start.to_ns(origin), end.to_ns(origin)
        if t1 < t0:
            raise UsageError(f"{given} ends before it starts")
        return Window(t0, t1, given=given, chain=chain)
    t0 = data.first_ns if start is None else start.to_ns(origin)
    t1 = data.last_ns if end is None else end.to_ns(origin)
    if t1 < t0:
        raise UsageError(f"{given} ({t0 / _NS:.3f} to {t1 / _NS:.3f}) ends before it starts")
    if t1 < data.first_ns or t0 > data.last_ns:
        where = "before" if t1 < data.first_ns else "after"
        example = f" (+10 is {(origin + 10 * _NS) / _NS:.3f})" if origin is not None else ""

        raise UsageError(
            f"{given} ({t0 / _NS:.3f} to {t1 / _NS:.3f}) is entirely {where} the data "
            f"of {chain}: {_span_words(log, data, frame, reference)}; {_HOW}{example}"
        )
    lo, hi = max(t0, data.first_ns), min(t1, data.last_ns)
    return Window(
        lo,
        hi,
        clipped_start=(lo - t0) / _NS,
        clipped_end=(t1 - hi) / _NS,
        given=given,
        chain=chain,
        data=data,
    )
