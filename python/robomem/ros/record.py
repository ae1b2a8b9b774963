"""``robomem ros record``: a ROS 1 node writing each finished task's episode as it happens.

Run as a node::

    python -m robomem.ros.record _store:=episodes/ _frame:=panda_hand \\
        _reference:=panda_link0 [_contexts:=GRASP,PLACE] [_events:=/robomem/task_events] \\
        [_task_log:=/path/to/cram/task_log.owl [_keep:=3600]]

It subscribes to ``/tf``, ``/tf_static`` and the task events (``std_msgs/String``, one
JSON object a message: :mod:`robomem.ros.recorder` says which) and hands them to a
:class:`~robomem.ros.recorder.LiveRecorder` ten times a second; each episode is in the
store as soon as its task has ended and the transforms past its end have come in, so a
killed node loses at most the tasks in progress.

Where the robot runs CRAM, its task log (the OWL file it writes at the end of a run) is
a source of tasks too: with ``_task_log`` the node looks at that file at every poll,
and once it has appeared or changed and stayed the same size for a poll, reads it
(:func:`robomem.io.knowrob.read_tasks`) and records the tasks no event has ended
(:meth:`~robomem.ros.recorder.LiveRecorder.add_tasks`) from the transforms of the last
``_keep`` seconds (default 3600 with a task log, else 0) that it keeps for that. A log
that does not read (still being written, or not a task log) is read again when it
changes, the error logged.

Stamps are the transforms' header stamps and the events' own times, never the time a
message arrived. What is skipped is logged with why. At shutdown (SIGINT, ``rosnode
kill``) the tasks that have ended are cut with the transforms there are.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["main"]

POLL_HZ = 10.0


class _Inbox:
    """What the rospy callbacks collect between two polls (under one lock)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.rows: dict[bool, list[tuple[int, str, str, tuple[float, ...], tuple[float, ...]]]]
        self.rows = {False: [], True: []}
        self.events: list[str] = []

    def on_tf(self, message: Any, static: bool) -> None:
        rows = []
        for t in message.transforms:
            s, tr, q = t.header.stamp, t.transform.translation, t.transform.rotation
            rows.append(
                (
                    int(s.secs) * 1_000_000_000 + int(s.nsecs),
                    t.header.frame_id,
                    t.child_frame_id,
                    (tr.x, tr.y, tr.z),
                    (q.x, q.y, q.z, q.w),
                )
            )
        with self.lock:
            self.rows[static].extend(rows)

    def on_event(self, message: Any) -> None:
        with self.lock:
            self.events.append(str(message.data))

    def take(self) -> tuple[dict[bool, list[Any]], list[str]]:
        with self.lock:
            rows, events = self.rows, self.events
            self.rows, self.events = {False: [], True: []}, []
        return rows, events


def _hand_over(inbox: _Inbox, recorder: Any) -> Any:
    rows, events = inbox.take()
    for static in (True, False):  # transforms before the events they may complete
        got = rows[static]
        if got:
            stamps, parents, children, translations, rotations = zip(*got, strict=True)
            recorder.add_transforms(
                stamps, parents, children, translations, rotations, static=static
            )
    for text in events:
        recorder.event(text)
    return recorder.poll()


class _TaskLog:
    """A task log file looked at each poll: read once it changed and then held still."""

    def __init__(self, path: str) -> None:
        self.path = Path(path)
        self._read: tuple[int, int] | None = None  # the (mtime, size) last read
        self._last: tuple[int, int] | None = None  # the (mtime, size) seen last poll

    def changed(self) -> bool:
        """True once per change, when the file is there and as it was at the last poll."""
        try:
            st = self.path.stat()
        except OSError:
            self._last = None
            return False
        now = (st.st_mtime_ns, st.st_size)
        steady, self._last = now == self._last, now
        if steady and now != self._read:
            self._read = now
            return True
        return False


def main(argv: Sequence[str] | None = None) -> int:
    """Run the node until shutdown; 2 when its parameters are missing or wrong."""
    import rospy
    from std_msgs.msg import String
    from tf2_msgs.msg import TFMessage

    from robomem.errors import RobomemError
    from robomem.ros.recorder import LiveRecorder

    rospy.init_node("robomem_record", argv=list(sys.argv if argv is None else argv))
    missing = [n for n in ("store", "frame", "reference") if not rospy.has_param(f"~{n}")]
    if missing:
        rospy.logfatal(f"robomem record: set the private parameters {', '.join(missing)}")
        return 2
    contexts = rospy.get_param("~contexts", None)
    if isinstance(contexts, str):
        contexts = [c.strip() for c in contexts.split(",") if c.strip()]
    task_log = str(rospy.get_param("~task_log", "")).strip()
    try:
        recorder = LiveRecorder(
            str(rospy.get_param("~store")),
            frame=str(rospy.get_param("~frame")),
            reference=str(rospy.get_param("~reference")),
            contexts=contexts,
            lookback=float(rospy.get_param("~lookback", 1.0)),
            tail=float(rospy.get_param("~tail", 1.5)),
            wait=float(rospy.get_param("~wait", 2.0)),
            keep=float(rospy.get_param("~keep", 3600.0 if task_log else 0.0)),
        )
    except RobomemError as exc:
        rospy.logfatal(f"robomem record: {exc}")
        return 2
    inbox = _Inbox()
    events = str(rospy.get_param("~events", "/robomem/task_events"))
    big = 100_000  # rospy drops the oldest messages past its queue: never at these rates
    rospy.Subscriber("/tf", TFMessage, inbox.on_tf, callback_args=False, queue_size=big)
    rospy.Subscriber("/tf_static", TFMessage, inbox.on_tf, callback_args=True, queue_size=big)
    rospy.Subscriber(events, String, inbox.on_event, queue_size=big)
    lock = threading.Lock()  # the timer and the shutdown hook never hand over at once
    seen: dict[str, int] = {}

    def report(done: Any) -> None:
        for t in done.written:
            rospy.loginfo(f"robomem record: stored task {t.meta['task_id']} ({len(t)} points)")
        for task_id, why in done.skipped:
            rospy.logwarn(f"robomem record: skipped task {task_id}: {why}")
        for why, (count, first) in recorder.skipped.as_dict().items():
            if seen.get(why) != count:
                seen[why] = count
                rospy.logwarn(f"robomem record: {count} skipped so far: {why} (first: {first})")

    watched = _TaskLog(task_log) if task_log else None

    def read_log() -> None:
        from robomem.io.knowrob import read_tasks

        if watched is None or not watched.changed():
            return
        try:
            tasks = read_tasks(watched.path).tasks
        except RobomemError as exc:
            rospy.logwarn(
                f"robomem record: the task log did not read (read again when it changes): {exc}"
            )
            return
        queued = recorder.add_tasks(tasks)
        rospy.loginfo(f"robomem record: {watched.path}: {len(tasks)} tasks, {queued} to record")

    def tick(_: Any) -> None:
        with lock:
            read_log()
            report(_hand_over(inbox, recorder))

    def finish() -> None:
        with lock:
            report(_hand_over(inbox, recorder))
            read_log()
            report(recorder.flush())

    rospy.on_shutdown(finish)
    rospy.Timer(rospy.Duration.from_sec(1.0 / POLL_HZ), tick)
    rospy.loginfo(f"robomem record: {recorder.frame} in {recorder.reference} → {recorder.store}")
    rospy.spin()
    return 0


if __name__ == "__main__":
    sys.exit(main())
