"""``robomem serve`` (the motion memory over HTTP) and ``robomem serve token``."""

from __future__ import annotations

import json
import math
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from robomem.cli._common import _err, _print_columns, _run, app
from robomem.errors import UsageError

# --- serve ---------------------------------------------------------------------------------

serve_app = typer.Typer(
    help="Serve the motion memory over HTTP (JSON, bearer tokens), and manage its tokens.",
    invoke_without_command=True,
    no_args_is_help=False,
    rich_markup_mode=None,
)
token_app = typer.Typer(help="The tokens of the service (hashed in the token file).")
serve_app.add_typer(token_app, name="token")
app.add_typer(serve_app, name="serve")


class ScopeChoice(StrEnum):
    """What a token may do: admin ⊇ write ⊇ read."""

    read = "read"
    write = "write"
    admin = "admin"


def _is_loopback(host: str) -> bool:
    """Whether ``host`` is a loopback address (127.0.0.0/8, ::1) or ``localhost``."""
    import ipaddress

    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:  # a host name: it may resolve to anything
        return False


@serve_app.callback()
def serve_command(
    ctx: typer.Context,
    kb: Annotated[
        Path | None, typer.Option("--kb", help="The motion KB (SQLite file; created).")
    ] = None,
    store: Annotated[
        Path | None, typer.Option(help="The episode store folder uploads go into (created).")
    ] = None,
    tokens: Annotated[
        Path | None, typer.Option(help="The token file (robomem serve token add makes it).")
    ] = None,
    host: Annotated[
        str, typer.Option(help="The address to listen on; loopback unless told otherwise.")
    ] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="The port.", min=0, max=65535)] = 8765,
    urdf: Annotated[Path | None, typer.Option(help="The robot POST /v1/plan plans for.")] = None,
    base_link: Annotated[str | None, typer.Option(help="With --urdf: the chain's base.")] = None,
    tip_link: Annotated[str | None, typer.Option(help="With --urdf: the chain's tip.")] = None,
    scene: Annotated[Path | None, typer.Option(help="With --urdf: the obstacles.")] = None,
    max_body_mb: Annotated[
        float, typer.Option(help="The largest request body, MiB (413 beyond).", min=0)
    ] = 64.0,
    max_unpacked_mb: Annotated[
        float, typer.Option(help="The most a gzip upload may unpack to, MiB.", min=0)
    ] = 1024.0,
    timeout: Annotated[
        float, typer.Option(help="Seconds a request may take (503 beyond).", min=0.001)
    ] = 30.0,
    plan_time_limit: Annotated[
        float, typer.Option(help="Seconds the fallback planner may take in a plan.", min=0)
    ] = 5.0,
    cors_origin: Annotated[
        list[str] | None,
        typer.Option(help="An origin browsers may call from (repeatable); CORS is off without."),
    ] = None,
) -> None:
    """Serve the motion KB and the episode store over HTTP until stopped (SIGTERM or
    Ctrl-C finish the requests in flight).

    Every request needs a bearer token (robomem serve token add). It listens on
    127.0.0.1 unless --host says otherwise; put TLS in front (a reverse proxy) when it
    listens on a network.
    """
    if ctx.invoked_subcommand is not None:
        return

    def body() -> None:
        missing = [
            n for n, v in (("--kb", kb), ("--store", store), ("--tokens", tokens)) if v is None
        ]
        if missing:
            raise UsageError(f"robomem serve needs {', '.join(missing)}")
        robot = (urdf, base_link, tip_link, scene)
        if any(v is not None for v in robot) and not all(v is not None for v in robot):
            raise UsageError("plans need all of --urdf, --base-link, --tip-link and --scene")
        assert kb is not None and store is not None and tokens is not None
        try:
            import uvicorn

            from robomem.serve import ServeConfig, create_app
        except ImportError as exc:
            raise UsageError(
                f"robomem serve needs the serve extra: pip install 'robomem[serve]' ({exc})"
            ) from None
        config = ServeConfig(
            kb=kb,
            store=store,
            tokens=tokens,
            max_body_bytes=int(max_body_mb * 2**20),
            max_unpacked_bytes=int(max_unpacked_mb * 2**20),
            timeout=timeout,
            urdf=urdf,
            base_link=base_link,
            tip_link=tip_link,
            scene=scene,
            plan_time_limit=plan_time_limit,
            cors_origins=tuple(cors_origin or ()),
        )
        service = create_app(config)
        if not _is_loopback(host):
            _err.print(
                f"warning: listening on {host}, not loopback: tokens and data cross the network "
                "in the clear unless TLS is in front (a reverse proxy; README, Serving a fleet)",
                markup=False,
                highlight=False,
            )
        uvicorn.run(
            service,
            host=host,
            port=port,
            log_level="warning",
            access_log=False,  # not logged at "warning" anyway: nor formatted
            timeout_graceful_shutdown=max(1, math.ceil(timeout)),
        )

    _run(body)


@token_app.command("add")
def token_add(
    name: Annotated[str, typer.Argument(help="Who the token is for, e.g. robot-7.")],
    scope: Annotated[list[ScopeChoice], typer.Option(help="read, write or admin (repeatable).")],
    tokens: Annotated[Path, typer.Option(help="The token file (created).")],
) -> None:
    """Make a token: printed once on stdout, only its hash kept."""

    def body() -> None:
        from robomem.serve.auth import add_token

        print(add_token(tokens, name, [s.value for s in scope]))

    _run(body)


@token_app.command("list")
def token_list(
    tokens: Annotated[Path, typer.Option(help="The token file.")],
    as_json: Annotated[bool, typer.Option("--json", help="One JSON object a line.")] = False,
) -> None:
    """The tokens: name, id, scopes, created (never a secret)."""

    def body() -> None:
        from robomem.serve.auth import list_tokens

        found = list_tokens(tokens)
        if as_json:
            for item in found:
                print(json.dumps(item))
            return
        _print_columns(
            ["name", "id", "scopes", "created"],
            [[t["name"], t["id"], ",".join(t["scopes"]), t["created"]] for t in found],
        )

    _run(body)


@token_app.command("remove")
def token_remove(
    name: Annotated[str, typer.Argument(help="The token's name.")],
    tokens: Annotated[Path, typer.Option(help="The token file.")],
) -> None:
    """Remove a token; a server stops taking it within a second."""

    def body() -> None:
        from robomem.serve.auth import remove_token

        remove_token(tokens, name)
        _err.print(f"removed the token {name} from {tokens}", markup=False, highlight=False)

    _run(body)
