"""The ROS 1 nodes against a real master (issue 20): recording /tf at 1 kHz, and recall
over ``nav_msgs/GetPlan``.

Everything runs on loopback against Debian's ``rosmaster --core`` on a free port (the
tests' own helper, ``tests/ros/rosing.py``), the nodes in ``.venv-ros`` (Debian's
Python with rospy; ``make test-setup-ros`` makes it).

**Recording.** A rospy publisher sends a moving chain of 8 transforms (``panda_link0``
to ``panda_hand``, joint angles on sines, stamped with the ROS clock) and a GRASP task's
start and end events every 2 s (1.5 s long), for ``--seconds`` (default 30), in two
shapes of the same 1,000 transforms a second:

- ``batched``: 125 ``TFMessage`` a second of the 8 transforms (as robot_state_publisher
  sends a chain);
- ``single``: 1,000 ``TFMessage`` a second of one transform each (the most messages for
  the rate: the worst case for a subscriber's per-message cost).

The subject is one of three ROS nodes, started before the publisher and alone with it:
``robomem ros record`` (storing each GRASP's trajectory of panda_hand in panda_link0 as
it ends), the same with ``--task-log`` of a log not yet written (so it keeps every
transform, for the log's tasks: its resident memory over the window says what the
default ``--keep`` of an hour costs) and the peer, a plain rospy subscriber to ``/tf``
that only counts messages
(``rospy.Subscriber(..., queue_size=100000)``, its callback ``count += 1``). Its CPU
time (user + system, from ``/proc/PID/stat``) over the publishing window, divided by the
window's wall time, is the cores it used; the target is < 1 core. It must also have kept
up: the counter has counted every message sent, and the recorder has stored, within 3 s
of the end, every task that ended at least its ``tail`` (1.5 s) before the end.

**Recall.** A KB of 1,000 GRASP stereotypes built as ``bench_serve`` builds its KB (the
bundled experiments' 12 learned stereotypes moved onto shifted starts and ends,
``numpy.random.default_rng(0)``), served by ``robomem ros serve`` (``eps_delta`` 0.05). A
rospy caller sends ``--calls`` (default 2,000) ``GetPlan`` requests drawn as
``bench_serve`` draws its requests (``rng(1)``), one after another, each timed from the
call to the answer, over a persistent connection (``ServiceProxy(persistent=True)``,
what a robot calling it in a loop would use) and, for the first 500, a new connection a
call (rospy's default: a master lookup and a TCP connection each), and over a bare
TCPROS connection (the protocol by hand, the answer read to its last byte but not
decoded: the service's latency without the Python client's decoding of 174 poses). The
peers are the same caller against rospy ``GetPlan`` services that answer at once with
a fixed path of the median answer's length: one building it from messages each call
(the floor of a rospy service giving that answer), one sending its bytes written once
(``packed``: rospy's own cost alone, the least any rospy service can take). The target
is p99 ≤ 5 ms for the service's answer, at the bare connection. Beside it, the calls a
Python robot makes: over rospy's persistent proxy (its decoding of the poses included)
and over :class:`robomem.ros.recall_client.RecallClient` (the same persistent
connection, the answer read into numpy arrays).

``--quick``: 10 s of publishing, 500 calls. The exit status is 1 when a target is
missed or a subject did not keep up.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from _common import machine

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "ros"))

from rosing import (  # noqa: E402
    ROBOMEM,
    ROS_PYTHON,
    last_json,
    ros_env,
    ros_script,
    running,
    running_master,
    system_state,
    why_not,
)

RATE = 1_000  # transforms a second
TARGET_CORES = 1.0
TARGET_P99_S = 5e-3
KEY = {"task": "GRASP", "frame": "panda_hand", "reference": "panda_link0"}
STEREOTYPES = 1_000

PUBLISHER = r"""
import json, math, sys, time
import rospy
from geometry_msgs.msg import TransformStamped
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

shape, seconds, with_events = sys.argv[1], float(sys.argv[2]), sys.argv[3] == "events"
rospy.init_node("bench_tf_player", disable_signals=True)
tf = rospy.Publisher("/tf", TFMessage, queue_size=100000)
events = rospy.Publisher("/robomem/task_events", String, queue_size=1000)
while tf.get_num_connections() < 1 or (with_events and events.get_num_connections() < 1):
    time.sleep(0.05)
