"""curveflow.nodes.geometry on clouds: resolution, ball counts, spaced subsets, the
curve-scale search and the noise estimates, against known spacing, σ and distributions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from curveflow.graph import InputError
from curveflow.nodes.geometry import (
    CHI_MEDIAN,
    ball_count,
    curve_scale,
    elongation,
    median_chi2,
    pca,
    quadratic_scatter,
    resolution,
    robust_spread,
    scatter_sigma,
    spaced_subset,
)


def _grid(m: int, h: float) -> np.ndarray:
    return np.stack(np.meshgrid(np.arange(m) * h, np.arange(m) * h), -1).reshape(-1, 2)


def _band(n: int, sigma: float, seed: int = 0, d: int = 2) -> np.ndarray:
    """n points around the unit-radius arc of 2 rad, Gaussian σ per normal direction."""
    rng = np.random.default_rng(seed)
    t = rng.uniform(0, 2, n)
    rad = 1 + rng.normal(0, sigma, n)
    pts = np.column_stack([rad * np.cos(t), rad * np.sin(t)])
    return pts if d == 2 else np.column_stack([pts, rng.normal(0, sigma, n)])


def test_resolution_exact_sampled_and_duplicates():
    g = _grid(30, 0.2)
    assert resolution(np.vstack([g, g[:100]])) == pytest.approx(0.2)
    assert resolution(g, sample=200, seed=3) == pytest.approx(0.2)
    assert resolution(g, sample=200, rng=np.random.default_rng(3)) == \
        resolution(g, sample=200, seed=3)
    with pytest.raises(InputError, match="two distinct points"):
        resolution(np.ones((5, 2)))
    with pytest.raises(InputError, match="two distinct points"):
        resolution(np.ones((5, 2)), sample=3)


def test_ball_count_matches_the_area_density():
    g = _grid(200, 0.01)  # 100 points per unit length, 10⁴ per unit area
    r = 0.1
    expect = math.pi * r * r * 1e4
    rng = np.random.default_rng(0)
    interior = g[(np.abs(g - 1.0) < 0.8).all(axis=1)]
    assert ball_count(interior, r, rng, probes=64) == pytest.approx(expect, rel=0.15)
    # counted on a capped subsample and scaled back
    assert ball_count(interior, r, rng, cap=5000) == pytest.approx(expect, rel=0.15)


def test_spaced_subset_keeps_one_point_per_cell():
    g = _grid(40, 0.1)  # 4 × 4 unit area
    idx = spaced_subset(g, 1.0, np.random.default_rng(0))
    cells = np.floor(g[idx] / 1.0)
    assert len(idx) == len(np.unique(cells, axis=0)) == 16
    assert np.all(np.diff(idx) > 0)
    with pytest.raises(InputError, match="cell size"):
        spaced_subset(g, 0.0, np.random.default_rng(0))


def test_pca_and_spread_of_a_line_with_an_outlier():
    t = np.linspace(-1, 1, 41)
    nb = np.column_stack([t, 0.01 * np.sin(37 * t)])[None]
    mu, w, v = pca(nb)
    np.testing.assert_allclose(mu[0], nb[0].mean(axis=0))
    assert w[0, 0] > w[0, 1] and abs(v[0, 0, 0]) == pytest.approx(1.0, abs=1e-3)
    outlier = nb.copy()
    outlier[0, 5] = [0.0, 3.0]
    plain, robust = pca(outlier)[1][0], robust_spread(outlier)[0]
    assert plain[1] > 100 * robust[1]  # the straggler no longer swamps λ₂
    el, flat = elongation(nb)
    assert el[0] > 50 and flat[0] == 1.0


@pytest.mark.parametrize("sigma", [0.005, 0.02])
def test_curve_scale_of_a_band_is_a_few_sigma(sigma):
    x = _band(20_000, sigma)
    found = curve_scale(x, np.random.default_rng(0))
    assert found.reached and found.trials[-1].elongation >= 2.5
    assert 2 * sigma < found.radius < 10 * sigma
    assert len(found.pool) <= len(x) and found.k in (6, 8, 12, 16, 24, 32, 48, 64, 96, 128,
                                                      192, 256)


def test_curve_scale_of_a_filled_square_is_not_reached():
    x = np.random.default_rng(0).random((4000, 2))
    found = curve_scale(x, np.random.default_rng(0))
    assert not found.reached and found.radius is not None
    assert all(t.elongation < 2.5 for t in found.trials)
    assert found.trials[-1].pool < 128  # halved until the pool ran out


def test_median_chi2_and_chi_median_against_scipy():
    assert median_chi2(2) == pytest.approx(stats.chi2.median(2), rel=0.015)
    for k in (3, 5, 17, 100):
        assert median_chi2(k) == pytest.approx(stats.chi2.median(k), rel=0.01)
    for k, m in CHI_MEDIAN.items():
        assert m == pytest.approx(stats.chi.median(k), abs=1e-4)


@pytest.mark.parametrize("d", [2, 3])
def test_quadratic_scatter_recovers_sigma_on_a_bend(d):
    sigma = 0.01
    x = _band(40_000, sigma, seed=1, d=d)
    x = x[np.argsort(np.arctan2(x[:, 1], x[:, 0]))]  # ordered along the arc
    w, stride = 20, 50  # blocks spanning ≈ 0.05 rad each: curvature is in the model
    start = np.arange(0, len(x) - w * stride, w * stride)
    rss, t = quadratic_scatter(x[start[:, None] + stride * np.arange(w)])
    assert t.shape == (len(start), w)
    assert scatter_sigma(rss, w, d) == pytest.approx(sigma, rel=0.1)
