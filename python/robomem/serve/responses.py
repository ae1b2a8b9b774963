"""How ``robomem serve`` answers: the error responses a route's schema lists, JSON bodies
(json, or orjson for the numpy arrays of a recall), a validation error in one line."""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

from fastapi.responses import Response

from robomem.serve.schemas import Error


def _responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    said = {
        401: "No token, a malformed one, or one the server does not know",
        403: "The token lacks the scope",
        404: "Nothing of this id or key",
        409: "The server was started without a robot and scene",
        413: "The body (or an upload, unpacked) is over the limit",
        415: "Neither JSON nor multipart",
        422: "The request is not what the endpoint takes (the detail says why)",
        503: "The request took longer than the server's timeout",
    }
    return {c: {"model": Error, "description": said[c]} for c in (401, 403, 413, 422, 503, *codes)}


def _json(value: Any, status: int = 200) -> Response:
    body = json.dumps(value, allow_nan=False, ensure_ascii=False, separators=(",", ":"))
    return Response(body.encode("utf-8"), status_code=status, media_type="application/json")


def _encode(answer: dict[str, Any]) -> bytes:
    """``answer`` as JSON, numpy arrays written as they are (orjson).

    Only for answers whose every number is finite (a recall's: the KB stores no other,
    the request's are checked): orjson would write NaN as null.
    """
    import orjson

    return orjson.dumps(answer, default=_plain, option=orjson.OPT_SERIALIZE_NUMPY)


def _plain(value: Any) -> Any:
    """What orjson does not write itself: a strided array, a numpy scalar."""
    import numpy as np

    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON")


def _validation_text(errors: Sequence[Any]) -> str:
    parts = []
    for e in list(errors)[:5]:
        where = ".".join(str(x) for x in e.get("loc", ()) if x != "body") or "body"
        parts.append(f"{where}: {e.get('msg', 'invalid')}")
    more = f" (and {len(errors) - 5} more)" if len(errors) > 5 else ""
    return "; ".join(parts) + more