time.sleep(0.5)
links = ["panda_link0"] + [f"panda_link{k}" for k in range(1, 8)] + ["panda_hand"]
per_message = 8 if shape == "batched" else 1
period = per_message / 1000.0
t_begin = time.monotonic()
stamp0 = rospy.Time.now().to_sec()
sent = messages = 0
next_task, task_open, n_tasks, ended = 0.5, None, 0, []
k = 0
while True:
    at = messages * period
    if at >= seconds:
        break
    lag = t_begin + at - time.monotonic()
    if lag > 0:
        time.sleep(lag)
    now = rospy.Time.now()
    out = TFMessage()
    for j in range(per_message):
        edge = (k + j) % 8
        t = TransformStamped()
        t.header.stamp = now
        t.header.frame_id, t.child_frame_id = links[edge], links[edge + 1]
        angle = 0.5 * math.sin(now.to_sec() * (1 + 0.1 * edge))
        t.transform.translation.x, t.transform.translation.z = 0.1, 0.05
        t.transform.rotation.z, t.transform.rotation.w = math.sin(angle / 2), math.cos(angle / 2)
        out.transforms.append(t)
    k += per_message
    tf.publish(out)
    sent += per_message
    messages += 1
    clock = now.to_sec() - stamp0
    if task_open is None and clock >= next_task:
        task_open = f"grasp-{n_tasks}"
        events.publish(String(data=json.dumps(
            {"event": "start", "id": task_open, "type": "Grasping", "context": "GRASP",
             "time": now.to_sec()})))
    elif task_open is not None and clock >= next_task + 1.5:
        events.publish(String(data=json.dumps(
            {"event": "end", "id": task_open, "time": now.to_sec(), "outcome": "succeeded"})))
        ended.append((task_open, now.to_sec()))
        task_open, n_tasks, next_task = None, n_tasks + 1, next_task + 2.0
wall = time.monotonic() - t_begin
last = rospy.Time.now().to_sec()
time.sleep(0.5)
print(json.dumps({"sent": sent, "messages": messages, "wall": wall, "last": last,
                  "ended": ended}))
"""

COUNTER = r"""
import json, signal, sys, threading
import rospy
from tf2_msgs.msg import TFMessage

rospy.init_node("bench_tf_counter", disable_signals=True)
count = [0, 0]

def on_tf(message):
    count[0] += 1
    count[1] += len(message.transforms)

rospy.Subscriber("/tf", TFMessage, on_tf, queue_size=100000)
done = threading.Event()
signal.signal(signal.SIGINT, lambda *_: done.set())
done.wait()
print(json.dumps({"messages": count[0], "transforms": count[1]}), flush=True)
rospy.signal_shutdown("done")
"""

CALLER = r"""
import json, sys, time
import rospy
from geometry_msgs.msg import PoseStamped
from nav_msgs.srv import GetPlan

service, fresh = sys.argv[1], int(sys.argv[2])
asked = json.loads(sys.stdin.read())
rospy.init_node("bench_caller", disable_signals=True)
rospy.wait_for_service(service, timeout=60)

def pose(xyz):
    p = PoseStamped()
    p.header.frame_id = "panda_link0"
    p.pose.position.x, p.pose.position.y, p.pose.position.z = xyz
    p.pose.orientation.w = 1.0
    return p

requests = [(pose(s), pose(g)) for s, g in asked]
call = rospy.ServiceProxy(service, GetPlan, persistent=True)
for s, g in requests[:50]:
    call(s, g, 0.0)
persistent, lengths = [], []
for s, g in requests:
    t0 = time.perf_counter()
    answer = call(s, g, 0.0)
    persistent.append(time.perf_counter() - t0)
    lengths.append(len(answer.plan.poses))
call.close()
# robomem's Python client: the same persistent calls, the answers read into numpy arrays
from robomem.ros.recall_client import RecallClient
client = RecallClient(service, timeout=60)
for s, g in asked[:50]:
    client(s, g)
arrays = []
for s, g in asked:
    t0 = time.perf_counter()
    client(s, g)
    arrays.append(time.perf_counter() - t0)
client.close()
each = []
for s, g in requests[:fresh]:
    one = rospy.ServiceProxy(service, GetPlan)
    t0 = time.perf_counter()
    one(s, g, 0.0)
    each.append(time.perf_counter() - t0)
