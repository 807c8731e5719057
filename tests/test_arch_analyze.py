"""analyze.arch: the arch type and its numbers, against the exact constructions of
nodes/arch/shapes.py (any position and orientation, with and without jambs) and on
noisy synthetic sections fitted with primitives."""

from __future__ import annotations

import json

import numpy as np
import pytest

from curveflow.graph import REGISTRY
from curveflow.nodes.arch.classify import _rotate, analyze_arch
from curveflow.nodes.arch.shapes import ARCH_TYPES, arch_pieces, with_jambs
from curveflow.nodes.arch.synth import arch_sample
from curveflow.nodes.primitives.nurbs import chain_curve
from curveflow.nodes.primitives.pieces import Arc, Line
from curveflow.nodes.types import Frame, Points

SHAPES = {  # non-default shape parameters of every type
    "segmental": {"rise": 0.22}, "horseshoe": {"rise": 0.62},
    "pointed_equilateral": {}, "pointed_lancet": {"ratio": 1.8}, "pointed_drop": {"ratio": 0.62},
    "three_centred": {"rise": 0.38, "r1": 0.15}, "four_centred": {"rise": 0.25, "phi": 50.0},
    "elliptical": {"rise": 0.28}, "ogee": {"phi": 55.0, "psi": 15.0}, "semicircular": {},
}


def _moved(pieces, theta: float, shift) -> list:
    out = []
    for p in (_rotate(q, theta) for q in pieces):
        if isinstance(p, Line):
            out.append(Line(p.start + shift, p.end + shift))
        elif isinstance(p, Arc):
            out.append(Arc(p.centre + shift, p.radius, p.start_angle, p.sweep))
        else:
            from dataclasses import replace
            out.append(replace(p, centre=p.centre + shift))
    return out


@pytest.mark.parametrize("kind", ARCH_TYPES)
@pytest.mark.parametrize("jambs", [0.0, 0.4])
def test_exact_arches_of_every_type_in_any_position(kind, jambs) -> None:
    span, theta, shift = 3.2, 2.1, np.array([10.0, -4.0])
    pieces = arch_pieces(kind, span, **{k: (v * span if k in ("rise", "r1") else v)
                                        for k, v in SHAPES[kind].items()})
    chain = with_jambs(pieces, jambs * span) if jambs else pieces
    moved = _moved(chain, theta, shift)
    up = np.array([-np.sin(theta), np.cos(theta)])
    for given in (up, None):  # told, and found from the curvature
        a = analyze_arch(moved, sigma=1e-3 * span, up=given)
        assert a.data["type"] == kind, a.text
        assert a.data["span"] == pytest.approx(span, rel=1e-9)
        top = max(p.point(np.linspace(0, 1, 4001))[:, 1].max() for p in pieces)
        assert a.data["rise"] == pytest.approx(top, rel=1e-5)
        left = _rotate(Line(pieces[0].start, pieces[0].start), theta).start + shift
        assert np.allclose(a.data["springings"][0], left, atol=1e-9 * span) or \
            np.allclose(a.data["springings"][1], left, atol=1e-9 * span)
        roles = [p["role"] for p in a.data["pieces"]]
        assert roles.count("jamb") == (2 if jambs else 0)
        assert roles.count("arch") == len(pieces)
    json.dumps(a.data)


def test_not_an_arch_is_unknown_with_the_reason() -> None:
    lines = [Line([0, 0], [0, 1]), Line([0, 1], [1, 1])]
    a = analyze_arch(lines, 0.01)
    assert a.data["type"] == "unknown" and "no arc" in a.data["reason"]
    tilted = [Arc([0, 0], 1.0, np.pi, -np.pi * 0.9)]  # springings at different heights
    a = analyze_arch(tilted, 1e-3, up=[0, 1])
    assert a.data["type"] == "unknown" and "level" in a.data["reason"]


def test_report_of_an_exact_curve_with_pieces_in_a_section_frame(tmp_path) -> None:
    """A primitives curve in a vertical section frame (u = ŷ, v = ẑ): 'up' is world Z."""
    frame = Frame(np.array([0.5, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 0, 1.0]))
    pieces = _moved(with_jambs(arch_pieces("segmental", 4.0, rise=1.0), 2.0), 0.0,
                    np.array([0.0, 3.0]))
    curve = chain_curve(pieces, frame=frame)
    spec = REGISTRY.get("analyze.arch")
    out = spec.run(spec.params(), section=curve, layer="section_000::vault")
    r = out["report"]
    assert r["type"] == "segmental" and r["up_from"].startswith("world +Z")
    assert r["span"] == pytest.approx(4.0) and r["rise"] == pytest.approx(1.0)
    assert r["springings"][0][1] == pytest.approx(3.0)
    assert out["layers"] == ["section_000::arch"]
    export = REGISTRY.get("export.reports")
    written = export.run(export.params(path=str(tmp_path / "a.json")), reports=[r],
                         layers=["section_000::vault"])
    assert written["report"].summary().startswith("1 reports: section_000: segmental")


