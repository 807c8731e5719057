"""The refinement's local fit on a sparse stretch: a window at its widest that still holds
few points must not pay the quadratic term's variance where the curve has no bend for it
to correct (regression.shrunk_local_fits)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from curveflow.nodes.methods.trend import trend_skeleton
from curveflow.nodes.methods.trend.refinement import _Refiner
from curveflow.nodes.methods.trend.regression import _tricube, shrunk_local_fits
from curveflow.nodes.synth.clouds import synth_cloud


def _line_se(u: np.ndarray, sigma: float) -> float:
    """Standard error of a tricube-weighted straight line's value at u = 0."""
    X = np.vander(u, 2, increasing=True)
    wt = _tricube(u)
    H = np.linalg.solve((X * wt[:, None]).T @ X, (X * wt[:, None]).T)
    return sigma * float(np.sqrt(np.sum(H[0] ** 2)))


def test_sparse_straight_stretch_fits_with_about_a_lines_error() -> None:
    # A straight stretch y = 0, 35 points per window at the 3·r cap (the sparse end of
    # variable_density/2D σ = 0.01, n = 800 in numbers: r = 0.034, 26–38 points).
    # The always-quadratic fit's value has ≈ 1.5 × the line's standard error there
    # (measured: the old always-quadratic fit 1.53, shrunk by its excess noise 1.35).
    r, sigma, step = 0.034, 0.01, 6 * 0.034 / 35
    errs, se = [], []
    for seed in range(8):
        rng = np.random.default_rng(seed)
        x = np.arange(0.0, 1.0, step) + rng.uniform(-0.3, 0.3, int(np.ceil(1.0 / step))) * step
        x = np.sort(x[(x >= 0) & (x <= 1)])
        cloud = np.column_stack([x, rng.normal(0.0, sigma, len(x))])
        ref = _Refiner(cloud, r, 0.25 * r, 300, 3 * r, 0.7)
        P = np.column_stack([np.arange(0.0, 1.0 + 1e-9, 0.25 * r), np.zeros(
            len(np.arange(0.0, 1.0 + 1e-9, 0.25 * r)))])
        [(Q, ws)] = ref.fit_pieces([(P, x, np.arange(len(x)), False, P)])
        inner = (P[:, 0] > 4 * r) & (P[:, 0] < 1 - 4 * r)
        assert np.allclose(ws[inner], 3 * r)
        errs.append(Q[inner, 1])
        se += [_line_se((x - c) / (3 * r), sigma) for c in P[inner, 0]]
    rms = float(np.sqrt(np.mean(np.concatenate(errs) ** 2)))
    assert rms <= 1.4 * float(np.sqrt(np.mean(np.square(se)))), (rms, np.mean(se))


def test_fully_shrunk_fit_is_the_line_with_the_quadratics_weights() -> None:
    # g = 0 (pure noise about a straight line, few points against the count): the
    # shrunk value A_q + γ₀·C is the weighted line's intercept, γ₀ from the quadratic's
    # moments, without a second fit. Uniform noise: no residual beyond 3 × the median,
    # so neither fit has outliers and the weights are the tricube's.
    rng = np.random.default_rng(7)
    u = np.sort(rng.uniform(-1, 1, 40))
    rel = np.column_stack([0.3 * u, rng.uniform(-0.01, 0.01, len(u))])
    got, ok = shrunk_local_fits(rel, u, np.array([0, len(u)]), 10_000)
    X = np.vander(u, 2, increasing=True)
    wt = _tricube(u)
    line = np.linalg.solve((X * wt[:, None]).T @ X, (X * wt[:, None]).T @ rel)[0]
    assert ok[0]
    np.testing.assert_allclose(got[0], line, rtol=0, atol=1e-12)


def test_an_end_line_through_a_point_far_off_leaves_the_end_in_place() -> None:
    # angular/3D σ = 0.03, n = 800: the last end window held 15 points, its line's
    # point lay 0.43 beyond the cloud's end (r = 0.18), and the passes ran the free end
    # out to x = 1.53 (the cloud ends at 0.55; trend → fit.bspline d% −1742)
    pts, _ = synth_cloud("angular", dim=3, n=800, noise=0.03, ordered=True, seed=85622)
    res = trend_skeleton(pts.xyz)
    far, _ = cKDTree(pts.xyz).query(np.vstack(res.branches))
    assert far.max() <= res.radius, (far.max(), res.radius)


def _end_band(gap: float, beyond: int, seed: int) -> tuple[np.ndarray, float]:
    """Points along the x axis from −0.2 to −0.1, 220 a unit length (jittered), then a
    gap and ``beyond`` more points at that spacing; and the x of the last point before
    the gap."""
    rng = np.random.default_rng(seed)
    x = np.arange(-0.2, -0.1, 1 / 220)
    x = np.concatenate([x, x[-1] + gap + np.arange(beyond) / 220])
    x = x + rng.uniform(-0.2, 0.2, len(x)) / 220
    return np.column_stack([x, rng.normal(0.0, 0.005, len(x))]), float(x[-beyond - 1])


def _extended(gap: float, beyond: int, seed: int) -> tuple[float, float]:
    """(the end's x after one extension from the last point before the gap, that x)."""
    cloud, before = _end_band(gap, beyond, seed)
    ref = _Refiner(cloud, 0.074, 0.25 * 0.074, 300, 3 * 0.074, 0.7)
    return float(ref.extend(np.array([before, 0.0]), np.array([1.0, 0.0]), cloud, 0.1)[0]
                 ), before


def test_a_run_of_points_beyond_a_gap_is_the_section_going_on() -> None:
    # A sparse, wide end: a gap of 7 spacings among the points near the end line and
    # 15 points beyond it (variable_density/3D σ = 0.02, n = 2000, seed 86819: the end
    # moved back by r a pass, 0.07 short). The end moves on past the gap (by r, the
    # most a pass moves it).
    for seed in range(4):
        end, before = _extended(7 / 220, 15, seed)
        assert end > before + 7 / 220, (seed, end, before)


def test_a_few_strays_beyond_a_gap_are_cut_off() -> None:
    for seed in range(4):
        end, before = _extended(0.03, 2, seed)
        assert abs(end - before) < 3 / 220, (seed, end, before)


def test_variable_density_sparse_end_reaches_the_cloud_end() -> None:
    pts, ref = synth_cloud("variable_density", dim=3, n=2000, noise=0.02, ordered=True,
                           seed=86819)
    res = trend_skeleton(pts.xyz, ordered=True)
    ends = np.vstack([res.branches[0][0], res.branches[0][-1]])
    true = np.vstack([ref.branches[0][0], ref.branches[0][-1]])
    gap = np.linalg.norm(ends[:, None] - true[None], axis=2).min(axis=1)
    assert gap.max() < 0.5 * res.radius, (gap, res.radius)
