"""Limits of ``robomem serve``: body size, JSON shape, time per request, unpacked size.

- :class:`BodyLimit`: a request whose ``Content-Length`` is over the limit gets 413
  before any of it is read; a body without one (chunked) is counted as it streams and
  413 once past the limit.
- :func:`parse_json`: depth at most :data:`MAX_DEPTH`, arrays at most
  :data:`MAX_ARRAY` items, every number finite (``NaN``, ``Infinity`` and numbers too
  big for a double are refused), each a 422 naming what was wrong.
- :class:`Timeout`: a request not answered within the timeout gets 503 (its work goes
  on in its thread, and its answer is dropped).
- :func:`gunzip_capped`: a gzip file unpacked with a cap (a zip bomb is a 413, not a
  full disk).
"""

from __future__ import annotations

import asyncio
import json
import math
import re
import zlib
from collections.abc import Awaitable, Callable, MutableMapping
from pathlib import Path
from typing import Any

from starlette.exceptions import HTTPException

__all__ = [
    "MAX_ARRAY",
    "MAX_DEPTH",
    "BodyLimit",
    "Timeout",
    "gunzip_capped",
    "parse_json",
]

MAX_DEPTH = 32
"""The deepest nesting of arrays and objects a JSON body may have."""

MAX_ARRAY = 1_000_000
"""The most items of one JSON array."""

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]


async def _send_json(send: Send, status: int, detail: str) -> None:
    body = json.dumps({"detail": detail}).encode("utf-8")
    headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
    if status == 413:
        headers.append((b"connection", b"close"))
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body})


def too_large(limit: int) -> HTTPException:
    """The 413 of a body over ``limit`` bytes."""
    return HTTPException(
        413, f"request body over the limit of {limit} bytes ({limit / 2**20:g} MiB)"
    )


class BodyLimit:
    """ASGI middleware: bodies of at most ``limit`` bytes (413 otherwise)."""

    def __init__(self, app: ASGIApp, limit: int) -> None:
        self.app = app
        self.limit = int(limit)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        length = None
        for name, value in scope.get("headers", ()):
            if name == b"content-length":
                try:
                    length = int(value)
                except ValueError:
                    await _send_json(send, 400, "Content-Length is not a number")
                    return
        if length is not None and length > self.limit:
            await _send_json(send, 413, too_large(self.limit).detail)
            return
        seen = 0

        async def counted() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.limit:
                    # An HTTPException passes through FastAPI's body reading unchanged.
                    raise too_large(self.limit)
            return message

        await self.app(scope, counted, send)


class Timeout:
    """ASGI middleware: a request not answered within ``seconds`` gets 503.

    The request's work is cancelled where it awaits; work in a thread runs to its end
    and its answer is dropped (a write it makes is kept: an upload so cut short may be
    stored, and an upload sent again is then skipped as already in the store).
    """

    def __init__(self, app: ASGIApp, seconds: float) -> None:
        self.app = app
        self.seconds = float(seconds)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = False
        late = False

        async def guarded(message: Message) -> None:
            nonlocal started
            if late:
                return
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        task = asyncio.ensure_future(self.app(scope, receive, guarded))
        done, _ = await asyncio.wait({task}, timeout=self.seconds)
        if task in done:
            task.result()
            return
        late = True
        task.cancel()
        task.add_done_callback(lambda t: t.cancelled() or t.exception())
        if not started:
            await _send_json(
                send, 503, f"the request took longer than the server's timeout ({self.seconds:g} s)"
            )


# Strings (with their escapes), which may hold brackets.
_STRINGS = re.compile(rb'"(?:[^"\\]|\\.)*"', re.DOTALL)
_OPENING = frozenset(b"[{")


def _depth(body: bytes) -> int:
    """The deepest nesting of arrays and objects in a JSON text."""
    import numpy as np

    bare = _STRINGS.sub(b'""', body)
    codes = np.frombuffer(bare, dtype=np.uint8)
    steps = np.zeros(len(codes), dtype=np.int32)
    steps[(codes == ord("[")) | (codes == ord("{"))] = 1
    steps[(codes == ord("]")) | (codes == ord("}"))] = -1
    if not len(steps):
        return 0
    return int(np.cumsum(steps).max())


def _refuse_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a finite number (JSON numbers must be finite)")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"{text[:40]} is too large for a double (numbers must be finite)")
    return value


def _check_arrays(value: Any) -> None:
    stack = [value]
    while stack:
        item = stack.pop()
        if isinstance(item, list):
            if len(item) > MAX_ARRAY:
                raise ValueError(f"an array of {len(item)} items, over the limit of {MAX_ARRAY}")
            stack.extend(x for x in item if isinstance(x, list | dict))
        elif isinstance(item, dict):
            stack.extend(x for x in item.values() if isinstance(x, list | dict))


def parse_json(body: bytes) -> Any:
    """A JSON request body, checked against the limits of the module docstring.

    Raises
    ------
    HTTPException
        422 naming what is wrong: not JSON (line and column), too deep, an array too
        long, a number not finite.
    """
    if _depth(body) > MAX_DEPTH:
        raise HTTPException(422, f"JSON nested deeper than {MAX_DEPTH} levels")
    try:
        text = body.decode("utf-8")
        # Exponents past a double's range: only a float with an "e" can overflow.
        big = "e" in text or "E" in text
        value = json.loads(
            text, parse_constant=_refuse_constant, parse_float=_finite_float if big else None
        )
    except UnicodeDecodeError as exc:
        raise HTTPException(422, f"the body is not UTF-8 text ({exc.reason})") from None
    except json.JSONDecodeError as exc:
        raise HTTPException(
            422, f"the body is not JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})"
        ) from None
    except ValueError as exc:
        raise HTTPException(422, f"the body's JSON: {exc}") from None
    if len(body) > 2 * MAX_ARRAY:  # a shorter body cannot hold a longer array
        try:
            _check_arrays(value)
        except ValueError as exc:
            raise HTTPException(422, f"the body's JSON: {exc}") from None
    return value


def gunzip_capped(source: Path, target: Path, cap: int, *, name: str) -> None:
    """Unpack the gzip file ``source`` (all its members) into ``target``, at most
    ``cap`` bytes; HTTPException 413 past it, 422 when it is not valid or is truncated
    gzip (``name`` is the file as the request named it, for the message)."""
    written = 0
    fed = False  # the current member has begun
    with source.open("rb") as src, target.open("xb") as out:
        unpack = zlib.decompressobj(wbits=31)
        while chunk := src.read(1 << 16):
            while chunk:
                try:
                    piece = unpack.decompress(chunk, 1 << 20)
                except zlib.error as exc:
                    raise HTTPException(422, f"{name}: not valid gzip ({exc})") from None
                fed = True
                written += len(piece)
                if written > cap:
                    raise HTTPException(
                        413,
                        f"{name}: unpacks to more than the limit of {cap} bytes "
                        f"({cap / 2**20:g} MiB)",
                    )
                out.write(piece)
                if unpack.eof:  # another member may follow
                    chunk = unpack.unused_data
                    unpack = zlib.decompressobj(wbits=31)
                    fed = False
                else:
                    chunk = unpack.unconsumed_tail
        if fed:  # output zlib holds back when the input ran out with the output full
            piece = unpack.flush()
            written += len(piece)
            if written > cap:
                raise HTTPException(413, f"{name}: unpacks to more than the limit of {cap} bytes")
            out.write(piece)
    if fed and not unpack.eof:
        raise HTTPException(422, f"{name}: a truncated gzip file")
