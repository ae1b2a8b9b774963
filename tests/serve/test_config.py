"""The server's settings: the per-request timeout, CORS, the warning off loopback."""

from __future__ import annotations

import asyncio
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from typer.testing import CliRunner

from robomem.serve import ServeConfig, create_app
from robomem.serve.auth import add_token
from robomem.serve.limits import Timeout


def _sleeper(seconds: float) -> Any:
    """An ASGI app answering 200 "slept" after ``seconds``."""

    async def app(scope: Any, receive: Any, send: Any) -> None:
        await asyncio.sleep(seconds)
        await send({"type": "http.response.start", "status": 200, "headers": []})
        await send({"type": "http.response.body", "body": b"slept"})

    return app


async def _get(app: Any) -> httpx.Response:
    transport = httpx.ASGITransport(app=app)
    async with httpx.AsyncClient(transport=transport, base_url="http://test") as client:
        return await client.get("/")


def test_a_request_over_the_timeout_is_a_503_saying_so() -> None:
    answer = asyncio.run(_get(Timeout(_sleeper(2.0), seconds=0.2)))
    assert answer.status_code == 503
    assert "longer than the server's timeout (0.2 s)" in answer.json()["detail"]


def test_a_request_within_the_timeout_is_answered_as_the_app_answers() -> None:
    answer = asyncio.run(_get(Timeout(_sleeper(0.01), seconds=5.0)))
    assert (answer.status_code, answer.content) == (200, b"slept")


@pytest.fixture
def folder(tmp_path: Path) -> Iterator[tuple[Path, str]]:
    token = add_token(tmp_path / "tokens.json", "ops", ["read"])
    yield tmp_path, token


def _app(folder: Path, **settings: Any) -> Any:
    config = ServeConfig(
        kb=folder / "motions.sqlite",
        store=folder / "episodes",
        tokens=folder / "tokens.json",
        **settings,
    )
    return create_app(config)


class _Client:
    """Requests to an ASGI app in this process (httpx's ASGI transport), one at a time."""

    def __init__(self, app: Any) -> None:
        self.app = app

    def __enter__(self) -> _Client:
        return self

    def __exit__(self, *_: object) -> None:
        self.app.state.service.close()

    def request(self, method: str, url: str, **kw: Any) -> httpx.Response:
        async def go() -> httpx.Response:
            transport = httpx.ASGITransport(app=self.app)
            async with httpx.AsyncClient(transport=transport, base_url="http://test") as c:
                return await c.request(method, url, **kw)

        return asyncio.run(go())

    def get(self, url: str, **kw: Any) -> httpx.Response:
        return self.request("GET", url, **kw)

    def post(self, url: str, **kw: Any) -> httpx.Response:
        return self.request("POST", url, **kw)

    def options(self, url: str, **kw: Any) -> httpx.Response:
        return self.request("OPTIONS", url, **kw)


def _preflight(client: _Client, origin: str) -> httpx.Response:
    return client.options(
        "/v1/health",
        headers={
            "Origin": origin,
            "Access-Control-Request-Method": "GET",
            "Access-Control-Request-Headers": "Authorization",
        },
    )


def test_cors_is_off_by_default(folder: tuple[Path, str]) -> None:
    path, token = folder
    with _Client(_app(path)) as client:
        preflight = _preflight(client, "https://ops.example")
        assert "access-control-allow-origin" not in preflight.headers
        answer = client.get(
            "/v1/health",
            headers={"Authorization": f"Bearer {token}", "Origin": "https://ops.example"},
        )
        assert answer.status_code == 200
        assert "access-control-allow-origin" not in answer.headers


def test_cors_allows_only_the_origins_named(folder: tuple[Path, str]) -> None:
    path, token = folder
    with _Client(_app(path, cors_origins=("https://ops.example",))) as client:
        allowed = _preflight(client, "https://ops.example")
        assert allowed.status_code == 200
        assert allowed.headers["access-control-allow-origin"] == "https://ops.example"
        assert "Authorization" in allowed.headers["access-control-allow-headers"]
        other = _preflight(client, "https://elsewhere.example")
        assert other.status_code == 400
        assert "access-control-allow-origin" not in other.headers
        answer = client.get(
            "/v1/health",
            headers={"Authorization": f"Bearer {token}", "Origin": "https://ops.example"},
        )
        assert answer.headers["access-control-allow-origin"] == "https://ops.example"
        # CORS lets a browser read answers; it does not stand in for the token
        assert (
            client.get("/v1/health", headers={"Origin": "https://ops.example"}).status_code == 401
        )


