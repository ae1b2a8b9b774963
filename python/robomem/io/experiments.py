"""Experiment discovery: the paths a user names, grouped into runs to ingest.

An *experiment* is one run of a robot: its task logs (KnowRob/CRAM OWL) and the motion
logs recorded with them (``tf.json`` as CRAM wrote it, ROS 1 and ROS 2 bags).
:func:`find_experiments` is how ``robomem ingest`` and :func:`robomem.ingest.ingest`
read their sources.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from robomem.errors import SourceNotFoundError, UsageError

__all__ = ["LOOSE", "Experiment", "find_experiments", "is_motion_name"]

LOOSE = "(files)"
"""The name of the experiment made of the files named directly."""

_BAG_SUFFIXES = (".bag", ".mcap", ".db3")
_TFJSON_SUFFIXES = (".json", ".json.gz", ".jsonl", ".jsonl.gz")


def is_motion_name(name: str) -> bool:
    """Whether a file of this name in an experiment folder is read as a motion log:
    ``*.bag``, ``*.mcap``, ``*.db3``, and ``tf*.json``, ``tf*.jsonl`` (gzipped or not).

    >>> [is_motion_name(n) for n in ("tf.json.gz", "run.bag", "truth.json", "tf.txt")]
    [True, True, False, False]
    """
    return name.endswith(_BAG_SUFFIXES) or (
        name.startswith("tf") and name.endswith(_TFJSON_SUFFIXES)
    )


@dataclass
class Experiment:
    """One run: its task logs and its motion logs.

    Attributes
    ----------
    name : str
        The folder as given, or :data:`LOOSE` for files named directly.
    task_logs, motion_logs : list of Path
        As given (relative paths stay relative), in name order within a folder.
    """

    name: str
    task_logs: list[Path] = field(default_factory=list)
    motion_logs: list[Path] = field(default_factory=list)


def _is_xml(path: Path) -> bool:
    with path.open("rb") as f:
        return f.read(256).lstrip().startswith(b"<")


def _inside_bag_folder(path: Path) -> bool:
    return (path.parent / "metadata.yaml").exists()


def find_experiments(paths: Sequence[Path]) -> list[Experiment]:
    """Group the paths a user named into experiments.

    A folder is one experiment: its ``*.owl`` task logs, and its motion logs
    (``tf*.json`` and ``tf*.json.gz`` as CRAM wrote them, ``*.bag``, ``*.mcap``,
    ``*.db3``, and ROS 2 bag folders, i.e. those holding ``metadata.yaml``); other files
    are not read. A folder that is itself a ROS 2 bag is a motion log.
    Files named directly together form one more experiment, each told apart by its
    content (XML is a task log, anything else must be a motion log).

    Raises
    ------
    SourceNotFoundError
        A path does not exist.
    UsageError
        A folder holds no motion log, or task logs were named without a motion log.
    FormatError
        A file named directly is neither XML nor a motion log robomem reads.
    """
    experiments: list[Experiment] = []
    loose = Experiment(name=LOOSE)
    for path in paths:
        if not path.exists():
            raise SourceNotFoundError("no such file or folder", source=str(path))
        if path.is_dir() and not (path / "metadata.yaml").exists():
            exp = Experiment(name=str(path))
            for child in sorted(path.iterdir()):
                if child.is_dir():
                    if (child / "metadata.yaml").exists():
                        exp.motion_logs.append(child)
                elif child.suffix == ".owl":
                    exp.task_logs.append(child)
                elif is_motion_name(child.name) and not _inside_bag_folder(child):
                    exp.motion_logs.append(child)
            if not exp.motion_logs:
                raise UsageError(f"{path}: no motion log (tf.json, .bag, .mcap, ROS 2 bag) in it")
            experiments.append(exp)
        elif path.is_file() and _is_xml(path):
            loose.task_logs.append(path)
        else:
            from robomem.io.motion import detect_motion_kind

            detect_motion_kind(path)
            loose.motion_logs.append(path)
    if loose.task_logs or loose.motion_logs:
        if not loose.motion_logs:
            raise UsageError("task logs were given without a motion log to go with them")
        experiments.append(loose)
    return experiments
