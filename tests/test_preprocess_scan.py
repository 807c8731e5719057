"""preprocess.section / split / downsample / denoise / crop and curve.to_3d."""

from __future__ import annotations

import numpy as np
import pytest

from curveflow.nodes.preprocess import scan
from curveflow.nodes.preprocess.scan_nodes import (
    crop,
    curve_to_3d,
    denoise,
    downsample,
    points_to_3d,
    section,
    split,
)
from curveflow.nodes.types import Curve, Frame, Points


def _cylinder(n=200_000, r=1.5, length=10.0, seed=0):
    """Surface points of a cylinder of radius r around the x axis, x ∈ [0, length]."""
    rng = np.random.default_rng(seed)
    t = rng.uniform(0, 2 * np.pi, n)
    return np.column_stack([rng.uniform(0, length, n), r * np.cos(t), 2.0 + r * np.sin(t)])


def _circle_fit(xy):
    a = np.column_stack([2 * xy, np.ones(len(xy))])
    c = np.linalg.lstsq(a, (xy**2).sum(1), rcond=None)[0]
    return c[:2], np.sqrt(c[2] + c[:2] @ c[:2])


def test_plane_frame_is_orthonormal_and_vertical_keeps_z_up():
    f = scan.plane_frame([0, 0, 0], [2, 0, 0])
    np.testing.assert_allclose(f.u, [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(f.v, [0, 0, 1], atol=1e-15)
    for n in ([1, 2, 0.5], [0, 0, 1], [0, 0, -1], [1e-6, 0, 1], [0.3, -0.7, 0.2]):
        f = scan.plane_frame([1, 2, 3], n)
        m = np.array([f.u, f.v, f.normal])
        np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(f.normal, np.array(n) / np.linalg.norm(n), atol=1e-12)
    np.testing.assert_allclose(scan.plane_frame([0, 0, 0], [0, 0, 1]).u, [1, 0, 0])


def test_section_of_cylinder_is_circle_and_frame_maps_back():
    pts = Points(_cylinder(), attributes={"intensity": np.arange(200_000, dtype=np.float32)})
    out = section.run(section.params(origin=(4.0, 0, 0), normal=(1, 0, 0), thickness=0.01),
                      points=pts)
    (sec,), offsets = out["sections"], out["offsets"]
    assert offsets == [0.0] and sec.dim == 2 and len(sec) > 50
    centre, r = _circle_fit(sec.xyz)
    np.testing.assert_allclose(centre, [0.0, 2.0], atol=2e-3)  # u = y, v = z
    assert abs(r - 1.5) < 1e-3
    # the frame maps the 2D points onto the plane: world = input point with x := 4
    idx = sec.attributes["intensity"].astype(int)
    back = sec.to_3d().xyz
    expect = pts.xyz[idx].copy()
    expect[:, 0] = 4.0
    np.testing.assert_allclose(back, expect, atol=1e-9)
    assert np.all(np.abs(pts.xyz[idx, 0] - 4.0) <= 0.005)


def test_oblique_section_round_trip():
    xyz = _cylinder(50_000)
    n = np.array([1.0, 0.3, -0.2])
    sl = scan.section_slabs(xyz, [5, 0, 2], n, thickness=0.02)[0]
    nh = n / np.linalg.norm(n)
    d = (xyz[sl.index] - [5, 0, 2]) @ nh
    np.testing.assert_allclose(sl.frame.to_3d(sl.xy), xyz[sl.index] - d[:, None] * nh,
                               atol=1e-9)


def test_family_of_planes_in_order():
    xyz = _cylinder(1_000_000, seed=1)
    slabs = scan.section_slabs(xyz, [0.05, 0, 0], [1, 0, 0], thickness=0.005,
                               spacing=0.099, count=100)
    assert len(slabs) == 100
    np.testing.assert_allclose([s.offset for s in slabs], 0.099 * np.arange(100))
    for s in slabs[::9]:
        assert np.all(np.abs(xyz[s.index, 0] - 0.05 - s.offset) <= 0.0025)
        assert abs(_circle_fit(s.xy)[1] - 1.5) < 1e-3
        np.testing.assert_allclose(s.frame.origin, [0.05 + s.offset, 0, 0])
    # brute force agrees for one plane
    k = 37
    brute = np.flatnonzero(np.abs(xyz[:, 0] - 0.05 - 0.099 * k) <= 0.0025)
    np.testing.assert_array_equal(slabs[k].index, brute)
    out = section.run(section.params(origin=(1, 0, 0), thickness=0.01, spacing=2.0, count=4),
                      points=Points(xyz[:20000]))
    assert len(out["sections"]) == 4 and out["offsets"] == [0.0, 2.0, 4.0, 6.0]


def test_empty_slab_error_and_skip():
    pts = Points(_cylinder(20_000))  # x ∈ [0, 10]
    p = dict(origin=(8.0, 0, 0), normal=(1, 0, 0), thickness=0.01, spacing=1.0, count=4)
    with pytest.raises(ValueError, match=r"offset 3.*thicker slab"):
        section.run(section.params(**p), points=pts)
    out = section.run(section.params(**p, empty="skip"), points=pts)
    assert out["offsets"] == [0.0, 1.0, 2.0] and len(out["sections"]) == 3
    with pytest.raises(ValueError, match="3D"):
        section.run(section.params(), points=Points(np.zeros((5, 2))))


def _two_circles(seed=0):
    rng = np.random.default_rng(seed)
    t = rng.uniform(0, 2 * np.pi, 3000)
    a = np.column_stack([np.cos(t[:2000]), np.sin(t[:2000])])
    b = np.column_stack([4 + 0.5 * np.cos(t[2000:]), 0.5 * np.sin(t[2000:])])
    return np.vstack([b, a]) + rng.normal(0, 0.005, (3000, 2))


def test_split_two_circles_largest_first_keeps_frame():
    frame = Frame([1, 2, 3], [0, 1, 0], [0, 0, 1])
    xy = np.vstack([_two_circles(), [[10.0, 10.0]]])  # plus a lone outlier
    pts = Points(xy, frame=frame, attributes={"i": np.arange(len(xy))})
    parts = split.run(split.params(), points=pts)["parts"]
    assert [len(p) for p in parts] == [2000, 1000]
    np.testing.assert_allclose(_circle_fit(parts[0].xyz)[1], 1.0, atol=0.01)
    np.testing.assert_array_equal(parts[1].attributes["i"], np.arange(1000))
    assert all(p.frame is frame for p in parts)
    assert len(split.run(split.params(radius=5.0, min_points=1), points=pts)["parts"]) == 2


def test_downsample_reduces_and_keeps_attributes():
    rng = np.random.default_rng(3)
    xyz = rng.uniform(0, 1, (20_000, 3))
    pts = Points(xyz, attributes={"intensity": xyz[:, 0].astype(np.float32)})
    out = downsample.run(downsample.params(voxel=0.1), points=pts)["points"]
    assert 900 <= len(out) <= 1331  # 10³ voxels (+ one boundary layer)
    np.testing.assert_allclose(out.attributes["intensity"], out.xyz[:, 0], atol=0.08)
    xy = Points(rng.uniform(0, 1, (5000, 2)))
    out2 = downsample.run(downsample.params(voxel=0.2), points=xy)["points"]
    assert out2.dim == 2 and 20 <= len(out2) <= 36


def test_denoise_removes_far_outliers():
    rng = np.random.default_rng(4)
    good = _two_circles()
    bad = rng.uniform(-20, 20, (30, 2))
    bad = bad[np.hypot(*bad.T) > 6]  # injected far outliers (the circles lie within 4.5)
    pts = Points(np.vstack([good, bad]), attributes={"k": np.arange(len(good) + len(bad))})
    for p in (denoise.params(method="statistical", nb_neighbors=10, std_ratio=2.0),
              denoise.params(method="radius", nb_points=5, radius=0.1)):
        out = denoise.run(p, points=pts)["points"]
        assert len(out) >= 0.97 * len(good)
        assert out.attributes["k"].max() < len(good)  # every outlier removed
        np.testing.assert_array_equal(out.xyz, pts.xyz[out.attributes["k"]])


def test_crop_box_2d_and_3d():
    rng = np.random.default_rng(5)
    xyz = rng.uniform(-1, 1, (10_000, 3))
    out = crop.run(crop.params(min=[0, 0, 0], max=[1, 1, 1]), points=Points(xyz))["points"]
    inside = np.all(xyz >= 0, axis=1)
    assert len(out) == inside.sum()
    xy = Points(xyz[:, :2], attributes={"k": np.arange(10_000)})
    out2 = crop.run(crop.params(min=[-0.5, -1], max=[0.5, 1]), points=xy)["points"]
    np.testing.assert_array_equal(out2.attributes["k"],
                                  np.flatnonzero(np.abs(xyz[:, 0]) <= 0.5))
    with pytest.raises(ValueError, match="3 values"):
        crop.run(crop.params(min=[0, 0], max=[1, 1]), points=Points(xyz))


def test_to_3d_points_and_curve():
    frame = Frame([5, 0, 0], [0, 1, 0], [0, 0, 1])
    xy = np.array([[0.0, 1.0], [1.0, 2.0], [2.0, 0.5], [3.0, 1.5]])
    out = points_to_3d.run(points_to_3d.params(), points=Points(xy, ordered=True, frame=frame))
    np.testing.assert_allclose(out["points"].xyz, np.column_stack([np.full(4, 5.0), xy]))
    assert out["points"].ordered
    c = Curve(np.array([0, 0, 0, 0, 1, 1, 1, 1.0]), xy, 3, frame=frame)
    c3 = curve_to_3d.run(curve_to_3d.params(), curve=c)["curve"]
    np.testing.assert_allclose(c3.evaluate(np.linspace(0, 1, 7)),
                               frame.to_3d(c.evaluate(np.linspace(0, 1, 7))), atol=1e-12)
    with pytest.raises(ValueError, match="no frame"):
        points_to_3d.run(points_to_3d.params(), points=Points(xy))
