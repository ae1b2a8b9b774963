"""A client of ``robomem serve``, on the standard library alone (``urllib``).

A robot needs no package beyond robomem to talk to the service::

    from robomem.client import Client

    memory = Client("http://127.0.0.1:8765", token="rm_...")
    found = memory.recall([0.31, 0.0, 0.49], [0.6, 0.25, 0.3], task="GRASP",
                          frame="panda_hand")
    best = found["candidates"][0]["path"]           # as `robomem recall --json` prints
    job = memory.learn(task="GRASP")
    memory.wait(job)["result"]["stored"]            # the motions it stored

The methods are named as the library's functions (``recall``, ``plan``, ``learn``,
``export``, ...) and answer the service's JSON as plain Python values. An error answer
raises :class:`ServiceError` with the status and the server's one-line message.
"""

from __future__ import annotations

import json
import os
import time
import urllib.error
import urllib.parse
import urllib.request
import uuid
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from robomem.errors import RobomemError

__all__ = ["Client", "ServiceError"]


class ServiceError(RobomemError):
    """The service answered with an error.

    Attributes
    ----------
    status : int
        The HTTP status (401 no valid token, 403 lacking scope, 404, 409, 413, 422, 503).
    detail : str
        The server's message.
    """

    def __init__(self, status: int, detail: str, url: str) -> None:
        super().__init__(f"{url}: {status} {detail}")
        self.status = status
        self.detail = detail


def _file_part(boundary: str, field: str, name: str, data: bytes) -> bytes:
    safe = name.replace('"', "_").replace("\r", "_").replace("\n", "_")
    head = (
        f'--{boundary}\r\nContent-Disposition: form-data; name="{field}"; '
        f'filename="{safe}"\r\nContent-Type: application/octet-stream\r\n\r\n'
    )
    return head.encode("utf-8") + data + b"\r\n"


def _field_part(boundary: str, field: str, value: str) -> bytes:
    head = f'--{boundary}\r\nContent-Disposition: form-data; name="{field}"\r\n\r\n'
    return head.encode("utf-8") + value.encode("utf-8") + b"\r\n"


