"""B-spline fitting benchmark: 100,000 ordered noisy points in ≤ 0.5 s (2-core machine).

Run: python benchmarks/bench_fit.py
Fits an open and a closed 3D synthetic cloud (σ = 0.02, ordered) with the defaults
(P-spline, λ by GCV, one parameter correction) and prints, per case, the number of
points, the best and median wall time of 5 runs, the target, and the accuracy against
the true curve (d% = (1 − mean curve→truth / mean input→truth) · 100).
"""

from __future__ import annotations

import time

import numpy as np

from curveflow.nodes.fit.bspline import fit_bspline, sample_curve
from curveflow.nodes.geometry import polyline_distance
from curveflow.nodes.synth.clouds import synth_cloud

TARGET = 0.5  # seconds for 100,000 points
N = 100_000
RUNS = 5


def main() -> None:
    print(f"{'case':<8} {'points':>8} {'best s':>8} {'median s':>9} {'target s':>9} "
          f"{'ctrl':>5} {'d%':>6}  verdict")
    for kind in ("open", "closed"):
        pts, ref = synth_cloud(kind, dim=3, n=N, noise=0.02, ordered=True, seed=0)
        fit_bspline(pts.xyz[:2000], closed=pts.closed)  # warm-up (imports, caches)
        times = []
        for _ in range(RUNS):
            t0 = time.perf_counter()
            curve = fit_bspline(pts.xyz, closed=pts.closed)
            times.append(time.perf_counter() - t0)
        dense = sample_curve(curve, count=5000)
        g = polyline_distance(dense, ref.branches).mean()
        b = polyline_distance(pts.xyz, ref.branches).mean()
        best, med = min(times), float(np.median(times))
        verdict = "ok" if med <= TARGET else "SLOW"
        print(f"{kind:<8} {len(pts):>8,} {best:>8.3f} {med:>9.3f} {TARGET:>9.1f} "
              f"{len(curve.control):>5} {(1 - g / b) * 100:>6.1f}  {verdict}")


if __name__ == "__main__":
    main()
