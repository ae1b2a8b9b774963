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
"""

from __future__ import annotations

import asyncio
import hashlib
import json
import shutil
import sys
import threading
import uuid
from collections.abc import Callable, Coroutine, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import asynccontextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, FastAPI, HTTPException, Query, Request
from fastapi import Path as PathParam
from fastapi.exceptions import RequestValidationError
from fastapi.middleware.cors import CORSMiddleware
from fastapi.responses import JSONResponse, Response
from fastapi.routing import APIRoute
from fastapi.security import HTTPBearer
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from robomem.errors import RobomemError, UsageError
from robomem.serve.auth import TokenChecker
from robomem.serve.jobs import JobRunner
from robomem.serve.limits import BodyLimit, Timeout, gunzip_capped, parse_json

__all__ = ["ServeConfig", "create_app"]

SCOPE_KEY = "x-robomem-scope"
UPLOAD_PREFIX = ".upload-"
"""Upload folders inside the store are named ``.upload-<uuid hex>`` by the server."""


@dataclass(frozen=True)
class ServeConfig:
    """What ``robomem serve`` serves, and its limits.

    Attributes
    ----------
    kb, store, tokens : Path
        The motion KB (created when missing), the episode store folder (created when
        missing) and the token file (``robomem serve token add`` makes it).
    max_body_bytes : int
        The largest request body; more is a 413.
    max_unpacked_bytes : int
        The most a gzip upload may unpack to; more is a 413.
    timeout : float
        Seconds a request may take; longer is a 503.
    urdf, base_link, tip_link, scene : optional
        The robot and the obstacles ``POST /v1/plan`` plans for (all four, or none:
        then plan answers 409).
    plan_time_limit : float
        Seconds the fallback planner (RRTConnect) may take in a plan.
    cors_origins : tuple of str
        Origins a browser may call from (CORS); none by default.
    recall_threads : int
        Threads answering recalls, each with a read-only KB of its own.
    """

    kb: Path
    store: Path
    tokens: Path
    max_body_bytes: int = 64 * 2**20
    max_unpacked_bytes: int = 1024 * 2**20
    timeout: float = 30.0
    urdf: Path | None = None
    base_link: str | None = None
    tip_link: str | None = None
    scene: Path | None = None
    plan_time_limit: float = 5.0
    cors_origins: tuple[str, ...] = ()
    recall_threads: int = 2

    @property
    def plans(self) -> bool:
        """Whether a robot and scene were given."""
        return self.urdf is not None


# --- request and answer bodies ---------------------------------------------------------

Finite = Annotated[float, Field(allow_inf_nan=False)]
Point = Annotated[list[Finite], Field(min_length=3, max_length=3)]
Name = Annotated[str, Field(min_length=1, max_length=256)]
KeyText = Annotated[str, Field(max_length=256)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class Error(BaseModel):
    """An error: what was wrong, in one line."""

    detail: str


class Health(BaseModel):
    status: Literal["ok"]


class Version(BaseModel):
    robomem: str
    kb_schema: int


class Key(BaseModel):
    task: str
    frame: str
    reference: str
    robot: str
    motions: int


class Summary(BaseModel):
    id: int
    task: str
    frame: str
    reference: str
    robot: str
    delta: float
    start: list[float]
    end: list[float]
    n_points: int
    n_members: int
    method: str
    success_rate: float | None
    created: str


class Motion(BaseModel):
    id: int
    task: str
    frame: str
    reference: str
    robot: str
    created: str
    sources: list[str]
    stereotype: dict[str, Any]


class Export(BaseModel):
    format: str
    version: int
    motions: list[Motion]


class Deleted(BaseModel):
    deleted: int


class RecallRequest(_Strict):
    start: Point
    goal: Point
    task: Name
    frame: Name
    reference: KeyText | None = None
    robot: KeyText | None = None
    eps_delta: Annotated[float, Field(ge=0, le=1e6, allow_inf_nan=False)] = 0.05
    limit: Annotated[int, Field(ge=1, le=1000)] = 5
    rotate: bool = False


class Path3(BaseModel):
    times: list[float]
    positions: list[list[float]]
    orientations: list[list[float]] | None


class Recalled(BaseModel):
    rank: int
    id: int
    score: float
    delta: float
    delta_difference: float
    start_distance: float
    end_distance: float
    task: str
    frame: str
    reference: str
    robot: str
    method: str
    member_ids: list[str]
    success_rate: float | None
    sources: list[str]
    created: str
    path: Path3
    check: dict[str, Any] | None = None


class RecallAnswer(BaseModel):
    task: str
    frame: str
    reference: str | None
    robot: str | None
    start: list[float]
    goal: list[float]
    delta: float
    eps_delta: float
    rotate: bool
    candidates: list[Recalled]
    discarded: list[Recalled]


class PlanRequest(_Strict):
    start_joints: Annotated[list[Finite], Field(min_length=1, max_length=64)]
    goal: Annotated[list[Finite], Field(min_length=7, max_length=7)]
    task: Name = "GRASP"
    frame: Name | None = None
    fallback: Literal["rrtconnect", "none"] = "rrtconnect"


class JointTrajectoryAnswer(BaseModel):
    times: list[float]
    positions: list[list[float]]
    velocities: list[list[float]]
    accelerations: list[list[float]]
    duration: float
    interpolation: str


class PlanAnswer(BaseModel):
    source: str
    how: str
    tried: list[str]
    seconds: float
    stages: dict[str, float]
    joints: list[str]
    path: list[list[float]] | None
    trajectory: JointTrajectoryAnswer | None
    remembered: int | None


class TrajectoryIn(_Strict):
    times: Annotated[list[Finite], Field(min_length=1, max_length=1_000_000)]
    positions: Annotated[list[Point], Field(min_length=1, max_length=1_000_000)]
    orientations: (
        Annotated[
            list[Annotated[list[Finite], Field(min_length=4, max_length=4)]],
            Field(max_length=1_000_000),
        ]
        | None
    ) = None
    frame: KeyText = ""
    reference: KeyText = ""
    meta: dict[str, Any] = Field(default_factory=dict)


class TrajectoriesIn(_Strict):
    trajectories: Annotated[list[TrajectoryIn], Field(min_length=1, max_length=100_000)]


class SkippedEpisode(BaseModel):
    id: str
    why: str


class Uploaded(BaseModel):
    stored: list[str]
    skipped: list[SkippedEpisode]


class LearnRequest(_Strict):
    task: Name | None = None
    frame: Name | None = None
    reference: Name | None = None
    min_cluster_size: Annotated[int, Field(ge=2, le=100_000)] | None = None
    tolerance: Annotated[float, Field(ge=0, le=1e3, allow_inf_nan=False)] = 0.01
    noise: Literal["keep", "drop"] = "keep"


class JobStarted(BaseModel):
    job: str


class LearnedGroupAnswer(BaseModel):
    task: str
    frame: str
    reference: str
    episodes: int
    clusters: int
    noise: int
    singles: int
    stored: list[int]
    skipped: str | None
    min_cluster_size: int


class LearnAnswer(BaseModel):
    stored: list[int]
    groups: list[LearnedGroupAnswer]
    ignored: dict[str, int]
    motions: int


class JobAnswer(BaseModel):
    job: str
    state: Literal["queued", "running", "done", "failed"]
    result: LearnAnswer | None = None
    error: str | None = None


# --- errors ---------------------------------------------------------------------------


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


def _recalled(kb: Any, request: RecallRequest) -> Any:
    """:func:`robomem.recall.recall` of what the request asks, from ``kb``."""
    from robomem.recall import recall

    return recall(
        kb,
        request.start,
        request.goal,
        task=request.task,
        frame=request.frame,
        reference=request.reference,
        robot=request.robot,
        eps_delta=request.eps_delta,
        limit=request.limit,
        rotate=request.rotate,
    )


def _recall_answer(found: Any, request: RecallRequest) -> dict[str, Any]:
    """The answer to a recall: ``robomem recall --json``'s, its paths numpy arrays."""
    from robomem.recall import recall_json

    return recall_json(
        found,
        request.task,
        request.frame,
        request.reference,
        request.robot,
        request.start,
        request.goal,
        request.eps_delta,
        request.rotate,
        arrays=True,
    )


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


