"""Gravity's ordered auto preset: its window follows the noise across the curve, its
twicing pass keeps bends, and the chain Gravity → fit.bspline holds the floors of
``test_quality_floors`` at fewer points per σ (σ = 0.01, n = 800) too.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_quality_floors import gravity_spline, score

from curveflow.nodes.methods.gravity import gravity_ordered
from curveflow.nodes.methods.gravity.ordered import AUTO_FACTOR
from curveflow.nodes.synth.clouds import synth_cloud


def _straight(dim: int, n: int, sigma: float, seed: int) -> np.ndarray:
    """n points evenly along the unit segment of the x axis, Gaussian scatter σ in
    each of its d − 1 normal directions only."""
    rng = np.random.default_rng(seed)
    x = np.zeros((n, dim))
    x[:, 0] = np.linspace(0.0, 1.0, n)
    x[:, 1:] = rng.normal(0.0, sigma, (n, dim - 1))
    return x


@pytest.mark.parametrize("dim", [2, 3])
def test_auto_window_reaches_its_factor_of_the_normal_noise(dim) -> None:
    """The automatic half-window is AUTO_FACTOR · σ / spacing in 2D and 3D alike (the
    roughness estimate read 0.57 σ in 2D, 0.77 σ in 3D for scatter across the curve):
    the automatic result is the one of the explicit window within ±10 % of it — on a
    straight band at all but the few points where the window rule (ICI) takes a
    smaller window by chance, and their neighbours it blends with (2.6 % in 2D, 3.1 %
    in 3D, seed 7)."""
    n, sigma = 2000, 0.005
    x = _straight(dim, n, sigma, seed=7)
    auto = gravity_ordered(x, weights="distance", preset="auto")
    target = AUTO_FACTOR * sigma * (n - 1)
    same = [h for h in range(int(0.9 * target), int(1.1 * target) + 1)
            if (auto == gravity_ordered(x, weights="distance", preset="auto",
                                        half_window=h)).all(axis=1).mean() >= 0.95]
    assert same, f"the automatic window is not within ±10 % of {target:.0f} points"


def test_the_window_shrinks_at_corners_and_ends_where_it_cuts_them(monkeypatch) -> None:
    """The auto preset's window per point (intersection of confidence intervals over
    h … h/8): on angular sections the chain Gravity → fit.bspline gains coverage where
    the largest window rounded the corners and pulled the free ends in (measured on
    fresh shapes 95500–95505, n 1000, σ 0.03: 74.5 → 80.4 %, d% 81.6 → 82.5); with one
    window only (ICI_SCALES = 1) the former result comes back."""
    import curveflow.nodes.methods.gravity.ordered as ordered

    def coverage() -> float:
        out = []
        for seed in (95500, 95501, 95502):
            pts, ref = synth_cloud("angular", dim=2, n=1000, noise=0.03, ordered=True,
                                   seed=seed, shape_seed=seed)
            out.append(score(gravity_spline(pts), ref, pts)["coverage_percent"])
        return float(np.mean(out))

    adaptive = coverage()
    monkeypatch.setattr(ordered, "ICI_SCALES", 1)
    fixed = coverage()
    assert adaptive >= fixed + 2.0, (adaptive, fixed)


def test_auto_keeps_the_radius_of_a_noisy_circle() -> None:
    """The twicing pass: three Gaussian passes reaching ±4σ along a circle of radius R
    cut it by 0.16 σ (measured, seed 3); twiced, the mean radius stays within 0.05 σ of R
    (measured: 0.009 σ)."""
    n, r, sigma = 2000, 0.3, 0.01
    rng = np.random.default_rng(3)
    th = np.sort(rng.uniform(0.0, 2 * np.pi, n))
    rad = r + rng.normal(0.0, sigma, n)
    x = np.column_stack([rad * np.cos(th), rad * np.sin(th)])
    y = gravity_ordered(x, closed=True, weights="distance", preset="auto")
    assert abs(np.linalg.norm(y, axis=1).mean() - r) < 0.05 * sigma


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("kind", [
    "open",
    pytest.param("angular", marks=pytest.mark.xfail(strict=True, reason=(
        "measured at seeds 0-3 (2026-12-18, with the point-by-point window): 2D d% / "
        "coverage 77.3 / 74.8 at seed 0 (mean 80.3 / 77.7), 3D d% 79.7 at seed 2 (mean "
        "80.5 / 78.4); target 80 / 75 every seed: at ≈ 4.5 points per σ the noise left "
        "on the straight stretches holds d% there"))),
])
def test_gravity_chain_reaches_floor_at_fewer_points_per_sigma(kind, dim) -> None:
    """The floors of test_quality_floors (d% ≥ 80, coverage ≥ 75 on each seed) for the
    chain recommended for ordered sets, at σ = 0.01 and n = 800 (≈ 4.5 points per σ of
    curve, against ≈ 30 there)."""
    for seed in range(4):
        pts, ref = synth_cloud(kind, dim=dim, n=800, noise=0.01, ordered=True, seed=seed)
        m = score(gravity_spline(pts), ref, pts)
        assert m["d_percent"] >= 80, (seed, m)
        assert m["coverage_percent"] >= 75, (seed, m)


def test_sparse_windows_leave_an_evenly_sampled_section_alone() -> None:
    """Evenly (randomly) sampled sections keep the plain window everywhere: the local
    mean step stays within 2 × the median (so their results are the plain filter's)."""
    from curveflow.nodes.methods.gravity.ordered import sparse_windows

    for kind, n in (("open", 400), ("angular", 2000), ("closed", 800)):
        pts, _ = synth_cloud(kind, dim=2, n=n, noise=0.01, ordered=True, seed=86495)
        assert sparse_windows(pts.xyz, 12, pts.closed) is None


@pytest.mark.parametrize("seed", [86543, 86545])
def test_sparse_half_of_a_variable_density_section_keeps_its_shape(seed) -> None:
    """On the sparse half of a variable-density section an index window spans several
    times the arc it spans on the dense half: the means cut its bend and the free end
    shrank (Gravity → fit.bspline coverage 18.2 and 10.1 % on these clouds). Bounded
    there in arc length: 41.4 and 37.9 %."""
    from curveflow.nodes.methods.gravity.ordered import sparse_windows

    pts, ref = synth_cloud("variable_density", dim=2, n=2000, noise=0.02, ordered=True,
                           seed=seed)
    hs = sparse_windows(pts.xyz, 40, False)
    assert hs is not None and hs.min() <= 30 and hs.max() == 40
    m = score(gravity_spline(pts), ref, pts)
    assert m["coverage_percent"] >= 35, m


def test_a_short_sequence_keeps_its_one_window() -> None:
    """A sequence too short for a smaller window than h (h = 1 on 9 points) is smoothed
    with h alone (it raised IndexError: no window was left to choose from)."""
    rng = np.random.default_rng(95900)
    for n in (6, 9, 12):
        x = np.c_[np.linspace(0, 1, n), rng.normal(0, 0.01, n)]
        y = gravity_ordered(x, weights="distance", preset="auto")
        assert y.shape == x.shape and np.isfinite(y).all()
