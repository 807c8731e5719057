"""export.svg: B-splines written as exact Bézier paths, read back with svgelements (a
real SVG parser that applies the viewBox and group transforms) and compared with our
curve, span by span, to 1e-6 of the curve size."""

from __future__ import annotations

import itertools
import os

import numpy as np
import pytest
from scipy.interpolate import make_interp_spline

from curveflow.nodes.export import nodes as ex
from curveflow.nodes.export.geometry import size_of
from curveflow.nodes.export.plain import bezier_segments
from curveflow.nodes.types import Curve, Points

se = pytest.importorskip("svgelements")

TOL = 1e-6
_CMD = {1: se.Line, 2: se.QuadraticBezier, 3: se.CubicBezier}


def _open(k: int) -> Curve:
    x = np.linspace(0, 4, 9)
    s = make_interp_spline(x, np.c_[x, np.sin(x) + 3.0], k=k)
    return Curve(s.t, s.c, k)


def _periodic(k: int) -> Curve:
    th = np.linspace(0, 2 * np.pi, 11)
    p = np.c_[2 * np.cos(th) + 0.3 * np.cos(3 * th) - 5.0, np.sin(th)]
    p[-1] = p[0]
    s = make_interp_spline(th, p, k=k, bc_type="periodic")
    return Curve(s.t, s.c, k, closed=True)


def _broken() -> Curve:
    """A cubic with an interior knot of multiplicity 4: two separate pieces."""
    t = np.r_[[0.0] * 4, [1.0] * 4, [2.0] * 4]
    c = np.array([[0, 0], [1, 1], [2, 1], [3, 0], [5, 0], [6, 1], [7, 1], [8, 0.5]])
    return Curve(t, c, 3)


def _write(tmp_path, curves, name="c.svg", **params) -> str:
    spec = ex.export_svg
    return spec.run(spec.params(path=str(tmp_path / name), **params),
                    curves=curves)["files"].paths[0]


def _read_paths(path: str) -> list[list]:
    """Segments of every <path>, mapped back to data coordinates: svgelements returns
    viewport coordinates X = s·(x − vx), Y = s·(−y − vy) (viewBox (vx, vy, vw, vh),
    s = width / vw, y flipped by the group's scale(1,-1)); we invert that map."""
    svg = se.SVG.parse(path)
    vb = svg.viewbox
    sx, sy = svg.width / vb.width, svg.height / vb.height

    def back(q) -> np.ndarray:
        return np.array([q.x / sx + vb.x, -(q.y / sy + vb.y)])

    out = []
    for el in svg.elements():
        if isinstance(el, se.Path):
            out.append([(type(seg), seg, back) for seg in el])
    return out


def _spans(c: Curve) -> np.ndarray:
    a, b = c.domain
    u = np.unique(c.knots)
    return u[(u >= a) & (u <= b)]


def _check_path(curve: Curve, segs: list, n: int = 50) -> None:
    """Each drawn segment j equals C on knot span j: C(u_j + s (u_{j+1} − u_j)) at n
    values of s, within TOL · size; closed ⇔ a final Z (svgelements' Close)."""
    u = _spans(curve)
    draw = [(t, g, back) for t, g, back in segs if t not in (se.Move, se.Close)]
    assert len(draw) == len(u) - 1
    assert all(t is _CMD[curve.degree] for t, _, _ in draw)
    assert (segs[-1][0] is se.Close) == curve.closed
    s = np.linspace(0, 1, n)
    s[-1] = 1 - 1e-12  # the span's left limit: C jumps at a break (multiplicity p + 1)
    ref = curve.evaluate(np.linspace(*curve.domain, 2000))
    for (_, g, back), u0, u1 in zip(draw, u[:-1], u[1:]):
        got = np.array([back(g.point(x)) for x in s])
        want = curve.evaluate(u0 + s * (u1 - u0))
        assert np.abs(got - want).max() <= TOL * size_of(ref)


@pytest.mark.parametrize("make", [lambda: _open(3), lambda: _periodic(3),
                                  lambda: _open(2), lambda: _periodic(2),
                                  lambda: _open(1)],
                         ids=["open3", "periodic3", "open2", "periodic2", "linear"])
def test_bspline_is_exact_bezier_path(tmp_path, make):
    curve = make()
    paths = _read_paths(_write(tmp_path, [curve]))
    assert len(paths) == 1
    _check_path(curve, paths[0])


def test_several_curves_layers_and_sequences(tmp_path):
    curves = [_open(3), _periodic(2)]
    seq = Points(np.array([[0.0, 0], [2, 0], [2, 1]]), ordered=True, closed=True)
    spec = ex.export_svg
    path = spec.run(spec.params(path=str(tmp_path / "m.svg")), curves=[*curves, seq],
                    layers=["arch", "ring", "seq"])["files"].paths[0]
    paths = _read_paths(path)
    for c, segs in zip(curves, paths):
        _check_path(c, segs)
    svg = se.SVG.parse(path)
    assert [g.id for g in svg.elements() if isinstance(g, se.Group) and g.id] == \
        ["arch", "ring", "seq"]
    poly = [e for e in svg.elements() if isinstance(e, se.Polygon)]
    assert len(poly) == 1  # point sequences stay polygons, in the same coordinates
    vb = svg.viewbox
    got = np.array([[q.x + vb.x, -(q.y + vb.y)] for q in poly[0].points])
    np.testing.assert_allclose(got, seq.xyz, atol=1e-12)


def test_broken_curve_moves_between_pieces(tmp_path):
    curve = _broken()
    segs = _read_paths(_write(tmp_path, [curve]))[0]
    assert [t for t, _, _ in segs].count(se.Move) == 2
    _check_path(curve, segs)


