"""The sample robot: a PR2-like kinematic tree, its named poses and forward kinematics.

The robot is a kinematic tree with PR2 frame names and rough PR2 joint offsets: the
base (``odom_combined → base_footprint``, planar x, y, yaw), the prismatic torso, the
seven-joint right arm, the head (pan, tilt) and the shoulder of the tucked left arm.
A joint moving a child frame by angle ``q`` about unit axis ``a`` from origin ``p`` gives
the transform ``T(parent ← child) = [[R(a, q), p], [0, 1]]``; its logged quaternion is
``(a sin(q/2), cos(q/2))``. The fixed links (``base_link``, ``r_upper_arm_link``,
``r_forearm_link``) are published once on ``/tf_static`` at the first stamp.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from robomem.samples.timeline import Config, _Timeline
from robomem.samples.truth import REFERENCE_FRAME, WRIST_FRAME, FloatArray, WristSamples

_AXES: dict[str, tuple[float, float, float]] = {
    "x": (1.0, 0.0, 0.0),
    "y": (0.0, 1.0, 0.0),
    "z": (0.0, 0.0, 1.0),
}


@dataclass(frozen=True, slots=True)
class _Joint:
    child: str
    parent: str
    origin: tuple[float, float, float]
    kind: str  # "planar", "fixed", "prismatic" or "revolute"
    axis: str = "z"
    group: str = ""
    index: int = 0


# Tree order: every parent comes before its children.
_JOINTS: tuple[_Joint, ...] = (
    _Joint("base_footprint", "odom_combined", (0.0, 0.0, 0.0), "planar", group="base"),
    _Joint("base_link", "base_footprint", (0.0, 0.0, 0.051), "fixed"),
    _Joint("torso_lift_link", "base_link", (-0.05, 0.0, 0.739675), "prismatic", "z", "arm", 0),
    _Joint("head_pan_link", "torso_lift_link", (-0.01707, 0.0, 0.38145), "revolute", "z", "head"),
    _Joint("head_tilt_link", "head_pan_link", (0.068, 0.0, 0.0), "revolute", "y", "head", 1),
    _Joint("l_shoulder_pan_link", "torso_lift_link", (0.0, 0.188, 0.0), "revolute", "z", "left"),
    _Joint(
        "l_shoulder_lift_link", "l_shoulder_pan_link", (0.1, 0.0, 0.0), "revolute", "y", "left", 1
    ),
    _Joint("r_shoulder_pan_link", "torso_lift_link", (0.0, -0.188, 0.0), "revolute", "z", "arm", 1),
    _Joint(
        "r_shoulder_lift_link", "r_shoulder_pan_link", (0.1, 0.0, 0.0), "revolute", "y", "arm", 2
    ),
    _Joint(
        "r_upper_arm_roll_link", "r_shoulder_lift_link", (0.0, 0.0, 0.0), "revolute", "x", "arm", 3
    ),
    _Joint("r_upper_arm_link", "r_upper_arm_roll_link", (0.0, 0.0, 0.0), "fixed"),
    _Joint("r_elbow_flex_link", "r_upper_arm_link", (0.4, 0.0, 0.0), "revolute", "y", "arm", 4),
    _Joint("r_forearm_roll_link", "r_elbow_flex_link", (0.0, 0.0, 0.0), "revolute", "x", "arm", 5),
    _Joint("r_forearm_link", "r_forearm_roll_link", (0.0, 0.0, 0.0), "fixed"),
    _Joint("r_wrist_flex_link", "r_forearm_link", (0.321, 0.0, 0.0), "revolute", "y", "arm", 6),
    _Joint("r_wrist_roll_link", "r_wrist_flex_link", (0.0, 0.0, 0.0), "revolute", "x", "arm", 7),
)
_BY_CHILD = {joint.child: joint for joint in _JOINTS}

# Arm configurations: torso lift (m), then the right arm's seven joints (rad): shoulder
# pan, shoulder lift, upper arm roll, elbow flex, forearm roll, wrist flex, wrist roll.
_TUCKED: Config = (0.20, -0.0236, 1.1073, -1.5567, -2.1244, -1.4175, -1.8417, 0.2144)
_FAMILY_CONFIGS: dict[str, tuple[Config, Config]] = {
    # (approach, grasp), chosen so that the wrist (and the gripper's x axis) goes:
    # front: forward at table height, gripper level, from x 0.50 to 0.71;
    "front": (
        (0.25, 0.137, 0.987, 0.549, -1.658, -2.659, -0.758, 0.0),
        (0.25, -0.137, 0.548, -0.257, -0.631, 0.0, 0.0, 0.0),
    ),
    # side: sideways from the robot's right, gripper level, from y -0.58 to -0.34;
    "side": (
        (0.25, -0.619, 0.338, -0.747, -0.38, -0.748, -0.367, -0.131),
        (0.25, -0.372, 0.515, -0.655, -0.696, -1.29, 0.0, 0.28),
    ),
    # top: down from above, gripper pointing down, from z 1.08 to 0.93.
    "top": (
        (0.30, 0.277, -0.52, -3.9, -1.309, 0.749, -1.07, 0.0),
        (0.30, 0.042, -0.355, -3.34, -1.272, 0.3, -0.683, 0.0),
    ),
}
_PREPLACE: Config = (0.25, -0.333, 0.767, -0.254, -1.685, -2.922, -1.174, 0.0)
_PLACE: Config = (0.25, -0.232, 0.385, -0.69, -0.447, 0.0, 0.0, 0.0)
_LEFT_TUCKED: Config = (0.0616, 1.2488)
_HEAD_FORWARD: Config = (0.0, 0.3)


def _joint_value(joint: _Joint, state: Mapping[str, Config]) -> Config:
    if joint.kind == "planar":
        return state["base"]
    if joint.kind == "fixed":
        return ()
    return (state[joint.group][joint.index],)


def _transform(
    joint: _Joint, value: Config
) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    """Translation and quaternion (x, y, z, w) of ``joint.child`` in ``joint.parent``."""
    ox, oy, oz = joint.origin
    if joint.kind == "planar":
        x, y, yaw = value
        return (x, y, 0.0), (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))
    if joint.kind == "fixed":
        return (ox, oy, oz), (0.0, 0.0, 0.0, 1.0)
    if joint.kind == "prismatic":
        return (ox, oy, oz + value[0]), (0.0, 0.0, 0.0, 1.0)
    half = value[0] / 2.0
    sine = math.sin(half)
    ax, ay, az = _AXES[joint.axis]
    return (ox, oy, oz), (ax * sine, ay * sine, az * sine, math.cos(half))


# --------------------------------------------------------------------------- kinematics


def _stack(*rows: Sequence[FloatArray]) -> FloatArray:
    return np.stack([np.stack(list(row), axis=-1) for row in rows], axis=-2)


def _joint_matrices(joint: _Joint, values: FloatArray) -> FloatArray:
    """Homogeneous transforms ``T(parent ← child)``, shape (n, 4, 4), from joint values (n,)."""
    n = values.shape[0]
    zero, one = np.zeros(n), np.ones(n)
    ox, oy, oz = (np.full(n, c) for c in joint.origin)
    if joint.kind == "fixed":
        return _stack(
            (one, zero, zero, ox),
            (zero, one, zero, oy),
            (zero, zero, one, oz),
            (zero, zero, zero, one),
        )
    if joint.kind == "prismatic":
        return _stack(
            (one, zero, zero, ox),
            (zero, one, zero, oy),
            (zero, zero, one, oz + values),
            (zero, zero, zero, one),
        )
    c = np.array([math.cos(v) for v in values.tolist()])
    s = np.array([math.sin(v) for v in values.tolist()])
    if joint.axis == "x":
        rows = ((one, zero, zero), (zero, c, -s), (zero, s, c))
    elif joint.axis == "y":
        rows = ((c, zero, s), (zero, one, zero), (-s, zero, c))
    else:
        rows = ((c, -s, zero), (s, c, zero), (zero, zero, one))
    return _stack((*rows[0], ox), (*rows[1], oy), (*rows[2], oz), (zero, zero, zero, one))


def _compose(a: FloatArray, b: FloatArray) -> FloatArray:
    """Batched ``a @ b`` of shape (n, 4, 4), summed in a fixed order (no BLAS, no FMA)."""
    out = a[:, :, 0:1] * b[:, 0:1, :]
    for k in range(1, 4):
        out = out + a[:, :, k : k + 1] * b[:, k : k + 1, :]
    return out


def _quaternion_from_matrix(rotation: FloatArray) -> FloatArray:
    """Unit quaternions (x, y, z, w) with w >= 0 from rotation matrices (n, 3, 3)."""
    out = np.empty((rotation.shape[0], 4))
    for i, m in enumerate(rotation):
        trace = m[0, 0] + m[1, 1] + m[2, 2]
        if trace > 0.0:
            r = math.sqrt(1.0 + trace) * 2.0
            q = ((m[2, 1] - m[1, 2]) / r, (m[0, 2] - m[2, 0]) / r, (m[1, 0] - m[0, 1]) / r, r / 4)
        elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
            r = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2.0
            q = (r / 4, (m[0, 1] + m[1, 0]) / r, (m[0, 2] + m[2, 0]) / r, (m[2, 1] - m[1, 2]) / r)
        elif m[1, 1] > m[2, 2]:
            r = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2.0
            q = ((m[0, 1] + m[1, 0]) / r, r / 4, (m[1, 2] + m[2, 1]) / r, (m[0, 2] - m[2, 0]) / r)
        else:
            r = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2.0
            q = ((m[0, 2] + m[2, 0]) / r, (m[1, 2] + m[2, 1]) / r, r / 4, (m[1, 0] - m[0, 1]) / r)
        norm = math.sqrt(sum(v * v for v in q))
        sign = -1.0 if q[3] < 0.0 else 1.0
        out[i] = [sign * v / norm for v in q]
    return out


def _chain(frame: str, reference: str) -> list[_Joint]:
    joints: list[_Joint] = []
    while frame != reference:
        joint = _BY_CHILD[frame]
        joints.append(joint)
        frame = joint.parent
    return joints[::-1]


def _wrist_truth(
    timeline: _Timeline, task_id: str, stamps: list[int], start_ms: int
) -> WristSamples:
    states = [timeline.joints((ms - start_ms) / 1000.0) for ms in stamps]
    pose = np.broadcast_to(np.eye(4), (len(stamps), 4, 4)).copy()
    for joint in _chain(WRIST_FRAME, REFERENCE_FRAME):
        values = np.array([(_joint_value(joint, state) or (0.0,))[0] for state in states])
        pose = _compose(pose, _joint_matrices(joint, values))
    return WristSamples(
        task_id=task_id,
        stamps_ms=np.array(stamps, dtype=np.int64),
        positions=np.ascontiguousarray(pose[:, :3, 3]),
        orientations=_quaternion_from_matrix(pose[:, :3, :3]),
    )
