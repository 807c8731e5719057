"""export.*: read every file back with ezdxf / ifcopenshell / rhino3dm (no mocks) and
compare the curves with ours to 1e-6 of the curve size."""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from dxf_readback import read_dxf
from ifc_readback import shown_curves as _shown
from ifc_readback import validate_ifc as _validate
from scipy.interpolate import BSpline, make_interp_spline
from scipy.spatial import cKDTree

from curveflow.graph import Output, Params, node
from curveflow.graph.errors import InputError
from curveflow.nodes.export import nodes as ex
from curveflow.nodes.export.geometry import clamp, size_of, split_curve
from curveflow.nodes.types import Curve, Frame, Points, Skeleton

TOL = 1e-6


def _open2d() -> Curve:
    x = np.linspace(0, 4, 9)
    s = make_interp_spline(x, np.c_[x, np.sin(x)], k=3)
    return Curve(s.t, s.c, 3)


def _periodic2d() -> Curve:
    th = np.linspace(0, 2 * np.pi, 11)
    p = np.c_[2 * np.cos(th) + 0.3 * np.cos(3 * th), np.sin(th)]
    p[-1] = p[0]
    s = make_interp_spline(th, p, k=3, bc_type="periodic")
    return Curve(s.t, s.c, 3, closed=True)


def _helix3d() -> Curve:
    u = np.linspace(0, 3, 12)
    s = make_interp_spline(u, np.c_[np.cos(u), np.sin(u), 0.2 * u], k=3)
    return Curve(s.t, s.c, 3)


FRAME = Frame(np.array([10.0, 20.0, 5.0]), np.array([0.0, 1.0, 0.0]),
              np.array([0.0, 0.0, 1.0]))
CURVES = {"open": _open2d, "periodic": _periodic2d, "helix": _helix3d}


def _curves():
    return [_open2d(), _periodic2d(), _helix3d()]


def _check(ref: Curve, evaluate, n: int = 400) -> None:
    """``evaluate(s)`` at normalised s ∈ [0, 1] must match ``ref`` to TOL·size."""
    a, b = ref.domain
    s = np.linspace(0, 1, n)
    want = ref.evaluate(a + s * (b - a))
    want = want if want.shape[1] == 3 else np.column_stack([want, np.zeros(n)])
    got = evaluate(s)
    assert np.abs(got - want).max() <= TOL * size_of(want)


def _run(spec, path, curves, **kw):
    layers = kw.pop("layers", None)
    out = spec.run(spec.params(path=str(path), **kw), curves=curves, layers=layers)
    assert out["files"].paths == (os.path.abspath(path),)
    return out["files"].paths[0]


def test_clamp_keeps_geometry_of_periodic_curve():
    c = _periodic2d()
    cc = clamp(c)
    t, ctrl, p = cc.knots, cc.control, cc.degree
    assert np.all(t[:4] == t[0]) and np.all(t[-4:] == t[-1])
    u = np.linspace(*c.domain, 1000)
    assert np.abs(BSpline(t, ctrl, p)(u) - c.evaluate(u)).max() < 1e-12


def _dxf_eval(sp):
    tool = sp.construction_tool()
    k = np.asarray(tool.knots())
    return lambda s: np.array([tool.point(k[0] + x * (k[-1] - k[0])) for x in s])


