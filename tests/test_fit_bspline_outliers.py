"""fit.bspline on ordered points with spikes (src/nodes/fit/bspline/outliers.py and step 5
of fit_bspline): the curve follows the band, not the spikes; clean sequences take the
plain path; the leverages are the hat matrix's diagonal."""

from __future__ import annotations

import numpy as np
import pytest

from curveflow.nodes.evaluate.deviation import deviation
from curveflow.nodes.fit import nodes as fit_nodes
from curveflow.nodes.fit.bspline import curve as curve_module
from curveflow.nodes.fit.bspline import fit_bspline, sample_curve
from curveflow.nodes.fit.bspline.knots import uniform_knots
from curveflow.nodes.fit.bspline.outliers import guide_distances
from curveflow.nodes.fit.bspline.system import Normal, design, penalty
from curveflow.nodes.geometry import polyline_distance
from curveflow.nodes.synth.clouds import synth_cloud


def _scores(kind: str, dim: int, n: int, sigma: float, spikes: float, seed: int
            ) -> tuple[dict[str, float], object, object]:
    pts, ref = synth_cloud(kind, dim, n, sigma, outliers=spikes, ordered=True, seed=seed)
    curve = fit_bspline(pts.xyz, closed=pts.closed)
    s = sample_curve(curve, count=4000)
    line = np.vstack([s, s[:1]]) if curve.closed else s
    return deviation(s, list(ref.branches), pts.xyz, result_lines=[line]), curve, pts


@pytest.mark.parametrize(("kind", "dim", "n", "sigma", "spikes", "seed"), [
    ("open", 2, 600, 0.03, 0.06, 19),
    ("closed", 3, 1500, 0.01, 0.03, 12),
    ("smooth_joints", 2, 2500, 0.02, 0.10, 13),
    ("variable_density", 3, 900, 0.02, 0.01, 14),
])
def test_spiked_sequences_fit_the_band(kind: str, dim: int, n: int, sigma: float,
                                       spikes: float, seed: int) -> None:
    # fails on d43a6b2 (fit.bspline without outlier handling): d% there 47.5, -112.3,
    # -408.4 and -23.4 on these four clouds (coverage 71.4, 58.2, 57.9, 76.0)
    dev, curve, pts = _scores(kind, dim, n, sigma, spikes, seed)
    assert dev["d_percent"] > 80.0 and dev["coverage_percent"] > 80.0
    truth = pts.attributes["outlier"]
    assert 0 < curve.meta["outliers"] <= 1.2 * truth.sum()
    assert dev["hausdorff"] < 6.0 * sigma


def test_spiked_open_curve_covers_its_ends() -> None:
    pts, ref = synth_cloud("open", 2, 1200, 0.02, outliers=0.06, ordered=True, seed=21)
    curve = fit_bspline(pts.xyz)
    ends = curve.evaluate(np.array(curve.domain))
    truth = ref.branches[0][[0, -1]]
    assert np.linalg.norm(ends - truth, axis=1).max() < 3.0 * 0.02


def test_clean_sequence_takes_the_plain_path(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("a clean sequence was taken for one with spikes")

    monkeypatch.setattr(curve_module, "_without_outliers", refuse)
    for kind, dim in (("open", 2), ("closed", 3), ("smooth_joints", 3), ("variable_density", 2)):
        pts, _ = synth_cloud(kind, dim, 1500, 0.02, ordered=True, seed=31)
        assert fit_bspline(pts.xyz, closed=pts.closed).meta["outliers"] == 0


def test_noise_free_points_are_not_spikes() -> None:
    # exact points: σ̂ is round-off and the guide's chord error dwarfs it; no spike test
    s = np.linspace(0.0, 1.0, 800)
    x = np.column_stack([s, np.sin(3.0 * s), 0.2 * s ** 3])
    curve = fit_bspline(x)
    assert curve.meta["outliers"] == 0
    assert polyline_distance(curve.sample(2000), [x]).max() < 1e-4


def test_guide_distance_is_taken_where_the_point_sits() -> None:
    rng = np.random.default_rng(5)
    t = np.sort(rng.random(1000))
    x = np.column_stack([t, 0.01 * rng.standard_normal(1000)])
    x[300] = [0.8, 0.0]  # on the curve, but at the place of points 790-810 in it
    x[500] = [0.5, 0.2]  # 20σ off the curve where it sits
    d = guide_distances(x, False, 10)
    assert d[300] > 0.2 and d[500] > 0.15
    others = np.delete(d, [300, 500])
    assert np.median(others) < 0.01 and others.max() < 0.06


@pytest.mark.parametrize("closed", [False, True])
def test_leverage_is_the_hat_matrix_diagonal(closed: bool) -> None:
    rng = np.random.default_rng(7)
    n, m, p, length = 200, 12, 3, 1.0
    u = np.sort(rng.random(n)) * (0.999 if closed else 1.0)
    x = rng.standard_normal((n, 2))
    t = uniform_knots(m, p, length, closed)
    b = design(u, t, p, m, closed)
    pen = penalty(m, closed)
    system = Normal.build(b, x, pen, closed)
    lam = 0.3
    dense = b.toarray()
    scale = np.trace(dense.T @ dense) / np.trace(pen)
    hat = dense @ np.linalg.solve(dense.T @ dense + lam * scale * pen, dense.T)
    np.testing.assert_allclose(system.leverage(lam, b), np.diag(hat), rtol=1e-9, atol=1e-12)


def test_node_reports_the_points_left_out() -> None:
    pts, _ = synth_cloud("open", 2, 800, 0.02, outliers=0.05, ordered=True, seed=41)
    spec = fit_nodes.fit_bspline_node
    out = spec.run(spec.params(), points=pts)
    n_out = out["stats"].values["n_outliers"]
    assert n_out == fit_bspline(pts.xyz).meta["outliers"] > 0
    clean, _ = synth_cloud("open", 2, 800, 0.02, ordered=True, seed=41)
    assert spec.run(spec.params(), points=clean)["stats"].values["n_outliers"] == 0
