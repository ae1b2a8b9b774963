"""The endpoints of ``robomem serve`` under ``/v1``, on one :data:`router`; each names the
scope it needs."""

from __future__ import annotations

import asyncio
import shutil
import uuid
from typing import Annotated

from fastapi import APIRouter, Depends, HTTPException, Query, Request
from fastapi import Path as PathParam
from fastapi.responses import Response
from fastapi.security import HTTPBearer
from pydantic import ValidationError

from robomem.errors import UsageError
from robomem.serve.access import _scope, _ScopedRoute
from robomem.serve.config import UPLOAD_PREFIX
from robomem.serve.limits import parse_json
from robomem.serve.responses import _json, _responses, _validation_text
from robomem.serve.schemas import (
    Deleted,
    Export,
    Health,
    JobAnswer,
    JobStarted,
    Key,
    KeyText,
    LearnRequest,
    Motion,
    PlanAnswer,
    PlanRequest,
    RecallAnswer,
    RecallRequest,
    Summary,
    TrajectoriesIn,
    Uploaded,
    Version,
)
from robomem.serve.service import _service
from robomem.serve.uploads import _ingest_upload, _receive_upload, _store_trajectories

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
