"""The memory service under load: ``robomem serve`` answering recalls while a learn job runs.

**The knowledge base.** The bundled simulated experiments (``examples/data/sim``: four
runs of the Panda, 475 tasks of every kind) are cut into episodes of panda_hand in
panda_link0 (``robomem.extract_trajectories``) and written into an episode store
(``robomem.write_episodes``) in a temporary folder; their 22 succeeded GRASPs are learned
(``robomem.learn.learn``) into 12 stereotypes. The motion KB of the bench holds 10,000
copies of those (``numpy.random.default_rng(0)``): copy *k* is stereotype *k* mod 12
moved by the library's own adaptation (``robomem.recall.adapt``, ``rotate=True``: turned
to the new direction, orientations too, then blended) onto a start
``N(0, 0.02²)`` per axis from its own and an end shifted by ``U(−0.15, 0.15)`` m in x and
y and ``N(0, 0.03²)`` in z, all under one key (GRASP, panda_hand in panda_link0).

**The requests.** 20,000 recalls (``rng(1)``, drawn as the copies are: a stereotype's
start and end, shifted the same way), ``eps_delta = 0.05``, ``limit = 5``, as
``POST /v1/recall`` bodies. Each answer is what ``robomem recall --json`` prints: every
candidate with its adapted path (times, positions, orientations), about 175 kB of JSON.

**The server.** ``robomem serve`` (uvicorn, one process, recalls on two threads) on
127.0.0.1 at a free port, started as a subprocess with a token of scope ``write`` made by
``robomem serve token add``; the KB above, the episode store above. At the start of the
load a learn job is started (``POST /v1/learn``, the task GOAL-PERFORM-ON-PROCESS-MODULE:
its 87 succeeded episodes, about 3 s of clustering and averaging into the same KB file,
in the server's learn process at nice +10), and started again each time it is done,
until the load ends: a learn runs all along.

**The load.** A bounded asyncio client (``httpx.AsyncClient``, HTTP/1.1 keep-alive, at
most 32 connections) in this process: 32 workers take the next request from a shared
counter until all 20,000 are sent, each timing its request from the call to the last
byte of the answer (the first 200 answers' JSON is parsed apart, not timed, and their
candidate ids compared with the in-process recall's); a request that fails or answers
anything but 200 is an error. The load stops at 20,000 requests or after
``--time-limit`` seconds (default 300), whichever comes first; a stop by the clock is
reported as a miss. Before it, the first 1,000 requests (a twentieth of the count, at
least 200) are sent by one client one after another, with no learn job: the server's
latency unloaded. ``--wrk`` also sends the same requests with Debian's ``wrk`` (2
threads, 32 connections, a Lua script that cycles through the bodies and stops each
thread after its half of the count, the same time limit) while a learn job runs again;
wrk's latency is to the last byte of the answer too, without parsing it.

**The peers, in process.** On the same KB file (opened read-only, as ``robomem recall``
does), one request after another, before the server starts: ``robomem.recall.recall``
of all the requests (throughput, p50, p99); the same recall plus the JSON answer
``robomem recall --json`` would print for it (its records, ``json.dumps``) on the first
1,000; and where a request's time goes in the server's own code (its token check after
one scrypt, its body parser under the limits and its pydantic model, the recall, its
answer's records and their JSON encoding by orjson), each step timed on its own.

**The floor.** With ``--wrk``, last, wrk sends ``GET /v1/health`` for 10 s from 32
connections with no learn job: the token check, the middleware and HTTP without any
KB work, the most answers a second this server gives at all. With the breakdown's JSON
encoding it bounds the recall rate, and Little's law bounds the p99: 32 clients that
each wait for their answer see a mean latency of 32 / rate, so p99 ≤ 20 ms needs at
least 1,600 answers a second.

Targets (issue 19) on this 2-core machine: ≥ 1,000 recalls/s and p99 ≤ 20 ms from the
asyncio client, with zero errors. The exit status is 1 when one is missed, when an
error occurred, when the load was stopped by the clock or when the server's candidates
differ from the in-process ones. The client and the server share the machine's two
cores (nothing is pinned: the server is meant to use what it has; the load average at
the start is printed, as other work on the machine colours every figure).
``--quick``: 2,000 stereotypes, 4,000 requests. ``--limit N``: N candidates a recall.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from _common import machine

ROOT = Path(__file__).resolve().parents[1]
SIM = ROOT / "examples" / "data" / "sim"

COUNT = 10_000
QUICK_COUNT = 2_000
REQUESTS = 20_000
QUICK_REQUESTS = 4_000
CONCURRENCY = 32
EPS = 0.05
LIMIT = 5
TARGET_RPS = 1_000.0
TARGET_P99_S = 20e-3
CHECKED = 200
LEARN_TASK = "GOAL-PERFORM-ON-PROCESS-MODULE"
KEY = {"task": "GRASP", "frame": "panda_hand", "reference": "panda_link0"}
START_TIMEOUT_S = 60.0


# --- the knowledge base ----------------------------------------------------------------


def ingest(store: Path) -> int:
    """The bundled experiments' episodes (every task) into an episode store."""
    from robomem.extract import extract_trajectories
    from robomem.io.knowrob import read_tasks
    from robomem.io.motion import load_buffer
    from robomem.io.store import write_episodes

    count = 0
    for folder in sorted(p for p in SIM.iterdir() if (p / "truth.json").is_file()):
        truth = json.loads((folder / "truth.json").read_text())
        buffer, _ = load_buffer(sorted(folder.glob("tf.json*")))
        tasks = read_tasks(folder / "task_log.owl")
        found = extract_trajectories(
            tasks.select(), buffer, frame=truth["gripper_frame"], reference=truth["reference_frame"]
        )
        write_episodes(store, found.trajectories)
        count += len(found.trajectories)
    return count