# --- the service's state ----------------------------------------------------------------


class _Service:
    """What the routes share: the config, the token checker, the KB readers, the writer."""

    def __init__(self, config: ServeConfig) -> None:
        from robomem.io.store import write_episodes
        from robomem.kb import MotionKB

        # Absolute paths: messages name them so, and scrub() takes them out.
        config = replace(
            config, kb=config.kb.absolute(), store=config.store.absolute(),
            tokens=config.tokens.absolute(),
        )  # fmt: skip
        self.config = config
        self.tokens = TokenChecker(config.tokens)
        with MotionKB(config.kb):  # created, or upgraded to the current schema, once
            pass
        write_episodes(config.store, [])  # a store (its manifest), before any upload folder
        for left in config.store.glob(UPLOAD_PREFIX + "*"):  # of a server killed mid-upload
            if left.is_dir() and not left.is_symlink():
                shutil.rmtree(left, ignore_errors=True)
        self.store_lock = threading.Lock()
        self._local = threading.local()
        # Recalls run on a pool of their own, of few threads: each holds a read-only KB
        # with its cached index, reloaded when a learn commits (the GIL lets no more
        # than one of them compute at a time; a second overlaps SQLite's reads).
        self.recalling = ThreadPoolExecutor(
            config.recall_threads, thread_name_prefix="robomem-recall"
        )
        self.jobs = JobRunner(config.kb, config.store)
        self.planning: ThreadPoolExecutor | None = None
        self._plan_tools: dict[str, Any] = {}
        if config.plans:
            self.planning = ThreadPoolExecutor(1, thread_name_prefix="robomem-plan")
            self.planning.submit(self._prepare_planning).result()

    def reader(self) -> Any:
        """This thread's read-only MotionKB."""
        from robomem.kb import MotionKB

        kb = getattr(self._local, "kb", None)
        if kb is None:
            kb = self._local.kb = MotionKB(self.config.kb, readonly=True)
        return kb

    def recall(self, request: RecallRequest) -> bytes:
        """A recall's JSON answer; runs on one of the :attr:`recalling` threads."""
        return _encode(_recall_answer(_recalled(self.reader(), request), request))

    def scrub(self, text: str) -> str:
        """A message without the server's own paths."""
        c = self.config
        for path, shown in ((c.kb, c.kb.name), (c.store, "the episode store")):
            text = text.replace(str(path), shown)
        return text

    def _prepare_planning(self) -> None:
        from robomem.kb import MotionKB
        from robomem.plan.robot import PlanningRobot

        c = self.config
        assert c.urdf and c.base_link and c.tip_link and c.scene
        from robomem.plan.timing import JointLimits

        timing = True
        try:  # a robot without the limits that time a path still plans
            JointLimits.from_urdf(c.urdf, c.base_link, c.tip_link)
        except RobomemError as exc:
            print(f"robomem serve: plans are not timed: {exc}", file=sys.stderr)
            timing = False
        arm = PlanningRobot.from_urdf(c.urdf, c.base_link, c.tip_link, c.scene, timing=timing)
        self._plan_tools = {"arm": arm, "kb": MotionKB(c.kb, readonly=True)}

    def plan(self, request: PlanRequest) -> dict[str, Any]:
        """Runs on the planning thread."""
        from robomem.plan.robot import plan_record

        c, tools = self.config, self._plan_tools
        arm = tools["arm"]
        assert c.tip_link is not None and c.base_link is not None
        if request.frame is not None and request.frame != c.tip_link:
            raise UsageError(f"frame {request.frame!r}: this server plans for {c.tip_link!r}")
        arm.check_start(request.start_joints)
        planner = arm.planner(tools["kb"], fallback=request.fallback, time_limit=c.plan_time_limit)
        found = planner.plan(
            request.start_joints,
            request.goal[:3],
            request.goal[3:],
            task=request.task,
            frame=c.tip_link,
            reference=c.base_link,
        )
        return plan_record(found, arm.joint_names, None)

    def close(self) -> None:
        self.jobs.stop(timeout=0)
        self.recalling.shutdown(wait=False, cancel_futures=True)
        if self.planning is not None:
            self.planning.shutdown(wait=False, cancel_futures=True)


