"""``robomem plan``: a collision-free joint path from memory."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer

from robomem.cli._common import (
    FallbackChoice,
    _FallbackOption,
    _fixed_joints,
    _FixedJointOption,
    _number_parser,
    _out,
    _print_json,
    _run,
    _TimeLimitOption,
    _undo_on_failure,
    app,
)
from robomem.errors import UsageError

#: One of the numbers of --goal X Y Z QX QY QZ QW (plan).
_pose_number = _number_parser("X Y Z QX QY QZ QW", "seven")


def _joint_values(text: str, option: str) -> list[float]:
    """The numbers of a quoted, space- or comma-separated list of joint values."""
    words = text.replace(",", " ").split()
    try:
        values = [float(w) for w in words]
    except ValueError:
        raise UsageError(
            f"{option} {text!r}: expected joint values in radians, e.g. '0 -0.78 0'"
        ) from None
    if not values or not all(math.isfinite(v) for v in values):
        raise UsageError(f"{option} {text!r}: expected finite joint values in radians")
    return values


@app.command("plan")
def plan_command(
    kb: Annotated[Path, typer.Option("--kb", help="The motion KB (SQLite file).")],
    urdf: Annotated[Path, typer.Option(help="The robot (URDF with its collision geometry).")],
    base_link: Annotated[str, typer.Option(help="The chain's base link: the motions' reference.")],
    tip_link: Annotated[str, typer.Option(help="The chain's tip link: the motions' frame.")],
    scene: Annotated[
        Path,
        typer.Option(
            help="The obstacles: a JSON or YAML (.yaml/.yml) scene file in the base link's frame."
        ),
    ],
    start_joints: Annotated[
        str, typer.Option(help="The start configuration: joint values (rad), quoted, base to tip.")
    ],
    goal: Annotated[
        tuple[float, float, float, float, float, float, float],
        typer.Option(
            help="The tip's goal pose in the base link: X Y Z QX QY QZ QW.", parser=_pose_number
        ),
    ],
    task: Annotated[str, typer.Option(help="The task kind of the motions to recall.")] = "GRASP",
    robot: Annotated[str | None, typer.Option(help="Only motions of this robot.")] = None,
    workcell: Annotated[
        str | None,
        typer.Option(
            help="Keep the posture memory (the goal configurations of plans) in the KB under "
            "this name; without it, nothing is written."
        ),
    ] = None,
    fallback: _FallbackOption = FallbackChoice.rrtconnect,
    time_limit: _TimeLimitOption = 5.0,
    fixed_joint: _FixedJointOption = None,
    padding: Annotated[
        float, typer.Option(help="Clearance (m) the robot keeps from obstacles.", min=0)
    ] = 0.0,
    seed: Annotated[int, typer.Option(help="Seed of the fallback planner.")] = 0,
    timing: Annotated[
        bool,
        typer.Option(
            help="Shortcut, smooth and time the path (TOPP-RA, the URDF's velocity limits)."
        ),
    ] = True,
    max_acceleration: Annotated[
        float | None,
        typer.Option(
            help="Joint acceleration limit (rad/s², every joint); the Panda's default is its "
            "datasheet's, other robots need it for --timing.",
            min=0,
        ),
    ] = None,
    remember: Annotated[
        bool,
        typer.Option(
            "--remember", help="Keep the path found as a motion of the KB, recalled next time."
        ),
    ] = False,
    store: Annotated[
        Path | None,
        typer.Option(help="With --remember, also write its trajectory into this episode store."),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="One JSON object.")] = False,
) -> None:
    """Plan a collision-free joint path from START_JOINTS to the GOAL pose from memory.

    The KB's motions of TASK for the tip link in the base link are recalled, adapted and
    followed by IK, checked against the scene's obstacles and the robot itself; where no
    remembered motion is free, the fallback planner (OMPL's RRTConnect) plans the rest.
    Prints where the path came from, what was tried, and the waypoints.
    """

    def body() -> None:
        import numpy as np

        from robomem.kb import MotionKB
        from robomem.plan.robot import PlanningRobot, plan_record

        q0 = _joint_values(start_joints, "--start-joints")
        if store is not None and not remember:
            raise UsageError("--store is where --remember writes: give --remember too")
        arm = PlanningRobot.from_urdf(
            urdf, base_link, tip_link, scene, fixed_joints=_fixed_joints(fixed_joint or ()),
            padding=padding, timing=timing, max_acceleration=max_acceleration,
        )  # fmt: skip
        arm.check_start(q0, "--start-joints")
        writes = workcell is not None or remember
        sidecars = [kb.with_name(kb.name + end) for end in ("-wal", "-shm", "-journal")]
        existed = kb.exists()
        with (
            _undo_on_failure(*([kb, *sidecars] if writes else [])),
            MotionKB(kb, readonly=not writes) as motions,
        ):
            planner = arm.planner(
                motions, fallback=fallback.value, time_limit=time_limit, workcell=workcell,
                robot=robot or "",
            )  # fmt: skip
            found = planner.plan(
                q0, goal[:3], goal[3:], task=task, frame=tip_link, reference=base_link,
                robot=robot, seed=seed,
            )  # fmt: skip
            kept = None
            if remember and found.path is not None:
                kept = planner.remember(
                    found, task=task, frame=tip_link, reference=base_link, robot=robot or "",
                    store=store,
                )  # fmt: skip
        path = None if found.path is None else np.asarray(found.path)
        record = plan_record(found, arm.joint_names, kept)
        if as_json:
            _print_json(record)
        else:
            post = found.stages.get("post-process", 0.0)
            _out.print(
                f"{found.source}: {found.how}, planned in {1e3 * (found.seconds - post):.1f} ms"
                + (f", {len(path)} waypoints" if path is not None else "")
                + (f"; post-processed in {1e3 * post:.0f} ms" if post else "")
            )
            for line in found.tried:
                _out.print(f"  tried {line}")
            if found.trajectory is not None:
                tr = found.trajectory
                _out.print(
                    f"trajectory: {len(tr.times)} samples every {tr.dt:g} s, {tr.duration:.2f} s "
                    f"to execute ({tr.interpolation}); --json gives it"
                )
            if kept is not None:
                _out.print(f"remembered as motion {kept} of {kb}")
            if path is not None:
                _out.print(" ".join(arm.joint_names))
                for q in path:
                    _out.print(" ".join(f"{v:.6f}" for v in q))
        if path is None:
            if writes and not existed:  # a failed plan leaves no KB of its own behind
                for leftover in (kb, *sidecars):
                    leftover.unlink(missing_ok=True)
            raise UsageError(f"no path to the goal: {found.how}")

    _run(body)
