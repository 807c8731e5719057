"""Exports keep rational curves and primitives exact: every file is read back with the
format's own library (ezdxf and dxfgrabber, ifcopenshell with its geometry iterator,
rhino3dm, svgelements, json) and the circles, arcs, ellipses and lines compared with
the true pieces — centres and radii to 1e-6, points on the true curve to 1e-9."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from dxf_readback import read_dxf
from ifc_readback import shown_curves as _shown
from ifc_readback import validate_ifc as _validate
from scipy.interpolate import BSpline

from curveflow.nodes.arch.shapes import arch_pieces, with_jambs
from curveflow.nodes.export import nodes as ex
from curveflow.nodes.export.geometry import export_items, split_curve
from curveflow.nodes.export.pieces import trim_pieces
from curveflow.nodes.primitives.nurbs import chain_curve
from curveflow.nodes.primitives.pieces import Arc, EllipseArc, Line, piece_from_json
from curveflow.nodes.types import Curve, Frame

TOL = 1e-6
#: an oblique section plane (neither XY nor vertical): u horizontal, v tilted
FRAME = Frame(np.array([10.0, 20.0, 5.0]), np.array([0.6, 0.8, 0.0]),
              np.array([-0.48, 0.36, 0.8]))
NORMAL = np.cross(FRAME.u, FRAME.v)


def _w(xy) -> np.ndarray:
    """2D plane coordinates → world (FRAME)."""
    return FRAME.to_3d(np.asarray(xy, dtype=np.float64).reshape(-1, 2))


def _arch_pieces():
    return with_jambs(arch_pieces("three_centred", span=2.0), 0.8)


def _circle_piece():
    return Arc([0.5, 1.0], 0.75, 0.3, 2 * np.pi)


def _ellipse_piece():
    return EllipseArc([0.2, -0.1], 0.6, 1.1, 0.5, -0.4, 2.5)  # b > a, counter-clockwise


def _curves(frame=FRAME):
    return [chain_curve(_arch_pieces(), frame=frame),
            chain_curve([_circle_piece()], closed=True, frame=frame),
            chain_curve([_ellipse_piece()], frame=frame)]


def _truth() -> list:
    return [*_arch_pieces(), _circle_piece(), _ellipse_piece()]


def _run(spec, path, curves, **kw):
    layers = kw.pop("layers", None)
    out = spec.run(spec.params(path=str(path), **kw), curves=curves, layers=layers)
    return out["files"].paths[0]


def _rational_circle(frame=FRAME, inferred=None) -> Curve:
    """A rational quadratic circle (centre (0.5, 1), radius 0.75) without its pieces."""
    c = chain_curve([_circle_piece()], closed=True)
    return Curve(c.knots, c.control, 2, True, frame, weights=c.weights,
                 inferred=np.empty((0, 2)) if inferred is None else inferred)


def _on_world_circle(xyz: np.ndarray, tol: float = 1e-9) -> None:
    """Points lie on the circle of _circle_piece in FRAME's plane, to tol."""
    q = np.asarray(xyz, dtype=np.float64) - _w([0.5, 1.0])[0]
    assert np.abs(q @ NORMAL).max() < tol
    assert np.abs(np.linalg.norm(q, axis=1) - 0.75).max() < tol


def _on_plane_circle(xy: np.ndarray, tol: float = 1e-9) -> None:
    assert np.abs(np.hypot(xy[:, 0] - 0.5, xy[:, 1] - 1.0) - 0.75).max() < tol


# ----------------------------------------------------------------- rational curves

def test_split_rational_curve_keeps_weights_and_geometry():
    c = _rational_circle(frame=None)
    a, b = c.domain
    parts = split_curve(c, [[a + 0.2 * (b - a), a + 0.45 * (b - a)]])
    assert [inf for _, inf in parts] == [False, True, False]
    for piece, _ in parts:
        assert piece.weights is not None
        u = np.linspace(*piece.domain, 500)
        np.testing.assert_allclose(piece.evaluate(u), c.evaluate(u), atol=1e-12)
        _on_plane_circle(piece.evaluate(u), 1e-12)


def test_rational_circle_dxf_spline_with_weights(tmp_path):
    c = _rational_circle(inferred=np.array([[1.0, 2.0]]))
    doc = read_dxf(_run(ex.export_dxf, tmp_path / "c.dxf", [c], entities="spline"))
    splines = [e for e in doc.modelspace() if e.dxftype() == "SPLINE"]
    assert [e.dxf.layer for e in splines] == ["curve_0", "curve_0_inferred", "curve_0"]
    import dxfgrabber

    grab = [e for e in dxfgrabber.readfile(str(tmp_path / "c.dxf")).entities
            if e.dxftype == "SPLINE"]
    for sp, g in zip(splines, grab):
        assert sp.closed is False and len(sp.weights) == len(sp.control_points)
        np.testing.assert_allclose(np.array(g.weights), np.array(sp.weights), atol=1e-15)
        tool = sp.construction_tool()
        assert tool.is_rational
        _on_world_circle(np.array(list(tool.points(np.linspace(0, tool.max_t, 300)))))
        # dxfgrabber's raw data, evaluated here in homogeneous coordinates
        w = np.array(g.weights)
        hom = BSpline(np.array(g.knots), np.column_stack([np.array(g.control_points) * w[:, None],
                                                           w]), g.degree)
        u = np.linspace(g.knots[0], g.knots[-1], 300)
        h = hom(u)
        _on_world_circle(h[:, :3] / h[:, 3:])


