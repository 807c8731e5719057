"""io.read_points: text/csv column mappings, real files from other tools, errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from curveflow.nodes.io import nodes as io_nodes
from curveflow.nodes.io.points_io import read_points


def _read_node(path, **kw):
    spec = io_nodes.read_points
    return spec.run(spec.params(path=str(path), **kw))["points"]


def test_csv_header_names_case_insensitive_and_extra_columns(tmp_path):
    f = tmp_path / "c.csv"
    f.write_text("X,Y,Z,Intensity,R,G,B\n1,2,3,10,255,0,0\n4,5,6,20,0,255,0\n")
    p = _read_node(f)
    np.testing.assert_array_equal(p.xyz, [[1, 2, 3], [4, 5, 6]])
    np.testing.assert_array_equal(p.attributes["intensity"], [10, 20])
    np.testing.assert_array_equal(p.attributes["rgb"], [[1, 0, 0], [0, 1, 0]])


def test_cloudcompare_style_header(tmp_path):
    f = tmp_path / "cc.txt"
    f.write_text("//X,Y,Z,Nx,Ny,Nz\n0,0,1,0,0,1\n1,0,1,0,0,1\n")
    p = read_points(f)
    np.testing.assert_array_equal(p.attributes["normals"], [[0, 0, 1], [0, 0, 1]])


def test_column_mapping_by_number_and_name(tmp_path):
    f = tmp_path / "m.txt"
    f.write_text("# scan export\nid;east;north;h\n7;100.5;200.25;3\n8;101.5;201.25;4\n")
    p = _read_node(f, columns={"x": 1, "y": 2, "z": 3, "id": 0})
    np.testing.assert_array_equal(p.xyz, [[100.5, 200.25, 3], [101.5, 201.25, 4]])
    np.testing.assert_array_equal(p.attributes["id"], [7, 8])
    q = _read_node(f, columns={"x": "east", "y": "north"})
    assert q.dim == 2
    np.testing.assert_array_equal(q.xyz, [[100.5, 200.25], [101.5, 201.25]])


def test_skip_rows_delimiter_dim_and_ordered(tmp_path):
    f = tmp_path / "s.txt"
    f.write_text("some instrument\nline 2 of junk\n1|2|3\n4|5|6\n")
    p = _read_node(f, skip_rows=2, delimiter="|", dim=2, ordered=True)
    assert p.ordered and p.dim == 2
    np.testing.assert_array_equal(p.xyz, [[1, 2], [4, 5]])


def test_two_column_file_is_2d(tmp_path):
    f = tmp_path / "p.xyz"
    f.write_text("0 0\n1 0.5\n2 1\n")
    assert read_points(f).dim == 2
    with pytest.raises(ValueError, match="dim=3"):
        read_points(f, dim=3)


def test_npy_columns(tmp_path):
    a = np.arange(20, dtype=float).reshape(5, 4)
    np.save(tmp_path / "a.npy", a)
    p = read_points(tmp_path / "a.npy")
    np.testing.assert_array_equal(p.xyz, a[:, :3])
    q = read_points(tmp_path / "a.npy", columns={"x": 1, "y": 2, "z": 3, "w": 0})
    np.testing.assert_array_equal(q.xyz, a[:, 1:])
    np.testing.assert_array_equal(q.attributes["w"], a[:, 0])


@pytest.mark.parametrize(
    ("columns", "match"),
    [({"x": 0, "y": 9}, r"out of range.*3 column"),
     ({"x": 0}, r"must give 'x' and 'y'"),
     ({"x": "east", "y": 1}, r"no header line"),
     ({"x": 0, "y": 1.5}, r"column number or header")],
)
def test_bad_column_mapping(tmp_path, columns, match):
    f = tmp_path / "b.txt"
    f.write_text("1 2 3\n4 5 6\n")
    with pytest.raises(ValueError, match=match) as e:
        read_points(f, columns=columns)
    assert str(f) in str(e.value)


def test_unknown_header_column(tmp_path):
    f = tmp_path / "h.csv"
    f.write_text("a,b,c\n1,2,3\n")
    with pytest.raises(ValueError, match="no 'x' and 'y'"):
        read_points(f)
    with pytest.raises(ValueError, match=r"'east' is not a column.*\['a', 'b', 'c'\]"):
        read_points(f, columns={"x": "east", "y": "b"})


def test_non_numeric_line_and_ragged_rows(tmp_path):
    f = tmp_path / "bad.xyz"
    f.write_text("1 2 3\n4 five 6\n")
    with pytest.raises(ValueError, match=str(f)):
        read_points(f)
    g = tmp_path / "ragged.xyz"
    g.write_text("1 2 3\n4 5\n")
    with pytest.raises(ValueError, match=str(g)):
        read_points(g)


def test_nan_coordinates_rejected(tmp_path):
    f = tmp_path / "n.xyz"
    f.write_text("1 2 3\nnan 5 6\n")
    with pytest.raises(ValueError, match="NaN"):
        read_points(f)


def test_empty_text_file_is_empty_cloud(tmp_path):
    f = tmp_path / "e.xyz"
    f.write_text("")
    p = read_points(f)
    assert len(p) == 0 and p.xyz.shape == (0, 3)


def test_unknown_extension_and_missing_file(tmp_path):
    f = tmp_path / "c.foo"
    f.write_text("1 2 3\n")
    with pytest.raises(ValueError, match=r"c\.foo.*format="):
        read_points(f)
    assert len(read_points(f, format="xyz")) == 1
    with pytest.raises(ValueError, match="no such file"):
        read_points(tmp_path / "missing.ply")


def test_binary_garbage_as_text(tmp_path):
    f = tmp_path / "g.xyz"
    f.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(ValueError, match=str(f)):
        read_points(f)


def test_bad_npy(tmp_path):
    f = tmp_path / "x.npy"
    f.write_bytes(b"not numpy")
    with pytest.raises(ValueError, match=str(f)):
        read_points(f)
    np.save(tmp_path / "y.npy", np.zeros(5))
    with pytest.raises(ValueError, match="shape"):
        read_points(tmp_path / "y.npy")


# ---- real files written by CloudCompare / MeshLab / Blender -------------------------

FORMATS = "/work/shared/data/formats"
CUBE = np.array([[x, y, z] for x in (1, -1) for y in (1, -1) for z in (1, -1)], float)


def _same_set(a, b):
    a = a[np.lexsort(a.T[::-1])]
    b = b[np.lexsort(b.T[::-1])]
    np.testing.assert_allclose(a, b, atol=1e-6)


@pytest.mark.parametrize("name", [
    "cube-ply-1.0_ascii-unmodified-unknown.ply",
    "cube-ply-1.0_binary-unmodified-unknown.ply",
    "cube-las-1.2-creation_date_and_crs_modified-valid.las",
    "cube-e57-1.0-unmodified-valid.e57",
])
def test_real_cube_files(name):
    p = _read_node(f"{FORMATS}/{name}")
    assert p.xyz.shape == (8, 3) and p.xyz.dtype == np.float64
    _same_set(p.xyz, CUBE)
    if name.endswith((".ply", ".e57")):  # MeshLab/CloudCompare stored normals
        assert p.attributes["normals"].shape == (8, 3)
        np.testing.assert_allclose(np.abs(p.attributes["normals"]), np.pi / 2, atol=1e-6)
    if name.endswith(".ply"):
        np.testing.assert_array_equal(p.attributes["rgb"], 0.0)
    if name.endswith(".las"):
        assert {"intensity", "classification"} <= set(p.attributes)


@pytest.mark.parametrize(("name", "n"), [
    ("minimal-ply-1.0_ascii-unmodified-unknown.ply", 0),
    ("minimal-ply-1.0_binary-unmodified-unknown.ply", 0),
    ("minimal-las-1.2-unmodified-valid.las", 1),
    ("minimal-e57-1.0-unmodified-valid.e57", 0),
])
def test_real_minimal_files(name, n):
    p = read_points(f"{FORMATS}/{name}")
    assert p.xyz.shape == (n, 3)
    if n:
        np.testing.assert_allclose(p.xyz, 0.0)


# ---- broken binary files: clear errors, never a silent empty cloud ------------------

def test_broken_ply_header_is_an_error_not_empty(tmp_path):
    f = tmp_path / "b.ply"
    f.write_text("ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\n"
                 "property floot y\nend_header\n1 2\n3 4\n")
    with pytest.raises(ValueError, match=r"b\.ply.*(header|property)"):
        read_points(f)
    g = tmp_path / "c.ply"
    g.write_text("ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\n")  # no end
    with pytest.raises(ValueError, match="end_header"):
        read_points(g)


def test_truncated_ply(tmp_path):
    src = Path(f"{FORMATS}/cube-ply-1.0_binary-unmodified-unknown.ply").read_bytes()
    f = tmp_path / "t.ply"
    f.write_bytes(src[: len(src) - 40])
    with pytest.raises(ValueError, match="truncated"):
        read_points(f)
    a = Path(f"{FORMATS}/cube-ply-1.0_ascii-unmodified-unknown.ply").read_text()
    g = tmp_path / "ta.ply"
    g.write_text(a[: a.index("end_header") + 80])
    with pytest.raises(ValueError, match=r"ta\.ply"):
        read_points(g)


@pytest.mark.parametrize("ext", ["las", "laz", "e57", "pcd", "ply"])
def test_garbage_and_truncated_binary(tmp_path, ext):
    f = tmp_path / f"g.{ext}"
    f.write_bytes(b"\x00garbage" * 50)
    with pytest.raises(ValueError, match=rf"g\.{ext}"):
        read_points(f)


def test_truncated_las_and_e57(tmp_path):
    for name in ("cube-las-1.2-creation_date_and_crs_modified-valid.las",
                 "cube-e57-1.0-unmodified-valid.e57"):
        src = Path(f"{FORMATS}/{name}").read_bytes()
        f = tmp_path / ("t" + name[name.rindex("."):])
        f.write_bytes(src[: len(src) * 2 // 3])
        with pytest.raises(ValueError, match=str(f)):
            read_points(f)


def test_e57_scan_param(tmp_path):
    p = read_points(f"{FORMATS}/cube-e57-1.0-unmodified-valid.e57", scan=0)
    assert len(p) == 8
    with pytest.raises(ValueError, match=r"scan=3.*1 scan"):
        read_points(f"{FORMATS}/cube-e57-1.0-unmodified-valid.e57", scan=3)


def test_missing_optional_library_message(monkeypatch):
    import sys

    for mod in ("laspy", "pye57"):
        monkeypatch.setitem(sys.modules, mod, None)  # makes `import mod` fail
    with pytest.raises(ImportError, match=r'pip install "curveflow\[las\]"'):
        read_points(f"{FORMATS}/cube-las-1.2-creation_date_and_crs_modified-valid.las")
    with pytest.raises(ImportError, match=r'pip install "curveflow\[e57\]"'):
        read_points(f"{FORMATS}/cube-e57-1.0-unmodified-valid.e57")


def test_missing_library_fails_graph_validation_with_the_pip_line(monkeypatch, tmp_path):
    import sys

    from curveflow.graph import Graph, GraphError

    monkeypatch.setitem(sys.modules, "lazrs", None)
    g = Graph("v", base_dir=tmp_path)
    with pytest.raises(GraphError) as info:
        g.add("io.read_points", id="scan", path="scan.laz")
    msg = str(info.value)
    assert "nodes.scan.params.path" in msg and "'lazrs'" in msg
    assert 'pip install "curveflow[las]"' in msg
    scan = g.add("io.read_points", id="scan", path="scan.las")  # LAS needs no lazrs
    with pytest.raises(GraphError) as info:
        g.add("io.write_points", id="out", path="out.foo", points=scan.points)
    assert "nodes.out.params.path" in str(info.value) and "'.foo'" in str(info.value)

def test_every_registered_format_reads_what_it_writes(tmp_path):
    from curveflow.nodes.io import registry
    from curveflow.nodes.io.points_io import write_points
    from curveflow.nodes.types import Points

    rng = np.random.default_rng(9)
    pts = Points(rng.random((20, 3)) * 10, attributes={"rgb": rng.random((20, 3)),
                                                      "normals": rng.normal(size=(20, 3))})
    for name in registry.format_names():
        fmt = registry.get(name)
        back = read_points(write_points(pts, tmp_path / f"c{fmt.extensions[0]}"))
        tol = 0 if fmt.exact else 1e-3
        np.testing.assert_allclose(back.xyz, pts.xyz, atol=tol, rtol=0, err_msg=name)
        kept = set(pts.attributes) if fmt.attributes is True else set(fmt.attributes)
        assert kept & set(pts.attributes) <= set(back.attributes), name