def test_dxf_round_trip(tmp_path):
    seq = Points(np.array([[0.0, 0], [1, 0], [1, 1]]), ordered=True, closed=True)
    seq3 = Points(np.array([[0.0, 0, 0], [1, 0, 2], [1, 1, 3]]), ordered=True)
    path = _run(ex.export_dxf, tmp_path / "c.dxf", [*_curves(), seq, seq3],
                layers=["open", "periodic", "helix", "poly", "poly3"])
    doc = read_dxf(path)
    msp = doc.modelspace()
    splines = msp.query("SPLINE")
    assert [s.dxf.layer for s in splines] == ["open", "periodic", "helix"]
    for ref, sp in zip(_curves(), splines):
        assert sp.dxf.degree == 3
        assert bool(sp.closed) == ref.closed  # closed curves are closed in the file
        _check(ref, _dxf_eval(sp))
    assert splines[0].dxf.flags & splines[0].PLANAR
    lw = next(e for e in msp.query("LWPOLYLINE") if e.dxf.layer == "poly")
    assert lw.closed
    np.testing.assert_allclose(np.array(lw.get_points("xy")), seq.xyz)
    p3 = next(e for e in msp.query("POLYLINE") if e.dxf.layer == "poly3")
    np.testing.assert_allclose([v.dxf.location for v in p3.vertices], seq3.xyz)
    assert {"open", "periodic", "helix", "poly", "poly3"} <= {ly.dxf.name for ly in doc.layers}


def test_dxf_polyline_copies_for_readers_without_spline(tmp_path):
    """entities='both' (default): a polyline copy of every spline, within tolerance, on
    a '<layer>_polyline' layer that is off; 'spline' and 'polyline' write one kind."""
    curves = _curves()
    doc = read_dxf(_run(ex.export_dxf, tmp_path / "b.dxf", curves,
                        layers=["open", "periodic", "helix"]))
    for ref, name in zip(curves, ["open", "periodic", "helix"]):
        layer = doc.layers.get(name + "_polyline")
        assert layer.is_off()
        (copy,) = [e for e in doc.modelspace() if e.dxf.layer == name + "_polyline"]
        xyz = np.array(copy.get_points("xy")) if copy.dxftype() == "LWPOLYLINE" else \
            np.array([v.dxf.location for v in copy.vertices])
        dense = ref.evaluate(np.linspace(*ref.domain, 200_000))
        gap = cKDTree(dense).query(xyz[:, : ref.dim])[0].max()
        assert gap <= ref.length() / 200_000  # the vertices lie on the curve
        assert bool(copy.is_closed) == ref.closed and len(xyz) >= 20
    only = read_dxf(_run(ex.export_dxf, tmp_path / "s.dxf", curves, entities="spline"))
    assert len(only.modelspace().query("SPLINE")) == 3
    assert not only.modelspace().query("LWPOLYLINE POLYLINE")
    poly = read_dxf(_run(ex.export_dxf, tmp_path / "p.dxf", curves, entities="polyline",
                         tolerance=1e-4))
    assert not poly.modelspace().query("SPLINE")
    assert len(poly.modelspace().query("LWPOLYLINE POLYLINE")) == 3


def test_dxf_polyline_within_tolerance():
    from curveflow.nodes.export.geometry import polyline_of

    for ref in _curves():
        tol = 1e-4 * size_of(ref.sample(100))
        pts = polyline_of(ref, tol)
        # distance of dense curve points to the polyline's segments
        dense = ref.evaluate(np.linspace(*ref.domain, 5000))
        a, b = pts[:-1], pts[1:]
        ab = b - a
        t = np.clip(np.einsum("kij,ij->ki", dense[:, None] - a, ab) /
                    np.einsum("ij,ij->i", ab, ab), 0, 1)
        d = np.linalg.norm(dense[:, None] - (a + t[..., None] * ab), axis=2).min(axis=1)
        assert d.max() <= 1.5 * tol
        assert len(pts) < 600


