"""Hostile requests: a clear 4xx each, and nothing written into the store but the
store's own files (its file list is the same before and after)."""

from __future__ import annotations

import bz2
import gzip
import http.client
import json
import os
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import urlsplit

import pytest
from serving import EXPERIMENTS, Server, start_server

LIMIT_MB = 2  # the server's body limit in these tests
UNPACKED_MB = 8


@pytest.fixture(scope="module")
def small(memory: tuple[Path, Path, Path]) -> Iterator[Server]:
    folder, kb, store = memory
    extra = ["--max-body-mb", str(LIMIT_MB), "--max-unpacked-mb", str(UNPACKED_MB)]
    running = start_server(folder, kb, store, extra=extra)
    yield running
    running.stop()


def files(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def multipart(parts: list[tuple[str, str | None, bytes]]) -> tuple[bytes, str]:
    boundary = "hostile-boundary-0123456789"
    out = b""
    for name, filename, data in parts:
        disposition = f'form-data; name="{name}"'
        if filename is not None:
            disposition += f'; filename="{filename}"'
        out += f"--{boundary}\r\nContent-Disposition: {disposition}\r\n\r\n".encode() + data
        out += b"\r\n"
    return out + f"--{boundary}--\r\n".encode(), f"multipart/form-data; boundary={boundary}"


def upload(
    server: Server, task_log: tuple[str, bytes], motion: tuple[str, bytes], **fields: str
) -> tuple[int, str]:
    parts: list[tuple[str, str | None, bytes]] = [
        ("frame", None, b"panda_hand"),
        ("reference", None, b"panda_link0"),
        *((k, None, v.encode()) for k, v in fields.items()),
        ("task_log", task_log[0], task_log[1]),
        ("motion_logs", motion[0], motion[1]),
    ]
    body, kind = multipart(parts)
    status, _, answer = server.request(
        "POST",
        "/v1/episodes",
        token=server.tokens["write"],
        body=body,
        headers={"Content-Type": kind},
    )
    return status, json.loads(answer)["detail"] if status >= 400 else answer.decode()


def raw(
    server: Server,
    headers: dict[str, str],
    chunks: list[bytes],
    *,
    path: str = "/v1/recall",
    kind: str = "application/json",
) -> tuple[int, str]:
    """A POST sent by hand: given headers, then the body in chunks (chunked transfer
    encoding when no Content-Length is given); the answer even when the server answers
    before the whole body is sent."""
    where = urlsplit(server.url)
    conn = http.client.HTTPConnection(where.hostname, where.port, timeout=60)
    try:
        conn.putrequest("POST", path)
        for k, v in headers.items():
            conn.putheader(k, v)
        conn.putheader("Authorization", f"Bearer {server.tokens['write']}")
        conn.putheader("Content-Type", kind)
        chunked = "Content-Length" not in headers
        if chunked:
            conn.putheader("Transfer-Encoding", "chunked")
        conn.endheaders()
        try:
            for chunk in chunks:
                conn.send(b"%x\r\n%s\r\n" % (len(chunk), chunk) if chunked else chunk)
            if chunked:
                conn.send(b"0\r\n\r\n")
        except (BrokenPipeError, ConnectionResetError):
            pass  # the server answered and closed before the whole body was sent
        answer = conn.getresponse()
        return answer.status, json.loads(answer.read())["detail"]
    finally:
        conn.close()


def bag_bomb(packed: bytes, *, claimed: int) -> bytes:
    """A ROS 1 bag (format 2.0) of one bz2 chunk, from the format's record layout."""

    def record(fields: dict[str, bytes], data: bytes) -> bytes:
        header = b"".join(
            len(f"{k}=".encode() + v).to_bytes(4, "little") + f"{k}=".encode() + v
            for k, v in fields.items()
        )
        n = len(header).to_bytes(4, "little")
        return n + header + len(data).to_bytes(4, "little") + data

    size = claimed.to_bytes(4, "little")
    head = record({"op": b"\x03", "index_pos": b"\0" * 8}, b" " * 64)
    chunk = record({"op": b"\x05", "compression": b"bz2", "size": size}, packed)
    return b"#ROSBAG V2.0\n" + head + chunk


def test_hostile_requests_get_a_clear_4xx_and_write_nothing(small: Server) -> None:
    server = small
    before = files(server.store)
    limit = LIMIT_MB * 2**20
    log = (EXPERIMENTS[0] / "task_log.owl").read_bytes()
    motion = (EXPERIMENTS[0] / "tf.json.gz").read_bytes()

    # Over the limit by Content-Length: 413 before the body is read.
    status, detail = raw(server, {"Content-Length": str(limit + 1)}, [b"{" * 1000])
    assert status == 413 and "limit" in detail
    # Chunked, no length: counted as it streams.
    status, detail = raw(server, {}, [b" " * 65536] * (limit // 65536 + 2))
    assert status == 413 and "limit" in detail
    # An upload over the limit, with a truthful length.
    body, kind = multipart([("task_log", "a.owl", log), ("motion_logs", "tf", os.urandom(limit))])
    status, detail = raw(
        server, {"Content-Length": str(len(body))}, [body], path="/v1/episodes", kind=kind
    )
    assert status == 413, detail

    # JSON too deep, numbers not finite.
    deep = b'{"start": ' + b"[" * 200 + b"]" * 200 + b"}"
    for body, words in (
        (deep, "deeper than 32"),
        (b'{"start": [NaN, 0, 0], "goal": [0, 0, 0], "task": "GRASP", "frame": "f"}', "NaN"),
        (b'{"start": [1e999, 0, 0], "goal": [0, 0, 0], "task": "GRASP", "frame": "f"}', "1e999"),
        (b'{"start": [0, 0, 0], "goal": [-Infinity, 0, 0], "task": "G", "frame": "f"}', "Infinity"),
    ):
        status, detail = raw(server, {"Content-Length": str(len(body))}, [body])
        assert status == 422 and words in detail, (status, detail)

    # A gzip bomb as tf.json.gz: 20 MiB of zeros packed into 20 KiB, over the unpack cap.
    bomb = gzip.compress(b"\0" * (20 * 2**20), compresslevel=9)
    assert len(bomb) < limit
    status, detail = upload(server, ("task_log.owl", log), ("tf.json.gz", bomb), task="GRASP")
    assert status == 413 and "tf.json.gz" in detail and "unpacks" in detail, detail
    # A ROS 1 bag whose one bz2 chunk unpacks to 20 MiB of zeros (and says it is 100
    # bytes): the chunks are unpacked and counted under the cap before any reader.
    bag = bag_bomb(bz2.compress(b"\0" * (20 * 2**20)), claimed=100)
    assert len(bag) < limit
    status, detail = upload(server, ("task_log.owl", log), ("run.bag", bag), task="GRASP")
    assert status == 413 and "run.bag" in detail and "unpack" in detail, detail
    # Binary garbage as the task log; a truncated gzip motion log.
    status, detail = upload(server, ("task_log.owl", os.urandom(4096)), ("tf.json.gz", motion))
    assert status == 422 and "task_log.owl" in detail, detail
    status, detail = upload(server, ("task_log.owl", log), ("tf.json.gz", motion[:5000]))
    assert status == 422 and "truncated" in detail, detail
    # Path-like file names: never used, only echoed in messages.
    for name in ("../../etc/passwd", "/etc/passwd", "..\\..\\x", "a/../../b.owl", ".."):
        status, detail = upload(server, (name, os.urandom(512)), (name, motion))
        assert status == 422, (name, detail)
        status, detail = upload(server, ("ok.owl", log), (name, b"\x00\x01binary motion"))
        assert status == 422, (name, detail)
    # Multipart without a boundary, or not multipart at all.
    status, _, body = server.request(
        "POST",
        "/v1/episodes",
        token=server.tokens["write"],
        body=b"x",
        headers={"Content-Type": "multipart/form-data"},
    )
    assert status == 422 and b"boundary" in body
    status, _, body = server.request(
        "POST",
        "/v1/episodes",
        token=server.tokens["write"],
        body=b"x",
        headers={"Content-Type": "text/plain"},
    )
    assert status == 415

    assert files(server.store) == before
    assert not any(p.name.startswith(".upload-") for p in server.store.iterdir())
    assert not Path("/etc/passwd").read_bytes().startswith(b"\x00")  # untouched
    assert server.request("GET", "/v1/health", token=server.tokens["read"])[0] == 200
