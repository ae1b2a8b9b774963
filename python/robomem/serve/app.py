"""The FastAPI application of ``robomem serve`` (see :mod:`robomem.serve`).

Every route names the scope it needs (``x-robomem-scope`` in the schema); the route
class checks the bearer token first, then reads and checks a JSON body
(:func:`robomem.serve.limits.parse_json`), then hands over to FastAPI. Reads open one
read-only :class:`~robomem.kb.MotionKB` per worker thread; recalls run on a pool of
their own (:attr:`ServeConfig.recall_threads`), their answers written by orjson from the
paths' numpy arrays; learn jobs run one at a time, each in a child process of
:class:`~robomem.serve.jobs.JobRunner`; uploads are written into the episode store one
at a time; plans run on a thread of their own (the collision checker is not shared
between threads).

The application is put together from: :mod:`~robomem.serve.config` (:class:`ServeConfig`),
:mod:`~robomem.serve.schemas` (the request and answer bodies),
:mod:`~robomem.serve.responses` (JSON answers, error responses),
:mod:`~robomem.serve.service` (the state the routes share), :mod:`~robomem.serve.access`
(the route class: token, then body), :mod:`~robomem.serve.uploads` (the upload ingest) and
:mod:`~robomem.serve.routes` (the endpoints); this module builds it (:func:`create_app`).
"""

from __future__ import annotations

from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.middleware.cors import CORSMiddleware
from fastapi.responses import JSONResponse, Response

from robomem.errors import RobomemError
from robomem.serve.access import authorize
from robomem.serve.config import ServeConfig
from robomem.serve.limits import BodyLimit, Timeout
from robomem.serve.responses import _encode as _encode
from robomem.serve.responses import _json, _validation_text
from robomem.serve.routes import router
from robomem.serve.schemas import RecallRequest as RecallRequest
from robomem.serve.service import _recall_answer as _recall_answer
from robomem.serve.service import _recalled as _recalled
from robomem.serve.service import _Service

__all__ = ["ServeConfig", "create_app"]


def create_app(config: ServeConfig) -> FastAPI:
    """The application serving ``config`` (see the module docstring).

    Raises
    ------
    RobomemError
        The KB, store or token file cannot be opened, or the robot or scene not read.
    """
    from robomem import __version__

    service = _Service(config)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> Any:
        yield
        service.close()

    app = FastAPI(
        title="robomem",
        version=__version__,
        summary="The motion memory of a fleet of robots.",
        docs_url=None,
        redoc_url=None,
        openapi_url=None,  # served below, behind a token
        lifespan=lifespan,
    )
    app.state.service = service
    app.include_router(router)

    async def openapi(request: Request) -> Response:
        await authorize(request, "read")
        return JSONResponse(app.openapi())

    app.add_route("/openapi.json", openapi, methods=["GET"], include_in_schema=False)

    @app.exception_handler(RequestValidationError)
    async def invalid(request: Request, exc: RequestValidationError) -> Response:
        return _json({"detail": _validation_text(exc.errors())}, status=422)

    @app.exception_handler(RobomemError)
    async def refused(request: Request, exc: RobomemError) -> Response:
        from robomem.errors import StoreBusyError, StoreError
        from robomem.kb import UnknownKeyError

        status = 404 if isinstance(exc, UnknownKeyError) else 422
        if isinstance(exc, StoreBusyError):  # another writer of the server's files: later
            status = 503
        elif isinstance(exc, StoreError):  # the server's own files: not the request's fault
            status = 500
        response = _json({"detail": service.scrub(str(exc))}, status=status)
        if status == 503:
            response.headers["Retry-After"] = "5"
        return response

    if config.cors_origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=list(config.cors_origins),
            allow_methods=["GET", "POST", "DELETE"],
            allow_headers=["Authorization", "Content-Type"],
        )
    app.add_middleware(BodyLimit, limit=config.max_body_bytes)
    app.add_middleware(Timeout, seconds=config.timeout)
    return app