def _service(request: Request) -> _Service:
    service: _Service = request.app.state.service
    return service


# --- the route class: token, then body ------------------------------------------------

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


# --- the routes -----------------------------------------------------------------------

router = APIRouter(route_class=_ScopedRoute, dependencies=[Depends(HTTPBearer(auto_error=False))])


@router.get(
    "/v1/health", response_model=Health, responses=_responses(), openapi_extra=_scope("read")
)
def health() -> Response:
    """Whether the server answers."""
    return _json({"status": "ok"})


@router.get(
    "/v1/version", response_model=Version, responses=_responses(), openapi_extra=_scope("read")
)
def version(request: Request) -> Response:
    """robomem's version and the KB's schema version."""
    from robomem import __version__

    return _json({"robomem": __version__, "kb_schema": _service(request).reader().schema_version})


@router.get(
    "/v1/keys", response_model=list[Key], responses=_responses(), openapi_extra=_scope("read")
)
def keys(request: Request) -> Response:
    """Every key of the KB (task, frame, reference, robot) with how many motions it holds."""
    found = _service(request).reader().keys()
    return _json(
        [
            {"task": t, "frame": f, "reference": r, "robot": b, "motions": n}
            for (t, f, r, b), n in found.items()
        ]
    )


@router.get(
    "/v1/motions",
    response_model=list[Summary],
    responses=_responses(),
    openapi_extra=_scope("read"),
)
def motions(
    request: Request,
    task: Annotated[KeyText | None, Query()] = None,
    frame: Annotated[KeyText | None, Query()] = None,
    reference: Annotated[KeyText | None, Query()] = None,
    robot: Annotated[KeyText | None, Query()] = None,
) -> Response:
    """Summaries of the stored motions (no arrays), by id; a filter left out matches any."""
    found = _service(request).reader().list(task, frame, reference, robot)
    return _json(
        [
            {
                "id": m.id,
                "task": m.task,
                "frame": m.frame,
                "reference": m.reference,
                "robot": m.robot,
                "delta": m.delta,
                "start": list(m.start),
                "end": list(m.end),
                "n_points": m.n_points,
                "n_members": m.n_members,
                "method": m.method,
                "success_rate": m.success_rate,
                "created": m.created.isoformat(),
            }
            for m in found
        ]
    )