# The same calls over a bare TCPROS connection (the protocol by hand: a connection
# header, then length-prefixed requests; answers read to their last byte, not decoded):
# the service's latency without the Python client's decoding of the answer.
import io, socket, struct, xmlrpc.client
from urllib.parse import urlparse

def fields(pairs):
    body = b"".join(struct.pack("<I", len(f)) + f for f in (f"{k}={v}".encode() for k, v in pairs))
    return struct.pack("<I", len(body)) + body

def read(sock, n):
    out = bytearray()
    while len(out) < n:
        chunk = sock.recv(n - len(out))
        if not chunk:
            raise EOFError("the service closed the connection")
        out += chunk
    return bytes(out)

import rosgraph
master = xmlrpc.client.ServerProxy(rosgraph.get_master_uri())
code, _, uri = master.lookupService("/bench_raw", service)
where = urlparse(uri)
sock = socket.create_connection((where.hostname, where.port))
sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
sock.sendall(fields([("callerid", "/bench_raw"), ("service", service),
                     ("md5sum", GetPlan._md5sum), ("persistent", "1")]))
read(sock, struct.unpack("<I", read(sock, 4))[0])
raw = []
for s, g in requests:
    b = io.BytesIO()
    GetPlan._request_class(start=s, goal=g, tolerance=0.0).serialize(b)
    data = b.getvalue()
    t0 = time.perf_counter()
    sock.sendall(struct.pack("<I", len(data)) + data)
    ok, size = struct.unpack("<BI", read(sock, 5))
    read(sock, size)
    raw.append(time.perf_counter() - t0)
    assert ok == 1
sock.close()
print(json.dumps({"persistent": persistent, "arrays": arrays, "fresh": each, "raw": raw,
                  "lengths": lengths}))
"""

FLOOR = r"""
import sys
import rospy
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from nav_msgs.srv import GetPlan, GetPlanResponse

length = int(sys.argv[1])
rospy.init_node("bench_floor")
plan = Path()
plan.header.frame_id = "panda_link0"
for k in range(length):
    p = PoseStamped()
    p.header.frame_id = "panda_link0"
    p.pose.position.x = 0.001 * k
    p.pose.orientation.w = 1.0
    plan.poses.append(p)
if sys.argv[2] == "packed":  # its bytes written once: rospy's own cost alone
    import gc, io
    buffer = io.BytesIO()
    GetPlanResponse(plan=plan).serialize(buffer)
    body = buffer.getvalue()

    class Packed(GetPlanResponse):
        def serialize(self, buff):
            buff.write(body)

    rospy.Service("~recall", GetPlan, lambda request: Packed())
    gc.collect()
    gc.freeze()
else:
    rospy.Service("~recall", GetPlan, lambda request: GetPlanResponse(plan=plan))
