"""The quality floors of the paper's recommendations (issue 2/4), on fixed-seed clouds.

For each distribution type, the method (or chain) the paper recommends must reach
d% ≥ 80 and coverage% ≥ 75 and beat two generic smoothers — Savitzky–Golay (window 31,
order 3) and FITPACK's smoothing spline (s = n·(d − 1)·σ²) — given the same ordered
input.
Recommendations (paper §3, §4, Conclusions): Gravity for ordered point sets ("a higher
interactivity rate for organized sets"), Trend for closed, branching, variable-density
and hybrid (smoothly joined) clouds, each finished by a spline. The comparison with the
baselines is over four seeds, because FITPACK's result swings by ±6 d% from seed to seed
at this noise level while ours moves by ±2. Each type is asked twice: on its published
shape, and on four shapes drawn from its family (``shape_seed``), which no parameter was
set on.
"""

from __future__ import annotations

import numpy as np
import pytest

import curveflow  # noqa: F401
from curveflow.graph import REGISTRY
from curveflow.nodes.evaluate.baselines import savgol_baseline, splprep_baseline
from curveflow.nodes.evaluate.deviation import deviation
from curveflow.nodes.evaluate.nodes import as_polylines
from curveflow.nodes.synth.clouds import synth_cloud

SIGMA = 0.02


def run(name: str, **kw):
    spec = REGISTRY.get(name)
    params = {k: v for k, v in kw.items() if k in spec.params.model_fields}
    inputs = {k: v for k, v in kw.items() if k not in params}
    return spec.run(spec.params(**params), **inputs)


def trend_spline(pts):
    sk = run("method.trend", points=pts)["skeleton"]
    return run("fit.bspline", points=sk)["skeleton"]


def gravity_spline(pts):
    g = run("method.gravity", points=pts, preset="auto", mode="ordered")["points"]
    return run("fit.bspline", points=g)["skeleton"]


RECOMMENDED = {
    "open": gravity_spline,
    "closed": trend_spline,
    "smooth_joints": trend_spline,
    "branching": trend_spline,
    "angular": gravity_spline,
    "variable_density": trend_spline,
}
SEEDS = (0, 1, 2, 3)


def score(result, ref, pts) -> dict[str, float]:
    res_pts, lines = as_polylines(result)
    return deviation(res_pts, ref.branches, pts.xyz, lines)


@pytest.mark.parametrize("shaped", [False, True], ids=["published", "drawn"])
@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("kind", list(RECOMMENDED))
def test_recommended_method_reaches_floor_and_beats_baselines(kind, dim, shaped) -> None:
    # shaped: each seed's cloud also around a shape of its own (synth_cloud's
    # shape_seed): the type's proportions, radii, angles and orientation at random,
    # not the one shape the chains were developed on
    ours, savgol, splprep = [], [], []
    for seed in SEEDS:
        pts, ref = synth_cloud(kind, dim=dim, n=2000, noise=SIGMA, ordered=True, seed=seed,
                               shape_seed=seed if shaped else None)
        m = score(RECOMMENDED[kind](pts), ref, pts)
        assert m["d_percent"] >= 80, (seed, m)
        assert m["coverage_percent"] >= 75, (seed, m)
        ours.append(m["d_percent"])
        if kind != "branching":  # a tree has no single order: the baselines do not apply
            sg = savgol_baseline(pts.xyz, 31, 3, closed=pts.closed)
            sp = splprep_baseline(pts.xyz, SIGMA, closed=pts.closed)
            savgol.append(deviation(sg, ref.branches, pts.xyz)["d_percent"])
            splprep.append(deviation(sp, ref.branches, pts.xyz)["d_percent"])
    if savgol:
        assert np.mean(ours) > np.mean(savgol), (ours, savgol)
        assert np.mean(ours) > np.mean(splprep), (ours, splprep)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("kind", ["open", "smooth_joints", "angular"])
def test_fitted_ends_within_two_sigma_of_true_ends(kind, dim) -> None:
    pts, ref = synth_cloud(kind, dim=dim, n=2000, noise=SIGMA, seed=0)
    curves = run("fit.bspline", points=run("method.trend", points=pts)["skeleton"])["curves"]
    ends = np.array([c.evaluate(np.array(c.domain)) for c in curves]).reshape(-1, dim)
    for true_end in ref.ends:
        assert np.min(np.linalg.norm(ends - true_end, axis=1)) <= 2 * SIGMA


@pytest.mark.parametrize("dim", [2, 3])
def test_closed_curve_seam_is_continuous(dim) -> None:
    pts, _ = synth_cloud("closed", dim=dim, n=2000, noise=SIGMA, seed=0)
    (curve,) = run("fit.bspline", points=run("method.trend", points=pts)["skeleton"])["curves"]
    assert curve.closed
    a, b = curve.domain
    np.testing.assert_allclose(curve.evaluate(np.array([a])), curve.evaluate(np.array([b])),
                               atol=1e-9)
    np.testing.assert_allclose(curve.evaluate(np.array([a]), 1),
                               curve.evaluate(np.array([b]), 1), rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("dim", [2, 3])
def test_outliers_do_not_drag_the_curve(dim) -> None:
    pts, ref = synth_cloud("closed", dim=dim, n=2000, noise=SIGMA, outliers=0.05, seed=0)
    m = score(trend_spline(pts), ref, pts)
    clean = [i for i, o in enumerate(pts.attributes["outlier"]) if not o]
    b_clean = deviation(pts.xyz[clean], ref.branches, pts.xyz[clean])["B"]
    assert m["G"] < 0.25 * b_clean, m  # the curve stays in the band, far from outliers
    assert m["coverage_percent"] >= 75


@pytest.mark.parametrize("kind", list(RECOMMENDED))
def test_recommended_method_is_the_same_in_surveyors_coordinates(kind) -> None:
    # the same 2D section at UTM-like coordinates (eastings ≈ 5·10⁵, northings ≈ 4·10⁶
    # m) and in millimetres: the same scores (before 45bed03 Trend's auto radius read
    # the thickness from raw moments there: smooth_joints 93.7 → 0.7 d%)
    from dataclasses import replace

    pts, ref = synth_cloud(kind, dim=2, n=1000, noise=SIGMA, ordered=True, seed=86492)
    m = score(RECOMMENDED[kind](pts), ref, pts)
    off = np.array([512345.678, 4123456.789])
    for f in (lambda x: x + off, lambda x: 1000.0 * x):
        p2 = replace(pts, xyz=f(pts.xyz))
        r2 = replace(ref, branches=tuple(f(b) for b in ref.branches))
        m2 = score(RECOMMENDED[kind](p2), r2, p2)
        assert m2["d_percent"] == pytest.approx(m["d_percent"], abs=0.05), (m, m2)
        assert m2["coverage_percent"] == pytest.approx(m["coverage_percent"], abs=0.05)
