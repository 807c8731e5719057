"""auto.fit with primitives: goal 'accurate' keeps lines and arcs when they explain a
section within the noise, the spline otherwise; form 'primitives' / 'free_form' fix it;
the decision runs as graph nodes, so the explicit graph re-runs from the cache."""

from __future__ import annotations

import json

import numpy as np
import pytest

from curveflow.cli import main
from curveflow.graph import Graph
from curveflow.graph.registry import REGISTRY
from curveflow.nodes.arch.synth import arch_sample
from curveflow.nodes.types import Points

SPEC = REGISTRY.get("auto.fit")


@pytest.fixture(scope="module")
def arch():
    return Points(arch_sample("pointed_equilateral", n=700, sigma=0.005, seed=202).xyz,
                  ordered=True)


def test_accurate_uses_primitives_on_an_arch_and_says_why(arch) -> None:
    out = SPEC.run(SPEC.params(), points=arch)
    rep = out["report"]
    assert rep["form"] == "primitives" and rep["form_test"]["primitives"]
    assert all(c.pieces for c in out["curves"])
    assert "explain the section within the noise" in rep.text
    assert rep["primitives"][0]["pieces"]


def test_free_form_and_primitives_forms_are_fixed_by_the_param(arch) -> None:
    free = SPEC.run(SPEC.params(form="free_form"), points=arch)
    assert not any(c.pieces for c in free["curves"]) and "form_test" not in free["report"].data
    prim = SPEC.run(SPEC.params(form="primitives"), points=arch)
    assert prim["report"]["chain"] == "primitives" and prim["curves"][0].pieces


def test_a_free_form_section_keeps_the_spline() -> None:
    # a moulding of three waves: no handful of lines and arcs draws it
    rng = np.random.default_rng(31)
    x = np.sort(rng.uniform(0.0, 1.0, 800))
    xy = np.column_stack([x, 0.08 * np.sin(6 * np.pi * x) * (1 + x)])
    pts = Points(xy + 0.003 * rng.standard_normal(xy.shape), ordered=True)
    out = SPEC.run(SPEC.params(), points=pts)
    assert out["report"]["form"] == "spline"
    assert not any(c.pieces for c in out["curves"])
    assert "free-form spline" in out["report"].text


def test_fit_cli_graph_reruns_from_the_cache(tmp_path, capsys) -> None:
    f = tmp_path / "arch.xyz"
    np.savetxt(f, arch_sample("semicircular", n=600, sigma=0.005, seed=203).xyz,
               fmt="%.17g")
    g = tmp_path / "used.json"
    cache = tmp_path / "cache"
    assert main(["fit", str(f), "--goal", "accurate", "--graph", str(g), "--out",
                 str(tmp_path / "a.dxf"), "--cache-dir", str(cache)]) == 0
    assert "Form: primitives" in capsys.readouterr().out
    doc = json.loads(g.read_text())
    assert {d["type"] for d in doc["nodes"].values()} >= {"fit.primitives",
                                                          "fit.choose_form"}
    again = Graph.from_json(doc, base_dir=tmp_path).run(cache_dir=cache)
    assert again.executed == []
    assert main(["fit", str(f), "--form", "free_form", "--cache-dir", str(cache)]) == 0


def test_a_section_that_leaves_its_plane_gives_up_the_primitives_before_any_fit() -> None:
    # planar within the noise (RMS 0.018 from its plane ≤ 2σ̂) but rising out of it
    # by ±0.025: the planar chain misses what the 3D spline follows
    rng = np.random.default_rng(41)
    t = np.sort(rng.uniform(0.0, 1.0, 1200))
    xyz = np.column_stack([t, 0.3 * np.sin(np.pi * t), 0.025 * np.sin(2 * np.pi * t)])
    out = SPEC.run(SPEC.params(), points=Points(xyz + 0.01 * rng.standard_normal(xyz.shape),
                                                ordered=True))
    rep = out["report"]
    assert rep["form"] == "spline" and "form_test" not in rep.data
    assert "leave their plane systematically" in rep["reasons"][-1]


def test_a_section_planar_to_the_analysis_but_not_to_its_own_noise_keeps_the_spline() -> None:
    # the analysis calls this ogee 3D cloud planar within its σ̂; fit.primitives' own σ̂
    # of the ordered points does not (RMS 0.058 from the plane > 2 × 0.028): in the
    # form comparison that is no error, the spline is kept and the report says why
    from curveflow.nodes.preprocess.order import order_points
    from curveflow.nodes.synth.clouds import synth_cloud

    pts, _ = synth_cloud("smooth_joints", dim=3, n=1200, noise=0.03, seed=74023)
    idx, _ = order_points(pts.xyz)
    rep = SPEC.run(SPEC.params(), points=Points(pts.xyz[idx], ordered=True))["report"]
    assert rep["form"] == "spline" and "lines, arcs and ellipses are planar" in \
        rep["reasons"][-1]


@pytest.mark.parametrize(("outliers", "seed"), [(0.08, 86900), (0.0, 87212)])
def test_no_ellipse_curls_along_the_band_of_a_noisy_section(outliers, seed) -> None:
    # smooth_joints/2D σ 0.03, 400 points (fresh seeds). 86900, 8 % outliers: the length
    # the points sample came out 6.05 where the ogee is 1.05 long, and the pieces'
    # coverage check and choose_form's chain length test, measured against it, let an
    # elliptical arc sweep 286° round the outliers (auto.fit d% 41.0). 87212: with that
    # length right, an ellipse of semi-axes 8σ̂ and 2.6σ̂ swept 266° round the end of
    # its long axis, bending there with radius 0.9σ̂, out along the band and back (d%
    # 37.5)
    from curveflow.nodes.geometry import length
    from curveflow.nodes.primitives.choose import curve_lines
    from curveflow.nodes.synth.clouds import synth_cloud

    pts, ref = synth_cloud("smooth_joints", dim=2, n=400, noise=0.03, outliers=outliers,
                           ordered=True, seed=seed)
    auto = REGISTRY.get("auto.fit")
    out = auto.run(auto.params(), points=pts)
    drawn = sum(length(line) for line in curve_lines(out["curves"]))
    assert drawn <= 1.1 * length(ref.branches[0]), drawn
    for p in out["report"].data.get("primitives", [{}])[0].get("pieces", []):
        assert abs(p.get("sweep", 0.0)) < 180, p


def test_an_ellipses_tightest_bend_is_its_least_radius_of_curvature() -> None:
    from curveflow.nodes.primitives.pieces import EllipseArc

    f = np.linspace(0.0, 1.0, 200_001)
    for a, b, t0, sweep in [(0.215, 0.071, -40, -265.5), (0.5, 0.3, 10, 60),
                            (0.3, 0.5, -100, -120), (1.0, 0.2, 95, 170), (0.4, 0.4, 0, 30)]:
        e = EllipseArc(np.zeros(2), a, b, 0.3, np.radians(t0), np.radians(sweep))
        assert e.tightest_radius == pytest.approx(1 / np.abs(e.curvature(f)).max(), rel=1e-6)
