"""Episodes and the outcomes their ``meta`` records; the one group to analyse.

:func:`episode_id` and :func:`episode_outcome` read an episode's id and outcome (the
rule in ``docs/outcomes.md``, "Outcome groups"); :func:`collect_episodes` chooses the
one group of (task kind, frame, reference) of an episode store or of trajectories and
gives its :class:`Episode` values with their outcomes, in an :class:`EpisodeGroup`.
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from robomem.errors import UsageError
from robomem.model import Task, Trajectory


def episode_id(trajectory: Trajectory, index: int) -> str:
    """``meta["task_id"]`` when it is a non-empty string, else ``"#<index>"``."""
    value = trajectory.meta.get("task_id")
    return value if isinstance(value, str) and value else f"#{index}"


def _strings(value: Any) -> tuple[str, ...] | None:
    if isinstance(value, list | tuple) and all(isinstance(v, str) for v in value):
        return tuple(dict.fromkeys(value))
    return None


def episode_outcome(
    trajectory: Trajectory,
) -> tuple[bool, tuple[str, ...], tuple[str, ...]] | None:
    """The outcome an episode's ``meta`` records, as ``docs/outcomes.md`` reads it.

    Returns
    -------
    (succeeded, failures, escaped) or None
        None when the meta records no outcome. ``escaped`` is empty for a success.
    """
    meta = trajectory.meta
    raw = meta.get("outcome")
    inner: Mapping[str, Any] = raw if isinstance(raw, Mapping) else {}
    if raw == "succeeded" or raw is True:
        succeeded = True
    elif raw == "failed" or raw is False:
        succeeded = False
    elif isinstance(inner.get("succeeded"), bool):
        succeeded = bool(inner["succeeded"])
    else:
        return None
    failures = _strings(meta.get("failures", inner.get("failures", ()))) or ()
    escaped_raw = meta.get("escaped", inner.get("escaped"))
    escaped = _strings(escaped_raw)
    if succeeded:
        return True, failures, ()
    if escaped is None:  # a store from before "escaped": an upper bound
        escaped = failures
    return False, tuple(dict.fromkeys((*failures, *escaped))), escaped


def _no_outcome(item: Task | Trajectory) -> str:
    """Why an item without a known outcome is left out."""
    if isinstance(item, Task) or item.meta.get("outcome") == "unknown":
        return "outcome unknown"
    return "no outcome in meta"


def _select(
    episodes: str | os.PathLike[str] | Iterable[Trajectory],
    task: str | None,
    frame: str | None,
    reference: str | None,
) -> tuple[tuple[str, str, str], list[Trajectory], Counter[str]]:
    """The one group of (kind, frame, reference) to analyse, and what was left out."""
    from robomem.learn import group_episodes

    groups, left_out = group_episodes(episodes, task=task, frame=frame, reference=reference)
    ignored: Counter[str] = Counter(left_out)
    if not groups:
        wanted = ", ".join(
            f"{name} {value!r}"
            for name, value in (("task", task), ("frame", frame), ("reference", reference))
            if value is not None
        )
        raise UsageError("no episodes" + (f" of {wanted}" if wanted else ""))
    if len(groups) > 1:
        found = "; ".join(
            f"task {k!r}, frame {f!r}, reference {r!r} ({len(v)} episodes)"
            for (k, f, r), v in sorted(groups.items())
        )
        raise UsageError(
            f"the episodes are of {len(groups)} groups ({found}): choose one with task=, "
            "frame= and reference="
        )
    ((key, members),) = groups.items()
    return key, members, ignored


@dataclass(frozen=True)
class Episode:
    """One episode with its outcome, as :func:`collect_episodes` reads it.

    Attributes
    ----------
    id : str
        :func:`episode_id` (``"#<index>"`` counts within the group).
    trajectory : Trajectory
    succeeded : bool
    failures, escaped : tuple of str
        As :func:`episode_outcome` reads them.
    """

    id: str
    trajectory: Trajectory
    succeeded: bool
    failures: tuple[str, ...]
    escaped: tuple[str, ...]


@dataclass(frozen=True)
class EpisodeGroup:
    """The episodes of one (task kind, frame, reference) that record an outcome.

    Attributes
    ----------
    task, frame, reference : str
    episodes : tuple of Episode
        In input order.
    ignored : mapping of str to int
        Episodes left out, by reason.
    """

    task: str
    frame: str
    reference: str
    episodes: tuple[Episode, ...]
    ignored: Mapping[str, int]


def collect_episodes(
    episodes: str | os.PathLike[str] | Iterable[Trajectory],
    *,
    task: str | None = None,
    frame: str | None = None,
    reference: str | None = None,
) -> EpisodeGroup:
    """The episodes of one group, with their outcomes and unique ids.

    Parameters
    ----------
    episodes : path-like or iterable of Trajectory
        An episode store folder, or trajectories; after the filters they must be of
        one (task kind, frame, reference).
    task, frame, reference : str, optional
        Filters.

    Returns
    -------
    EpisodeGroup
        Episodes without an outcome, or of other kinds and frames, are counted in
        ``ignored``.

    Raises
    ------
    UsageError
        No episodes, several groups (named with their sizes), an id seen twice, or
        no episode with an outcome.
    """
    (kind, fr, ref), members, ignored = _select(episodes, task, frame, reference)
    out: list[Episode] = []
    seen: set[str] = set()
    for i, traj in enumerate(members):
        verdict = episode_outcome(traj)
        if verdict is None:
            ignored[_no_outcome(traj)] += 1
            continue
        ident = episode_id(traj, i)
        if ident in seen:
            raise UsageError(
                f"episode id {ident!r} appears twice (was the same log ingested twice?)"
            )
        seen.add(ident)
        out.append(Episode(ident, traj, *verdict))
    if not out:
        left = "; ".join(f"{n} {why}" for why, n in sorted(ignored.items()))
        raise UsageError(
            f"no episode of {kind!r} records an outcome (meta['outcome'])"
            + (f" ({left})" if left else "")
            + ": motion_clusters() clusters them by shape alone"
        )
    return EpisodeGroup(kind, fr, ref, tuple(out), dict(ignored))
