"""Executors on the HBIM demo (issue 11, item 5): threads, processes and Dask with 2
local workers, all with the same cache setting, on graphs/hbim/vault_synthetic.json
(1,000,000-point synthetic scan, 39 sections traced with Trend and fitted).

Each executor runs the graph as a fresh ``curveflow run`` process with a fresh, empty
disk cache (``--cache`` cold, the default) or with ``--no-cache`` (``--cache none``), so
every node computes. Printed per executor: wall seconds of the whole command (median and
minimum of ``--repeat`` runs; the executors take turns, so a change in the machine's load
falls on all of them alike), the 1-minute load average before each run, and whether Dask
warned about sending a large graph (values inside the task graph). Also the seconds the
tasks computed in all (the run report's ``computed_seconds`` summed over the nodes: the
work the workers did) and the rest, ``wall - computed / workers``: start-up, hand-offs
between tasks, idle workers at a node's end, shutdown.

Run: python benchmarks/bench_executors.py [--cache cold|none] [--repeat N]
         [--executors threads,processes,dask]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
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
    ap.add_argument("--repeat", type=int, default=1, help="runs per executor")
    args = ap.parse_args()
    executors = args.executors.split(",")
    seconds: dict[str, list[float]] = {e: [] for e in executors}
    loads: dict[str, list[float]] = {e: [] for e in executors}
    computed: dict[str, list[float]] = {e: [] for e in executors}
    warned = dict.fromkeys(executors, False)
    slowest: dict[str, str] = {}
    for i in range(args.repeat):
        for executor in executors:
            load = os.getloadavg()[0]
            with tempfile.TemporaryDirectory() as tmp:
                s, w, report = run(executor, args.workers, args.cache, Path(tmp))
            seconds[executor].append(s)
            loads[executor].append(load)
            warned[executor] |= w
            computed[executor].append(sum(r["computed_seconds"] for r in report["nodes"].values()))
            node, rec = max(report["nodes"].items(), key=lambda kv: kv[1]["seconds"])
            slowest[executor] = f"{node} {rec['seconds']:.1f} s"
            print(f"run {i + 1}/{args.repeat} {executor:<10} {s:8.1f} s  (load {load:.2f}; "
                  f"tasks computed {computed[executor][-1]:.1f} s)", flush=True)
    print(f"\nHBIM demo, {args.workers} workers, cache: {args.cache}, {args.repeat} run(s) each")
    print(f"{'executor':<10} {'median s':>8} {'min s':>7}  {'load (1 min)':<14} "
          f"{'computed s':>10} {'rest s':>7}  {'large-graph warning':<20} slowest node (last run)")
    for e in executors:
        span = f"{min(loads[e]):.2f}-{max(loads[e]):.2f}"
        rest = [w - c / args.workers for w, c in zip(seconds[e], computed[e], strict=True)]
        print(f"{e:<10} {statistics.median(seconds[e]):8.1f} {min(seconds[e]):7.1f}  "
              f"{span:<14} {statistics.median(computed[e]):10.1f} {statistics.median(rest):7.1f}  "
              f"{'yes' if warned[e] else 'no':<20} {slowest[e]}")


if __name__ == "__main__":
    main()
