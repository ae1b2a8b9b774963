"""Tests of robomem.plan.scene: scene files and the URDF collision checker."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from robomem.errors import FormatError, RecordError, SourceNotFoundError, UsageError
from robomem.plan.scene import Obstacle, Scene

ROOT = Path(__file__).resolve().parents[2]
URDF = ROOT / "examples" / "robots" / "panda.urdf"
SHELF = ROOT / "examples" / "scenes" / "shelf.json"
HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
FINGERS = {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}
CUBE_OBJ = (
    "v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\n"
    + (
        "f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\n"
        "f 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n"
    )
)


def _write(folder: Path, data: Any, name: str = "scene.json") -> Path:
    path = folder / name
    path.write_text(json.dumps(data) if not isinstance(data, str) else data)
    return path


def _box(name: str = "b", **over: Any) -> dict[str, Any]:
    item: dict[str, Any] = {
        "name": name,
        "shape": "box",
        "size": [0.1, 0.2, 0.3],
        "pose": {"position": [0.5, 0.0, 0.2], "orientation": [0.0, 0.0, 0.0, 1.0]},
    }
    item.update(over)
    return item


# --------------------------------------------------------------------------- files


def test_reads_every_shape(tmp_path: Path) -> None:
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "cube.obj").write_text(CUBE_OBJ)
    s = math.sqrt(0.5)
    items = [
        _box("box", pose={"position": [1, 2, 3], "orientation": [0, 0, s, s]}),
        {"name": "ball", "shape": "sphere", "radius": 0.05, "pose": {"position": [0, 0, 1]}},
        {
            "name": "can",
            "shape": "cylinder",
            "radius": 0.03,
            "length": 0.1,
            "pose": {"position": [0, 1, 0]},
        },
        {
            "name": "m",
            "shape": "mesh",
            "path": "meshes/cube.obj",
            "scale": 0.5,
            "pose": {"position": [0, 0, 0]},
        },
    ]
    scene = Scene.from_file(_write(tmp_path, {"frame": "panda_link0", "obstacles": items}))
    assert scene.names == ("box", "ball", "can", "m")
    box, ball, can, mesh = scene.obstacles
    assert box.size == (0.1, 0.2, 0.3) and box.position == (1.0, 2.0, 3.0)
    assert box.orientation == pytest.approx((0.0, 0.0, s, s))
    assert ball.radius == 0.05 and ball.orientation == (0.0, 0.0, 0.0, 1.0)
    assert (can.radius, can.length) == (0.03, 0.1)
    assert mesh.path == (tmp_path / "meshes" / "cube.obj").resolve()
    assert mesh.scale == (0.5, 0.5, 0.5) and not mesh.convex
    # round trip through to_dict
    again = Scene.from_dict(scene.to_dict(tmp_path), folder=tmp_path)
    assert again == Scene(scene.obstacles, frame="panda_link0")


BAD: list[tuple[Any, type[Exception], str]] = [
    ({"obstacles": [_box(shape="cone")]}, RecordError, "obstacle 0 'b': unknown shape 'cone'"),
    (
        {"obstacles": [_box(size=[0.1, 0.2])]},
        RecordError,
        "obstacle 0 'b': size must be a list of 3",
    ),
    ({"obstacles": [_box(size=[0.1, -0.2, 0.3])]}, RecordError, "size must be finite and positive"),
    ({"obstacles": [_box(size=[0.1, 0.0, 0.3])]}, RecordError, "size must be finite and positive"),
    (
        {"obstacles": [{k: v for k, v in _box().items() if k != "size"}]},
        RecordError,
        "a box needs 'size'",
    ),
    (
        {"obstacles": [_box(), {"name": "s", "shape": "sphere", "pose": {"position": [0, 0, 0]}}]},
        RecordError,
        "obstacle 1 's': a sphere needs 'radius'",
    ),
    (
        {
            "obstacles": [
                {"name": "s", "shape": "sphere", "radius": -1, "pose": {"position": [0, 0, 0]}}
            ]
        },
        RecordError,
        "radius must be finite and positive",
    ),
    (
        {
            "obstacles": [
                {"name": "c", "shape": "cylinder", "radius": 0.1, "pose": {"position": [0, 0, 0]}}
            ]
        },
        RecordError,
        "a cylinder needs 'length'",
    ),
    ({"obstacles": [_box(radius=0.1)]}, RecordError, "unknown keys ['radius'] for a box"),
    (
        {"obstacles": [_box(pose={"position": [0, 0, 0], "orientation": [0, 0, 0, 2]})]},
        RecordError,
        "not a unit quaternion",
    ),
    (
        {"obstacles": [_box(pose={"position": [0, 0, 0], "orientation": [0, 0, 0, 0]})]},
        RecordError,
        "not a unit quaternion",
    ),
    (
        {"obstacles": [_box(pose={"position": [0, 1e400, 0]})]},
        FormatError,
        "Infinity is not a number",
    ),
    (
        '{"obstacles": [{"name": "b", "shape": "box", "size": [1, 1, 1], '
        '"pose": {"position": [NaN, 0, 0]}}]}',
        FormatError,
        "NaN is not a number",
    ),
    ({"obstacles": [_box(pose={"orientation": [0, 0, 0, 1]})]}, RecordError, "'pose' must be"),
    ({"obstacles": [_box(), _box()]}, RecordError, "obstacle 1 'b': a second obstacle"),
    ({"obstacles": [_box(name="")]}, RecordError, "obstacle 0: 'name' must be a non-empty"),
    (
        {
            "obstacles": [
                {
                    "name": "m",
                    "shape": "mesh",
                    "path": "nothing.obj",
                    "pose": {"position": [0, 0, 0]},
                }
            ]
        },
        SourceNotFoundError,
        "obstacle 0 'm': no mesh file 'nothing.obj'",
    ),
    (
        {
            "obstacles": [
                {
                    "name": "m",
                    "shape": "mesh",
                    "path": "../outside.obj",
                    "pose": {"position": [0, 0, 0]},
                }
            ]
        },
        RecordError,
        "leaves the scene file",
    ),
    (
        {
            "obstacles": [
                {"name": "m", "shape": "mesh", "path": "cube.dae", "pose": {"position": [0, 0, 0]}}
            ]
        },
        RecordError,
        "expected a .obj or .stl",
    ),
    ([_box()], FormatError, "expected a JSON object with a list 'obstacles'"),
    ({"obstacle": []}, FormatError, "unknown keys ['obstacle']"),
    ('{"obstacles": [', FormatError, "not JSON"),
]


@pytest.mark.parametrize(("data", "error", "message"), BAD)
def test_bad_scene_files(tmp_path: Path, data: Any, error: type[Exception], message: str) -> None:
    _refused(tmp_path, data, "scene.json", error, message)


def _refused(tmp_path: Path, data: Any, name: str, error: type[Exception], message: str) -> None:
    folder = tmp_path / "scene"
    folder.mkdir()
    (tmp_path / "outside.obj").write_text(CUBE_OBJ)  # exists, but outside the folder
    (folder / "cube.dae").write_text("")
    path = _write(folder, data, name)
    with pytest.raises(error) as info:
        Scene.from_file(path)
    text = str(info.value)
    assert text.startswith(str(path)), text  # names the file
    assert message in text, text
    assert "\n" not in text


def test_a_key_twice_is_refused(tmp_path: Path) -> None:
    # json.loads would keep the last value and drop the first without a word
    text = '{"obstacles": [], "obstacles": [{"name": "b"}]}'
    with pytest.raises(FormatError, match="the key 'obstacles' twice in one object"):
        Scene.from_file(_write(tmp_path, text))


def test_an_integer_too_large_for_a_float(tmp_path: Path) -> None:
    big = "1" + "0" * 400
    text = json.dumps({"obstacles": [_box(pose={"position": [0, 0, 0]})]})
    with pytest.raises(RecordError, match="pose.position must be finite"):
        Scene.from_file(_write(tmp_path, text.replace("[0, 0, 0]", f"[0, {big}, 0]")))
    with pytest.raises(RecordError, match="size must be finite"):
        Scene.from_file(_write(tmp_path, text.replace("0.2, 0.3]", f"0.2, {big}]")))


# --------------------------------------------------------------------------- YAML

SHELF_YAML = SHELF.with_suffix(".yaml")


def test_the_yaml_example_is_the_json_example() -> None:
    # the raw data of both files, read without robomem, are the same
    raw = json.loads(SHELF.read_text())
    assert yaml.safe_load(SHELF_YAML.read_text()) == raw
    from_json = Scene.from_file(SHELF)
    from_yaml = Scene.from_file(SHELF_YAML)
    assert from_yaml.source == str(SHELF_YAML)
    assert from_yaml.frame == raw["frame"] == "panda_link0"
    assert len(from_yaml.obstacles) == len(raw["obstacles"]) == 8
    for ob, item in zip(from_yaml.obstacles, raw["obstacles"], strict=True):
        assert (ob.name, ob.shape) == (item["name"], item["shape"])
        assert ob.size == (tuple(item["size"]) if "size" in item else None)
        assert ob.radius == item.get("radius") and ob.length == item.get("length")
        assert ob.path is None and "path" not in item
        assert list(ob.position) == item["pose"]["position"]
        assert list(ob.orientation) == pytest.approx(item["pose"]["orientation"], abs=1e-15)
    assert from_yaml.obstacles == from_json.obstacles


def test_reads_yaml(tmp_path: Path) -> None:
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "cube.obj").write_text(CUBE_OBJ)
    text = """\
