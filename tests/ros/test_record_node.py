"""robomem ros record against a real master: the transforms and task events of a bundled
experiment published by a rospy node at the rate they were logged (its first 26 s), the
episodes stored live equal those extracted from the whole log (positions to 1e-9 m), and
a node killed with SIGKILL leaves a store that opens, holding the tasks it had stored,
and a node given no events but CRAM's task log, written after the run, records the same
episodes (the three nodes hear the same replay)."""

from __future__ import annotations

import contextlib
import functools
import shutil
import signal
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosing import ROBOMEM, ROOT, last_json, ros_env, ros_script, running, why_not

pytestmark = pytest.mark.skipif(why_not() is not None, reason=str(why_not()))

EXPERIMENT = ROOT / "examples" / "data" / "sim" / "experiment-open"
FRAME, REFERENCE = "panda_hand", "panda_link0"
SECONDS = 26.0  # of the log, published at its own pace

PUBLISHER = """
import json, sys, time
import numpy as np
import rospy
from geometry_msgs.msg import TransformStamped
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage
from robomem.io.knowrob import read_tasks
from robomem.io.motion import read_motion
from robomem.ros.recorder import task_events

motion, log, seconds, listeners = sys.argv[1], sys.argv[2], float(sys.argv[3]), int(sys.argv[4])
records = read_motion(motion)
tasks = read_tasks(log).tasks
rospy.init_node("robomem_test_player", disable_signals=True)
tf = rospy.Publisher("/tf", TFMessage, queue_size=100000)
static = rospy.Publisher("/tf_static", TFMessage, queue_size=10, latch=True)
events = rospy.Publisher("/robomem/task_events", String, queue_size=100000)
deadline = time.monotonic() + 30
while time.monotonic() < deadline and (
    tf.get_num_connections() < listeners or events.get_num_connections() < listeners - 1
):  # every record node hears it all (one of them is given no events)
    time.sleep(0.1)
time.sleep(0.5)

# the columns once: each attribute of TransformRecords is a new copy of its column
stamps, parents, children = records.stamps, records.parents, records.children
translations, rotations = records.translations, records.rotations

def message(rows):
    out = TFMessage()
    for k in rows:
        t = TransformStamped()
        s = int(stamps[k])
        t.header.stamp = rospy.Time(s // 10**9, s % 10**9)
        t.header.frame_id, t.child_frame_id = parents[k], children[k]
        tr, q = translations[k], rotations[k]
        v = t.transform.translation
        v.x, v.y, v.z = map(float, tr)
        (t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z,
         t.transform.rotation.w) = map(float, q)
        out.transforms.append(t)
    return out

is_static = records.is_static
static.publish(message(np.flatnonzero(is_static)))
dynamic = np.flatnonzero(~is_static)
t0 = stamps[dynamic].min() / 1e9
queue = task_events(tasks)
k_event = 0
began = time.monotonic()
sent = 0
groups = {}
for k in dynamic:
    groups.setdefault(int(stamps[k]), []).append(k)
for stamp in sorted(groups):
    at = stamp / 1e9 - t0
    if at > seconds:
        break
    lag = began + at - time.monotonic()
    if lag > 0:
        time.sleep(lag)
    tf.publish(message(groups[stamp]))
    sent += len(groups[stamp])
    while k_event < len(queue) and queue[k_event][0] <= stamp / 1e9:
        events.publish(String(data=queue[k_event][1]))
        k_event += 1
time.sleep(1.0)
print(json.dumps({"sent": sent, "last": stamp / 1e9, "t0": t0}))
"""


@functools.cache
def _whole_log() -> dict[str, Any]:
    from robomem.extract import extract_trajectories
    from robomem.io.knowrob import read_tasks
    from robomem.io.motion import load_buffer

    (motion,) = sorted(EXPERIMENT.glob("tf.json*"))
    buffer, _ = load_buffer([motion])
    grasps = read_tasks(EXPERIMENT / "task_log.owl").select(context="GRASP")
    cut = extract_trajectories(grasps, buffer, frame=FRAME, reference=REFERENCE)
    return {t.meta["task_id"]: t for t in cut.trajectories}