def shifted(rng: np.random.Generator, seeds: list[Any], count: int) -> list[tuple[Any, Any, Any]]:
    """``count`` (seed, start, goal): a seed's start and end, shifted as the docstring says."""
    picks = rng.integers(0, len(seeds), size=count)
    starts = rng.normal(scale=0.02, size=(count, 3))
    ends = np.column_stack(
        [
            rng.uniform(-0.15, 0.15, size=(count, 2)),
            rng.normal(scale=0.03, size=count),
        ]
    )
    out = []
    for k, i in enumerate(picks):
        st = seeds[int(i)]
        out.append((st, st.positions[0] + starts[k], st.positions[-1] + ends[k]))
    return out


def build_kb(path: Path, store: Path, count: int) -> tuple[list[Any], float]:
    """Learn the GRASP seeds from ``store``; fill the KB at ``path`` with ``count`` copies."""
    from robomem.kb import MotionKB
    from robomem.learn import learn
    from robomem.recall import adapt

    with tempfile.TemporaryDirectory(prefix="robomem-bench-serve-seeds-") as tmp:
        scratch = MotionKB(Path(tmp) / "seeds.sqlite")
        learn(store, scratch, task="GRASP", frame=KEY["frame"], reference=KEY["reference"])
        seeds = [scratch.get(m.id).stereotype for m in scratch.list(**KEY)]
        scratch.close()
    rng = np.random.default_rng(0)
    begin = time.perf_counter()
    with MotionKB(path) as kb:
        todo = shifted(rng, seeds, count)
        for lo in range(0, count, 1_000):
            kb.add_many(
                [
                    {"stereotype": adapt(st, s, g, rotate=True), **KEY}  # type: ignore[typeddict-item]
                    for st, s, g in todo[lo : lo + 1_000]
                ]
            )
    return seeds, time.perf_counter() - begin


def request_bodies(seeds: list[Any], count: int, limit: int) -> list[dict[str, Any]]:
    rng = np.random.default_rng(1)
    return [
        {
            "start": s.tolist(),
            "goal": g.tolist(),
            "task": KEY["task"],
            "frame": KEY["frame"],
            "eps_delta": EPS,
            "limit": limit,
        }
        for _, s, g in shifted(rng, seeds, count)
    ]


# --- in process ------------------------------------------------------------------------


