"""Closed sections (column, pier, rib loop) get a closed chain of primitives: the last
piece ends where the first starts, the seam is a joint like the others (a corner or
tangent-continuous by the same test), placed at a real joint wherever the scan
starts; a full circle is one closed arc, an ellipse loop one closed ellipse."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from chain_checks import assert_jacobian_matches_differences

import curveflow.nodes  # noqa: F401
from curveflow.graph.registry import REGISTRY
from curveflow.nodes.arch.synth import sample_chain
from curveflow.nodes.primitives.chain import ChainSpec, _Problem, _sizes, initial_beta
from curveflow.nodes.primitives.pieces import Arc, EllipseArc, Line
from curveflow.nodes.primitives.select import fit_primitives
from curveflow.nodes.types import Points

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import itertools

import bench_primitives as bench


def _rounded_rect(w: float = 1.2, h: float = 0.8, r: float = 0.15) -> list:
    """Four lines and four quarter arcs, tangent at every joint (counter-clockwise)."""
    cs = [(w / 2 - r, h / 2 - r), (-w / 2 + r, h / 2 - r), (-w / 2 + r, -h / 2 + r),
          (w / 2 - r, -h / 2 + r)]
    out: list = []
    for k in range(4):
        arc = Arc(cs[k], r, k * np.pi / 2, np.pi / 2)
        nxt = Arc(cs[(k + 1) % 4], r, (k + 1) * np.pi / 2, np.pi / 2)
        out += [arc, Line(arc.end, nxt.start)]
    return out


def _d_shape(r: float = 0.6) -> list:
    """A half column against a wall: a semicircle and its flat face (two corners)."""
    arc = Arc([0.2, -0.1], r, -np.pi / 2, np.pi)
    return [arc, Line(arc.end, arc.start)]


def _loop_points(pieces, n, sigma, seed, start=0.37):
    """Noisy points along a closed chain, the stored order starting at fraction
    ``start`` of the loop (a scan begins anywhere), not flagged closed."""
    xy = sample_chain(pieces, n, sigma, np.random.default_rng(seed))
    return np.roll(xy, -int(start * n), axis=0)


def _fit(xy, **params):
    spec = REGISTRY.get("fit.primitives")
    out = spec.run(spec.params(**params), points=Points(xy, ordered=True))
    (curve,) = out["curves"]
    return curve, out["report"].data["branches"][0]


def _closes(curve) -> None:
    p = curve.pieces
    np.testing.assert_allclose(p[-1]["end"], p[0]["start"], atol=1e-12)
    for a, b in itertools.pairwise(p):
        np.testing.assert_allclose(a["end"], b["start"], atol=1e-12)
    a, b = curve.domain
    np.testing.assert_allclose(curve.evaluate(np.array([a])), curve.evaluate(np.array([b])),
                               atol=1e-12)


def test_full_circle_is_one_closed_arc() -> None:
    sigma = 0.004
    xy = _loop_points([Arc([1.0, -2.0], 0.7, 0.3, 2 * np.pi)], 800, sigma, 81190)
    curve, rep = _fit(xy)
    assert curve.closed and rep["closed"]
    (arc,) = curve.pieces
    assert arc["kind"] == "arc" and abs(arc["sweep"]) == pytest.approx(360.0)
    se = arc["stderr"]
    assert arc["radius"] == pytest.approx(0.7, abs=4 * se["radius"])
    np.testing.assert_allclose(arc["centre"], [1.0, -2.0], atol=4 * max(se["centre"]))
    _closes(curve)


def test_ellipse_loop_is_one_closed_ellipse() -> None:
    truth = EllipseArc([0.0, 0.5], 0.6, 0.35, 0.4, 0.0, 2 * np.pi)
    curve, _rep = _fit(_loop_points([truth], 1000, 0.003, 81191))
    assert curve.closed
    (e,) = curve.pieces
    assert e["kind"] == "ellipse" and abs(e["sweep"]) == pytest.approx(360.0)
    assert sorted(e["axes"]) == pytest.approx([0.35, 0.6], abs=0.01)
    _closes(curve)


@pytest.mark.parametrize("start", [0.0, 0.37, 0.81])
def test_d_shape_corners_at_both_joints_wherever_the_scan_starts(start) -> None:
    curve, rep = _fit(_loop_points(_d_shape(), 800, 0.004, 81192, start))
    assert sorted(p["kind"] for p in curve.pieces) == ["arc", "line"]
    assert rep["closed"] and rep["seam_corner"] and rep["corners"] == [True]
    arc = next(p for p in curve.pieces if p["kind"] == "arc")
    assert arc["radius"] == pytest.approx(0.6, abs=0.01)
    assert abs(arc["sweep"]) == pytest.approx(180.0, abs=2.0)
    _closes(curve)


@pytest.mark.parametrize("start", [0.05, 0.5])
def test_rounded_rectangle_is_tangent_all_round_seam_included(start) -> None:
    curve, rep = _fit(_loop_points(_rounded_rect(), 1200, 0.003, 81193, start))
    kinds = [p["kind"] for p in curve.pieces]
    assert len(kinds) == 8 and kinds.count("arc") == 4 and kinds.count("line") == 4
    assert rep["closed"] and rep["seam_corner"] is False and not any(rep["corners"])
    for p in curve.pieces:
        if p["kind"] == "arc":
            assert p["radius"] == pytest.approx(0.15, abs=0.02)
    _closes(curve)


def test_closed_false_keeps_an_open_chain_and_arches_stay_open() -> None:
    xy = _loop_points([Arc([0.0, 0.0], 0.5, 0.0, 2 * np.pi)], 600, 0.004, 81194)
    curve, rep = _fit(xy, closed=False)
    assert not curve.closed and not rep["closed"]
    from curveflow.nodes.arch.synth import arch_sample

    s = arch_sample("horseshoe", n=800, sigma=0.005, seed=81195)
    curve, rep = _fit(s.xyz)
    assert not curve.closed and not rep["closed"]


def test_one_piece_loop_counts_a_circles_parameters_and_its_jacobian_is_exact() -> None:
    arc = Arc([0.0, 0.0], 1.0, 0.2, 2 * np.pi)
    spec = ChainSpec(("arc",), (), closed=True)
    assert spec.n_params == 3  # centre, radius
    assert ChainSpec(("ellipse",), (), closed=True).n_params == 5
    xy = sample_chain([arc], 300, 0.01, np.random.default_rng(81196))
    beta = initial_beta(spec, [arc]) + 0.01
    assert_jacobian_matches_differences(_Problem(xy, spec, 2.0, _sizes(spec, 2.0)), beta)


def test_fit_primitives_closed_chain_is_closed_at_every_seam() -> None:
    xy = _loop_points(_d_shape(), 600, 0.005, 81197, 0.6)
    fit = fit_primitives(xy, 0.005, closed=True)
    assert fit.fit.spec.closed
    np.testing.assert_allclose(fit.pieces[-1].end, fit.pieces[0].start, atol=1e-12)


def test_auto_fit_closes_the_lead_measured_loop() -> None:
    """The failure measured on main df2212c: a closed section (σ = 0.03, 5 % outliers)
    drawn as an open line and two arcs with a 95° corner at the seam, d%/cov 69.0/70.7
    (form free_form: 84.1/84.2). Closed, it is one ellipse: measured 90.1/90.2."""
    from curveflow.nodes.preprocess.order import order_points
    from curveflow.nodes.synth.clouds import synth_cloud

    p, ref = synth_cloud("closed", dim=2, n=400, noise=0.03, outliers=0.05,
                         density_ratio=None, seed=80165)
    xyz = p.xyz[order_points(p.xyz)[0]]
    auto = REGISTRY.get("auto.fit")
    out = auto.run(auto.params(), points=Points(xyz, ordered=True))
    d, c = bench.score(bench._curve_lines(out["curves"]), list(ref.branches), xyz)
    assert out["report"].data["form"] == "primitives"
    (curve,) = out["curves"]
    assert curve.closed and [q["kind"] for q in curve.pieces] == ["ellipse"]
    assert d >= 88 and c >= 88, (d, c)


def test_the_analysis_closes_what_order_points_closes_and_keeps_arches_open() -> None:
    """An unordered sparse D-shape (σ = 0.003, 400 points) broke the analysis' skeleton
    at a sampling gap: called angular (open) while order_points found the loop, so
    fit.primitives closed it and the spline chain did not. The analysis now asks the
    same test (preprocess.order.goes_round); open sections stay open."""
    from curveflow.nodes.analyze.cloud import analyze_cloud
    from curveflow.nodes.arch.synth import arch_sample
    from curveflow.nodes.preprocess.order import order_points

    rng = np.random.default_rng(81723)
    xy = sample_chain(_d_shape(), 400, 0.003, rng)
    xy = xy[rng.permutation(len(xy))]
    a = analyze_cloud(xy)
    assert order_points(xy[a.inliers])[1] and a.closed and a.distribution == "closed"
    for kind, seed in (("horseshoe", 81760), ("pointed_equilateral", 81762)):
        s = arch_sample(kind, n=600, sigma=0.005, seed=seed)
        shuffled = s.xyz[np.random.default_rng(seed).permutation(len(s.xyz))]
        assert not analyze_cloud(shuffled).closed and not analyze_cloud(
            s.xyz, stored_ordered=True).closed


def test_auto_fit_closes_a_sparse_3d_loop_the_skeleton_broke() -> None:
    """Measured (seed 81799, closed/3D σ = 0.002, 300 points, unordered): the analysis
    called it open and the spline chain drew it open, d%/cov −333.0/−39.8; closed by
    the analysis it scores 77.9/77.9."""
    from curveflow.nodes.synth.clouds import synth_cloud

    pts, ref = synth_cloud("closed", dim=3, n=300, noise=0.002, seed=81799)
    auto = REGISTRY.get("auto.fit")
    out = auto.run(auto.params(), points=pts)
    d, c = bench.score(bench._curve_lines(out["curves"]), list(ref.branches), pts.xyz)
    assert all(cv.closed for cv in out["curves"]) and d >= 75 and c >= 75, (d, c)
