"""Speed of the Trend method (paper §3.1.3) on large synthetic clouds.

Run: ``python benchmarks/bench_trend.py``. Prints points, seconds and the target for a
100 000-point and a 1 000 000-point branching 3D cloud (targets: 3 s and 30 s on a
2-core machine), plus the skeleton found and d% / coverage% against the true curve, and
the CPU seconds of the process (``time.process_time``, less sensitive to the load of a
shared machine than the wall time), then the same for the 10,000-point section of
``bench_serve.py`` (a noisy arch, σ = 5 mm on a 1 m span) at the radii its edits use.

A speed-up must not change the results. ``--save FILE`` writes Trend's skeletons on a
fixed set of clouds (the synthetic kinds in 2D and 3D on four seeds, outliers, variable
density, thin loops, gaps bridged, a corner, the serve section at seven radii and, with
``--hbim``, the 39 sections of the HBIM vault demo) to an ``.npz``; ``--compare FILE``
recomputes them with the code checked out now and prints the largest coordinate
difference (and every case whose topology or bridges differ). Run ``--save`` on the
old commit, ``--compare`` on the new one.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Iterator

import numpy as np

from curveflow.nodes.evaluate.deviation import deviation
from curveflow.nodes.methods.trend import trend_skeleton
from curveflow.nodes.synth.clouds import synth_cloud

TARGETS = {100_000: 3.0, 1_000_000: 30.0}


def main() -> None:
    print(f"{'points':>10} {'seconds':>8} {'cpu s':>7} {'target':>7}  result")
    for n, target in TARGETS.items():
        pts, ref = synth_cloud("branching", dim=3, n=n, noise=0.02, seed=0)
        c0, t0 = time.process_time(), time.perf_counter()
        res = trend_skeleton(pts.xyz)
        dt, cpu = time.perf_counter() - t0, time.process_time() - c0
        m = deviation(res.vertices(), list(ref.branches), pts.xyz[::max(1, n // 20000)],
                      list(res.branches))
        ok = "ok" if dt <= target else "SLOW"
        print(f"{n:>10,} {dt:>8.2f} {cpu:>7.2f} {target:>7.1f}  {ok}: "
              f"{len(res.branches)} branches, {len(res.junctions)} junction(s), "
              f"d%={m['d_percent']:.1f}, coverage%={m['coverage_percent']:.1f}")
    section()


def arch_section(n: int = 10_000) -> np.ndarray:
    """(n, 2) float64: a noisy semi-elliptic arch section (half axes 0.5 and 0.35, σ =
    5 mm), the cloud of bench_serve.py."""
    rng = np.random.default_rng(0)
    t = np.sort(rng.uniform(0.15, np.pi - 0.15, n))
    return np.column_stack([0.5 * np.cos(t), 0.35 * np.sin(t)]) + rng.normal(0, 0.005, (n, 2))


def section(repeat: int = 3) -> None:
    """Trend on bench_serve's 10,000-point section, radius 0.03–0.06 (best of
    ``repeat`` per radius; the median over the radii is printed)."""
    xy = arch_section()
    wall, cpu = [], []
    for r in np.linspace(0.03, 0.06, 7):
        best = (np.inf, np.inf)
        for _ in range(repeat):
            c0, t0 = time.process_time(), time.perf_counter()
            trend_skeleton(xy, radius=float(r))
            best = min(best, (time.perf_counter() - t0, time.process_time() - c0))
        wall.append(best[0])
        cpu.append(best[1])
    print(f"{len(xy):>10,} {np.median(wall):>8.3f} {np.median(cpu):>7.3f}       -  "
          "bench_serve's section, radius 0.03–0.06 (median of 7 radii, best of "
          f"{repeat})")


def equivalence_cases(hbim: bool) -> Iterator[tuple[str, np.ndarray, dict]]:
    """(name, cloud, trend_skeleton keyword arguments) of the equivalence check."""
    for kind in ("open", "closed", "smooth_joints", "branching", "angular",
                 "variable_density"):
        for dim in (2, 3):
            for seed in range(4):
                pts, _ = synth_cloud(kind, dim=dim, n=2000, noise=0.02, seed=seed)
                yield f"{kind}/{dim}d/s{seed}", pts.xyz, {}
    for kind in ("branching", "closed", "open"):
        for dim in (2, 3):
            yield f"outliers/{kind}/{dim}d", synth_cloud(kind, dim=dim, outliers=0.05,
                                                         seed=0)[0].xyz, {}
    for n, dim, seed in [(800, 2, 3), (3000, 2, 0), (3000, 3, 1), (6000, 2, 2)]:
        pts, _ = synth_cloud("variable_density", dim=dim, n=n, noise=0.005, seed=seed)
        yield f"density/{n}/{dim}d/s{seed}", pts.xyz, {}
    for seed in range(4):
        pts, _ = synth_cloud("closed", dim=2, n=800, noise=0.005, seed=seed)
        yield f"thin-loop/s{seed}", pts.xyz, {}
    pts, ref = synth_cloud("closed", dim=2, n=3000, noise=0.005, seed=0)
    c = ref.branches[0][len(ref.branches[0]) // 3]
    holed = pts.xyz[np.linalg.norm(pts.xyz - c, axis=1) > 0.15]
    for b in (0.0, 0.2, 0.5):
        yield f"gap/bridge{b}", holed, {"bridge": b}
    rng = np.random.default_rng(1)
    floor = np.column_stack([np.linspace(0.2, 1.5, 700), rng.normal(0, 0.004, 700)])
    wall = np.column_stack([rng.normal(0, 0.004, 700), np.linspace(0.2, 1.5, 700)])
    yield "corner/bridge0.6", np.vstack([floor, wall]), {"bridge": 0.6}
    xy = arch_section()
    for r in np.linspace(0.03, 0.06, 7):
        yield f"serve/r{r:.3f}", xy, {"radius": float(r)}
    yield "serve/auto", xy, {}
    if hbim:
        from curveflow.graph import REGISTRY

        scan, sec = REGISTRY.get("synth.scan"), REGISTRY.get("preprocess.section")
        cloud = scan.run(scan.params(n=1_000_000, seed=0))["points"]
        out = sec.run(sec.params(origin=(0.5, 0, 0), normal=(1, 0, 0), thickness=0.1,
                                 spacing=0.5, count=39, empty="skip"), points=cloud)
        for label, s in zip(out["labels"], out["sections"]):
            yield f"hbim/{label}", s.xyz, {"radius": 0.25, "bridge": 1.2}


def skeletons(hbim: bool) -> dict[str, np.ndarray]:
    """Every equivalence case's result as named arrays (``case|field``)."""
    out: dict[str, np.ndarray] = {}
    for name, xyz, kw in equivalence_cases(hbim):
        res = trend_skeleton(xyz, **kw)
        out[f"{name}|nodes"], out[f"{name}|edges"] = res.nodes, res.edges
        out[f"{name}|radius"] = np.array([res.radius])
        out[f"{name}|bridges"] = np.asarray(res.info["bridges"], dtype=float)
        for i, (b, f) in enumerate(zip(res.branches, res.inferred)):
            out[f"{name}|branch{i}"], out[f"{name}|inferred{i}"] = b, f
    return out


