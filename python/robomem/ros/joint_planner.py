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

Why a topic pair and not a service: ROS 1 has no standard service type that answers a
joint trajectory (MoveIt's ``moveit_msgs/GetMotionPlan`` is not among Debian's
packages), and a service of a type of our own would need its definition built into
every client. Standard messages on topics need nothing but what Debian ships.

Every plan is remembered by the planner for the node's lifetime (the goal posture
memory); the knowledge base is opened read-only and re-read when a learn changes it.
"""

from __future__ import annotations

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

__all__ = ["JointPlanner"]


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


class JointPlannerNode:
    """The rospy side: the latest joint state; goals in, trajectories out, planned one at a
    time on a thread of its own (rospy calls back on a thread a publisher's connection)."""

    def __init__(self, planner: JointPlanner, joint_states: str = "joint_states") -> None:
        import rospy
        from geometry_msgs.msg import PoseStamped
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory

        self.planner = planner
        self._state: Any = None
        self._goal: Any = None
        self._lock = threading.Condition()
        self.publisher = rospy.Publisher("~joint_trajectory", JointTrajectory, queue_size=10)
        threading.Thread(target=self._plan_goals, name="robomem-plan", daemon=True).start()
        rospy.Subscriber(joint_states, JointState, self._on_state, queue_size=1)
        rospy.Subscriber("~plan_goal", PoseStamped, self._on_goal, queue_size=1)

    def _on_state(self, message: Any) -> None:
        with self._lock:
            self._state = message

    def _on_goal(self, goal: Any) -> None:
        with self._lock:
            self._goal = goal  # replaces one still waiting
            self._lock.notify()

    def _plan_goals(self) -> None:
        import rospy
        from trajectory_msgs.msg import JointTrajectory

        while not rospy.is_shutdown():
            with self._lock:
                if not self._lock.wait_for(lambda: self._goal is not None, timeout=0.5):
                    continue
                goal, self._goal = self._goal, None
            try:
                answer = self.answer(goal)
            except Exception as exc:  # a bug must not end the planning: say it, answer
                rospy.logerr(f"plan: failed: {type(exc).__name__}: {exc}")
                answer = JointTrajectory()
                answer.header.frame_id = self.planner.arm.chain.base_link
                answer.joint_names = list(self.planner.joint_names)
            self.publisher.publish(answer)

    def answer(self, goal: Any) -> Any:
        """The ``JointTrajectory`` answering a goal ``PoseStamped`` (empty: see the log)."""
        import rospy
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

        from robomem.errors import RobomemError

        chain = self.planner.arm.chain
        out = JointTrajectory()
        out.header.frame_id = chain.base_link
        out.joint_names = list(self.planner.joint_names)
        given = goal.header.frame_id.lstrip("/")
        if given not in ("", chain.base_link):
            rospy.logerr(f"plan: the goal is in {given!r}, not {chain.base_link!r}")
            return out
        with self._lock:
            state = self._state
        if state is None:
            rospy.logerr("plan: no joint state has come in yet: no start to plan from")
            return out
        p, o = goal.pose.position, goal.pose.orientation
        try:
            start = self.planner.start_from(state.name, state.position)
            found = self.planner.plan(start, (p.x, p.y, p.z), (o.x, o.y, o.z, o.w))
        except RobomemError as exc:
            rospy.logerr(f"plan: {exc}")
            return out
        tr = found.trajectory
        if found.path is None or tr is None:
            rospy.logerr(f"plan: no path to the goal: {found.how}")
            return out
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
        return out
