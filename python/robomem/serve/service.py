"""What the routes of ``robomem serve`` share (:class:`_Service`): the config, the token
checker, the KB readers, the store's writer lock, the recall and plan threads, the jobs."""

from __future__ import annotations

import shutil
import sys
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from typing import Any

from fastapi import Request

from robomem.errors import RobomemError, UsageError
from robomem.serve.auth import TokenChecker
from robomem.serve.config import UPLOAD_PREFIX, ServeConfig
from robomem.serve.jobs import JobRunner
from robomem.serve.responses import _encode
from robomem.serve.schemas import PlanRequest, RecallRequest


def _recalled(kb: Any, request: RecallRequest) -> Any:
    """:func:`robomem.recall.recall` of what the request asks, from ``kb``."""
    from robomem.recall import recall

    return recall(
        kb,
        request.start,
        request.goal,
        task=request.task,
        frame=request.frame,
        reference=request.reference,
        robot=request.robot,
        eps_delta=request.eps_delta,
        limit=request.limit,
        rotate=request.rotate,
    )


def _recall_answer(found: Any, request: RecallRequest) -> dict[str, Any]:
    """The answer to a recall: ``robomem recall --json``'s, its paths numpy arrays."""
    from robomem.recall import recall_json

    return recall_json(
        found,
        request.task,
        request.frame,
        request.reference,
        request.robot,
        request.start,
        request.goal,
        request.eps_delta,
        request.rotate,
        arrays=True,
    )


class _Service:
    """What the routes share: the config, the token checker, the KB readers, the writer."""

    def __init__(self, config: ServeConfig) -> None:
        from robomem.io.store import write_episodes
        from robomem.kb import MotionKB

        # Absolute paths: messages name them so, and scrub() takes them out.
        config = replace(
            config, kb=config.kb.absolute(), store=config.store.absolute(),
            tokens=config.tokens.absolute(),
        )  # fmt: skip
        self.config = config
        self.tokens = TokenChecker(config.tokens)
        with MotionKB(config.kb):  # created, or upgraded to the current schema, once
            pass
        write_episodes(config.store, [])  # a store (its manifest), before any upload folder
        for left in config.store.glob(UPLOAD_PREFIX + "*"):  # of a server killed mid-upload
            if left.is_dir() and not left.is_symlink():
                shutil.rmtree(left, ignore_errors=True)
        self.store_lock = threading.Lock()
        self._local = threading.local()
        # Recalls run on a pool of their own, of few threads: each holds a read-only KB
        # with its cached index, reloaded when a learn commits (the GIL lets no more
        # than one of them compute at a time; a second overlaps SQLite's reads).
        self.recalling = ThreadPoolExecutor(
            config.recall_threads, thread_name_prefix="robomem-recall"
        )
        self.jobs = JobRunner(config.kb, config.store)
        self.planning: ThreadPoolExecutor | None = None
        self._plan_tools: dict[str, Any] = {}
        if config.plans:
            self.planning = ThreadPoolExecutor(1, thread_name_prefix="robomem-plan")
            self.planning.submit(self._prepare_planning).result()

    def reader(self) -> Any:
        """This thread's read-only MotionKB."""
        from robomem.kb import MotionKB

        kb = getattr(self._local, "kb", None)
        if kb is None:
            kb = self._local.kb = MotionKB(self.config.kb, readonly=True)
        return kb

    def recall(self, request: RecallRequest) -> bytes:
        """A recall's JSON answer; runs on one of the :attr:`recalling` threads."""
        return _encode(_recall_answer(_recalled(self.reader(), request), request))

    def scrub(self, text: str) -> str:
        """A message without the server's own paths."""
        c = self.config
        for path, shown in ((c.kb, c.kb.name), (c.store, "the episode store")):
            text = text.replace(str(path), shown)
        return text

    def _prepare_planning(self) -> None:
        from robomem.kb import MotionKB
        from robomem.plan.robot import PlanningRobot

        c = self.config
        assert c.urdf and c.base_link and c.tip_link and c.scene
        from robomem.plan.timing import JointLimits

        timing = True
        try:  # a robot without the limits that time a path still plans
            JointLimits.from_urdf(c.urdf, c.base_link, c.tip_link)
        except RobomemError as exc:
            print(f"robomem serve: plans are not timed: {exc}", file=sys.stderr)
            timing = False
        arm = PlanningRobot.from_urdf(c.urdf, c.base_link, c.tip_link, c.scene, timing=timing)
        self._plan_tools = {"arm": arm, "kb": MotionKB(c.kb, readonly=True)}

    def plan(self, request: PlanRequest) -> dict[str, Any]:
        """Runs on the planning thread."""
        from robomem.plan.robot import plan_record

        c, tools = self.config, self._plan_tools
        arm = tools["arm"]
        assert c.tip_link is not None and c.base_link is not None
        if request.frame is not None and request.frame != c.tip_link:
            raise UsageError(f"frame {request.frame!r}: this server plans for {c.tip_link!r}")
        arm.check_start(request.start_joints)
        planner = arm.planner(tools["kb"], fallback=request.fallback, time_limit=c.plan_time_limit)
        found = planner.plan(
            request.start_joints,
            request.goal[:3],
            request.goal[3:],
            task=request.task,
            frame=c.tip_link,
            reference=c.base_link,
        )
        return plan_record(found, arm.joint_names, None)

    def close(self) -> None:
        self.jobs.stop(timeout=0)
        self.recalling.shutdown(wait=False, cancel_futures=True)
        if self.planning is not None:
            self.planning.shutdown(wait=False, cancel_futures=True)


def _service(request: Request) -> _Service:
    service: _Service = request.app.state.service
    return service
