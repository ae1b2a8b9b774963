"""Inverse kinematics along a Cartesian path: robomem's solve_path against pybullet.

The robot is the Franka Panda of ``pybullet_data`` (``franka_panda/panda.urdf``), from
``panda_link0`` to ``panda_hand``. The path: 100 points of a smooth closed curve in
front of the robot, ``t = 2π k / 100``,
``(0.5 + 0.08 sin 2t, 0.25 sin t, 0.4 + 0.12 cos t)`` m in ``panda_link0`` (a figure of
eight seen from above, 0.5 m across), with the hand pointing down and its yaw swinging
by ``0.3 sin t`` rad about the vertical. Every point is reachable within the joint
limits. The first point starts from the ready configuration
``(0, −π/4, 0, −3π/4, 0, π/2, π/4)``, every later one from the previous solution:

robomem   ``SerialChain.solve_path`` (damped least squares in Rust, warm-started from
          the previous solution; default settings: tolerance 0.1 mm, orientation
          tolerance 1e-3 rad, at most 100 steps and 10 random restarts a point),
          position only, then full pose;
pybullet  ``calculateInverseKinematics`` on a fixed-base Panda in a DIRECT client, the
          same points in the same order. Warm start: before each point the seven arm
          joints are set (``resetJointState``) to the previous solution (the first time
          to the ready configuration), since pybullet's IK linearises about the current
          joint state. Three variants: pybullet's defaults (``maxNumIterations=20``,
          ``residualThreshold=1e-4``); ``maxNumIterations=100``,
          ``residualThreshold=1e-5`` (robomem's budget of steps); and the same with the
          null space (``lowerLimits``, ``upperLimits``, ``jointRanges`` of the URDF,
          ``restPoses`` = the previous solution), pybullet's way of heeding the joint
          limits. The time per
          point includes the seven ``resetJointState`` calls: they are how pybullet
          is warm-started.

Success of a point, for both, by robomem's forward kinematics of the returned arm
configuration (checked against pybullet's to float32 rounding in
``tests/test_kinematics.py``): position error ≤ 1 mm, orientation error ≤ 1° (full pose
only), and every joint within its URDF limits. The time is the best of ``--repeats``
runs of the whole path on one core, divided by the number of points.

Targets (issue 6): robomem at least 10× faster a point than each pybullet variant,
with a success rate at least as high, position-only and full pose. The exit status is
1 when one is missed. ``--quick``: fewer repeats.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from _common import best_of, machine, pin_to_one_core

FloatArray = npt.NDArray[np.float64]

POINTS = 100
READY = np.array([0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4])
POSITION_OK = 1e-3
ANGLE_OK = math.radians(1.0)
TARGET_SPEED = 10.0
#: pybullet's iteration budget and residual threshold in the second and third variants.
MORE: dict[str, float] = {"maxNumIterations": 100, "residualThreshold": 1e-5}


def path(hand_down: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The positions (n, 3) and orientations (n, 4) of the bench path."""
    t = 2 * math.pi * np.arange(POINTS) / POINTS
    positions = np.stack(
        [0.5 + 0.08 * np.sin(2 * t), 0.25 * np.sin(t), 0.4 + 0.12 * np.cos(t)], axis=1
    )
    yaw = 0.3 * np.sin(t)
    about_z = np.stack([np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2), np.cos(yaw / 2)])
    orientations = np.array([quat_mul(about_z[:, k], hand_down) for k in range(POINTS)])
    return positions, orientations


