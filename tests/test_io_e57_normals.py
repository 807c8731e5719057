"""E57 normals: written as E57_EXT_surface_normals (nor:normalX/Y/Z), read back."""

from __future__ import annotations

import numpy as np
import pytest

from curveflow.nodes.io.formats.e57 import E57_NORMALS_URI
from curveflow.nodes.io.points_io import read_points, write_points
from curveflow.nodes.types import Frame, Points

pye57 = pytest.importorskip("pye57")
from e57_readback import read_scan0  # noqa: E402


def _unit(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _pye57_fields(path: str) -> tuple[dict[str, np.ndarray], np.ndarray, list[str]]:
    """Every field of scan 0 read by pye57's own bindings, the pose translation and the
    file's extension URIs."""
    data, _, (off, _), ext = read_scan0(path)
    return data, off, [uri for _, uri in ext]


def test_normals_round_trip_through_pye57(tmp_path):
    rng = np.random.default_rng(3)
    n = 500
    xyz = np.array([690_000.0, 5_000_000.0, 120.0]) + rng.random((n, 3)) * [30, 20, 10]
    nrm = _unit(rng, n)
    rgb = rng.integers(0, 256, (n, 3)) / 255
    pts = Points(xyz, attributes={"normals": nrm, "rgb": rgb, "intensity": rng.random(n)})
    path = write_points(pts, tmp_path / "n.e57")

    data, off, uris = _pye57_fields(path)
    assert E57_NORMALS_URI in uris
    got = np.column_stack([data[f"nor:normal{c}"] for c in "XYZ"])
    np.testing.assert_allclose(got, nrm, atol=1e-7)  # float32 storage
    local = np.column_stack([data[f"cartesian{c}"] for c in "XYZ"])
    assert np.abs(local + off - xyz).max() < 1e-3
    # pye57's high-level reader still reads the coordinates when told to skip extensions
    e = pye57.E57(path)
    raw = e.read_scan_raw(0, ignore_unsupported_fields=True)
    e.close()
    np.testing.assert_allclose(raw["cartesianX"] + off[0], xyz[:, 0], atol=1e-3)

    back = read_points(path)
    np.testing.assert_allclose(back.attributes["normals"], nrm, atol=1e-7)
    np.testing.assert_allclose(back.attributes["rgb"], rgb, atol=1e-12)
    assert np.abs(back.xyz - xyz).max() < 1e-3


def test_without_normals_no_extension(tmp_path):
    path = write_points(Points(np.random.default_rng(1).random((20, 3))), tmp_path / "a.e57")
    data, _, uris = _pye57_fields(path)
    assert E57_NORMALS_URI not in uris and set(data) == {"cartesianX", "cartesianY",
                                                         "cartesianZ"}
    assert "normals" not in read_points(path).attributes


def test_non_unit_normals_kept_as_given(tmp_path):
    nrm = np.array([[0.0, 0, 2.5], [-1.5, 0, 0], [0, 1, 0]])
    pts = Points(np.eye(3), attributes={"normals": nrm})
    back = read_points(write_points(pts, tmp_path / "b.e57"))
    np.testing.assert_allclose(back.attributes["normals"], nrm, atol=1e-7)


def test_2d_normals_mapped_through_frame(tmp_path):
    frame = Frame(np.array([1.0, 2, 3]), np.array([0.0, 1, 0]), np.array([0.0, 0, 1]))
    xy = np.array([[0.0, 0], [1, 0], [0, 1]])
    nxy = np.array([[1.0, 0], [0, 1], [np.sqrt(0.5), np.sqrt(0.5)]])
    back = read_points(write_points(Points(xy, attributes={"normals": nxy}, frame=frame),
                                    tmp_path / "f.e57"))
    np.testing.assert_allclose(back.xyz, frame.to_3d(xy), atol=1e-6)
    np.testing.assert_allclose(back.attributes["normals"],
                               nxy[:, :1] * frame.u + nxy[:, 1:] * frame.v, atol=1e-7)


@pytest.mark.parametrize(("normals", "match"), [
    (np.array([[0.0, 0, 1], [np.nan, 0, 1]]), "non-finite"),
    (np.ones((2, 4)), "must be"),
])
def test_bad_normals_are_an_error_and_nothing_written(tmp_path, normals, match):
    pts = Points(np.array([[0.0, 0, 0], [1, 1, 1]]), attributes={"normals": normals})
    with pytest.raises(ValueError, match=match):
        write_points(pts, tmp_path / "bad.e57")
    assert list(tmp_path.iterdir()) == []


def test_large_cloud_written_in_chunks(tmp_path, monkeypatch):
    from curveflow.nodes.io.formats import e57

    monkeypatch.setattr(e57, "_E57_CHUNK", 7)
    rng = np.random.default_rng(5)
    xyz, nrm = rng.random((50, 3)), _unit(rng, 50)
    back = read_points(write_points(Points(xyz, attributes={"normals": nrm}),
                                    tmp_path / "c.e57"))
    np.testing.assert_allclose(back.xyz, xyz, atol=1e-6)
    np.testing.assert_allclose(back.attributes["normals"], nrm, atol=1e-7)
