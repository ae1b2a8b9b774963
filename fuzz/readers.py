"""Coverage-guided fuzz targets (atheris) for robomem's readers of user files.

Each target takes the fuzzer's bytes as the content of a file a user hands robomem and
reads it as robomem would. A finding is a crash, a hang (``-timeout``), memory beyond
``-rss_limit_mb``, or an exception that is not one of robomem's own errors
(:class:`robomem.errors.RobomemError`): that is what a user would meet as a traceback.

Run one (``make fuzz`` runs them all)::

    python fuzz/readers.py owl CORPUS_DIR -max_total_time=600

The targets: ``owl`` (the task-log reader and the sightings reader), ``tfjson``, ``ts``
and ``libras`` (the datasets' readers), ``bag`` (the bag readers' wrapper, on a ROS 1
bag, an MCAP file and a ROS 2 sqlite file), ``kb_json`` (``MotionKB.import_json``),
``store`` (the episode store's reader, on a part file) and ``scene`` (the memory
planner's scene file, JSON or YAML).
"""

from __future__ import annotations

import sys
from pathlib import Path

import atheris

sys.path.insert(0, str(Path(__file__).resolve().parent))
with atheris.instrument_imports(include=["robomem", "targets"]):
    from targets import TARGETS


def main() -> None:
    if len(sys.argv) < 2 or sys.argv[1] not in TARGETS:
        raise SystemExit(f"usage: readers.py {{{','.join(TARGETS)}}} [libFuzzer options]")
    target = TARGETS[sys.argv[1]]
    atheris.Setup([sys.argv[0], *sys.argv[2:]], target)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
