"""The smoothing weight λ of the P-spline (src/nodes/fit/bspline/system.py): GCV against
the heteroscedastic C_p with the noise measured along the section (noise.local_noise),
scored against the λ that minimises the true error (the oracle)."""

from __future__ import annotations

import numpy as np
import pytest

from curveflow.nodes.fit.bspline.knots import uniform_knots
from curveflow.nodes.fit.bspline.noise import local_noise
from curveflow.nodes.fit.bspline.system import Normal, design, penalty

SIGMA = 0.02
LENGTH = 3.0
M = 60  # control points
SEEDS = range(12)


def _wave(u: np.ndarray) -> np.ndarray:
    return np.column_stack([LENGTH * u, 0.4 * np.sin(2 * np.pi * u)
                            + 0.15 * np.sin(5 * np.pi * u)])


def _section(seed: int, varying: bool, n: int = 600, ratio: float = 10.0
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An ordered 2D wave section: (n,) parameters u ∈ [0, 1], (n, 2) noisy points and
    (n,) true σᵢ. ``varying``: as the variable-density clouds, the point density falls by
    ``ratio`` along it while the noise width grows from 0.5σ to 1.5σ; else uniform
    density, constant σ."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(0.0, 1.0, n)
    a = np.log(ratio)
    u = np.sort(-np.log(1.0 - q * (1.0 - np.exp(-a))) / a if varying else q)
    truth = _wave(u)
    tangent = np.gradient(truth, axis=0)
    normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    sig = SIGMA * (0.5 + u if varying else np.ones(n))
    return u, truth + normal * (sig * rng.standard_normal(n))[:, None], sig


def _systems(u: np.ndarray, x: np.ndarray, variance: float | np.ndarray | None):
    t = uniform_knots(M, 3, LENGTH, False)
    b = design(u * LENGTH, t, 3, M, False)
    return Normal.build(b, x, penalty(M, False), False, variance), t


def _true_error(u: np.ndarray, x: np.ndarray, lam: float) -> float:
    """Mean squared distance of the fit from the true curve, uniformly along it."""
    system, t = _systems(u, x, None)
    s = np.linspace(0.0, 1.0, 3000)
    fit = design(s * LENGTH, t, 3, M, False) @ system.solve(lam)
    return float(np.mean(np.sum((fit - _wave(s)) ** 2, axis=1)))


def _oracle(u: np.ndarray, x: np.ndarray) -> float:
    grid = 10.0 ** np.arange(-6.0, 6.01, 0.05)
    return float(grid[int(np.argmin([_true_error(u, x, lam) for lam in grid]))])


@pytest.mark.parametrize("n", [600, 1500])
def test_local_noise_follows_a_width_that_changes_along_the_section(n: int) -> None:
    # measured: median σ̂ᵢ/σᵢ 0.94–1.06; growth from the dense third to the sparse one
    # 0.89–1.16 of the true (≈ 2.0)
    growth = []
    for seed in range(5):
        u, x, sig = _section(seed, varying=True, n=n)
        s2 = local_noise(x)
        assert s2.shape == (n,) and (s2 > 0).all()
        assert 0.85 < np.median(np.sqrt(s2) / sig) < 1.15, seed
        dense, sparse = u < 1 / 3, u > 2 / 3
        growth.append(np.sqrt(s2[sparse].mean() / s2[dense].mean()
                              / (sig[sparse] ** 2).mean() * (sig[dense] ** 2).mean()))
    assert min(growth) > 0.75 and max(growth) < 1.3 and 0.9 < np.mean(growth) < 1.1, growth


def test_one_sigma_per_point_is_mallows_cp() -> None:
    u, x, _ = _section(1, varying=False)
    scalar = _systems(u, x, SIGMA**2)[0]
    per_point = _systems(u, x, np.full(len(x), SIGMA**2))[0]
    assert np.allclose(scalar.a_noise, per_point.a_noise, rtol=1e-10, atol=1e-14)
    assert scalar.select(2) == pytest.approx(per_point.select(2), rel=1e-9)


def test_heteroscedastic_cp_picks_lambda_nearer_the_oracle_than_gcv() -> None:
    # the measured heteroscedastic C_p against GCV, where density and noise co-vary
    # (measured: mean |Δlog10 λ| to the oracle 0.35 against 0.74, true error 1.18× the
    # oracle's against 1.53×)
    off_gcv, off_cp, err_gcv, err_cp = [], [], [], []
    for seed in SEEDS:
        u, x, _ = _section(seed, varying=True)
        best = _oracle(u, x)
        lam_gcv = _systems(u, x, None)[0].select(2)
        lam_cp = _systems(u, x, local_noise(x))[0].select(2)
        off_gcv.append(abs(np.log10(lam_gcv / best)))
        off_cp.append(abs(np.log10(lam_cp / best)))
        e0 = _true_error(u, x, best)
        err_gcv.append(_true_error(u, x, lam_gcv) / e0)
        err_cp.append(_true_error(u, x, lam_cp) / e0)
    assert np.mean(off_cp) < 0.7 * np.mean(off_gcv), (off_cp, off_gcv)
    assert np.mean(err_cp) < 0.85 * np.mean(err_gcv), (err_cp, err_gcv)


def test_constant_noise_agrees_with_cp_at_the_true_sigma() -> None:
    # measured: |Δlog10 λ| ≤ 0.25 on every seed, 0.11 on average
    off = []
    for seed in SEEDS:
        u, x, _ = _section(seed, varying=False)
        lam_true = _systems(u, x, SIGMA**2)[0].select(2)
        lam_cp = _systems(u, x, local_noise(x))[0].select(2)
        off.append(abs(np.log10(lam_cp / lam_true)))
    assert max(off) <= 0.35 and np.mean(off) <= 0.15, off


def _deviation(curve, pts, ref) -> tuple[float, float]:
    from curveflow.nodes.evaluate.deviation import deviation

    line = curve.sample(4000)
    d = deviation(line, list(ref.branches), pts.xyz, [line])
    return d["d_percent"], d["coverage_percent"]


def test_fit_measures_the_noise_where_it_varies_and_beats_gcv(monkeypatch) -> None:
    # ordered variable-density clouds (density 10×, width 3× along): fit_bspline with
    # the rule against GCV alone (NOISE_SPREAD = ∞). Measured on these 16: d% higher on
    # every one (by 3.6 points or more), coverage +14.9 on average (+4.0 at worst)
    from curveflow.nodes.fit.bspline import curve as fit_curve
    from curveflow.nodes.synth.clouds import synth_cloud

    gain_d, gain_c = [], []
    for seed in range(8):
        for dim in (2, 3):
            pts, ref = synth_cloud("variable_density", dim=dim, n=600, noise=0.01,
                                   ordered=True, seed=100 + seed)
            d_rule, c_rule = _deviation(fit_curve.fit_bspline(pts.xyz), pts, ref)
            monkeypatch.setattr(fit_curve, "NOISE_SPREAD", float("inf"))
            d_gcv, c_gcv = _deviation(fit_curve.fit_bspline(pts.xyz), pts, ref)
            monkeypatch.undo()
            gain_d.append(d_rule - d_gcv)
            gain_c.append(c_rule - c_gcv)
    assert min(gain_d) > 0 and min(gain_c) > 0 and np.mean(gain_c) >= 5, (gain_d, gain_c)


@pytest.mark.parametrize("kind", ["open", "closed", "smooth_joints"])
def test_constant_noise_keeps_gcv(kind: str) -> None:
    from curveflow.nodes.fit.bspline.curve import _local_variance, _noise_variance
    from curveflow.nodes.fit.bspline.noise import noise_and_stride
    from curveflow.nodes.synth.clouds import synth_cloud

    for dim, n, seed in ((2, 100, 4), (2, 400, 5), (3, 1500, 6)):
        pts, _ = synth_cloud(kind, dim=dim, n=n, noise=0.01, ordered=True, seed=seed)
        x = pts.xyz - pts.xyz.mean(axis=0)
        stride = noise_and_stride(x)[1]
        v = _local_variance(x, np.arange(n), stride, drop_spikes=False)
        assert _noise_variance(v, np.arange(n), None, "auto") is None
        assert _noise_variance(v, np.arange(n), 0.01, "auto") == pytest.approx(1e-4)
