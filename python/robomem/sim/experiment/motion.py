"""The motion log: an episode's phases as the /tf messages a CRAM robot logs.

Every dynamic edge that moves during a phase at every tick of that phase, a complete
dump of every dynamic edge once a second (and at the end), the fixed links once, on
/tf_static (see :mod:`robomem.sim.experiment.single` for the files).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from robomem._quaternion import quat_mul
from robomem.errors import UsageError
from robomem.io.writers import MotionLog, TransformSample
from robomem.sim.episode import FINGERS_OPEN, HOME, Phase
from robomem.sim.world import World

FloatArray = npt.NDArray[np.float64]
NS = 1_000_000_000
WORLD_FRAME = "map"
#: pybullet computes kinematics in float32: differences below this are rounding.
FIXED_TOLERANCE = 1e-6
BASE_FRAME = "panda_link0"


# --- quaternion arithmetic on arrays (x, y, z, w) -----------------------------------------


def _qconj(q: FloatArray) -> FloatArray:
    out: FloatArray = q * np.array([-1.0, -1.0, -1.0, 1.0])
    return out


def _rotate(q: FloatArray, v: FloatArray) -> FloatArray:
    u, w = q[..., :3], q[..., 3:]
    c = np.cross(u, v)
    out: FloatArray = v + 2.0 * (w * c + np.cross(u, c))
    return out


def _unit(q: FloatArray) -> FloatArray:
    out: FloatArray = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return out


def _relative(
    parent_p: FloatArray, parent_q: FloatArray, child_p: FloatArray, child_q: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``T(parent ← child) = T(map ← parent)⁻¹ T(map ← child)`` for arrays of poses."""
    inv = _qconj(_unit(parent_q))
    product = quat_mul(np.moveaxis(inv, -1, 0), np.moveaxis(_unit(child_q), -1, 0))
    return _rotate(inv, child_p - parent_p), _unit(np.stack(product, axis=-1))


# --- the motion log ------------------------------------------------------------------------


class _MotionLogger:
    """Turns phases into /tf messages: moving edges at every tick, a dump every second."""

    def __init__(
        self,
        edges: Sequence[tuple[str, str]],
        fixed: Sequence[tuple[str, str]],
        *,
        noise: float = 0.0,
        jitter_ms: int = 0,
        rng: np.random.Generator | None = None,
    ):
        if not 0 <= jitter_ms <= 9:
            raise UsageError(f"jitter must be 0 to 9 ms (ticks are 20 ms apart), got {jitter_ms}")
        if not (math.isfinite(noise) and noise >= 0):
            raise UsageError(f"noise must be a standard deviation >= 0 m, got {noise}")
        self.noise = noise
        self.jitter_ms = jitter_ms
        self.rng = rng or np.random.default_rng(0)
        self.edges = list(edges)  # dynamic, (parent, child), the base edge first
        self.fixed = list(fixed)
        self.static: list[TransformSample] = []
        self.messages: list[tuple[int, tuple[TransformSample, ...]]] = []
        self.current: dict[tuple[str, str], tuple[FloatArray, FloatArray]] = {}
        self.last_stamp = 0

    def _sample(self, edge: tuple[str, str], t: FloatArray, q: FloatArray) -> TransformSample:
        return TransformSample(edge[0], edge[1], tuple(t.tolist()), tuple(q.tolist()))

    def phase(self, world: World, phase: Phase, scene_base_z: float, *, dump_all: bool) -> None:
        n = len(phase.stamps)
        values = self._edge_values(world, phase, scene_base_z)
        # An edge moves in a phase when its joint does (the base edge with the base);
        # comparing the transforms instead would mistake pybullet's float32 rounding for
        # motion.
        moving = [e for e in self.edges if _joint_moves(e[1], phase)]
        for k in range(n):
            stamp = int(phase.stamps[k])
            dump = (dump_all and k == 0) or stamp % NS == 0
            chosen = self.edges if dump else moving
            if not chosen:
                continue
            items = tuple(
                self._sample(e, self._noisy(values[e][0][k]), values[e][1][k]) for e in chosen
            )
            self.messages.append((self._jittered(stamp), items))
        self.current = {e: (values[e][0][-1], values[e][1][-1]) for e in self.edges}
        self.last_stamp = int(phase.stamps[-1])

    def _noisy(self, translation: FloatArray) -> FloatArray:
        """A logged translation: the true one, plus sensor-like noise if asked for."""
        if self.noise == 0:
            return translation
        out: FloatArray = translation + self.rng.normal(0.0, self.noise, 3)
        return out

    def _jittered(self, stamp: int) -> int:
        """A logged stamp: the tick's, or up to ``jitter_ms`` off it (whole ms)."""
        if self.jitter_ms == 0:
            return stamp
        return stamp + int(self.rng.integers(-self.jitter_ms, self.jitter_ms + 1)) * 1_000_000

    def finish(self) -> None:
        """Makes the last message a complete dump, so every edge covers the whole log."""
        full = tuple(self._sample(e, *self.current[e]) for e in self.edges)
        if self.messages[-1][0] >= self.last_stamp - self.jitter_ms * 1_000_000:
            self.messages[-1] = (self.messages[-1][0], full)
        else:
            self.messages.append((self.last_stamp, full))

    def _edge_values(
        self, world: World, phase: Phase, base_z: float
    ) -> dict[tuple[str, str], tuple[FloatArray, FloatArray]]:
        links = {child for _, child in self.edges[1:]} | {p for p, _ in self.edges[1:]}
        links |= {c for _, c in self.fixed} | {p for p, _ in self.fixed}
        links.discard(WORLD_FRAME)
        n = len(phase.stamps)
        pos = {name: np.empty((n, 3)) for name in links}
        rot = {name: np.empty((n, 4)) for name in links}
        for k in range(n):
            world.set_configuration(phase.arm[k], fingers=float(phase.fingers[k]))
            poses = world.link_poses()
            for name in links:
                pos[name][k] = poses[name].position
                rot[name][k] = poses[name].orientation
        out: dict[tuple[str, str], tuple[FloatArray, FloatArray]] = {}
        x, y, yaw = phase.base[:, 0], phase.base[:, 1], phase.base[:, 2]
        out[self.edges[0]] = (
            np.column_stack([x, y, np.full(n, base_z)]),
            np.column_stack([np.zeros(n), np.zeros(n), np.sin(yaw / 2), np.cos(yaw / 2)]),
        )
        for parent, child in self.edges[1:]:
            out[(parent, child)] = _relative(pos[parent], rot[parent], pos[child], rot[child])
        if not self.static:
            for parent, child in self.fixed:
                t, q = _relative(pos[parent][:1], rot[parent][:1], pos[child][:1], rot[child][:1])
                self.static.append(self._sample((parent, child), t[0], q[0]))
        return out

    def log(self) -> MotionLog:
        return MotionLog(static=tuple(self.static), messages=tuple(self.messages))


