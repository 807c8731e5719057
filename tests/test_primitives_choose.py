"""fit.choose_form's test (curveflow.nodes.primitives.choose): the residual test on the
points, and the stray length, which catches a chain that fits every point but runs out
where there are no data."""

from __future__ import annotations

import numpy as np

from curveflow.nodes.primitives.choose import compare_forms
from curveflow.nodes.primitives.nurbs import chain_curve
from curveflow.nodes.primitives.pieces import Arc, Line

SIGMA = 0.01


def half_circle(n: int = 800, gap: tuple[float, float] | None = None, seed: int = 5
                ) -> np.ndarray:
    """Noisy points on the unit upper half circle (angles in a gap left out)."""
    rng = np.random.default_rng(seed)
    a = np.sort(rng.uniform(0, np.pi, n))
    if gap:
        a = a[(a < gap[0]) | (a > gap[1])]
    r = 1 + rng.normal(0, SIGMA, len(a))
    return np.c_[r * np.cos(a), r * np.sin(a)]


ARC = chain_curve([Arc(np.zeros(2), 1.0, 0.0, np.pi)])


def test_the_same_curve_as_the_spline_is_kept() -> None:
    c = compare_forms(half_circle(), [ARC], [ARC], SIGMA)
    assert c.primitives and c.stray_primitives == c.stray_spline == 0.0


def test_a_chain_that_spikes_out_where_there_are_no_points_is_turned_down() -> None:
    spike = chain_curve([Arc(np.zeros(2), 1.0, 0.0, np.pi), Line([-1, 0], [-1, 1.5]),
                         Line([-1, 1.5], [-1.0, 0.02])])
    c = compare_forms(half_circle(), [spike], [ARC], SIGMA)
    # it fits every point as well as the arc does: only the stray length tells
    assert c.rss_primitives <= c.rss_spline * c.bound
    assert not c.primitives
    assert c.stray_primitives > 2 and c.stray_spline == 0.0  # 2 × (1.5 − the 0.3 near the arc)
    assert "farther than" in c.reason()


def test_a_gap_both_forms_cross_is_no_reason_to_turn_the_primitives_down() -> None:
    pts = half_circle(gap=(1.2, 1.9))
    c = compare_forms(pts, [ARC], [ARC], SIGMA)
    assert c.primitives and c.stray_primitives > 0.4  # the gap, crossed by both


def test_a_chain_that_loops_within_the_noise_band_is_turned_down() -> None:
    # a small loop at the crown: every pass within the band, so neither the residual
    # nor the stray length sees it; its length does (2π·0.03 ≈ 0.19 more than the arc)
    loop = chain_curve([Arc(np.array([0.0, 1.0 - 0.03]), 0.03, 0.0, 2 * np.pi)])
    c = compare_forms(half_circle(), [ARC, loop], [ARC], SIGMA)
    assert c.rss_primitives <= c.rss_spline * c.bound
    assert c.stray_primitives <= c.stray_spline + 2 * c.stray_threshold
    assert not c.primitives
    assert c.length_primitives > c.length_points + 0.15
    assert "runs back over itself" in c.reason() or "loops" in c.reason()



def test_a_spline_that_runs_out_to_stray_points_is_no_reference() -> None:
    # the cleaning kept three stray points 0.3 beyond the arc's end, and the spline
    # runs out to them and back: the residual half counts them against the arc (their
    # 0.09 of squared distance each is ~3.5 × the arc's whole RSS), only the spline's
    # stray length tells which curve has no data under it
    pts = half_circle()
    stray = np.array([[1.3, 0.02], [1.31, 0.03], [1.29, 0.025]])
    pts = np.vstack([stray, pts])
    out = chain_curve([Line([1.3, 0.025], [1.3, 0.6]), Line([1.3, 0.6], [1.0, 0.0]),
                       Arc(np.zeros(2), 1.0, 0.0, np.pi)])
    c = compare_forms(pts, [ARC], [out], SIGMA)
    assert c.rss_primitives > c.rss_spline * c.bound  # the residual half alone: spline
    assert c.spline_strays and c.stray_spline > 0.5 and c.stray_primitives == 0.0
    assert c.primitives
    assert c.discounted and c.spline_only == 3 and "scattered points" in c.reason()
    # an arc that misses a stretch the points sample is still turned down
    c = compare_forms(pts, [chain_curve([Arc(np.zeros(2), 1.0, 0.0, np.pi / 2)])], [out],
                      SIGMA)
    assert not c.primitives


def test_a_stretch_only_the_straying_spline_reaches_still_counts() -> None:
    # ten consecutive points 0.3 out (a stretch, not strays): the residual half holds
    pts = half_circle()
    bump = np.c_[np.linspace(1.3, 1.31, 10), np.linspace(0.02, 0.05, 10)]
    pts = np.vstack([bump, pts])
    out = chain_curve([Line([1.3, 0.025], [1.3, 0.6]), Line([1.3, 0.6], [1.0, 0.0]),
                       Arc(np.zeros(2), 1.0, 0.0, np.pi)])
    c = compare_forms(pts, [ARC], [out], SIGMA)
    assert c.spline_strays and c.spline_only_run == 10
    assert not c.primitives and not c.discounted


