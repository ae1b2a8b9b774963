"""The memory planner on ROS 1: goal poses in, ``trajectory_msgs/JointTrajectory`` out.

``robomem ros serve`` offers it beside ``~recall`` when it is given a robot and a scene
(``_urdf:=panda.urdf _scene:=shelf.json``; the chain runs from ``reference``, its base
link, to ``frame``, its tip link):

``~plan_goal`` (``geometry_msgs/PoseStamped``, subscribed)
    The tip's goal pose in ``reference`` (``header.frame_id`` ``reference`` or empty).
    The start is the latest ``sensor_msgs/JointState`` on ``~joint_states`` (a
    parameter, default ``joint_states``) that names every joint of the chain. A goal
    arriving while one is planned replaces any goal still waiting.
``~joint_trajectory`` (``trajectory_msgs/JointTrajectory``, published)
    One answer a goal: the plan from memory, repaired by RRTConnect where memory falls
    short (``_fallback:=none`` turns that off), shortcut, smoothed and timed by TOPP-RA
    under the URDF's joint limits (``robomem plan``'s trajectory, point for point:
    ``time_from_start`` from 0, positions, velocities, accelerations). Its header stamp
    is zero ("start now" to a ``joint_trajectory_controller``, whose ``command`` topic
    it may be remapped to). Where no path is found, or the goal or start is unusable,
    the answer has the joint names and no point, and the node logs why
    (``rospy.logerr``); to a controller an empty trajectory means "stop".

``~plan`` (service ``robomem/PlanJointTrajectory``, :data:`PLAN_SRV`)
    The same as a call: request ``sensor_msgs/JointState start`` (with no names: the
    latest on ``~joint_states``) and ``geometry_msgs/PoseStamped goal``; response
    ``trajectory_msgs/JointTrajectory trajectory`` and ``string error`` (empty when a
    path was found). Calls wait their turn; none is replaced.

ROS 1 has no standard service type that answers a joint trajectory (MoveIt's
``moveit_msgs/GetMotionPlan`` is not among Debian's packages). The topic pair needs
nothing but Debian's messages; the service's type is robomem's own, made of standard
messages: rospy callers get it from :func:`plan_service`, a roscpp or roslisp caller
builds :data:`PLAN_SRV` in a package named ``robomem``.

Every plan is remembered by the planner for the node's lifetime (the goal posture
memory); the knowledge base is opened read-only and re-read when a learn changes it.
"""

from __future__ import annotations

import functools
import os
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from robomem.errors import UsageError

if TYPE_CHECKING:
    from robomem.plan.memory import MemoryPlanner, PlanResult
    from robomem.plan.robot import FallbackName, PlanningRobot

__all__ = ["PLAN_SRV", "JointPlanner", "JointPlannerNode", "plan_service"]


class JointPlanner:
    """Plans of the memory planner from joint states and goal poses (no ROS here).

    Parameters
    ----------
    kb : path
        The motion KB (opened read-only, on the thread that plans).
    arm : PlanningRobot
        The robot in its scene; its chain's base and tip links are the motions'
        reference and frame.
    task : str
        The task kind of the motions recalled.
    robot : str, optional
        Only motions of this robot.
    fallback, time_limit
        As :meth:`PlanningRobot.planner <robomem.plan.robot.PlanningRobot.planner>`.
    """

    def __init__(
        self,
        kb: str | os.PathLike[str],
        arm: PlanningRobot,
        *,
        task: str,
        robot: str | None = None,
        fallback: FallbackName = "rrtconnect",
        time_limit: float = 5.0,
    ) -> None:
        from robomem.kb import MotionKB

        self.kb, self.arm, self.task, self.robot = Path(kb), arm, task, robot
        self.fallback, self.time_limit = fallback, float(time_limit)
        arm.fallback(fallback, time_limit=time_limit)  # OMPL missing: say so now
        if arm.limits is not None:  # seconds to import: at start, not in the first plan
            from robomem.plan.timing import _import_toppra

            _import_toppra()
        with MotionKB(self.kb, readonly=True):  # a clear error now, not at the first goal
            pass
        self._planner: MemoryPlanner | None = None
        self._thread: int | None = None
        self.plans = 0

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.arm.joint_names

    def start_from(self, names: Sequence[str], positions: Sequence[float]) -> np.ndarray:
        """The chain's configuration in a joint state's ``name`` and ``position``.

        Raises
        ------
        UsageError
            The state lacks a joint of the chain, or gives names and positions of
            different lengths.
        """
        if len(names) != len(positions):
            raise UsageError(
                f"the joint state names {len(names)} joints but gives {len(positions)} positions"
            )
        at = {str(n): k for k, n in enumerate(names)}
        missing = [j for j in self.joint_names if j not in at]
        if missing:
            raise UsageError(f"the joint state lacks {', '.join(missing)} of the chain")
        return np.array([float(positions[at[j]]) for j in self.joint_names])

    def plan(
        self, start: npt.ArrayLike, position: npt.ArrayLike, orientation: npt.ArrayLike
    ) -> PlanResult:
        """:meth:`MemoryPlanner.plan <robomem.plan.memory.MemoryPlanner.plan>` from
        ``start`` to the tip's goal pose; always on the same thread (the KB's)."""
        from robomem.kb import MotionKB

        if self._thread is None:
            self._thread = threading.get_ident()
        elif self._thread != threading.get_ident():
            raise RuntimeError("JointPlanner.plan is called from one thread only")
        self.arm.check_start(np.asarray(start).reshape(-1))
        if self._planner is None:
            self._planner = self.arm.planner(
                MotionKB(self.kb, readonly=True),
                fallback=self.fallback,
                time_limit=self.time_limit,
                robot=self.robot or "",
            )
        chain = self.arm.chain
        self.plans += 1
        return self._planner.plan(
            start,
            position,
            orientation,
            task=self.task,
            frame=chain.tip_link,
            reference=chain.base_link,
            robot=self.robot,
        )