def test_dxf_header_frames_the_drawing(tmp_path):
    framed = Curve(_open2d().knots, _open2d().control, 3, frame=FRAME)
    doc = read_dxf(_run(ex.export_dxf, tmp_path / "h.dxf", [framed, _helix3d()]))
    h = doc.header
    assert h["$INSUNITS"] == 6 and h["$MEASUREMENT"] == 1
    pts = np.vstack([framed.to_3d().sample(500), _helix3d().sample(500)])
    lo, hi = np.array(h["$EXTMIN"]), np.array(h["$EXTMAX"])
    eps = 1e-6 * size_of(pts)
    assert np.all(lo <= pts.min(axis=0) + eps) and np.all(hi >= pts.max(axis=0) - eps)
    assert np.all(lo >= pts.min(axis=0) - 0.05 * size_of(pts))
    lim0, lim1 = np.array(h["$LIMMIN"]), np.array(h["$LIMMAX"])
    assert np.all(lim0 <= lo[:2]) and np.all(lim1 >= hi[:2])
    # a 1:1 print of the model (LibreCAD dxf2pdf): paper = limits, origin at LIMMIN
    pmin, pmax = doc.paperspace().get_paper_limits()
    np.testing.assert_allclose(np.array(pmax) - np.array(pmin), lim1 - lim0)
    np.testing.assert_allclose(np.array(h["$PINSBASE"])[:2], -lim0)
    mm = read_dxf(_run(ex.export_dxf, tmp_path / "mm.dxf", [_open2d()], units="mm"))
    assert mm.header["$INSUNITS"] == 4


def test_dxf_one_layer_per_section_and_inferred_dashed(tmp_path):
    """'section::branch' layer paths: one DXF layer per section; an inferred stretch is
    its own SPLINE on '<section>_inferred' (dashed), cut exactly from the curve."""
    c = _open2d()
    a, b = c.domain
    gap = (a + 0.4 * (b - a), a + 0.6 * (b - a))
    bridged = Curve(c.knots, c.control, 3, inferred=[gap])
    doc = read_dxf(_run(ex.export_dxf, tmp_path / "i.dxf", [bridged, _periodic2d()],
                        layers=["sec_a::0", "sec_a::1"], entities="spline"))
    splines = doc.modelspace().query("SPLINE")
    assert [s.dxf.layer for s in splines] == ["sec_a", "sec_a_inferred", "sec_a", "sec_a"]
    assert doc.layers.get("sec_a_inferred").dxf.linetype == "CF_INFERRED"
    pattern = doc.linetypes.get("CF_INFERRED").pattern_tags.tags
    assert len(pattern) > 2
    pieces = splines[:3]
    ends = [(sp.construction_tool().point(sp.construction_tool().knots()[0]),
             sp.construction_tool().point(sp.construction_tool().knots()[-1]))
            for sp in pieces]
    want = c.evaluate(np.array([a, *gap, b]))
    got = np.array([ends[0][0], ends[0][1], ends[1][1], ends[2][1]])[:, :2]
    np.testing.assert_allclose(got, want, atol=1e-12)
    np.testing.assert_allclose(np.array(ends[1][0])[:2], want[1], atol=1e-12)
    mid = pieces[1].construction_tool()
    k = mid.knots()
    u = np.linspace(0, 1, 50)
    np.testing.assert_allclose(np.array([mid.point(k[0] + x * (k[-1] - k[0])) for x in u])
                               [:, :2], c.evaluate(gap[0] + u * (gap[1] - gap[0])),
                               atol=1e-9)


def test_dxf_open_curve_knots_exact(tmp_path):
    c = _open2d()
    sp = read_dxf(_run(ex.export_dxf, tmp_path / "o.dxf", [c])).modelspace().query(
        "SPLINE")[0]
    np.testing.assert_array_equal(np.array(sp.knots), c.knots)
    np.testing.assert_array_equal(np.array(sp.control_points)[:, :2], c.control)


def test_frame_curve_exported_in_world_coordinates(tmp_path):
    c2 = _open2d()
    framed = Curve(c2.knots, c2.control, 3, frame=FRAME)
    sp = read_dxf(_run(ex.export_dxf, tmp_path / "w.dxf", [framed])).modelspace()\
        .query("SPLINE")[0]
    np.testing.assert_allclose(np.array(sp.control_points), FRAME.to_3d(c2.control))
    assert sp.dxf.flags & sp.PLANAR
    np.testing.assert_allclose(np.abs(sp.dxf.extrusion), np.abs(FRAME.normal), atol=1e-12)
    sp2 = read_dxf(_run(ex.export_dxf, tmp_path / "l.dxf", [framed], world=False))\
        .modelspace().query("SPLINE")[0]
    np.testing.assert_allclose(np.array(sp2.control_points)[:, :2], c2.control)


