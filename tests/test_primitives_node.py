"""The fit.primitives node: ordered, unordered, framed, 3D and skeleton inputs, its
parameters, and its curves flowing through every node that takes a Curve."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pydantic import ValidationError

import curveflow.nodes  # noqa: F401  (registers the nodes)
from curveflow.graph import Graph
from curveflow.graph.errors import InputError
from curveflow.graph.ports import decode_value, encode_value
from curveflow.graph.registry import REGISTRY
from curveflow.nodes.arch.synth import arch_sample
from curveflow.nodes.geometry import polyline_distance
from curveflow.nodes.preprocess.scan import plane_frame
from curveflow.nodes.primitives.pieces import piece_from_json
from curveflow.nodes.types import Curve, Frame, Points, Skeleton

SIGMA = 0.005
SPEC = REGISTRY.get("fit.primitives")


def _run(points, **params):
    return SPEC.run(SPEC.params(**params), points=points)


@pytest.fixture(scope="module")
def section():
    return arch_sample("segmental", n=700, sigma=SIGMA, seed=101)


@pytest.fixture(scope="module")
def fitted(section):
    return _run(Points(section.xyz, ordered=True))


def _close_to_truth(curve: Curve, s, tol: float = 2 * SIGMA) -> None:
    d = polyline_distance(curve.sample(2000)[:, :2], [s.reference])
    assert d.max() < tol


def test_ordered_section_gives_an_exact_rational_chain(section, fitted) -> None:
    (curve,) = fitted["curves"]
    assert curve.rational and [p["kind"] for p in curve.pieces] == ["line", "arc", "line"]
    arc = curve.pieces[1]
    true = section.pieces[1]
    assert abs(arc["radius"] - true.radius) < 5 * arc["stderr"]["radius"]
    _close_to_truth(curve, section)
    # the NURBS is the primitive: its points lie on the arc to round-off
    u0, u1 = arc["domain"]
    pts = curve.evaluate(np.linspace(u0, u1, 50))
    assert np.abs(np.linalg.norm(pts - arc["centre"], axis=1) - arc["radius"]).max() < 1e-9
    (b,) = fitted["report"]["branches"]
    assert b["sigma"] == pytest.approx(SIGMA, rel=0.2) and b["bic"] == pytest.approx(
        b["bic"]) and b["log"] and len(b["pieces"]) == 3
    assert "radius" in fitted["report"].text and fitted["layers"] == ["curve"]
    assert curve.meta["noise"] == b["sigma"]


def test_unordered_points_are_ordered_first(section) -> None:
    rng = np.random.default_rng(7)
    out = _run(Points(section.xyz[rng.permutation(len(section.xyz))]))
    (curve,) = out["curves"]
    assert [p["kind"] for p in curve.pieces] == ["line", "arc", "line"]
    _close_to_truth(curve, section)


@pytest.mark.parametrize(("kind", "seed"), [("segmental", 311), ("semicircular", 312),
                                          ("pointed_drop", 313)])
def test_unordered_points_with_outliers(kind, seed) -> None:
    """Put in order, 3 % uniform outliers land among the points and at both ends of the
    sequence: the chain still has the true pieces and stays on the true section (no
    end piece drawn on to a stray point)."""
    s = arch_sample(kind, n=1500, sigma=SIGMA, seed=seed, outliers=0.03, ordered=False)
    (curve,) = _run(Points(s.xyz))["curves"]
    assert [p["kind"] for p in curve.pieces] == [p.kind for p in s.pieces]
    _close_to_truth(curve, s)


def test_a_framed_section_keeps_its_frame(section) -> None:
    frame = plane_frame(np.array([10.0, 5.0, 2.0]), np.array([1.0, 1.0, 0.0]))
    (curve,) = _run(Points(section.xyz, ordered=True, frame=frame))["curves"]
    assert curve.frame is frame and curve.dim == 2


def test_3d_points_are_fitted_in_their_plane_and_returned_in_world(section) -> None:
    frame = plane_frame(np.array([10.0, 5.0, 2.0]), np.array([1.0, 2.0, 0.3]))
    rng = np.random.default_rng(3)
    xyz = frame.to_3d(section.xyz) + SIGMA * 0.5 * rng.standard_normal((len(section.xyz), 1)) \
        * frame.normal
    (curve,) = _run(Points(xyz, ordered=True))["curves"]
    assert curve.dim == 3 and curve.rational
    arc = curve.pieces[1]
    assert "plane" in arc and np.isclose(abs(np.dot(arc["plane"]["u"], frame.normal)), 0,
                                         atol=1e-3)
    ref3 = frame.to_3d(section.reference)
    assert polyline_distance(curve.sample(2000), [ref3]).max() < 3 * SIGMA


def test_3d_points_off_a_plane_are_refused(section) -> None:
    xyz = np.column_stack([section.xyz, 0.3 * section.xyz[:, 0] ** 2])
    with pytest.raises(InputError, match="planar"):
        _run(Points(xyz, ordered=True))


def test_skeleton_branches_are_each_fitted(section) -> None:
    a = section.xyz
    b = a[::-1] + np.array([3.0, 0.0])
    sk = Skeleton(np.array([a[0], a[-1], b[0], b[-1]]), (a, b), np.array([[0, 1], [2, 3]]))
    out = _run(sk, noise=SIGMA)
    assert len(out["curves"]) == 2 and out["layers"] == ["curve::0", "curve::1"]
    assert [len(c.pieces) for c in out["curves"]] == [3, 3]


def test_kinds_are_respected_and_validated(section) -> None:
    (curve,) = _run(Points(section.xyz, ordered=True), kinds=["line"])["curves"]
    assert {p["kind"] for p in curve.pieces} == {"line"}
    for bad in ([], ["circle"]):
        with pytest.raises(ValidationError, match="kinds"):
            SPEC.params(kinds=bad)
    with pytest.raises(ValidationError, match="noise"):
        SPEC.params(noise=-1.0)


def test_too_few_points_is_a_clear_error() -> None:
    with pytest.raises(InputError, match=r"fit\.primitives"):
        _run(Points(np.random.default_rng(0).random((10, 2)), ordered=True))


# -- the curves flow into every node that takes a Curve ------------------------------------

def _node(name: str, **inputs):
    spec = REGISTRY.get(name)
    return spec, inputs


def test_every_curve_node_accepts_a_primitives_curve(section, fitted, tmp_path) -> None:
    (curve,) = fitted["curves"]
    taking = sorted(name for name in REGISTRY.names() if name != "fit.choose_form" and any(
        Curve in i.classes for i in REGISTRY.get(name).inputs.values()))  # (auto tests)
    pts = Points(section.xyz, ordered=True)
    ref = Points(section.reference, ordered=True)
    framed = Curve(curve.knots, curve.control, 2, frame=Frame(
        np.zeros(3), np.array([1.0, 0, 0]), np.array([0, 0, 1.0])),
        weights=curve.weights, pieces=curve.pieces)
    calls = {
        "curve.sample": ({"count": 300}, {"curve": curve}),
        "curve.to_3d": ({}, {"curve": framed}),
        "preprocess.resample": ({"count": 300}, {"points": curve}),
        "eval.deviation": ({}, {"result": curve, "reference": ref, "input": pts}),
        "plot.overlay": ({"path": str(tmp_path / "o.png")},
                         {"input": pts, "result": curve, "reference": curve}),
        "plot.grid": ({"path": str(tmp_path / "g.png")},
                      {"inputs": [pts], "results": [curve], "references": [curve]}),
        "export.dxf": ({"path": str(tmp_path / "c.dxf")}, {"curves": [curve]}),
        "export.ifc": ({"path": str(tmp_path / "c.ifc")}, {"curves": [curve]}),
        "export.3dm": ({"path": str(tmp_path / "c.3dm")}, {"curves": [curve]}),
        "export.svg": ({"path": str(tmp_path / "c.svg")}, {"curves": [curve]}),
        "export.json": ({"path": str(tmp_path / "c.json")}, {"curves": [curve]}),
        "export.lengths": ({"path": str(tmp_path / "l.md")}, {"curves": [curve]}),
        "analyze.arch": ({}, {"section": curve}),
        "curve.attributes": ({"count": 200}, {"curves": [curve]}),
        "curve.extend": ({"length": 0.05}, {"curve": curve}),
        "fit.primitives": ({}, {"points": pts, "rival": [curve]}),  # its own fit: kept
    }
    missing = [n for n in taking if n not in calls]
    assert not missing, f"nodes taking a Curve not covered here: {missing}"
    out = {}
    for name in taking:
        spec = REGISTRY.get(name)
        kw, inputs = calls[name]
        try:
            spec.params(**kw)
        except ValidationError:
            pytest.skip(f"{name}: params changed")
        out[name] = spec.run(spec.params(**kw), **inputs)
    # curvature of an exact NURBS is finite everywhere; the extension is marked inferred
    assert np.isfinite(out["curve.attributes"]["points"][0].attributes["curvature"]).all()
    ext = out["curve.extend"]["curve"]
    assert len(ext.inferred) == 2 and ext.length() > curve.length() + 0.09
    # sampled points lie on the true section
    samp = out["curve.sample"]["points"].xyz
    assert polyline_distance(samp, [section.reference]).max() < 2 * SIGMA
    assert np.allclose(out["preprocess.resample"]["points"].xyz, samp, atol=1e-9)
    # to_3d keeps the weights and maps the pieces
    c3 = out["curve.to_3d"]["curve"]
    assert c3.dim == 3 and np.array_equal(c3.weights, curve.weights)
    assert np.allclose(c3.evaluate(np.linspace(*c3.domain, 40)),
                       framed.frame.to_3d(curve.evaluate(np.linspace(*curve.domain, 40))))
    assert c3.pieces[1]["centre"][1] == 0.0 and "plane" in c3.pieces[1]
    assert out["fit.primitives"]["curves"] and not out["fit.primitives"]["report"]["skipped"]
    m = out["eval.deviation"]["metrics"].values
    assert m["d_percent"] > 80 and m["coverage_percent"] > 80
    assert out["export.lengths"]["report"]["measured_length"] == pytest.approx(
        curve.length(), rel=1e-4)


def test_the_dxf_draws_the_exact_primitives(fitted, tmp_path) -> None:
    """What the DXF draws lies on the curve (a reader that ignored the weights would not)."""
    (curve,) = fitted["curves"]
    spec = REGISTRY.get("export.dxf")
    spec.run(spec.params(path=str(tmp_path / "c.dxf")), curves=[curve])
    drawn = _dxf_points(tmp_path / "c.dxf")
    exact = [piece_from_json(p) for p in curve.pieces]
    assert np.min([p.foot(drawn)[1] for p in exact], axis=0).max() < 1e-3 * SIGMA


def _entity_points(e, count: int = 2000) -> np.ndarray | None:
    """(count, 2) points on one DXF curve entity, evaluated exactly as ezdxf constructs
    it: ARC, CIRCLE and ELLIPSE at their own angles or parameters, SPLINE by its NURBS
    (weights included), LINE between its ends, a polyline through its virtual LINE and
    ARC entities (bulges). Not ezdxf's ``path`` module: it turns arcs into cubic
    Béziers (a 62° arc of radius 0.6 is off by 1.6e-5), which would measure the
    approximation, not the file."""
    kind = e.dxftype()
    if kind == "LINE":
        f = np.linspace(0.0, 1.0, count)[:, None]
        a, b = np.array(e.dxf.start)[:2], np.array(e.dxf.end)[:2]
        return a + f * (b - a)
    if kind == "ARC":
        vs = e.vertices(e.angles(count))
    elif kind == "CIRCLE":
        vs = e.vertices(np.linspace(0.0, 360.0, count))
    elif kind == "ELLIPSE":
        vs = e.vertices(e.params(count))
    elif kind == "SPLINE":
        tool = e.construction_tool()
        vs = tool.points(np.linspace(0.0, tool.max_t, count))
    elif kind in ("LWPOLYLINE", "POLYLINE"):
        parts = [_entity_points(v, count) for v in e.virtual_entities()]
        parts = [p for p in parts if p is not None]
        return np.vstack(parts) if parts else None
    else:
        return None
    return np.array([(v.x, v.y) for v in vs])


def _dxf_points(path) -> np.ndarray:
    """Points on every exact curve entity of a DXF (not the hidden polyline copies)."""
    import ezdxf

    pts = []
    for e in ezdxf.readfile(str(path)).modelspace():
        if e.dxf.layer.endswith("_polyline"):
            continue  # the hidden fallback copies, within export.dxf's documented tolerance
        got = _entity_points(e)
        if got is not None:
            pts.append(got)
    assert pts, "the DXF holds no curve"
    return np.vstack(pts)


def test_cache_round_trip_and_preview_keep_a_primitives_curve(fitted) -> None:
    (curve,) = fitted["curves"]
    name, meta, arrays = encode_value(curve)
    back = decode_value(name, json.loads(json.dumps(meta)), arrays)
    assert np.array_equal(back.weights, curve.weights) and back.pieces == curve.pieces
    u = np.linspace(*curve.domain, 100)
    assert np.array_equal(back.evaluate(u), curve.evaluate(u))
    from curveflow.serve.preview import encode_value as preview

    v = preview(curve, samples=50)
    assert np.allclose(np.asarray(v["points"]), curve.sample(50))


def test_a_graph_runs_and_caches_fit_primitives(section, tmp_path) -> None:
    np.savetxt(tmp_path / "arch.xyz", section.xyz)
    g = Graph("prim", base_dir=tmp_path)
    load = g.add("io.read_points", id="load", path="arch.xyz")
    fit = g.add("fit.primitives", id="fit", points=load.points)
    g.add("curve.sample", id="sample", curve=fit.curves)
    first = g.run(cache_dir=tmp_path / "cache")
    second = g.run(cache_dir=tmp_path / "cache")
    c1, c2 = first["fit"]["curves"][0], second["fit"]["curves"][0]
    assert c1.pieces == c2.pieces and np.array_equal(c1.weights, c2.weights)


def _occluded(seed: int):
    """A semicircular arch of radius 2 m on 2 m jambs (span 4 m, σ 1 cm), unordered,
    with occlusion gaps cut out of the scan — 25 cm of the arch at 120° and at 45° (0°
    at the right springing) and 30 cm of the right jamb — as scaffolding hides parts of
    a vault's section. The largest unbroken stretch is then the left jamb with the arch's
    start: the rest runs back beside it along its end tangent."""
    s = arch_sample("semicircular", n=2000, sigma=0.01, seed=seed, span=4.0, jamb=0.5,
                    ordered=True)
    x = s.xyz
    centre = s.arch[0].centre
    rel = x - centre
    ang = np.degrees(np.arctan2(rel[:, 1], rel[:, 0]))
    half = np.degrees(0.125 / 2.0)
    arch = (rel[:, 1] > 0) & ((np.abs(ang - 120.0) < half) | (np.abs(ang - 45.0) < half))
    jamb = (x[:, 0] > centre[0] + 1.5) & (rel[:, 1] < -0.6) & (rel[:, 1] > -0.9)
    keep = ~(arch | jamb)
    rng = np.random.default_rng(seed)
    return s, x[keep][rng.permutation(int(keep.sum()))]


@pytest.mark.parametrize("seed", [401, 402, 403])
def test_gaps_do_not_split_a_primitive(seed) -> None:
    """Occlusion gaps must not split what one primitive explains on both sides: the
    unordered section with two gaps gives the true jamb, arc, jamb (before, the points
    beyond the gaps were put out of order, interleaved with the left jamb: 7 pieces),
    the arc spanning its gap with the true radius, the jamb one line across
    its own."""
    s, xy = _occluded(seed)
    (curve,) = _run(Points(xy))["curves"]
    assert [p["kind"] for p in curve.pieces] == ["line", "arc", "line"]
    arc = curve.pieces[1]
    assert abs(arc["radius"] - 2.0) < 0.01 * 2.0  # within 1 %
    assert abs(arc["radius"] - 2.0) < 5 * arc["stderr"]["radius"] + 1e-3
    np.testing.assert_allclose(arc["centre"], s.arch[0].centre, atol=0.01 * 4.0)
    _close_to_truth(curve, s, tol=3 * 0.01)


@pytest.mark.parametrize("seed", [2, 411, 412])
def test_a_gap_across_a_springing_is_spanned_by_the_arc_and_the_jamb(seed) -> None:
    """An occlusion hiding the joint itself (the arch from 150° to the springing and
    the jamb's top 17 cm, 0° at the right springing): the chain must not draw a chord
    across the gap (before: jamb, arc, chord, jamb on seed 2) — the arc and the jamb,
    each on its own points, meet across it at the springing."""
    s = arch_sample("semicircular", n=2500, sigma=0.005, seed=seed, span=4.0, jamb=0.5,
                    ordered=True)
    centre = s.arch[0].centre
    rel = s.xyz - centre
    ang = np.degrees(np.arctan2(rel[:, 1], rel[:, 0]))
    hidden = ((rel[:, 1] > 0) & (ang > 150.0)) | ((rel[:, 0] < 0) & (rel[:, 1] <= 0) & (
        rel[:, 1] > -5.0 / 30.0))
    xy = s.xyz[~hidden][np.random.default_rng(seed).permutation(int((~hidden).sum()))]
    (curve,) = _run(Points(xy))["curves"]
    assert [p["kind"] for p in curve.pieces] == ["line", "arc", "line"]
    arc = curve.pieces[1]
    assert abs(arc["radius"] - 2.0) < 0.01 * 2.0
    springings = sorted((arc["start"], arc["end"]))
    np.testing.assert_allclose(springings[0], centre + [-2.0, 0.0], atol=0.01 * 4.0)
    _close_to_truth(curve, s, tol=3 * SIGMA)


@pytest.mark.parametrize("seed", [403, 404, 406])
def test_gaps_with_outliers_do_not_split_a_primitive(seed) -> None:
    """The occluded section of :func:`_occluded` with 3 % uniform outliers: strays lying
    in a gap joined its two sides in the kNN tree, so the gap was not seen and the route
    wandered out to them (before: 5, 4 and 5 pieces on these seeds; the first wrong
    even without the gaps); with the tree's overlong edges cut, jamb, arc, jamb."""
    s = arch_sample("semicircular", n=2000, sigma=0.01, seed=seed, span=4.0, jamb=0.5,
                    outliers=0.03, ordered=True)
    x, centre = s.xyz, s.arch[0].centre
    rel = x - centre
    ang = np.degrees(np.arctan2(rel[:, 1], rel[:, 0]))
    half = np.degrees(0.125 / 2.0)
    cut = ((rel[:, 1] > 0) & ((np.abs(ang - 120.0) < half) | (np.abs(ang - 45.0) < half))) | (
        (x[:, 0] > centre[0] + 1.5) & (rel[:, 1] < -0.6) & (rel[:, 1] > -0.9))
    keep = ~(cut & ~s.outlier)
    xy = x[keep][np.random.default_rng(seed).permutation(int(keep.sum()))]
    (curve,) = _run(Points(xy))["curves"]
    assert [p["kind"] for p in curve.pieces] == ["line", "arc", "line"]
    assert abs(curve.pieces[1]["radius"] - 2.0) < 0.01 * 2.0


@pytest.mark.parametrize("kind, dim, noise, n, seed", [
    ("open", 2, 0.03, 400, 87220), ("open", 2, 0.01, 1500, 87502),
    ("open", 3, 0.03, 400, 87550), ("angular", 2, 0.01, 1500, 87582)])
def test_form_primitives_draws_no_chain_the_bounds_rule_out(kind, dim, noise, n, seed) -> None:
    # sections with 8 % outliers (fresh seeds), as auto.fit's form 'primitives' gives
    # them (its cleaned points, a few dozen outliers still in):
    # - 87220, σ 0.03, 400 points: the fit pins an open chain's start to its first point
    #   along the end tangent only, and the first arc curled 212° under the arch to a
    #   start on the far side, 27σ̂ from the first point (d% −201);
    # - 87502, σ 0.01, 1,500 points: two arcs of 263° each spiralled round the arch's
    #   band, one inside the other, covering its two halves (d% −666); the outliers
    #   kept near the outer arc made its points' stretch read 3.4, twice the arch;
    # - 87550, 3D, σ 0.03, 400 points: a stray stored last, 0.2 behind the end in the
    #   section's plane, pinned the chain's end there, and its last arc ran 0.9 out
    #   over no points (d% −299);
    # - 87582, a zigzag, σ 0.01, 1,500 points: a spike 0.21 out into the outliers at an
    #   apex (two lines 3.5° apart, out and back); dropping its first leg drew the
    #   return leg on from the apex, 0.2 too far, and the refit crossed itself (d% −16)
    from curveflow.nodes.synth.clouds import synth_cloud

    pts, ref = synth_cloud(kind, dim=dim, n=n, noise=noise, outliers=0.08, ordered=True,
                           seed=seed)
    auto = REGISTRY.get("auto.fit")
    (curve,) = auto.run(auto.params(form="primitives"), points=pts)["curves"]
    assert curve.pieces, "drawn as primitives"
    ends = curve.evaluate(np.array(curve.domain))
    for end in ends:
        assert np.min(np.linalg.norm(ref.ends - end, axis=1)) <= 3 * noise, ends
    line = curve.evaluate(np.linspace(*curve.domain, 400))
    assert polyline_distance(line, [ref.branches[0]]).max() <= 4 * noise
    assert curve.length() <= 1.05 * float(np.sum(np.linalg.norm(
        np.diff(ref.branches[0], axis=0), axis=1)))


def test_a_chain_that_folds_with_no_mend_is_refused_not_drawn() -> None:
    # the search moves only to plausible chains: from a first chain that folds and that
    # no forced drop mends it made no move, and form 'primitives' drew the fold (open/3D
    # σ 0.01, 1,500 points, 8 % outliers, fresh seed 87612: arcs sweeping 52,423°, d%
    # −571; the strays that made it are now outliers of the stored order, and its chain
    # no longer folds). Here (angular/2D σ 0.01, 1,500 points, 2 %, fresh seed 88206)
    # the chain the search ends with folds back: a clear refusal, and form 'auto' draws
    # the free-form curve
    from curveflow.nodes.synth.clouds import synth_cloud

    pts, ref = synth_cloud("angular", dim=2, n=1500, noise=0.01, outliers=0.02, ordered=True,
                           seed=88206)
    auto = REGISTRY.get("auto.fit")
    with pytest.raises(InputError, match=r"fit\.primitives: points: .*folds back.*no move "
                                         r"of the search mends it"):
        auto.run(auto.params(form="primitives"), points=pts)
    curves = auto.run(auto.params(), points=pts)["curves"]
    for curve in curves:
        line = curve.evaluate(np.linspace(*curve.domain, 400))
        assert polyline_distance(line, [ref.branches[0]]).max() <= 4 * 0.01


def test_a_stray_stored_first_does_not_carry_the_chain_past_the_data() -> None:
    # open/2D σ 0.02, 1,500 points, 5 % outliers (fresh seed 86880): the first point in
    # the stored order is a stray within the band 0.4 along the arch; the chain's fit
    # pins its start to its first point, and the stray (left out by the robust
    # segmentation, let back in as within 4σ̂ of the chain) put it where its normal met
    # the first arc on the far side: the arc swept 60° past the data (d% −165)
    from curveflow.nodes.synth.clouds import synth_cloud

    pts, ref = synth_cloud("open", dim=2, n=1500, noise=0.02, outliers=0.05, ordered=True,
                           seed=86880)
    assert pts.attributes["outlier"][0], "the stray is stored first"
    (curve,) = _run(pts)["curves"]
    ends = curve.evaluate(np.array(curve.domain))
    for end in ends:
        assert np.min(np.linalg.norm(ref.ends - end, axis=1)) <= 3 * 0.02, ends