def test_rational_circle_ifc(tmp_path):
    import ifcopenshell

    c = _rational_circle()
    f = ifcopenshell.open(_run(ex.export_ifc, tmp_path / "c.ifc", [c]))
    _validate(f)
    (e,) = f.by_type("IfcRationalBSplineCurveWithKnots")
    assert e.ClosedCurve is True
    knots = np.repeat(np.asarray(e.Knots, float), e.KnotMultiplicities)
    w = np.asarray(e.WeightsData, float)
    ctrl = np.array([p.Coordinates for p in e.ControlPointsList], float)
    hom = BSpline(knots, np.column_stack([ctrl * w[:, None], w]), e.Degree)
    h = hom(np.linspace(knots[0], knots[-1], 500))
    _on_world_circle(h[:, :3] / h[:, 3:])
    (shown,) = _shown(f).values()
    _on_world_circle(shown)


def test_rational_circle_3dm(tmp_path):
    import rhino3dm

    c = _rational_circle()
    m = rhino3dm.File3dm.Read(_run(ex.export_3dm, tmp_path / "c.3dm", [c]))
    (obj,) = m.Objects
    g = obj.Geometry
    assert isinstance(g, rhino3dm.NurbsCurve) and g.IsRational and g.IsClosed
    d = g.Domain
    pts = [g.PointAt(t) for t in np.linspace(d.T0, d.T1, 300)]
    _on_world_circle(np.array([[p.X, p.Y, p.Z] for p in pts]))


def test_rational_circle_svg_sampled_on_the_circle(tmp_path):
    from svgelements import Polygon, Polyline

    path = _run(ex.export_svg, tmp_path / "c.svg", [_rational_circle(frame=None)])
    el = ET.parse(path).getroot().find(".//{http://www.w3.org/2000/svg}polygon")
    assert el is not None  # SVG has no rational Bézier: sampled through Curve.evaluate
    shape = Polygon(el.get("points"))
    assert not isinstance(shape, Polyline)
    pts = np.array([[p.x, p.y] for p in shape.points])
    assert len(pts) >= 64
    _on_plane_circle(pts, 1e-12)


def test_rational_circle_json_lossless(tmp_path):
    c = _rational_circle()
    doc = json.loads(Path(_run(ex.export_json, tmp_path / "c.json", [c])).read_text())
    (item,) = doc["items"]
    back = Curve(item["knots"], item["control"], item["degree"], item["closed"],
                 Frame.from_json(item["frame"]), weights=item["weights"])
    np.testing.assert_array_equal(back.weights, c.weights)
    _on_world_circle(back.to_3d().sample(300))


# ----------------------------------------------------------------- primitives: DXF