def _eval_ifc_bspline(e) -> BSpline:
    knots = np.repeat(np.asarray(e.Knots, float), e.KnotMultiplicities)
    ctrl = np.array([p.Coordinates for p in e.ControlPointsList], float)
    return BSpline(knots, ctrl, e.Degree)






def test_ifc_round_trip_and_validates(tmp_path):
    import ifcopenshell
    import ifcopenshell.util.element as util

    seq = Points(np.array([[0.0, 0, 0], [1, 0, 2], [1, 1, 3]]), ordered=True, closed=True)
    path = _run(ex.export_ifc, tmp_path / "c.ifc", [*_curves(), seq],
                layers=["sec::0", "sec::1", "sec::2", "other"])
    f = ifcopenshell.open(path)
    assert f.schema == "IFC4"
    _validate(f)
    unit = f.by_type("IfcSIUnit")[0]
    assert unit.UnitType == "LENGTHUNIT" and unit.Prefix is None and unit.Name == "METRE"
    for cls in ("IfcProject", "IfcSite", "IfcBuilding", "IfcBuildingStorey"):
        assert len(f.by_type(cls)) == 1
    notes = f.by_type("IfcAnnotation")
    assert [a.Name for a in notes] == ["sec/0", "sec/1", "sec/2", "other"]
    assert all(a.ContainedInStructure[0].RelatingStructure.is_a("IfcBuildingStorey")
               for a in notes)
    curves = f.by_type("IfcBSplineCurveWithKnots")
    for ref, e in zip(_curves(), curves):
        assert e.Degree == 3
        b = _eval_ifc_bspline(e)
        _check(ref, lambda s, b=b: b(b.t[3] + s * (b.t[-4] - b.t[3])))
    assert [c.ClosedCurve for c in curves] == [False, True, False]
    reps = {(r.RepresentationIdentifier, r.RepresentationType)
            for r in f.by_type("IfcShapeRepresentation")}
    assert reps == {("Annotation", "Curve3D"), ("Axis", "Curve3D")}
    # layers: one IfcPresentationLayerAssignment per section
    layers = {la.Name: la for la in f.by_type("IfcPresentationLayerAssignment")}
    assert set(layers) == {"sec", "other"}
    assert len(layers["sec"].AssignedItems) == 6  # drawn polyline + exact curve, 3 curves
    # provenance property set
    props = util.get_psets(notes[1])["CF_Provenance"]
    assert props["Layer"] == "sec::1" and props["Inferred"] is False
    assert props["MeasuredLength"] == pytest.approx(_periodic2d().length(), rel=1e-3)
    assert props["InferredLength"] == 0.0
    # a viewer (IfcOpenShell's iterator) draws every annotation where the curve is
    shown = _shown(f)
    assert set(shown) == {a.id() for a in notes}
    for ref, a in zip(_curves(), notes):
        v = shown[a.id()]
        dense = ref.evaluate(np.linspace(*ref.domain, 200_000))
        dense = dense if dense.shape[1] == 3 else np.column_stack([dense, np.zeros(len(dense))])
        assert len(v) >= 20
        assert cKDTree(dense).query(v)[0].max() < ref.length() / 200_000
    poly = f.by_type("IfcIndexedPolyCurve")[-1]
    np.testing.assert_allclose(poly.Points.CoordList, seq.xyz)
    assert poly.Segments[0].wrappedValue[-1] == 1
    # a header that says what the file is
    h = f.header.file_name
    assert h.name == "c.ifc" and h.originating_system.startswith("curveflow")
    assert h.time_stamp[:4].isdigit()


