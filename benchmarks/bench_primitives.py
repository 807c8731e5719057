"""Primitives and the automatic fit against SciPy's automatic smoothing spline.

Run: ``python benchmarks/bench_primitives.py [--seeds 3] [--n 600]
[--part arch|free|both|timing] [--repeats 3] [--fresh-seed S]``

(a) **Arch sections** (truth made of primitives; :func:`curveflow.nodes.arch.synth.
    arch_sample`): every arch type, jambs included, σ = 0.5 % and 1 % of the span, 0 and
    3 % outliers, ordered, seeds 9000 + k. Each cloud is fitted by ``fit.primitives``,
    by ``auto.fit`` (goal accurate) and by SciPy's ``make_smoothing_spline`` (GCV,
    automatic) on the chord length of the same ordered points.
(b) **Free-form ordered sections** that no primitive fits: the clouds of
    :mod:`curveflow.nodes.synth.suites` (comparison and hard suites) whose true curve is
    neither planar primitives nor branching — the 2D worn cornice (variable density)
    and every 3D (non-planar) open, closed, smooth-joints and cornice curve — put in
    curve order by :func:`~curveflow.nodes.preprocess.order.order_points`; ``auto.fit``
    (accurate) against ``make_smoothing_spline`` on the same ordered points.
    ``--fresh-seed S`` draws the same sections from seeds S … S + 23 (comparison) and
    S + 100 … S + 207 (hard): the published seeds' figures checked on clouds no
    threshold was set on; ``--shapes`` draws each section around a shape of its own
    (``synth_cloud``'s ``shape_seed`` = its seed) instead of its type's published one.

(c) **Timing** (``--part timing``): ``fit_primitives`` alone (σ̂ given, so only the fit
    is timed) on ordered sections of every arch type per size n ∈ ``--sizes``
    (default 500, 1000, 2500, 5000 points), σ = 0.5 % of the span, 0 and 3 %
    outliers, ``--seeds`` seeds per type (7000 + k, the same at every size); median
    and largest seconds per size and outlier fraction, and the slowest case.

Scores: d% and coverage% of :func:`curveflow.nodes.evaluate.deviation.deviation`
(curves sampled at 4000 points), seconds per cloud (wall clock, same process; in part
(b) each method's fastest of up to ``--repeats`` calls, default 3, repeated while its calls
took under 1 s in all, the cloud analysis forgotten before each ``auto.fit`` call); part (b)
also prints every section's seconds and speed-up, and the load average before and after
(timings on a busy machine are noisy). Before parts (a) and (b) are timed, ``auto.fit``,
``fit.primitives`` and ``make_smoothing_spline`` run once on a cloud of neither part
(:func:`warm_up`), so no one-off first-call cost is charged to the first section; its
analysis is not kept for a bench section (the analysis cache is keyed by the cloud).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
from scipy.interpolate import make_smoothing_spline

import curveflow.nodes  # noqa: F401
from curveflow.graph.registry import REGISTRY
from curveflow.nodes.analyze.cloud import forget_analyses
from curveflow.nodes.arch.shapes import ARCH_TYPES
from curveflow.nodes.arch.synth import arch_sample
from curveflow.nodes.evaluate.deviation import deviation
from curveflow.nodes.preprocess.order import order_points
from curveflow.nodes.synth.clouds import synth_cloud
from curveflow.nodes.synth.suites import comparison_suite, hard_suite
from curveflow.nodes.types import Points

SAMPLES = 4000


def smoothing_spline(xyz: np.ndarray) -> np.ndarray:
    """SciPy's ``make_smoothing_spline`` (λ by GCV) of ordered points against their
    chord length, sampled at 4000 parameters: (4000, d)."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xyz, axis=0), axis=1))])
    keep = np.concatenate([[True], np.diff(s) > 1e-12 * s[-1]])
    spl = make_smoothing_spline(s[keep], xyz[keep])
    return spl(np.linspace(s[keep][0], s[keep][-1], SAMPLES))