def test_a_short_spike_is_turned_down_where_the_spline_crosses_no_gap() -> None:
    # a spike out of the band and back, its stray length between T/2 and 2T: allowed
    # where both forms cross a gap (the ends of a gap flip "farther than T" over ≤ T
    # each), not where the spline strays nowhere
    pts = half_circle()
    c0 = compare_forms(pts, [ARC], [ARC], SIGMA)
    t = c0.stray_threshold
    h = 1.6 * t  # the part farther than T: ≈ 2 × 0.6 T
    spike = chain_curve([Arc(np.zeros(2), 1.0, 0.0, np.pi), Line([-1, 0], [-1 - h, 0]),
                         Line([-1 - h, 0], [-1.0, 0.0])])
    c = compare_forms(pts, [spike], [ARC], SIGMA)
    assert c.stray_spline == 0.0 and 0.5 * t < c.stray_primitives < 2 * t
    assert c.rss_primitives <= c.rss_spline * c.bound and not c.primitives
    assert c.stray_allowance == 0.5 * t and "running out" in c.reason()
    # across a gap both cross, the same spike is within the 2T allowance (the length
    # test, 2h more than the points' curve, still turns it down)
    gap = half_circle(gap=(1.2, 1.9))
    c = compare_forms(gap, [spike], [ARC], SIGMA)
    assert c.stray_spline > 0 and c.stray_allowance == 2 * c.stray_threshold
    assert c.stray_primitives <= c.stray_spline + c.stray_allowance


def widening_half_circle(n: int = 800, widen: float = 3.0, seed: int = 80290
                         ) -> np.ndarray:
    """Noisy points on the unit upper half circle, in order, whose scatter grows from
    SIGMA to ``widen`` × SIGMA along it (a scan whose incidence grazes towards one end)."""
    rng = np.random.default_rng(seed)
    a = np.sort(rng.uniform(0, np.pi, n))
    r = 1 + rng.normal(0, 1, n) * SIGMA * (1 + (widen - 1) * a / np.pi)
    return np.c_[r * np.cos(a), r * np.sin(a)]


def test_block_variance_ratio_is_calibrated_and_sees_a_drifting_mean() -> None:
    from curveflow.nodes.primitives.choose import block_variance_ratio

    rng = np.random.default_rng(80291)
    # independent squared residuals of one variance: R ≈ χ²_{B−1}/(B − 1), above the
    # 3-standard-deviation bound rarely (here on none of 200 draws of 400 points)
    calm = [block_variance_ratio(rng.normal(0, 1, 400) ** 2) for _ in range(200)]
    assert sum(r > b for r, b, _ in calm) <= 2
    assert abs(np.mean([r for r, _, _ in calm]) - 1) < 0.1 and calm[0][2] == 20
    # the same with the scatter growing 3× along the sequence
    r, b, _ = block_variance_ratio((rng.normal(0, 1, 400) * np.linspace(1, 3, 400)) ** 2)
    assert r > b


def test_primitives_whose_scatter_widens_along_the_section_are_turned_down() -> None:
    # the right curve, fitting as well as the spline: only the scatter about it, 3×
    # wider at one end than at the other, says one σ̂ cannot have priced its pieces
    pts = widening_half_circle()
    c = compare_forms(pts, [ARC], [ARC], 2 * SIGMA)
    assert c.rss_primitives <= c.rss_spline * c.bound and c.stray_primitives == 0.0
    assert c.noise_varies and c.noise_ratio > c.noise_bound and not c.primitives
    assert "scatter about the primitives varies" in c.reason()
    assert c.to_json()["noise_varies"] is True
    # constant scatter about the same arc: kept
    c = compare_forms(widening_half_circle(widen=1.0), [ARC], [ARC], SIGMA)
    assert c.primitives and not c.noise_varies and c.noise_ratio < c.noise_bound


def test_fit_primitives_gives_up_before_the_search_where_the_scatter_widens() -> None:
    import pytest

    from curveflow.nodes.geometry import polyline_distance
    from curveflow.nodes.primitives.choose import curve_lines
    from curveflow.nodes.primitives.select import NoiseVaries, fit_primitives

    pts = widening_half_circle()
    rival = polyline_distance(pts, curve_lines([ARC]))
    with pytest.raises(NoiseVaries, match="varies along the section"):
        fit_primitives(pts, 2 * SIGMA, rival=rival)
    fit = fit_primitives(pts, 2 * SIGMA)  # no rival: fit.primitives itself still fits
    assert [p.kind for p in fit.pieces] == ["arc"]
    calm = widening_half_circle(widen=1.0)
    fit = fit_primitives(calm, SIGMA, rival=polyline_distance(calm, curve_lines([ARC])))
    assert [p.kind for p in fit.pieces] == ["arc"]


def test_the_give_up_comes_before_any_fit_when_the_noise_varies_about_both(monkeypatch
                                                                          ) -> None:
    import pytest

    import curveflow.nodes.primitives.select as select
    from curveflow.nodes.geometry import polyline_distance
    from curveflow.nodes.primitives.choose import curve_lines

    def no_fit(*args, **kwargs):
        raise AssertionError("the robust segmentation ran")

    pts = widening_half_circle()
    spread, limit = select.noise_spread(pts)
    assert spread > limit  # 3× wider at one end
    rival = polyline_distance(pts, curve_lines([ARC]))
    with monkeypatch.context() as m:
        m.setattr(select, "robust_segmentation", no_fit)
        with pytest.raises(select.NoiseVaries, match="about the free-form curve"):
            select.fit_primitives(pts, 2 * SIGMA, rival=rival)
    # a rival that misses a stretch of constant-noise points leaves a varying residual
    # too, but the points' own noise does not vary: the primitives are fitted
    calm = widening_half_circle(widen=1.0)
    assert select.noise_spread(calm)[0] < select.noise_spread(calm)[1]
    off = polyline_distance(calm, curve_lines([ARC]))
    off[300:420] += 2.5 * SIGMA
    fit = select.fit_primitives(calm, SIGMA, rival=off)
    assert [p.kind for p in fit.pieces] == ["arc"]