def in_process(
    kb_path: Path, bodies: list[dict[str, Any]], limit: int, *, encode: bool
) -> tuple[np.ndarray, list[list[int]], list[int]]:
    """Seconds of each in-process recall (and its JSON answer, ``encode``); the ids; the
    answers' sizes in bytes (``encode``)."""
    from robomem.kb import MotionKB
    from robomem.recall import recall, recall_json

    seconds = np.empty(len(bodies))
    ids: list[list[int]] = []
    sizes: list[int] = []
    with MotionKB(kb_path, readonly=True) as kb:
        recall(kb, bodies[0]["start"], bodies[0]["goal"], task="GRASP", frame="panda_hand")
        for k, body in enumerate(bodies):
            begin = time.perf_counter()
            s, g = np.array(body["start"]), np.array(body["goal"])
            found = recall(
                kb, s, g, task=body["task"], frame=body["frame"], eps_delta=EPS, limit=limit
            )
            if encode:  # the answer as the server makes it (the CLI's own function)
                answer = recall_json(
                    found, body["task"], body["frame"], None, None, s, g, EPS, False
                )
                sizes.append(len(json.dumps(answer, allow_nan=False)))
            seconds[k] = time.perf_counter() - begin
            ids.append([item.candidate.id for item in found])
    return seconds, ids, sizes


def breakdown(
    kb_path: Path, tokens: Path, token: str, raw: list[bytes]
) -> list[tuple[str, np.ndarray]] | None:
    """Seconds of each step of a recall request, in process, with the server's own code.

    The token's fast check (after one scrypt), the body's parse under the limits and its
    validation, the recall, the answer's records and their JSON encoding. None when the
    server's modules do not have these functions (its internals changed).
    """
    from robomem.kb import MotionKB

    try:
        from robomem.serve.app import RecallRequest, _encode, _recall_answer, _recalled
        from robomem.serve.auth import TokenChecker
        from robomem.serve.limits import parse_json
    except ImportError as exc:
        print(f"(no breakdown: {exc})")
        return None
    checker = TokenChecker(tokens)
    checker.verify(token)
    steps: dict[str, list[float]] = {
        "token (HMAC-SHA256, compare_digest)": [],
        "body: parse under the limits + pydantic": [],
        "recall (KB query + adapt)": [],
        "answer: records": [],
        "answer: JSON (orjson)": [],
    }
    names = list(steps)
    with MotionKB(kb_path, readonly=True) as kb:
        for body in raw:
            t0 = time.perf_counter()
            assert checker.cached(token)
            t1 = time.perf_counter()
            req = RecallRequest.model_validate(parse_json(body))
            t2 = time.perf_counter()
            found = _recalled(kb, req)
            t3 = time.perf_counter()
            answer = _recall_answer(found, req)
            t4 = time.perf_counter()
            _encode(answer)
            t5 = time.perf_counter()
            marks = (t0, t1, t2, t3, t4, t5)
            for k, name in enumerate(names):
                steps[name].append(marks[k + 1] - marks[k])
    return [(name, np.array(v)) for name, v in steps.items()]


async def sequential(url: str, token: str, bodies: list[bytes]) -> np.ndarray:
    """Seconds of each request from one client, one after another (no learn job)."""
    import httpx

    headers = {"Authorization": f"Bearer {token}", "Content-Type": "application/json"}
    seconds = np.empty(len(bodies))
    async with httpx.AsyncClient(base_url=url, headers=headers, timeout=30.0) as client:
        for k, body in enumerate(bodies):
            begin = time.perf_counter()
            answer = await client.post("/v1/recall", content=body)
            seconds[k] = time.perf_counter() - begin
            if answer.status_code != 200:
                raise RuntimeError(f"HTTP {answer.status_code}: {answer.text[:200]}")
    return seconds


# --- the server ------------------------------------------------------------------------


def robomem_command(*args: str) -> list[str]:
    return [sys.executable, "-c", "from robomem.cli import main; main()", *args]


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def make_token(tokens: Path) -> str:
    out = subprocess.run(
        robomem_command(
            "serve", "token", "add", "bench", "--scope", "write", "--tokens", str(tokens)
        ),
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    )
    return out.stdout.strip()