def score(lines: list[np.ndarray], reference: list[np.ndarray], xyz: np.ndarray
          ) -> tuple[float, float]:
    d = deviation(np.vstack(lines), reference, xyz, lines)
    return float(d["d_percent"]), float(d["coverage_percent"])


def _curve_lines(curves: list) -> list[np.ndarray]:
    out = []
    for c in curves:
        s = c.sample(SAMPLES)
        out.append(np.vstack([s, s[:1]]) if c.closed else s)
    return out


def _timed(f: Any, repeats: int = 1, budget: float = 1.0,
           before: Any = None) -> tuple[Any, float]:
    """``f()`` and its fastest wall-clock seconds over up to ``repeats`` calls (timeit's
    rule: the minimum is the run least disturbed by the rest of the machine), repeated
    only while the calls so far took less than ``budget`` seconds in all; ``before()``
    runs untimed before each call (to forget what the previous call memoised)."""
    best, spent, out = np.inf, 0.0, None
    for _ in range(max(repeats, 1)):
        if before is not None:
            before()
        t = time.perf_counter()
        out = f()
        dt = time.perf_counter() - t
        best, spent = min(best, dt), spent + dt
        if spent >= budget:
            break
    return out, best


def warm_up() -> None:
    """Run ``auto.fit`` and SciPy's spline once, untimed, on a cloud of neither part (3D
    smooth joints, 400 points, seed 0), and ``fit.primitives`` on an arch of neither
    (seed 0)."""
    pts, _ = synth_cloud("smooth_joints", dim=3, n=400, noise=0.01, ordered=True, seed=0)
    arch = Points(arch_sample(ARCH_TYPES[0], n=400, sigma=0.005, seed=0).xyz, ordered=True)
    for name, cloud in (("auto.fit", pts), ("fit.primitives", arch)):
        node = REGISTRY.get(name)
        node.run(node.params(), points=cloud)
    smoothing_spline(pts.xyz)


def arch_cases(seeds: int, n: int, seed0: int = 9000) -> Iterator[dict[str, Any]]:
    k = 0
    for kind in ARCH_TYPES:
        for rel in (0.005, 0.01):
            for out in (0.0, 0.03):
                for _ in range(seeds):
                    s = arch_sample(kind, n=n, sigma=rel, outliers=out, seed=seed0 + k)
                    k += 1
                    yield {"label": f"{kind}/σ={rel:.1%}/out={out:.0%}/seed={seed0 + k - 1}",
                           "kind": kind, "xyz": s.xyz, "reference": [s.reference]}


def free_cases(fresh_seed: int | None = None, shapes: bool = False
               ) -> Iterator[dict[str, Any]]:
    """Part (b)'s free-form sections: the comparison and hard suites' ordered
    non-branching sections that are no arch (every kind but branching and angular; in
    2D only variable density), stored in :func:`order_points`' order. ``fresh_seed``:
    the same sections drawn from seeds fresh_seed … + 23 and fresh_seed + 100 … + 207
    instead of the suites' published ones; ``shapes``: each around a shape of its own
    (the suites' ``shapes``)."""
    first = ({}, {}) if fresh_seed is None else \
        ({"seed0": fresh_seed}, {"seed0": fresh_seed + 100})
    suites = (comparison_suite(**first[0], shapes=shapes), hard_suite(**first[1], shapes=shapes))
    for c in (*suites[0], *suites[1]):
        if c.kind == "branching" or (c.dim == 2 and c.kind != "variable_density") \
                or c.kind == "angular":
            continue
        idx, _ = order_points(c.points.xyz)
        yield {"label": c.label, "kind": f"{c.kind}/{c.dim}D", "xyz": c.points.xyz[idx],
               "reference": list(c.reference.branches)}


