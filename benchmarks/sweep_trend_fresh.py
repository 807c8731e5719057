"""Trend → fit_skeleton on a grid of fresh clouds around fresh shapes, to compare two
versions of the code cloud by cloud: the sweeps behind docs/results.md's "Ordered
sections of fresh shapes" and "Trend through outliers" (2026-12-18).

Each cloud: ``synth_cloud(kind, dim, n, noise, outliers, ordered, seed, shape_seed=seed)``
for every kind × dim (2, 3) × σ × n × seeds ``--first-seed`` … + ``--seeds`` − 1 ×
outlier fraction; Trend with its defaults (the Points' order flags passed), the spline
of ``fit_skeleton`` per branch, scored by ``evaluate.deviation`` on 2,000 even samples of
each curve (d% and coverage%).

Run: ``python benchmarks/sweep_trend_fresh.py OUT.json --first-seed 91300 --seeds 10
--kinds variable_density,open,angular,smooth_joints,closed --sigmas 0.01,0.02,0.03
--sizes 1000,600 [--unordered] [--outliers 0.02,0.08] [--against BEFORE.json]``.
With ``--against`` it prints what changed against an earlier run of the same grid (the
sums of the changes, how many clouds gained or lost more than a point, the worst and
the best, and each cloud that moved by more than a point of d% or two of coverage).
"""

from __future__ import annotations

import argparse
import itertools
import json
from concurrent.futures import ProcessPoolExecutor

import numpy as np


def score(case: list) -> list[float]:
    """[d%, coverage%] of one cloud of the grid (kind, dim, σ, n, seed, ordered, outliers)."""
    from curveflow.nodes.evaluate.deviation import deviation
    from curveflow.nodes.fit.bspline.skeleton import fit_skeleton
    from curveflow.nodes.methods.trend.skeleton import trend_skeleton
    from curveflow.nodes.synth.clouds import synth_cloud

    kind, dim, sigma, n, seed, ordered, outliers = case
    pts, ref = synth_cloud(kind, dim=dim, n=n, noise=sigma, outliers=outliers,
                           ordered=ordered, seed=seed, shape_seed=seed)
    res = trend_skeleton(pts.xyz, ordered=bool(pts.ordered), closed=bool(pts.closed))
    lines = [c.sample(2000) for c in fit_skeleton(res.branches, res.edges)]
    m = deviation(np.vstack(lines), ref.branches, pts.xyz, lines)
    return [float(m["d_percent"]), float(m["coverage_percent"])]


def compare(before: dict, after: dict) -> None:
    if before["cases"] != after["cases"]:
        raise SystemExit("the two runs are not of the same grid")
    a, b = np.array(before["res"]), np.array(after["res"])
    d = b - a
    for j, name in enumerate(("d%", "coverage%")):
        moved = np.abs(d[:, j]) > 1e-9
        print(f"{name}: mean {a[:, j].mean():.2f} → {b[:, j].mean():.2f}; changed "
              f"{moved.sum()} of {len(d)}, sum {d[:, j].sum():+.1f}; better by > 1: "
              f"{(d[:, j] > 1).sum()}, worse by > 1: {(d[:, j] < -1).sum()}; worst "
              f"{d[:, j].min():+.1f}, best {d[:, j].max():+.1f}")
    for case, x, y in zip(after["cases"], a, b):
        if abs(y[0] - x[0]) > 1 or abs(y[1] - x[1]) > 2:
            print(" ", case, f"{x[0]:.1f} / {x[1]:.1f} → {y[0]:.1f} / {y[1]:.1f}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--first-seed", type=int, default=91300)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--kinds", default="variable_density,open,angular,smooth_joints,closed")
    ap.add_argument("--sigmas", default="0.01,0.02,0.03")
    ap.add_argument("--sizes", default="1000,600")
    ap.add_argument("--outliers", default="0.0")
    ap.add_argument("--unordered", action="store_true")
    ap.add_argument("--against", help="an earlier run's JSON of the same grid")
    args = ap.parse_args()
    floats = lambda text: [float(v) for v in text.split(",")]  # noqa: E731
    cases = [[kind, dim, sigma, n, args.first_seed + i, not args.unordered, out]
             for kind, dim, sigma, n, i, out in itertools.product(
                 args.kinds.split(","), (2, 3), floats(args.sigmas),
                 [int(v) for v in args.sizes.split(",")], range(args.seeds),
                 floats(args.outliers))]
    with ProcessPoolExecutor() as ex:
        res = list(ex.map(score, cases, chunksize=4))
    run = {"cases": cases, "res": res}
    with open(args.out, "w") as f:
        json.dump(run, f)
    r = np.array(res)
    print(f"{len(cases)} clouds: d% mean {r[:, 0].mean():.2f}, coverage% mean "
          f"{r[:, 1].mean():.2f}; d% under 50: {(r[:, 0] < 50).sum()}")
    if args.against:
        with open(args.against) as f:
            compare(json.load(f), run)


if __name__ == "__main__":
    main()
