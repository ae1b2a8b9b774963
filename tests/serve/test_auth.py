"""Every endpoint × no token / malformed / unknown / read / write / admin: 401 with
``WWW-Authenticate: Bearer``, 403 or 2xx exactly as the scope table of the spec says."""

from __future__ import annotations

import json
import re
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from serving import PANDA, SHELF, SIM, Server, start_server

from robomem.serve.auth import SCOPES, add_token, remove_token

START = [0.31, 0.0, 0.49]
GOAL = [0.6, 0.25, 0.3]
RECALL = {"start": START, "goal": GOAL, "task": "GRASP", "frame": "panda_hand"}
PLAN = {
    "start_joints": [0, -0.785, 0, -2.356, 0, 1.571, 0.785],
    "goal": [0.532, 0.064, 0.204, -0.3472, -0.8566, 0.0017, -0.3817],
    "fallback": "none",
}
EPISODE = {
    "trajectories": [
        {"times": [0.0, 1.0], "positions": [[0, 0, 0], [0.1, 0, 0]], "meta": {"task_id": "t-auth"}}
    ]
}


def endpoints(job: str) -> list[tuple[str, str, str, Any]]:
    """(method, path, scope, JSON body) of every endpoint, as the spec's table has them."""
    return [
        ("GET", "/openapi.json", "read", None),
        ("GET", "/v1/health", "read", None),
        ("GET", "/v1/version", "read", None),
        ("GET", "/v1/keys", "read", None),
        ("GET", "/v1/motions?task=GRASP", "read", None),
        ("GET", "/v1/motions/1", "read", None),
        ("GET", "/v1/export", "read", None),
        ("POST", "/v1/recall", "read", RECALL),
        ("POST", "/v1/plan", "read", PLAN),
        ("POST", "/v1/episodes", "write", EPISODE),
        ("POST", "/v1/learn", "write", {"task": "NOTHING-LIKE-THIS"}),
        ("GET", f"/v1/jobs/{job}", "read", None),
        ("DELETE", "/v1/motions/2", "admin", None),
    ]


@pytest.fixture(scope="module")
def planning_server(memory: tuple[Path, Path, Path]) -> Iterator[Server]:
    pytest.importorskip("pybullet")
    folder, kb, store = memory
    extra = ["--urdf", str(PANDA), "--base-link", "panda_link0", "--tip-link", "panda_hand"]
    running = start_server(folder, kb, store, extra=[*extra, "--scene", str(SHELF)])
    yield running
    running.stop()


def test_every_endpoint_needs_a_token_with_its_scope(planning_server: Server) -> None:
    server = planning_server
    status, _, body = server.request(
        "POST", "/v1/learn", token=server.tokens["write"], json_body={"task": "NOTHING"}
    )
    assert status == 202
    job = json.loads(body)["job"]
    unknown = "rm_0123456789ab_" + "A" * 43
    callers: list[tuple[str, dict[str, str]]] = [
        ("none", {}),
        ("malformed", {"Authorization": "Bearer not-a-token"}),
        ("not bearer", {"Authorization": f"Basic {server.tokens['admin']}"}),
        ("unknown", {"Authorization": f"Bearer {unknown}"}),
        *((scope, {"Authorization": f"Bearer {server.tokens[scope]}"}) for scope in SCOPES),
    ]
    seen = []
    for method, path, scope, payload in endpoints(job):
        for caller, headers in callers:
            data = None if payload is None else json.dumps(payload).encode()
            if data is not None:
                headers = {**headers, "Content-Type": "application/json"}
            status, answer_headers, body = server.request(method, path, body=data, headers=headers)
            where = f"{method} {path} as {caller}: {status} {body[:200]!r}"
            if caller not in SCOPES:
                assert status == 401, where
                assert answer_headers.get("www-authenticate") == "Bearer", where
                assert "detail" in json.loads(body), where
            elif SCOPES.index(caller) < SCOPES.index(scope):
                assert status == 403, where
                assert scope in json.loads(body)["detail"], where
            else:
                assert 200 <= status < 300, where
            seen.append((method, path, caller, status))
    assert len(seen) == 13 * 7
    # The openapi.json served is the schema, and every operation in it was called.
    status, _, body = server.request("GET", "/openapi.json", token=server.tokens["read"])
    operations = {(m.upper(), p) for p, item in json.loads(body)["paths"].items() for m in item}
    called = {(m, p.split("?")[0]) for m, p, _, _ in endpoints(job)} - {("GET", "/openapi.json")}
    templated = {
        (m, re.sub(r"/motions/\d+$", "/motions/{motion_id}", p.replace(job, "{job_id}")))
        for m, p in called
    }
    assert templated == operations
    # No /docs, no /redoc.
    for path in ("/docs", "/redoc"):
        assert server.request("GET", path, token=server.tokens["admin"])[0] == 404


def test_a_removed_token_stops_working(server: Server) -> None:
    token = add_token(server.tokens_file, "short-lived", ["read"])
    deadline = time.monotonic() + 10  # the server reads the file again within a second
    while server.request("GET", "/v1/health", token=token)[0] != 200:
        assert time.monotonic() < deadline, "a new token does not work after 10 s"
        time.sleep(0.2)
    remove_token(server.tokens_file, "short-lived")
    deadline = time.monotonic() + 10
    while server.request("GET", "/v1/health", token=token)[0] == 200:
        assert time.monotonic() < deadline, "the removed token still works after 10 s"
        time.sleep(0.2)
    status, headers, _ = server.request("GET", "/v1/health", token=token)
    assert status == 401 and headers["www-authenticate"] == "Bearer"
    assert server.request("GET", "/v1/health", token=server.tokens["read"])[0] == 200


def test_a_token_with_a_wrong_secret_is_refused(server: Server) -> None:
    good = server.tokens["admin"]
    bad = good[:-4] + ("AAAA" if not good.endswith("AAAA") else "BBBB")
    assert server.request("GET", "/v1/health", token=bad)[0] == 401
    assert server.request("GET", "/v1/health", token=good)[0] == 200  # and cached now
    assert server.request("GET", "/v1/health", token=bad)[0] == 401


def test_the_token_file_keeps_no_secret(server: Server) -> None:
    text = server.tokens_file.read_text()
    for token in server.tokens.values():
        secret = token.split("_", 2)[2]  # the secret itself may hold "_" (base64url)
        assert len(secret) >= 40 and secret not in text
    assert server.tokens_file.stat().st_mode & 0o777 == 0o600
    assert SIM.exists()