def start_server(
    kb: Path, store: Path, tokens: Path, token: str, log: Path
) -> tuple[subprocess.Popen[bytes], str]:
    import httpx

    port = free_port()
    with log.open("wb") as sink:
        proc = subprocess.Popen(
            robomem_command(
                "serve",
                "--kb",
                str(kb),
                "--store",
                str(store),
                "--tokens",
                str(tokens),
                "--host",
                "127.0.0.1",
                "--port",
                str(port),
            ),
            stdout=sink,
            stderr=subprocess.STDOUT,
        )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"the server exited with {proc.returncode}: {log.read_text()}")
        try:
            answer = httpx.get(
                f"{url}/v1/health", headers={"Authorization": f"Bearer {token}"}, timeout=2.0
            )
            if answer.status_code == 200:
                return proc, url
        except httpx.TransportError:
            pass
        time.sleep(0.2)
    stop_server(proc)
    raise RuntimeError(f"the server did not answer within {START_TIMEOUT_S:g} s: {log.read_text()}")


def stop_server(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=15)


# --- learn jobs during the load --------------------------------------------------------


class Learner:
    """Keeps a learn job running on the server until :meth:`stop`; records each job."""

    def __init__(self, client: Any) -> None:
        self.client = client
        self.jobs: list[dict[str, Any]] = []
        self.busy_s = 0.0
        self._stop = asyncio.Event()

    async def run(self) -> None:
        while not self._stop.is_set():
            begin = time.perf_counter()
            answer = await self.client.post("/v1/learn", json={"task": LEARN_TASK}, timeout=30.0)
            if answer.status_code != 202:
                self.jobs.append({"state": f"HTTP {answer.status_code}: {answer.text[:200]}"})
                return
            job = answer.json()["job"]
            while True:
                await asyncio.sleep(0.25)
                status = (await self.client.get(f"/v1/jobs/{job}", timeout=30.0)).json()
                if status.get("state") in ("done", "failed"):
                    break
            self.busy_s += time.perf_counter() - begin
            self.jobs.append(status)

    def stop(self) -> None:
        self._stop.set()


# --- the asyncio client ----------------------------------------------------------------


async def async_load(
    url: str, token: str, bodies: list[bytes], time_limit: float
) -> dict[str, Any]:
    import httpx

    headers = {"Authorization": f"Bearer {token}", "Content-Type": "application/json"}
    limits = httpx.Limits(max_connections=CONCURRENCY, max_keepalive_connections=CONCURRENCY)
    latencies = np.full(len(bodies), np.nan)
    errors: list[str] = []
    answers: dict[int, list[int]] = {}
    nxt = 0
    stop = asyncio.Event()
    learning = asyncio.create_task(learn_alongside(url, token, stop))
    async with httpx.AsyncClient(base_url=url, headers=headers, limits=limits) as client:
        deadline = time.monotonic() + time_limit

        async def worker() -> None:
            nonlocal nxt
            while nxt < len(bodies) and time.monotonic() < deadline:
                k = nxt
                nxt += 1
                begin = time.perf_counter()
                try:
                    answer = await client.post("/v1/recall", content=bodies[k], timeout=30.0)
                    body = answer.content
                except httpx.HTTPError as exc:
                    errors.append(f"request {k}: {type(exc).__name__}: {exc}")
                    continue
                latencies[k] = time.perf_counter() - begin
                if answer.status_code != 200:
                    errors.append(f"request {k}: HTTP {answer.status_code}: {body[:200]!r}")
                elif k < CHECKED:
                    answers[k] = [c["id"] for c in json.loads(body)["candidates"]]

        await asyncio.sleep(0.5)  # the learn job is under way before the first recall
        begin = time.perf_counter()
        try:
            await asyncio.gather(*(worker() for _ in range(CONCURRENCY)))
        finally:
            stop.set()
        wall = time.perf_counter() - begin
    learner = await learning
    return {
        "latencies": latencies[np.isfinite(latencies)],
        "sent": nxt,
        "wall": wall,
        "errors": errors,
        "answers": answers,
        "learner": learner,
    }