# comments are allowed
frame: panda_link0
obstacles:
  - name: ball
    shape: sphere
    radius: 5.0e-2
    pose: {position: [0.4, 0.2, 0.3]}
  - &can
    name: can
    shape: cylinder
    radius: 0.03
    length: 0.12
    pose:
      position: [0.5, -0.2, 0.06]
      orientation: [0, 0, 0.7071067811865476, 0.7071067811865476]
  - <<: *can
    name: can2
  - {name: m, shape: mesh, path: meshes/cube.obj, convex: true, pose: {position: [0, 0, 0]}}
"""
    for suffix in (".yaml", ".yml", ".YAML"):
        scene = Scene.from_file(_write(tmp_path, text, "scene" + suffix))
        assert scene.frame == "panda_link0"
        assert scene.names == ("ball", "can", "can2", "m")
        ball, can, can2, mesh = scene.obstacles
        assert ball.radius == 0.05 and ball.position == (0.4, 0.2, 0.3)
        assert (can.radius, can.length) == (0.03, 0.12)
        assert can.orientation == pytest.approx((0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)))
        assert (can2.radius, can2.length, can2.position) == (0.03, 0.12, can.position)
        assert mesh.path == (tmp_path / "meshes" / "cube.obj").resolve() and mesh.convex


def _yaml_obstacle(**over: str) -> str:
    # one obstacle, its first line on line 3 of the file
    lines = {
        "name": "b",
        "shape": "box",
        "size": "[0.1, 0.2, 0.3]",
        "pose": "{position: [0.5, 0.0, 0.2]}",
    }
    lines.update(over)
    body = "\n".join(f"    {k}: {v}" for k, v in lines.items() if v)
    return "frame: panda_link0\nobstacles:\n  -" + body[3:] + "\n"


BAD_YAML: list[tuple[str, type[Exception], str]] = [
    ("obstacles: [\n  {name: b\n", FormatError, "line 3: not YAML: while parsing a flow"),
    (
        "obstacles:\n\t- a\n",
        FormatError,
        "line 2: not YAML: while scanning for the next token, found character '\\t'",
    ),
    (
        "- {name: b}\n",
        FormatError,
        "line 1: expected a YAML mapping with a list 'obstacles', got list",
    ),
    ("just text\n", FormatError, "expected a YAML mapping with a list 'obstacles', got str"),
    ("", FormatError, "an empty YAML file; expected a mapping"),
    ("# only a comment\n", FormatError, "an empty YAML file"),
    ("frame: x\nobstacle: []\n", FormatError, "line 2: unknown keys ['obstacle']"),
    ("obstacles: {a: 1}\n", FormatError, "line 1: expected a list 'obstacles'"),
    ("frame: [a]\nobstacles: []\n", FormatError, "line 1: 'frame' must be a link name"),
    ("obstacles: []\n---\nobstacles: []\n", FormatError, "line 2: not YAML: expected a single"),
    (
        "obstacles: !!python/object/apply:os.system [echo no]\n",
        FormatError,
        "line 1: not plain data: could not determine a constructor for the tag",
    ),
    ("obstacles: []\nframe: \x07\n", FormatError, "line 2: not YAML: special characters"),
    (_yaml_obstacle(shape="cone"), RecordError, "line 3, obstacle 0 'b': unknown shape 'cone'"),
    (
        _yaml_obstacle(pose="{position: [0.5, .inf, 0.2]}"),
        RecordError,
        "line 3, obstacle 0 'b': pose.position must be finite, got [0.5, inf, 0.2]",
    ),
    (
        _yaml_obstacle(pose="{position: [.nan, 0, 0]}"),
        RecordError,
        "pose.position must be finite",
    ),
    (
        _yaml_obstacle(pose="{position: [0, 0, 0], orientation: [0, 0, 0, 2]}"),
        RecordError,
        "line 3, obstacle 0 'b': pose.orientation [0.0, 0.0, 0.0, 2.0] is not a unit",
    ),
    (
        _yaml_obstacle(size="[0.1, 1e-2, 0.3]"),
        RecordError,
        "size must be a list of 3 numbers, got [0.1, '1e-2', 0.3]; '1e-2' is text: YAML "
        "reads a number with an exponent only with a point and a signed exponent, write "
        "1.0e-2 or 1.0e+2",
    ),
    (
        _yaml_obstacle(size="[0.1, 1.0e+400, 0.3]"),
        RecordError,
        "size must be finite",
    ),
    (_yaml_obstacle(size="[0.1, yes, 0.3]"), RecordError, "size must be a list of 3 numbers"),
    (
        _yaml_obstacle(shape="sphere", size="", radius="'0.5'"),
        RecordError,
        "line 3, obstacle 0 'b': radius must be a number, got '0.5'; '0.5' is text, not a number",
    ),
    (
        _yaml_obstacle(shape="sphere", size="", radius="2.0e1"),
        RecordError,
        "radius must be a number, got '2.0e1'; '2.0e1' is text: YAML reads a number with",
    ),
    (
        _yaml_obstacle(size="[0.1, 0.2, 0.3]\n    size: [1, 1, 1]"),
        FormatError,
        "line 6: the key 'size' twice in one mapping (first on line 5)",
    ),
    (
        "obstacles: []\nobstacles:\n  - {name: b}\n",
        FormatError,
        "line 2: the key 'obstacles' twice in one mapping (first on line 1)",
    ),
    (
        _yaml_obstacle() + "  - name: b\n    shape: sphere\n    radius: 1.0\n"
        "    pose: {position: [0, 0, 0]}\n",
        RecordError,
        "line 7, obstacle 1 'b': a second obstacle of that name",
    ),
    (
        _yaml_obstacle(shape="mesh", size="", path="../outside.obj"),
        RecordError,
        "line 3, obstacle 0 'b': mesh path '../outside.obj' leaves the scene file's folder",
    ),
    (
        _yaml_obstacle(shape="mesh", size="", path="nothing.obj"),
        SourceNotFoundError,
        "line 3, obstacle 0 'b': no mesh file 'nothing.obj'",
    ),
    ("obstacles:\n  - 3\n", RecordError, "line 2, obstacle 0: expected an object with 'name'"),
    ("a: " + "[" * 3000 + "]" * 3000 + "\n", FormatError, "nested too deeply"),
]


@pytest.mark.parametrize(("text", "error", "message"), BAD_YAML)
def test_bad_yaml_scene_files(
    tmp_path: Path, text: str, error: type[Exception], message: str
) -> None:
    _refused(tmp_path, text, "scene.yaml", error, message)


def test_missing_scene_file(tmp_path: Path) -> None:
    with pytest.raises(SourceNotFoundError, match="no such scene file"):
        Scene.from_file(tmp_path / "none.json")


def test_non_finite_values_from_a_parser() -> None:
    # what a JSON file cannot hold, a dict from elsewhere can
    data = {"obstacles": [_box(pose={"position": [0.0, math.inf, 0.0]})]}
    with pytest.raises(RecordError, match="x.json, obstacle 0 'b': pose.position must be finite"):
        Scene.from_dict(data, source="x.json")
    data = {"obstacles": [_box(size=[0.1, math.nan, 0.1])]}
    with pytest.raises(RecordError, match="size must be finite"):
        Scene.from_dict(data, source="x.json")


def test_obstacles_built_in_code_are_checked() -> None:
    with pytest.raises(UsageError, match="unknown shape"):
        Obstacle("x", "cone")  # type: ignore[arg-type]
    with pytest.raises(UsageError, match="needs 'radius'"):
        Obstacle("x", "sphere")
    with pytest.raises(UsageError, match="not a unit quaternion"):
        Obstacle("x", "sphere", orientation=(0.0, 0.0, 0.0, 0.5), radius=1.0)
    with pytest.raises(UsageError, match="finite"):
        Obstacle("x", "sphere", position=(math.nan, 0.0, 0.0), radius=1.0)
    with pytest.raises(UsageError, match="a second obstacle"):
        Scene((Obstacle("x", "sphere", radius=1.0), Obstacle("x", "sphere", radius=1.0)))


# --------------------------------------------------------------------------- checker

pb = pytest.importorskip("pybullet")  # the rest needs the sim extra
pybullet_data = pytest.importorskip("pybullet_data")
MESHES = Path(pybullet_data.getDataPath()) / "franka_panda"


def _checker(scene: Scene | Path, **kw: Any) -> Any:
    from robomem.plan.scene import SceneChecker

    kw.setdefault("fixed_joints", FINGERS)
    kw.setdefault("mesh_dirs", [MESHES])
    return SceneChecker(URDF, "panda_link0", "panda_hand", scene, **kw)


@pytest.fixture(scope="module")
def world() -> Iterator[Any]:
    pytest.importorskip("ompl")  # robomem.sim imports its planners
    from robomem.sim import World, make_scene

    with World(make_scene("shelf", np.random.default_rng([2026, 0]))) as w:
        yield w


def test_the_example_file_is_the_simulators_shelf(world: Any) -> None:
    from_file = Scene.from_file(SHELF)
    from_sim = Scene.from_sim(world.scene)
    assert from_file.names == from_sim.names
    assert len(from_file.names) == 1 + 4 + 3  # table, shelf boards, objects
    for a, b in zip(from_file.obstacles, from_sim.obstacles, strict=True):
        assert a.position == pytest.approx(b.position, abs=1e-12)
        assert a.orientation == pytest.approx(b.orientation, abs=1e-12)
        assert (a.shape, a.size, a.radius, a.length) == (b.shape, b.size, b.radius, b.length)
    # the base frame: the table top is at the base's height, z = 0
    table = from_file.obstacles[0]
    assert table.size is not None
    assert table.position[2] + table.size[2] / 2 == pytest.approx(0.0, abs=1e-12)


def test_agrees_with_the_simulators_checker(world: Any) -> None:
    from robomem.sim import WorldChecker

    reference = WorldChecker(world)
    with _checker(SHELF) as ours:
        assert ours.joint_names == world.arm_joints
        np.testing.assert_allclose(ours.joint_limits, world.joint_limits)
        assert ours.step == pytest.approx(reference.step)
        lim = world.joint_limits
        rng = np.random.default_rng(5)
        qs = list(rng.uniform(lim[:, 0], lim[:, 1], (1500, 7)))
        for _ in range(30):  # and densely along motions
            a, b = rng.uniform(lim[:, 0], lim[:, 1], (2, 7))
            n = math.ceil(float(np.linalg.norm(b - a)) / reference.step)
            qs.extend(a + (k / n) * (b - a) for k in range(n + 1))
        theirs = [reference.in_collision(q) for q in qs]
        got = [ours.in_collision(q) for q in qs]
        assert got == theirs
        assert 0.1 * len(qs) < sum(got) < 0.9 * len(qs)  # both kinds were seen
        assert ours.checks == len(qs)
        # motions and paths as WorldChecker checks them
        for _ in range(20):
            a, b = rng.uniform(lim[:, 0], lim[:, 1], (2, 7))
            path = np.array([HOME, a, b])
            ours.checks = reference.checks = 0
            assert ours.motion_free(HOME, a) == reference.motion_free(HOME, a)
            assert ours.free_prefix(path) == reference.free_prefix(path)
            assert ours.path_free(path) == reference.path_free(path)
            assert ours.checks == reference.checks


def _hand_position(world: Any, q: np.ndarray) -> np.ndarray:
    # the hand in the base frame, by the simulator's forward kinematics
    from robomem.sim.world import _compose, _inverse

    hand = world.forward_kinematics(q, "panda_hand")
    return np.array(_compose(_inverse(world.scene.base), hand).position)


def test_obstacles_placed_by_hand(world: Any) -> None:
    p = _hand_position(world, HOME)
    around = Obstacle("around", "box", position=tuple(p), size=(0.3, 0.3, 0.3))
    ball = Obstacle("ball", "sphere", position=tuple(p), radius=0.05)
    far = Obstacle("far", "sphere", position=tuple(p + np.array([0.0, 0.0, 0.4])), radius=0.05)
    upright = Obstacle("can", "cylinder", position=tuple(p), radius=0.02, length=0.3)
    with _checker(Scene((far,))) as c:
        assert not c.in_collision(HOME) and c.is_free(HOME)
    for ob in (around, ball, upright):
        with _checker(Scene((ob, far))) as c:
            assert c.in_collision(HOME), ob.name
            with pytest.raises(UsageError, match="ignore: no obstacles"):
                _checker(Scene((ob,)), ignore=["nothing"])
        with _checker(Scene((ob, far)), ignore=[ob.name]) as c:
            assert not c.in_collision(HOME), ob.name
    # padding: the far ball is hit once the clearance asked for exceeds the distance
    # pybullet measures between it and the robot at HOME
    with _checker(Scene((far,))) as c:
        assert not c.in_collision(HOME)  # puts the robot at HOME
        robot = c._robot
        gap = min(
            pt[8]
            for pt in pb.getClosestPoints(robot, c._bodies["far"], 1.0, physicsClientId=c._cid)
        )
    assert 0.05 < gap < 0.4
    with _checker(Scene((far,)), padding=gap - 0.01) as c:
        assert not c.in_collision(HOME)
    with _checker(Scene((far,)), padding=gap + 0.01) as c:
        assert c.in_collision(HOME)


def test_a_mesh_obstacle(tmp_path: Path, world: Any) -> None:
    p = _hand_position(world, HOME)
    (tmp_path / "cube.obj").write_text(CUBE_OBJ)
    item = {
        "name": "m",
        "shape": "mesh",
        "path": "cube.obj",
        "scale": 1.5,
        "pose": {"position": [0.0, 0.0, 0.0]},
    }
    path = _write(tmp_path, {"obstacles": [item]})
    with _checker(path) as c:  # the surface of a 3 m cube around the robot: not touched
        assert not c.in_collision(HOME)
    _write(tmp_path, {"obstacles": [{**item, "convex": True}]})
    with _checker(path) as c:  # the solid hull
        assert c.in_collision(HOME)
    _write(tmp_path, {"obstacles": [{**item, "scale": 0.04, "pose": {"position": p.tolist()}}]})
    with _checker(path) as c:  # a small surface cutting through the hand
        assert c.in_collision(HOME)


def test_self_collision(world: Any) -> None:
    # the arm folded onto itself: the simulator finds a collision with every body ignored
    q = np.array([0.0, -1.76, 0.0, -3.0, 0.0, 0.0, 0.0])
    everything = ["table", *(o.name for o in world.scene.obstacles), *world.object_names]
    assert world.in_collision(q, 0.04, ignore=everything)  # the simulator says so too
    with _checker(Scene(())) as c:
        assert c.in_collision(q)
        assert ("panda_hand", "panda_link7") not in c.self_pairs  # adjacent through link8
        assert ("panda_leftfinger", "panda_rightfinger") not in c.self_pairs  # rigid
        assert ("panda_hand", "panda_link0") in c.self_pairs  # sorted names
    with _checker(Scene(()), self_collision=False) as c:
        assert not c.in_collision(q)
        assert c.self_pairs == frozenset()


def test_bad_configurations_and_arguments(tmp_path: Path) -> None:
    with _checker(Scene(())) as c:
        with pytest.raises(UsageError, match=r"has shape \(7,\), got \(6,\)"):
            c.in_collision(HOME[:6])
        over = HOME.copy()
        over[3] = 0.1  # panda_joint4's upper limit is 0
        with pytest.raises(UsageError, match="'panda_joint4' = 0.1 is outside its limits"):
            c.in_collision(over)
        with pytest.raises(UsageError, match="finite"):
            c.in_collision(np.full(7, np.nan))
        with pytest.raises(UsageError, match="outside its limits"):
            c.motion_free(HOME, over)
        assert c.checks == 0
    with pytest.raises(UsageError, match="padding"):
        _checker(Scene(()), padding=-0.01)
    with pytest.raises(UsageError, match="resolution"):
        _checker(Scene(()), resolution=0.0)
    with pytest.raises(UsageError, match="'panda_joint1' is a joint of the chain"):
        _checker(Scene(()), fixed_joints={"panda_joint1": 0.0})
    with pytest.raises(UsageError, match="outside"):
        _checker(Scene(()), fixed_joints={"panda_finger_joint1": 0.5})
    with pytest.raises(UsageError, match="obstacles are in 'map'"):
        _checker(Scene((), frame="map"))
    with pytest.raises(UsageError, match="no link 'wrist'"):
        from robomem.plan.scene import SceneChecker

        SceneChecker(URDF, "panda_link0", "wrist", Scene(()), mesh_dirs=[MESHES])
    with pytest.raises(UsageError, match="not below"):
        SceneChecker(URDF, "panda_hand", "panda_link3", Scene(()), mesh_dirs=[MESHES])
    alone = tmp_path / "panda.urdf"  # the URDF without the meshes shipped beside it
    alone.write_bytes(URDF.read_bytes())
    with pytest.raises(SourceNotFoundError, match="no collision mesh 'package://meshes/coll"):
        SceneChecker(alone, "panda_link0", "panda_hand", Scene(()))
    # Beside it, the shipped collision meshes are found without mesh_dirs.
    SceneChecker(URDF, "panda_link0", "panda_hand", Scene(())).close()