def _joint_moves(child: str, phase: Phase) -> bool:
    """Whether the joint that moves ``child`` changes during the phase."""
    if child == BASE_FRAME:
        column = phase.base
    elif child.startswith("panda_link") and child[len("panda_link") :].isdigit():
        k = int(child[len("panda_link") :])
        column = phase.arm[:, k - 1 : k] if 1 <= k <= phase.arm.shape[1] else phase.arm[:, :0]
    elif child.endswith("finger"):
        column = phase.fingers[:, None]
    else:
        return True  # a joint we do not know: log it whenever anything moves
    return bool(column.size) and bool(np.any(column != column[:1]))


def _edges_of(world: World) -> tuple[list[tuple[str, str]], list[tuple[str, str]]]:
    """The dynamic and the fixed edges of the robot's tree (the base edge first)."""
    dynamic = [(WORLD_FRAME, BASE_FRAME)]
    fixed: list[tuple[str, str]] = []
    tree = [(world.parent_of(link), link) for link in world.link_names]
    edges = [(p, c) for p, c in tree if p is not None]
    world.set_configuration(HOME, fingers=FINGERS_OPEN)
    first = world.link_poses()
    world.set_configuration(np.asarray(HOME) + 0.3, fingers=0.01)
    second = world.link_poses()
    world.set_configuration(HOME, fingers=FINGERS_OPEN)
    for parent, child in edges:
        a = _relative(
            *(
                np.asarray([v])
                for v in (
                    first[parent].position,
                    first[parent].orientation,
                    first[child].position,
                    first[child].orientation,
                )
            )
        )
        b = _relative(
            *(
                np.asarray([v])
                for v in (
                    second[parent].position,
                    second[parent].orientation,
                    second[child].position,
                    second[child].orientation,
                )
            )
        )
        same = np.allclose(a[0], b[0], atol=FIXED_TOLERANCE) and np.allclose(
            np.abs(a[1]), np.abs(b[1]), atol=FIXED_TOLERANCE
        )
        (fixed if same else dynamic).append((parent, child))
    return dynamic, fixed