def _ocs_axes(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The DXF arbitrary-axis algorithm (written here, independent of ezdxf)."""
    n = n / np.linalg.norm(n)
    ref = np.array([0.0, 1.0, 0.0]) if abs(n[0]) < 1 / 64 and abs(n[1]) < 1 / 64 else \
        np.array([0.0, 0.0, 1.0])
    ax = np.cross(ref, n)
    ax /= np.linalg.norm(ax)
    return ax, np.cross(n, ax)


def _ocs_to_wcs(p, n) -> np.ndarray:
    ax, ay = _ocs_axes(np.asarray(n, float))
    n = np.asarray(n, float) / np.linalg.norm(n)
    return p[0] * ax + p[1] * ay + p[2] * n


def _grab_arc_points(g) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World centre, start and end of a dxfgrabber ARC (angles counter-clockwise in its
    OCS)."""
    n = np.asarray(g.extrusion, float)
    c = np.asarray(g.center, float)
    ends = [c + g.radius * np.array([np.cos(np.radians(a)), np.sin(np.radians(a)), 0.0])
            for a in (g.start_angle, g.end_angle)]
    return _ocs_to_wcs(c, n), _ocs_to_wcs(ends[0], n), _ocs_to_wcs(ends[1], n)


def _same_ends(got: tuple, piece) -> None:
    want = _w(np.array([piece.start, piece.end]))
    got = np.array(got)
    ok = np.allclose(got, want, atol=TOL) or np.allclose(got, want[::-1], atol=TOL)
    assert ok, (got, want)


def test_dxf_primitives_as_lines_arcs_circle_ellipse(tmp_path):
    import dxfgrabber

    path = _run(ex.export_dxf, tmp_path / "p.dxf", _curves(), entities="spline")
    doc = read_dxf(path)
    ents = [e for e in doc.modelspace()]
    assert [e.dxftype() for e in ents] == ["LINE", "ARC", "ARC", "ARC", "LINE", "CIRCLE",
                                           "ELLIPSE"]
    grab = dxfgrabber.readfile(path).entities
    assert [g.dxftype for g in grab] == [e.dxftype() for e in ents]
    for e, g, piece in zip(ents, grab, _truth()):
        kind = e.dxftype()
        if kind == "LINE":
            _same_ends((e.dxf.start, e.dxf.end), piece)
            _same_ends((g.start, g.end), piece)
            continue
        np.testing.assert_allclose(e.dxf.extrusion, NORMAL, atol=1e-12)
        if kind in ("ARC", "CIRCLE"):
            centre = _w(piece.centre)[0]
            np.testing.assert_allclose(e.ocs().to_wcs(e.dxf.center), centre, atol=TOL)
            assert e.dxf.radius == pytest.approx(piece.radius, abs=TOL)
            assert g.radius == pytest.approx(piece.radius, abs=TOL)
            np.testing.assert_allclose(_ocs_to_wcs(np.asarray(g.center), g.extrusion),
                                       centre, atol=TOL)
            if kind == "ARC":
                _same_ends((e.start_point, e.end_point), piece)
                _same_ends(_grab_arc_points(g)[1:], piece)
                # the arc is the right one of the two between its ends: its middle
                a0, a1 = e.dxf.start_angle, e.dxf.end_angle
                mid = np.radians(a0 + ((a1 - a0) % 360.0) / 2)  # counter-clockwise
                midpoint = e.ocs().to_wcs(e.dxf.center + e.dxf.radius * np.array(
                    [np.cos(mid), np.sin(mid), 0.0]))
                np.testing.assert_allclose(midpoint, _w(piece.point(np.array([0.5])))[0],
                                           atol=TOL)
        else:  # ELLIPSE: b > a, so the major axis is the piece's b axis
            np.testing.assert_allclose(e.dxf.center, _w(piece.centre)[0], atol=TOL)
            np.testing.assert_allclose(g.center, _w(piece.centre)[0], atol=TOL)
            assert np.linalg.norm(e.dxf.major_axis) == pytest.approx(piece.b, abs=TOL)
            assert e.dxf.ratio == pytest.approx(piece.a / piece.b, abs=1e-9)
            assert g.ratio == pytest.approx(piece.a / piece.b, abs=1e-9)
            tool = e.construction_tool()
            pts = np.array(list(tool.vertices(np.linspace(tool.start_param, tool.end_param,
                                                          50))))
            _same_ends((pts[0], pts[-1]), piece)
            loc = pts - _w(piece.centre)[0]
            ax = np.cos(piece.rotation) * FRAME.u + np.sin(piece.rotation) * FRAME.v
            ay = np.cross(NORMAL, ax)
            assert np.abs((loc @ ax / piece.a) ** 2 + (loc @ ay / piece.b) ** 2 - 1).max() \
                < 1e-9


def test_dxf_primitives_2d_circle_and_entities_modes(tmp_path):
    c2 = chain_curve([_circle_piece()], closed=True)  # no frame: 2D, drawn in XY
    doc = read_dxf(_run(ex.export_dxf, tmp_path / "b.dxf", [c2]))
    kinds = [(e.dxftype(), e.dxf.layer) for e in doc.modelspace()]
    assert kinds == [("CIRCLE", "curve_0"), ("LWPOLYLINE", "curve_0_polyline")]
    circle = next(iter(doc.modelspace()))
    np.testing.assert_allclose(circle.dxf.center, [0.5, 1.0, 0.0], atol=TOL)
    assert circle.dxf.radius == pytest.approx(0.75, abs=TOL)
    assert doc.layers.get("curve_0_polyline").is_off()
    poly = next(e for e in doc.modelspace() if e.dxftype() == "LWPOLYLINE")
    assert poly.closed
    _on_plane_circle(np.array(list(poly.get_points("xy"))))  # vertices on the curve
    doc = read_dxf(_run(ex.export_dxf, tmp_path / "p.dxf", _curves(), entities="polyline"))
    assert {e.dxftype() for e in doc.modelspace()} == {"POLYLINE"}
    assert len(doc.modelspace()) == 3  # one polyline per curve


def test_dxf_primitive_split_at_inferred_interval(tmp_path):
    """An inferred stretch inside the arch's crown arc: that arc is cut there into three
    arcs on the same circle, the middle one on the dashed _inferred layer."""
    c = chain_curve(_arch_pieces(), frame=FRAME)
    crown = c.pieces[2]
    d0, d1 = crown["domain"]
    lo, hi = d0 + 0.3 * (d1 - d0), d0 + 0.6 * (d1 - d0)
    c = Curve(c.knots, c.control, 2, False, FRAME, inferred=np.array([[lo, hi]]),
              weights=c.weights, pieces=c.pieces)
    doc = read_dxf(_run(ex.export_dxf, tmp_path / "i.dxf", [c], entities="spline"))
    ents = list(doc.modelspace())
    assert [(e.dxftype(), e.dxf.layer) for e in ents] == [
        ("LINE", "curve_0"), ("ARC", "curve_0"), ("ARC", "curve_0"),
        ("ARC", "curve_0_inferred"), ("ARC", "curve_0"), ("ARC", "curve_0"),
        ("LINE", "curve_0")]
    assert doc.layers.get("curve_0_inferred").dxf.linetype == "CF_INFERRED"
    true_crown = _arch_pieces()[2]
    cut = c.to_3d().evaluate(np.array([lo, hi]))
    parts = ents[2:5]
    for e in parts:
        np.testing.assert_allclose(e.ocs().to_wcs(e.dxf.center), _w(true_crown.centre)[0],
                                   atol=TOL)
        assert e.dxf.radius == pytest.approx(true_crown.radius, abs=TOL)
    # consecutive arcs meet at the cut points (the crown turns clockwise: DXF arcs run
    # from our end to our start)
    ends = [(np.array(e.end_point), np.array(e.start_point)) for e in parts]
    np.testing.assert_allclose(ends[0][1], cut[0], atol=TOL)
    np.testing.assert_allclose(ends[1][0], cut[0], atol=TOL)
    np.testing.assert_allclose(ends[1][1], cut[1], atol=TOL)
    np.testing.assert_allclose(ends[2][0], cut[1], atol=TOL)
    span = sum(abs(p["sweep"]) for p in trim_pieces(c.pieces, c, lo, hi))
    assert span == pytest.approx(abs(crown["sweep"]) * 0.3, rel=0.05)


def test_trim_pieces_cut_on_the_curve():
    c = chain_curve([Line([0, 0], [1, 0]), Arc([1, 1], 1.0, -np.pi / 2, np.pi),
                     EllipseArc([0, 2], 1.0, 0.5, 0.0, 0.0, np.pi)])
    a, b = c.domain
    lo, hi = a + 0.1 * (b - a), a + 0.8 * (b - a)
    got = trim_pieces(c.pieces, c, lo, hi)
    assert [p["kind"] for p in got] == ["line", "arc", "ellipse"]
    np.testing.assert_allclose(got[0]["start"], c.evaluate(np.array([lo]))[0], atol=1e-12)
    np.testing.assert_allclose(got[-1]["end"], c.evaluate(np.array([hi]))[0], atol=1e-12)
    for p in got:
        piece = piece_from_json(p)
        u = np.linspace(*p["domain"], 50)
        assert piece.foot(c.evaluate(u))[1].max() < 1e-12
        np.testing.assert_allclose(piece.start, c.evaluate(np.array([p["domain"][0]]))[0],
                                   atol=1e-12)
        np.testing.assert_allclose(piece.end, c.evaluate(np.array([p["domain"][1]]))[0],
                                   atol=1e-12)


# ----------------------------------------------------------------- primitives: IFC





def test_ifc_composite_of_trimmed_conics_and_lines(tmp_path):
    import ifcopenshell
    import ifcopenshell.util.element as util

    curves = _curves()
    f = ifcopenshell.open(_run(ex.export_ifc, tmp_path / "p.ifc", curves))
    _validate(f)
    angle = [u for u in f.by_type("IfcSIUnit") if u.UnitType == "PLANEANGLEUNIT"]
    assert angle and angle[0].Name == "RADIAN"
    comps = f.by_type("IfcCompositeCurve")
    assert len(comps) == 3
    # IFC's derived ClosedCurve (last Transition ≠ DISCONTINUOUS): the arch and the
    # elliptical arc are open, the full circle a loop
    assert [cc.Segments[-1].Transition != "DISCONTINUOUS" for cc in comps] == \
        [c.closed for c in curves] == [False, True, False]
    assert all(s.Transition == "CONTINUOUS" for cc in comps for s in cc.Segments[:-1])
    segs = [s for cc in comps for s in cc.Segments]
    assert len(segs) == len(_truth())
    for seg, piece in zip(segs, _truth()):
        tc = seg.ParentCurve
        assert tc.is_a("IfcTrimmedCurve")
        basis = tc.BasisCurve
        pts = [next(x for x in t if x.is_a("IfcCartesianPoint")).Coordinates
               for t in (tc.Trim1, tc.Trim2)]
        _same_ends(pts, piece)
        if piece.kind == "line":
            assert basis.is_a("IfcLine")
            continue
        pos = basis.Position
        np.testing.assert_allclose(pos.Location.Coordinates, _w(piece.centre)[0], atol=TOL)
        axis = np.asarray(pos.Axis.DirectionRatios)
        np.testing.assert_allclose(np.abs(axis @ NORMAL), 1.0, atol=1e-12)
        assert seg.SameSense == (piece.sweep >= 0)
        if piece.kind == "arc":
            assert basis.is_a("IfcCircle")
            assert basis.Radius == pytest.approx(piece.radius, abs=TOL)
        else:
            assert basis.is_a("IfcEllipse")
            assert (basis.SemiAxis1, basis.SemiAxis2) == pytest.approx((piece.a, piece.b),
                                                                       abs=TOL)
    # what a viewer draws (IfcOpenShell's iterator): every curve, on the true pieces
    notes = f.by_type("IfcAnnotation")
    shown = _shown(f)
    assert set(shown) == {a.id() for a in notes}
    truth = [_arch_pieces(), [_circle_piece()], [_ellipse_piece()]]
    for a, pieces in zip(notes, truth):
        v = shown[a.id()]
        assert len(v) >= 20
        loc = FRAME.to_2d(v)
        assert np.abs((v - FRAME.origin) @ NORMAL).max() < 1e-9
        dist = np.min([p.foot(loc)[1] for p in pieces], axis=0)
        assert dist.max() < 1e-9
    props = util.get_psets(notes[1])["CF_Provenance"]
    assert props["PieceCount"] == 1.0 and props["Piece1Kind"] == "arc"
    assert props["Piece1Radius"] == pytest.approx(0.75, abs=TOL)
    assert props["Piece1Sweep"] == pytest.approx(360.0)


def test_ifc_fitted_arch_keeps_centres_radii_and_stderr(tmp_path):
    import ifcopenshell
    import ifcopenshell.util.element as util

    from curveflow.nodes.arch.synth import arch_sample
    from curveflow.nodes.primitives.select import fit_primitives

    s = arch_sample("pointed_equilateral", n=800, sigma=0.004, jamb=0.4, seed=3)
    fit = fit_primitives(s.xyz, 0.004)
    c = chain_curve(fit.pieces, frame=FRAME)
    f = ifcopenshell.open(_run(ex.export_ifc, tmp_path / "a.ifc", [c]))
    _validate(f)
    circles = f.by_type("IfcCircle")
    arcs = [p for p in fit.pieces if p.kind == "arc"]
    assert len(circles) == len(arcs) >= 2
    for e, p in zip(circles, arcs):
        np.testing.assert_allclose(e.Position.Location.Coordinates, _w(p.centre)[0], atol=TOL)
        assert e.Radius == pytest.approx(p.radius, abs=TOL)
    props = util.get_psets(f.by_type("IfcAnnotation")[0])["CF_Provenance"]
    k = 1 + [p.kind for p in fit.pieces].index("arc")
    assert props[f"Piece{k}StderrRadius"] == pytest.approx(arcs[0].stderr["radius"])
    assert props[f"Piece{k}StderrRadius"] > 0


# ----------------------------------------------------------------- primitives: 3DM

def test_3dm_arc_line_curves_polycurve_and_exact_ellipse(tmp_path):
    import rhino3dm

    m = rhino3dm.File3dm.Read(_run(ex.export_3dm, tmp_path / "p.3dm", _curves()))
    objs = list(m.Objects)
    assert len(objs) == 3
    poly, circle, ellipse = (o.Geometry for o in objs)
    assert isinstance(poly, rhino3dm.PolyCurve) and poly.SegmentCount == 5
    segs = [poly.SegmentCurve(i) for i in range(poly.SegmentCount)]
    assert [type(s).__name__ for s in segs] == ["LineCurve", "ArcCurve", "ArcCurve",
                                                "ArcCurve", "LineCurve"]
    assert isinstance(circle, rhino3dm.ArcCurve) and circle.IsCompleteCircle

    def xyz(p):
        return np.array([p.X, p.Y, p.Z])

    for crv, piece in zip([*segs, circle], _truth()[:6]):
        _same_ends((xyz(crv.PointAtStart), xyz(crv.PointAtEnd)), piece)
        if piece.kind == "arc":
            np.testing.assert_allclose(xyz(crv.Arc.Center), _w(piece.centre)[0], atol=TOL)
            assert crv.Radius == pytest.approx(piece.radius, abs=TOL)
            d = crv.Domain
            mid = xyz(crv.PointAt(0.5 * (d.T0 + d.T1)))
            np.testing.assert_allclose(mid, _w(piece.point(np.array([0.5])))[0], atol=TOL)
    assert isinstance(ellipse, rhino3dm.NurbsCurve) and ellipse.IsRational
    e = _ellipse_piece()
    d = ellipse.Domain
    pts = np.array([xyz(ellipse.PointAt(t)) for t in np.linspace(d.T0, d.T1, 100)])
    assert e.foot(FRAME.to_2d(pts))[1].max() < 1e-9
    _same_ends((pts[0], pts[-1]), e)
    us = objs[1].Attributes
    assert us.GetUserString("piece_count") == "1.0"
    assert float(us.GetUserString("piece_1_radius")) == pytest.approx(0.75, abs=TOL)
    assert us.GetUserString("piece_1_kind") == "arc"


# ----------------------------------------------------------------- primitives: SVG, JSON

def _svg_parts(pieces) -> list[tuple]:
    """(piece, f0, f1): the SVG segments a chain is written as (arcs over 120° in
    equal parts)."""
    out = []
    for p in pieces:
        m = 1 if p.kind == "line" else max(1, int(np.ceil(abs(p.sweep) / (2 * np.pi / 3)
                                                           - 1e-9)))
        out += [(p, k / m, (k + 1) / m) for k in range(m)]
    return out


def test_svg_arcs_and_lines_read_back_with_svgelements(tmp_path):
    from svgelements import Arc as SvgArc
    from svgelements import Line as SvgLine
    from svgelements import Path as SvgPath

    path = _run(ex.export_svg, tmp_path / "p.svg", _curves(frame=None))
    els = ET.parse(path).getroot().findall(".//{http://www.w3.org/2000/svg}path")
    assert len(els) == 3
    truth = [_arch_pieces(), [_circle_piece()], [_ellipse_piece()]]
    for el, pieces in zip(els, truth):
        d = el.get("d")
        assert "C" not in d and "Q" not in d
        segs = [s for s in SvgPath(d) if isinstance(s, SvgArc | SvgLine)]
        parts = _svg_parts(pieces)
        assert [type(s).__name__ for s in segs] == \
            ["Line" if p.kind == "line" else "Arc" for p, _, _ in parts]
        for seg, (piece, f0, f1) in zip(segs, parts):
            ends = np.array([[seg.start.x, seg.start.y], [seg.end.x, seg.end.y]])
            np.testing.assert_allclose(ends, piece.point(np.array([f0, f1])), atol=TOL)
            if isinstance(seg, SvgLine):
                continue
            np.testing.assert_allclose([seg.center.x, seg.center.y], piece.centre, atol=TOL)
            if piece.kind == "arc":
                assert (seg.rx, seg.ry) == pytest.approx((piece.radius,) * 2, abs=TOL)
            else:
                assert (seg.rx, seg.ry) == pytest.approx((piece.a, piece.b), abs=TOL)
            pts = np.array([[q.x, q.y] for q in (seg.point(t) for t in np.linspace(0, 1, 30))])
            assert piece.foot(pts)[1].max() < 1e-9
    assert len(_svg_parts([_circle_piece()])) == 3


def test_json_keeps_pieces(tmp_path):
    curves = _curves()
    doc = json.loads(Path(_run(ex.export_json, tmp_path / "p.json", curves)).read_text())
    assert doc["version"] == 3
    for item, c in zip(doc["items"], curves):
        np.testing.assert_array_equal(item["weights"], c.weights)
        assert item["pieces"] == [dict(p) for p in c.pieces]
    back = [piece_from_json(p) for item in doc["items"] for p in item["pieces"]]
    for got, want in zip(back, _truth()):
        assert got.kind == want.kind
        if want.kind == "arc":
            np.testing.assert_allclose(got.centre, want.centre, atol=TOL)
            assert got.radius == pytest.approx(want.radius, abs=TOL)
        np.testing.assert_allclose(got.start, want.start, atol=TOL)
        np.testing.assert_allclose(got.end, want.end, atol=TOL)


def test_primitive_items_carry_trimmed_pieces():
    items = export_items(_curves(), None, world=True)
    assert [it.kind for it in items] == ["primitives"] * 3
    assert [len(it.pieces) for it in items] == [5, 1, 1]
    assert all("plane" in p for it in items for p in it.pieces)


def test_clockwise_wide_ellipse_in_dxf_ifc_3dm(tmp_path):
    """An elliptical arch (a > b, turning clockwise) lands on its ellipse in every
    reader: DXF ELLIPSE (major axis a, no parameter shift), IFC IfcEllipse (SameSense
    false), 3DM rational NurbsCurve."""
    import ifcopenshell
    import rhino3dm

    (piece,) = arch_pieces("elliptical", span=3.0, rise=1.0)
    assert piece.a > piece.b and piece.sweep < 0
    c = chain_curve([piece], frame=FRAME)

    def on_ellipse(xyz):
        xyz = np.asarray(xyz, dtype=np.float64)
        assert np.abs((xyz - FRAME.origin) @ NORMAL).max() < 1e-9
        assert piece.foot(FRAME.to_2d(xyz))[1].max() < 1e-9

    doc = read_dxf(_run(ex.export_dxf, tmp_path / "e.dxf", [c], entities="spline"))
    (e,) = doc.modelspace()
    assert e.dxftype() == "ELLIPSE" and e.dxf.ratio == pytest.approx(piece.b / piece.a)
    tool = e.construction_tool()
    pts = np.array(list(tool.vertices(np.linspace(tool.start_param, tool.end_param, 40))))
    on_ellipse(pts)
    _same_ends((pts[0], pts[-1]), piece)
    f = ifcopenshell.open(_run(ex.export_ifc, tmp_path / "e.ifc", [c]))
    _validate(f)
    (seg,) = f.by_type("IfcCompositeCurveSegment")
    assert seg.SameSense is False and seg.ParentCurve.BasisCurve.is_a("IfcEllipse")
    (shown,) = _shown(f).values()
    on_ellipse(shown)
    m = rhino3dm.File3dm.Read(_run(ex.export_3dm, tmp_path / "e.3dm", [c]))
    g = next(iter(m.Objects)).Geometry
    d = g.Domain
    on_ellipse([[p.X, p.Y, p.Z] for p in (g.PointAt(t) for t in np.linspace(d.T0, d.T1, 40))])


# ----------------------------------------------------------------- closed chains

def _d_shape():
    """A half column against a wall: a semicircle and its flat face, corners at both
    joints (the seam one of them), exact."""
    arc = Arc([0.3, -0.2], 0.6, -np.pi / 2, np.pi)
    return [arc, Line(arc.end, arc.start)]


def _fitted_rounded_rect():
    """fit.primitives' closed chain of a noisy rounded rectangle (4 lines, 4 arcs,
    tangent all round), the scan starting mid-side: real output, closed by the fit."""
    from curveflow.graph.registry import REGISTRY
    from curveflow.nodes.arch.synth import sample_chain
    from curveflow.nodes.types import Points

    w, h, r = 1.2, 0.8, 0.15
    cs = [(w / 2 - r, h / 2 - r), (-w / 2 + r, h / 2 - r), (-w / 2 + r, -h / 2 + r),
          (w / 2 - r, -h / 2 + r)]
    truth = []
    for k in range(4):
        arc = Arc(cs[k], r, k * np.pi / 2, np.pi / 2)
        nxt = Arc(cs[(k + 1) % 4], r, (k + 1) * np.pi / 2, np.pi / 2)
        truth += [arc, Line(arc.end, nxt.start)]
    xy = np.roll(sample_chain(truth, 1000, 0.003, np.random.default_rng(81198)), -120, axis=0)
    spec = REGISTRY.get("fit.primitives")
    (curve,) = spec.run(spec.params(), points=Points(xy, ordered=True))["curves"]
    assert curve.closed and len(curve.pieces) == 8
    return [piece_from_json(p) for p in curve.pieces]


@pytest.fixture(scope="module")
def closed_chains():
    """Closed chains as fit.primitives writes them (closed NURBS with their pieces):
    the exact D-shape and a fitted rounded rectangle, in FRAME's oblique plane."""
    out = []
    for pieces in (_d_shape(), _fitted_rounded_rect()):
        c = chain_curve(pieces, closed=True, frame=FRAME)
        out.append((c.to_3d(), [piece_from_json(p) for p in c.pieces]))
    return out


def _loop_closes(ends: list[tuple[np.ndarray, np.ndarray]]) -> None:
    """Consecutive (start, end) pairs meet, and the last end is the first start."""
    for (_, e), (s, _) in zip(ends, ends[1:] + ends[:1]):
        np.testing.assert_allclose(e, s, atol=TOL)


def test_closed_chain_dxf_entities_close_the_loop(tmp_path, closed_chains):
    import dxfgrabber

    for i, (curve, pieces) in enumerate(closed_chains):
        path = _run(ex.export_dxf, tmp_path / f"c{i}.dxf", [curve], entities="spline")
        ents = list(read_dxf(path).modelspace())
        assert [e.dxftype() for e in ents] == [p.kind.upper() for p in pieces]
        grab = dxfgrabber.readfile(path).entities
        ends = []
        for e, g, piece in zip(ents, grab, pieces):
            if e.dxftype() == "LINE":
                got = (np.array(e.dxf.start), np.array(e.dxf.end))
                _same_ends((g.start, g.end), piece)
            else:
                np.testing.assert_allclose(e.ocs().to_wcs(e.dxf.center), _w(piece.centre)[0],
                                           atol=TOL)
                assert e.dxf.radius == g.radius == pytest.approx(piece.radius, abs=TOL)
                got = (np.array(e.start_point), np.array(e.end_point))
                if piece.sweep < 0:  # DXF arcs run counter-clockwise
                    got = got[::-1]
            _same_ends(got, piece)
            ends.append(got)
        _loop_closes(ends)


def test_closed_chain_ifc_composite_closes_and_is_drawn_round(tmp_path, closed_chains):
    import ifcopenshell

    for i, (curve, pieces) in enumerate(closed_chains):
        f = ifcopenshell.open(_run(ex.export_ifc, tmp_path / f"c{i}.ifc", [curve]))
        _validate(f)
        (comp,) = f.by_type("IfcCompositeCurve")
        assert len(comp.Segments) == len(pieces)
        assert comp.Segments[-1].Transition != "DISCONTINUOUS"  # IFC's ClosedCurve
        ends = []
        for seg, piece in zip(comp.Segments, pieces):
            tc = seg.ParentCurve
            pts = [np.array(next(x for x in t if x.is_a("IfcCartesianPoint")).Coordinates)
                   for t in (tc.Trim1, tc.Trim2)]
            _same_ends(pts, piece)
            if piece.kind == "arc":
                np.testing.assert_allclose(tc.BasisCurve.Position.Location.Coordinates,
                                           _w(piece.centre)[0], atol=TOL)
                assert tc.BasisCurve.Radius == pytest.approx(piece.radius, abs=TOL)
            ends.append(tuple(pts) if seg.SameSense else tuple(pts[::-1]))
        _loop_closes(ends)
        (shown,) = _shown(f).values()  # what a viewer draws: on the pieces, all round
        loc = FRAME.to_2d(shown)
        feet = [p.foot(loc) for p in pieces]
        assert np.min([d for _, d in feet], axis=0).max() < 1e-9
        for piece, (frac, d) in zip(pieces, feet):  # every piece drawn, the last too
            if piece.kind == "line":  # its two ends
                ends = np.linalg.norm(loc[:, None] - np.array([piece.start, piece.end]), axis=2)
                assert (ends.min(axis=0) < 1e-9).all()
            else:  # vertices inside it
                assert ((d < 1e-9) & (frac > 0.2) & (frac < 0.8)).any()


def test_closed_chain_3dm_polycurve_is_closed(tmp_path, closed_chains):
    import rhino3dm

    for i, (curve, pieces) in enumerate(closed_chains):
        m = rhino3dm.File3dm.Read(_run(ex.export_3dm, tmp_path / f"c{i}.3dm", [curve]))
        (obj,) = m.Objects
        g = obj.Geometry
        assert isinstance(g, rhino3dm.PolyCurve) and g.IsClosed
        assert g.SegmentCount == len(pieces)
        for k, piece in enumerate(pieces):
            seg = g.SegmentCurve(k)
            s, e = seg.PointAtStart, seg.PointAtEnd
            _same_ends((np.array([s.X, s.Y, s.Z]), np.array([e.X, e.Y, e.Z])), piece)
            if piece.kind == "arc":
                c = seg.Arc.Center
                np.testing.assert_allclose([c.X, c.Y, c.Z], _w(piece.centre)[0], atol=TOL)
                assert seg.Radius == pytest.approx(piece.radius, abs=TOL)


def test_closed_chain_svg_path_is_closed_and_json_keeps_the_loop(tmp_path, closed_chains):
    from svgelements import Arc as SvgArc
    from svgelements import Close
    from svgelements import Line as SvgLine
    from svgelements import Path as SvgPath

    for i, (_, pieces) in enumerate(closed_chains):
        flat = chain_curve(pieces, closed=True)  # in plane coordinates
        path = _run(ex.export_svg, tmp_path / f"c{i}.svg", [flat])
        (el,) = ET.parse(path).getroot().findall(".//{http://www.w3.org/2000/svg}path")
        segs = list(SvgPath(el.get("d")))
        assert isinstance(segs[-1], Close)
        drawn = [s for s in segs if isinstance(s, SvgArc | SvgLine) and not isinstance(s, Close)]
        assert len(drawn) == len(_svg_parts(pieces))
        for seg, (piece, f0, f1) in zip(drawn, _svg_parts(pieces)):
            ends = np.array([[seg.start.x, seg.start.y], [seg.end.x, seg.end.y]])
            np.testing.assert_allclose(ends, piece.point(np.array([f0, f1])), atol=TOL)
            if isinstance(seg, SvgArc):
                np.testing.assert_allclose([seg.center.x, seg.center.y], piece.centre,
                                           atol=TOL)
                assert seg.rx == pytest.approx(piece.radius, abs=TOL)
        np.testing.assert_allclose([drawn[-1].end.x, drawn[-1].end.y],
                                   [drawn[0].start.x, drawn[0].start.y], atol=TOL)
        doc = json.loads(Path(_run(ex.export_json, tmp_path / f"c{i}.json", [flat]))
                         .read_text())
        (item,) = doc["items"]
        assert item["closed"] is True
        back = [piece_from_json(p) for p in item["pieces"]]
        _loop_closes([(p.start, p.end) for p in back])
        for got, want in zip(back, pieces):
            if want.kind == "arc":
                np.testing.assert_allclose(got.centre, want.centre, atol=TOL)
                assert got.radius == pytest.approx(want.radius, abs=TOL)