MotionId = Annotated[int, PathParam(ge=1, le=2**63 - 1)]


def _no_motion(motion_id: int) -> HTTPException:
    return HTTPException(404, f"no motion with id {motion_id}")


@router.get(
    "/v1/motions/{motion_id}",
    response_model=Motion,
    responses=_responses(404),
    openapi_extra=_scope("read"),
)
def motion(request: Request, motion_id: MotionId) -> Response:
    """One motion with its arrays, as the KB's JSON export holds it."""
    from robomem.kb import export_record

    kb = _service(request).reader()
    try:
        found = kb.get(motion_id)
    except UsageError:
        raise _no_motion(motion_id) from None
    return _json(export_record(found))


@router.get(
    "/v1/export", response_model=Export, responses=_responses(), openapi_extra=_scope("read")
)
def export(request: Request) -> Response:
    """The whole KB, as ``MotionKB.export_json`` writes it (``MotionKB.import_json`` reads)."""
    from robomem.kb import EXPORT_VERSION, KB_FORMAT

    kb = _service(request).reader()
    return _json(
        {"format": KB_FORMAT, "version": EXPORT_VERSION, "motions": list(kb.export_records())}
    )


@router.delete(
    "/v1/motions/{motion_id}",
    response_model=Deleted,
    responses=_responses(404),
    openapi_extra=_scope("admin"),
)
def delete_motion(request: Request, motion_id: MotionId) -> Response:
    """Remove one motion (one transaction)."""
    from robomem.kb import MotionKB

    with MotionKB(_service(request).config.kb) as kb:
        try:
            kb.delete(motion_id)
        except UsageError:
            raise _no_motion(motion_id) from None
    return _json({"deleted": motion_id})


