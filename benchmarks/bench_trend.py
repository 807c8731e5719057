"""Speed of the Trend method (paper §3.1.3) on large synthetic clouds.

Run: ``python benchmarks/bench_trend.py``. Prints points, seconds and the target for a
100 000-point and a 1 000 000-point branching 3D cloud (targets: 3 s and 30 s on a
2-core machine), plus the skeleton found and d% / coverage% against the true curve.
"""

from __future__ import annotations

import time

from curveflow.nodes.evaluate.deviation import deviation
from curveflow.nodes.methods.trend import trend_skeleton
from curveflow.nodes.synth.clouds import synth_cloud

TARGETS = {100_000: 3.0, 1_000_000: 30.0}


def main() -> None:
    print(f"{'points':>10} {'seconds':>8} {'target':>7}  result")
    for n, target in TARGETS.items():
        pts, ref = synth_cloud("branching", dim=3, n=n, noise=0.02, seed=0)
        t0 = time.perf_counter()
        res = trend_skeleton(pts.xyz)
        dt = time.perf_counter() - t0
        m = deviation(res.vertices(), list(ref.branches), pts.xyz[::max(1, n // 20000)],
                      list(res.branches))
        ok = "ok" if dt <= target else "SLOW"
        print(f"{n:>10,} {dt:>8.2f} {target:>7.1f}  {ok}: {len(res.branches)} branches, "
              f"{len(res.junctions)} junction(s), d%={m['d_percent']:.1f}, "
              f"coverage%={m['coverage_percent']:.1f}")


if __name__ == "__main__":
    main()
