"""io.write_points: round trips through every format, atomic output, errors."""

from __future__ import annotations

import os

import numpy as np
import pytest

from curveflow.nodes.io import nodes as io_nodes
from curveflow.nodes.io.points_io import read_points, write_points
from curveflow.nodes.types import Points


def _cloud(n: int = 50, d: int = 3, seed: int = 0, **attrs: np.ndarray) -> Points:
    rng = np.random.default_rng(seed)
    return Points(rng.normal(size=(n, d)) * 10.0, attributes=attrs)


def _write_node(points: Points, path: str) -> str:
    spec = io_nodes.write_points
    files = spec.run(spec.params(path=path), points=points)["files"]
    assert files.paths == (os.path.abspath(path),)
    return files.paths[0]


def _read_node(path: str, **kw) -> Points:
    spec = io_nodes.read_points
    return spec.run(spec.params(path=path, **kw))["points"]


@pytest.mark.parametrize("ext", ["xyz", "txt", "csv", "npy"])
@pytest.mark.parametrize("d", [2, 3])
def test_text_and_npy_round_trip_exact(tmp_path, ext, d):
    pts = _cloud(d=d)
    out = _write_node(pts, str(tmp_path / f"c.{ext}"))
    back = _read_node(out)
    assert back.dim == d and not back.ordered
    np.testing.assert_array_equal(back.xyz, pts.xyz)  # 17 significant digits: exact


def test_csv_txt_keep_attributes(tmp_path):
    n = 30
    rng = np.random.default_rng(1)
    pts = _cloud(n, rgb=rng.random((n, 3)), intensity=rng.random(n) * 100,
                 normals=rng.normal(size=(n, 3)))
    for ext in ("csv", "txt"):
        back = _read_node(_write_node(pts, str(tmp_path / f"a.{ext}")))
        assert set(back.attributes) == {"rgb", "intensity", "normals"}
        for k in pts.attributes:
            np.testing.assert_allclose(back.attributes[k], pts.attributes[k], rtol=1e-15)


@pytest.mark.parametrize("ext", ["xyzn", "xyzrgb", "pts"])
def test_open3d_text_formats_round_trip(tmp_path, ext):
    n = 20
    rng = np.random.default_rng(2)
    rgb = np.round(rng.random((n, 3)) * 255) / 255
    pts = _cloud(n, rgb=rgb, normals=rng.normal(size=(n, 3)), intensity=rng.random(n))
    back = read_points(write_points(pts, tmp_path / f"p.{ext}"))
    np.testing.assert_array_equal(back.xyz, pts.xyz)
    key = {"xyzn": "normals", "xyzrgb": "rgb", "pts": "rgb"}[ext]
    np.testing.assert_allclose(back.attributes[key], pts.attributes[key], atol=1e-12)


def test_empty_cloud_round_trip(tmp_path):
    empty = Points(np.empty((0, 3)))
    for ext in ("xyz", "csv", "npy"):
        back = read_points(write_points(empty, tmp_path / f"e.{ext}"), allow_empty=True)
        assert len(back) == 0


def test_write_replaces_existing_file_and_leaves_no_temp(tmp_path):
    target = tmp_path / "c.xyz"
    target.write_text("old")
    write_points(_cloud(5), target)
    assert len(read_points(target)) == 5
    assert sorted(os.listdir(tmp_path)) == ["c.xyz"]


def test_failed_write_leaves_old_file_and_no_temp(tmp_path):
    target = tmp_path / "c.xyzn"
    target.write_text("1 2 3 0 0 1\n")
    with pytest.raises(ValueError, match="normals"):
        write_points(_cloud(5), target)  # no normals attribute
    assert target.read_text() == "1 2 3 0 0 1\n"
    assert sorted(os.listdir(tmp_path)) == ["c.xyzn"]
    with pytest.raises(ValueError, match="normals"):
        write_points(_cloud(5), tmp_path / "new.xyzn")
    assert sorted(os.listdir(tmp_path)) == ["c.xyzn"]


def test_write_creates_missing_folders(tmp_path):
    out = write_points(_cloud(3), tmp_path / "a" / "b" / "c.csv")
    assert os.path.isfile(out)


def test_write_unknown_extension(tmp_path):
    with pytest.raises(ValueError, match=r"\.foo"):
        write_points(_cloud(3), tmp_path / "c.foo")
    assert os.listdir(tmp_path) == []


def test_write_rejects_non_points(tmp_path):
    with pytest.raises(ValueError, match="Points"):
        write_points(np.zeros((3, 3)), tmp_path / "c.xyz")  # type: ignore[arg-type]


# ---- binary formats ----------------------------------------------------------------

@pytest.mark.parametrize("ext", ["ply", "pcd"])
def test_open3d_round_trip_with_attributes(tmp_path, ext):
    n = 40
    rng = np.random.default_rng(3)
    rgb = np.round(rng.random((n, 3)) * 255) / 255
    pts = _cloud(n, rgb=rgb, normals=rng.normal(size=(n, 3)), intensity=rng.random(n))
    back = _read_node(_write_node(pts, str(tmp_path / f"c.{ext}")))
    np.testing.assert_array_equal(back.xyz, pts.xyz)  # double precision stored
    np.testing.assert_allclose(back.attributes["rgb"], rgb, atol=1e-12)
    np.testing.assert_allclose(back.attributes["normals"], pts.attributes["normals"])
    np.testing.assert_allclose(back.attributes["intensity"], pts.attributes["intensity"])