@router.post(
    "/v1/recall",
    response_model=RecallAnswer,
    responses=_responses(404),
    openapi_extra=_scope("read"),
)
async def recall(request: Request, body: RecallRequest) -> Response:
    """The stored motions that fit a move from start to goal, adapted to them (as
    ``robomem recall --json`` prints them); 404 when nothing is stored under the key."""
    service = _service(request)
    loop = asyncio.get_running_loop()
    body_bytes = await loop.run_in_executor(service.recalling, service.recall, body)
    return Response(body_bytes, media_type="application/json")


@router.post(
    "/v1/plan",
    response_model=PlanAnswer,
    responses=_responses(409),
    openapi_extra=_scope("read"),
)
async def plan(request: Request, body: PlanRequest) -> Response:
    """A collision-free joint path from start_joints to the goal pose (x y z qx qy qz qw
    of the tip in the base link), from memory (as ``robomem plan --json`` prints it)."""
    service = _service(request)
    if service.planning is None:
        raise HTTPException(
            409, "this server plans nothing: it was started without --urdf and --scene"
        )
    loop = asyncio.get_running_loop()
    return _json(await loop.run_in_executor(service.planning, service.plan, body))


_UPLOAD_BODY = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["task_log", "motion_logs", "frame", "reference"],
                    "properties": {
                        "task_log": {"type": "string", "format": "binary"},
                        "motion_logs": {
                            "type": "array",
                            "items": {"type": "string", "format": "binary"},
                        },
                        "frame": {"type": "string"},
                        "reference": {"type": "string"},
                        "task": {"type": "string"},
                    },
                }
            },
            "application/json": {"schema": {"$ref": "#/components/schemas/TrajectoriesIn"}},
        },
    }
}


@router.post(
    "/v1/episodes",
    response_model=Uploaded,
    responses=_responses(415),
    openapi_extra=_scope("write", **_UPLOAD_BODY),
)
async def episodes(request: Request) -> Response:
    """Store episodes: a task log (``task_log``, OWL) with its motion logs
    (``motion_logs``: tf.json, plain or gzip, ROS 1 bag, MCAP, ROS 2 .db3) and the form
    fields frame, reference and task (as ``robomem ingest``), or JSON trajectories.
    Answers the episode ids stored and those skipped, with why."""
    from starlette.concurrency import run_in_threadpool

    service = _service(request)
    kind = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if kind == "application/json":
        value = parse_json(await request.body())
        try:
            given = TrajectoriesIn.model_validate(value)
        except ValidationError as exc:
            raise HTTPException(422, _validation_text(exc.errors())) from None
        return _json(await run_in_threadpool(_store_trajectories, service, given))
    if kind == "multipart/form-data":
        folder = service.config.store / f"{UPLOAD_PREFIX}{uuid.uuid4().hex}"
        folder.mkdir()
        try:
            upload = await _receive_upload(request, folder, service.config.max_body_bytes)
            return _json(await run_in_threadpool(_ingest_upload, service, folder, upload))
        finally:
            await run_in_threadpool(shutil.rmtree, folder, True)
    raise HTTPException(
        415, f"content type {kind or 'none'}: expected multipart/form-data or application/json"
    )


