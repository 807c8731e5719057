"""curve.extend (src/nodes/curve/extend.py): an open curve prolonged along the osculating
circle / helix / line of each end, joined G2, the added part marked inferred and
exported on the `_inferred` layer."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from pydantic import ValidationError
from scipy.interpolate import make_interp_spline

from curveflow.graph.errors import InputError
from curveflow.nodes.curve import nodes as curve_nodes
from curveflow.nodes.curve.differential import curve_attributes
from curveflow.nodes.curve.extend import extend_curve
from curveflow.nodes.types import Curve, Frame

R, CENTRE = 1.7, np.array([0.3, -0.2])


def _clean(f, d2, t: np.ndarray) -> Curve:
    """The cubic spline interpolating f at t with the exact second derivative d2 at
    both ends, so the end curvature is the analytic one (to ~1e-10)."""
    b = make_interp_spline(t, f(t), k=3, bc_type=([(2, d2(t[0]))], [(2, d2(t[-1]))]))
    return Curve(b.t, b.c, 3)


def _arc(t0: float = 0.2, t1: float = 1.4) -> Curve:
    def f(t):
        return CENTRE + R * np.column_stack([np.cos(t), np.sin(t)])

    def d2(t):
        return -R * np.array([np.cos(t), np.sin(t)])

    return _clean(f, d2, np.linspace(t0, t1, 400))


def _helix(r: float = 1.2, c: float = 0.3) -> Curve:
    def f(t):
        return np.column_stack([r * np.cos(t), r * np.sin(t), c * t])

    def d2(t):
        return np.array([-r * np.cos(t), -r * np.sin(t), 0.0])

    return _clean(f, d2, np.linspace(0, 3, 600))


def _fit_circle(xy: np.ndarray) -> tuple[np.ndarray, float]:
    """Algebraic (Kåsa) circle through points: exact for points on a circle."""
    a = np.column_stack([2 * xy, np.ones(len(xy))])
    sol = np.linalg.lstsq(a, np.sum(xy**2, axis=1), rcond=None)[0]
    return sol[:2], float(np.sqrt(sol[2] + sol[:2] @ sol[:2]))


def test_arc_goes_on_as_the_same_circle() -> None:
    arc = _arc()
    out = extend_curve(arc, start=0.8, end=1.5)
    a, b = arc.domain
    # the original parameters are kept and the curve is unchanged there
    old = np.linspace(a, b, 777)
    np.testing.assert_allclose(out.evaluate(old), arc.evaluate(old), atol=1e-13)
    assert out.domain[0] < a and out.domain[1] > b and not out.closed
    for lo, hi in out.inferred:  # each added part: on the same circle
        xy = out.evaluate(np.linspace(lo, hi, 3000))
        centre, radius = _fit_circle(xy)
        assert radius == pytest.approx(R, abs=1e-6)
        np.testing.assert_allclose(centre, CENTRE, atol=1e-6)
        assert np.abs(np.linalg.norm(xy - CENTRE, axis=1) - R).max() < 1e-7


def test_inferred_intervals_cover_exactly_the_added_part() -> None:
    arc = _arc()
    a, b = arc.domain
    out = extend_curve(arc, start=0.8, end=1.5)
    (e0, e1), (s0, s1) = out.inferred
    assert (e0, e1) == (b, out.domain[1])
    assert (s0, s1) == (out.domain[0], a)
    assert out.inferred_length() == pytest.approx(0.8 + 1.5, rel=1e-8)
    mid = np.linspace(a, b, 101)[1:-1]
    assert not out.is_inferred(mid).any()
    assert out.is_inferred(np.array([b + 1e-6, a - 1e-6])).all()
    # a curve already carrying inferred intervals keeps them
    marked = Curve(arc.knots, arc.control, 3, inferred=[[0.5, 0.6]])
    assert extend_curve(marked, end=0.1).inferred[0].tolist() == [0.5, 0.6]


def test_join_is_g2() -> None:
    """Tangent and curvature continuous at both joints; C² in the parameter."""
    arc = _arc()
    out = extend_curve(arc, start=0.5, end=0.5)
    for u in arc.domain:
        eps = 1e-7
        left, right = np.array([u - eps]), np.array([u + eps])
        for nu in (1, 2):
            jump = np.abs(out.evaluate(left, nu) - out.evaluate(right, nu)).max()
            assert jump < 1e-5
        at = curve_attributes(out, np.array([u - eps, u + eps]))
        np.testing.assert_allclose(at.curvature, 1 / R, rtol=1e-6)


def test_helix_goes_on_as_the_same_helix() -> None:
    r, c = 1.2, 0.3
    curve = _helix(r, c)
    out = extend_curve(curve, start=1.0, end=2.0)
    for lo, hi in out.inferred:
        u = np.linspace(lo, hi, 500)[1:-1]
        p = out.evaluate(u)
        # the end torsion of the interpolant is good to ~3e-5, so the helix to ~1e-7
        np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 1]), r, atol=1e-6)
        at = curve_attributes(out, u)
        np.testing.assert_allclose(at.curvature, r / (r * r + c * c), rtol=1e-4)
        np.testing.assert_allclose(at.torsion, c / (r * r + c * c), rtol=1e-3)
    assert out.inferred_length() == pytest.approx(3.0, rel=1e-7)


@pytest.mark.parametrize("degree", [1, 2, 3])
def test_straight_end_goes_on_straight(degree: int) -> None:
    d = np.array([2.0, 1.0])
    ctrl = np.linspace(0, 1, 5)[:, None] * d
    knots = np.r_[np.zeros(degree + 1), np.linspace(0, 1, 6 - degree)[1:-1],
                  np.ones(degree + 1)]
    line = Curve(knots, ctrl, degree)
    out = extend_curve(line, start=0.3, end=0.7)
    ends = out.evaluate(np.array(out.domain))
    unit = d / np.linalg.norm(d)
    np.testing.assert_allclose(ends, [-0.3 * unit, d + 0.7 * unit], atol=1e-9)


def test_closed_curves_and_bad_lengths_are_refused() -> None:
    from curveflow.nodes.fit.bspline import fit_bspline

    th = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    ring = fit_bspline(np.column_stack([np.cos(th), np.sin(th)]), closed=True)
    with pytest.raises(InputError, match="closed"):
        extend_curve(ring, end=0.1)
    with pytest.raises(InputError, match="closed"):
        curve_nodes.extend.run(curve_nodes.extend.params(), curve=ring)
    with pytest.raises(InputError, match="end length"):
        extend_curve(_arc(), end=-1.0)
    with pytest.raises(InputError, match="start length"):
        extend_curve(_arc(), start=float("nan"))
    for bad in ({"length": 0.0}, {"length": -1.0}, {"fraction": 0.0}):
        with pytest.raises(ValidationError, match=next(iter(bad))):
            curve_nodes.extend.params(**bad)


def test_node_ends_and_fraction() -> None:
    arc = _arc()
    run = curve_nodes.extend.run
    p = curve_nodes.extend.params
    length = arc.length()
    both = run(p(), curve=arc)["curve"]
    assert both.inferred_length() == pytest.approx(0.2 * length, rel=1e-6)
    assert both.meta["chain"][-1] == "curve.extend"
    only_end = run(p(length=0.25, ends="end"), curve=arc)["curve"]
    assert only_end.domain[0] == arc.domain[0] and len(only_end.inferred) == 1
    assert only_end.inferred_length() == pytest.approx(0.25, rel=1e-7)
    only_start = run(p(length=0.25, ends="start"), curve=arc)["curve"]
    assert only_start.domain[1] == arc.domain[1]


def test_export_puts_the_added_part_on_the_inferred_layer(tmp_path) -> None:
    ezdxf = pytest.importorskip("ezdxf")
    from curveflow.nodes.export.nodes import export_dxf

    arc = _arc()
    out = extend_curve(arc, end=1.0)
    path = str(tmp_path / "arc.dxf")
    export_dxf.run(export_dxf.params(path=path, entities="spline"), curves=[out],
                   layers=["arch"])
    doc = ezdxf.readfile(path)
    splines = list(doc.modelspace().query("SPLINE"))
    layers = [s.dxf.layer for s in splines]
    assert sorted(layers) == ["arch", "arch_inferred"]
    added = splines[layers.index("arch_inferred")]
    pts = np.array(list(added.flattening(1e-6)))[:, :2]
    # the dashed piece is the continuation: on the circle, starting at the arc's end
    assert np.abs(np.linalg.norm(pts - CENTRE, axis=1) - R).max() < 1e-5
    end = arc.evaluate(np.array([arc.domain[1]]))[0]
    assert min(np.linalg.norm(pts[0] - end), np.linalg.norm(pts[-1] - end)) < 1e-9
    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    assert length == pytest.approx(1.0, rel=1e-5)
    assert doc.layers.get("arch_inferred").dxf.linetype == "CF_INFERRED"


def test_shipped_graph_writes_table_drawing_and_dxf(tmp_path) -> None:
    """graphs/paper/attributes_extend.json end to end (files redirected to tmp_path)."""
    ezdxf = pytest.importorskip("ezdxf")
    pytest.importorskip("matplotlib")
    from pathlib import Path

    from curveflow.graph import REGISTRY, Graph
    from curveflow.graph.model import load_graph_document

    root = Path(__file__).resolve().parent.parent / "graphs" / "paper"
    doc = load_graph_document(root / "attributes_extend.json")
    for decl in doc["nodes"].values():
        for name in REGISTRY.get(decl["type"]).path_params("write"):
            if decl.get("params", {}).get(name):
                decl["params"][name] = str(tmp_path / Path(decl["params"][name]).name)
    doc["nodes"]["cloud"]["params"]["n"] = 800
    Graph.from_json(doc, base_dir=root).run(use_cache=False)
    header = (tmp_path / "arch_attributes.csv").read_text().splitlines()[0].split(",")
    assert header == ["curve", "u", "s", "x", "y", "tx", "ty", "nx", "ny", "curvature",
                      "signed_curvature"]
    assert (tmp_path / "arch_extended.png").read_bytes()[:4] == b"\x89PNG"
    layers = {e.dxf.layer for e in ezdxf.readfile(tmp_path / "arch_extended.dxf")
              .modelspace().query("SPLINE")}
    assert layers == {"curve_0", "curve_0_inferred"}


def test_exact_nurbs_arc_goes_on_exactly() -> None:
    """A primitives arc (rational quadratic) is continued by an exact rational arc of
    the same circle: radius to round-off, a handful of control points, the measured
    part and its parameters untouched; the primitive piece is kept and each added arc
    is a piece of its own, marked inferred."""
    from curveflow.nodes.primitives.nurbs import chain_curve
    from curveflow.nodes.primitives.pieces import Arc

    arc = chain_curve([Arc(CENTRE, R, 0.3, 2.0)])
    out = extend_curve(arc, start=0.5, end=0.8)
    assert out.weights is not None and len(out.control) < 20
    assert [p.get("inferred", False) for p in out.pieces] == [True, False, True]
    assert out.pieces[1] == arc.pieces[0]
    old = np.linspace(*arc.domain, 333)
    np.testing.assert_allclose(out.evaluate(old), arc.evaluate(old), atol=1e-14)
    for lo, hi in out.inferred:
        xy = out.evaluate(np.linspace(lo, hi, 500))
        assert np.abs(np.linalg.norm(xy - CENTRE, axis=1) - R).max() < 1e-12
    at = curve_attributes(out, np.array([arc.domain[1] - 1e-7, arc.domain[1] + 1e-7]))
    np.testing.assert_allclose(at.curvature, 1 / R, rtol=1e-9)  # G2 at the joint
    assert out.inferred_length() == pytest.approx(1.3, rel=1e-6)
    assert out.domain[0] < arc.domain[0] and out.inferred[-1][1] == arc.domain[0]


def _fitted(kind: str, jamb: float, seed: int, exact: bool = False) -> Curve:
    """A fit.primitives curve of a synthetic arch section (``exact``: the chain of the
    true pieces)."""
    from curveflow.nodes.arch.synth import arch_sample
    from curveflow.nodes.primitives.nodes import fit_primitives_node
    from curveflow.nodes.primitives.nurbs import chain_curve
    from curveflow.nodes.types import Points

    s = arch_sample(kind, n=700, sigma=0.005, seed=seed, jamb=jamb)
    if exact:
        return chain_curve(s.pieces)
    spec = fit_primitives_node
    (curve,) = spec.run(spec.params(), points=Points(s.xyz, ordered=True))["curves"]
    return curve


@pytest.mark.parametrize(("kind", "jamb", "seed", "exact", "ends"), [
    ("segmental", 0.5, 41, False, ("line", "line")),  # jambs: the end lines go on
    ("segmental", 0.0, 42, False, ("arc", "arc")),  # springings: the end arcs' circles
    ("elliptical", 0.0, 43, True, ("ellipse", "ellipse")),  # osculating circles
])
def test_pieces_are_kept_and_the_extension_is_an_inferred_piece(kind, jamb, seed, exact,
                                                                ends):
    from curveflow.nodes.primitives.pieces import Arc, Line, piece_from_json

    curve = _fitted(kind, jamb, seed, exact)
    assert (curve.pieces[0]["kind"], curve.pieces[-1]["kind"]) == ends
    out = extend_curve(curve, start=0.1, end=0.2)
    # the fitted pieces are kept as they were, one inferred piece added at each end
    assert out.pieces[1:-1] == curve.pieces
    assert [p.get("inferred", False) for p in out.pieces] == [
        True, *[False] * len(curve.pieces), True]
    (e0, e1), (s0, s1) = out.inferred[-2:]
    assert out.pieces[0]["domain"] == [s0, s1] and out.pieces[-1]["domain"] == [e0, e1]
    u = np.linspace(*curve.domain, 500)
    np.testing.assert_allclose(out.evaluate(u), curve.evaluate(u), atol=1e-14)
    for j, want, length, at_end in ((-1, 0.2, -1, True), (0, 0.1, 0, False)):
        new, old = piece_from_json(out.pieces[j]), piece_from_json(curve.pieces[length])
        assert new.length == pytest.approx(want, rel=1e-12)
        # the NURBS is the new piece: its points lie on it, its ends are the piece's
        lo, hi = out.pieces[j]["domain"]
        assert new.foot(out.evaluate(np.linspace(lo, hi, 300)))[1].max() < 1e-12
        joint = old.end if at_end else old.start
        assert np.linalg.norm((new.start if at_end else new.end) - joint) < 1e-12
        # what it continues: the same line, the same circle, the osculating circle
        if isinstance(old, Line):
            assert isinstance(new, Line)
            d_old = (old.end - old.start) / old.length
            d_new = (new.end - new.start) / new.length
            assert d_old @ d_new == pytest.approx(1.0, abs=1e-12)
        elif isinstance(old, Arc):
            assert isinstance(new, Arc) and new.radius == pytest.approx(old.radius, rel=1e-12)
            np.testing.assert_allclose(new.centre, old.centre, atol=1e-12)
            assert np.sign(new.sweep) == np.sign(old.sweep)
        else:
            f = np.array([1.0 if at_end else 0.0])
            assert isinstance(new, Arc)
            assert 1 / new.radius == pytest.approx(abs(old.curvature(f)[0]), rel=1e-9)
        t_old = old.tangent(np.array([1.0 if at_end else 0.0]))[0]
        t_new = new.tangent(np.array([0.0 if at_end else 1.0]))[0]
        assert t_old @ t_new == pytest.approx(1.0, abs=1e-12)  # G1 at the joint


def test_extended_primitives_export_as_exact_lines_and_arcs(tmp_path) -> None:
    """The DXF of an extended primitives curve holds LINE/ARC entities only, the added
    ones on the inferred layer, on the same circle as the end arc."""
    ezdxf = pytest.importorskip("ezdxf")
    from curveflow.nodes.export.nodes import export_dxf

    curve = _fitted("segmental", 0.0, 44)
    out = extend_curve(curve, start=0.1, end=0.1)
    path = str(tmp_path / "ext.dxf")
    export_dxf.run(export_dxf.params(path=path, entities="spline"), curves=[out],
                   layers=["arch"])
    msp = ezdxf.readfile(path).modelspace()
    kinds = sorted((e.dxftype(), e.dxf.layer) for e in msp)
    assert kinds == [("ARC", "arch"), ("ARC", "arch_inferred"), ("ARC", "arch_inferred")]
    (arc,) = [e for e in msp if e.dxf.layer == "arch"]
    for e in msp:
        np.testing.assert_allclose(tuple(e.dxf.center), tuple(arc.dxf.center), atol=1e-12)
        assert e.dxf.radius == pytest.approx(arc.dxf.radius, rel=1e-12)


#: a vertical section plane of a 3D scan, at an angle to the world axes
_VERTICAL = (np.array([4.0, -2.5, 1.2]), np.array([np.cos(0.6), np.sin(0.6), 0.0]),
             np.array([0.0, 0.0, 1.0]))


def _in_3d(curve: Curve) -> Curve:
    return replace(curve, frame=Frame(*_VERTICAL)).to_3d()


@pytest.mark.parametrize(("jamb", "seed", "kinds"), [
    (0.5, 45, ("LINE", "LINE")),  # jambs: the end lines go on, straight down
    (0.0, 46, ("ARC", "ARC")),  # springings: the end arcs' circle goes on
])
def test_3d_planar_primitives_keep_and_extend_their_pieces(tmp_path, jamb, seed, kinds
                                                           ) -> None:
    """A primitives section lying in a vertical plane of a 3D scan (``curve.to_3d``)
    keeps its pieces and gains one inferred piece per end, in its plane: the same as
    extending the 2D section and mapping it to 3D; read back through the DXF, the added
    entities are on the inferred layer, on the end pieces' line or circle."""
    ezdxf = pytest.importorskip("ezdxf")
    from curveflow.nodes.export.nodes import export_dxf

    flat = _fitted("segmental", jamb, seed)
    curve = _in_3d(flat)
    assert curve.dim == 3 and curve.pieces
    out = extend_curve(curve, start=0.15, end=0.25)
    assert out.dim == 3 and out.frame is None
    assert out.pieces[1:-1] == curve.pieces  # kept as they were
    assert [p.get("inferred", False) for p in out.pieces] == [
        True, *[False] * len(curve.pieces), True]
    want = _in_3d(extend_curve(flat, start=0.15, end=0.25))  # the 2D result, in 3D
    np.testing.assert_allclose(out.knots, want.knots, atol=1e-12)
    np.testing.assert_allclose(out.control, want.control, atol=1e-12)
    np.testing.assert_allclose(out.weights, want.weights, rtol=1e-12)
    np.testing.assert_allclose(out.inferred, want.inferred, atol=1e-12)
    for got, ref in zip(out.pieces, want.pieces):
        assert got["kind"] == ref["kind"] and got["plane"] == ref["plane"]
        for key in ("centre", "start", "end"):
            if key in ref:
                np.testing.assert_allclose(got[key], ref[key], atol=1e-12)
    u = np.linspace(*curve.domain, 500)
    np.testing.assert_allclose(out.evaluate(u), curve.evaluate(u), atol=1e-12)
    assert out.inferred_length() == pytest.approx(0.4, rel=1e-6)

    path = str(tmp_path / "ext3d.dxf")
    export_dxf.run(export_dxf.params(path=path, entities="spline"), curves=[out],
                   layers=["arch"])
    msp = ezdxf.readfile(path).modelspace()
    assert {e.dxftype() for e in msp} <= {"LINE", "ARC"}  # exact entities only
    added = [e for e in msp if e.dxf.layer == "arch_inferred"]
    assert tuple(sorted(e.dxftype() for e in added)) == kinds
    origin, pu, pv = _VERTICAL
    normal = np.cross(pu, pv)
    measured = [e for e in msp if e.dxf.layer == "arch"]
    for e in added:
        if e.dxftype() == "LINE":
            a, b = np.asarray(e.dxf.start), np.asarray(e.dxf.end)
            ends = [a, b]
            # collinear with the measured jamb it continues (they share an end point)
            (jamb_line,) = [m for m in measured if m.dxftype() == "LINE" and min(
                np.linalg.norm(np.asarray(q) - p) for q in (m.dxf.start, m.dxf.end)
                for p in ends) < 1e-9]
            m0, m1 = np.asarray(jamb_line.dxf.start), np.asarray(jamb_line.dxf.end)
            d, dm = (b - a) / np.linalg.norm(b - a), (m1 - m0) / np.linalg.norm(m1 - m0)
            assert abs(d @ dm) == pytest.approx(1.0, abs=1e-12)
        else:
            np.testing.assert_allclose(np.abs(e.dxf.extrusion), np.abs(normal), atol=1e-12)
            (arc,) = [m for m in measured if m.dxftype() == "ARC"]
            np.testing.assert_allclose(e.ocs().to_wcs(e.dxf.center),
                                       arc.ocs().to_wcs(arc.dxf.center), atol=1e-9)
            assert e.dxf.radius == pytest.approx(arc.dxf.radius, rel=1e-12)
            ends = [np.asarray(e.start_point), np.asarray(e.end_point)]
        for p in ends:  # in the section plane
            assert abs((p - origin) @ normal) < 1e-9
    lengths = sorted(float(p["length"]) for p in out.pieces if p.get("inferred"))
    assert lengths == pytest.approx([0.15, 0.25], rel=1e-12)


def test_3d_primitives_off_one_plane_are_extended_as_a_spline() -> None:
    """A 3D curve whose control points leave its pieces' plane has no exact planar
    continuation: it is extended along its osculating helix, its pieces dropped."""
    curve = _in_3d(_fitted("segmental", 0.0, 47))
    lifted = curve.control.copy()
    lifted[len(lifted) // 2] += 1e-3 * np.cross(_VERTICAL[1], _VERTICAL[2])
    bent = replace(curve, control=lifted)
    out = extend_curve(bent, end=0.2)
    assert out.pieces == () and out.inferred_length() == pytest.approx(0.2, rel=1e-6)
