"""The canvas: the built web bundle served from the package's ``static/`` folder.

The bundle (``index.html`` and its scripts) is built from ``web/`` with Node and npm
when the package is built, never committed. Without it the API still works and the
page says how to build it.
"""

from __future__ import annotations

from pathlib import Path

from starlette.exceptions import HTTPException
from starlette.requests import Request
from starlette.responses import FileResponse, HTMLResponse, Response
from starlette.staticfiles import StaticFiles

from curveflow.serve.auth import Receive, Scope, Send

__all__ = ["BUILD_HINT", "STATIC_DIR", "StaticBundle", "index"]

STATIC_DIR = Path(__file__).parent / "static"
BUILD_HINT = ("The canvas bundle is not built (no src/serve/static/index.html). Build it "
              "with Node.js and npm (Debian: apt-get install nodejs npm): "
              "cd web && npm ci && npm run build — or reinstall curveflow from a source "
              "checkout with Node.js present: pip install -e '.[serve]'. The HTTP API "
              "works without it (docs/serve-api.md).")


class StaticBundle:
    """ASGI app serving the bundle's files; 404 (JSON) for anything else."""

    def __init__(self, directory: Path = STATIC_DIR) -> None:
        self.directory = directory
        self._files = StaticFiles(directory=directory, check_dir=False)

    @staticmethod
    def present(directory: Path = STATIC_DIR) -> bool:
        return (directory / "index.html").is_file()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope.get("path", "").startswith("/api/") or not self.directory.is_dir():
            raise HTTPException(404)
        await self._files(scope, receive, send)


async def index(request: Request) -> Response:
    page = STATIC_DIR / "index.html"
    if not page.is_file():
        return HTMLResponse(f"<!doctype html><meta charset=utf-8><title>curveflow serve</title>"
                            f"<h1>curveflow serve</h1><p>{BUILD_HINT}</p>", 503)
    return FileResponse(page, headers={"cache-control": "no-store"})
