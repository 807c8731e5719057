"""The quality floors' recommended chains on fresh seeds, beside SciPy's smoothers.

Run: ``python benchmarks/bench_floors.py [--first-seed 88600] [--seeds 10] [--kinds ...]
[--shapes]``

``tests/test_quality_floors.py`` holds the paper's recommendation per distribution type
(Gravity on ordered sets, Trend otherwise, each finished by a spline) to d% ≥ 80 and
coverage% ≥ 75 on four fixed seeds (2,000 ordered points, σ = 0.02). This runs the
same chains (read from that test, their one home) on ``--seeds`` seeds from
``--first-seed`` — clouds no threshold was set on — and prints per type and dimension
the mean and worst d% and coverage% and how many clouds fall below each floor; beside
them, on the same ordered points, SciPy's ``make_smoothing_spline`` (λ by GCV, on the
chord length: benchmarks/bench_primitives.py's peer) and the floors' two baselines,
Savitzky–Golay (window 31, order 3) and FITPACK's ``splprep`` (s = n·(d − 1)·σ²), as
mean d%.
A branching cloud has no single order: its baselines are not run.

``--shapes``: each cloud is also drawn around a shape of its own — ``synth_cloud``'s
``shape_seed`` = the cloud's seed: the type's proportions, radii, angles and corner count
at random, in a random orientation — instead of the type's one published shape, on which
the chains and their parameters were developed.
"""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path

import numpy as np

from curveflow.nodes.evaluate.baselines import savgol_baseline, splprep_baseline
from curveflow.nodes.evaluate.deviation import deviation
from curveflow.nodes.synth.clouds import synth_cloud

_ROOT = Path(__file__).resolve().parents[1]


def _load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


floors = _load("test_quality_floors", _ROOT / "tests" / "test_quality_floors.py")
peer = _load("bench_primitives", _ROOT / "benchmarks" / "bench_primitives.py")


def rows(kind: str, dim: int, seeds: range, n: int, sigma: float, shapes: bool = False
         ) -> list[dict[str, float]]:
    """Per seed: the recommended chain's d% and coverage%, and each peer's d%; ``shapes``:
    each cloud around the shape drawn with its seed (``shape_seed``)."""
    out = []
    for seed in seeds:
        pts, ref = synth_cloud(kind, dim=dim, n=n, noise=sigma, ordered=True, seed=seed,
                               shape_seed=seed if shapes else None)
        m = floors.score(floors.RECOMMENDED[kind](pts), ref, pts)
        row = {"seed": seed, "d": m["d_percent"], "cov": m["coverage_percent"]}
        if kind != "branching":
            x = pts.xyz
            for name, line in (("mss", peer.smoothing_spline(x)),
                               ("savgol", savgol_baseline(x, 31, 3, closed=pts.closed)),
                               ("splprep", splprep_baseline(x, sigma, closed=pts.closed))):
                row[name] = deviation(line, ref.branches, x)["d_percent"]
        out.append(row)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--first-seed", type=int, default=88600)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--kinds", default=",".join(floors.RECOMMENDED))
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--sigma", type=float, default=floors.SIGMA)
    ap.add_argument("--shapes", action="store_true",
                    help="a fresh shape of the type per cloud (shape_seed = its seed)")
    args = ap.parse_args()
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    shapes = "fresh shapes (shape_seed = seed)" if args.shapes else "the published shapes"
    print(f"seeds {seeds.start}–{seeds.stop - 1}, n = {args.n}, σ = {args.sigma}, {shapes}\n")
    print("| type | chain d% mean / worst | below 80 | chain cov% mean / worst | below 75 "
          "| make_smoothing_spline d% mean / worst | savgol d% | splprep d% |")
    print("|---|---|---|---|---|---|---|---|")
    low = []
    for kind in args.kinds.split(","):
        for dim in (2, 3):
            r = rows(kind, dim, seeds, args.n, args.sigma, args.shapes)
            d, c = np.array([x["d"] for x in r]), np.array([x["cov"] for x in r])
            peers = "| – | – | – |" if kind == "branching" else (
                f"| {np.mean([x['mss'] for x in r]):.1f} / {min(x['mss'] for x in r):.1f} "
                f"| {np.mean([x['savgol'] for x in r]):.1f} "
                f"| {np.mean([x['splprep'] for x in r]):.1f} |")
            print(f"| {kind}/{dim}D | {d.mean():.1f} / {d.min():.1f} | {int((d < 80).sum())} "
                  f"| {c.mean():.1f} / {c.min():.1f} | {int((c < 75).sum())} " + peers,
                  flush=True)
            low += [f"{kind}/{dim}D seed {x['seed']}: {x['d']:.1f} / {x['cov']:.1f}"
                    for x in r if x["d"] < 80 or x["cov"] < 75]
    print("\nbelow a floor (d% / coverage%): " + ("; ".join(low) if low else "none"))


if __name__ == "__main__":
    main()
