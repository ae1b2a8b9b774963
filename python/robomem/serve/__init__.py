"""``robomem serve``: the motion memory as an HTTP JSON service for a fleet.

:func:`create_app` builds the FastAPI application from a :class:`ServeConfig`; the
endpoints, scopes and limits are in ``README.md`` ("Serving a fleet") and the served
``/openapi.json``. The web stack (FastAPI, Starlette) is imported only when one of
these names is first used, so that ``robomem.serve.auth`` (the token file) and the rest
of robomem never import it.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

__all__ = ["ServeConfig", "create_app"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        value = getattr(import_module("robomem.serve.app"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'robomem.serve' has no attribute {name!r}")
