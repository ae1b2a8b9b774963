"""Tests of the simulated world: scenes, kinematics against the URDF, collisions, IK."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pybullet")
pytest.importorskip("ompl")

import pybullet_data

from robomem.sim import HOME_CONFIGURATION, SCENE_KINDS, Pose, Scene, World, make_scene

HOME = np.array(HOME_CONFIGURATION)


@pytest.fixture(scope="module")
def world() -> Iterator[World]:
    with World(make_scene("open", np.random.default_rng(7))) as w:
        yield w


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))  # fmt: skip
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    out: np.ndarray = rz @ ry @ rx
    return out


def _axis_angle(axis: np.ndarray, a: float) -> np.ndarray:
    x, y, z = axis / np.linalg.norm(axis)
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    out: np.ndarray = np.eye(3) + math.sin(a) * k + (1 - math.cos(a)) * k @ k
    return out


def _urdf_fk(q: np.ndarray, base: np.ndarray, link: str) -> np.ndarray:
    """Compose the URDF joint origins and axes from the base to ``link`` (independent FK)."""
    root = ET.parse(Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf").getroot()
    joints = {j.find("child").attrib["link"]: j for j in root.findall("joint")}  # type: ignore[union-attr]
    chain = []
    name = link
    while name in joints:
        chain.append(joints[name])
        name = joints[name].find("parent").attrib["link"]  # type: ignore[union-attr]
    t = base.copy()
    values = dict(zip([f"panda_joint{i}" for i in range(1, 8)], q, strict=True))
    for j in reversed(chain):
        o = j.find("origin")
        xyz = [float(v) for v in o.attrib.get("xyz", "0 0 0").split()]  # type: ignore[union-attr]
        rpy = [float(v) for v in o.attrib.get("rpy", "0 0 0").split()]  # type: ignore[union-attr]
        m = np.eye(4)
        m[:3, :3] = _rpy(*rpy)
        m[:3, 3] = xyz
        t = t @ m
        if j.attrib["type"] == "revolute":
            ax = j.find("axis")
            axis = np.array([float(v) for v in ax.attrib["xyz"].split()])  # type: ignore[union-attr]
            r = np.eye(4)
            r[:3, :3] = _axis_angle(axis, values[j.attrib["name"]])
            t = t @ r
    return t


def test_fk_matches_urdf_composition(world: World) -> None:
    rng = np.random.default_rng(0)
    lim = world.joint_limits
    for q in [HOME, *rng.uniform(lim[:, 0], lim[:, 1], size=(5, 7))]:
        for link in ("panda_link4", "panda_hand", "panda_grasptarget"):
            want = _urdf_fk(q, world.scene.base.matrix(), link)
            got = world.forward_kinematics(q, link).matrix()
            np.testing.assert_allclose(got[:3, 3], want[:3, 3], atol=1e-6)
            np.testing.assert_allclose(got[:3, :3], want[:3, :3], atol=1e-6)


def test_link0_is_scene_base_and_tree(world: World) -> None:
    world.set_configuration(HOME)
    poses = world.link_poses()
    assert list(poses) == list(world.link_names)
    assert world.link_names[0] == "panda_link0"
    np.testing.assert_allclose(poses["panda_link0"].position, world.scene.base.position, atol=1e-9)
    np.testing.assert_allclose(
        poses["panda_link0"].matrix()[:3, :3], world.scene.base.matrix()[:3, :3], atol=1e-9
    )
    assert world.parent_of("panda_link0") is None
    assert world.parent_of("panda_link1") == "panda_link0"
    assert world.parent_of("panda_link8") == "panda_link7"
    assert world.parent_of("panda_hand") == "panda_link8"
    assert world.parent_of("panda_leftfinger") == "panda_hand"
    assert world.parent_of("panda_grasptarget") == "panda_hand"
    assert len(world.arm_joints) == 7 and world.joint_limits.shape == (7, 2)
    assert len(world.finger_joints) == 2


def test_queries_do_not_move_current_state(world: World) -> None:
    world.set_configuration(HOME)
    before = world.link_poses()["panda_hand"]
    world.in_collision(np.zeros(7) - 0.5)
    world.forward_kinematics(np.full(7, -0.3))
    assert world.link_poses()["panda_hand"] == before


def test_collision_table_and_home(world: World) -> None:
    assert not world.in_collision(HOME)
    folded = np.array([0.0, 1.6, 0.0, -0.3, 0.0, 1.5, 0.8])  # arm swung down into the table
    assert world.in_collision(folded)
    assert world.in_collision(HOME + np.array([0, 0, 0, 10.0, 0, 0, 0]))  # outside limits
    # self-collision: the wrist folded back onto the forearm
    assert world.in_collision(np.array([0.0, 0.0, 0.0, -3.0, 0.0, -0.08, 0.0]))


def test_ik_round_trip_and_unreachable(world: World) -> None:
    base = np.asarray(world.scene.base.position)
    down = (1.0, 0.0, 0.0, 0.0)
    yaw = 2 * math.atan2(world.scene.base.orientation[2], world.scene.base.orientation[3])
    fwd = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    for d, h in [(0.4, 0.2), (0.55, 0.1), (0.6, 0.3)]:
        target = base + d * fwd + np.array([0, 0, h])
        q = world.inverse_kinematics(target, down, HOME)
        assert q is not None
        got = world.forward_kinematics(q)
        assert np.linalg.norm(np.asarray(got.position) - target) < 1e-3
        assert abs(abs(float(np.dot(got.orientation, down))) - 1) < 1e-4
        lim = world.joint_limits
        assert np.all(q >= lim[:, 0]) and np.all(q <= lim[:, 1])
    assert (
        world.inverse_kinematics(base + np.array([3.0, 0, 0]), None, HOME, max_restarts=3) is None
    )


def test_attach_moves_object_with_hand(world: World) -> None:
    name = world.object_names[0]
    world.set_configuration(HOME)
    p0 = world.object_pose(name)
    world.attach(name)
    hand0 = world.link_poses()["panda_hand"]
    q1 = HOME + np.array([0.3, 0.1, 0, 0, 0, 0, 0])
    world.set_configuration(q1)
    hand1 = world.link_poses()["panda_hand"]
    p1 = world.object_pose(name)
    rel0 = np.linalg.inv(hand0.matrix()) @ p0.matrix()
    rel1 = np.linalg.inv(hand1.matrix()) @ p1.matrix()
    np.testing.assert_allclose(rel0, rel1, atol=1e-6)
    assert world.detach() == name
    world.set_configuration(HOME)
    assert world.object_pose(name) == p1
    assert world.attached is None


@pytest.mark.parametrize("kind", SCENE_KINDS)
def test_scene_json_round_trip_and_determinism(kind: str) -> None:
    a = make_scene(kind, np.random.default_rng(3))
    b = make_scene(kind, np.random.default_rng(3))
    assert a == b
    assert Scene.from_json(a.to_json()) == a
    assert make_scene(kind, np.random.default_rng(4)) != a
    base = np.asarray(a.base.position)
    for o in a.objects:
        d = math.hypot(o.pose.position[0] - base[0], o.pose.position[1] - base[1])
        assert 0.35 <= d <= 0.75
        assert o.pose.position[2] == pytest.approx(a.table.pose.position[2] * 2 + o.size[2] / 2)
    if kind == "shelf":
        assert {"shelf_roof", "shelf_left", "shelf_right", "shelf_back"} <= {
            o.name for o in a.obstacles
        }


def test_two_worlds_coexist() -> None:
    s1 = make_scene("open", np.random.default_rng(1))
    s2 = make_scene("shelf", np.random.default_rng(2))
    with World(s1) as w1, World(s2) as w2:
        assert w1.client_id != w2.client_id
        assert w1.link_poses()["panda_link0"].position == s1.base.position
        assert w2.link_poses()["panda_link0"].position == s2.base.position
    assert Pose((0.0, 0.0, 0.0)).orientation == (0.0, 0.0, 0.0, 1.0)