class Client:
    """A connection to a robomem service.

    Parameters
    ----------
    url : str
        The service, e.g. ``"http://127.0.0.1:8765"`` (``https://`` behind a TLS proxy).
    token : str, optional
        A bearer token (``robomem serve token add``); by default ``$ROBOMEM_TOKEN``.
    timeout : float
        Seconds to wait for an answer.
    """

    def __init__(self, url: str, token: str | None = None, *, timeout: float = 60.0) -> None:
        self.url = url.rstrip("/")
        self.token = token if token is not None else os.environ.get("ROBOMEM_TOKEN")
        self.timeout = float(timeout)

    def __repr__(self) -> str:
        return f"Client({self.url!r})"

    # -- the wire

    def _request(
        self,
        method: str,
        path: str,
        *,
        body: bytes | None = None,
        content_type: str | None = None,
        query: Mapping[str, Any] | None = None,
    ) -> Any:
        url = self.url + path
        if query:
            given = {k: v for k, v in query.items() if v is not None}
            if given:
                url += "?" + urllib.parse.urlencode(given)
        headers = {"Accept": "application/json"}
        if self.token:
            headers["Authorization"] = f"Bearer {self.token}"
        if content_type:
            headers["Content-Type"] = content_type
        request = urllib.request.Request(url, data=body, method=method, headers=headers)  # noqa: S310
        try:
            with urllib.request.urlopen(request, timeout=self.timeout) as answer:  # noqa: S310
                data = answer.read()
        except urllib.error.HTTPError as err:
            raw = err.read()
            try:
                detail = str(json.loads(raw)["detail"])
            except (ValueError, KeyError, TypeError):
                detail = raw.decode("utf-8", "replace")[:500] or str(err.reason)
            raise ServiceError(err.code, detail, url) from None
        return json.loads(data) if data else None

    def _post_json(self, path: str, value: Any) -> Any:
        body = json.dumps(value, allow_nan=False).encode("utf-8")
        return self._request("POST", path, body=body, content_type="application/json")

    # -- reading

    def health(self) -> dict[str, Any]:
        """``{"status": "ok"}`` when the service answers."""
        return dict(self._request("GET", "/v1/health"))

    def version(self) -> dict[str, Any]:
        """``{"robomem": version, "kb_schema": int}``."""
        return dict(self._request("GET", "/v1/version"))

    def keys(self) -> list[dict[str, Any]]:
        """Every key of the KB with how many motions it holds (``MotionKB.keys``)."""
        return list(self._request("GET", "/v1/keys"))

    def motions(
        self,
        task: str | None = None,
        frame: str | None = None,
        reference: str | None = None,
        robot: str | None = None,
    ) -> list[dict[str, Any]]:
        """Summaries of the stored motions (``MotionKB.list``); None matches any."""
        query = {"task": task, "frame": frame, "reference": reference, "robot": robot}
        return list(self._request("GET", "/v1/motions", query=query))

    def motion(self, id: int) -> dict[str, Any]:
        """One motion with its arrays, as ``MotionKB.export_json`` writes it."""
        return dict(self._request("GET", f"/v1/motions/{int(id)}"))

    def export(self) -> dict[str, Any]:
        """The whole KB as ``MotionKB.export_json`` writes it."""
        return dict(self._request("GET", "/v1/export"))

    def delete(self, id: int) -> dict[str, Any]:
        """Remove a motion (scope admin): ``{"deleted": id}``."""
        return dict(self._request("DELETE", f"/v1/motions/{int(id)}"))

    def recall(
        self,
        start: Sequence[float],
        goal: Sequence[float],
        *,
        task: str,
        frame: str,
        reference: str | None = None,
        robot: str | None = None,
        eps_delta: float = 0.05,
        limit: int = 5,
        rotate: bool = False,
    ) -> dict[str, Any]:
        """Recalled motions, adapted to ``start`` and ``goal``, as ``robomem recall --json``
        prints them (``candidates`` best first, each with its adapted ``path``)."""
        value: dict[str, Any] = {
            "start": [float(v) for v in start],
            "goal": [float(v) for v in goal],
            "task": task,
            "frame": frame,
            "eps_delta": float(eps_delta),
            "limit": int(limit),
            "rotate": bool(rotate),
        }
        if reference is not None:
            value["reference"] = reference
        if robot is not None:
            value["robot"] = robot
        return dict(self._post_json("/v1/recall", value))

    def plan(
        self,
        start_joints: Sequence[float],
        goal: Sequence[float],
        *,
        task: str = "GRASP",
        frame: str | None = None,
        fallback: str = "rrtconnect",
    ) -> dict[str, Any]:
        """A joint path to ``goal`` (x y z qx qy qz qw), as ``robomem plan --json``
        prints it (409 when the service has no robot and scene)."""
        value: dict[str, Any] = {
            "start_joints": [float(v) for v in start_joints],
            "goal": [float(v) for v in goal],
            "task": task,
            "fallback": fallback,
        }
        if frame is not None:
            value["frame"] = frame
        return dict(self._post_json("/v1/plan", value))

    # -- writing

    def upload_logs(
        self,
        task_log: str | os.PathLike[str],
        motion_logs: Sequence[str | os.PathLike[str]],
        *,
        frame: str,
        reference: str,
        task: str | None = None,
    ) -> dict[str, Any]:
        """Upload a task log and its motion logs (files, as ``robomem ingest`` reads);
        the service cuts and stores the episodes: ``{"stored": ids, "skipped": [...]}``."""
        boundary = uuid.uuid4().hex
        parts = [
            _field_part(boundary, "frame", frame),
            _field_part(boundary, "reference", reference),
        ]
        if task is not None:
            parts.append(_field_part(boundary, "task", task))
        log = Path(task_log)
        parts.append(_file_part(boundary, "task_log", log.name, log.read_bytes()))
        for m in motion_logs:
            path = Path(m)
            parts.append(_file_part(boundary, "motion_logs", path.name, path.read_bytes()))
        body = b"".join(parts) + f"--{boundary}--\r\n".encode()
        return dict(
            self._request(
                "POST",
                "/v1/episodes",
                body=body,
                content_type=f"multipart/form-data; boundary={boundary}",
            )
        )

    def upload_trajectories(self, trajectories: Sequence[Any]) -> dict[str, Any]:
        """Upload trajectories (``robomem.Trajectory`` or dicts of times, positions,
        orientations, frame, reference, meta) into the episode store."""
        items = []
        for t in trajectories:
            if isinstance(t, Mapping):
                items.append(dict(t))
                continue
            q = getattr(t, "orientations", None)
            items.append(
                {
                    "times": [float(v) for v in t.times],
                    "positions": [[float(v) for v in p] for p in t.positions],
                    "orientations": None if q is None else [[float(v) for v in r] for r in q],
                    "frame": t.frame,
                    "reference": t.reference,
                    "meta": dict(t.meta),
                }
            )
        return dict(self._post_json("/v1/episodes", {"trajectories": items}))

    def learn(
        self,
        *,
        task: str | None = None,
        frame: str | None = None,
        reference: str | None = None,
        min_cluster_size: int | None = None,
        tolerance: float = 0.01,
        noise: str = "keep",
    ) -> str:
        """Start a learn on the service (as ``robomem learn``); returns the job id."""
        value = {
            "task": task,
            "frame": frame,
            "reference": reference,
            "min_cluster_size": min_cluster_size,
            "tolerance": float(tolerance),
            "noise": noise,
        }
        return str(self._post_json("/v1/learn", value)["job"])

    def job(self, job: str) -> dict[str, Any]:
        """A job's state, and its result or error."""
        return dict(self._request("GET", f"/v1/jobs/{urllib.parse.quote(job, safe='')}"))

    def wait(self, job: str, *, timeout: float = 600.0, poll: float = 0.2) -> dict[str, Any]:
        """Wait for a job to finish; its last state (``done`` or ``failed``).

        Raises
        ------
        TimeoutError
            It did not finish within ``timeout`` seconds.
        """
        deadline = time.monotonic() + timeout
        while True:
            state = self.job(job)
            if state["state"] in ("done", "failed"):
                return state
            if time.monotonic() > deadline:
                raise TimeoutError(f"job {job} still {state['state']} after {timeout:g} s")
            time.sleep(poll)
