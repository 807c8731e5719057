"""The accuracy targets of benchmarks/bench_primitives.py on a small subset of fresh
seeds (not those of the published tables): arch sections whose truth is primitives, and
free-form sections against SciPy's make_smoothing_spline."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from curveflow.nodes.arch.synth import arch_sample

_spec = importlib.util.spec_from_file_location(
    "bench_primitives", Path(__file__).parents[1] / "benchmarks" / "bench_primitives.py")
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)


@pytest.mark.xfail(strict=True, reason=(
    "target d% ≥ 95 and coverage% ≥ 95 not reached, a data limit on each case: the "
    "true chain (its kinds, count and tangent joints, fitted by orthogonal-distance "
    "least squares to the true inliers from the true parameters) scores d%/coverage "
    "95.4/94.7 (semicircular, 1 %, 3 % outliers), 87.9/87.8 (lancet), 87.6/87.0 "
    "(three-centred) (2026-12-17). fit.primitives 91.4/90.8 (a jamb drawn as an arc, "
    "BIC 4.6 below the true chain's on the same points), 87.9/87.8 (the true chain), "
    "79.4/79.0 (one arc between corners, BIC 0.8 below the true chain's); "
    "make_smoothing_spline d% −813/63/50, coverage 76/62/59"))
@pytest.mark.parametrize(("kind", "rel", "out", "seed"), [
    ("semicircular", 0.01, 0.03, 61001),
    ("pointed_lancet", 0.005, 0.0, 61002),
    ("three_centred", 0.01, 0.0, 61003),
])
def test_primitives_reach_95_on_arch_sections(kind, rel, out, seed) -> None:
    s = arch_sample(kind, n=500, sigma=rel, outliers=out, seed=seed)
    row = bench.run_case({"label": kind, "kind": kind, "xyz": s.xyz,
                          "reference": [s.reference]}, primitives=True)
    assert row["d_prim"] >= 95 and row["c_prim"] >= 95, row
    assert row["form"] == "primitives", row


# Fresh free-form sections (seeds 71001–71006, never in the published table; densities
# 6× instead of the suites' 10×): auto.fit accurate against make_smoothing_spline.
FREE = [("variable_density", 2, 0.01, 400, 6.0), ("variable_density", 3, 0.005, 400, 6.0),
        ("variable_density", 2, 0.003, 400, 6.0), ("open", 3, 0.01, 400, None),
        ("smooth_joints", 3, 0.02, 400, None), ("closed", 3, 0.005, 400, None)]


def _free_rows() -> list[dict]:
    from curveflow.nodes.preprocess.order import order_points
    from curveflow.nodes.synth.clouds import synth_cloud

    rows = []
    for i, (kind, dim, noise, n, ratio) in enumerate(FREE):
        pts, ref = synth_cloud(kind, dim=dim, n=n, noise=noise, density_ratio=ratio,
                               seed=71001 + i)
        idx, _ = order_points(pts.xyz)
        rows.append(bench.run_case({"label": f"{kind}/{dim}D/σ={noise}", "kind": kind,
                                    "xyz": pts.xyz[idx], "reference": list(ref.branches)},
                                   primitives=False))
    return rows


def test_accurate_beats_the_automatic_smoothing_spline_on_free_form_sections() -> None:
    # the target (issue 12, item 6): +2 points of d% and of coverage% on average, never
    # more than 1 point below on any section (its 5× speed is measured by the benchmark,
    # never asserted: timings depend on the machine's load). Measured 2026-12-17 with
    # fit.choose_form's homoscedasticity test (the worn cornice σ = 0.003, primitives
    # chosen before at −13.1/−2.9, now the spline): d% +31.5, coverage +19.7 on
    # average, the worst section +0.1 / +5.8 (variable_density/2D σ = 0.003); it was
    # a strict xfail until then
    rows = _free_rows()
    dd = [r["d_auto"] - r["d_mss"] for r in rows]
    dc = [r["c_auto"] - r["c_mss"] for r in rows]
    assert sum(dd) / len(dd) >= 2 and sum(dc) / len(dc) >= 2, rows
    assert min(dd) >= -1 and min(dc) >= -1, rows


# The published benchmark's free-form sections still more than 1 point below SciPy
# (`python benchmarks/bench_primitives.py --part free`, main 487e323, 2026-12-18):
# auto − make_smoothing_spline d% / coverage%.
# variable_density/2D σ = 0.003 n = 400 passes since Trend's last pass fits the free ends'
# bend (d% −4.1 → −0.56, coverage +4.4 → +7.8; auto.fit 47.56 / 43.80 against SciPy's
# 48.12 / 36.01): no longer an xfail. Since order_points chains a sparse end in its own
# order (67d463e) the bench's input there differs within the noise: auto.fit the same,
# SciPy 44.1 / 31.5 (d% +3.4, coverage +12.3; main fb12e87, 2026-12-17).
BELOW_SCIPY = {
    "variable_density/2D/σ=0.03/n=400/out=0.0": "d% +61.6, coverage −14.5 (main 487e323; "
    "−19.4 before one point of its sparse tip became a stray of the stored order, −17.1 "
    "before a9e17ba's shrunk sparse fits, −18.2 before Trend's bent free ends): a "
    "data limit. The sparse crest's 16 points on x ∈ [−0.31, "
    "−0.15) lie −0.029 ± 0.009 off the truth (3.4 se; the synth is unbiased: 40,000 "
    "points of seed 81899 lie within 0.0015 of it all along), our curve "
    "−0.026, within the data's error everywhere; SciPy's GCV spline scribbles through "
    "them: on x < −0.15 it is 1.54 long against the truth's 0.40, G 0.035 against our "
    "0.020, and its R 0.009 against our 0.020 comes from crossing the truth "
    "(docs/results.md)",
    "variable_density/2D/σ=0.03/n=5000/out=0.01": "d% +130.6, coverage −1.9 (main 487e323; "
    "−1.6 before its strays became outliers of the stored order, −3.6 before Trend's "
    "bent free ends): SciPy's scribble crosses the truth (G 0.027 against our "
    "0.0022); ours loses at the sparse left end (the first 5 % of arc costs 1.1 points), "
    "placed by Trend's last pass on an end window 0.39 long from the inflection at the "
    "end to past the crest: line and quadratic both 0.022 off, the window's noise "
    "σ ≈ 0.046; a cubic correction shrunk by its t and Lepski's span rule were no "
    "better on 48 fresh cornices (docs/results.md)",
}


@pytest.mark.slow
@pytest.mark.parametrize("label", [
    pytest.param(label, marks=pytest.mark.xfail(strict=True, reason="measured " + why))
    for label, why in BELOW_SCIPY.items()])
def test_accurate_is_never_a_point_below_the_smoothing_spline_on_the_bench(label) -> None:
    """Issue 12 item 6, 'never more than 1 point below it on any case', on the bench's
    own sections that still missed it in the benchmark's last full run."""
    case = next(c for c in bench.free_cases() if c["label"] == label)
    row = bench.run_case(case, primitives=False)
    assert row["d_auto"] - row["d_mss"] >= -1 and row["c_auto"] - row["c_mss"] >= -1, row