# --- wrk -------------------------------------------------------------------------------

WRK_SCRIPT = """
local bodies = {}
for line in io.lines(os.getenv("ROBOMEM_BENCH_BODIES")) do bodies[#bodies + 1] = line end
local per_thread = tonumber(os.getenv("ROBOMEM_BENCH_PER_THREAD"))
local token = os.getenv("ROBOMEM_BENCH_TOKEN")
local threads = {}
local counter = 0

function setup(thread)
  thread:set("id", #threads)
  table.insert(threads, thread)
end

function init(args)
  wrk.method = "POST"
  wrk.headers["Content-Type"] = "application/json"
  wrk.headers["Authorization"] = "Bearer " .. token
  n = 0
  done = 0
  bad = 0
end

function request()
  n = n + 1
  local k = (id * per_thread + n - 1) % #bodies + 1
  return wrk.format(nil, "/v1/recall", nil, bodies[k])
end

function response(status, headers, body)
  done = done + 1
  if status ~= 200 then bad = bad + 1 end
  if done >= per_thread then wrk.thread:stop() end
end

function done(summary, latency, requests)
  local total, wrong = 0, 0
  for _, t in ipairs(threads) do
    total = total + t:get("done")
    wrong = wrong + t:get("bad")
  end
  io.write(string.format("ROBOMEM %d %d %d %d %d %d %d %d %d %d\\n",
    total, wrong, summary.duration, summary.errors.connect, summary.errors.read,
    summary.errors.write, summary.errors.status, summary.errors.timeout,
    latency:percentile(50), latency:percentile(99)))
end
"""