@pytest.mark.parametrize("ext", ["las", "laz"])
def test_las_round_trip_survey_grid_mm(tmp_path, ext):
    n = 500
    rng = np.random.default_rng(4)
    xyz = np.array([500_000.0, 5_000_000.0, 250.0]) + rng.random((n, 3)) * [80, 60, 20]
    rgb = rng.integers(0, 65536, (n, 3)) / 65535
    pts = Points(xyz, attributes={"rgb": rgb, "intensity": rng.integers(0, 4000, n),
                                  "classification": rng.integers(0, 10, n),
                                  "normals": rng.normal(size=(n, 3)),
                                  "curvature": rng.random(n)})
    back = _read_node(_write_node(pts, str(tmp_path / f"c.{ext}")))
    assert np.abs(back.xyz - xyz).max() < 1e-4  # 0.1 mm quantisation
    np.testing.assert_allclose(back.attributes["rgb"], rgb, atol=1e-9)
    np.testing.assert_array_equal(back.attributes["intensity"], pts.attributes["intensity"])
    np.testing.assert_array_equal(back.attributes["classification"],
                                  pts.attributes["classification"])
    np.testing.assert_allclose(back.attributes["normals"], pts.attributes["normals"])
    np.testing.assert_allclose(back.attributes["curvature"], pts.attributes["curvature"])


def test_laz_is_compressed(tmp_path):
    pts = Points(np.random.default_rng(5).random((5000, 3)) * 10)
    las = os.path.getsize(write_points(pts, tmp_path / "a.las"))
    laz = os.path.getsize(write_points(pts, tmp_path / "a.laz"))
    assert laz < las / 1.5


def test_las_scale_too_fine_is_an_error(tmp_path):
    pts = Points(np.array([[0.0, 0, 0], [1e6, 0, 0]]))
    with pytest.raises(ValueError, match="scale"):
        write_points(pts, tmp_path / "a.las", scale=1e-6)
    assert os.listdir(tmp_path) == []


def test_e57_round_trip_large_coordinates_keep_mm(tmp_path):
    n = 300
    rng = np.random.default_rng(6)
    xyz = np.array([690_000.0, 5_000_000.0, 120.0]) + rng.random((n, 3)) * [50, 40, 15]
    rgb = rng.integers(0, 256, (n, 3)) / 255
    pts = Points(xyz, attributes={"rgb": rgb, "intensity": rng.random(n)})
    back = _read_node(_write_node(pts, str(tmp_path / "c.e57")))
    assert np.abs(back.xyz - xyz).max() < 1e-3  # float32 relative to the pose offset
    np.testing.assert_allclose(back.attributes["rgb"], rgb, atol=1e-12)
    np.testing.assert_allclose(back.attributes["intensity"], pts.attributes["intensity"],
                               rtol=1e-6)
    # without the offset float32 would lose ~0.25 m at 5e6 m: the pose carries it
    assert abs(float(np.float32(5_000_000.3)) - 5_000_000.3) > 1e-2


def test_e57_merges_scans_with_poses(tmp_path):
    import pye57

    path = str(tmp_path / "two.e57")
    a = np.array([[1.0, 0, 0], [0, 1, 0]])
    e = pye57.E57(path, mode="w")
    e.write_scan_raw({"cartesianX": a[:, 0], "cartesianY": a[:, 1], "cartesianZ": a[:, 2]},
                     rotation=np.array([1.0, 0, 0, 0]), translation=np.array([10.0, 0, 0]))
    # 90° about z: (x, y) → (−y, x)
    q = np.array([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])
    e.write_scan_raw({"cartesianX": a[:, 0], "cartesianY": a[:, 1], "cartesianZ": a[:, 2]},
                     rotation=q, translation=np.array([0.0, 0, 5]))
    e.close()
    merged = read_points(path)
    np.testing.assert_allclose(merged.xyz, [[11, 0, 0], [10, 1, 0], [0, 1, 5], [-1, 0, 5]],
                               atol=1e-6)
    np.testing.assert_allclose(read_points(path, scan=1).xyz, [[0, 1, 5], [-1, 0, 5]],
                               atol=1e-6)


@pytest.mark.parametrize("ext", ["ply", "pcd", "las", "laz", "e57"])
def test_binary_empty_and_2d(tmp_path, ext):
    empty = read_points(write_points(Points(np.empty((0, 3))), tmp_path / f"e.{ext}"),
                        allow_empty=True)
    assert len(empty) == 0
    flat = Points(np.array([[1.0, 2.0], [3.0, 4.0]]))
    back = read_points(write_points(flat, tmp_path / f"f.{ext}"))
    np.testing.assert_allclose(back.xyz, [[1, 2, 0], [3, 4, 0]], atol=1e-4)
    assert read_points(tmp_path / f"f.{ext}", dim=2).dim == 2
