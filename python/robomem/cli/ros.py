"""``robomem ros serve`` and ``robomem ros record``: robomem's ROS 1 nodes."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from robomem.cli._common import (
    FallbackChoice,
    _FallbackOption,
    _fixed_joints,
    _FixedJointOption,
    _run,
    _TimeLimitOption,
    app,
)
from robomem.errors import UsageError

# --- ros ----------------------------------------------------------------------------------

ros_app = typer.Typer(
    help="robomem on a ROS 1 robot: nodes that need rospy (docs/development.md says how).",
    no_args_is_help=True,
)
app.add_typer(ros_app, name="ros")


@ros_app.command("serve")
def ros_serve(
    kb: Annotated[Path, typer.Option(help="The motion KB (read-only; re-read as it changes).")],
    task: Annotated[str, typer.Option(help="The task kind recalled, e.g. GRASP.")],
    frame: Annotated[str, typer.Option(help="The moving frame, e.g. panda_hand.")],
    reference: Annotated[str, typer.Option(help="The frame of the poses and the path.")],
    robot: Annotated[str | None, typer.Option(help="Also match the robot.")] = None,
    eps_delta: Annotated[
        float, typer.Option(help="The tolerance on the start-to-goal distance, metres.")
    ] = 0.05,
    rotate: Annotated[bool, typer.Option(help="Turn the motion to the new direction.")] = False,
    name: Annotated[str, typer.Option(help="The node's name; the service is NAME/recall.")] = (
        "robomem"
    ),
    urdf: Annotated[
        Path | None,
        typer.Option(
            help="With --scene, also plan joint trajectories: the robot, REFERENCE its "
            "chain's base link, FRAME its tip."
        ),
    ] = None,
    scene: Annotated[
        Path | None, typer.Option(help="The obstacles (JSON or YAML scene file) for plans.")
    ] = None,
    fallback: _FallbackOption = FallbackChoice.rrtconnect,
    time_limit: _TimeLimitOption = 5.0,
    max_acceleration: Annotated[
        float | None,
        typer.Option(help="Joint acceleration limit (rad/s²) of the timing, as in plan.", min=0),
    ] = None,
    joint_states: Annotated[
        str, typer.Option(help="The topic of the robot's sensor_msgs/JointState: the start.")
    ] = "joint_states",
    fixed_joint: _FixedJointOption = None,
) -> None:
    """Offer recall as the ROS service NAME/recall (nav_msgs/GetPlan) until stopped.

    With --urdf and --scene, also plan: a geometry_msgs/PoseStamped goal on
    NAME/plan_goal is answered on NAME/joint_trajectory (trajectory_msgs/JointTrajectory)
    from the latest joint state (robomem.ros.joint_planner says how).
    """

    params: dict[str, Any] = {"kb": kb.absolute(), "task": task, "frame": frame}
    params |= {"reference": reference, "eps_delta": eps_delta, "rotate": str(rotate).lower()}
    if robot is not None:
        params["robot"] = robot

    def check() -> None:  # clear errors before the node starts
        if (urdf is None) != (scene is None):
            raise UsageError("plans need both --urdf and --scene")
        _fixed_joints(fixed_joint or ())

    _run(check)
    if urdf is not None and scene is not None:
        params |= {"urdf": urdf.absolute(), "scene": scene.absolute()}
        params |= {"fallback": fallback.value, "time_limit": time_limit}
        params["joint_states"] = joint_states
        if fixed_joint:
            params["fixed_joints"] = ",".join(fixed_joint)
        if max_acceleration is not None:
            params["max_acceleration"] = max_acceleration
    _ros_node("robomem.ros.recall_service", name, params)


@ros_app.command("record")
def ros_record(
    store: Annotated[Path, typer.Option(help="The episode store written (created if missing).")],
    frame: Annotated[str, typer.Option(help="The moving frame, e.g. panda_hand.")],
    reference: Annotated[str, typer.Option(help="The frame it is expressed in.")],
    context: Annotated[
        list[str] | None, typer.Option(help="Record only tasks of this kind (repeatable).")
    ] = None,
    events: Annotated[
        str, typer.Option(help="The task events' topic (std_msgs/String, JSON).")
    ] = "/robomem/task_events",
    task_log: Annotated[
        Path | None,
        typer.Option(
            help="CRAM's task log (OWL), written at the end of a run: its tasks are recorded "
            "too, once it appears or changes."
        ),
    ] = None,
    keep: Annotated[
        float | None,
        typer.Option(
            help="Seconds of transforms kept for the task log's tasks.",
            min=0,
            show_default="3600 with --task-log, else 0",
        ),
    ] = None,
    name: Annotated[str, typer.Option(help="The node's name.")] = "robomem_record",
) -> None:
    """Record each finished task's trajectory from /tf into the store, as it happens."""
    params: dict[str, Any] = {"store": store.absolute(), "frame": frame}
    params |= {"reference": reference, "events": events}
    if task_log is not None:
        params["task_log"] = task_log.absolute()
    if keep is not None:
        params["keep"] = keep
    if context:
        params["contexts"] = ",".join(context)
    _ros_node("robomem.ros.record", name, params)


def _ros_node(module: str, name: str, params: dict[str, Any]) -> None:
    """Run a ROS node of robomem.ros with private parameters; exit with its status."""

    def body() -> int:
        import importlib

        try:
            import rospy  # noqa: F401
        except ImportError:
            raise UsageError(
                "robomem ros needs rospy and the ROS messages: run it with a Python that "
                "has ROS 1 (on Debian, a venv of /usr/bin/python3 with "
                "--system-site-packages; docs/development.md)"
            ) from None
        node = importlib.import_module(module)
        args = [f"_{k}:={v}" for k, v in params.items()]
        return int(node.main(["robomem", f"__name:={name}", *args]))

    code = _run(body)
    if code:
        raise typer.Exit(code)
