"""Outlier detection of ``analyze.cloud`` over 216 synthetic clouds: the six
distribution types × 2D/3D × {clean, 5 % uniform outliers} × σ ∈ {0.003, 0.01, 0.03}
× n ∈ {500, 2000, 8000}, seed 7. Prints the recall of the outliers farther than
max(0.1, 6σ) from the true curve and the inliers wrongly flagged.

Run: python benchmarks/sweep_outliers.py
"""

from __future__ import annotations

import itertools
import time

import curveflow  # noqa: F401
from curveflow.nodes.analyze.cloud import analyze_cloud
from curveflow.nodes.geometry import polyline_distance
from curveflow.nodes.synth.clouds import KINDS, synth_cloud


def main() -> None:
    found = far_total = wrong = inliers = 0
    t0 = time.perf_counter()
    for kind, dim, out, noise, n in itertools.product(
            KINDS, (2, 3), (0.0, 0.05), (0.003, 0.01, 0.03), (500, 2000, 8000)):
        pts, ref = synth_cloud(kind, dim=dim, n=n, noise=noise, outliers=out, seed=7)
        truth = pts.attributes["outlier"]
        far = truth & (polyline_distance(pts.xyz, list(ref.branches)) > max(0.1, 6 * noise))
        a = analyze_cloud(pts.xyz)
        if not a.data["is_curve"]:
            print(f"not a curve: {kind} {dim}D outliers={out} σ={noise} n={n}")
            continue
        flagged = ~a.inliers
        found += int((flagged & far).sum())
        far_total += int(far.sum())
        wrong += int((flagged & ~truth).sum())
        inliers += int((~truth).sum())
    print(f"far outliers found: {found} / {far_total} ({100 * found / far_total:.1f} %); "
          f"inliers flagged: {wrong} / {inliers} ({100 * wrong / inliers:.3f} %); "
          f"{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