class _Job:
    """A goal to plan: from a topic (answered there) or a service call (waited for)."""

    def __init__(self, goal: Any, start: Any = None, *, call: bool = False) -> None:
        self.goal, self.start, self.call = goal, start, call
        self.done = threading.Event()
        self.answer: tuple[Any, str] | None = None


class JointPlannerNode:
    """The rospy side: the latest joint state; goals in (a topic, a service), trajectories
    out, planned one at a time on a thread of its own (rospy calls back on a thread a
    connection)."""

    def __init__(self, planner: JointPlanner, joint_states: str = "joint_states") -> None:
        import rospy
        from geometry_msgs.msg import PoseStamped
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory

        self.planner = planner
        self._state: Any = None
        self._jobs: list[_Job] = []
        self._lock = threading.Condition()
        self.publisher = rospy.Publisher("~joint_trajectory", JointTrajectory, queue_size=10)
        threading.Thread(target=self._plan_jobs, name="robomem-plan", daemon=True).start()
        rospy.Subscriber(joint_states, JointState, self._on_state, queue_size=1)
        rospy.Subscriber("~plan_goal", PoseStamped, self._on_goal, queue_size=1)
        rospy.Service("~plan", plan_service(), self._on_call)

    def _on_state(self, message: Any) -> None:
        with self._lock:
            self._state = message

    def _on_goal(self, goal: Any) -> None:
        with self._lock:  # a topic's goal replaces one of the topic's still waiting
            self._jobs = [j for j in self._jobs if j.call]
            self._jobs.append(_Job(goal))
            self._lock.notify()

    def _on_call(self, request: Any) -> Any:
        job = _Job(request.goal, request.start if request.start.name else None, call=True)
        with self._lock:
            self._jobs.append(job)
            self._lock.notify()
        import rospy

        while not job.done.wait(0.5):  # a plan takes what it takes; a shutdown ends it
            if rospy.is_shutdown():
                return plan_service()._response_class(
                    trajectory=self._empty(), error="the node is shutting down"
                )
        assert job.answer is not None
        trajectory, error = job.answer
        return plan_service()._response_class(trajectory=trajectory, error=error)

    def _plan_jobs(self) -> None:
        import rospy

        while not rospy.is_shutdown():
            with self._lock:
                if not self._lock.wait_for(lambda: bool(self._jobs), timeout=0.5):
                    continue
                job = self._jobs.pop(0)
            try:
                job.answer = self.answer(job.goal, job.start)
            except Exception as exc:  # a bug must not end the planning: say it, answer
                why = f"failed: {type(exc).__name__}: {exc}"
                rospy.logerr(f"plan: {why}")
                job.answer = (self._empty(), why)
            if job.call:
                job.done.set()
            else:
                self.publisher.publish(job.answer[0])

    def _empty(self) -> Any:
        from trajectory_msgs.msg import JointTrajectory

        out = JointTrajectory()
        out.header.frame_id = self.planner.arm.chain.base_link
        out.joint_names = list(self.planner.joint_names)
        return out

    def answer(self, goal: Any, start: Any = None) -> tuple[Any, str]:
        """The ``JointTrajectory`` answering a goal ``PoseStamped`` from ``start`` (a
        ``JointState``; None: the latest on the topic), and why it is empty ('' if not;
        the reason is logged too)."""
        import rospy
        from trajectory_msgs.msg import JointTrajectoryPoint

        from robomem.errors import RobomemError

        chain = self.planner.arm.chain
        out = self._empty()

        def fail(why: str) -> tuple[Any, str]:
            rospy.logerr(f"plan: {why}")
            return out, why

        given = goal.header.frame_id.lstrip("/")
        if given not in ("", chain.base_link):
            return fail(f"the goal is in {given!r}, not {chain.base_link!r}")
        if start is None:
            with self._lock:
                start = self._state
        if start is None:
            return fail("no joint state has come in yet: no start to plan from")
        p, o = goal.pose.position, goal.pose.orientation
        try:
            q0 = self.planner.start_from(start.name, start.position)
            found = self.planner.plan(q0, (p.x, p.y, p.z), (o.x, o.y, o.z, o.w))
        except RobomemError as exc:
            return fail(str(exc))
        tr = found.trajectory
        if found.path is None or tr is None:
            return fail(f"no path to the goal: {found.how}")
        t0 = float(tr.times[0])
        for t, q, v, a in zip(tr.times, tr.positions, tr.velocities, tr.accelerations, strict=True):
            point = JointTrajectoryPoint()
            point.positions, point.velocities = q.tolist(), v.tolist()
            point.accelerations = a.tolist()
            point.time_from_start = rospy.Duration.from_sec(float(t) - t0)
            out.points.append(point)
        rospy.loginfo(
            f"plan: {found.source} ({found.how}) in {1e3 * found.seconds:.0f} ms, "
            f"{tr.duration:.2f} s to execute"
        )
        return out, ""


