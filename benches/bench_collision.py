"""Collision checks of the Panda among the shelf: WorldChecker, SceneChecker, coal, python-fcl.

One configuration's check (µs, median over ``N`` configurations drawn uniformly within
the joint limits) by

* ``WorldChecker``: the simulator's (``robomem.sim``), on the shelf workcell
  ``make_scene("shelf", default_rng([2026, 0]))`` of ``bench_planning`` (problem seed
  2026, scene 0), fingers open (0.04 m), nothing ignored;
* ``SceneChecker``: ``robomem.plan.scene`` (pybullet) with ``examples/robots/panda.urdf``,
  its meshes from ``pybullet_data/franka_panda`` and ``examples/scenes/shelf.json`` (the
  same workcell in the base frame);
* coal and python-fcl, where importable: the URDF's collision meshes as convex hulls
  (pybullet takes a mesh's hull too), forward kinematics in numpy (timed as part of the
  check), each link against each obstacle and the link pairs ``SceneChecker`` checks
  against each other, first collision ends the check.

Each also checks the configurations of ``SEGMENTS`` random straight motions cut at
``WorldChecker.step``, and the disagreements with WorldChecker over all of them are
counted. Run with the project's interpreter (coal and python-fcl are not dependencies:
rows for them need an interpreter that has them, e.g. a venv with ``coal python-fcl``
whose ``.pth`` adds the project's site-packages)::

    PYTHONPATH=python python benches/bench_collision.py [--quick] [--configurations N]
        [--segments M]
"""

from __future__ import annotations

import argparse
import math
import platform
import statistics
import time
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import pybullet_data
from lxml import etree

from robomem.plan.scene import Scene, SceneChecker
from robomem.sim import World, WorldChecker, make_scene

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "examples" / "robots" / "panda.urdf"
SCENE = ROOT / "examples" / "scenes" / "shelf.json"
MESHES = Path(pybullet_data.getDataPath()) / "franka_panda"
FINGERS = 0.04


# --------------------------------------------------------------------------- FK


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _origin(el: Any) -> np.ndarray:
    t = np.eye(4)
    if el is not None:
        t[:3, :3] = _rpy(*[float(v) for v in el.get("rpy", "0 0 0").split()])
        t[:3, 3] = [float(v) for v in el.get("xyz", "0 0 0").split()]
    return t