@pytest.fixture(scope="module")
def recorded(
    master: tuple[str, Path], tmp_path_factory: pytest.TempPathFactory
) -> dict[str, object]:
    """One replay heard by three record nodes: one stopped by SIGINT, one killed by
    SIGKILL, one given CRAM's task log only (the played log's figures, the stores, the
    logs)."""
    uri, folder = master
    env = ros_env(folder, uri)
    hows = ("stopped", "killed", "from-log")
    stores = {how: tmp_path_factory.mktemp(how) / "live" for how in hows}
    cram = tmp_path_factory.mktemp("cram") / "task_log.owl"  # written at the end of the run
    with contextlib.ExitStack() as stack:
        nodes = {}
        for how, store in stores.items():
            command = [*ROBOMEM, "ros", "record", f"--store={store}", f"--frame={FRAME}"]
            command += [f"--reference={REFERENCE}", "--context=GRASP", f"--name=record_{how}"]
            if how == "from-log":  # no events: CRAM's task log only
                command += [f"--task-log={cram}", "--events=/robomem/no_events"]
            stop = signal.SIGKILL if how == "killed" else signal.SIGINT
            log = folder / f"record-{how}.log"
            nodes[how] = stack.enter_context(running(command, env, log, stop=stop))
        (motion,) = sorted(EXPERIMENT.glob("tf.json*"))
        played = last_json(
            ros_script(
                env, PUBLISHER, str(motion), str(EXPERIMENT / "task_log.owl"), str(SECONDS),
                str(len(nodes)), timeout=180,
            )
        )  # fmt: skip
        time.sleep(1.0)  # a poll (10 Hz) after the last message
        nodes["killed"].kill()
        nodes["stopped"].send_signal(signal.SIGINT)
        shutil.copyfile(EXPERIMENT / "task_log.owl", cram)
        due = {i for i, t in _whole_log().items() if t.times[-1] + 1.5 <= played["last"]}
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not due <= _stored(stores["from-log"]):
            time.sleep(0.2)
    return {
        "played": played,
        "stores": stores,
        "log": (folder / "record-stopped.log").read_text(),
        "log from the task log": (folder / "record-from-log.log").read_text(),
    }


def _stored(store: Path) -> set[str]:
    from robomem.io.store import read_episodes

    return {str(t.meta["task_id"]) for t in read_episodes(store)} if store.exists() else set()


def test_episodes_recorded_live_are_those_of_the_whole_log(recorded: dict[str, Any]) -> None:
    from robomem.io.store import read_episodes

    whole = _whole_log()
    played, log = recorded["played"], recorded["log"]
    assert played["sent"] > 4000  # about 228 transforms a second
    live = {t.meta["task_id"]: t for t in read_episodes(recorded["stores"]["stopped"])}
    # every GRASP that ended within what was played (its transforms past its end came in)
    expected = {i for i, t in whole.items() if t.times[-1] + 1.5 <= played["last"]}
    assert len(expected) >= 3
    assert expected <= set(live), log[-3000:]
    for task_id, got in live.items():
        t = whole[task_id]
        np.testing.assert_array_equal(got.times, t.times)
        np.testing.assert_allclose(got.positions, t.positions, rtol=0, atol=1e-9)
        np.testing.assert_allclose(got.orientations, t.orientations, rtol=0, atol=1e-9)


def test_a_killed_record_node_leaves_a_store_that_opens(recorded: dict[str, Any]) -> None:
    from robomem.io.store import read_episodes

    whole = _whole_log()
    played = recorded["played"]
    live = {t.meta["task_id"]: t for t in read_episodes(recorded["stores"]["killed"])}
    expected = {i for i, t in whole.items() if t.times[-1] + 1.5 <= played["last"] - 0.5}
    assert expected and expected <= set(live)  # stored as they ended, before the kill
    for task_id, got in live.items():
        np.testing.assert_allclose(got.positions, whole[task_id].positions, rtol=0, atol=1e-9)


def test_a_cram_task_log_written_at_the_end_is_recorded_too(recorded: dict[str, Any]) -> None:
    from robomem.io.store import read_episodes

    whole = _whole_log()
    played = recorded["played"]
    live = {t.meta["task_id"]: t for t in read_episodes(recorded["stores"]["from-log"])}
    # the log's GRASPs that the transforms played cover; the later ones are skipped
    expected = {i for i, t in whole.items() if t.times[-1] + 1.5 <= played["last"]}
    assert len(expected) >= 3
    assert set(live) == expected, recorded["log from the task log"][-3000:]
    for task_id, got in live.items():
        np.testing.assert_array_equal(got.times, whole[task_id].times)
        np.testing.assert_allclose(got.positions, whole[task_id].positions, rtol=0, atol=1e-9)
    assert "skipped" in recorded["log from the task log"]  # the GRASPs past the replay