@pytest.mark.parametrize(
    ("host", "warned"),
    [
        ("127.0.0.1", False),
        ("127.0.0.2", False),
        ("::1", False),
        ("localhost", False),
        ("0.0.0.0", True),  # never bound: uvicorn.run is replaced below
        ("::", True),
        ("192.168.1.20", True),
    ],
)
def test_serve_warns_when_not_on_loopback(
    folder: tuple[Path, str], monkeypatch: pytest.MonkeyPatch, host: str, warned: bool
) -> None:
    import uvicorn

    from robomem.cli import app

    path, _ = folder
    ran: list[dict[str, Any]] = []
    monkeypatch.setattr(uvicorn, "run", lambda service, **kw: ran.append(kw))
    args = ["serve", "--kb", str(path / "motions.sqlite"), "--store", str(path / "episodes")]
    args += ["--tokens", str(path / "tokens.json"), "--host", host, "--port", "8765"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    assert [(r["host"], r["port"]) for r in ran] == [(host, 8765)]
    said = result.output + (result.stderr if result.stderr_bytes is not None else "")
    assert ("not loopback" in said) is warned, said
    if warned:
        assert "TLS" in said


def test_the_settings_reach_the_app(folder: tuple[Path, str]) -> None:
    path, token = folder
    app = _app(path, timeout=7.5, max_body_bytes=1234)
    with _Client(app) as client:
        big = client.post(
            "/v1/recall",
            content=json.dumps({"pad": "x" * 5000}),
            headers={"Authorization": f"Bearer {token}", "Content-Type": "application/json"},
        )
        assert big.status_code == 413


def test_recall_answers_by_orjson_are_the_cli_json(tmp_path: Path) -> None:
    import numpy as np

    from robomem.average import stereotype
    from robomem.kb import MotionKB
    from robomem.recall import recall, recall_json
    from robomem.serve.app import RecallRequest, _encode, _recall_answer

    rng = np.random.default_rng(3)
    base = np.cumsum(rng.normal(scale=0.01, size=(40, 3)), axis=0)
    with MotionKB(tmp_path / "m.sqlite") as kb:
        for k in range(3):
            members = [
                base * (1 + 0.1 * k) + rng.normal(scale=1e-3, size=base.shape) for _ in range(3)
            ]
            kb.add(
                stereotype(members, "warp", n_jobs=1), task="GRASP", frame="hand", reference="base"
            )
    request = RecallRequest(
        start=[0.1, 0.2, 0.3], goal=[0.4, 0.1, 0.2], task="GRASP", frame="hand",
        eps_delta=10.0, rotate=True,
    )  # fmt: skip
    with MotionKB(tmp_path / "m.sqlite", readonly=True) as kb:
        found = recall(
            kb, request.start, request.goal, task="GRASP", frame="hand", eps_delta=10.0, rotate=True
        )
    assert len(found) == 3
    cli = json.dumps(
        recall_json(found, "GRASP", "hand", None, None, request.start, request.goal, 10.0, True)
    )
    assert json.loads(_encode(_recall_answer(found, request))) == json.loads(cli)
    # strided arrays and numpy scalars, which orjson leaves to its default
    grid = np.arange(12.0).reshape(3, 4)
    assert json.loads(_encode({"a": grid[:, ::2], "b": np.float32(1.5)})) == {
        "a": grid[:, ::2].tolist(),
        "b": 1.5,
    }


def test_an_upload_while_another_process_writes_the_store_is_a_503(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import subprocess
    import sys
    import textwrap

    from robomem.io.store import lock as store_module  # where writing reads it

    token = add_token(tmp_path / "tokens.json", "robot", ["read", "write"])
    monkeypatch.setattr(store_module, "LOCK_TIMEOUT", 0.3)
    body = {
        "trajectories": [
            {"times": [0.0, 1.0], "positions": [[0, 0, 0], [0.1, 0, 0]], "meta": {"task_id": "a"}}
        ]
    }
    holder = textwrap.dedent(
        """
        import sys, time
        from robomem.io.store import writing
        with writing(sys.argv[1]):
            print("holding", flush=True)
            sys.stdin.readline()
        """
    )
    with _Client(_app(tmp_path)) as client:
        other = subprocess.Popen(
            [sys.executable, "-c", holder, str(tmp_path / "episodes")],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            assert other.stdout is not None and other.stdout.readline() == "holding\n"
            busy = client.post(
                "/v1/episodes", json=body, headers={"Authorization": f"Bearer {token}"}
            )
        finally:
            other.communicate("done\n", timeout=60)
        assert busy.status_code == 503
        assert busy.headers["retry-after"] == "5"
        assert "is busy: another process is writing it (waited 0.3 s" in busy.json()["detail"]
        again = client.post("/v1/episodes", json=body, headers={"Authorization": f"Bearer {token}"})
        assert again.status_code == 200, again.text
        assert again.json()["stored"] == ["a"]