class Robot:
    """The URDF's links (collision meshes as hulls) and a numpy forward kinematics."""

    def __init__(self, urdf: Path, arm: tuple[str, ...], fixed: dict[str, float]) -> None:
        root = etree.parse(str(urdf)).getroot()
        self.collisions: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
        for link in root.iterfind("link"):
            for col in link.iterfind("collision"):
                mesh = col.find("geometry/mesh")
                if mesh is None:
                    raise SystemExit("only mesh collisions in this bench")
                name = mesh.get("filename").replace("package://", "")
                verts = _obj_vertices(MESHES / name)
                self.collisions.setdefault(link.get("name"), []).append(
                    (_origin(col.find("origin")), verts)
                )
        self.joints = []  # (parent, child, origin, kind, axis, name) in tree order
        children: dict[str, list[Any]] = {}
        for j in root.iterfind("joint"):
            children.setdefault(j.find("parent").get("link"), []).append(j)
        order = ["panda_link0"]
        for link in order:
            for j in children.get(link, []):
                axis = j.find("axis")
                ax = np.array(
                    [float(v) for v in (axis.get("xyz") if axis is not None else "1 0 0").split()]
                )
                self.joints.append(
                    (
                        link,
                        j.find("child").get("link"),
                        _origin(j.find("origin")),
                        j.get("type"),
                        ax,
                        j.get("name"),
                    )
                )
                order.append(j.find("child").get("link"))
        self.arm = {n: i for i, n in enumerate(arm)}
        self.fixed = fixed

        # fixed and prismatic (held) joints fold into their origin
        self._steps = []
        for parent, child, origin, kind, axis, name in self.joints:
            if kind == "prismatic":
                m = np.eye(4)
                m[:3, 3] = axis * self.fixed.get(name, 0.0)
                origin = origin @ m
            turns = kind in ("revolute", "continuous")
            if turns and not np.allclose(axis, [0, 0, 1]):
                raise SystemExit("this bench's FK turns about z only")
            self._steps.append((parent, child, origin, self.arm[name] if turns else -1))

    def link_frames(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """Every link's frame in the base frame at the arm configuration ``q``."""
        frames = {"panda_link0": np.eye(4)}
        rz = np.eye(4)
        for parent, child, origin, k in self._steps:
            t = frames[parent] @ origin
            if k >= 0:
                c, s = math.cos(q[k]), math.sin(q[k])
                rz[0, 0] = c
                rz[0, 1] = -s
                rz[1, 0] = s
                rz[1, 1] = c
                t = t @ rz
            frames[child] = t
        return frames


def _obj_vertices(path: Path) -> np.ndarray:
    rows = [line.split()[1:4] for line in path.read_text().splitlines() if line.startswith("v ")]
    return np.array(rows, dtype=np.float64)


def _hull(verts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from scipy.spatial import ConvexHull

    h = ConvexHull(verts)
    used = np.unique(h.simplices)
    remap = {int(v): i for i, v in enumerate(used)}
    faces = np.array([[remap[int(v)] for v in s] for s in h.simplices])
    # outward orientation for fcl
    pts = verts[used]
    centre = pts.mean(axis=0)
    for f in faces:
        a, b, c = pts[f]
        if np.dot(np.cross(b - a, c - a), a - centre) < 0:
            f[1], f[2] = f[2], f[1]
    return pts, faces


# --------------------------------------------------------------------------- peers


def _quat_matrix(q: tuple[float, ...]) -> np.ndarray:
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def coal_checker(robot: Robot, scene: Scene, pairs: frozenset[tuple[str, str]]) -> Callable:
    import coal

    geoms: dict[str, list[tuple[np.ndarray, Any]]] = {}
    for link, items in robot.collisions.items():
        for origin, verts in items:
            points = coal.StdVec_Vec3s()
            for p in _hull(verts)[0]:
                points.append(p)
            geoms.setdefault(link, []).append((origin, coal.Convex.convexHull(points, False, "")))
    obstacles = []
    for ob in scene.obstacles:
        if ob.shape == "box":
            g = coal.Box(*ob.size)
        elif ob.shape == "cylinder":
            g = coal.Cylinder(ob.radius, ob.length)
        else:
            raise SystemExit(f"shape {ob.shape} not in this bench")
        obstacles.append((g, coal.Transform3s(_quat_matrix(ob.orientation), np.array(ob.position))))
    request = coal.CollisionRequest()
    links = list(geoms)

    def check(frames: dict[str, np.ndarray]) -> bool:
        placed: dict[str, list[tuple[Any, Any]]] = {}
        for link in links:
            t = frames[link]
            placed[link] = []
            for origin, g in geoms[link]:
                m = t @ origin
                placed[link].append((g, coal.Transform3s(m[:3, :3], m[:3, 3])))
        for link in links:
            for g, tf in placed[link]:
                for og, otf in obstacles:
                    result = coal.CollisionResult()
                    if coal.collide(g, tf, og, otf, request, result):
                        return True
        for a, b in pairs:
            for g, tf in placed[a]:
                for h, tf2 in placed[b]:
                    result = coal.CollisionResult()
                    if coal.collide(g, tf, h, tf2, request, result):
                        return True
        return False

    return check


def fcl_checker(robot: Robot, scene: Scene, pairs: frozenset[tuple[str, str]]) -> Callable:
    import fcl

    geoms: dict[str, list[tuple[np.ndarray, Any]]] = {}
    for link, items in robot.collisions.items():
        for origin, verts in items:
            pts, faces = _hull(verts)
            flat = np.hstack([np.full((len(faces), 1), 3), faces]).ravel()
            geoms.setdefault(link, []).append((origin, fcl.Convex(pts, len(faces), flat)))
    obstacles = []
    for ob in scene.obstacles:
        if ob.shape == "box":
            g = fcl.Box(*ob.size)
        elif ob.shape == "cylinder":
            g = fcl.Cylinder(ob.radius, ob.length)
        else:
            raise SystemExit(f"shape {ob.shape} not in this bench")
        obstacles.append(
            fcl.CollisionObject(
                g, fcl.Transform(_quat_matrix(ob.orientation), np.array(ob.position))
            )
        )
    request = fcl.CollisionRequest()
    objects = {
        link: [(origin, fcl.CollisionObject(g)) for origin, g in items]
        for link, items in geoms.items()
    }
    links = list(objects)

    def check(frames: dict[str, np.ndarray]) -> bool:
        for link in links:
            t = frames[link]
            for origin, obj in objects[link]:
                m = t @ origin
                obj.setTransform(fcl.Transform(m[:3, :3], m[:3, 3]))
        for link in links:
            for _, obj in objects[link]:
                for other in obstacles:
                    if fcl.collide(obj, other, request, fcl.CollisionResult()):
                        return True
        for a, b in pairs:
            for _, oa in objects[a]:
                for _, ob in objects[b]:
                    if fcl.collide(oa, ob, request, fcl.CollisionResult()):
                        return True
        return False

    return check


# --------------------------------------------------------------------------- run


def _same(q: np.ndarray) -> np.ndarray:
    return q


def _version(name: str) -> str:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "?"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configurations", type=int, default=10_000)
    parser.add_argument("--segments", type=int, default=200)
    parser.add_argument("--quick", action="store_true", help="1,000 and 20")
    args = parser.parse_args()
    n, segments = (1_000, 20) if args.quick else (args.configurations, args.segments)
    sim = make_scene("shelf", np.random.default_rng([2026, 0]))
    scene = Scene.from_file(SCENE)
    fixed = {"panda_finger_joint1": FINGERS, "panda_finger_joint2": FINGERS}
    with (
        World(sim) as world,
        SceneChecker(
            URDF, "panda_link0", "panda_hand", scene, fixed_joints=fixed, mesh_dirs=[MESHES]
        ) as ours,
    ):
        world_checker = WorldChecker(world)
        lim = world.joint_limits
        rng = np.random.default_rng(18)
        qs = rng.uniform(lim[:, 0], lim[:, 1], (n, 7))
        dense = []
        for _ in range(segments):
            a, b = rng.uniform(lim[:, 0], lim[:, 1], (2, 7))
            m = max(1, math.ceil(float(np.linalg.norm(b - a)) / world_checker.step))
            dense.extend(a + (k / m) * (b - a) for k in range(m + 1))
        dense_qs = np.array(dense)
        robot = Robot(MESHES / "panda.urdf", ours.joint_names, fixed)
        # (prepare, check): a peer's prepare is the numpy FK, timed apart
        methods: dict[str, tuple[Callable[[np.ndarray], Any], Callable[[Any], bool]]] = {
            "WorldChecker (pybullet)": (_same, world_checker.in_collision),
            "SceneChecker (pybullet)": (_same, ours.in_collision),
        }
        for name, make in (("coal", coal_checker), ("python-fcl", fcl_checker)):
            try:
                methods[name] = (robot.link_frames, make(robot, scene, ours.self_pairs))
            except ImportError:
                print(f"{name}: not importable here, no row")
        reference = [world_checker.in_collision(q) for q in dense_qs]
        print(
            f"python {platform.python_version()}, {platform.processor() or platform.machine()}; "
            f"pybullet {_version('pybullet')}, coal {_version('coal')}, "
            f"python-fcl {_version('python-fcl')}, numpy {np.__version__}"
        )
        print(
            f"{n} random configurations ({sum(map(world_checker.in_collision, qs))} in "
            f"collision by WorldChecker); dense: {len(dense_qs)} configurations on "
            f"{segments} motions ({sum(reference)} in collision)"
        )
        print(
            "| checker | µs a check, median (mean) | of which FK in numpy, median | "
            "disagreements with WorldChecker |"
        )
        print("|---|---|---|---|")
        for name, (prepare, check) in methods.items():
            times, fk = [], []
            for q in qs:
                t0 = time.perf_counter_ns()
                x = prepare(q)
                t1 = time.perf_counter_ns()
                check(x)
                t2 = time.perf_counter_ns()
                times.append(t2 - t0)
                fk.append(t1 - t0)
            got = [check(prepare(q)) for q in dense_qs]
            differ = sum(x != y for x, y in zip(got, reference, strict=True))
            fk_text = "—" if prepare is _same else f"{statistics.median(fk) / 1e3:.0f}"
            print(
                f"| {name} | {statistics.median(times) / 1e3:.0f} "
                f"({statistics.fmean(times) / 1e3:.0f}) | {fk_text} | "
                f"{differ} of {len(dense_qs)} |"
            )


if __name__ == "__main__":
    main()