def wrk_load(
    wrk: str, url: str, token: str, bodies: list[bytes], tmp: Path, time_limit: float
) -> dict[str, Any]:
    script = tmp / "recall.lua"
    script.write_text(WRK_SCRIPT)
    lines = tmp / "bodies.jsonl"
    lines.write_bytes(b"\n".join(bodies) + b"\n")
    threads = 2
    env = {
        **os.environ,
        "ROBOMEM_BENCH_BODIES": str(lines),
        "ROBOMEM_BENCH_PER_THREAD": str(len(bodies) // threads),
        "ROBOMEM_BENCH_TOKEN": token,
    }
    out = subprocess.run(
        [
            wrk,
            "-t",
            str(threads),
            "-c",
            str(CONCURRENCY),
            "-d",
            f"{int(time_limit)}s",
            "--timeout",
            "30s",
            "-s",
            str(script),
            url,
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=time_limit + 60,
        check=False,
    )
    line = next((x for x in out.stdout.splitlines() if x.startswith("ROBOMEM ")), None)
    if line is None:
        raise RuntimeError(f"wrk printed no summary (exit {out.returncode}): {out.stderr}")
    v = [int(x) for x in line.split()[1:]]
    return {
        "done": v[0],
        "bad_status": v[1],
        "wall": v[2] / 1e6,
        "socket_errors": sum(v[3:6]) + v[7],
        "p50": v[8] / 1e6,
        "p99": v[9] / 1e6,
    }


def wrk_floor(wrk: str, url: str, token: str, seconds: int = 10) -> dict[str, float]:
    """wrk on ``GET /v1/health`` (the token check, the middleware, HTTP; no KB, no
    learn): the most requests a second this server answers at all, a bound on recall."""
    out = subprocess.run(
        [wrk, "-t", "2", "-c", str(CONCURRENCY), "-d", f"{seconds}s", "--latency",
         "-H", f"Authorization: Bearer {token}", f"{url}/v1/health"],
        capture_output=True, text=True, timeout=seconds + 60, check=False,
    )  # fmt: skip
    found: dict[str, float] = {}
    units = {"us": 1e-6, "ms": 1e-3, "s": 1.0}
    for line in out.stdout.splitlines():
        words = line.split()
        if line.startswith("Requests/sec:"):
            found["rps"] = float(words[1])
        elif len(words) == 2 and words[0] in ("50%", "99%"):
            number = words[1].rstrip("usm")
            unit = words[1][len(number) :]
            found["p" + words[0][:2]] = float(number) * units[unit]
        elif "requests in" in line:
            found["done"] = float(words[0])
        elif line.strip().startswith("Non-2xx"):
            found["bad"] = float(words[-1])
    if "rps" not in found:
        raise RuntimeError(f"wrk printed no rate (exit {out.returncode}): {out.stderr}")
    return found


async def learn_alongside(url: str, token: str, stop: asyncio.Event) -> Learner:
    import httpx

    async with httpx.AsyncClient(
        base_url=url, headers={"Authorization": f"Bearer {token}"}, timeout=30.0
    ) as side:
        learner = Learner(side)
        task = asyncio.create_task(learner.run())
        await stop.wait()
        learner.stop()
        await asyncio.wait_for(task, timeout=60.0)
    return learner


async def wrk_with_learn(
    wrk: str, url: str, token: str, bodies: list[bytes], tmp: Path, time_limit: float
) -> tuple[dict[str, Any], Learner]:
    stop = asyncio.Event()
    learning = asyncio.create_task(learn_alongside(url, token, stop))
    await asyncio.sleep(0.5)
    try:
        result = await asyncio.to_thread(wrk_load, wrk, url, token, bodies, tmp, time_limit)
    finally:
        stop.set()
    return result, await learning


# --- report ----------------------------------------------------------------------------


def learn_line(learner: Learner, wall: float) -> str:
    states = [j.get("state", "?") for j in learner.jobs]
    failed = [j for j in learner.jobs if j.get("state") != "done"]
    text = (
        f"learn jobs ({LEARN_TASK}) during the load: {len(states)} "
        f"({', '.join(f'{states.count(s)} {s}' for s in sorted(set(states)))}), "
        f"busy {learner.busy_s:.1f} s of the load's {wall:.1f} s"
    )
    if failed:
        text += f"; not done: {failed[0]}"
    return text


def row(name: str, n: int, wall: float, p50: float, p99: float, ratio: str) -> str:
    return f"| {name} | {n:,} | {n / wall:,.0f} | {1e3 * p50:.2f} | {1e3 * p99:.2f} | {ratio} |"


def timed_row(name: str, seconds: np.ndarray, ratio: str = "") -> str:
    """A row of requests sent one after another: their seconds each."""
    p50, p99 = (float(np.percentile(seconds, q)) for q in (50, 99))
    return row(name, len(seconds), float(seconds.sum()), p50, p99, ratio)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2,000 stereotypes, 4,000 requests")
    parser.add_argument("--wrk", action="store_true", help="also send the requests with wrk")
    parser.add_argument(
        "--limit", type=int, default=LIMIT, help=f"candidates a recall (default {LIMIT})"
    )
    parser.add_argument(
        "--time-limit", type=float, default=300.0, help="seconds a load may last (default 300)"
    )
    args = parser.parse_args(argv)
    count = QUICK_COUNT if args.quick else COUNT
    n_requests = QUICK_REQUESTS if args.quick else REQUESTS
    import sqlite3

    import httpx

    info = machine()
    print("bench_serve: robomem serve under load (recall while learning) beside in-process recall")
    print(
        f"machine: {info.get('Model name', '?')}, {info.get('CPU(s)', '?')} CPUs, "
        f"{info['Memory']}; Python {info['Python']}, numpy {np.__version__}, "
        f"SQLite {sqlite3.sqlite_version}, httpx {httpx.__version__}; nothing pinned; "
        f"load average {' '.join(f'{v:.1f}' for v in os.getloadavg())} at the start"
    )
    wrk = shutil.which("wrk") if args.wrk else None
    if args.wrk and wrk is None:
        print("--wrk: no wrk on the PATH (apt-get install wrk): the asyncio client only")
    failures: list[str] = []
    wrk_result = wrk_learner = None
    floor: dict[str, float] | None = None
    steps = None
    with tempfile.TemporaryDirectory(prefix="robomem-bench-serve-") as name:
        tmp = Path(name)
        store, kb_path, tokens = tmp / "episodes", tmp / "motions.sqlite", tmp / "tokens.json"
        episodes = ingest(store)
        seeds, fill_s = build_kb(kb_path, store, count)
        size = kb_path.stat().st_size
        print(
            f"\nepisode store: {episodes} episodes of the bundled experiments; KB: {count:,} "
            f"copies of {len(seeds)} learned GRASP stereotypes "
            f"({min(len(s) for s in seeds)}–{max(len(s) for s in seeds)} points), stored in "
            f"{fill_s:.1f} s, {size / 2**20:.0f} MiB"
        )
        bodies = request_bodies(seeds, n_requests, args.limit)
        raw = [json.dumps(b).encode() for b in bodies]
        few = max(200, n_requests // 20)  # 1,000 of 20,000

        local_s, local_ids, _ = in_process(kb_path, bodies, args.limit, encode=False)
        encoded_s, _, sizes = in_process(kb_path, bodies[:few], args.limit, encode=True)
        found = np.mean([bool(i) for i in local_ids])
        print(
            f"{n_requests:,} recall requests (eps_delta {EPS} m, limit {args.limit}): "
            f"{100 * found:.1f} % found a candidate, "
            f"{np.mean([len(i) for i in local_ids]):.1f} candidates on average; an answer "
            f"(robomem recall --json) is {np.mean(sizes) / 1e3:.0f} kB of JSON on average"
        )

        token = make_token(tokens)
        steps = breakdown(kb_path, tokens, token, raw[:few])
        log = tmp / "server.log"
        proc, url = start_server(kb_path, store, tokens, token, log)
        try:
            print(f"server: robomem serve on {url} (uvicorn, as the command starts it)")
            alone = asyncio.run(sequential(url, token, raw[:few]))
            load = asyncio.run(async_load(url, token, raw, args.time_limit))
            if wrk is not None:
                wrk_result, wrk_learner = asyncio.run(
                    wrk_with_learn(wrk, url, token, raw, tmp, args.time_limit)
                )
                floor = wrk_floor(wrk, url, token)
        finally:
            stop_server(proc)
        server_log = log.read_text(errors="replace")

    lat = load["latencies"]
    local_wall = float(local_s.sum())
    local_rps = len(local_s) / local_wall
    local_p50 = float(np.percentile(local_s, 50))
    print(learn_line(load["learner"], load["wall"]))
    if wrk_learner is not None and wrk_result is not None:
        print("wrk: " + learn_line(wrk_learner, wrk_result["wall"]))
    print(
        "\n| | requests | recalls/s | p50 ms | p99 ms | server / in process |\n"
        "|---|---:|---:|---:|---:|---:|"
    )
    print(timed_row("in process: robomem.recall", local_s))
    print(timed_row("in process: recall + JSON answer", encoded_s))
    print(
        timed_row(
            "server, 1 client, one after another, no learn",
            alone,
            f"{np.percentile(alone, 50) / local_p50:.0f}× p50",
        )
    )
    rps = len(lat) / load["wall"]
    p50, p99 = float(np.percentile(lat, 50)), float(np.percentile(lat, 99))
    print(
        row(
            f"server, asyncio + httpx, {CONCURRENCY} clients, learning",
            len(lat),
            load["wall"],
            p50,
            p99,
            f"{rps / local_rps:.2f}× the rate, {p50 / local_p50:.0f}× p50",
        )
    )
    if wrk_result is not None:
        w = wrk_result
        print(
            row(
                f"server, wrk 2 threads {CONCURRENCY} connections, learning",
                w["done"],
                w["wall"],
                w["p50"],
                w["p99"],
                f"{w['done'] / w['wall'] / local_rps:.2f}× the rate",
            )
        )
        wrk_errors = w["bad_status"] + w["socket_errors"]
        print(f"wrk errors: {w['bad_status']} non-200, {w['socket_errors']} socket errors")
        if wrk_errors:
            failures.append(f"wrk: {wrk_errors} errors")
    if floor is not None:
        print(
            row(
                f"server, wrk, GET /v1/health ({CONCURRENCY} connections, no learn): the floor",
                int(floor.get("done", 0)),
                floor.get("done", 0) / floor["rps"],
                floor.get("p50", float("nan")),
                floor.get("p99", float("nan")),
                "",
            )
        )
        if floor.get("bad"):
            failures.append(f"wrk /v1/health: {floor['bad']:.0f} non-200")
    if steps is not None:
        total = sum(float(np.mean(v)) for _, v in steps)
        print(
            f"\nwhere a request's time goes, in process, the server's own code "
            f"({len(steps[0][1])} requests):\n"
            "| step | mean ms | p99 ms | share |\n|---|---:|---:|---:|"
        )
        for step, v in steps:
            print(
                f"| {step} | {1e3 * np.mean(v):.3f} | {1e3 * np.percentile(v, 99):.3f} | "
                f"{100 * np.mean(v) / total:.0f} % |"
            )
        per_request = np.sum([v for _, v in steps], axis=0)
        rest = float(np.percentile(alone, 50) - np.percentile(per_request, 50))
        print(
            f"| sum: at most {1 / total:,.0f} recalls/s a core | {1e3 * total:.3f} | "
            f"{1e3 * np.percentile(per_request, 99):.3f} | |\n"
            f"the server's p50 with 1 client less the sum's p50 (HTTP, ASGI, its thread "
            f"pool, the client): {1e3 * rest:.2f} ms"
        )

    # Bounds. Little's law: 32 clients that each wait for their answer have a mean
    # latency of 32 / rate, so a p99 of 20 ms needs at least 32 / 0.020 answers a second.
    print(
        f"\nbounds: with {CONCURRENCY} clients waiting for their answers, p99 ≤ "
        f"{1e3 * TARGET_P99_S:g} ms needs ≥ {CONCURRENCY / TARGET_P99_S:,.0f} answers/s "
        f"(Little's law: mean latency = {CONCURRENCY} / rate)"
    )
    if floor is not None and steps is not None:
        encode = float(np.mean(steps[-1][1]))
        work = sum(float(np.mean(v)) for _, v in steps)
        stack = 1.0 / floor["rps"]
        print(
            f"the stack alone (/v1/health) answers {floor['rps']:,.0f}/s: "
            f"{1e3 * stack:.2f} ms a request; with the JSON encoding of an answer "
            f"({1e3 * encode:.2f} ms) at most {1 / (stack + encode):,.0f}/s on one core, "
            f"{2 / (stack + encode):,.0f}/s on two with nothing else running; with the "
            f"whole of the server's own work ({1e3 * work:.2f} ms) at most "
            f"{2 / (stack + work):,.0f}/s on two"
        )

    errors = load["errors"]
    print(f"\nasyncio client: {load['sent']:,} sent, {len(errors)} errors")
    for e in errors[:5]:
        print(f"  {e}")
    if errors:
        failures.append(f"{len(errors)} errors")
    if load["sent"] < n_requests:
        failures.append(
            f"stopped by the time limit ({args.time_limit:g} s) after {load['sent']:,} requests"
        )
    wrong = [k for k, ids in load["answers"].items() if ids != local_ids[k]]
    print(
        f"candidates of the first {len(load['answers'])} answers the same as in process: "
        f"{len(load['answers']) - len(wrong)}"
    )
    if wrong:
        failures.append(f"{len(wrong)} answers with other candidates than in process")
    verdict_rps = "met" if rps >= TARGET_RPS else "MISSED"
    verdict_p99 = "met" if p99 <= TARGET_P99_S else "MISSED"
    print(f"target ≥ {TARGET_RPS:,.0f} recalls/s: {rps:,.0f}, {verdict_rps}")
    print(f"target p99 ≤ {1e3 * TARGET_P99_S:g} ms: {1e3 * p99:.1f} ms, {verdict_p99}")
    if rps < TARGET_RPS:
        failures.append(f"{rps:,.0f} recalls/s < {TARGET_RPS:,.0f}")
    if p99 > TARGET_P99_S:
        failures.append(f"p99 {1e3 * p99:.1f} ms > {1e3 * TARGET_P99_S:g} ms")
    if "Traceback" in server_log:
        print("\nthe server's log has a traceback:\n" + server_log[-3000:])
        failures.append("a traceback in the server's log")
    if failures:
        print("\nmissed: " + "; ".join(failures))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
