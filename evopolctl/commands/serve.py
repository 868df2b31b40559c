"""`serve`: the live, read-only dashboard over the store in a browser (docs/dashboard.md)."""

from __future__ import annotations

import ipaddress
import secrets
import socket
from pathlib import Path
from typing import Annotated

import typer

from evopolctl.commands.common import DbOpt, err, store_at
from evopolctl.errors import BadInput
from evopolctl.extras import import_extra

#: What the ``serve`` extra installs: the modules the dashboard imports.
MODULES = ("starlette", "uvicorn", "jinja2", "plotly")


def serve(
    db: DbOpt = None,
    host: Annotated[str, typer.Option("--host", help="Address to listen on; another than loopback needs a "
                                      "token (one is made and printed when --token is not given).")] = "127.0.0.1",
    port: Annotated[int, typer.Option("--port", min=0, max=65535, help="TCP port (0: any free one).")] = 8080,
    token: Annotated[str | None, typer.Option("--token", envvar="EVOPOL_SERVE_TOKEN",
                                              help="Refuse every request that does not carry this token "
                                                   "(?token=... once, or Authorization: Bearer ...).")] = None,
    reports: Annotated[Path, typer.Option("--reports", help="The folder `evopolctl report` draws into: a run's "
                                          "page shows the figures of reports/RUN.")] = Path("reports"),
) -> None:
    """Serve a live, read-only dashboard of the store in a browser: runs, rollouts as they are learned, compare, studies (docs/dashboard.md)."""
    for module in MODULES:
        import_extra("serve", "evopolctl serve", module)
    import uvicorn

    from evopolctl.serve.app import create_app

    if token is None and not _loopback(host):
        token = secrets.token_urlsafe(24)
        err.print(f"--host {host} is reachable from other machines: every request needs this token (shown once): {token}")
    sock = _bound(host, port)
    with store_at(db) as store:
        app = create_app(store, token=token, reports=reports)
        shown = f"[{host}]" if ":" in host else host
        url = f"http://{shown}:{sock.getsockname()[1]}/"
        err.print(f"serving {store.location} at {url}{'?token=...' if token else ''} (read-only; Ctrl-C stops)")
        # No access log: a request line would carry the token of a ?token= link.
        server = uvicorn.Server(uvicorn.Config(app, log_level="warning", access_log=False))
        server.run(sockets=[sock])


def _loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _bound(host: str, port: int) -> socket.socket:
    """A listening socket on ``host``:``port``, or BadInput saying why not (before the store is opened)."""
    try:
        family = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0][0]
        sock = socket.socket(family, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((host, port))
    except OSError as exc:
        raise BadInput(f"--host {host} --port {port}: cannot listen there ({exc.strerror or exc})") from None
    sock.listen(128)
    return sock


def register(app: typer.Typer) -> None:
    app.command()(serve)
