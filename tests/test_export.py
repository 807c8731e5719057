"""export.*: read every file back with ezdxf / ifcopenshell / rhino3dm (no mocks) and
compare the curves with ours to 1e-6 of the curve size."""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from scipy.interpolate import BSpline, make_interp_spline

from curveflow.nodes.export import nodes as ex
from curveflow.nodes.export.geometry import clamp, size_of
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
    t, ctrl, p = clamp(c)
    assert np.all(t[:4] == t[0]) and np.all(t[-4:] == t[-1])
    u = np.linspace(*c.domain, 1000)
    assert np.abs(BSpline(t, ctrl, p)(u) - c.evaluate(u)).max() < 1e-12


def test_dxf_round_trip(tmp_path):
    import ezdxf

    seq = Points(np.array([[0.0, 0], [1, 0], [1, 1]]), ordered=True, closed=True)
    seq3 = Points(np.array([[0.0, 0, 0], [1, 0, 2], [1, 1, 3]]), ordered=True)
    path = _run(ex.export_dxf, tmp_path / "c.dxf", [*_curves(), seq, seq3],
                layers=["open", "periodic", "helix", "poly", "poly3"])
    doc = ezdxf.readfile(path)
    splines = doc.modelspace().query("SPLINE")
    assert [s.dxf.layer for s in splines] == ["open", "periodic", "helix"]
    for ref, sp in zip(_curves(), splines):
        tool = sp.construction_tool()
        k = np.asarray(tool.knots())
        assert sp.dxf.degree == 3
        _check(ref, lambda s, tool=tool, k=k: np.array(
            [tool.point(k[0] + x * (k[-1] - k[0])) for x in s]))
    lw = doc.modelspace().query("LWPOLYLINE")[0]
    assert lw.closed and lw.dxf.layer == "poly"
    np.testing.assert_allclose(np.array(lw.get_points("xy")), seq.xyz)
    p3 = doc.modelspace().query("POLYLINE")[0]
    np.testing.assert_allclose([v.dxf.location for v in p3.vertices], seq3.xyz)
    assert {"open", "periodic", "helix", "poly", "poly3"} <= {ly.dxf.name for ly in doc.layers}


def test_dxf_open_curve_knots_exact(tmp_path):
    import ezdxf

    c = _open2d()
    sp = ezdxf.readfile(_run(ex.export_dxf, tmp_path / "o.dxf", [c])).modelspace().query(
        "SPLINE")[0]
    np.testing.assert_array_equal(np.array(sp.knots), c.knots)
    np.testing.assert_array_equal(np.array(sp.control_points)[:, :2], c.control)


def test_frame_curve_exported_in_world_coordinates(tmp_path):
    import ezdxf

    c2 = _open2d()
    framed = Curve(c2.knots, c2.control, 3, frame=FRAME)
    sp = ezdxf.readfile(_run(ex.export_dxf, tmp_path / "w.dxf", [framed])).modelspace()\
        .query("SPLINE")[0]
    np.testing.assert_allclose(np.array(sp.control_points), FRAME.to_3d(c2.control))
    sp2 = ezdxf.readfile(_run(ex.export_dxf, tmp_path / "l.dxf", [framed], world=False))\
        .modelspace().query("SPLINE")[0]
    np.testing.assert_allclose(np.array(sp2.control_points)[:, :2], c2.control)


def _eval_ifc_bspline(e) -> BSpline:
    knots = np.repeat(np.asarray(e.Knots, float), e.KnotMultiplicities)
    ctrl = np.array([p.Coordinates for p in e.ControlPointsList], float)
    return BSpline(knots, ctrl, e.Degree)


