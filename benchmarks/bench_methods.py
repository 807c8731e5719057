"""Speed of the Normal Vector, Crawling and Gravity methods on 10⁶-point clouds.

Run: ``python benchmarks/bench_methods.py``. Prints one line per case:
method, points, wall seconds and CPU seconds (best of ``--repeat``), target seconds,
and ok/SLOW (judged on wall time).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from curveflow.nodes.methods.crawling import crawling
from curveflow.nodes.methods.gravity import gravity_ordered, gravity_stochastic
from curveflow.nodes.methods.normal_vector import normal_vector
from curveflow.nodes.synth.clouds import synth_cloud


def _best(fn, repeat: int) -> tuple[float, float]:
    """Best wall-clock and best CPU seconds (this process) over ``repeat`` runs; on a
    shared machine the CPU time shows the cost without other people's load."""
    wall = cpu = np.inf
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall = min(wall, time.perf_counter() - t)
        cpu = min(cpu, time.process_time() - c)
    return wall, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    n = args.n
    ordered2, _ = synth_cloud("closed", dim=2, n=n, noise=0.005, ordered=True, seed=0)
    ordered3, _ = synth_cloud("open", dim=3, n=n, noise=0.005, ordered=True, seed=0)
    cloud3, _ = synth_cloud("open", dim=3, n=n, noise=0.02, seed=0)
    cases = [
        ("normal_vector paper 2D closed, 5 it", n, 0.5,
         lambda: normal_vector(ordered2.xyz, closed=True)),
        ("normal_vector paper 3D open, 5 it", n, 0.5, lambda: normal_vector(ordered3.xyz)),
        ("normal_vector improved 2D closed, 5 it", n, None,
         lambda: normal_vector(ordered2.xyz, closed=True, window=0, adaptive="off",
                               unshrink=True)),
        ("crawling 3D unordered, 2 it", n, 4.0, lambda: crawling(cloud3.xyz)),
        ("gravity ordered auto 2D closed, 3 it", n, None,
         lambda: gravity_ordered(ordered2.xyz, closed=True, weights="distance", preset="auto")),
        ("gravity ordered auto 3D open, 3 it", n, None,
         lambda: gravity_ordered(ordered3.xyz, weights="distance", preset="auto")),
        ("gravity stochastic paper 3D, 3 it", n, 4.0, lambda: gravity_stochastic(cloud3.xyz)),
        ("gravity stochastic auto 3D, 3 it", n, 4.0,
         lambda: gravity_stochastic(cloud3.xyz, preset="auto", quadratic=True)),
    ]
    print(f"{'method':44s} {'points':>10s} {'seconds':>8s} {'cpu s':>7s} {'target':>7s}")
    for name, pts, target, fn in cases:
        sec, cpu = _best(fn, args.repeat)
        verdict = "" if target is None else ("ok" if sec <= target else "SLOW")
        tgt = "-" if target is None else f"{target:.1f}"
        print(f"{name:44s} {pts:10,d} {sec:8.3f} {cpu:7.3f} {tgt:>7s} {verdict}", flush=True)


if __name__ == "__main__":
    main()