@router.post(
    "/v1/learn",
    response_model=JobStarted,
    status_code=202,
    responses=_responses(),
    openapi_extra=_scope("write"),
)
def learn(request: Request, body: LearnRequest | None = None) -> Response:
    """Start learning stereotypes from the episode store into the KB (as ``robomem
    learn``), as a job; ``GET /v1/jobs/{job}`` says how it goes."""
    params = (body or LearnRequest()).model_dump()
    job = _service(request).jobs.submit(params)
    return _json({"job": job.id}, status=202)


@router.get(
    "/v1/jobs/{job_id}",
    response_model=JobAnswer,
    responses=_responses(404),
    openapi_extra=_scope("read"),
)
def job(request: Request, job_id: Annotated[str, PathParam(max_length=64)]) -> Response:
    """A job's state (queued, running, done, failed), and its result or error."""
    found = _service(request).jobs.get(job_id)
    if found is None:
        raise HTTPException(404, f"no job {job_id!r} (jobs are forgotten when the server stops)")
    answer = found.to_json()
    if "error" in answer:
        answer["error"] = _service(request).scrub(answer["error"])
    return _json(answer)


# --- uploads --------------------------------------------------------------------------


@dataclass
class _Upload:
    fields: dict[str, str]
    files: list[tuple[str, str, Path, str]]  # field, name as sent, where, sha256


async def _receive_upload(request: Request, folder: Path, limit: int) -> _Upload:
    """Stream a multipart body into ``folder``: each file under a name the server gives
    (``file-<k>``), fields in memory (at most 64 KiB each)."""
    from python_multipart.exceptions import FormParserError
    from python_multipart.multipart import MultipartParser, parse_options_header

    _, params = parse_options_header(request.headers.get("content-type", ""))
    boundary = params.get(b"boundary")
    if not boundary:
        raise HTTPException(422, "multipart/form-data without a boundary")
    fields: dict[str, str] = {}
    files: list[tuple[str, str, Path, str]] = []
    state: dict[str, Any] = {"header": b"", "value": b"", "disposition": b"", "out": None}
    field_data = bytearray()

    def on_part_begin() -> None:
        state.update(disposition=b"", out=None, name=None, filename=None)
        field_data.clear()

    def on_header_field(data: bytes, start: int, end: int) -> None:
        state["header"] += data[start:end]

    def on_header_value(data: bytes, start: int, end: int) -> None:
        state["value"] += data[start:end]

    def on_header_end() -> None:
        if state["header"].lower() == b"content-disposition":
            state["disposition"] = state["value"]
        state["header"], state["value"] = b"", b""

    def on_headers_finished() -> None:
        _, options = parse_options_header(state["disposition"])
        if b"name" not in options:
            raise HTTPException(422, "a multipart part without a name")
        state["name"] = options[b"name"].decode("utf-8", "replace")[:64]
        if b"filename" in options:
            if len(files) >= 64:
                raise HTTPException(422, "more than 64 files in one upload")
            where = folder / f"file-{len(files)}"
            state["out"] = where.open("xb")
            state["hash"] = hashlib.sha256()
            sent = options[b"filename"].decode("utf-8", "replace")[:200]
            state["filename"] = sent or f"{state['name']} (file {len(files) + 1})"
            state["where"] = where

    def on_part_data(data: bytes, start: int, end: int) -> None:
        piece = data[start:end]
        if state["out"] is None:
            if len(field_data) + len(piece) > 65536:
                raise HTTPException(422, f"form field {state['name']!r} is over 64 KiB")
            field_data.extend(piece)
        else:
            state["out"].write(piece)
            state["hash"].update(piece)

    def on_part_end() -> None:
        if state["out"] is None:
            if len(fields) >= 32:
                raise HTTPException(422, "more than 32 form fields")
            fields[state["name"]] = field_data.decode("utf-8", "replace")
        else:
            state["out"].close()
            files.append(
                (state["name"], state["filename"], state["where"], state["hash"].hexdigest())
            )
            state["out"] = None

    parser = MultipartParser(
        boundary,
        {
            "on_part_begin": on_part_begin,
            "on_part_data": on_part_data,
            "on_part_end": on_part_end,
            "on_header_field": on_header_field,
            "on_header_value": on_header_value,
            "on_header_end": on_header_end,
            "on_headers_finished": on_headers_finished,
        },
    )
    try:
        async for chunk in request.stream():
            parser.write(chunk)
        parser.finalize()
    except FormParserError as exc:
        raise HTTPException(422, f"not valid multipart/form-data ({exc})") from None
    finally:
        if state["out"] is not None:
            state["out"].close()
    return _Upload(fields, files)