def test_ifc_round_trip_and_validates(tmp_path):
    import ifcopenshell
    import ifcopenshell.validate

    seq = Points(np.array([[0.0, 0, 0], [1, 0, 2], [1, 1, 3]]), ordered=True, closed=True)
    path = _run(ex.export_ifc, tmp_path / "c.ifc", [*_curves(), seq])
    f = ifcopenshell.open(path)
    assert f.schema == "IFC4"
    logger = ifcopenshell.validate.json_logger()
    ifcopenshell.validate.validate(f, logger, express_rules=True)
    assert logger.statements == []
    unit = f.by_type("IfcSIUnit")[0]
    assert unit.UnitType == "LENGTHUNIT" and unit.Prefix is None and unit.Name == "METRE"
    for cls in ("IfcProject", "IfcSite", "IfcBuilding", "IfcBuildingStorey"):
        assert len(f.by_type(cls)) == 1
    proxies = f.by_type("IfcBuildingElementProxy")
    assert len(proxies) == 4
    assert all(p.ContainedInStructure[0].RelatingStructure.is_a("IfcBuildingStorey")
               for p in proxies)
    curves = f.by_type("IfcBSplineCurveWithKnots")
    for ref, e in zip(_curves(), curves):
        rep = e
        assert rep.Degree == 3
        b = _eval_ifc_bspline(e)
        _check(ref, lambda s, b=b: b(b.t[3] + s * (b.t[-4] - b.t[3])))
    assert [c.ClosedCurve for c in curves] == [False, True, False]
    reps = f.by_type("IfcShapeRepresentation")
    assert {(r.RepresentationIdentifier, r.RepresentationType) for r in reps} == \
        {("Axis", "Curve3D")}
    poly = f.by_type("IfcIndexedPolyCurve")[0]
    np.testing.assert_allclose(poly.Points.CoordList, seq.xyz)
    assert poly.Segments[0].wrappedValue[-1] == 1


def test_3dm_round_trip_periodic_stays_periodic(tmp_path):
    import rhino3dm

    sk = Skeleton(np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 1]]),
                  (np.array([[0.0, 0, 0], [1, 0, 0]]), np.array([[1.0, 0, 0], [1, 1, 1]])),
                  np.array([[0, 1], [1, 2]]))
    path = _run(ex.export_3dm, tmp_path / "c.3dm", [*_curves(), sk],
                layers=["a", "b", "c", "skel"])
    model = rhino3dm.File3dm.Read(path)
    names = [model.Layers[i].Name for i in range(len(model.Layers))]
    assert names == ["a", "b", "c", "skel_branch_0", "skel_branch_1"]
    objs = list(model.Objects)
    assert len(objs) == 5
    for ref, obj in zip(_curves(), objs[:3]):
        g = obj.Geometry
        assert isinstance(g, rhino3dm.NurbsCurve)
        assert g.IsPeriodic == ref.closed and g.IsClosed == ref.closed
        d = g.Domain
        _check(ref, lambda s, g=g, d=d: np.array(
            [[q.X, q.Y, q.Z] for q in (g.PointAt(d.T0 + x * (d.T1 - d.T0)) for x in s)]))
    assert model.Layers[objs[4].Attributes.LayerIndex].Name == "skel_branch_1"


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
    assert doc["format"] == "curveflow.curves"
    a = doc["items"][0]
    back = Curve(np.array(a["knots"]), np.array(a["control"]), a["degree"], a["closed"],
                 Frame.from_json(a["frame"]))
    np.testing.assert_array_equal(back.control, framed.control)
    np.testing.assert_array_equal(back.frame.origin, FRAME.origin)
    assert doc["items"][2]["type"] == "polyline"


@pytest.mark.parametrize("spec", [ex.export_dxf, ex.export_ifc, ex.export_3dm,
                                  ex.export_svg, ex.export_json])
def test_bad_input_leaves_no_file(tmp_path, spec):
    with pytest.raises(ValueError):
        _run(spec, tmp_path / "x.out", [_open2d(), "not a curve"])
    with pytest.raises(ValueError, match="layers"):
        _run(spec, tmp_path / "x.out", [_open2d()], layers=["a", "b"])
    with pytest.raises(ValueError, match="empty"):
        _run(spec, tmp_path / "x.out", [])
    assert os.listdir(tmp_path) == []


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
