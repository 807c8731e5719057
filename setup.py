"""Build step of the browser canvas: bundle web/ into the package's static folder.

Everything else about the package is in pyproject.toml. Building the package (a wheel,
or ``pip install -e .``) first runs ``npm ci`` (when web/node_modules is missing or older
than the lockfile) and ``npm run build`` in web/, which writes src/serve/static/. Where
Node.js/npm are missing, or the bundle fails to build, the package still builds without
the canvas and says so; ``curveflow serve`` then tells how to get it. Set
CURVEFLOW_REQUIRE_CANVAS=1 (CI does) to make a failed canvas build fail the package
build, or CURVEFLOW_SKIP_CANVAS=1 to skip it.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent
WEB = HERE / "web"
STATIC = HERE / "src" / "serve" / "static"
HINT = ("install Node.js and npm (Debian/Ubuntu: apt-get install nodejs npm) and build the "
        "package again, or run `npm ci && npm run build` in web/")


def _newest(paths: list[Path]) -> float:
    return max((p.stat().st_mtime for p in paths if p.exists()), default=0.0)


def _sources() -> list[Path]:
    return [WEB / "package.json", WEB / "package-lock.json", WEB / "build.mjs",
            *(p for p in (WEB / "src").rglob("*") if p.is_file())]


def _say(message: str) -> None:
    print(f"curveflow canvas: {message}", file=sys.stderr)


def build_canvas() -> None:
    """Run npm in web/ unless the bundle is already newer than every source."""
    if os.environ.get("CURVEFLOW_SKIP_CANVAS") or not (WEB / "package.json").exists():
        return
    required = bool(os.environ.get("CURVEFLOW_REQUIRE_CANVAS"))
    if _newest([STATIC / "app.js", STATIC / "index.html"]) > _newest(_sources()) and \
            (STATIC / "app.js").exists() and (STATIC / "index.html").exists():
        return
    npm = shutil.which("npm")
    if npm is None:
        if required:
            raise SystemExit(f"curveflow canvas: npm not found; {HINT}")
        _say(f"npm not found, building without the browser canvas; {HINT}")
        return
    stamp = WEB / "node_modules" / ".package-lock.json"
    steps = []
    if not stamp.exists() or stamp.stat().st_mtime < (WEB / "package-lock.json").stat().st_mtime:
        steps.append([npm, "ci", "--no-audit", "--no-fund"])
    steps.append([npm, "run", "build"])
    try:
        for cmd in steps:
            _say(" ".join(cmd[1:]))
            subprocess.run(cmd, cwd=WEB, check=True)
    except (OSError, subprocess.CalledProcessError) as exc:
        if required:
            raise SystemExit(f"curveflow canvas: build failed ({exc}); {HINT}") from exc
        _say(f"build failed ({exc}); the package is built without the canvas; {HINT}")


class BuildPyWithCanvas(build_py):
    def run(self) -> None:
        build_canvas()
        super().run()


setup(cmdclass={"build_py": BuildPyWithCanvas})
