"""The memory planner (robomem.plan.memory): its pieces against hand-worked answers, and
whole plans in the simulator, judged by the simulator's own FK and dense collision check."""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from robomem.errors import UsageError
from robomem.plan.memory import (
    MemoryPlanner,
    PlannerSettings,
    blend_orientations,
    by_arc_length,
    coarse_to_fine,
    thin,
    thinned,
)

ROOT = Path(__file__).resolve().parents[2]
SIM = ROOT / "examples" / "data" / "sim"
PANDA = ROOT / "examples" / "robots" / "panda.urdf"


class BoxChecker:
    """A joint-space checker: a configuration collides inside an axis-aligned box."""

    def __init__(self, lo: Any, hi: Any, step: float = 0.05) -> None:
        self.lo, self.hi, self.step = np.asarray(lo), np.asarray(hi), step
        self.checks = 0

    def in_collision(self, q: Any) -> bool:
        self.checks += 1
        q = np.asarray(q)
        return bool(np.all(q >= self.lo) and np.all(q <= self.hi))

    def motion_free(self, a: Any, b: Any, *, include_end: bool = True) -> bool:
        a, b = np.asarray(a), np.asarray(b)
        m = max(1, math.ceil(float(np.linalg.norm(b - a)) / self.step))
        ts = range(1, m + 1) if include_end else range(1, m)
        return not any(self.in_collision(a + (t / m) * (b - a)) for t in ts)


def test_thin_keeps_the_corners_of_a_hand_worked_path() -> None:
    # An L in 2-D with points every 0.1 along each leg: only the corner is off the chord.
    leg = np.linspace(0, 1, 11)
    path = np.vstack([np.column_stack([leg, 0 * leg]), np.column_stack([1 + 0 * leg, leg])[1:]])
    assert thin(path, 0.05) == [0, 10, 20]
    # Within the tolerance (the corner is 0.707 from the chord) the ends alone remain.
    assert thin(path, 0.8) == [0, 20]


def test_by_arc_length_spaces_points_along_the_path() -> None:
    positions = np.column_stack([np.linspace(0, 1, 101), np.zeros(101), np.zeros(101)])
    picked = by_arc_length(positions, 0.25)
    assert picked.tolist() == [0, 25, 50, 75, 100]
    assert by_arc_length(np.zeros((4, 3)), 0.1).tolist() == [0, 3]


def test_blended_orientations_end_on_the_start_and_goal() -> None:
    from scipy.spatial.transform import Rotation

    rot = Rotation.from_euler("z", np.linspace(0, 90, 20)[:, None], degrees=True).as_quat()
    positions = np.column_stack([np.linspace(0, 1, 20), np.zeros(20), np.zeros(20)])
    start = Rotation.from_euler("x", 30, degrees=True).as_quat()
    goal = Rotation.from_euler("y", -40, degrees=True).as_quat()
    out = blend_orientations(rot, positions, start, goal)
    assert np.allclose(np.linalg.norm(out, axis=1), 1.0)
    assert abs(float(out[0] @ start)) == pytest.approx(1.0)
    assert abs(float(out[-1] @ goal)) == pytest.approx(1.0)


def test_coarse_to_fine_agrees_with_a_dense_check() -> None:
    rng = np.random.default_rng(3)
    checker = BoxChecker([0.4, 0.4], [0.6, 0.6])
    for _ in range(200):
        path = rng.uniform(0, 1, size=(4, 2))
        if checker.in_collision(path[0]):
            continue
        dense = all(checker.motion_free(a, b) for a, b in itertools.pairwise(path))
        assert coarse_to_fine(checker, path, every=4) == dense


def test_thinned_goes_around_a_box_it_would_cut() -> None:
    checker = BoxChecker([0.45, -0.1], [0.55, 0.35])
    # Around the box: up, across above it, down. Thinning to the chord would cross it.
    path = np.array([[0.0, 0.0], [0.0, 0.5], [1.0, 0.5], [1.0, 0.0]])
    kept, covered = thinned(checker, path, tolerance=0.6)
    assert covered == 4
    assert all(checker.motion_free(a, b) for a, b in itertools.pairwise(kept))


# --- whole plans in the simulator ---------------------------------------------------------