_MAGIC = (
    (b"\x1f\x8b", ".tf.json.gz"),
    (b"#ROSBAG V2.0", ".bag"),
    (b"\x89MCAP0\r\n", ".mcap"),
    (b"SQLite format 3\x00", ".db3"),
)


def _check_chunks(path: Path, cap: int, name: str) -> None:
    """413 when a bag's compressed chunks unpack to more than ``cap``, 422 when they are
    not what they say (``name``: the file as the request named it)."""
    from robomem.errors import FormatError
    from robomem.io.bags import UnpackLimitError, check_unpacked_size

    try:
        check_unpacked_size(path, cap)
    except UnpackLimitError as exc:
        detail = str(exc).replace(str(path), name)
        raise HTTPException(413, f"{detail} ({cap / 2**20:g} MiB)") from None
    except FormatError as exc:
        raise HTTPException(422, str(exc).replace(str(path), name)) from None


def _note_on_stderr(text: str) -> None:
    """A note on reading an upload (its task context spelled otherwise) on stderr."""
    print(text, file=sys.stderr)


def _ingest_upload(service: _Service, folder: Path, upload: _Upload) -> dict[str, Any]:
    """Cut the uploaded logs into episodes and store them (in a worker thread)."""
    from robomem.extract import attach_objects, extract_trajectories
    from robomem.ingest import resolve_task_context
    from robomem.io.knowrob import read_tasks
    from robomem.io.motion import load_buffer
    from robomem.io.sightings import read_sightings

    config = service.config
    task_logs = [f for f in upload.files if f[0] == "task_log"]
    motion_logs = [f for f in upload.files if f[0] == "motion_logs"]
    others = sorted({f[0] for f in upload.files} - {"task_log", "motion_logs"})
    if others:
        raise HTTPException(422, f"unknown file fields {others}: expected task_log, motion_logs")
    if len(task_logs) != 1:
        raise HTTPException(422, f"expected one task log (task_log), got {len(task_logs)}")
    if not motion_logs:
        raise HTTPException(422, "expected at least one motion log (motion_logs)")
    unknown = sorted(set(upload.fields) - {"frame", "reference", "task"})
    if unknown:
        raise HTTPException(422, f"unknown form fields {unknown}: expected frame, reference, task")
    frame, reference = upload.fields.get("frame"), upload.fields.get("reference")
    if not frame or not reference:
        raise HTTPException(422, "the form fields frame and reference are needed")
    names: dict[str, str] = {}  # server path -> the name the client sent
    paths, sources = [], []
    for k, (_, sent, where, digest) in enumerate(motion_logs):
        with where.open("rb") as f:
            head = f.read(16)
        suffix = next((s for magic, s in _MAGIC if head.startswith(magic)), ".tf.json")
        target = folder / f"motion-{k}{suffix}"
        if suffix == ".tf.json.gz":  # unpacked here, with a cap: a bomb is a 413
            target = folder / f"motion-{k}.tf.json"
            gunzip_capped(where, target, config.max_unpacked_bytes, name=sent)
            where.unlink()
        else:
            where.rename(target)
            _check_chunks(target, config.max_unpacked_bytes, sent)
        names[str(target)] = sent
        paths.append(target)
        sources.append(f"upload:sha256:{digest}")
    _, sent_log, log_where, log_digest = task_logs[0]
    log_path = folder / "task-log.owl"
    log_where.rename(log_path)
    names[str(log_path)] = sent_log
    # The episodes name their sources by content (the same upload again is the same
    # episode, skipped as already stored), never by the server's passing file names.
    ids = {str(p): src for p, src in zip(paths, sources, strict=True)}
    ids[str(log_path)] = f"upload:sha256:{log_digest}"

    def named(text: str) -> str:
        for path, sent in names.items():
            text = text.replace(path, sent)
        return service.scrub(text.replace(str(folder), "upload"))

    try:
        log = read_tasks(log_path)
        context = resolve_task_context(
            "task", upload.fields.get("task"), log.tasks, on_note=_note_on_stderr
        )
        chosen = log.select(context=context)
        if not chosen:
            raise HTTPException(422, f"{sent_log}: no task to extract")
        sightings = read_sightings(log_path)
        buffer, _ = load_buffer(paths)
        result = extract_trajectories(
            chosen, buffer, frame=frame, reference=reference, sources=sources
        )
        placed, _ = attach_objects(result.trajectories, [(sightings, log.by_id())], buffer)
    except RobomemError as exc:
        raise HTTPException(422, named(str(exc))) from None
    renamed = [
        replace(t, meta={**t.meta, "sources": [ids.get(v, v) for v in t.meta["sources"]]})
        for t in placed
    ]
    return _write(service, renamed)


