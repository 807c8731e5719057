"""The shortcuts that make auto.fit's form comparison cheaper give the results of the
plain computation: fit.primitives measures the noise stride once (σ̂ and the noise
spread), and auto.fit tells it the analysis' loop decision instead of having it run
order_points' loop test again."""

from __future__ import annotations

from dataclasses import fields, is_dataclass
from typing import Any

import numpy as np
import pytest

import curveflow.nodes.primitives.nodes as prim_nodes
import curveflow.nodes.primitives.select as select
from curveflow.graph.expansion import run_fragment
from curveflow.graph.registry import REGISTRY
from curveflow.nodes.analyze.cloud import analyze_cloud
from curveflow.nodes.arch.synth import arch_sample
from curveflow.nodes.fit.bspline.noise import noise_and_stride
from curveflow.nodes.preprocess.order import goes_round, order_points
from curveflow.nodes.synth.clouds import synth_cloud
from curveflow.nodes.types import Points

AUTO = REGISTRY.get("auto.fit")


def _cornice(seed: int, sigma: float, n: int = 400) -> np.ndarray:
    pts, _ = synth_cloud("variable_density", dim=2, n=n, noise=sigma, seed=seed)
    return pts.xyz[order_points(pts.xyz)[0]]


SECTIONS = {
    "cornice σ 0.03": lambda: _cornice(82390, 0.03),
    "cornice σ 0.003": lambda: _cornice(82391, 0.003),
    "horseshoe arch": lambda: arch_sample("horseshoe", n=500, sigma=0.01, seed=82392).xyz,
    "ogee arch, outliers": lambda: arch_sample("ogee", n=500, sigma=0.005, outliers=0.03,
                                               seed=82393).xyz,
}