rospy.spin()
"""


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of a process so far (/proc/PID/stat)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def rss_bytes(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    return 0


def subscribers(uri: str, topic: str) -> int:
    state = system_state(uri)[2]
    return sum(len(nodes) for name, nodes in state[1] if name == topic)


def wait_for(check: Any, what: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not check():
        if time.monotonic() > deadline:
            raise SystemExit(f"timed out waiting for {what}")
        time.sleep(0.1)


def record_run(uri: str, folder: Path, subject: str, shape: str, seconds: float) -> dict[str, Any]:
    """One publishing window with one subject: its cores and whether it kept up."""
    env = ros_env(folder, uri)
    store = folder / f"store-{subject}-{shape}-{time.monotonic_ns()}"
    if subject.startswith("record"):
        command = [*ROBOMEM, "ros", "record", f"--store={store}", "--frame=panda_hand"]
        command += ["--reference=panda_link0", "--context=GRASP", "--name=bench_record"]
        if subject == "record-keep":  # a task log to come: every transform kept
            command += [f"--task-log={folder / 'no-log-yet.owl'}"]
    else:
        command = [str(ROS_PYTHON), "-c", COUNTER]
    before = subscribers(uri, "/tf")
    with (folder / f"{subject}.log").open("ab") as log:
        node = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=log)
    wait_for(lambda: subscribers(uri, "/tf") > before, f"{subject} to subscribe to /tf")
    if subject.startswith("record"):
        wait_for(lambda: subscribers(uri, "/robomem/task_events") > 0, "the recorder's events")
    player = subprocess.Popen(
        [str(ROS_PYTHON), "-c", PUBLISHER, shape, str(seconds),
         "events" if subject.startswith("record") else "none"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    # The window: from the first message to the last (the player waits 0.5 s first).
    time.sleep(0.5)
    cpu0, wall0 = cpu_seconds(node.pid), time.monotonic()
    out, err = player.communicate(timeout=seconds + 120)
    cpu1, wall1 = cpu_seconds(node.pid), time.monotonic()
    rss = rss_bytes(node.pid)
    if player.returncode != 0:
        raise SystemExit(f"the player failed: {err[-2000:]}")
    played = json.loads(out.strip().splitlines()[-1])
    result: dict[str, Any] = {"cores": (cpu1 - cpu0) / (wall1 - wall0), "played": played}
    result["rss"] = rss
    if subject.startswith("record"):
        from robomem.io.store import read_episodes

        due = {i for i, end in played["ended"] if end + 1.5 <= played["last"]}
        deadline = time.monotonic() + 3.0
        stored: set[str] = set()
        while time.monotonic() < deadline:
            if store.exists():
                stored = {str(t.meta["task_id"]) for t in read_episodes(store)}
            if due <= stored:
                break
            time.sleep(0.2)
        node.send_signal(signal.SIGINT)
        node.wait(timeout=60)
        result |= {"due": len(due), "stored": len(due & stored), "kept_up": due <= stored}
    else:
        node.send_signal(signal.SIGINT)
        counted = json.loads(node.communicate(timeout=60)[0].strip().splitlines()[-1])
        result |= {"counted": counted, "kept_up": counted["transforms"] == played["sent"]}
    return result


SUBJECTS = {
    "count": "rospy counting peer",
    "record": "robomem ros record",
    "record-keep": "… keeping all (--task-log)",
}


def bench_recording(uri: str, folder: Path, seconds: float, runs: int) -> bool:
    ok = True
    print(f"\nrecording /tf at {RATE:,} transforms/s for {seconds:g} s, {runs} runs each")
    print(
        f"{'shape':<8} {'subject':<27} {'cores (runs)':<25} {'RSS MiB':>8}  "
        f"{'kept up (last run)':<34} ratio"
    )
    for shape in ("batched", "single"):
        cores: dict[str, list[float]] = {k: [] for k in SUBJECTS}
        rss: dict[str, list[float]] = {k: [] for k in SUBJECTS}
        notes: dict[str, str] = {}
        for _ in range(runs):
            for subject in SUBJECTS:
                got = record_run(uri, folder, subject, shape, seconds)
                cores[subject].append(got["cores"])
                rss[subject].append(got["rss"] / 2**20)
                rate = got["played"]["sent"] / got["played"]["wall"]
                if subject.startswith("record"):
                    notes[subject] = f"{got['stored']}/{got['due']} tasks stored"
                else:
                    c = got["counted"]["transforms"]
                    notes[subject] = f"{c:,}/{got['played']['sent']:,} transforms"
                notes[subject] += f" ({rate:,.0f}/s)"
                ok &= bool(got["kept_up"])
        for subject, name in SUBJECTS.items():
            c = cores[subject]
            span = f"{min(c):.2f}–{max(c):.2f} ({', '.join(f'{x:.2f}' for x in c)})"
            ratio = np.median(c) / np.median(cores["count"])
            print(
                f"{shape:<8} {name:<27} {span:<25} {np.median(rss[subject]):>8.0f}  "
                f"{notes[subject]:<34} " + (f"{ratio:.2f}x the peer" if subject != "count" else "")
            )
            if subject != "count":
                ok &= max(c) < TARGET_CORES
    return ok


def bench_recall(uri: str, folder: Path, calls: int) -> bool:
    from bench_serve import build_kb, ingest, shifted

    env = ros_env(folder, uri)
    store, kb = folder / "episodes", folder / "motions.sqlite"
    print(f"\nrecall over nav_msgs/GetPlan at {STEREOTYPES:,} stereotypes, {calls:,} calls")
    ingest(store)
    seeds, _ = build_kb(kb, store, STEREOTYPES)
    asked = [
        (s.tolist(), g.tolist()) for _, s, g in shifted(np.random.default_rng(1), seeds, calls)
    ]
    options = [f"--{k}={v}" for k, v in KEY.items()]
    serve = [*ROBOMEM, "ros", "serve", f"--kb={kb}", *options, "--eps-delta=0.05"]
    with running(serve, env, folder / "serve.log", stop=signal.SIGINT):
        ours = call_all(env, "/robomem/recall", asked)
    length = int(np.median(ours["lengths"]))
    floor_node = [str(ROS_PYTHON), "-c", FLOOR, str(length), "messages"]
    with running(floor_node, env, folder / "floor.log", stop=signal.SIGINT):
        floor = call_all(env, "/bench_floor/recall", asked)
    packed_node = [str(ROS_PYTHON), "-c", FLOOR, str(length), "packed"]
    with running(packed_node, env, folder / "floor.log", stop=signal.SIGINT):
        packed = call_all(env, "/bench_floor/recall", asked)
    empty = sum(n == 0 for n in ours["lengths"])
    print(f"answers: median {length} poses, {empty} of {calls} empty (nothing fits)")
    print(f"{'':<34} {'n':>6} {'p50 ms':>8} {'p99 ms':>8} {'max ms':>8}")
    for name, data in (
        ("robomem ros serve, persistent", ours["persistent"]),
        ("rospy floor, persistent", floor["persistent"]),
        ("rospy floor packed, persistent", packed["persistent"]),
        ("robomem ros serve, RecallClient", ours["arrays"]),
        ("rospy floor, RecallClient", floor["arrays"]),
        ("rospy floor packed, RecallClient", packed["arrays"]),
        ("robomem ros serve, bare TCPROS", ours["raw"]),
        ("rospy floor, bare TCPROS", floor["raw"]),
        ("rospy floor packed, bare TCPROS", packed["raw"]),
        ("robomem ros serve, a call a link", ours["fresh"]),
        ("rospy floor, a call a link", floor["fresh"]),
    ):
        s = 1e3 * np.array(data)
        print(
            f"{name:<34} {len(s):>6} {np.median(s):>8.2f} {np.percentile(s, 99):>8.2f} "
            f"{s.max():>8.2f}"
        )
    # The target is the service's: its answer's last byte at the socket. A caller's
    # decoding comes after (printed beside it: rospy's, then robomem's RecallClient).
    for how in ("raw", "arrays", "persistent"):
        p99 = float(np.percentile(ours[how], 99))
        p99_floor = float(np.percentile(floor[how], 99))
        p99_packed = float(np.percentile(packed[how], 99))
        print(
            f"p99 ({how}) {1e3 * p99:.2f} ms, {p99 / p99_floor:.2f}x the floor's "
            f"{1e3 * p99_floor:.2f} ms (packed {1e3 * p99_packed:.2f} ms)"
            + ("; target ≤ 5 ms" if how == "raw" else "")
        )
    return float(np.percentile(ours["raw"], 99)) <= TARGET_P99_S


def call_all(env: dict[str, str], service: str, asked: list[Any]) -> dict[str, Any]:
    fresh = str(min(500, len(asked)))
    out = ros_script(env, CALLER, service, fresh, input=json.dumps(asked), timeout=1800)
    return dict(last_json(out))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="10 s of /tf, 500 calls")
    parser.add_argument("--seconds", type=float, help="seconds of /tf a run (default 30)")
    parser.add_argument("--runs", type=int, default=3, help="runs of each subject")
    parser.add_argument("--calls", type=int, help="GetPlan calls (default 2,000)")
    parser.add_argument("--only", choices=["record", "recall"], help="one half only")
    args = parser.parse_args(argv)
    seconds = args.seconds or (10.0 if args.quick else 30.0)
    calls = args.calls or (500 if args.quick else 2_000)
    why = why_not()
    if why is not None:
        print(f"bench_ros skipped: {why}")
        return 0
    for key, value in machine().items():
        print(f"{key}: {value}")
    print(f"load average at the start: {os.getloadavg()[0]:.2f}")
    ok = True
    with tempfile.TemporaryDirectory(prefix="robomem-bench-ros-") as tmp:
        folder = Path(tmp)
        with running_master(folder) as uri:
            if args.only in (None, "record"):
                ok &= bench_recording(uri, folder, seconds, args.runs)
            if args.only in (None, "recall"):
                ok &= bench_recall(uri, folder, calls)
    print("\nall targets met" if ok else "\na target was missed (see above)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
