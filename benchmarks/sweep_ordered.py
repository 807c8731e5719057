"""auto.fit on noisy ordered sections: how many the analysis refuses, how many take the
path along the stored order (``analyze/sequence.py``, chain ``gravity_ordered``) and
what those score against the true curve. Shapes drawn per seed (``shape_seed``), the
six distribution types × 2D/3D × σ ∈ {0.03, 0.04, 0.05} × n ∈ {1000, 3000} × 4 seeds.

Run: python benchmarks/sweep_ordered.py [--first-seed 95010] [--outliers 0.0]
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np

import curveflow  # noqa: F401
from curveflow.graph.errors import InputError
from curveflow.graph.registry import REGISTRY
from curveflow.nodes.evaluate.deviation import deviation
from curveflow.nodes.synth.clouds import KINDS, synth_cloud


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--first-seed", type=int, default=95010)
    ap.add_argument("--outliers", type=float, default=0.0)
    args = ap.parse_args()
    auto = REGISTRY.get("auto.fit")
    t0 = time.perf_counter()
    print(f"{'cell':28s} refused  along order   d%  (min)   coverage (min)")
    for kind, dim, sigma in itertools.product(KINDS, (2, 3), (0.03, 0.04, 0.05)):
        refused, scores = 0, []
        for n, seed in itertools.product((1000, 3000), range(args.first_seed,
                                                             args.first_seed + 4)):
            pts, ref = synth_cloud(kind, dim=dim, n=n, noise=sigma, outliers=args.outliers,
                                   ordered=True, seed=seed, shape_seed=seed)
            try:
                out = auto.run(auto.params(), points=pts)
            except InputError:
                refused += 1
                continue
            if out["report"]["chain"] == "gravity_ordered":
                lines = [c.sample(400) for c in out["curves"]]
                d = deviation(np.vstack(lines), list(ref.branches), pts.xyz, lines)
                scores.append((d["d_percent"], d["coverage_percent"]))
        if refused or scores:
            s = np.array(scores).reshape(-1, 2)
            cell = f"{kind} {dim}D σ {sigma}"
            txt = (f"{s[:, 0].mean():5.1f} ({s[:, 0].min():5.1f})  {s[:, 1].mean():5.1f} "
                   f"({s[:, 1].min():5.1f})") if len(s) else ""
            print(f"{cell:28s} {refused:4d}/8  {len(s):4d}/8      {txt}", flush=True)
    print(f"{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
