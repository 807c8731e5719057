"""plot.overlay's curvature comb (src/nodes/plot/comb.py): teeth along the normal on the
convex side, length ∝ κ, the longest a fixed fraction of the drawing, spikes clipped."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import make_interp_spline

matplotlib = pytest.importorskip("matplotlib")

from curveflow.graph.errors import InputError  # noqa: E402
from curveflow.nodes.plot.comb import CLIP, TOOTH, comb_scale, curvature_comb  # noqa: E402
from curveflow.nodes.plot.nodes import overlay  # noqa: E402
from curveflow.nodes.plot.overlay import overlay_figure  # noqa: E402
from curveflow.nodes.types import Curve, Points, Skeleton  # noqa: E402

R = 2.0


def _circle_arc(turn: float = np.pi) -> Curve:
    t = np.linspace(0, turn, 3201)  # interpolant: κ within ~1e-6 of 1/R, ends included
    b = make_interp_spline(t, R * np.column_stack([np.cos(t), np.sin(t)]), k=3)
    return Curve(b.t, b.c, 3)


def _cloud(curve: Curve) -> Points:
    return Points(curve.sample(500) + np.random.default_rng(0).normal(0, 0.01, (500, 2)))


def test_circle_teeth_point_outwards_with_equal_length() -> None:
    comb = curvature_comb(_circle_arc(), scale=0.5, count=40)
    np.testing.assert_allclose(comb.curvature, 1 / R, rtol=1e-5)
    # a tooth of length κ · scale, away from the centre (the convex side)
    np.testing.assert_allclose(np.linalg.norm(comb.tips, axis=1), R + 0.5 / R, rtol=1e-5)
    assert len(comb.base) == 40 and not comb.closed


def test_scale_makes_the_longest_tooth_a_fraction_of_the_drawing() -> None:
    k = np.linspace(1.0, 2.0, 100)
    scale, clip = comb_scale(k, size=10.0)
    assert k.max() * scale == pytest.approx(TOOTH * 10.0)
    assert clip >= k.max() * scale  # nothing clipped without spikes
    spiky = k.copy()
    spiky[:2] = 50.0  # an end wiggle
    scale, clip = comb_scale(spiky, size=10.0)
    ref = np.percentile(spiky, 95)
    assert ref * scale == pytest.approx(TOOTH * 10.0)
    assert clip == pytest.approx(CLIP * TOOTH * 10.0)
    assert comb_scale(np.zeros(5), 10.0) == (0.0, 0.0)


def _comb_lines(fig):
    return [c for ax in fig.axes for c in ax.collections if c.get_gid() == "curvature-comb"]


def test_overlay_draws_the_comb_and_says_so(tmp_path) -> None:
    curve = _circle_arc()
    fig = overlay_figure(_cloud(curve), curve, comb=True)
    labels = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
    assert any("curvature comb" in s and "radius 2 m" in s for s in labels), labels
    (teeth,) = _comb_lines(fig)
    segs = teeth.get_segments()
    lengths = np.array([np.linalg.norm(s[1] - s[0]) for s in segs])
    xy = _cloud(curve).xyz
    drawing = np.max(xy.max(axis=0) - xy.min(axis=0))  # the cloud's larger side (x)
    np.testing.assert_allclose(lengths, TOOTH * drawing, rtol=1e-4)
    assert not _comb_lines(overlay_figure(_cloud(curve), curve))  # off by default
    out = overlay.run(overlay.params(path=str(tmp_path / "comb.png"), comb=True),
                      input=_cloud(curve), result=curve)
    assert (tmp_path / "comb.png").stat().st_size > 10_000
    assert out["files"].paths[0].endswith("comb.png")


def test_straight_curve_has_no_comb_and_non_curves_are_refused() -> None:
    line = Curve(np.r_[np.zeros(2), np.ones(2)], np.array([[0.0, 0.0], [3.0, 1.0]]), 1)
    fig = overlay_figure(Points(line.sample(50)), line, comb=True)
    assert not _comb_lines(fig)
    skel = Skeleton(np.array([[0.0, 0], [1, 0]]), (np.array([[0.0, 0], [1, 0]]),), [[0, 1]])
    with pytest.raises(InputError, match="comb"):
        overlay_figure(Points(line.sample(50)), skel, comb=True)


def test_a_list_of_curves_is_drawn_together_with_one_comb_scale(tmp_path) -> None:
    big, small = _circle_arc(), Curve(_circle_arc().knots, _circle_arc().control / 2, 3)
    cloud = Points(np.vstack([big.sample(300), small.sample(300)]))
    fig = overlay_figure(cloud, [big, small], comb=True)
    first, second = _comb_lines(fig)
    length = [np.linalg.norm(np.diff(c.get_segments()[50], axis=0)) for c in (first, second)]
    assert length[1] == pytest.approx(2 * length[0], rel=1e-4)  # κ doubles, one scale
    labels = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
    assert any("radius 1 m" in s for s in labels), labels  # the largest κ: the small arc
    out = overlay.run(overlay.params(path=str(tmp_path / "two.png"), comb=True),
                      input=cloud, result=[big, small])
    assert (tmp_path / "two.png").stat().st_size > 10_000 and out["files"].paths
    with pytest.raises(InputError, match="empty"):
        overlay_figure(cloud, [])
