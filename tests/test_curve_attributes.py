"""curve.attributes (src/nodes/curve/differential.py): tangents, curvature, torsion and
arc length from the curve's exact derivatives, against analytic curves."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError
from scipy.interpolate import make_interp_spline

from curveflow.nodes.curve import nodes as curve_nodes
from curveflow.nodes.curve.differential import arc_length_at, curve_attributes
from curveflow.nodes.io.points_io import read_points, write_points
from curveflow.nodes.types import Curve, Points, Table


def _run(spec, inputs: dict, **params):
    return spec.run(spec.params(**params), **inputs)


def _interpolated(f, t: np.ndarray) -> Curve:
    """The cubic interpolating spline of f at parameters t (an analytic curve to
    ~h⁴ in position, ~h² in curvature)."""
    b = make_interp_spline(t, f(t), k=3)
    return Curve(b.t, b.c, 3)


def _twisted_cubic() -> Curve:
    """C(t) = (t, t², t³), t ∈ [0, 1], exactly: the cubic Bézier with control points
    (0,0,0), (1/3,0,0), (2/3,1/3,0), (1,1,1)."""
    ctrl = np.array([[0, 0, 0], [1 / 3, 0, 0], [2 / 3, 1 / 3, 0], [1, 1, 1]])
    return Curve(np.r_[np.zeros(4), np.ones(4)], ctrl, 3)


def test_twisted_cubic_is_exact() -> None:
    """Closed forms for (t, t², t³): |C'×C''|² = 36t⁴ + 36t² + 4,
    κ = |C'×C''| / (1 + 4t² + 9t⁴)^{3/2}, τ = 12 / |C'×C''|²."""
    t = np.linspace(0, 1, 41)
    at = curve_attributes(_twisted_cubic(), t)
    cross2 = 36 * t**4 + 36 * t**2 + 4
    speed = np.sqrt(1 + 4 * t**2 + 9 * t**4)
    np.testing.assert_allclose(at.curvature, np.sqrt(cross2) / speed**3, rtol=1e-12)
    np.testing.assert_allclose(at.torsion, 12 / cross2, rtol=1e-12)
    tangent = np.column_stack([np.ones_like(t), 2 * t, 3 * t**2]) / speed[:, None]
    np.testing.assert_allclose(at.tangent, tangent, atol=1e-13)
    # N ⟂ T, unit, and N = B × T with B along C' × C''
    np.testing.assert_allclose(np.sum(at.normal * at.tangent, axis=1), 0, atol=1e-13)
    binormal = np.column_stack([6 * t**2, -6 * t, np.full_like(t, 2)]) / np.sqrt(cross2)[:, None]
    np.testing.assert_allclose(np.cross(binormal, at.tangent), at.normal, atol=1e-13)
    assert at.signed_curvature is None


def test_parabola_arc_length_is_exact() -> None:
    """y = x², x ∈ [0, 1] (a quadratic Bézier): s(x) = x√(1+4x²)/2 + asinh(2x)/4."""
    c = Curve(np.r_[np.zeros(3), np.ones(3)], np.array([[0, 0], [0.5, 0], [1, 1]]), 2)
    x = np.linspace(0, 1, 11)
    s = x * np.sqrt(1 + 4 * x**2) / 2 + np.arcsinh(2 * x) / 4
    np.testing.assert_allclose(arc_length_at(c, x), s, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(arc_length_at(c, x[::-1]), s[::-1], rtol=1e-13, atol=1e-15)
    at = curve_attributes(c, x)
    np.testing.assert_allclose(at.signed_curvature, 2 / (1 + 4 * x**2) ** 1.5, rtol=1e-12)


@pytest.mark.parametrize("sense", [1, -1])
def test_circle(sense: int) -> None:
    """A circle of radius R: κ = 1/R, N towards the centre, signed κ ± 1/R with the
    sense of travel, s = R θ (an interpolating spline with h = 1.5e-3 rad: its own
    curvature error ~2e-7)."""
    R, centre = 2.5, np.array([1.0, -3.0])
    th = np.linspace(0, 1.5 * np.pi, 3201)
    c = _interpolated(lambda t: centre + R * np.column_stack([np.cos(sense * t),
                                                              np.sin(sense * t)]), th)
    u = np.linspace(0.1, th[-1] - 0.1, 50)
    at = curve_attributes(c, u)
    np.testing.assert_allclose(at.curvature, 1 / R, rtol=1e-6)
    np.testing.assert_allclose(at.signed_curvature, sense / R, rtol=1e-6)
    np.testing.assert_allclose(at.points + at.normal / at.curvature[:, None],
                               np.broadcast_to(centre, at.points.shape), atol=1e-5)
    np.testing.assert_allclose(at.arc_length, R * u, rtol=1e-9)


def test_helix() -> None:
    """x = r cos t, y = r sin t, z = c t: κ = r/(r²+c²), τ = c/(r²+c²),
    s = t √(r²+c²)."""
    r, c = 1.5, 0.4
    t = np.linspace(0, 6 * np.pi, 2001)
    curve = _interpolated(lambda t: np.column_stack([r * np.cos(t), r * np.sin(t), c * t]), t)
    u = np.linspace(0.2, t[-1] - 0.2, 60)
    at = curve_attributes(curve, u)
    np.testing.assert_allclose(at.curvature, r / (r * r + c * c), rtol=1e-5)
    np.testing.assert_allclose(at.torsion, c / (r * r + c * c), rtol=1e-4)
    np.testing.assert_allclose(at.arc_length, u * np.hypot(r, c), rtol=1e-9)


@pytest.mark.parametrize("dim", [2, 3])
def test_straight_line_has_zero_curvature_and_torsion(dim: int) -> None:
    d = np.array([3.0, -1.0, 2.0])[:dim]
    ctrl = np.array([0.0, 0.2, 0.5, 0.9, 1.0])[:, None] * d
    c = Curve(np.r_[np.zeros(4), 0.4, np.ones(4)], ctrl, 3)
    at = curve_attributes(c, np.linspace(0, 1, 21))
    np.testing.assert_array_equal(at.curvature, 0.0)
    np.testing.assert_allclose(at.tangent, np.broadcast_to(d / np.linalg.norm(d),
                                                           at.tangent.shape), atol=1e-14)
    if dim == 3:
        np.testing.assert_array_equal(at.torsion, 0.0)
        np.testing.assert_array_equal(at.normal, 0.0)
    else:  # the left normal
        np.testing.assert_allclose(at.normal @ d, 0, atol=1e-14)
        turn = at.tangent[:, 0] * at.normal[:, 1] - at.tangent[:, 1] * at.normal[:, 0]
        assert np.all(turn > 0)
    np.testing.assert_allclose(at.arc_length[-1], np.linalg.norm(d), rtol=1e-14)


def test_node_outputs_points_and_table(tmp_path) -> None:
    curves = [_twisted_cubic(), Curve(np.r_[np.zeros(3), np.ones(3)],
                                      np.array([[0, 0], [0.5, 0], [1, 1]]), 2)]
    out = _run(curve_nodes.attributes, {"curves": curves})
    pts, table = out["points"], out["table"]
    assert [len(p) for p in pts] == [101, 101]  # one span each: 100 steps
    assert isinstance(table, Table) and len(table.rows) == 202
    assert table.columns[:3] == ("curve", "u", "s") and "torsion" in table.columns
    rec = table.records()
    assert rec[0]["curve"] == 0 and rec[-1]["curve"] == 1 and rec[-1]["z"] is None
    p = pts[0]
    assert p.ordered and set(p.attributes) == {"u", "arc_length", "tangent", "normal",
                                               "curvature", "torsion"}
    steps = np.diff(p.attributes["arc_length"])
    np.testing.assert_allclose(steps, steps.mean(), rtol=1e-5)  # equal arc-length steps
    # the points flow into the CSV writer: every attribute a named column
    write_points(p, str(tmp_path / "attrs.csv"))
    header = (tmp_path / "attrs.csv").read_text().splitlines()[0].split(",")
    assert {"curvature", "torsion", "arc_length", "tangent_2", "normal_0"} <= set(header)
    back = read_points(str(tmp_path / "attrs.csv"))
    np.testing.assert_allclose(back.attributes["curvature"], p.attributes["curvature"])
    spaced = _run(curve_nodes.attributes, {"curves": curves[0]}, spacing=0.05)["points"][0]
    length = float(p.attributes["arc_length"][-1])
    assert len(spaced) == round(length / 0.05) + 1


def test_count_and_spacing_are_exclusive() -> None:
    with pytest.raises(ValidationError, match="not both"):
        curve_nodes.attributes.params(count=10, spacing=0.1)
    with pytest.raises(ValidationError):
        curve_nodes.attributes.params(count=1)


def test_closed_curve_samples_the_seam_once() -> None:
    th = np.linspace(0, 2 * np.pi, 9)[:-1]
    from curveflow.nodes.fit.bspline import fit_bspline

    c = fit_bspline(np.column_stack([np.cos(th), np.sin(th)]), closed=True, smoothing="lsq",
                    n_control=8)
    pts = _run(curve_nodes.attributes, {"curves": [c]}, count=40)["points"][0]
    assert isinstance(pts, Points) and pts.closed and len(pts) == 40
    assert np.isfinite(pts.attributes["curvature"]).all()


def test_rational_arc_is_exact() -> None:
    """The exact NURBS of a circular arc (primitives): κ = 1/R, s = R θ to round-off."""
    from curveflow.nodes.primitives.nurbs import chain_curve
    from curveflow.nodes.primitives.pieces import Arc

    R, centre = 1.3, np.array([0.4, -0.1])
    arc = chain_curve([Arc(centre, R, 0.3, -2.5)])
    assert arc.weights is not None
    u = np.linspace(*arc.domain, 60)
    at = curve_attributes(arc, u)
    np.testing.assert_allclose(at.curvature, 1 / R, rtol=1e-12)
    np.testing.assert_allclose(at.signed_curvature, -1 / R, rtol=1e-12)  # clockwise
    np.testing.assert_allclose(at.points + at.normal * R, np.broadcast_to(centre, (60, 2)),
                               atol=1e-12)
    assert arc_length_at(arc, np.array([arc.domain[1]]))[0] == pytest.approx(2.5 * R,
                                                                             rel=1e-13)