@pytest.fixture(scope="module")
def sim(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    pytest.importorskip("pybullet")
    from robomem.cli import find_experiments
    from robomem.extract import extract_trajectories
    from robomem.io.knowrob import read_tasks
    from robomem.io.motion import load_buffer
    from robomem.kb import MotionKB
    from robomem.kinematics import SerialChain
    from robomem.learn import learn
    from robomem.sim import World, WorldChecker, make_scene

    trajectories = []
    for exp in find_experiments(sorted(p for p in SIM.iterdir() if p.name.startswith("exp"))):
        (log_path,) = exp.task_logs
        log = read_tasks(log_path)
        buffer, _ = load_buffer(exp.motion_logs)
        found = extract_trajectories(
            log.select(context="GRASP"), buffer, frame="panda_hand", reference="panda_link0"
        )
        trajectories += found.trajectories
    kb = MotionKB(tmp_path_factory.mktemp("kb") / "motions.sqlite")
    learn(trajectories, kb)
    scene = make_scene("open", np.random.default_rng([2026, 0]))
    world = World(scene)
    chain = SerialChain.from_urdf(PANDA, "panda_link0", "panda_hand")
    yield {"kb": kb, "world": world, "checker": WorldChecker(world), "chain": chain}
    world.close()
    kb.close()


def in_base(world: Any, q: Any) -> tuple[np.ndarray, np.ndarray]:
    """The hand's pose in panda_link0 by the simulator's own FK (not the chain's)."""
    from scipy.spatial.transform import Rotation

    hand, base = world.forward_kinematics(q, "panda_hand"), world.scene.base
    r = Rotation.from_quat(base.orientation)
    p = r.inv().apply(np.subtract(hand.position, base.position))
    q_rel = (r.inv() * Rotation.from_quat(hand.orientation)).as_quat()
    return p, q_rel


def test_a_goal_memory_covers_is_planned_from_memory(sim: dict[str, Any]) -> None:
    from robomem.sim.episode import HOME

    kb, world, checker, chain = sim["kb"], sim["world"], sim["checker"], sim["chain"]
    planner = MemoryPlanner(kb, chain, checker)
    results = []
    for summary in kb.list():
        st = kb.get(summary.id).stereotype
        goal_p, goal_q = st.positions[-1], st.orientations[-1] / np.linalg.norm(st.orientations[-1])
        found = planner.plan(HOME, goal_p, goal_q, task="GRASP", frame="panda_hand", seed=1)
        results.append(found)
        if found.path is None:
            assert found.how and found.source == "none"
            continue
        assert found.source == "memory" and found.how in ("direct", "whole", "joined")
        assert np.array_equal(found.path[0], np.asarray(HOME))
        p, q = in_base(world, found.path[-1])
        assert np.linalg.norm(p - goal_p) < 1e-3
        assert 2 * math.acos(min(1.0, abs(float(q @ goal_q)))) < 1e-2
        assert checker.path_free(found.path)  # the simulator's dense check
        assert found.tried and found.seconds > 0 and "recall" in found.stages
    # Most stored motions' own ends are reached from memory alone, with no planner at all.
    assert sum(r.source == "memory" for r in results) >= len(results) / 2
    # Each path's goal posture was remembered, the latest first.
    assert planner.postures and any(
        np.allclose(planner.postures[0], r.path[-1]) for r in results if r.path is not None
    )


def test_without_memory_the_fallback_plans_and_without_one_it_says_so(
    sim: dict[str, Any], tmp_path: Path
) -> None:
    from robomem.kb import MotionKB
    from robomem.plan.memory import rrt_connect_fallback
    from robomem.sim.episode import HOME

    world, checker, chain = sim["world"], sim["checker"], sim["chain"]
    goal = next(iter(sim["kb"].list()))
    st = sim["kb"].get(goal.id).stereotype
    goal_p, goal_q = st.positions[-1], st.orientations[-1] / np.linalg.norm(st.orientations[-1])
    with MotionKB(tmp_path / "empty.sqlite") as empty:
        alone = MemoryPlanner(empty, chain, checker)
        none = alone.plan(HOME, goal_p, goal_q, task="GRASP", frame="panda_hand")
        assert none.path is None and none.source == "none" and none.fallback
        assert "no fallback planner" in none.how
        rrt = rrt_connect_fallback(world, checker)
        planned = MemoryPlanner(empty, chain, checker, fallback=rrt)
        found = planned.plan(HOME, goal_p, goal_q, task="GRASP", frame="panda_hand", seed=3)
        assert found.source == "planner" and found.how == "planned" and found.fallback
        assert found.path is not None and checker.path_free(found.path)
        p, _ = in_base(world, found.path[-1])
        assert np.linalg.norm(p - goal_p) < 1e-3
        # With a budget of checks in place of seconds: the same answer every time, and
        # none when the budget is too small for any search.
        budget = rrt_connect_fallback(world, checker, max_checks=50_000)
        q_end = found.path[-1]
        a, b = budget(found.path[0], q_end, seed=5), budget(found.path[0], q_end, seed=5)
        assert a is not None and b is not None and np.array_equal(a, b)
        assert (
            rrt_connect_fallback(world, checker, max_checks=1)(found.path[0], q_end, seed=5) is None
        )


def test_bad_starts_and_goals_are_clear_errors(sim: dict[str, Any]) -> None:
    from robomem.sim.episode import HOME

    planner = MemoryPlanner(sim["kb"], sim["chain"], sim["checker"], settings=PlannerSettings())
    goal_p, goal_q = np.array([0.5, 0.0, 0.3]), np.array([1.0, 0.0, 0.0, 0.0])
    key = {"task": "GRASP", "frame": "panda_hand"}
    with pytest.raises(UsageError, match="start_joints must be 7 finite"):
        planner.plan(HOME[:6], goal_p, goal_q, **key)
    with pytest.raises(UsageError, match="outside the joint limits"):
        planner.plan(np.full(7, 5.0), goal_p, goal_q, **key)
    with pytest.raises(UsageError, match="unit quaternion"):
        planner.plan(HOME, goal_p, [0.0, 0.0, 0.0, 2.0], **key)
    with pytest.raises(UsageError, match="goal position must be 3 finite"):
        planner.plan(HOME, [0.5, math.nan, 0.3], goal_q, **key)
    # Out of reach: the Panda's joint offsets (examples/robots/panda.urdf) sum to
    # 0.333 + 0.316 + 0.0825 + |(-0.0825, 0.384)| + 0.088 + 0.107 = 1.3193 m.
    chain = sim["chain"]
    assert chain.reach == pytest.approx(1.3193, abs=1e-4)
    rng = np.random.default_rng(0)
    farthest = max(
        float(np.linalg.norm(chain.fk(rng.uniform(chain.lower, chain.upper))[0]))
        for _ in range(500)
    )
    assert 0.8 < farthest <= chain.reach  # a bound, and not a loose one
    with pytest.raises(UsageError, match=r"3\.015 m from panda_link0's origin, out of the reach"):
        planner.plan(HOME, [3.0, 0.0, 0.3], goal_q, **key)
    # A start in collision: the arm folded down into the table.
    down = np.array(HOME)
    down[1], down[3] = 1.6, -0.2
    if sim["checker"].in_collision(down):
        with pytest.raises(UsageError, match="in collision"):
            planner.plan(down, goal_p, goal_q, **key)


def test_the_posture_memory_is_kept_in_the_kb_per_workcell(sim: dict[str, Any]) -> None:
    from robomem.sim.episode import HOME

    kb, checker, chain = sim["kb"], sim["checker"], sim["chain"]
    planner = MemoryPlanner(kb, chain, checker, workcell="open table 1", robot="panda")
    assert planner.postures == []
    goals = []
    for summary in kb.list()[:3]:
        st = kb.get(summary.id).stereotype
        goals.append((st.positions[-1], st.orientations[-1] / np.linalg.norm(st.orientations[-1])))
    for goal_p, goal_q in goals:
        planner.plan(HOME, goal_p, goal_q, task="GRASP", frame="panda_hand")
    assert planner.postures
    stored = kb.postures(robot="panda", workcell="open table 1")
    assert [q.tobytes() for q in stored] == [q.tobytes() for q in planner.postures]
    # A planner started later in the same workcell begins with what this one learned;
    # another workcell's does not.
    again = MemoryPlanner(kb, chain, checker, workcell="open table 1", robot="panda")
    assert [q.tobytes() for q in again.postures] == [q.tobytes() for q in planner.postures]
    assert MemoryPlanner(kb, chain, checker, workcell="shelf 2", robot="panda").postures == []
    # Remembering the same posture again adds nothing.
    assert not again.remember_posture(planner.postures[0] + 1e-3)
    assert len(kb.postures(robot="panda", workcell="open table 1")) == len(stored)


def test_a_path_the_fallback_found_is_remembered_and_then_recalled(
    sim: dict[str, Any], tmp_path: Path
) -> None:
    from robomem.io.store import read_episodes
    from robomem.kb import MotionKB
    from robomem.plan.memory import PlanResult, rrt_connect_fallback
    from robomem.sim.episode import HOME

    world, checker, chain = sim["world"], sim["checker"], sim["chain"]
    st = sim["kb"].get(sim["kb"].list()[-1].id).stereotype
    goal_p, goal_q = st.positions[-1], st.orientations[-1] / np.linalg.norm(st.orientations[-1])
    key = {"task": "GRASP", "frame": "panda_hand"}
    with MotionKB(tmp_path / "new.sqlite") as kb:
        planner = MemoryPlanner(kb, chain, checker, fallback=rrt_connect_fallback(world, checker))
        first = planner.plan(HOME, goal_p, goal_q, seed=4, **key)
        assert first.source == "planner" and first.path is not None
        new_id = planner.remember(
            first, **key, reference="panda_link0", store=tmp_path / "episodes"
        )
        motion = kb.get(new_id)
        assert motion.stereotype.member_ids[0].startswith("plan-")
        # Its hand path is the chain's FK along the joint path: it ends at the goal.
        assert np.linalg.norm(motion.stereotype.positions[-1] - goal_p) < 1e-3
        (episode,) = read_episodes(tmp_path / "episodes")
        assert episode.meta["plan_source"] == "planner"
        # The same planner answers from its path memory; a new one (no path memory) from
        # the motion remembered in the KB.
        again = planner.plan(HOME, goal_p, goal_q, seed=4, **key)
        assert again.source == "memory" and again.how == "remembered"
        assert again.path is not None and checker.path_free(again.path)
        recalled = MemoryPlanner(kb, chain, checker).plan(HOME, goal_p, goal_q, seed=4, **key)
        assert recalled.source == "memory" and recalled.path is not None
        assert checker.path_free(recalled.path)
        assert recalled.tried[0].startswith(f"{new_id}: ")
        with pytest.raises(UsageError, match="nothing to remember"):
            planner.remember(PlanResult(None, "none", "no goal IK"), **key, reference="x")


def test_the_path_memory_answers_near_goals_and_is_kept_per_workcell(
    sim: dict[str, Any], tmp_path: Path
) -> None:
    from robomem.kb import MotionKB
    from robomem.plan.memory import rrt_connect_fallback
    from robomem.sim.episode import HOME

    world, checker, chain = sim["world"], sim["checker"], sim["chain"]
    st = sim["kb"].get(sim["kb"].list()[0].id).stereotype
    goal_p, goal_q = st.positions[-1], st.orientations[-1] / np.linalg.norm(st.orientations[-1])
    key = {"task": "GRASP", "frame": "panda_hand"}
    with MotionKB(tmp_path / "paths.sqlite") as kb:
        planner = MemoryPlanner(
            kb,
            chain,
            checker,
            fallback=rrt_connect_fallback(world, checker),
            workcell="open table 1",
            robot="panda",
        )
        first = planner.plan(HOME, goal_p, goal_q, seed=2, **key)
        assert first.source == "planner" and first.path is not None
        short = planner.remember_path(first.path, task="GRASP")

        # Shortened offline, not lengthened, still free, the same ends.
        def length(w: np.ndarray) -> float:
            return float(np.sum(np.linalg.norm(np.diff(w, axis=0), axis=1)))

        assert length(short) <= length(first.path) + 1e-9
        assert checker.path_free(short)
        np.testing.assert_array_equal(short[[0, -1]], first.path[[0, -1]])
        (stored,) = kb.joint_paths(robot="panda", workcell="open table 1", task="GRASP")
        assert stored.tobytes() == short.tobytes()
        # A goal 2 cm away is answered by the remembered path, its end re-solved: the
        # simulator's own FK puts the hand on the new goal, its dense check finds it free.
        near = goal_p + np.array([0.0, 0.02, 0.0])
        found = planner.plan(HOME, near, goal_q, seed=2, **key)
        assert found.how == "remembered" and found.source == "memory" and not found.fallback
        assert found.path is not None and checker.path_free(found.path)
        p, q = in_base(world, found.path[-1])
        assert np.linalg.norm(p - near) < 1e-3
        assert 2 * math.acos(min(1.0, abs(float(q @ goal_q)))) < 1e-2
        np.testing.assert_array_equal(found.path[1:-1], short[1:-1])
        # A goal beyond path_radius (0.15 m) is not tried against it.
        far = planner.plan(HOME, goal_p + np.array([0.0, 0.0, 0.25]), goal_q, seed=2, **key)
        assert not any(t.startswith("path ") for t in far.tried)
        # A planner opened later in the same workcell has it; another workcell's has not.
        again = MemoryPlanner(kb, chain, checker, workcell="open table 1", robot="panda")
        assert again.plan(HOME, near, goal_q, **key).how == "remembered"
        other = MemoryPlanner(kb, chain, checker, workcell="shelf 2", robot="panda")
        assert other.plan(HOME, near, goal_q, **key).how != "remembered"
        with pytest.raises(UsageError, match="at least 2 waypoints of 7 joints"):
            planner.remember_path(short[:, :6], task="GRASP")


def test_nothing_recalled_costs_no_goal_postures(sim: dict[str, Any], tmp_path: Path) -> None:
    from robomem.kb import MotionKB
    from robomem.sim.episode import HOME

    class Counting:
        """The chain, its IK calls counted."""

        def __init__(self, chain: Any) -> None:
            self.chain, self.solves = chain, 0

        def __getattr__(self, name: str) -> Any:
            return getattr(self.chain, name)

        def solve(self, *args: Any, **kwargs: Any) -> Any:
            self.solves += 1
            return self.chain.solve(*args, **kwargs)

    st = sim["kb"].get(sim["kb"].list()[0].id).stereotype
    goal_p, goal_q = st.positions[-1], st.orientations[-1] / np.linalg.norm(st.orientations[-1])
    counting = Counting(sim["chain"])
    with MotionKB(tmp_path / "empty.sqlite") as empty:
        planner = MemoryPlanner(empty, counting, sim["checker"])  # type: ignore[arg-type]
        found = planner.plan(HOME, goal_p, goal_q, task="GRASP", frame="panda_hand")
    assert found.path is None and "no fallback planner" in found.how
    # One IK call: the goal configuration handed to the fallback. No goal postures (two
    # and then five more, 20 restarts each) for candidates that do not exist.
    assert counting.solves == 1


def test_a_free_straight_motion_to_the_first_candidates_end_is_taken(sim: dict[str, Any]) -> None:
    from robomem.sim.episode import HOME

    kb, checker, chain = sim["kb"], sim["checker"], sim["chain"]
    key = {"task": "GRASP", "frame": "panda_hand"}
    straight = MemoryPlanner(kb, chain, checker)
    followed = MemoryPlanner(kb, chain, checker, settings=PlannerSettings(direct=False))
    directs = 0
    for summary in kb.list():
        st = kb.get(summary.id).stereotype
        goal_p, goal_q = st.positions[-1], st.orientations[-1] / np.linalg.norm(st.orientations[-1])
        found = straight.plan(HOME, goal_p, goal_q, **key)
        other = followed.plan(HOME, goal_p, goal_q, **key)
        assert other.how != "direct"
        if found.how != "direct":
            continue
        directs += 1
        assert found.path is not None and len(found.path) == 2
        assert checker.path_free(found.path)  # the simulator's dense check
        p, _ = in_base(sim["world"], found.path[-1])
        assert np.linalg.norm(p - goal_p) < 1e-3
        if other.path is not None and np.allclose(other.path[-1], found.path[-1]):
            # The same ends: the straight motion is never longer than the one followed.
            assert (
                np.linalg.norm(found.path[1] - found.path[0])
                <= float(np.sum(np.linalg.norm(np.diff(other.path, axis=0), axis=1))) + 1e-9
            )
    assert directs >= 1  # on the open table some goals are a straight motion away
