"""Trend's free ends: the end point and tangent fitted to an end window
(``regression.end_fit``) and Gravity's joints that stay put pass after pass."""

from __future__ import annotations

import numpy as np
import pytest

from curveflow.nodes.methods.gravity import gravity_guided
from curveflow.nodes.methods.trend import trend_skeleton
from curveflow.nodes.methods.trend.regression import end_fit, local_fits
from curveflow.nodes.synth.clouds import synth_cloud

SPAN = 0.3  # end window length (arc), fitted as u = arc / (1.5 · SPAN), as the refiner does


def _end_window(radius: float, n: int, sigma: float, rng: np.random.Generator):
    """Points of the last SPAN of a curve ending at the origin, heading along −x there:
    a circle of ``radius`` (np.inf: a straight line), noisy by ``sigma`` along the normal.
    Returns (rel, u)."""
    s = np.sort(rng.uniform(0.0, SPAN, n))
    if np.isinf(radius):
        p, nrm = np.column_stack([s, np.zeros(n)]), np.tile([0.0, 1.0], (n, 1))
    else:
        th = s / radius
        p = radius * np.column_stack([np.sin(th), 1.0 - np.cos(th)])
        nrm = np.column_stack([-np.sin(th), np.cos(th)])
    return p + nrm * rng.normal(0.0, sigma, (n, 1)), s / (1.5 * SPAN)


def _line_end(rel, u):
    coef, ok = local_fits(rel, u, np.array([0, len(u)]), False)
    assert ok[0]
    return coef[0, :2]


def test_end_fit_removes_the_bend_bias():
    # noise-free arc of radius 0.4 (the study's open arch at its ends): the line's end
    # point lies κL²/12 ≈ 19 mm off the curve, the end fit's within 10 % of that
    rel, u = _end_window(0.4, 400, 0.0, np.random.default_rng(81290))
    line, bent = np.linalg.norm(_line_end(rel, u)[0]), np.linalg.norm(end_fit(rel, u)[0])
    assert line > 0.01 and bent < 0.1 * line, (line, bent)
    t = end_fit(rel, u)[1]  # the tangent at the end, not the chord's direction
    assert abs(t[1]) / np.linalg.norm(t) < 0.02


@pytest.mark.parametrize(("radius", "most"), [(np.inf, 1.2), (0.4, 0.6)])
def test_end_fit_against_the_line_on_noisy_ends(radius, most):
    # σ = 0.02, 350 points. On a straight end the shrunk correction is noise only: the
    # positive-part gain adds E[(z² − 1)²/z²; z² > 1] ≈ 0.2 of its variance, itself
    # ≈ 1.25 × the line end's (a quadratic's end variance 9/n against a line's 4/n),
    # so RMS ≤ √1.25 ≈ 1.12 × the line's (measured 1.14 on these 60 draws; bound 1.2).
    # On a bend it takes the bias off: ≤ 0.6 × the line's
    rng = np.random.default_rng(81291)
    err = np.array([[np.linalg.norm(f(*w)[0]) for f in (_line_end, end_fit)]
                    for w in (_end_window(radius, 350, 0.02, rng) for _ in range(60))])
    rms = np.sqrt((err**2).mean(axis=0))
    assert rms[1] <= most * rms[0], rms


def test_end_fit_needs_points():
    rel, u = _end_window(0.4, 5, 0.0, np.random.default_rng(81292))
    assert end_fit(rel, u) is None


@pytest.mark.slow
@pytest.mark.parametrize("seed", [81244, 81245, 81246, 81247])
def test_gravity_corners_do_not_drift_with_the_passes(seed):
    # the joint's end lines are fitted to a stretch chosen once on the guide: measured
    # from the moved joint, a corner that moved out took in the rounded vertices beside
    # it and moved farther out on each pass (81245: 3.1 → 12.8 mm after 1 → 3 passes;
    # now 3.1 → 4.5)
    pts, _ = synth_cloud("angular", dim=2, n=2000, noise=0.02, seed=seed)
    guide = trend_skeleton(pts.xyz).branches
    corners = np.array([[-0.1, 0.25], [0.2, -0.25]])

    def worst(iterations: int) -> float:
        v = np.vstack(gravity_guided(pts.xyz, guide, preset="auto", iterations=iterations))
        return max(float(np.min(np.linalg.norm(v - c, axis=1))) for c in corners)

    first, third = worst(1), worst(3)
    assert third <= first + 0.25 * 0.02, (first, third)


@pytest.mark.xfail(strict=True, reason=(
    "measured 0.05, target 0.24: _Refiner.extend caps the gap at 0.5·r, which cuts a "
    "sparse end's ordinary gaps (λ < 12/r). Uncapped (gap > max(6/λ, 0.25·r)) on 48 "
    "fresh worn cornices (seeds 81800–81847) coverage 77.75 → 79.15, d% 79.67 → 80.08, "
    "but 3 worse by > 1 point (81839 d% −12.2) and the bench's vd/2D σ=0.003 n=400 "
    "d% 47.56 → 43.92 (SciPy 48.12); on the decision sample (seeds 82000–82095) 4 "
    "better / 4 worse by d% (82024 −563.6 → 59.6, 82000 48.05 → 39.47): not landed, "
    "docs/results.md"))
def test_a_sparse_free_end_reaches_where_its_data_stop():
    # a free end along +x sampled every 0.025 (λ = 40 per unit behind the end: a gap
    # longer than 6/λ = 0.15 is e⁻⁶ improbable), r = 0.25: an ordinary gap of 0.14
    # (3.5 spacings) before the last three points, then a stray point 0.36 ahead. The
    # end is the second last point before the stray plus 1/λ, 0.24; the gap capped at
    # 0.5·r = 0.125 cuts the last three and puts it at 0.05 (fresh cornice seed 81806,
    # variable_density/2D σ = 0.02 n = 400: its sparse end 0.1 short of the data's,
    # coverage 22.4 %, 63.1 % uncapped)
    from curveflow.nodes.methods.trend.refinement import _Refiner

    t = np.concatenate([np.linspace(-0.275, 0.0, 12), [0.025, 0.05, 0.19, 0.215, 0.24,
                                                           0.60]])
    x = np.column_stack([t, np.zeros_like(t)])
    ref = _Refiner(x, 0.25, 0.05, 8, 0.75, 0.7)
    end = ref.extend(np.zeros(2), np.array([1.0, 0.0]), x, 0.3)
    np.testing.assert_allclose(end, [0.24, 0.0], atol=1e-12)


def test_a_stubs_free_end_moves_at_most_r_per_pass():
    # fresh worn cornice seed 82024 (variable_density/2D σ = 0.003 n = 400): the first
    # pass cut a 0.06-long piece back to a 0.007-long stub, whose end line, fitted to
    # that stub's window, put its end point 0.23 ahead (≈ 9·r) on the next pass, 0.08
    # off the cloud (the spline through it: d% −563.6). A stub's free end now moves
    # at most r per pass
    from scipy.spatial import cKDTree

    from curveflow.nodes.preprocess.order import order_points

    pts, _ = synth_cloud("variable_density", dim=2, n=400, noise=0.003, seed=82024)
    idx, _ = order_points(pts.xyz)
    xyz = pts.xyz[idx]
    far = max(float(cKDTree(xyz).query(b)[0].max()) for b in trend_skeleton(xyz).branches)
    assert far < 0.03, far
