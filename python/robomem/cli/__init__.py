"""The ``robomem`` command.

Every command is a thin layer over the Python API: what it prints, the API returns.
Errors a user can cause end the command with a one-line message and exit status 1,
never a traceback; progress bars go to stderr, results to stdout.

The commands live in one module a group (``logs``: tasks, trajectory, info; ``ingest``:
ingest, simulate; ``learn``: learn, recall; ``plan``; ``report``; ``analysis``: outcomes,
predict, where; ``serve``; ``ros``), each registering with the ``app`` of ``_common``,
which holds what several of them share.
"""

from __future__ import annotations

# A command imports what it needs in its body: numpy, scipy, pyarrow and the readers
# take over a second to import, which --help and --version should not wait for.
# The command modules register their commands with ``app`` as they are imported, in the
# order ``robomem --help`` lists them.
# isort: off
from robomem.cli import logs  # noqa: F401
from robomem.cli import ingest  # noqa: F401
from robomem.cli import learn  # noqa: F401
from robomem.cli import plan  # noqa: F401
from robomem.cli import report  # noqa: F401
from robomem.cli import analysis  # noqa: F401
from robomem.cli import serve  # noqa: F401
from robomem.cli import ros  # noqa: F401

# isort: on
# _number_parser and _DEFAULT_METHOD: importable here as before the commands were split.
from robomem.cli._common import _number_parser as _number_parser
from robomem.cli._common import app
from robomem.cli.learn import _DEFAULT_METHOD as _DEFAULT_METHOD

# Experiment discovery is the library's (robomem.io.experiments); kept importable here.
from robomem.io.experiments import Experiment, find_experiments

__all__ = ["Experiment", "app", "find_experiments", "main"]


def main() -> None:
    """Entry point of the ``robomem`` script."""
    app()
