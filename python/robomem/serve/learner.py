"""One learn job of ``robomem serve``, in a process of its own.

The server's job runner starts ``python -m robomem.serve.learner`` for each learn and
writes one JSON object to its standard input::

    {"kb": "/abs/motions.sqlite", "store": "/abs/episodes", "params": {...}}

(``params``: :func:`robomem.learn.learn`'s keyword arguments). It answers with JSON lines
on its standard output: ``{"stored": id}`` as each motion is committed, then one
``{"result": …}`` (:func:`robomem.serve.jobs.learn_result`) or ``{"error": "…"}``.

Why a process: clustering and averaging hold the GIL for seconds, and in the server's
own process they would hold up every recall. Here the learn runs at a lower priority
(``nice`` + :data:`NICE`), so that on a busy machine the answers come first, and it
ends when the server does (Linux: the parent's death signals it; elsewhere it checks
its parent at each motion stored). Each motion is committed on its own, so a learn cut
short keeps every motion it stored.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sys
from pathlib import Path
from typing import Any

NICE = 10
"""How much lower the learn's priority is than the server's."""


def _end_with_parent() -> None:
    """Ask Linux to SIGTERM this process when its parent dies (no-op elsewhere)."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    pr_set_pdeathsig = 1
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(pr_set_pdeathsig, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):  # pragma: no cover - no prctl: the check below
        pass


_ANSWERS = sys.stdout
"""Where the JSON lines go; whatever else prints goes to stderr (see :func:`main`)."""


def _say(value: dict[str, Any]) -> None:
    _ANSWERS.write(json.dumps(value, allow_nan=False) + "\n")
    _ANSWERS.flush()


def run(request: dict[str, Any], parent: int) -> dict[str, Any]:
    """Learn as ``request`` says; return what the server's job reports."""
    from robomem.errors import UsageError
    from robomem.kb import MotionKB
    from robomem.learn import learn
    from robomem.serve.jobs import learn_result

    def stored(motion: Any, *_: Any) -> None:
        if os.getppid() != parent:  # the server is gone: stop after this commit
            raise SystemExit(3)
        _say({"stored": motion.id})

    with MotionKB(Path(request["kb"])) as kb:
        report = learn(Path(request["store"]), kb, on_stored=stored, **request["params"])
        total = len(kb)
    if not report.groups:
        left = ", ".join(f"{n} {why}" for why, n in sorted(report.ignored.items()))
        raise UsageError(
            "the episode store has no episode to learn from"
            + (f" (left out: {left})" if left else "")
        )
    return learn_result(report, total)


def main() -> int:
    """Read the request, learn, say the result; 0 unless the request was unreadable."""
    from robomem.errors import RobomemError

    parent = os.getppid()
    sys.stdout = sys.stderr  # a print in the library cannot garble the answers
    _end_with_parent()
    with contextlib.suppress(OSError):  # not allowed: run at the server's priority
        os.nice(NICE)
    try:
        request = json.loads(sys.stdin.read())
        if not isinstance(request, dict) or set(request) != {"kb", "store", "params"}:
            raise ValueError("expected an object of kb, store and params")
    except ValueError as exc:
        print(f"robomem.serve.learner: unreadable request: {exc}", file=sys.stderr)
        return 2
    try:
        _say({"result": run(request, parent)})
    except RobomemError as exc:
        _say({"error": str(exc)})
    except Exception as exc:  # a bug: the job says so, the server goes on
        _say({"error": f"internal error: {type(exc).__name__}: {exc}"})
    return 0


if __name__ == "__main__":
    sys.exit(main())
