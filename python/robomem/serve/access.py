"""The route class of ``robomem serve``: a route checks the bearer token and the scope it
names (``x-robomem-scope`` in the schema) first, then reads and checks a JSON body
(:func:`robomem.serve.limits.parse_json`), then hands over to FastAPI."""

from __future__ import annotations

from collections.abc import Callable, Coroutine
from typing import Any

from fastapi import HTTPException, Request
from fastapi.responses import Response
from fastapi.routing import APIRoute

from robomem.serve.limits import parse_json
from robomem.serve.service import _service

SCOPE_KEY = "x-robomem-scope"

_UNAUTHORIZED = {"WWW-Authenticate": "Bearer"}


async def authorize(request: Request, scope: str) -> None:
    """Raise 401 (no, malformed or unknown token) or 403 (lacking ``scope``)."""
    service = _service(request)
    header = request.headers.get("authorization")
    if header is None:
        raise HTTPException(
            401, "a bearer token is needed (Authorization: Bearer rm_...)", _UNAUTHORIZED
        )
    kind, _, token = header.partition(" ")
    token = token.strip()
    if kind.lower() != "bearer" or not token:
        raise HTTPException(401, "expected the header Authorization: Bearer <token>", _UNAUTHORIZED)
    grant = service.tokens.cached(token)
    if grant is False:  # scrypt: off the event loop
        from starlette.concurrency import run_in_threadpool

        grant = await run_in_threadpool(service.tokens.verify, token)
    if grant is None:
        raise HTTPException(401, "the token is not valid", _UNAUTHORIZED)
    if not grant.allows(scope):
        raise HTTPException(403, f"the token {grant.name!r} lacks the scope {scope!r}")


class _ScopedRoute(APIRoute):
    """A route that checks the token first, then a JSON body against the limits."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        original = super().get_route_handler()
        scope = (self.openapi_extra or {}).get(SCOPE_KEY, "admin")
        reads_json = self.body_field is not None

        async def handler(request: Request) -> Response:
            await authorize(request, scope)
            if reads_json:
                body = await request.body()
                kind = request.headers.get("content-type", "")
                if body and kind.split(";")[0].strip().lower() in ("application/json", ""):
                    request._json = parse_json(body)
            return await original(request)

        return handler


def _scope(name: str, **extra: Any) -> dict[str, Any]:
    return {SCOPE_KEY: name, **extra}
