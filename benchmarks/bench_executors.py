"""Executors on the HBIM demo (issue 11, item 5): threads, processes and Dask with 2
local workers, all with the same cache setting, on graphs/hbim/vault_synthetic.json
(1,000,000-point synthetic scan, 39 sections traced with Trend and fitted).

Each executor runs the graph as a fresh ``curveflow run`` process with a fresh, empty
disk cache (``--cache`` cold, the default) or with ``--no-cache`` (``--cache none``), so
every node computes. Printed per executor: wall seconds of the whole command, and
whether Dask warned about sending a large graph (values inside the task graph).

Run: python benchmarks/bench_executors.py [--cache cold|none] [--executors threads,processes,dask]
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

GRAPH = Path(__file__).resolve().parents[1] / "graphs" / "hbim" / "vault_synthetic.json"


def run(executor: str, workers: int, cache: str, folder: Path) -> tuple[float, bool, dict]:
    graph = folder / "vault_synthetic.json"
    shutil.copy(GRAPH, graph)
    cmd = [sys.executable, "-m", "curveflow", "run", str(graph), "--quiet",
           "--executor", executor, "--workers", str(workers),
           "--report", str(folder / "report.json")]
    cmd += ["--no-cache"] if cache == "none" else ["--cache-dir", str(folder / "cache")]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=3600)
    seconds = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"{executor} failed ({p.returncode}):\n{p.stderr}")
    report = json.loads((folder / "report.json").read_text())
    return seconds, "Sending large graph" in p.stderr, report


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cache", choices=["cold", "none"], default="cold")
    ap.add_argument("--executors", default="threads,processes,dask")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    rows = []
    for executor in args.executors.split(","):
        with tempfile.TemporaryDirectory() as tmp:
            seconds, warned, report = run(executor, args.workers, args.cache, Path(tmp))
        slowest = max(report["nodes"].items(), key=lambda kv: kv[1]["seconds"])
        rows.append((executor, seconds, warned, f"{slowest[0]} {slowest[1]['seconds']:.1f} s"))
        print(f"{executor:<10} {seconds:8.1f} s", flush=True)
    print(f"\nHBIM demo, {args.workers} workers, cache: {args.cache}")
    print(f"{'executor':<10} {'seconds':>8}  {'large-graph warning':<20} slowest node")
    for executor, seconds, warned, slowest in rows:
        print(f"{executor:<10} {seconds:8.1f}  {'yes' if warned else 'no':<20} {slowest}")


if __name__ == "__main__":
    main()
