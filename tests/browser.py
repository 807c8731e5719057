"""Drive the canvas of ``curveflow serve`` in a real headless browser.

:func:`serve` starts ``curveflow serve`` as a user would (a subprocess on a free
localhost port) and yields the URL it prints, token included; :class:`Api` calls its
HTTP API as a script would. :func:`chromium` starts Debian's Chromium
(``/usr/bin/chromium``) through Playwright's Python package, never a browser Playwright
downloads. Used by tests/test_serve_browser.py and benchmarks/bench_canvas.py.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.parse
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

CHROMIUM = os.environ.get("CURVEFLOW_CHROMIUM", "/usr/bin/chromium")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
URL = re.compile(r"(http://127\.0\.0\.1:\d+/\S*token=\S+)")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def serve(graph: Path | None, root: Path, cache_dir: Path, *extra: str,
          timeout: float = 60.0, env: dict[str, str] | None = None) -> Iterator[str]:
    """Run ``curveflow serve [graph] --root root --cache-dir cache_dir`` (with ``env``
    added to the environment); yield its URL."""
    cmd = [sys.executable, "-m", "curveflow.cli", "serve", *([str(graph)] if graph else []),
           "--root", str(root), "--cache-dir", str(cache_dir), "--port", str(free_port()),
           *extra]
    with tempfile.TemporaryFile(mode="w+") as log:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=log, text=True,
                                env={**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})})
        lines: list[str] = []
        found = threading.Event()

        def pump() -> None:
            assert proc.stdout is not None
            for line in proc.stdout:
                lines.append(line)
                if URL.search(line):
                    found.set()

        threading.Thread(target=pump, daemon=True).start()
        try:
            if not found.wait(timeout):
                log.seek(0)
                raise RuntimeError(f"curveflow serve printed no URL in {timeout} s:\n"
                                   f"{''.join(lines)}\n{log.read()}")
            yield next(m.group(1) for line in lines if (m := URL.search(line)))
        finally:
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


class Api:
    """``curveflow serve``'s HTTP API from its printed URL (the token as a Bearer
    header, as docs/serve-api.md tells a script to)."""

    def __init__(self, url: str) -> None:
        parts = urllib.parse.urlsplit(url)
        self.base = f"{parts.scheme}://{parts.netloc}/api/"
        self.token = urllib.parse.parse_qs(parts.query)["token"][0]

    def __call__(self, method: str, path: str, body: Any = None, timeout: float = 300.0
                 ) -> Any:
        data = None if body is None else json.dumps(body).encode()
        req = urllib.request.Request(self.base + path, data=data, method=method, headers={
            "Authorization": f"Bearer {self.token}", "Content-Type": "application/json"})
        with urllib.request.urlopen(req, timeout=timeout) as answer:
            return json.loads(answer.read())


@contextlib.contextmanager
def chromium(width: int = 1920, height: int = 1080) -> Iterator[Any]:
    """A Playwright page in the system's headless Chromium (fresh profile)."""
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as profile, sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            profile, executable_path=CHROMIUM, headless=True, args=FLAGS,
            viewport={"width": width, "height": height})
        try:
            yield ctx.pages[0] if ctx.pages else ctx.new_page()
        finally:
            ctx.close()


def wait_until(check: Any, timeout: float = 60.0, every: float = 0.2) -> Any:
    """Poll ``check()`` until it returns something truthy; that value."""
    end = time.monotonic() + timeout
    while True:
        value = check()
        if value:
            return value
        if time.monotonic() > end:
            raise TimeoutError(f"still {value!r} after {timeout} s")
        time.sleep(every)
