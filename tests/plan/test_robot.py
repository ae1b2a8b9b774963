"""PlanningRobot and JointPlanner without ROS: what they refuse, and how they say it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from robomem.cli import app
from robomem.errors import UsageError
from robomem.plan.robot import PlanningRobot, parse_fixed_joints

pytest.importorskip("pybullet")

ROOT = Path(__file__).resolve().parents[2]
PANDA = ROOT / "examples" / "robots" / "panda.urdf"


@pytest.fixture(scope="module")
def arm(tmp_path_factory: pytest.TempPathFactory) -> PlanningRobot:
    scene = tmp_path_factory.mktemp("scene") / "empty.json"
    scene.write_text(json.dumps({"frame": "panda_link0", "obstacles": []}))
    return PlanningRobot.from_urdf(PANDA, "panda_link0", "panda_hand", scene)


def test_fixed_joints_are_name_value_pairs() -> None:
    assert parse_fixed_joints(["a=0.04", " b =1"]) == {"a": 0.04, "b": 1.0}
    for bad in ("a", "=1", "a=x", "a=nan", "a=inf"):
        with pytest.raises(UsageError, match=f"--fixed-joint '{bad}': expected NAME=VALUE"):
            parse_fixed_joints([bad])


def test_a_start_of_the_wrong_width_names_the_chain(arm: PlanningRobot) -> None:
    assert arm.joint_names == tuple(f"panda_joint{k}" for k in range(1, 8))
    assert arm.limits is not None and arm.limits.dof == 7
    arm.check_start([0.0] * 7)
    with pytest.raises(UsageError, match="gives 3 values; the chain panda_link0 → panda_hand"):
        arm.check_start([0.0] * 3)


def test_the_joint_planner_reads_the_chain_from_a_joint_state(
    arm: PlanningRobot, tmp_path: Path
) -> None:
    from robomem.kb import MotionKB
    from robomem.ros.joint_planner import JointPlanner

    with MotionKB(tmp_path / "m.sqlite"):
        pass
    planner = JointPlanner(tmp_path / "m.sqlite", arm, task="GRASP", fallback="none")
    names = ["finger", *(f"panda_joint{k}" for k in range(7, 0, -1))]
    start = planner.start_from(names, [0.04, 7, 6, 5, 4, 3, 2, 1])
    np.testing.assert_array_equal(start, [1, 2, 3, 4, 5, 6, 7])
    with pytest.raises(UsageError, match="lacks panda_joint2, panda_joint5 of the chain"):
        planner.start_from(names[:3] + names[4:6] + names[7:], [0.0] * 6)
    with pytest.raises(UsageError, match="names 8 joints but gives 2 positions"):
        planner.start_from(names, [0.0, 0.0])
    with pytest.raises(UsageError, match="fallback 'rrt'"):
        JointPlanner(tmp_path / "m.sqlite", arm, task="GRASP", fallback="rrt")  # type: ignore[arg-type]


def test_ros_serve_plans_need_a_urdf_and_a_scene(tmp_path: Path) -> None:
    args = ["ros", "serve", "--kb", str(tmp_path / "m.sqlite"), "--task", "GRASP"]
    args += ["--frame", "panda_hand", "--reference", "panda_link0", "--urdf", str(PANDA)]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 1
    assert "plans need both --urdf and --scene" in " ".join(result.stderr.split())
