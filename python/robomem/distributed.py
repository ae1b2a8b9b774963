"""robomem on a Dask distributed cluster: a client (:func:`connect`), robomem's errors
sent back as themselves (:func:`on_worker`), and the ε-graph and the DTW matrix computed
on the workers (:func:`dtw_neighbors`, :func:`cdist_dtw`: :mod:`robomem.shapes.distributed`,
where their method is described)::

    from distributed import Client
    from robomem.distributed import dtw_neighbors

    with Client("tcp://scheduler:8786") as client:      # or Client(LocalCluster(...))
        graph = dtw_neighbors(series, 0.2, client=client)

The ``dask`` extra installs Dask (``pip install 'robomem[dask]'``); it is imported only
by :func:`connect`.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any, TypeVar

from robomem.errors import RobomemError, UsageError
from robomem.shapes.distributed import BLOCKS_PER_THREAD as BLOCKS_PER_THREAD
from robomem.shapes.distributed import cdist_dtw, dtw_neighbors, row_blocks

if TYPE_CHECKING:
    from distributed import Client

T = TypeVar("T")

__all__ = ["cdist_dtw", "connect", "dtw_neighbors", "on_worker", "row_blocks"]


def on_worker(task: Callable[..., T], *args: Any) -> T:
    """``task(*args)``, as a Dask task: a robomem error it raises reaches the client as
    itself (the same class and message) without the exceptions it was raised from,
    which Dask may not be able to send (an lxml parser's error log cannot be pickled,
    and Dask would then send a bare ``Exception``)."""
    try:
        return task(*args)
    except RobomemError as exc:
        caught = exc
    detached = copy.copy(caught)  # made outside the handler: no __context__ either
    detached.__cause__ = None
    detached.__traceback__ = None
    raise detached


@contextmanager
def connect(*, scheduler: str | None = None, workers: int | None = None) -> Iterator[Client]:
    """A Dask client: of the cluster whose scheduler is at ``scheduler``
    (``"tcp://host:8786"``), or of a local cluster of ``workers`` processes (one thread
    each, on loopback, its HTTP server on a free port), closed (with the local cluster) on leaving.

    Raises
    ------
    UsageError
        Neither or both given, ``workers`` not a positive integer, or Dask not installed
        (the ``dask`` extra).
    """
    if (scheduler is None) == (workers is None):
        raise UsageError("give either a scheduler address or a number of workers")
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise UsageError(f"workers must be an integer >= 1, not {workers!r}")
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:
        raise UsageError(
            f"running on Dask needs the dask extra: pip install 'robomem[dask]' ({exc})"
        ) from exc
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="10s")  # type: ignore[no-untyped-call]
        except (OSError, TimeoutError) as exc:
            raise UsageError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from exc
        with client:
            yield client
        return
    with (
        LocalCluster(  # type: ignore[no-untyped-call]
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address="127.0.0.1:0",  # its HTTP server: loopback, any free port
        ) as cluster,
        Client(cluster) as client,  # type: ignore[no-untyped-call]
    ):
        yield client
