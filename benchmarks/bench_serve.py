"""``curveflow serve`` speed (issue 10, item 4): an edit of Trend's radius through the
HTTP API, re-solved, then the preview of the spline.

The graph reads a 10,000-point section (a noisy arch profile, σ = 5 mm on a 1 m span)
and runs Trend → B-spline. Each of 30 edits sets a new radius (so Trend and the spline
must execute and the reader comes from the cache), then:

    PUT /api/graph        the edited document
    POST /api/run         re-solve now, answering the run report
    GET /api/value/spline/curves?item=all   the spline's preview

The server is a real uvicorn server on 127.0.0.1 (in this process, a thread); the
client is httpx2. Targets: median ≤ 150 ms, p95 ≤ 300 ms per edit. Printed beside it:
the time inside the nodes (Trend's and the spline's seconds from the report), the same
three requests when both radii are already computed (everything cached: the server's
own cost), one trivial request (the HTTP floor), and the same edit through the Python
API (``Graph.run``) with the same disk cache. Beside each wall-clock figure: the CPU
time of this process (``time.process_time``: server and client threads together),
which depends far less on the load of a shared machine than wall time does, and the
machine's load average (1-minute, ``os.getloadavg``) before and after the 30 edits:
quote it beside every figure.

Run: python benchmarks/bench_serve.py [--edits 30]
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import tempfile
import threading
import time
from pathlib import Path

import httpx2 as httpx
import numpy as np
import uvicorn
from bench_trend import arch_section

from curveflow.graph import Graph
from curveflow.serve.app import create_app

TOKEN = "bench"


def write_section(path: Path, n: int = 10_000) -> None:
    np.savetxt(path, arch_section(n))


def graph(radius: float) -> dict:
    return {"curveflow": 1, "name": "bench-serve", "nodes": {
        "load": {"type": "io.read_points", "params": {"path": "section.xyz"}},
        "trend": {"type": "method.trend", "params": {"radius": radius},
                  "inputs": {"points": "load.points"}},
        "spline": {"type": "fit.bspline", "inputs": {"points": "trend.skeleton"}}}}


def serve(root: Path, cache: Path) -> tuple[str, uvicorn.Server, threading.Thread]:
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM, socket.IPPROTO_TCP)  # nodelay
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    app = create_app(root=root, token=TOKEN, cache_dir=cache, port=port, debounce=10.0)
    server = uvicorn.Server(uvicorn.Config(app, log_level="error", lifespan="on"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    while not server.started:
        time.sleep(0.02)
    return f"http://127.0.0.1:{port}/api", server, thread


def pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--edits", type=int, default=30)
    args = ap.parse_args()
    radii = np.linspace(0.03, 0.06, args.edits + 1)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        write_section(root / "section.xyz")
        base, server, thread = serve(root, root / "cache")
        phases: dict[str, list[float]] = {"put": [], "run": [], "preview": [], "total": []}
        inside: list[float] = []
        cpu: list[float] = []
        with httpx.Client(base_url=base, headers={"Authorization": f"Bearer {TOKEN}"},
                          timeout=120) as api:
            api.put("/graph", json=graph(float(radii[0]))).raise_for_status()
            api.post("/run").raise_for_status()  # warm: read the section once
            load = [os.getloadavg()[0]]
            for r in radii[1:]:
                c0, t0 = time.process_time(), time.perf_counter()
                api.put("/graph", json=graph(float(r))).raise_for_status()
                t1 = time.perf_counter()
                report = api.post("/run").json()
                t2 = time.perf_counter()
                preview = api.get("/value/spline/curves", params={"item": "all"})
                t3 = time.perf_counter()
                cpu.append(time.process_time() - c0)
                preview.raise_for_status()
                status = {n: v["status"] for n, v in report["nodes"].items()}
                assert status == {"load": "cached", "trend": "executed",
                                  "spline": "executed"}, status
                assert preview.json()["revision"] == report["revision"]
                for k, v in zip(phases, (t1 - t0, t2 - t1, t3 - t2, t3 - t0)):
                    phases[k].append(v)
                inside.append(report["nodes"]["trend"]["seconds"] +
                              report["nodes"]["spline"]["seconds"])
            load.append(os.getloadavg()[0])
            size = len(preview.content)
            # the same loop between two radii already computed: the server's own cost
            cached: list[float] = []
            cached_cpu: list[float] = []
            for r in list(radii[-2:]) * 10:
                c0, t0 = time.process_time(), time.perf_counter()
                api.put("/graph", json=graph(float(r))).raise_for_status()
                report = api.post("/run").json()
                api.get("/value/spline/curves", params={"item": "all"}).raise_for_status()
                cached.append(time.perf_counter() - t0)
                cached_cpu.append(time.process_time() - c0)
                assert {v["status"] for v in report["nodes"].values()} == {"cached"}
            floor = []
            for _ in range(20):
                t0 = time.perf_counter()
                api.get("/state").raise_for_status()
                floor.append(time.perf_counter() - t0)
        server.should_exit = True
        thread.join(10)
        direct, direct_cpu = [], []
        for r in np.linspace(0.031, 0.061, min(args.edits, 10)):
            g = Graph.from_json(graph(float(r)), base_dir=root)
            c0, t0 = time.process_time(), time.perf_counter()
            res = g.run(cache_dir=root / "cache")
            [c.sample(400) for c in res["spline.curves"]]
            direct.append(time.perf_counter() - t0)
            direct_cpu.append(time.process_time() - c0)
    print(f"curveflow serve: {args.edits} edits of Trend's radius on a 10,000-point section "
          f"(Trend → B-spline), preview {size / 1024:.0f} KiB; load average "
          f"{load[0]:.1f} → {load[1]:.1f} on {os.cpu_count()} cores")
    print(f"{'phase':<26}{'median ms':>11}{'p95 ms':>9}{'cpu median ms':>15}")
    for k, v in phases.items():
        c = f"{1000 * statistics.median(cpu):>15.1f}" if k == "total" else ""
        print(f"{k:<26}{1000 * statistics.median(v):>11.1f}{1000 * pct(v, 95):>9.1f}{c}")
    print(f"{'inside the nodes':<26}{1000 * statistics.median(inside):>11.1f}"
          f"{1000 * pct(inside, 95):>9.1f}")
    overhead = [t - i for t, i in zip(phases["total"], inside)]
    print(f"{'server overhead':<26}{1000 * statistics.median(overhead):>11.1f}"
          f"{1000 * pct(overhead, 95):>9.1f}")
    print(f"{'edit, all cached':<26}{1000 * statistics.median(cached):>11.1f}"
          f"{1000 * pct(cached, 95):>9.1f}{1000 * statistics.median(cached_cpu):>15.1f}")
    print(f"{'GET /api/state':<26}{1000 * statistics.median(floor):>11.1f}"
          f"{1000 * pct(floor, 95):>9.1f}")
    print(f"{'Graph.run (Python API)':<26}{1000 * statistics.median(direct):>11.1f}"
          f"{1000 * pct(direct, 95):>9.1f}{1000 * statistics.median(direct_cpu):>15.1f}")
    ok = statistics.median(phases["total"]) <= 0.150 and pct(phases["total"], 95) <= 0.300
    print("target (median ≤ 150 ms, p95 ≤ 300 ms):", "met" if ok else "NOT met")
    print(json.dumps({"median_ms": round(1000 * statistics.median(phases["total"]), 1),
                      "p95_ms": round(1000 * pct(phases["total"], 95), 1),
                      "cpu_median_ms": round(1000 * statistics.median(cpu), 1),
                      "load_average": [round(v, 2) for v in load]}))


if __name__ == "__main__":
    main()