def test_ifc_georeferenced_with_provenance_and_inferred(tmp_path):
    import ifcopenshell
    import ifcopenshell.util.element as util

    off = np.array([512000.0, 5402000.0, 250.0])
    meta = {"source": "/survey/nave.las", "crs": "EPSG:25832", "offset": off.tolist(),
            "section": "section_003_at_1.50m", "chain": ["io.read_points", "method.trend",
                                                          "fit.bspline"], "noise": 0.003}
    c = _helix3d()
    a, b = c.domain
    gap = [[a + 0.3 * (b - a), a + 0.5 * (b - a)]]
    world = Curve(c.knots, c.control + off, 3, inferred=gap, meta=meta)
    f = ifcopenshell.open(_run(ex.export_ifc, tmp_path / "g.ifc", [world],
                               layers=["section_003_at_1.50m::0"]))
    _validate(f)
    (conv,) = f.by_type("IfcMapConversion")
    assert (conv.Eastings, conv.Northings, conv.OrthogonalHeight) == tuple(off)
    assert conv.TargetCRS.Name == "EPSG:25832"
    # coordinates are written relative to the offset the map conversion adds back
    ctrl = np.array([p.Coordinates for e in f.by_type("IfcBSplineCurveWithKnots")
                     for p in e.ControlPointsList])
    assert np.abs(ctrl).max() < 10
    notes = f.by_type("IfcAnnotation")
    assert [n.Description for n in notes] == ["measured", "inferred (bridged across a gap)",
                                              "measured"]
    psets = [util.get_psets(n)["CF_Provenance"] for n in notes]
    assert [p["Inferred"] for p in psets] == [False, True, False]
    p = psets[1]
    assert p["SourceFile"] == "/survey/nave.las" and p["SigmaHat"] == 0.003
    assert p["MethodChain"] == "io.read_points → method.trend → fit.bspline"
    assert p["Section"] == "section_003_at_1.50m"
    assert p["InferredLength"] == pytest.approx(p["PieceLength"])
    assert p["MeasuredLength"] + p["InferredLength"] == pytest.approx(c.length(), rel=1e-4)
    layers = {la.Name for la in f.by_type("IfcPresentationLayerAssignment")}
    assert layers == {"section_003_at_1.50m", "section_003_at_1.50m_inferred"}
    with pytest.raises(InputError, match="offsets"):
        other = Curve(c.knots, c.control, 3, meta={"offset": [1.0, 2.0, 3.0]})
        _run(ex.export_ifc, tmp_path / "two.ifc", [world, other])


def test_3dm_round_trip_periodic_stays_periodic(tmp_path):
    import rhino3dm

    sk = Skeleton(np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 1]]),
                  (np.array([[0.0, 0, 0], [1, 0, 0]]), np.array([[1.0, 0, 0], [1, 1, 1]])),
                  np.array([[0, 1], [1, 2]]))
    path = _run(ex.export_3dm, tmp_path / "c.3dm", [*_curves(), sk],
                layers=["a", "b", "c", "skel"])
    model = rhino3dm.File3dm.Read(path)
    assert model.Settings.ModelUnitSystem == rhino3dm.UnitSystem.Meters
    full = sorted(model.Layers[i].FullPath for i in range(len(model.Layers)))
    assert full == ["a", "b", "c", "skel", "skel::branch_0", "skel::branch_1"]
    objs = list(model.Objects)
    assert len(objs) == 5
    for ref, obj in zip(_curves(), objs[:3]):
        g = obj.Geometry
        assert isinstance(g, rhino3dm.NurbsCurve)
        assert g.IsPeriodic == ref.closed and g.IsClosed == ref.closed
        d = g.Domain
        _check(ref, lambda s, g=g, d=d: np.array(
            [[q.X, q.Y, q.Z] for q in (g.PointAt(d.T0 + x * (d.T1 - d.T0)) for x in s)]))
    assert model.Layers.FindIndex(objs[4].Attributes.LayerIndex).FullPath == \
        "skel::branch_1"
    assert [o.Attributes.Name for o in objs] == ["a", "b", "c", "skel/branch_0",
                                                 "skel/branch_1"]