def run_case(case: dict[str, Any], primitives: bool, repeats: int = 1) -> dict[str, Any]:
    """Scores and seconds of one section; each method timed as in :func:`_timed`, with
    the cloud analysis forgotten before every ``auto.fit`` call, so each pays it."""
    xyz, ref = case["xyz"], case["reference"]
    pts = Points(xyz, ordered=True)
    row: dict[str, Any] = {"label": case["label"], "kind": case["kind"]}
    auto = REGISTRY.get("auto.fit")
    out, row["t_auto"] = _timed(lambda: auto.run(auto.params(), points=pts), repeats,
                                before=forget_analyses)
    row["d_auto"], row["c_auto"] = score(_curve_lines(out["curves"]), ref, xyz)
    row["form"] = out["report"].data.get("form", "spline")
    mss, row["t_mss"] = _timed(lambda: smoothing_spline(xyz), repeats)
    row["d_mss"], row["c_mss"] = score([mss], ref, xyz)
    if primitives:
        prim = REGISTRY.get("fit.primitives")
        out, row["t_prim"] = _timed(lambda: prim.run(prim.params(), points=pts))
        row["d_prim"], row["c_prim"] = score(_curve_lines(out["curves"]), ref, xyz)
    return row


def _table(rows: list[dict[str, Any]], methods: list[tuple[str, str]]) -> str:
    kinds = list(dict.fromkeys(r["kind"] for r in rows))
    head = "| case | " + " | ".join(f"{name} d% / cov% / s" for name, _ in methods) + " |"
    lines = [head, "|---|" + "---|" * len(methods)]
    for k in [*kinds, "**all**"]:
        sel = [r for r in rows if k == "**all**" or r["kind"] == k]
        cells = [f"{np.mean([r['d_' + m] for r in sel]):.1f} / "
                 f"{np.mean([r['c_' + m] for r in sel]):.1f} / "
                 f"{np.mean([r['t_' + m] for r in sel]):.2f}" for _, m in methods]
        lines.append(f"| {k} ({len(sel)}) | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _speed_table(rows: list[dict[str, Any]]) -> str:
    """Every section's auto.fit and make_smoothing_spline seconds and the speed-up
    (SciPy's seconds over auto.fit's; issue 12 asks ≥ 5× on each)."""
    lines = ["| section | auto.fit s | make_smoothing_spline s | speed-up |",
             "|---|---|---|---|"]
    for r in rows:
        v = r["t_mss"] / r["t_auto"]
        lines.append(f"| {r['label']} | {r['t_auto']:.3f} | {r['t_mss']:.3f} | "
                     f"{v:.1f}×{'' if v >= 5 else ' (< 5×)'} |")
    return "\n".join(lines)


def timing_rows(seeds: int, sizes: list[int], outliers: list[float], seed0: int = 7000
                ) -> list[dict[str, Any]]:
    """Seconds of ``fit_primitives`` per arch section (see (c) in the module docstring)."""
    from curveflow.nodes.primitives.select import fit_primitives

    rows = []
    for n in sizes:
        for out in outliers:
            for i, kind in enumerate(ARCH_TYPES):
                for j in range(seeds):
                    seed = seed0 + i * seeds + j  # the same seeds at every n and fraction
                    s = arch_sample(kind, n=n, sigma=0.005, outliers=out, seed=seed)
                    fit, t = _timed(lambda s=s: fit_primitives(s.xyz, 0.005))
                    rows.append({"n": n, "out": out, "kind": kind, "seed": seed, "t": t,
                                 "pieces": len(fit.pieces)})
                    print(f"  {kind} n={n} out={out:.0%} seed={seed}: {t:.2f} s, "
                          f"{len(fit.pieces)} pieces", flush=True)
    return rows


def _timing_table(rows: list[dict[str, Any]]) -> str:
    lines = ["| n | outliers | cases | median s | max s | slowest |", "|---|---|---|---|---|---|"]
    for n in dict.fromkeys(r["n"] for r in rows):
        for out in dict.fromkeys(r["out"] for r in rows):
            sel = [r for r in rows if r["n"] == n and r["out"] == out]
            if not sel:
                continue
            t = np.array([r["t"] for r in sel])
            worst = sel[int(np.argmax(t))]
            lines.append(f"| {n} | {out:.0%} | {len(sel)} | {np.median(t):.2f} | {t.max():.2f} "
                         f"| {worst['kind']} (seed {worst['seed']}) |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--n", type=int, default=600)
    ap.add_argument("--part", choices=["arch", "free", "both", "timing"], default="both")
    ap.add_argument("--sizes", default="500,1000,2500,5000")
    ap.add_argument("--outliers", default="0,0.03")
    ap.add_argument("--fresh-seed", type=int, default=None,
                    help="part (b): draw the free-form sections from these seeds on "
                         "(see free_cases) instead of the suites' published ones")
    ap.add_argument("--shapes", action="store_true",
                    help="part (b): each section around a shape of its own type's family")
    ap.add_argument("--repeats", type=int, default=3,
                    help="part (b): time each method up to this many times (while under "
                         "1 s in all) and keep its fastest")
    args = ap.parse_args()
    if args.part == "timing":
        import os

        print(f"load average before: {os.getloadavg()}")
        rows = timing_rows(args.seeds, [int(v) for v in args.sizes.split(",")],
                           [float(v) for v in args.outliers.split(",")])
        print("### (c) fit_primitives seconds per section\n")
        print(_timing_table(rows))
        print(f"\nload average after: {os.getloadavg()}")
        return
    warm_up()
    if args.part in ("arch", "both"):
        rows = [run_case(c, True) for c in arch_cases(args.seeds, args.n)]
        print("### (a) arch sections (truth: primitives)\n")
        print(_table(rows, [("fit.primitives", "prim"), ("auto.fit accurate", "auto"),
                            ("make_smoothing_spline", "mss")]))
        low = [r["label"] for r in rows if min(r["d_prim"], r["c_prim"]) < 95]
        print(f"\nfit.primitives below 95 on {len(low)} of {len(rows)}: {low}")
        print(f"auto.fit chose primitives on "
              f"{sum(r['form'] == 'primitives' for r in rows)} of {len(rows)}\n")
    if args.part in ("free", "both"):
        import os

        print(f"load average before: {os.getloadavg()}")
        rows = [run_case(c, False, args.repeats)
                for c in free_cases(args.fresh_seed, args.shapes)]
        seeds = ("the suites' seeds" if args.fresh_seed is None else
                 f"fresh seeds from {args.fresh_seed}") + (", fresh shapes" if args.shapes
                                                          else "")
        print(f"### (b) free-form ordered sections ({seeds})\n")
        print(_table(rows, [("auto.fit accurate", "auto"), ("make_smoothing_spline", "mss")]))
        dd = np.array([r["d_auto"] - r["d_mss"] for r in rows])
        dc = np.array([r["c_auto"] - r["c_mss"] for r in rows])
        speed = np.array([r["t_mss"] / r["t_auto"] for r in rows])
        print(f"\nauto − mss: d% mean {dd.mean():+.2f} (worst {dd.min():+.2f}), coverage "
              f"mean {dc.mean():+.2f} (worst {dc.min():+.2f}); speed-up median "
              f"{np.median(speed):.1f}× (min {speed.min():.1f}×); primitives chosen on "
              f"{sum(r['form'] == 'primitives' for r in rows)} of {len(rows)}")
        low = [(r, a, c, v) for r, a, c, v in zip(rows, dd, dc, speed)
               if min(a, c) < -1 or v < 5]
        print(f"\nbelow SciPy by > 1 point: {int(((dd < -1) | (dc < -1)).sum())}; "
              f"under 5× faster: {int((speed < 5).sum())}")
        for r, a, c, v in low:
            print(f"  {r['label']} ({r['form']}): d% {a:+.1f}, coverage {c:+.1f}, "
                  f"{v:.1f}× ({r['t_auto']:.2f} s against {r['t_mss']:.2f} s)")
        print("\n#### seconds per section (wall clock, same process)\n")
        print(_speed_table(rows))
        print(f"\nload average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
