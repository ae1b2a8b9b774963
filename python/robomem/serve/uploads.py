"""Uploads to ``POST /v1/episodes``: a multipart body streamed into a server-named folder,
its logs checked (gzip and bag chunks unpacked with a cap) and cut into episodes, or JSON
trajectories; either written into the episode store, one writer at a time."""

from __future__ import annotations

import hashlib
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from fastapi import HTTPException, Request

from robomem.errors import RobomemError
from robomem.serve.limits import gunzip_capped
from robomem.serve.schemas import TrajectoriesIn
from robomem.serve.service import _Service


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
