"""Grasp-approach problems in a simulated workcell: the objects, the target, the goal pose."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass
class Problem:
    """One grasp approach: the objects, the target, and the goal pose of the hand."""

    scene: str
    index: int
    seed: tuple[int, int, int]
    objects: tuple[Any, ...]
    target: str
    strategy: str
    candidate: int
    goal_map: Any  # Pose of panda_hand in map
    goal_position: np.ndarray  # in panda_link0
    goal_orientation: np.ndarray  # (x, y, z, w) in panda_link0
    warmup: bool = False

    def row(self) -> str:
        """The problem as a row of a Markdown table (scene, problem, seed, target, object
        pose x y z yaw, strategy, candidate, goal position, goal orientation)."""
        obj = next(o for o in self.objects if o.name == self.target)
        x, y, z = obj.pose.position
        qz, qw = obj.pose.orientation[2], obj.pose.orientation[3]
        gp = " ".join(f"{v:.4f}" for v in self.goal_position)
        gq = " ".join(f"{v:.4f}" for v in self.goal_orientation)
        kind = "warm-up" if self.warmup else str(self.index)
        return (
            f"| {self.scene} | {kind} | {list(self.seed)} | {self.target} | "
            f"{x:.4f} {y:.4f} {z:.4f} {2 * math.atan2(qz, qw):.4f} | {self.strategy} | "
            f"{self.candidate} | {gp} | {gq} |"
        )


def relative(base: Any, pose: Any) -> tuple[np.ndarray, np.ndarray]:
    """``pose`` (in map) in the frame of ``base`` (in map): position and (x, y, z, w)."""
    from scipy.spatial.transform import Rotation

    r = Rotation.from_quat(base.orientation)
    p = r.inv().apply(np.subtract(pose.position, base.position))
    q = (r.inv() * Rotation.from_quat(pose.orientation)).as_quat()
    return p, q if q[3] >= 0 else -q


def make_problems(
    world: Any, s: int, count: int, seed0: int, warmups: int = 2
) -> tuple[list[Problem], int]:
    """``warmups + count`` problems in ``world``'s workcell, the ``j``-th drawn from
    ``default_rng([seed0, s, j])``; and how many draws had none.

    A draw puts new objects on the workcell, picks the object and the strategy, and takes
    the first of the episodes' grasp candidates whose pre-grasp has a collision-free IK
    solution and a free straight-in motion, exactly as an episode does."""
    from robomem.sim import Pose, cartesian_path, resample_objects
    from robomem.sim.episode import (
        GRASP_CANDIDATES,
        HOME,
        EpisodeConfig,
        grasp_frames,
        strategies_for,
    )

    cfg = EpisodeConfig()
    workcell = world.scene
    problems: list[Problem] = []
    skipped = 0
    j = 0
    while len(problems) < warmups + count:
        seed = (seed0, s, j)
        j += 1
        rng = np.random.default_rng(list(seed))
        scene = resample_objects(workcell, rng)
        world.replace_objects(scene.objects)
        obj = scene.objects[int(rng.integers(len(scene.objects)))]
        choices = strategies_for(scene.kind)
        strategy = choices[int(rng.integers(len(choices)))]
        ik_seed = int(rng.integers(0, 2**31 - 1))
        rotation, approach = grasp_frames(strategy, obj.pose, scene.base)
        quat = tuple(float(v) for v in rotation.as_quat())
        found = None
        for k, (height, offset) in enumerate(GRASP_CANDIDATES):
            grasp = np.asarray(obj.pose.position) + np.array([0.0, 0.0, height])
            pre = grasp - offset * cfg.pregrasp_offset * approach
            q_pre = world.inverse_kinematics(
                tuple(pre), quat, np.asarray(HOME), check_collision=True, seed=ik_seed + k
            )
            if q_pre is None:
                continue
            straight = cartesian_path(
                world, q_pre, Pose.of(grasp, quat), steps=25, ignore=(obj.name,)
            )
            if straight is not None:
                found = (k, q_pre)
                break
        if found is None:
            skipped += 1
            continue
        goal = world.forward_kinematics(found[1], "panda_hand")
        gp, gq = relative(scene.base, goal)
        n = len(problems)
        problems.append(
            Problem(
                scene=scene.kind,
                index=n - warmups,
                seed=seed,
                objects=scene.objects,
                target=obj.name,
                strategy=strategy,
                candidate=found[0],
                goal_map=goal,
                goal_position=gp,
                goal_orientation=gq,
                warmup=n < warmups,
            )
        )
    return problems, skipped


def goal_ik(world: Any, problem: Problem, seed: int, restarts: int = 20) -> np.ndarray | None:
    """The simulator's collision-checked IK of ``problem``'s goal pose, from home."""
    from robomem.sim.episode import HOME

    q: np.ndarray | None = world.inverse_kinematics(
        problem.goal_map.position,
        problem.goal_map.orientation,
        np.asarray(HOME),
        link="panda_hand",
        check_collision=True,
        max_restarts=restarts,
        seed=seed,
    )
    return q
