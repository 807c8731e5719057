"""Every example of the README runs (issue 9, item 4).

Each ```python, ```bash and graph-shaped ```json block of README.md is a test case, run in
order in one scratch folder that holds a copy of ``graphs/`` and a small synthetic cloud
for every point file the README names. New blocks are picked up automatically. ```console
blocks are transcripts of commands for other machines (a Dask cluster) and plain ```
blocks are synopses; neither is run.

Rules, each with its reason (:data:`SKIP` and :data:`SMALLER`):
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
POINT_FILE = re.compile(r"(?<![\w/.-])([\w][\w./-]*\.(?:xyz|xyzn|xyzrgb|pts|ply|pcd|las|laz|"
                        r"e57|csv|npy))(?![\w.])")

#: command prefixes not run, and why
SKIP = {
    "python -m pip install": "installs curveflow: the suite already runs in an installed "
                             "environment, and reinstalling takes minutes",
    "pip install": "installs curveflow (see above)",
    "python -m pytest": "runs this suite: it would recurse",
}
#: commands that start a server: run on a free port, their page fetched, then stopped
SERVERS = {
    "curveflow serve": "a server runs until stopped: started on a free port (--port 0), "
                       "its page fetched, then stopped",
}
#: commands run with extra --set overrides, and why
SMALLER = {
    "curveflow run graphs/paper/study.json": (
        ["--set", "suite.n=300"],
        "the study at 2,000 points per cloud takes minutes; 300 points keep every method "
        "and every case"),
}


@dataclass(frozen=True)
class Block:
    lang: str
    line: int
    text: str

    @property
    def id(self) -> str:
        return f"README.md:{self.line}:{self.lang}"


def blocks() -> list[Block]:
    out = []
    lines = README.read_text(encoding="utf-8").splitlines()
    i = 0
    while i < len(lines):
        m = re.match(r"^```(\w*)\s*$", lines[i])
        if m is None:
            i += 1
            continue
        lang, start = m.group(1), i + 1
        i += 1
        while i < len(lines) and not lines[i].startswith("```"):
            i += 1
        text = "\n".join(lines[start:i]) + "\n"
        i += 1
        if lang in ("python", "bash") or (lang == "json" and '"curveflow"' in text):
            out.append(Block(lang, start, text))
    return out


BLOCKS = blocks()


def commands(text: str) -> list[str]:
    """The shell commands of a bash block (continuations joined, split at ``&&``)."""
    joined = re.sub(r"\\\n\s*", " ", text)
    return [c.strip() for line in joined.splitlines() if line.strip()
            and not line.lstrip().startswith("#") for c in line.split("&&") if c.strip()]


def plan(command: str) -> tuple[str | None, str]:
    """(the command to run, or None; the reason when it differs from the README's)."""
    for prefix, why in SKIP.items():
        if command.startswith(prefix):
            return None, why
    for prefix, (extra, why) in SMALLER.items():
        if command.startswith(prefix):
            return " ".join([command, *extra]), why
    return command, ""


@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("readme")
    shutil.copytree(REPO / "graphs", root / "graphs",
                    ignore=shutil.ignore_patterns("out", "__pycache__"))
    import numpy as np

    from curveflow.nodes.io.points_io import write_points
    from curveflow.nodes.synth.clouds import synth_cloud

    cloud, _ = synth_cloud(kind="open", dim=3, n=500, noise=0.01, seed=0)
    for block in BLOCKS:
        for name in POINT_FILE.findall(block.text):
            target = root / name
            if not target.exists() and not name.startswith("out/"):
                target.parent.mkdir(parents=True, exist_ok=True)
                if name.endswith(".npy"):
                    np.save(target, cloud.xyz)
                else:
                    write_points(cloud, str(target))
    return root


def env(root: Path) -> dict[str, str]:
    e = dict(os.environ)
    e.update(CURVEFLOW_CACHE_DIR=str(root / ".cache"), HOME=str(root), MPLBACKEND="Agg")
    return e


def execute(block: Block, root: Path) -> list[str]:
    """Run one block in ``root``; returns why parts were not run as written."""
    notes: list[str] = []
    if block.lang == "python":
        script = root / f"readme_{block.line}.py"
        script.write_text(block.text, encoding="utf-8")
        argv = [sys.executable, str(script)]
    elif block.lang == "json":
        graph = root / f"readme_{block.line}.json"
        graph.write_text(json.dumps(json.loads(block.text)), encoding="utf-8")
        argv = [sys.executable, "-m", "curveflow", "validate", str(graph)]
    else:
        run = []
        for command in commands(block.text):
            actual, why = plan(command)
            if why:
                notes.append(f"{command!r}: {why}")
            if any(command.startswith(prefix) for prefix in SERVERS):
                serve_once(command, root)
                notes.append(f"{command!r}: {SERVERS['curveflow serve']}")
                continue
            if actual is not None:
                run.append(actual.replace("curveflow ", f"{sys.executable} -m curveflow ", 1)
                           if actual.startswith("curveflow ") else actual)
        if not run:
            return notes
        argv = ["bash", "-e", "-o", "pipefail", "-c", " && ".join(run)]
    p = subprocess.run(argv, cwd=root, env=env(root), capture_output=True, text=True,
                       timeout=900)
    assert p.returncode == 0, f"{block.id} failed ({p.returncode}):\n{p.stdout}\n{p.stderr}"
    assert "Traceback" not in p.stderr, p.stderr
    return notes


def serve_once(command: str, root: Path) -> None:
    """Start a server command on a free port, fetch the page it announces, stop it."""
    import shlex
    import urllib.request

    argv = [sys.executable, "-m", "curveflow", *shlex.split(command)[1:], "--port", "0"]
    p = subprocess.Popen(argv, cwd=root, env=env(root), stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    try:
        url = ""
        for line in p.stdout:  # type: ignore[union-attr]
            if line.startswith("open http"):
                url = line.split()[1]
                break
        assert url, f"{command!r} announced no URL:\n{p.stderr.read()}"  # type: ignore[union-attr]
        opener = urllib.request.build_opener(urllib.request.HTTPCookieProcessor())
        with opener.open(url, timeout=60) as page:  # the token becomes a session cookie
            assert page.status == 200 and b"<html" in page.read(4096).lower()
    finally:
        p.terminate()
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            p.kill()


@cache
def _ran(index: int, root: Path) -> tuple[str, ...]:
    if index > 0:
        _ran(index - 1, root)
    return tuple(execute(BLOCKS[index], root))


@pytest.mark.parametrize("index", range(len(BLOCKS)), ids=[b.id for b in BLOCKS])
def test_readme_block_runs(index: int, scratch: Path) -> None:
    """Runs the blocks before it first (each only once), as a reader would."""
    notes = _ran(index, scratch)
    block = BLOCKS[index]
    if block.lang == "bash" and all(plan(c)[0] is None for c in commands(block.text)):
        pytest.skip("; ".join(notes))
    if notes:
        print("\n".join(notes))


def test_the_readme_has_the_blocks_this_file_expects() -> None:
    langs = [b.lang for b in BLOCKS]
    assert langs.count("python") >= 2 and langs.count("bash") >= 3 and "json" in langs
    assert any("study.json" in b.text for b in BLOCKS)
