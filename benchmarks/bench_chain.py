"""The paper's recommended chain, Trend → Gravity → B-spline, on a 50,000-point
branching 3D cloud (target ≤ 1.4 s), and the same cloud through our Trend → B-spline;
side by side with pc-skeletor's Laplacian contraction when that package is installed
(``pip install --no-deps pc-skeletor mistree robust-laplacian``).

Run: python benchmarks/bench_chain.py
"""

from __future__ import annotations

import time

import numpy as np

import curveflow  # noqa: F401
from curveflow.graph import REGISTRY
from curveflow.nodes.evaluate.deviation import deviation
from curveflow.nodes.evaluate.nodes import as_polylines
from curveflow.nodes.synth.clouds import synth_cloud


def node(name: str, **kw):
    spec = REGISTRY.get(name)
    params = {k: v for k, v in kw.items() if k in spec.params.model_fields}
    return spec.run(spec.params(**params), **{k: v for k, v in kw.items() if k not in params})


def score(result, ref, pts) -> dict[str, float]:
    res, lines = as_polylines(result)
    return deviation(res, ref.branches, pts.xyz, lines)


def main() -> None:
    pts, ref = synth_cloud("branching", dim=3, n=50_000, noise=0.02, seed=0)
    node("method.trend", points=synth_cloud("branching", dim=3, n=2000)[0])  # warm-up
    t0 = time.perf_counter()
    sk = node("method.trend", points=pts)["skeleton"]
    t1 = time.perf_counter()
    g = node("method.gravity", points=pts, guide=sk, mode="guided", preset="auto")["skeleton"]
    t2 = time.perf_counter()
    fit = node("fit.bspline", points=g)["skeleton"]
    t3 = time.perf_counter()
    fit2 = node("fit.bspline", points=sk)["skeleton"]
    t4 = time.perf_counter()
    ours = t3 - t0
    m = score(fit, ref, pts)
    m2 = score(fit2, ref, pts)
    print(f"Trend → Gravity → B-spline, 50,000 points: {t3 - t0:.2f} s (trend {t1 - t0:.2f}, "
          f"gravity {t2 - t1:.2f}, spline {t3 - t2:.2f}; target ≤ 1.4 s)  "
          f"d% {m['d_percent']:.1f}, coverage {m['coverage_percent']:.1f}%")
    print(f"Trend → B-spline, 50,000 points: {t1 - t0 + t4 - t3:.2f} s  "
          f"d% {m2['d_percent']:.1f}, coverage {m2['coverage_percent']:.1f}%")
    try:
        import open3d as o3d
        from pc_skeletor import LBC
    except ImportError as exc:
        print(f"pc-skeletor not measured: {exc}")
        return
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array(pts.xyz)))
    t0 = time.perf_counter()
    lbc = LBC(point_cloud=pcd, down_sample=0.008)
    lbc.extract_skeleton()
    lbc.extract_topology()
    t1 = time.perf_counter()
    skel = np.asarray(lbc.contracted_point_cloud.points)
    theirs = deviation(skel, ref.branches, pts.xyz)
    print(f"pc-skeletor LBC: {t1 - t0:.2f} s  d% {theirs['d_percent']:.1f}, "
          f"coverage {theirs['coverage_percent']:.1f}%  (time ratio {(t1 - t0) / ours:.1f}× ours)")


if __name__ == "__main__":
    main()
