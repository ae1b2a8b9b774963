"""What ``robomem serve`` serves, and its limits (:class:`ServeConfig`), and the name the
server gives its upload folders in the store."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

UPLOAD_PREFIX = ".upload-"
"""Upload folders inside the store are named ``.upload-<uuid hex>`` by the server."""


@dataclass(frozen=True)
class ServeConfig:
    """What ``robomem serve`` serves, and its limits.

    Attributes
    ----------
    kb, store, tokens : Path
        The motion KB (created when missing), the episode store folder (created when
        missing) and the token file (``robomem serve token add`` makes it).
    max_body_bytes : int
        The largest request body; more is a 413.
    max_unpacked_bytes : int
        The most a gzip upload may unpack to; more is a 413.
    timeout : float
        Seconds a request may take; longer is a 503.
    urdf, base_link, tip_link, scene : optional
        The robot and the obstacles ``POST /v1/plan`` plans for (all four, or none:
        then plan answers 409).
    plan_time_limit : float
        Seconds the fallback planner (RRTConnect) may take in a plan.
    cors_origins : tuple of str
        Origins a browser may call from (CORS); none by default.
    recall_threads : int
        Threads answering recalls, each with a read-only KB of its own.
    """

    kb: Path
    store: Path
    tokens: Path
    max_body_bytes: int = 64 * 2**20
    max_unpacked_bytes: int = 1024 * 2**20
    timeout: float = 30.0
    urdf: Path | None = None
    base_link: str | None = None
    tip_link: str | None = None
    scene: Path | None = None
    plan_time_limit: float = 5.0
    cors_origins: tuple[str, ...] = ()
    recall_threads: int = 2

    @property
    def plans(self) -> bool:
        """Whether a robot and scene were given."""
        return self.urdf is not None