def test_3dm_sublayers_names_user_strings_and_inferred(tmp_path):
    import rhino3dm

    c = _open2d()
    a, b = c.domain
    meta = {"source": "scan.e57", "section": "s0", "chain": ["method.trend", "fit.bspline"]}
    bridged = Curve(c.knots, c.control, 3, inferred=[[a + 0.5 * (b - a), b]], meta=meta)
    model = rhino3dm.File3dm.Read(_run(ex.export_3dm, tmp_path / "i.3dm",
                                       [bridged, _periodic2d()], layers=["s0::0", "s0::1"]))
    by_index = {model.Layers[i].Index: model.Layers[i] for i in range(len(model.Layers))}
    objs = list(model.Objects)
    paths = [by_index[o.Attributes.LayerIndex].FullPath for o in objs]
    assert paths == ["s0::0", "s0::0_inferred", "s0::1"]
    parent = next(ly for ly in by_index.values() if ly.FullPath == "s0")
    assert all(by_index[o.Attributes.LayerIndex].ParentLayerId == parent.Id for o in objs)
    # the inferred sublayer uses the file's one linetype, Rhino's Dashed (rhino3dm 8
    # crashes when a linetype of a read model is inspected, so the name is checked in
    # the bytes)
    assert by_index[objs[1].Attributes.LayerIndex].LinetypeIndex == 0
    assert by_index[objs[0].Attributes.LayerIndex].LinetypeIndex == -1
    assert len(model.Linetypes) == 1
    assert "Dashed".encode("utf-16-le") in (tmp_path / "i.3dm").read_bytes()
    assert objs[1].Attributes.Name == "s0/0 (inferred)"
    strings = dict(objs[1].Attributes.GetUserStrings())
    assert strings["inferred"] == "true" and strings["source"] == "scan.e57"
    assert strings["chain"] == "method.trend → fit.bspline"
    assert float(strings["inferred_length"]) == pytest.approx(float(strings["length"]))
    assert dict(objs[0].Attributes.GetUserStrings())["inferred"] == "false"
    # the pieces are the curve: measured end = inferred start, exactly
    g0, g1 = objs[0].Geometry, objs[1].Geometry
    e0, s1 = g0.PointAtEnd, g1.PointAtStart
    assert pytest.approx((s1.X, s1.Y), abs=1e-12) == (e0.X, e0.Y)


def test_quality_of_each_curve_goes_into_ifc_and_3dm_provenance(tmp_path):
    """d% (and coverage, Hausdorff) "when known": a Metrics per curve, or one for all,
    on the metrics input of export.ifc / export.3dm."""
    import ifcopenshell
    import ifcopenshell.util.element as util
    import rhino3dm

    from curveflow.nodes.types import Metrics

    per = [Metrics({"d_percent": 81.5, "coverage_percent": 90.0, "hausdorff": 0.01,
                    "seconds": 2.0}), Metrics({"d_percent": 64.0})]
    out = ex.export_ifc.run(ex.export_ifc.params(path=str(tmp_path / "q.ifc")),
                            curves=[_open2d(), _periodic2d()], metrics=per)
    f = ifcopenshell.open(out["files"].paths[0])
    psets = [util.get_psets(a)["CF_Provenance"] for a in f.by_type("IfcAnnotation")]
    assert [p["DPercent"] for p in psets] == [81.5, 64.0]
    assert psets[0]["CoveragePercent"] == 90.0 and psets[0]["Hausdorff"] == 0.01
    assert "CoveragePercent" not in psets[1] and "seconds" not in str(psets[0])
    out = ex.export_3dm.run(ex.export_3dm.params(path=str(tmp_path / "q.3dm")),
                            curves=[_open2d(), _helix3d()], metrics=per[:1])
    model = rhino3dm.File3dm.Read(out["files"].paths[0])
    assert [o.Attributes.GetUserString("d_percent") for o in model.Objects] == \
        ["81.5", "81.5"]
    with pytest.raises(InputError, match="metrics has 2 values for 3 curves"):
        ex.export_ifc.run(ex.export_ifc.params(path=str(tmp_path / "x.ifc")),
                          curves=_curves(), metrics=per)
    assert not (tmp_path / "x.ifc").exists()


