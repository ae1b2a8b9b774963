"""The public API does everything the command does, from the top-level package."""

from __future__ import annotations

from pathlib import Path

import robomem

BUNDLED = Path(__file__).resolve().parents[1] / "examples" / "data" / "pr2-grasp"


def test_the_documented_example_runs(tmp_path):
    log = robomem.read_tasks(BUNDLED / "task_log.owl")
    buffer, skipped = robomem.load_buffer([BUNDLED / "tf.json.gz"])
    assert not skipped
    episodes = robomem.extract_trajectories(
        log.select(context="GRASP"), buffer, frame="r_wrist_roll_link", reference="base_link"
    )
    robomem.write_episodes(tmp_path / "episodes", episodes.trajectories)
    back = robomem.read_episodes(tmp_path / "episodes")
    assert back == episodes.trajectories
    assert len(back) == len(log.select(context="GRASP")) == 9


def test_every_error_is_a_robomem_error():
    for name in robomem.__all__:
        obj = getattr(robomem, name)
        if isinstance(obj, type) and issubclass(obj, Exception):
            assert issubclass(obj, robomem.RobomemError), name