def quat_mul(a: FloatArray, b: FloatArray) -> FloatArray:
    """Hamilton product of quaternions (x, y, z, w)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


def angle(a: FloatArray, b: FloatArray) -> float:
    """The rotation angle between unit quaternions (rad), from the chords: exact when small."""
    b = b if np.dot(a, b) >= 0 else -b
    return 4.0 * math.atan2(float(np.linalg.norm(a - b)), float(np.linalg.norm(a + b)))


def successes(
    chain: Any,
    joints: FloatArray,
    positions: FloatArray,
    orientations: FloatArray | None,
) -> tuple[npt.NDArray[np.bool_], int, float, float]:
    """Success per point by robomem's FK; how many were only out of the limits; the
    largest position (m) and orientation (rad) errors."""
    ok = np.zeros(len(positions), dtype=bool)
    outside = 0
    worst_p = worst_o = 0.0
    for k, q in enumerate(joints):
        p, o = chain.fk(q)
        error_p = float(np.linalg.norm(p - positions[k]))
        error_o = 0.0 if orientations is None else angle(o, orientations[k])
        worst_p, worst_o = max(worst_p, error_p), max(worst_o, error_o)
        close = error_p <= POSITION_OK and error_o <= ANGLE_OK
        within = bool(np.all(q >= chain.lower) and np.all(q <= chain.upper))
        ok[k] = close and within
        outside += int(close and not within)
    return ok, outside, worst_p, worst_o


class Pybullet:
    """A fixed-base Panda in a DIRECT client, solved point by point, warm-started."""

    def __init__(self, urdf: str) -> None:
        import pybullet as pb

        self.pb = pb
        self.cid = pb.connect(pb.DIRECT)
        self.robot = pb.loadURDF(urdf, useFixedBase=True, physicsClientId=self.cid)
        infos = [
            pb.getJointInfo(self.robot, j, physicsClientId=self.cid)
            for j in range(pb.getNumJoints(self.robot, physicsClientId=self.cid))
        ]
        self.hand = next(int(i[0]) for i in infos if i[12].decode() == "panda_hand")
        movable = [i for i in infos if i[2] != pb.JOINT_FIXED]
        self.arm = [int(i[0]) for i in movable][:7]
        self.lower = [float(i[8]) for i in movable]
        self.upper = [float(i[9]) for i in movable]
        self.ranges = [hi - lo for lo, hi in zip(self.lower, self.upper, strict=True)]
        self.fingers = [0.0] * (len(movable) - 7)

    def run(
        self,
        positions: FloatArray,
        orientations: FloatArray | None,
        null_space: bool,
        iterations: dict[str, float],
    ) -> FloatArray:
        pb, cid, robot = self.pb, self.cid, self.robot
        q = READY.tolist()
        out = np.empty((len(positions), 7))
        for k in range(len(positions)):
            for j, v in zip(self.arm, q, strict=True):
                pb.resetJointState(robot, j, v, physicsClientId=cid)
            extra: dict[str, Any] = dict(iterations)
            if null_space:
                extra |= {
                    "lowerLimits": self.lower,
                    "upperLimits": self.upper,
                    "jointRanges": self.ranges,
                    "restPoses": q + self.fingers,
                }
            target = positions[k].tolist()
            if orientations is None:
                sol = pb.calculateInverseKinematics(
                    robot, self.hand, target, physicsClientId=cid, **extra
                )
            else:
                sol = pb.calculateInverseKinematics(
                    robot, self.hand, target, orientations[k].tolist(), physicsClientId=cid, **extra
                )
            q = list(sol[:7])
            out[k] = q
        return out


def check(name: str, ok: bool, failures: list[str], why: str) -> str:
    if not ok:
        failures.append(f"{name}: {why}")
    return "ok" if ok else "MISSED"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    parser.add_argument("--repeats", type=int, default=None, help="best of N timings")
    args = parser.parse_args(argv)
    pinning = pin_to_one_core()
    repeats = args.repeats or (3 if args.quick else 20)

    import pybullet_data

    from robomem import __version__
    from robomem.kinematics import SerialChain

    urdf = str(Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf")
    chain = SerialChain.from_urdf(urdf, "panda_link0", "panda_hand")
    hand_down = chain.fk(READY)[1]  # pointing down, as in the ready configuration
    positions, orientations = path(hand_down)
    peer = Pybullet(urdf)

    info = machine()
    print("bench_ik: inverse kinematics along a 100-point Cartesian path, Franka Panda")
    print(
        f"machine: {info.get('Model name', '?')}, {info.get('CPU(s)', '?')} CPUs, "
        f"{info['Memory']}; Python {info['Python']}, numpy {np.__version__}, "
        f"robomem {__version__}, {info['rustc']}"
    )
    print(f"one core: {pinning}; best of {repeats}")
    print(
        f"path: {POINTS} points, x {positions[:, 0].min():.2f}..{positions[:, 0].max():.2f}, "
        f"y {positions[:, 1].min():.2f}..{positions[:, 1].max():.2f}, "
        f"z {positions[:, 2].min():.2f}..{positions[:, 2].max():.2f} m; success = FK error "
        f"≤ {POSITION_OK * 1e3:g} mm (and ≤ {math.degrees(ANGLE_OK):g}° full pose), within limits"
    )

    failures: list[str] = []
    header = f"{'':<38} {'ms/point':>9} {'success':>8} {'ratio':>7} {'worst mm':>9} {'worst °':>7}"
    for mode, target_o in (("position only", None), ("full pose", orientations)):
        runs: list[tuple[str, Callable[[], FloatArray]]] = [
            ("robomem solve_path", lambda o=target_o: chain.solve_path(positions, o, READY)[0]),
            ("pybullet, defaults", lambda o=target_o: peer.run(positions, o, False, {})),
            ("pybullet, 100 it, 1e-5", lambda o=target_o: peer.run(positions, o, False, MORE)),
            (
                "pybullet, null space, 100 it, 1e-5",
                lambda o=target_o: peer.run(positions, o, True, MORE),
            ),
        ]
        print(f"\n{mode}")
        print(header)
        print("-" * len(header))
        figures: list[tuple[str, float, float]] = []
        steps: list[float] = []
        for name, run in runs:
            run()
            seconds, joints = best_of(repeats, run)
            ok, outside, worst_p, worst_o = successes(chain, joints, positions, target_o)
            per_point = seconds / POINTS
            figures.append((name, per_point, float(ok.mean())))
            ratio = "" if not figures[1:] else f"{per_point / figures[0][1]:.0f}x"
            worst_angle = "-" if target_o is None else f"{math.degrees(worst_o):.3g}"
            note = f"  ({outside} only out of the limits)" if outside else ""
            print(
                f"{name:<38} {per_point * 1e3:>9.4f} {ok.mean():>8.0%} {ratio:>7} "
                f"{worst_p * 1e3:>9.3g} {worst_angle:>7}{note}"
            )
            if name.startswith("robomem"):
                steps.append(float(np.abs(np.diff(joints, axis=0)).max()))
        print(
            "ratio = pybullet ms/point / robomem ms/point; worst = largest FK error over the "
            f"path; robomem's largest joint step between neighbours: {steps[-1]:.3f} rad"
        )
        _, ours, our_rate = figures[0]
        verdicts = []
        for name, per_point, rate in figures[1:]:
            speed = per_point / ours
            verdicts.append(
                f"vs {name}: ≥ {TARGET_SPEED:g}x "
                + check(
                    f"{mode}, {name}, speed",
                    speed >= TARGET_SPEED,
                    failures,
                    f"{speed:.1f}x < {TARGET_SPEED:g}x",
                )
                + ", success ≥ "
                + check(
                    f"{mode}, {name}, success",
                    our_rate >= rate,
                    failures,
                    f"{our_rate:.0%} < {rate:.0%}",
                )
            )
        print("targets: " + "; ".join(verdicts))
    if failures:
        print("\nmissed: " + "; ".join(failures))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