def test_split_curve_is_exact():
    c = _periodic2d()
    a, b = c.domain
    pieces = split_curve(c, [[a + 0.1 * (b - a), a + 0.2 * (b - a)],
                             [a + 0.7 * (b - a), b]])
    assert [inf for _, inf in pieces] == [False, True, False, True]
    for piece, _ in pieces:
        lo, hi = piece.domain
        u = np.linspace(lo, hi, 200)
        np.testing.assert_allclose(piece.evaluate(u), c.evaluate(u), atol=1e-12)
    assert sum(p.length() for p, _ in pieces) == pytest.approx(c.length(), rel=1e-4)


def test_svg_2d_flipped(tmp_path):
    seq = Points(np.array([[0.0, 0], [2, 0], [2, 1]]), ordered=True, closed=True)
    path = _run(ex.export_svg, tmp_path / "c.svg", [_open2d(), _periodic2d(), seq])
    root = ET.parse(path).getroot()
    ns = {"s": "http://www.w3.org/2000/svg"}
    assert len(root.findall(".//s:path", ns)) == 2  # B-splines: exact Bézier paths
    assert not root.findall(".//s:polyline", ns)
    poly = root.findall(".//s:polygon", ns)
    assert len(poly) == 1
    pts = np.array([[float(v) for v in p.split(",")] for p in poly[0].get("points").split()])
    np.testing.assert_array_equal(pts, seq.xyz)
    assert "scale(1,-1)" in ET.tostring(root, encoding="unicode")
    with pytest.raises(ValueError, match="2D"):
        _run(ex.export_svg, tmp_path / "h.svg", [_helix3d()])
    assert not (tmp_path / "h.svg").exists()


def test_json_lossless(tmp_path):
    c2 = _periodic2d()
    framed = Curve(c2.knots, c2.control, 3, True, FRAME)
    seq = Points(np.array([[0.0, 0], [1, 2]]), ordered=True)
    path = _run(ex.export_json, tmp_path / "c.json", [framed, _helix3d(), seq],
                layers=["a", "b", "c"])
    doc = json.loads(open(path).read())  # noqa: SIM115
    assert doc["format"] == "curveflow.curves" and doc["version"] == 3
    a = doc["items"][0]
    back = Curve(np.array(a["knots"]), np.array(a["control"]), a["degree"], a["closed"],
                 Frame.from_json(a["frame"]))
    np.testing.assert_array_equal(back.control, framed.control)
    np.testing.assert_array_equal(back.frame.origin, FRAME.origin)
    assert doc["items"][2]["type"] == "polyline"


EXPORTS = [ex.export_dxf, ex.export_ifc, ex.export_3dm, ex.export_svg, ex.export_json]


