"""robomem's recall as a ROS 1 service of the standard type ``nav_msgs/GetPlan``.

Run as a node::

    python -m robomem.ros.recall_service _kb:=motions.sqlite _task:=GRASP \\
        _frame:=panda_hand _reference:=panda_link0 [_eps_delta:=0.05] [_rotate:=false]

It offers ``~recall`` (``/robomem/recall`` for the default node name ``robomem``), and,
given a robot and a scene (``_urdf:=… _scene:=…``), the memory planner's joint
trajectories (:mod:`robomem.ros.joint_planner`). A
request's ``start`` and ``goal`` are poses of ``frame`` in ``reference`` (their
``header.frame_id`` must be ``reference``, or empty); the answer's ``plan`` is the best
recalled stereotype adapted to them (as ``robomem recall`` adapts it): one
``PoseStamped`` per point, stamped from the time of the answer on by the stereotype's own
times, positions exactly the adapted ones (its first the start's, its last the goal's)
and orientations the adapted ones, or, for a stereotype stored without orientations, the
start's and at the last point the goal's. Where nothing fits (no motion of the task is
stored for the frame, none covers about the same distance, or the request is malformed)
the plan is empty and the node logs why (``rospy.logerr``). The request's ``tolerance``
is not used: the match is ``eps_delta`` (metres, on the start-to-goal distance).

The knowledge base is opened read-only (a pool of connections, each serving one call at
a time) and is re-read when it changes: motions stored by a learn meanwhile are seen at
the next request.
"""

from __future__ import annotations

import functools
import gc
import math
import os
import queue
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = ["RecallService", "main", "packed_plan"]


class RecallService:
    """The ``GetPlan`` handler: a pool of read-only KB connections, one a call at a time.

    Parameters
    ----------
    kb : path
        The motion KB.
    task, frame, reference : str
        The key recalled under.
    robot : str, optional
        Also match the robot.
    eps_delta : float
        The tolerance on the start-to-goal distance (metres).
    rotate : bool
        Turn the motion to the new direction first (``robomem recall --rotate``).
    """

    def __init__(
        self,
        kb: str | os.PathLike[str],
        *,
        task: str,
        frame: str,
        reference: str,
        robot: str | None = None,
        eps_delta: float = 0.05,
        rotate: bool = False,
    ) -> None:
        from robomem.kb import MotionKB

        self.kb = Path(kb)
        self.task, self.frame, self.reference, self.robot = task, frame, reference, robot
        self.eps_delta, self.rotate = float(eps_delta), bool(rotate)
        self._idle: queue.SimpleQueue[Any] = queue.SimpleQueue()  # readers not in use
        # the first reader opened now: a clear error at start, not at the first call
        self._idle.put(MotionKB(self.kb, readonly=True, any_thread=True))

    def recall(self, start: Sequence[float], goal: Sequence[float]) -> Any:
        """The best recalled motion from ``start`` to ``goal`` (x, y, z), or None."""
        from robomem.kb import MotionKB

        # rospy serves each connection on a thread of its own: the readers (and the
        # indices they have loaded) are pooled, not made anew for each connection
        try:
            kb = self._idle.get_nowait()
        except queue.Empty:
            kb = MotionKB(self.kb, readonly=True, any_thread=True)
        try:
            return self._best(kb, start, goal)
        finally:
            self._idle.put(kb)

    def _best(self, kb: Any, start: Sequence[float], goal: Sequence[float]) -> Any:
        from robomem.recall import recall

        found = recall(
            kb,
            start,
            goal,
            task=self.task,
            frame=self.frame,
            reference=self.reference,
            robot=self.robot,
            eps_delta=self.eps_delta,
            limit=1,
            rotate=self.rotate,
        )
        return found[0] if found else None

    def handle(self, request: Any) -> Any:
        """A ``GetPlanRequest`` → ``GetPlanResponse`` (rospy calls it)."""
        import rospy
        from nav_msgs.msg import Path as PathMsg
        from nav_msgs.srv import GetPlanResponse

        from robomem.errors import RobomemError

        now = rospy.Time.now()

        def empty() -> Any:
            plan = PathMsg()
            plan.header.frame_id, plan.header.stamp = self.reference, now
            return GetPlanResponse(plan=plan)

        for name, pose in (("start", request.start), ("goal", request.goal)):
            given = pose.header.frame_id.lstrip("/")
            if given not in ("", self.reference):
                rospy.logerr(f"recall: the {name} is in {given!r}, not {self.reference!r}")
                return empty()
        s, g = (_xyz(request.start), _xyz(request.goal))
        try:
            best = self.recall(s, g)
        except RobomemError as exc:
            rospy.logerr(f"recall: {exc}")
            return empty()
        if best is None:
            rospy.logerr(
                f"recall: no stored {self.task} motion of {self.frame} covers about "
                f"{math.dist(s, g):.3f} m (eps_delta {self.eps_delta:g} m)"
            )
            return empty()
        motion = best.motion
        quats = motion.orientations
        if quats is None:  # the start's, and at the last point the goal's
            quats = np.tile(_quat(request.start), (len(motion.times), 1))
            quats[-1] = _quat(request.goal)
        return packed_plan(self.reference, now.to_nsec(), motion.times, motion.positions, quats)