def test_bezier_segments_share_end_points():
    c = _periodic(3)
    segs = bezier_segments(c)
    assert len(segs) == len(_spans(c)) - 1 and all(q.shape == (4, 2) for q in segs)
    for q0, q1 in itertools.pairwise(segs):
        np.testing.assert_array_equal(q0[-1], q1[0])
    np.testing.assert_allclose(segs[-1][-1], segs[0][0], atol=1e-12)  # closed
    with pytest.raises(ValueError, match="degree"):
        bezier_segments(Curve(np.r_[[0.0] * 5, [1.0] * 5], np.random.rand(5, 2), 4))


def test_degree_above_3_sampled(tmp_path):
    x = np.linspace(0, 1, 8)
    s = make_interp_spline(x, np.c_[x, x**2], k=5)
    curve = Curve(s.t, s.c, 5)
    path = _write(tmp_path, [curve], per_span=8)
    svg = se.SVG.parse(path)
    assert not [e for e in svg.elements() if isinstance(e, se.Path)]  # no SVG quintic
    lines = [e for e in svg.elements() if isinstance(e, se.Polyline)]
    assert len(lines) == 1 and len(lines[0].points) == 8 * (len(_spans(curve)) - 1) + 1


def test_3d_curve_refused(tmp_path):
    u = np.linspace(0, 3, 12)
    s = make_interp_spline(u, np.c_[np.cos(u), np.sin(u), 0.2 * u], k=3)
    with pytest.raises(ValueError, match="2D"):
        _write(tmp_path, [Curve(s.t, s.c, 3)], name="h.svg")
    assert not os.path.exists(tmp_path / "h.svg")


def test_inferred_stretch_is_a_dashed_group_and_exact(tmp_path):
    """An inferred interval becomes its own exact path in a dashed '<layer>_inferred'
    group nested in the section's group; measured pieces stay solid."""
    curve = _open(3)
    a, b = curve.domain
    gap = (a + 0.25 * (b - a), a + 0.5 * (b - a))
    bridged = Curve(curve.knots, curve.control, 3, inferred=[gap])
    spec = ex.export_svg
    path = spec.run(spec.params(path=str(tmp_path / "i.svg")), curves=[bridged],
                    layers=["sec::0"])["files"].paths[0]
    svg = se.SVG.parse(path)
    groups = {g.id: g for g in svg.elements() if isinstance(g, se.Group) and g.id}
    assert set(groups) == {"sec", "sec::0", "sec::0_inferred"}
    text = open(path).read()  # noqa: SIM115
    assert text.count("stroke-dasharray") == 1
    assert 'id="sec::0_inferred" stroke-dasharray' in text
    pieces = _read_paths(path)
    assert len(pieces) == 3
    from curveflow.nodes.export.geometry import split_curve

    split = split_curve(bridged, bridged.inferred)
    in_file = [p for p, inf in split if not inf] + [p for p, inf in split if inf]
    for piece, segs in zip(in_file, pieces):  # measured group first, then inferred
        _check_path(piece, segs)


_FAR_OFF = np.array([512345.678, 4123456.789])  # a section in UTM-like coordinates (m)


def _far_curves(off: np.ndarray = _FAR_OFF) -> list[Curve]:
    """A cubic and a closed quadratic 2 m wide at eastings ≈ 5·10⁵, northings ≈ 4·10⁶
    (``off``)."""
    out = []
    for c in (_open(3), _periodic(2)):
        out.append(Curve(c.knots, c.control * 0.25 + off, c.degree, closed=c.closed))
    return out


def test_a_drawing_far_from_zero_is_written_near_its_origin(tmp_path):
    # single-precision renderers resolve 0.25 m at northings of 4·10⁶ m: the file's
    # numbers are relative to a round origin near the drawing, which it states, and
    # the read-back curves plus that origin are the data's own
    import xml.etree.ElementTree as ET

    curves = _far_curves()
    path = _write(tmp_path, curves)
    root = ET.parse(path).getroot()
    ns = "{http://www.w3.org/2000/svg}"
    group = root.find(f"{ns}g")
    origin = np.array([float(v) for v in group.get("data-origin").split()])
    lo = np.vstack([c.sample(200) for c in curves]).min(axis=0)
    assert (origin == np.round(origin)).all() and (lo - origin >= 0).all() \
        and (lo - origin < 20).all(), (origin, lo)
    assert "add it for the data's own" in root.find(f"{ns}desc").text
    numbers = [abs(float(v)) for el in root.iter(f"{ns}path")
               for v in el.get("d").replace(",", " ").split() if v[0] in "-0123456789."]
    assert max(numbers) < 20.0
    for curve, segs in zip(curves, _read_paths(path)):
        shifted = [(t, g, lambda q, b=back: b(q) + origin) for t, g, back in segs]
        _check_path(curve, shifted)


def test_a_drawing_far_from_zero_is_drawn_by_chromium(tmp_path):
    # before, Chromium drew this file as a blank page
    from browser import CHROMIUM, chromium

    if not os.path.exists(CHROMIUM):
        pytest.skip(f"no Chromium at {CHROMIUM}")
    from io import BytesIO

    from PIL import Image

    ink = []
    with chromium(400, 300) as page:
        for name, off in (("near.svg", np.zeros(2)), ("far.svg", _FAR_OFF)):
            page.goto(f"file://{_write(tmp_path, _far_curves(off), name, stroke=0.01)}")
            png = np.asarray(Image.open(BytesIO(page.screenshot())).convert("L"))
            ink.append(float((png < 128).mean()))
    assert ink[0] > 0.002 and ink[1] == pytest.approx(ink[0], rel=0.2), ink