def _same(a: Any, b: Any) -> bool:
    """Bitwise equality of nested node outputs (arrays, dataclasses, mappings)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.shape == b.shape and a.dtype == b.dtype and bool(
            np.all((a == b) | (np.isnan(a) & np.isnan(b)) if a.dtype.kind == "f" else a == b))
    if is_dataclass(a) and not isinstance(a, type):
        return type(a) is type(b) and all(
            _same(getattr(a, f.name), getattr(b, f.name)) for f in fields(a))
    if hasattr(a, "items"):
        return hasattr(b, "items") and a.keys() == b.keys() and all(
            _same(v, b[k]) for k, v in a.items())
    if isinstance(a, list | tuple):
        return isinstance(b, list | tuple) and len(a) == len(b) and all(
            _same(x, y) for x, y in zip(a, b))
    return bool(a == b)


@pytest.mark.parametrize("name", ["cornice σ 0.03", "horseshoe arch"])
def test_noise_spread_with_the_stride_given_is_the_measured_one(name: str) -> None:
    xy = SECTIONS[name]()
    assert select.noise_spread(xy, noise_and_stride(xy)[1]) == select.noise_spread(xy)


def test_fit_primitives_measures_the_noise_stride_once(monkeypatch) -> None:
    # the σ̂ and the noise spread of the give-up test come from one noise_and_stride
    xy = _cornice(82394, 0.03)
    curves = AUTO.run(AUTO.params(form="free_form"), points=Points(xy, ordered=True))[
        "curves"]
    import curveflow.nodes.fit.bspline.noise as noise

    calls = []
    real = noise.noise_and_stride

    def counted(*args: Any, **kwargs: Any) -> Any:
        calls.append(len(args[0]))
        return real(*args, **kwargs)

    monkeypatch.setattr(noise, "noise_and_stride", counted)
    monkeypatch.setattr(prim_nodes, "noise_and_stride", counted)
    spec = REGISTRY.get("fit.primitives")
    out = spec.run(spec.params(closed=False), points=Points(xy, ordered=True),
                   rival=curves)
    assert "varies along the section" in out["report"]["skipped"][0]  # the give-up ran
    assert calls == [len(xy)]


@pytest.mark.parametrize("name", list(SECTIONS))
def test_auto_fit_passes_the_analysis_loop_decision_with_the_same_results(name: str
                                                                         ) -> None:
    xyz = SECTIONS[name]()
    pts = Points(xyz, ordered=True)
    exp = AUTO.expander(AUTO.params(), points=pts)
    prim = exp.nodes["prim_fit"]
    a = analyze_cloud(xyz, stored_ordered=True)
    assert prim["params"]["closed"] is a.closed is False
    # the plain computation: fit.primitives runs its own loop test on the same points,
    # and finds what the analysis found
    clean = xyz[a.inliers] if a.outlier_fraction else xyz
    assert goes_round(clean, clean) is False
    plain = {**exp.nodes, "prim_fit": {**prim, "params": {
        k: v for k, v in prim["params"].items() if k != "closed"}}}
    got = run_fragment(exp, {"points": pts}, AUTO)
    want = run_fragment(type(exp)(plain, exp.outputs, exp.values), {"points": pts}, AUTO)
    assert _same(got, want)


def test_ordered_points_flagged_closed_stay_closed_for_fit_primitives() -> None:
    # fit.primitives closes the chain of ordered points flagged closed whatever the loop
    # test says: auto.fit's explicit decision keeps that
    pts = Points(SECTIONS["horseshoe arch"](), ordered=True, closed=True)
    exp = AUTO.expander(AUTO.params(), points=pts)
    prim = exp.nodes["prim_fit"]
    assert prim["params"]["closed"] is True
    plain = {**exp.nodes, "prim_fit": {**prim, "params": {
        k: v for k, v in prim["params"].items() if k != "closed"}}}
    got = run_fragment(exp, {"points": pts}, AUTO)
    want = run_fragment(type(exp)(plain, exp.outputs, exp.values), {"points": pts}, AUTO)
    assert _same(got, want)


def _local_noise_all_blocks(xyz: np.ndarray, stride: int, window: int = 20,
                            blocks: int = 512) -> np.ndarray:
    """local_noise as it was first written: every stride's blocks at every centre."""
    from curveflow.nodes.fit.bspline.noise import _coherence, _running_median
    from curveflow.nodes.geometry import median_chi2, quadratic_scatter

    pts = np.asarray(xyz, dtype=np.float64)
    n, d = pts.shape
    w = int(min(window, n // 2))
    centre = np.unique(np.linspace(0, n - 1, min(n, blocks)).round().astype(np.int64))
    h = min(w // 2, (len(centre) - 1) // 2)
    rss = np.full(len(centre), np.nan)
    while stride > 1 and (w - 1) * stride >= n:
        stride //= 2
    while np.isnan(rss).any() and (w - 1) * stride < n:
        reach = (w - 1) * stride
        start = np.clip(centre - reach // 2, 0, n - 1 - reach)
        level, t = quadratic_scatter(pts[start[:, None] + stride * np.arange(w)])
        coherent = _running_median(_coherence(t), h) >= 0.9
        take = np.isnan(rss) & (coherent | ((w - 1) * 2 * stride >= n))
        rss[take] = level[take]
        stride *= 2
    s2 = _running_median(rss, h) / median_chi2((w - 3) * (d - 1))
    s2 = np.maximum(s2, 1e-24 * max(float(s2.max()), 1e-300))
    return np.interp(np.arange(n), centre, s2)


@pytest.mark.parametrize("seed", range(82370, 82376))
def test_local_noise_computes_only_the_blocks_it_reads(seed: int) -> None:
    # later strides fit blocks only at the centres still unset and the neighbours their
    # running median reads: the same σ̂ᵢ², bit for bit, as fitting them everywhere
    from curveflow.nodes.fit.bspline.noise import local_noise

    rng = np.random.default_rng(seed)
    for kind in ("variable_density", "open", "smooth_joints"):
        pts, _ = synth_cloud(kind, dim=2 + seed % 2, n=int(rng.integers(30, 1500)),
                             noise=float(rng.choice([0.003, 0.01, 0.03, 0.06])),
                             ordered=True, seed=seed)
        for stride in (1, 2, noise_and_stride(pts.xyz)[1]):
            assert np.array_equal(local_noise(pts.xyz, stride),
                                  _local_noise_all_blocks(pts.xyz, stride))


def _banded_from_sparse(mat: Any, pos: np.ndarray, width: int) -> np.ndarray:
    """Normal.build's banded storage as it was first written: from the sparse matrix's
    entries, its unknowns moved to ``pos``."""
    coo = mat.tocoo()
    i, j = pos[coo.row], pos[coo.col]
    keep = i <= j
    ab = np.zeros((width + 1, mat.shape[0]))
    np.add.at(ab, (width + i[keep] - j[keep], j[keep]), coo.data[keep])
    return ab


@pytest.mark.parametrize("closed", [False, True])
def test_normal_build_from_dense_products_is_the_sparse_one(closed: bool) -> None:
    # the banded normal equations taken off the dense BᵀB the RSS needs anyway: the same
    # bands, width, traces' factor and λ, bit for bit, as from the sparse products
    from scipy.sparse import csr_matrix

    from curveflow.nodes.fit.bspline.knots import control_abscissae, filled_knots
    from curveflow.nodes.fit.bspline.system import (
        Normal,
        _fold_order,
        _lower_root,
        design,
        penalty,
    )

    rng = np.random.default_rng(82377 + closed)
    for _ in range(40):
        p, n, d = int(rng.integers(1, 6)), int(rng.integers(12, 600)), int(rng.integers(2, 4))
        u = np.sort(rng.uniform(0.0, 1.5, n))
        if rng.random() < 0.3:  # a gap: merged spans, non-uniform abscissae
            u = u[(u < 0.4) | (u > 0.9)]
        t = filled_knots(u, int(rng.integers(p + 1, max(p + 2, len(u) // 3))), p, 1.5,
                         closed, 2)
        m = len(t) - p - 1 - (p if closed else 0)
        pen = penalty(m, closed, abscissae=control_abscissae(t, p, closed), period=1.5)
        b = design(u, t, p, m, closed)
        x = rng.standard_normal((len(u), d))
        for variance in (None, 0.01, rng.uniform(0.001, 0.1, len(u))):
            got = Normal.build(b, x, pen, closed, variance)
            a = csr_matrix(b.T @ b)
            ps = csr_matrix(pen * (a.diagonal().sum() / max(np.trace(pen), 1e-300)))
            pos = np.argsort(_fold_order(m, closed))
            both = (abs(a) + abs(ps)).tocoo()
            width = int(np.abs(pos[both.row] - pos[both.col]).max())
            assert got.ab_a.shape == (width + 1, m)
            assert np.array_equal(got.ab_a, _banded_from_sparse(a, pos, width))
            assert np.array_equal(got.ab_p, _banded_from_sparse(ps, pos, width))
            if variance is not None and np.ndim(variance):
                weighted = csr_matrix(b.multiply(variance[:, None]))
                assert np.array_equal(got.a_noise, (b.T @ weighted).toarray()[
                    np.ix_(got.order, got.order)])
                noise_band = _banded_from_sparse(csr_matrix(b.T @ weighted), pos, width)
                assert np.array_equal(got.root, _lower_root(noise_band))