@pytest.mark.parametrize("spec", EXPORTS)
def test_bad_input_leaves_no_file(tmp_path, spec):
    with pytest.raises(InputError):
        _run(spec, tmp_path / "x.out", [_open2d(), "not a curve"])
    with pytest.raises(InputError, match="layers"):
        _run(spec, tmp_path / "x.out", [_open2d()], layers=["a", "b"])
    with pytest.raises(InputError, match="empty"):
        _run(spec, tmp_path / "x.out", [])
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("spec", EXPORTS)
def test_empty_skeleton_is_an_input_error_not_an_empty_file(tmp_path, spec):
    """An empty skeleton (Trend found nothing) must not give a valid-looking empty
    file with exit 0: InputError, nothing written."""
    empty = Skeleton(np.empty((0, 2)), (), np.empty((0, 2), dtype=np.int64))
    point = Skeleton(np.array([[0.0, 0]]), (np.array([[0.0, 0]]),), np.array([[0, 0]]))
    for value in (empty, point):
        with pytest.raises(InputError, match="nothing to export"):
            _run(spec, tmp_path / "x.out", [value])
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("spec", EXPORTS)
def test_non_finite_coordinates_are_never_written(tmp_path, spec):
    c = _open2d()
    bad = np.array(c.control)
    bad[2, 1] = np.nan
    object.__setattr__(c, "control", bad)  # bypass the type's own check
    with pytest.raises(InputError, match="NaN"):
        _run(spec, tmp_path / "x.out", [c])
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("node_type", ["export.svg", "export.dxf", "export.json"])
def test_export_errors_exit_2_naming_the_node(tmp_path, capsys, node_type):
    """From the command line: an empty skeleton into an export exits 2 with a message
    naming the node, without a traceback, and writes nothing."""
    from curveflow.cli import main
    from curveflow.graph.registry import REGISTRY

    @node("testexport.empty", version="1", outputs={"skeleton": Output(Skeleton)})
    def empty(params: Params) -> dict:
        return {"skeleton": Skeleton(np.empty((0, 3)), (), np.empty((0, 2), dtype=np.int64))}

    try:
        graph = {"curveflow": 1, "name": "empty", "description": "an empty result exported",
                 "nodes": {"trace": {"type": "testexport.empty"},
                           "save": {"type": node_type, "params": {"path": "out.x"},
                                    "inputs": {"curves": "trace.skeleton"}}}}
        path = tmp_path / "g.json"
        path.write_text(json.dumps(graph))
        assert main(["run", str(path), "--no-cache", "--quiet"]) == 2
    finally:
        REGISTRY._specs.pop("testexport.empty", None)
    err = capsys.readouterr().err
    assert "nodes.save" in err and "nothing to export" in err
    assert "Traceback" not in err
    assert not (tmp_path / "out.x").exists()


def test_failing_writer_keeps_old_file(tmp_path, monkeypatch):
    import ezdxf.document

    target = tmp_path / "keep.dxf"
    target.write_text("old")

    def boom(self, filename, **kw):
        with open(filename, "w") as f:
            f.write("half")
        raise OSError("disk full")

    monkeypatch.setattr(ezdxf.document.Drawing, "saveas", boom)
    with pytest.raises(OSError, match="disk full"):
        _run(ex.export_dxf, target, [_open2d()])
    assert target.read_text() == "old"
    assert os.listdir(tmp_path) == ["keep.dxf"]


def test_requires_metadata():
    assert ex.export_dxf.requires == {"ezdxf": "cad"}
    assert ex.export_ifc.requires == {"ifcopenshell": "ifc"}
    assert ex.export_3dm.requires == {"rhino3dm": "rhino"}


def test_reports_export_one_entry_per_section_and_refuses_ambiguous_names(tmp_path):
    from curveflow.graph.registry import REGISTRY
    from curveflow.nodes.types import Report

    spec = REGISTRY.get("export.reports")
    reports = [Report({"type": "semicircular", "radii": [2.0]}, "semicircular arch"),
               Report({"type": "segmental"}, "segmental arch")]
    out = spec.run(spec.params(path=str(tmp_path / "r.json")), reports=reports,
                   layers=["s0::vault", "s1"])
    saved = json.loads((tmp_path / "r.json").read_text())
    assert saved == {"sections": {"s0": dict(reports[0].data), "s1": dict(reports[1].data)}}
    assert out["report"].summary() == "2 reports: s0: semicircular r = 2; s1: segmental"
    with pytest.raises(InputError, match="layers: one per report"):
        spec.run(spec.params(path=str(tmp_path / "x.json")), reports=reports, layers=["s0"])
    with pytest.raises(InputError, match="same section"):
        spec.run(spec.params(path=str(tmp_path / "x.json")), reports=reports,
                 layers=["s0::a", "s0::b"])
    assert not (tmp_path / "x.json").exists()