#: The service's definition (``.srv``): standard messages both ways.
PLAN_SRV = """\
sensor_msgs/JointState start
geometry_msgs/PoseStamped goal
---
trajectory_msgs/JointTrajectory trajectory
string error
"""


@functools.cache
def plan_service() -> Any:
    """The service type ``robomem/PlanJointTrajectory`` (:data:`PLAN_SRV`) for rospy.

    Its request and response are made of the standard messages' own classes (each
    field serialized by its class, in order), its MD5 sum computed by the ROS rule (a
    field of a message type is hashed as that type's MD5 sum and its name): a roscpp or
    roslisp client built from :data:`PLAN_SRV` in a package ``robomem`` calls it too.
    """
    import hashlib
    import io

    import genpy
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    def md5_text(fields: Sequence[tuple[Any, str]]) -> str:
        return "\n".join(
            f"{kind if isinstance(kind, str) else kind._md5sum} {name}" for kind, name in fields
        )

    def message(name: str, fields: Sequence[tuple[Any, str]], defaults: dict[str, Any]) -> type:
        slots = [n for _, n in fields]
        types = [k if isinstance(k, str) else k._type for k, _ in fields]

        def init(self: Any, *args: Any, **kwds: Any) -> None:
            genpy.Message.__init__(self, *args, **kwds)
            for slot, make in defaults.items():
                if getattr(self, slot, None) is None:
                    setattr(self, slot, make())

        def serialize(self: Any, buff: Any) -> None:
            for kind, slot in fields:
                value = getattr(self, slot)
                if kind == "string":
                    data = value.encode("utf-8")
                    buff.write(len(data).to_bytes(4, "little") + data)
                else:
                    value.serialize(buff)

        def deserialize(self: Any, data: Any) -> Any:
            view, at = memoryview(data), 0
            for kind, slot in fields:
                if kind == "string":
                    size = int.from_bytes(view[at : at + 4], "little")
                    setattr(self, slot, bytes(view[at + 4 : at + 4 + size]).decode("utf-8"))
                    at += 4 + size
                else:  # genpy reads from the start: what it took is its own bytes' length
                    value = kind().deserialize(bytes(view[at:]))
                    setattr(self, slot, value)
                    again = io.BytesIO()
                    value.serialize(again)
                    at += len(again.getvalue())
            return self

        text = "\n".join(f"{t} {n}" for t, n in zip(types, slots, strict=True))
        return type(
            name,
            (genpy.Message,),
            {
                "__slots__": slots,
                "_slot_types": types,
                "_type": f"robomem/{name}",
                "_md5sum": hashlib.md5(md5_text(fields).encode()).hexdigest(),  # noqa: S324
                "_has_header": False,
                "_full_text": text,
                "__init__": init,
                "_get_types": lambda self: types,
                "serialize": serialize,
                "deserialize": deserialize,
            },
        )

    request = [(JointState, "start"), (PoseStamped, "goal")]
    response = [(JointTrajectory, "trajectory"), ("string", "error")]
    req = message("PlanJointTrajectoryRequest", request, {"start": JointState, "goal": PoseStamped})
    res = message("PlanJointTrajectoryResponse", response, {"trajectory": JointTrajectory})
    digest = hashlib.md5((md5_text(request) + md5_text(response)).encode())  # noqa: S324
    return type(
        "PlanJointTrajectory",
        (),
        {
            "_type": "robomem/PlanJointTrajectory",
            "_md5sum": digest.hexdigest(),
            "_request_class": req,
            "_response_class": res,
        },
    )
