"""The ASGI application of ``curveflow serve``: context, middleware, error pages.

:func:`create_app` wires the pieces — the session (graph and file), the runner
(re-solving), the event hub, the guard (token, Host, Origin) and the body limit —
around the routes of :mod:`curveflow.serve.routes`. Every error answer is JSON
``{"error": code, "message": text, ...}``; an unexpected exception is logged with its
traceback and answered 500 ``internal_error``, never as a traceback page.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
from collections.abc import AsyncIterator, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from starlette.applications import Starlette
from starlette.exceptions import HTTPException
from starlette.requests import Request
from starlette.responses import JSONResponse, Response

from curveflow.graph.errors import InputError
from curveflow.graph.registry import REGISTRY, Registry
from curveflow.graph.store import default_cache_dir
from curveflow.serve.auth import ASGIApp, Guard, Receive, Scope, Send, new_token
from curveflow.serve.events import EventHub
from curveflow.serve.runs import Runner
from curveflow.serve.sandbox import Root
from curveflow.serve.session import Session

__all__ = ["JSON", "MAX_BODY", "ApiError", "Context", "create_app"]

_log = logging.getLogger("curveflow.serve")
MAX_BODY = 16 * 1024 * 1024  # bytes of one request body


class ApiError(Exception):
    """An error answer: HTTP ``status``, a short ``code`` and a readable ``message``."""

    def __init__(self, http: int, code: str, message: str, /, **extra: Any) -> None:
        super().__init__(message)
        self.http, self.code, self.message, self.extra = http, code, message, extra


def _finite(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


class JSON(JSONResponse):
    """JSON with non-finite numbers (NaN, ±inf) sent as ``null``, which JSON lacks."""

    def render(self, content: Any) -> bytes:
        try:
            return super().render(content)
        except ValueError:
            return super().render(_finite(content))


@dataclass
class Context:
    """What the routes share (``request.app.state.ctx``)."""

    root: Root
    session: Session
    runner: Runner
    hub: EventHub
    registry: Registry
    token: str
    port: int
    max_body: int


class _TooLarge(Exception):
    pass


@dataclass
class BodyLimit:
    """Refuse request bodies over ``limit`` bytes with 413 (by Content-Length, or while
    the body streams in)."""

    app: ASGIApp
    limit: int

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = dict(scope.get("headers", []))
        declared = headers.get(b"content-length", b"0")
        started = False
        if not declared.isdigit() or int(declared) > self.limit:
            await self._refuse(send)
            return
        seen = 0

        async def limited() -> Any:
            nonlocal seen
            message = await receive()
            seen += len(message.get("body", b""))
            if seen > self.limit:
                raise _TooLarge
            return message

        async def tracking(message: Any) -> None:
            nonlocal started
            started = started or message["type"] == "http.response.start"
            await send(message)

        try:
            await self.app(scope, limited, tracking)
        except _TooLarge:
            if not started:
                await self._refuse(send)

    async def _refuse(self, send: Send) -> None:
        body = json.dumps({"error": "too_large", "message": f"request bodies are limited to "
                                                            f"{self.limit} bytes"}).encode()
        await send({"type": "http.response.start", "status": 413,
                    "headers": [(b"content-type", b"application/json"),
                                (b"content-length", str(len(body)).encode()),
                                (b"connection", b"close")]})
        await send({"type": "http.response.body", "body": body})


def _api_error(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, ApiError)
    return JSON({"error": exc.code, "message": exc.message, **exc.extra}, exc.http)


_HTTP_CODES = {400: "bad_request", 401: "unauthorized", 403: "forbidden", 404: "not_found",
               405: "method_not_allowed", 409: "conflict", 413: "too_large",
               422: "invalid", 500: "internal_error"}


def _http_error(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, HTTPException)
    message = exc.detail if exc.status_code != 404 else \
        f"no such endpoint: {request.method} {request.url.path} (see docs/serve-api.md)"
    return JSON({"error": _HTTP_CODES.get(exc.status_code, "error"), "message": message},
                exc.status_code, headers=exc.headers)


def _internal_error(request: Request, exc: Exception) -> Response:
    _log.error("internal error answering %s %s", request.method, request.url.path,
               exc_info=exc)
    return JSON({"error": "internal_error",
                 "message": f"internal error ({type(exc).__name__}: {exc}); the server "
                            f"keeps running, and its log has the traceback"}, 500)


def create_app(*, root: str | Path | None = None, graph: str | Path | None = None,
               cache_dir: str | Path | None = None, token: str | None = None,
               port: int = 8765, host: str = "127.0.0.1", debounce: float = 0.25,
               executor: str = "threads", max_body: int = MAX_BODY,
               allowed_origins: Iterable[str] = (), registry: Registry = REGISTRY) -> Starlette:
    """The app serving ``graph`` (a file inside ``root``; None: an empty graph).

    ``root`` defaults to the working directory. ``token``: the access token (a fresh
    random one by default; read it back as ``app.state.ctx.token``).
    """
    from curveflow.serve.routes import ROUTES

    served = Root.at(root if root is not None else Path.cwd())
    session = Session(served, registry)
    hub = EventHub()
    runner = Runner(hub, Path(cache_dir) if cache_dir else default_cache_dir(),
                    debounce=debounce, executor=executor, registry=registry)
    if graph is not None:
        path = Path(graph).absolute()
        if not served.contains(path):
            raise InputError(f"{graph} lies outside the served folder {served.path}")
        snap = session.open(path) if path.exists() else session.new(path)
    else:
        snap = session.snapshot
    ctx = Context(served, session, runner, hub, registry, token or new_token(), port, max_body)

    @contextlib.asynccontextmanager
    async def lifespan(app: Starlette) -> AsyncIterator[None]:
        yield
        runner.close()

    app = Starlette(routes=ROUTES, lifespan=lifespan,
                    exception_handlers={ApiError: _api_error, HTTPException: _http_error,
                                        Exception: _internal_error})
    app.state.ctx = ctx
    app.add_middleware(BodyLimit, limit=max_body)
    app.add_middleware(Guard, token=ctx.token, port=port, bound_host=host,
                       allowed_origins=tuple(allowed_origins))
    runner.edited(snap)
    return app