NOISY = [("semicircular", True),
         pytest.param("pointed_lancet", False, marks=pytest.mark.xfail(
             strict=True, reason="measured (pointed model, BIC): radius 1.45 % and "
             "centre 2.76 % of the span off (radius/span 1.8, arcs of 33°, 600 points; the "
             "radius's own standard error is 0.46 %): a flat arc's centre is poorly "
             "determined"))]


def _noisy_report(kind: str, ordered: bool, tmp_path):
    s = arch_sample(kind, n=600, sigma=0.005, outliers=0.03, ordered=ordered, seed=101,
                    **SHAPES[kind])
    spec = REGISTRY.get("analyze.arch")
    r = spec.run(spec.params(), section=Points(s.xyz, ordered=ordered))["report"]
    export = REGISTRY.get("export.reports")
    export.run(export.params(path=str(tmp_path / "arch.json")), reports=[r], layers=["arch"])
    return s, r


@pytest.mark.parametrize("kind,ordered", [("semicircular", True), ("pointed_lancet", False)])
def test_noisy_section_points_type(kind, ordered, tmp_path) -> None:
    """σ = 0.5 % of the span, 3 % outliers, jambs, a fresh seed: the type is right and
    the JSON is written."""
    s, r = _noisy_report(kind, ordered, tmp_path)
    assert r["type"] == kind, r.text
    assert len([p for p in r["arch_pieces"] if p["kind"] == "arc"]) == \
        len([p for p in s.arch if isinstance(p, Arc)])
    saved = json.loads((tmp_path / "arch.json").read_text())
    assert saved["sections"]["arch"]["type"] == kind


@pytest.mark.parametrize("kind,ordered", NOISY)
def test_noisy_section_radii_within_one_percent_centres_within_one_percent_of_the_span(
        kind, ordered, tmp_path) -> None:
    s, r = _noisy_report(kind, ordered, tmp_path)
    truth = [p for p in s.arch if isinstance(p, Arc)]
    for got in (p for p in r["arch_pieces"] if p["kind"] == "arc"):
        assert min(abs(got["radius"] / t.radius - 1) for t in truth) <= 0.01
        assert min(np.linalg.norm(t.centre - got["centre"]) for t in truth) <= 0.01


@pytest.mark.parametrize("kind,jamb", [("segmental", 0.0), ("pointed_equilateral", 0.3)])
def test_a_free_form_bspline_is_held_to_its_cloud_noise(kind, jamb) -> None:
    """fit.bspline records the σ̂ of the points it fitted in the curve's meta; analyze.
    arch on the free-form curve is then held to that noise (not to a drawing tolerance
    of 1e-4 × its length, under which the spline's own smoothing of the corners reads
    as a misfit and an equilateral arch's radius as 'drop')."""
    s = arch_sample(kind, n=1500, sigma=0.005, jamb=jamb, seed=8101)
    fit = REGISTRY.get("fit.bspline")
    curve = fit.run(fit.params(), points=Points(s.xyz, ordered=True))["curves"][0]
    assert curve.meta["sigma"] == pytest.approx(0.005, rel=0.15)
    assert curve.meta["chain"][-1] == "fit.bspline"
    spec = REGISTRY.get("analyze.arch")
    r = spec.run(spec.params(up="+y"), section=curve)["report"]
    assert r["sigma"] == curve.meta["sigma"]
    assert r["type"] == kind, r.text
    truth = [p for p in s.arch if isinstance(p, Arc)]
    for got, t in zip(r["arch_pieces"], truth):
        assert got["radius"] == pytest.approx(t.radius, rel=0.01)


def test_fit_bspline_records_the_given_noise() -> None:
    s = arch_sample("semicircular", n=400, sigma=0.01, seed=8102)
    fit = REGISTRY.get("fit.bspline")
    curve = fit.run(fit.params(noise=0.02), points=Points(s.xyz, ordered=True))["curves"][0]
    assert curve.meta["sigma"] == 0.02