def _store_trajectories(service: _Service, given: TrajectoriesIn) -> dict[str, Any]:
    import numpy as np

    from robomem.model import Trajectory

    items = []
    for k, t in enumerate(given.trajectories):
        try:
            items.append(
                Trajectory(
                    times=np.array(t.times, dtype=np.float64),
                    positions=np.array(t.positions, dtype=np.float64).reshape(-1, 3),
                    orientations=None
                    if t.orientations is None
                    else np.array(t.orientations, dtype=np.float64).reshape(-1, 4),
                    frame=t.frame,
                    reference=t.reference,
                    meta=t.meta,
                )
            )
        except (RobomemError, ValueError, TypeError) as exc:
            raise HTTPException(422, f"trajectories[{k}]: {exc}") from None
    return _write(service, items)


def _write(service: _Service, items: list[Any]) -> dict[str, Any]:
    """Write episodes into the store (one writer at a time): the ids stored, the skipped."""
    import pyarrow.parquet as pq

    from robomem.errors import StoreBusyError
    from robomem.io.store import write_episodes

    with service.store_lock:
        try:
            written = write_episodes(service.config.store, items)
        except StoreBusyError:
            raise  # another process writes the store: 503, try again (the error handler)
        except RobomemError as exc:
            raise HTTPException(422, service.scrub(str(exc))) from None
    stored = (
        [str(v) for v in pq.read_table(written[0], columns=["episode_id"]).column(0).to_pylist()]
        if written
        else []
    )
    # The part holds the kept episodes in the order given: walk both to tell which.
    out_stored, skipped, seen = [], [], set()
    k = 0
    for item in items:
        task_id = item.meta.get("task_id")
        key = (task_id, item.frame, item.reference, tuple(sorted(item.meta.get("sources") or ())))
        if not isinstance(task_id, str):
            out_stored.append(stored[k])
            k += 1
        elif k < len(stored) and stored[k] == task_id and key not in seen:
            out_stored.append(task_id)
            k += 1
        else:
            why = "given more than once" if key in seen else "already in the store"
            skipped.append({"id": task_id, "why": why})
        seen.add(key)
    return {"stored": out_stored, "skipped": skipped}


# --- the application ------------------------------------------------------------------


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
