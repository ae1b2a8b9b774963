"""Calling recall from a Python ROS 1 node: ``nav_msgs/GetPlan`` answers as numpy arrays.

rospy decodes a ``nav_msgs/Path`` into a Python object for every pose, header, point and
quaternion: about 2 ms for the 174 poses of a typical recalled grasp, more than the
service takes to answer (docs/benchmarks.md). :class:`RecallClient` calls the same
service over a persistent connection and reads the answer straight into arrays::

    import rospy
    from robomem.ros.recall_client import RecallClient

    rospy.init_node("my_robot")
    recall = RecallClient("/robomem/recall")
    path = recall([0.40, 0.0, 0.30], [0.55, 0.10, 0.12])   # start, goal (x, y, z)
    path.positions        # (n, 3) float64, in path.frame
    path.orientations     # (n, 4) float64, x y z w
    path.stamps_ns        # (n,) int64: when each pose is due

Any ``GetPlan`` service can be called so (its poses need not share one frame); only
what the message holds is read, and an answer that is not a whole ``nav_msgs/Path`` is
a :class:`~robomem.errors.FormatError` naming the byte where it stops.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from robomem.errors import FormatError

__all__ = ["RecallClient", "RecalledPath", "decode_path"]

_POSE = 7 * 8  # x, y, z, qx, qy, qz, qw as float64


@dataclass(frozen=True, eq=False)
class RecalledPath:
    """A ``nav_msgs/Path`` as arrays.

    Attributes
    ----------
    frame : str
        The path's ``header.frame_id``.
    stamp_ns : int
        The path's ``header.stamp`` (nanoseconds).
    stamps_ns : ndarray of int64, shape (n,)
        Each pose's ``header.stamp``.
    frames : tuple of str
        Each pose's ``header.frame_id``.
    positions : ndarray of float64, shape (n, 3)
    orientations : ndarray of float64, shape (n, 4)
        Quaternions ``(x, y, z, w)``.
    """

    frame: str
    stamp_ns: int
    stamps_ns: npt.NDArray[np.int64]
    frames: tuple[str, ...]
    positions: npt.NDArray[np.float64]
    orientations: npt.NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.stamps_ns)


def decode_path(data: bytes | bytearray | memoryview) -> RecalledPath:
    """A serialised ``nav_msgs/Path`` (a ``GetPlan`` response's bytes) as arrays.

    Poses whose ``frame_id`` all have one length (a recalled path's do) are read as one
    array; others one by one.

    Raises
    ------
    FormatError
        The bytes end early, or go on after the path.
    """
    buffer = memoryview(data).cast("B")
    size = len(buffer)

    def need(at: int, count: int, what: str) -> None:
        if at + count > size:
            raise FormatError(
                f"a nav_msgs/Path of {size} bytes ends at byte {size} inside {what} "
                f"(which needs bytes {at} to {at + count})"
            )

    def string(at: int, what: str) -> tuple[str, int]:
        need(at, 4, f"the length of {what}")
        (length,) = struct.unpack_from("<I", buffer, at)
        need(at + 4, length, what)
        try:
            text = bytes(buffer[at + 4 : at + 4 + length]).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise FormatError(f"{what} at byte {at + 4} is not UTF-8: {exc}") from None
        return text, at + 4 + length

    need(0, 12, "the header")
    _, secs, nsecs = struct.unpack_from("<3I", buffer, 0)
    frame, at = string(12, "the header's frame_id")
    need(at, 4, "the number of poses")
    (n,) = struct.unpack_from("<I", buffer, at)
    at += 4
    if n * (16 + _POSE) > size - at:  # before any array of n rows is made
        raise FormatError(
            f"a nav_msgs/Path of {size} bytes cannot hold the {n} poses it says it has "
            f"(at least {16 + _POSE} bytes each from byte {at})"
        )
    stamps = np.empty(n, dtype=np.int64)
    values = np.empty((n, 7), dtype=np.float64)
    frames: list[str] = []
    if n:
        need(at, 16, "pose 0's header")
        (length,) = struct.unpack_from("<I", buffer, at + 12)
        record = 16 + length + _POSE
        if size - at == n * record:  # one frame_id length throughout, it seems: check
            rows = np.frombuffer(buffer, dtype=np.uint8, count=n * record, offset=at)
            rows = rows.reshape(n, record)
            head = np.ascontiguousarray(rows[:, :16]).view("<u4")
            if np.all(head[:, 3] == length):
                names = rows[:, 16 : 16 + length]
                if np.all(names == names[0]):
                    name, _ = string(at + 12, "pose 0's frame_id")
                    frames = [name] * n
                else:
                    frames = [
                        string(at + k * record + 12, f"pose {k}'s frame_id")[0] for k in range(n)
                    ]
                stamps[:] = head[:, 1].astype(np.int64) * 1_000_000_000 + head[:, 2]
                values[:] = np.ascontiguousarray(rows[:, 16 + length :]).view("<f8")
                at += n * record
        if not frames:
            for k in range(n):
                need(at, 12, f"pose {k}'s header")
                _, s, ns = struct.unpack_from("<3I", buffer, at)
                name, at = string(at + 12, f"pose {k}'s frame_id")
                need(at, _POSE, f"pose {k}'s pose")
                stamps[k] = s * 1_000_000_000 + ns
                values[k] = struct.unpack_from("<7d", buffer, at)
                frames.append(name)
                at += _POSE
    if at != size:
        raise FormatError(f"a nav_msgs/Path ends at byte {at}, but {size - at} more bytes follow")
    return RecalledPath(
        frame=frame,
        stamp_ns=secs * 1_000_000_000 + nsecs,
        stamps_ns=stamps,
        frames=tuple(frames),
        positions=values[:, :3].copy(),
        orientations=values[:, 3:].copy(),
    )


def _service_class() -> type:
    """``nav_msgs/GetPlan`` whose response reads itself with :func:`decode_path`."""
    from nav_msgs.srv import GetPlan, GetPlanResponse

    class ArrayResponse(GetPlanResponse):  # type: ignore[misc]
        __slots__ = ("path",)

        def deserialize(self, data: bytes) -> ArrayResponse:  # rospy passes the bytes
            self.path = decode_path(data)
            return self

    class ArrayGetPlan:
        _type = GetPlan._type
        _md5sum = GetPlan._md5sum
        _request_class = GetPlan._request_class
        _response_class = ArrayResponse

    return ArrayGetPlan


class RecallClient:
    """A persistent connection to a ``nav_msgs/GetPlan`` service, answers as arrays.

    Parameters
    ----------
    service : str
        The service's name (``robomem ros serve`` offers ``/robomem/recall``).
    frame : str
        The ``header.frame_id`` of the start and goal sent (``""``: the service's
        reference, as ``robomem ros serve`` reads an empty one).
    timeout : float, optional
        Seconds to wait for the service to appear (None: forever).

    Calling it (``client(start, goal)``) sends the start and goal positions (x, y, z;
    orientation the identity) and returns the :class:`RecalledPath`, empty when nothing
    fits (the service logs why). rospy's ``ServiceException`` when the call fails; a
    broken connection is opened again at the next call.
    """

    def __init__(
        self, service: str = "/robomem/recall", *, frame: str = "", timeout: float | None = 10.0
    ) -> None:
        import rospy

        rospy.wait_for_service(service, timeout=timeout)
        self.service, self.frame = service, frame
        self._proxy = rospy.ServiceProxy(service, _service_class(), persistent=True)

    def __call__(self, start: Sequence[float], goal: Sequence[float]) -> RecalledPath:
        from geometry_msgs.msg import PoseStamped

        poses = []
        for name, xyz in (("start", start), ("goal", goal)):
            values = [float(v) for v in xyz]
            if len(values) != 3:
                raise ValueError(f"{name} must be 3 numbers (x, y, z), got {len(values)}")
            pose = PoseStamped()
            pose.header.frame_id = self.frame
            p = pose.pose.position
            p.x, p.y, p.z = values
            pose.pose.orientation.w = 1.0
            poses.append(pose)
        answer: Any = self._proxy(poses[0], poses[1], 0.0)
        return answer.path  # type: ignore[no-any-return]

    def close(self) -> None:
        """Close the connection."""
        self._proxy.close()

    def __enter__(self) -> RecallClient:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()
