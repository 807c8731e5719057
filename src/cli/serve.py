"""``curveflow serve [GRAPH.json]``: the canvas in a browser, on a local web server.

Binds 127.0.0.1 unless told otherwise and prints the URL with a fresh access token, as
Jupyter does. ``--root`` is the only folder the app reads or writes; by default GRAPH's
folder (the shipped graphs write into ``out/`` beside themselves), else the working
directory.
"""

from __future__ import annotations

import argparse
import os
import socket
import sys
import threading
import webbrowser
from pathlib import Path

from curveflow.cli.common import add_cache_dir, cache_dir
from curveflow.graph.errors import UserError

NAME = "serve"
HELP = "edit and run graphs in the browser (needs curveflow[serve])"


def add_arguments(s: argparse.ArgumentParser) -> None:
    s.add_argument("graph", nargs="?", help="graph file to open (created on first save "
                                            "when it does not exist)")
    s.add_argument("--root", help="the only folder the app may read or write (default: "
                                  "GRAPH's folder, else the working directory)")
    s.add_argument("--host", default="127.0.0.1",
                   help="address to bind (default 127.0.0.1: this machine only)")
    s.add_argument("--port", type=int, default=8765, help="port (default 8765; 0: any free)")
    add_cache_dir(s)
    s.add_argument("--open", action="store_true", help="open the page in a browser")
    s.add_argument("--allow-origin", action="append", default=[], metavar="URL",
                   help="also accept browser requests from this origin (a dev server)")


def default_root(graph: str | None) -> Path:
    return Path(graph).resolve().parent if graph else Path.cwd().resolve()


def _bind(host: str, port: int) -> socket.socket:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    # IPPROTO_TCP named explicitly: asyncio turns Nagle off (TCP_NODELAY) only on sockets
    # whose proto says TCP; with proto 0 every keep-alive answer waits ~40 ms for an ACK
    sock = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise UserError(f"cannot listen on {host}:{port}: {exc.strerror} (pass another "
                        f"--port, or --port 0 for any free one)") from exc
    sock.listen(128)
    sock.set_inheritable(True)
    return sock


def run(args: argparse.Namespace) -> int:
    try:
        import uvicorn

        from curveflow.serve.app import create_app
    except ImportError as exc:
        raise UserError(f'curveflow serve needs the serve extra ({exc.name} is missing): '
                        f'pip install "curveflow[serve]"') from exc
    if not 0 <= args.port <= 65535:
        raise UserError(f"--port must be between 0 and 65535 (got {args.port})")
    root = Path(args.root).resolve() if args.root else default_root(args.graph)
    if not root.is_dir():
        raise UserError(f"--root {root}: not a folder")
    if args.graph and root not in Path(args.graph).resolve().parents:
        raise UserError(f"{args.graph} lies outside --root {root}")
    sock = _bind(args.host, args.port)
    port = sock.getsockname()[1]
    app = create_app(root=root, graph=args.graph, cache_dir=cache_dir(args), port=port,
                     host=args.host, allowed_origins=args.allow_origin)
    token = app.state.ctx.token
    shown = f"[{args.host}]" if ":" in args.host else args.host
    url = f"http://{shown}:{port}/?token={token}"
    local = args.host in ("127.0.0.1", "localhost", "::1")
    print(f"curveflow serve: {args.graph or 'a new graph'}, folder {root}")
    print("listening on " + (f"{args.host} only: other machines cannot connect"
                             if local else f"{args.host}: REACHABLE FROM OTHER MACHINES; "
                                           "the token is the only protection"))
    snap = app.state.ctx.session.snapshot
    for p in snap.checked.problems:
        print(f"  warning: {p}", file=sys.stderr)
    print(f"open {url}", flush=True)
    if args.open:
        threading.Timer(0.5, webbrowser.open, args=(url,)).start()
    config = uvicorn.Config(app, log_level=os.environ.get("CURVEFLOW_LOG", "warning"),
                            access_log=False, lifespan="on", timeout_graceful_shutdown=2)
    uvicorn.Server(config).run(sockets=[sock])
    return 0