def packed_plan(
    reference: str,
    now_ns: int,
    times: npt.ArrayLike,
    positions: npt.ArrayLike,
    orientations: npt.ArrayLike,
) -> Any:
    """A ``GetPlanResponse`` of one pose a point, written at once.

    Its ``serialize`` writes the bytes genpy would write for the same ``nav_msgs/Path``
    (``header.frame_id`` ``reference`` and stamp ``now_ns``; each pose's header stamped
    ``now + Duration.from_sec(t - t0)``, as genpy rounds it), written by the core in one
    pass (``robomem_core::rosmsg``) instead of a Python object for every header, point
    and quaternion: microseconds for 174 poses where building the messages took 8.7 ms
    (docs/benchmarks.md). rospy sends a response of the declared type as it is
    (``convert_return_to_response``). ``tests/ros/test_recall_service.py`` checks the
    bytes against genpy's.
    """
    from nav_msgs.srv import GetPlanResponse

    from robomem import _core

    t = np.ascontiguousarray(times, dtype=np.float64)
    xyz = np.ascontiguousarray(positions, dtype=np.float64).reshape(-1, 3)
    q = np.ascontiguousarray(orientations, dtype=np.float64).reshape(-1, 4)
    if not (len(t) == len(xyz) == len(q)):
        raise ValueError("times, positions and orientations of different lengths")
    response = _packed_class(GetPlanResponse)()
    response.plan.header.frame_id = reference
    secs, nsecs = divmod(int(now_ns), _NS)
    response.plan.header.stamp.secs, response.plan.header.stamp.nsecs = secs, nsecs
    response.packed = _core.ros_path_message(reference, int(now_ns), t, xyz, q)
    return response


_NS = 1_000_000_000


@functools.cache
def _packed_class(base: type) -> type:
    class PackedGetPlanResponse(base):  # type: ignore[misc]
        """A GetPlanResponse whose poses are already bytes (see :func:`packed_plan`)."""

        __slots__ = ("packed",)

        def serialize(self, buff: Any) -> None:
            buff.write(self.packed)

    return PackedGetPlanResponse


def _xyz(pose: Any) -> list[float]:
    p = pose.pose.position
    return [float(p.x), float(p.y), float(p.z)]


def _quat(pose: Any) -> tuple[float, float, float, float]:
    o = pose.pose.orientation
    return (float(o.x), float(o.y), float(o.z), float(o.w))


def _joint_planner(rospy: Any, service: RecallService) -> Any:
    """The joint planner of the ``~urdf`` and ``~scene`` parameters, subscribed."""
    from robomem.errors import UsageError
    from robomem.plan.robot import PlanningRobot, parse_fixed_joints
    from robomem.ros.joint_planner import JointPlanner, JointPlannerNode

    if not (rospy.has_param("~urdf") and rospy.has_param("~scene")):
        raise UsageError("plans need both of the private parameters urdf and scene")
    acceleration = rospy.get_param("~max_acceleration", None)
    arm = PlanningRobot.from_urdf(
        str(rospy.get_param("~urdf")),
        service.reference,
        service.frame,
        str(rospy.get_param("~scene")),
        max_acceleration=None if acceleration is None else float(acceleration),
        fixed_joints=parse_fixed_joints(
            [f for f in str(rospy.get_param("~fixed_joints", "")).split(",") if f.strip()],
            "fixed_joints",
        ),
    )
    fallback = str(rospy.get_param("~fallback", "rrtconnect"))
    if fallback not in ("rrtconnect", "none"):
        raise UsageError(f"fallback {fallback!r}: expected rrtconnect or none")
    planner = JointPlanner(
        service.kb,
        arm,
        task=service.task,
        robot=service.robot,
        fallback="none" if fallback == "none" else "rrtconnect",
        time_limit=float(rospy.get_param("~time_limit", 5.0)),
    )
    return JointPlannerNode(planner, str(rospy.get_param("~joint_states", "joint_states")))


def main(argv: Sequence[str] | None = None) -> int:
    """Run the node: read its private parameters, offer ``~recall``, spin."""
    import rospy
    from nav_msgs.srv import GetPlan

    from robomem.errors import RobomemError

    rospy.init_node("robomem", argv=list(sys.argv if argv is None else argv))
    missing = [n for n in ("kb", "task", "frame", "reference") if not rospy.has_param(f"~{n}")]
    if missing:
        rospy.logfatal(f"robomem recall: set the private parameters {', '.join(missing)}")
        return 2
    try:
        service = RecallService(
            rospy.get_param("~kb"),
            task=str(rospy.get_param("~task")),
            frame=str(rospy.get_param("~frame")),
            reference=str(rospy.get_param("~reference")),
            robot=rospy.get_param("~robot", None),
            eps_delta=float(rospy.get_param("~eps_delta", 0.05)),
            rotate=bool(rospy.get_param("~rotate", False)),
        )
    except RobomemError as exc:
        rospy.logfatal(f"robomem recall: {exc}")
        return 2
    planning = None
    if rospy.has_param("~urdf") or rospy.has_param("~scene"):
        try:
            planning = _joint_planner(rospy, service)
        except RobomemError as exc:
            rospy.logfatal(f"robomem plan: {exc}")
            return 2
    rospy.Service("~recall", GetPlan, service.handle)
    rospy.loginfo(
        f"robomem recall: {service.task} motions of {service.frame} in {service.reference}"
    )
    if planning is not None:
        rospy.loginfo(
            f"robomem plan: goals on {rospy.resolve_name('~plan_goal')}, joint trajectories "
            f"on {rospy.resolve_name('~joint_trajectory')}"
        )
    # Everything loaded so far (rospy, numpy, the KB's index) lives as long as the node:
    # out of the collector's sight, so that its full collections, in the middle of a
    # call, do not walk it (they set the p99 of an answer otherwise).
    gc.collect()
    gc.freeze()
    rospy.spin()
    return 0


if __name__ == "__main__":
    sys.exit(main())
