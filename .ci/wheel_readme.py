"""Run every command the README shows, from an installed wheel, in an empty folder
outside the repository, and check what each one wrote.

    python .ci/wheel_readme.py VENV WORKDIR

VENV is a virtual environment with the wheel installed (``curveflow[all]``); WORKDIR an
empty folder (the commands run there, their cache is WORKDIR/cache). The README's main
job (the comparative study) runs at full size; the HBIM vault demo runs with a smaller
scan (``--set scan.n=200000``, three sections) — the same graph and chain, a tenth of
the time. Prints one line per command with its time; exits 1 at the first failure.
"""

from __future__ import annotations

import csv
import json
import os
import re
import resource
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

VENV, WORK = (Path(a).resolve() for a in sys.argv[1:3])
BIN = VENV / "bin"
CACHE = WORK / "cache"
ENV = {**os.environ, "MPLBACKEND": "Agg"}


def _cpu() -> float:
    """CPU seconds (user + system) of the finished child processes so far."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def sh(*args: str, timeout: float = 1800) -> str:
    """Run a command of the wheel in WORK; its stdout (stop on a failure). Prints its
    wall time and its CPU time (on a busy machine the first is mostly waiting)."""
    t0, c0 = time.perf_counter(), _cpu()
    cmd = [str(BIN / args[0]) if (BIN / args[0]).exists() else args[0], *args[1:]]
    r = subprocess.run(cmd, cwd=WORK, env=ENV, capture_output=True, text=True,
                       timeout=timeout)
    shown = " ".join(args).replace("\n", "; ")
    print(f"  {time.perf_counter() - t0:6.1f} s ({_cpu() - c0:5.1f} s CPU)  {shown}",
          flush=True)
    if r.returncode:
        sys.exit(f"FAILED ({r.returncode}): {' '.join(args)}\n{r.stdout[-3000:]}\n"
                 f"{r.stderr[-3000:]}")
    return r.stdout


def main() -> None:
    t0, c0 = time.perf_counter(), _cpu()
    cache = ["--cache-dir", str(CACHE)]
    ex = WORK / "examples"
    sh("curveflow", "examples", "examples")
    graphs = sorted(ex.rglob("*.json"))
    assert {g.relative_to(ex).as_posix() for g in graphs} >= {
        "paper/study.json", "hbim/vault_synthetic.json", "hbim/vault_from_file.json"}
    # `curveflow validate` on every shipped graph: the README's command once, the rest
    # through the same entry point in one process (each command pays ~3 s of imports);
    # demo (b) reads the scan demo (a) saves: it is validated once (a) has run
    sh("curveflow", "validate", "examples/paper/study.json")
    reads_a_demo = {ex / "hbim" / "vault_from_file.json"}
    _validate(g for g in graphs if g not in reads_a_demo and g.name != "study.json")
    assert "fit.bspline" in sh("curveflow", "nodes")
    assert "transform.scale" in sh("curveflow", "nodes", "transform.scale")
    assert {n["type"] for n in json.loads(sh("curveflow", "nodes", "--json"))} >= {
        "method.trend", "export.lengths", "plot.grid"}
    assert json.loads(sh("curveflow", "schema"))["type"] == "object"

    # the README's main job, at full size
    sh("curveflow", "run", "examples/paper/study.json", *cache, "--quiet")
    out = ex / "paper" / "out" / "study"
    with open(out / "study.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 96, len(rows)
    assert (out / "study.md").stat().st_size and _png(out / "study.png")
    sh("curveflow", "graph", "examples/paper/study.json", "--format", "png", "--out",
       "graph.png", *cache)
    assert _png(WORK / "graph.png")
    assert "flowchart" in sh("curveflow", "graph", "examples/paper/study.json")

    # HBIM demo (a), a smaller scan, and demo (b) on the scan (a) saved
    summary = sh("curveflow", "run", "examples/hbim/vault_synthetic.json", *cache,
                 "--set", "scan.n=200000", "--set", "sections.count=3",
                 "--set", "sections.spacing=5.5", "--report", "hbim.json")
    hbim = ex / "hbim" / "out"
    for name in ("vault_sections.dxf", "vault_sections.ifc", "vault_sections.3dm",
                 "vault_sections.svg", "vault_lengths.md", "vault_lengths.csv",
                 "vault_arches.json", "vault_scan.ply"):
        assert (hbim / name).stat().st_size, name
    assert _png(hbim / "vault_sections.png")
    report = json.loads((WORK / "hbim.json").read_text())
    assert report["nodes"]["lengths"]["summary"].count("inferred") >= 1, summary
    _validate(reads_a_demo)
    sh("curveflow", "run", "examples/hbim/vault_from_file.json", *cache,
       "--set", "sections.count=1", "--set", "sections.origin=[6,0,0]")
    assert (hbim / "from_file" / "vault_sections.ifc").stat().st_size

    # curveflow fit: the built-in sample, then a LAZ file; the explicit graph re-runs
    sh("curveflow", "fit", "--out", "curves.dxf", "--plot", "result.png", "--graph",
       "used.json", *cache)
    assert (WORK / "curves.dxf").stat().st_size and _png(WORK / "result.png")
    again = sh("curveflow", "run", "used.json", *cache)
    assert re.search(r"\b0 executed", again), again[-2000:]
    sh("python", "-c", "from curveflow.nodes.synth.clouds import synth_cloud\n"
       "from curveflow.nodes.io.points_io import write_points\n"
       "write_points(synth_cloud('closed', dim=3, n=3000, noise=0.01, seed=1)[0], "
       "'scan.laz')")
    sh("curveflow", "fit", "scan.laz", "--goal", "accurate", "--out", "curves.ifc",
       "--plot", "scan.png", "--graph", "scan_used.json", *cache)
    assert (WORK / "curves.ifc").stat().st_size and _png(WORK / "scan.png")
    sh("curveflow", "cache", "info", *cache)
    sh("curveflow", "cache", "prune", *cache)

    # the Python API example
    sh("python", "-c", "from curveflow.nodes.synth.clouds import synth_cloud\n"
       "from curveflow.nodes.io.points_io import write_points\n"
       "write_points(synth_cloud('open', dim=3, n=800, seed=2)[0], 'cloud.xyz')")
    sh("python", "-c", _readme_block("from curveflow import Graph"))
    assert (WORK / "graphs" / "demo.json").exists()
    # the saved graph runs from the same cache (the README's .curveflow-cache) and
    # recomputes nothing
    again = sh("curveflow", "run", "graphs/demo.json", "--cache-dir", ".curveflow-cache")
    assert re.search(r"\b0 executed", again), again[-2000:]
    sh("python", "-c", _readme_block("from pydantic import Field"))  # a node of one's own

    _serve()
    print(f"wheel check: every README command ran from the wheel "
          f"({time.perf_counter() - t0:.0f} s, {_cpu() - c0:.0f} s CPU)")


def _validate(graphs) -> None:
    """``curveflow validate G`` for each graph, in one process (its exit code each)."""
    names = [str(g.relative_to(WORK)) for g in sorted(graphs)]
    sh("python", "-c", "import sys\nfrom curveflow.cli import main\n"
       f"for g in {names!r}:\n"
       "    rc = main(['validate', g])\n"
       "    assert rc == 0, (g, rc)\n"
       "    print('valid', g)")


def _png(path: Path) -> bool:
    return path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _readme_block(first_line: str) -> str:
    """The README's Python code block starting with ``first_line`` (the README ships
    in the sdist only, so it is read from the repository this script sits in)."""
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    for block in re.findall(r"```python\n(.*?)```", text, re.S):
        if block.startswith(first_line):
            return block
    sys.exit(f"no README python block starts with {first_line!r}")


def _serve() -> None:
    """curveflow serve on the demo: the page and the API answer with the token."""
    t0 = time.perf_counter()
    p = subprocess.Popen([str(BIN / "curveflow"), "serve", "examples/hbim/vault_synthetic.json",
                          "--port", "0", "--cache-dir", str(CACHE)], cwd=WORK, env=ENV,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        url = None
        for line in p.stdout:
            m = re.match(r"open (http://\S+)", line.strip())
            if m:
                url = m.group(1)
                break
        assert url, "curveflow serve printed no URL"
        base, token = url.split("/?token=")
        # the page: ?token= sets the cookie and redirects to the page itself
        browser = urllib.request.build_opener(urllib.request.HTTPCookieProcessor())
        page = browser.open(url, timeout=60).read().decode()
        assert "<html" in page.lower() and "app.js" in page
        req = urllib.request.Request(f"{base}/api/graph",
                                     headers={"Authorization": f"Bearer {token}"})
        graph = json.loads(urllib.request.urlopen(req, timeout=60).read())
        assert graph["graph"]["name"] == "hbim-vault-synthetic"
    finally:
        p.terminate()
        p.wait(timeout=30)
    print(f"  {time.perf_counter() - t0:6.1f} s  curveflow serve "
          f"examples/hbim/vault_synthetic.json (page and /api/graph answered)")


if __name__ == "__main__":
    main()