def compare(path: str, hbim: bool) -> None:
    with np.load(path) as old:
        ref = {k: old[k] for k in old.files}
    new = skeletons(hbim)
    cases = sorted({k.split("|")[0] for k in new} & {k.split("|")[0] for k in ref})
    worst, bad = 0.0, []
    for case in cases:
        a = {k.split("|")[1]: v for k, v in new.items() if k.startswith(case + "|")}
        b = {k.split("|")[1]: v for k, v in ref.items() if k.startswith(case + "|")}
        if a.keys() != b.keys() or any(a[k].shape != b[k].shape for k in a) or \
                not np.array_equal(a["edges"], b["edges"]):
            bad.append(f"{case}: topology or vertex counts differ")
            continue
        if any(not np.array_equal(a[k], b[k]) for k in a if k.startswith("inferred")) or \
                len(a["bridges"]) != len(b["bridges"]):
            bad.append(f"{case}: bridges differ")
        d = max((float(np.abs(a[k] - b[k]).max(initial=0.0)) for k in a
                 if not k.startswith(("inferred", "edges"))), default=0.0)
        worst = max(worst, d)
        if d > 1e-9:
            bad.append(f"{case}: max |Δ| {d:.3g}")
    print(f"{len(cases)} cases compared: worst max |Δ| = {worst:.3g}"
          f"{'' if bad else ' (topology and bridges identical)'}")
    for line in bad:
        print("DIFFERS", line)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--save", metavar="FILE", help="write the equivalence results (.npz)")
    ap.add_argument("--compare", metavar="FILE", help="compare against a --save file")
    ap.add_argument("--hbim", action="store_true", help="also the 39 HBIM demo sections")
    args = ap.parse_args()
    if args.save:
        np.savez(args.save, **skeletons(args.hbim))
    elif args.compare:
        compare(args.compare, args.hbim)
    else:
        main()
