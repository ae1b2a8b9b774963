"""robomem.ros.recall_service.RecallService without ROS: what it recalls is robomem's
recall, and motions stored meanwhile are seen at the next request."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from robomem.average import stereotype
from robomem.kb import MotionKB
from robomem.recall import recall
from robomem.ros.recall_service import RecallService

KEY = {"task": "GRASP", "frame": "hand", "reference": "base"}


def _motion(rng: np.random.Generator, length: float) -> object:
    line = np.linspace(0.0, 1.0, 30)[:, None] * np.array([length, 0.0, 0.0])
    return stereotype([line + rng.normal(scale=1e-3, size=line.shape) for _ in range(3)], "warp")


def test_recall_service_follows_the_kb_on_disk(tmp_path: Path) -> None:
    rng = np.random.default_rng(11)
    path = tmp_path / "motions.sqlite"
    with MotionKB(path) as kb:
        kb.add(_motion(rng, 0.3), **KEY)  # type: ignore[arg-type]
    service = RecallService(path, eps_delta=0.05, **KEY)
    start, goal = [0.0, 0.0, 0.0], [0.0, 0.5, 0.0]  # 0.5 m: nothing stored fits yet
    assert service.recall(start, goal) is None
    with MotionKB(path) as kb:  # a learn adds one that fits
        new_id = kb.add(_motion(rng, 0.5), **KEY)  # type: ignore[arg-type]
    best = service.recall(start, goal)
    assert best is not None and best.candidate.id == new_id
    with MotionKB(path, readonly=True) as kb:
        (here,) = recall(kb, start, goal, eps_delta=0.05, limit=1, **KEY)
    np.testing.assert_array_equal(best.motion.positions, here.motion.positions)
