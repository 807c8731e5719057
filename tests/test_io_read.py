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


def test_empty_text_file_is_refused_unless_allowed(tmp_path):
    f = tmp_path / "e.xyz"
    f.write_text("")
    with pytest.raises(ValueError, match=r"e\.xyz: the file is empty \(0 bytes\)"):
        read_points(f)
    p = read_points(f, allow_empty=True)
    assert len(p) == 0 and p.xyz.shape == (0, 3)
    f.write_text("x y z\n \n")
    with pytest.raises(ValueError, match=r"e\.xyz: the file holds no points"):
        read_points(f)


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
    p = read_points(f"{FORMATS}/{name}", allow_empty=True)
    assert p.xyz.shape == (n, 3)
    if not n:
        with pytest.raises(ValueError, match="holds no points"):
            read_points(f"{FORMATS}/{name}")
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


# ---- PLY / PCD headers that disagree with their bodies: errors, never garbage --------

_PLY = "ply\nformat ascii 1.0\nelement vertex 2\n{props}end_header\n{rows}"


@pytest.mark.parametrize(("props", "rows", "match"), [
    (["y", "z"], "1 2\n3 4\n", r"no 'x' property"),
    (["x", "w", "y", "z"], "1 2 3\n4 5 6\n", r"line 9: 3 values.*4 fields \(x, w, y, z\)"),
    (["x", "x", "y", "z"], "1 2 3 4\n5 6 7 8\n", r"broken PLY header"),
    (["x", "y", "x"], "1 2 3\n4 5 6\n", r"broken PLY header"),
    (["x", "y", "z"], "1 2 3\n", r"truncated.*2 vertices.*only 1"),
    (["x", "y", "z"], "1 2 3\n4 5 six\n", r"line 9 column 3 is not a number"),
])
def test_ply_header_body_mismatch_is_an_error(tmp_path, props, rows, match):
    types = ["double" if i == 2 and props == ["x", "y", "x"] else "float"
             for i in range(len(props))]
    f = tmp_path / "m.ply"
    f.write_text(_PLY.format(props="".join(f"property {t} {p}\n" for t, p in
                                           zip(types, props)), rows=rows))
    with pytest.raises(ValueError, match=match) as info:
        read_points(f)
    assert str(f) in str(info.value) and "six" not in str(info.value)


def test_ply_binary_header_body_mismatch(tmp_path):
    head = ("ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
            "property float y\nproperty double x\nend_header\n")
    f = tmp_path / "d.ply"
    f.write_bytes(head.encode() + bytes(48))
    with pytest.raises(ValueError, match="broken PLY header"):
        read_points(f)
    g = tmp_path / "s.ply"  # 3 vertices declared, 2 in the body
    g.write_bytes(head.replace("double x", "float z").encode() + bytes(24))
    with pytest.raises(ValueError, match=r"truncated PLY.*36 bytes.*24"):
        read_points(g)


def test_ply_mesh_big_endian_and_lists(tmp_path):
    import plyfile

    v = np.array([(0.5, 1.0, 2.0, 7), (3.0, 4.0, 5.0, 8), (6.0, 7.0, 8.0, 9)],
                 dtype=[("x", ">f8"), ("y", ">f8"), ("z", ">f8"), ("Label", ">i4")])
    faces = np.array([([0, 1, 2],), ([2, 1, 0, 1],)], dtype=[("vertex_indices", "O")])
    for text, order in ((False, ">"), (True, "=")):
        f = tmp_path / f"mesh{int(text)}.ply"
        plyfile.PlyData([plyfile.PlyElement.describe(v, "vertex"),
                         plyfile.PlyElement.describe(faces, "face")],
                        text=text, byte_order=order).write(str(f))
        p = read_points(f)
        np.testing.assert_array_equal(p.xyz, [[0.5, 1, 2], [3, 4, 5], [6, 7, 8]])
        np.testing.assert_array_equal(p.attributes["label"], [7, 8, 9])
    # faces before the vertices: plyfile's own reader; a list property is refused
    f = tmp_path / "first.ply"
    plyfile.PlyData([plyfile.PlyElement.describe(faces, "face"),
                     plyfile.PlyElement.describe(v, "vertex")], text=False).write(str(f))
    np.testing.assert_array_equal(read_points(f).xyz[:, 0], [0.5, 3, 6])
    lst = np.array([(1.0, 2.0, [1, 2])], dtype=[("x", "f8"), ("y", "f8"), ("ids", "O")])
    plyfile.PlyData([plyfile.PlyElement.describe(lst, "vertex")], text=True).write(str(f))
    with pytest.raises(ValueError, match="'ids' is a list"):
        read_points(f)


def test_ply_we_write_is_read_alike_by_open3d(tmp_path):
    import open3d as o3d

    from curveflow.nodes.io.points_io import write_points
    from curveflow.nodes.types import Points

    rng = np.random.default_rng(11)
    n = 30
    pts = Points(5e5 + rng.random((n, 3)), attributes={
        "rgb": np.round(rng.random((n, 3)) * 255) / 255, "normals": rng.normal(size=(n, 3)),
        "big": np.arange(n, dtype=np.int64) * 1_000_000, "flag": rng.random(n) > 0.5})
    path = write_points(pts, tmp_path / "ours.ply")
    o = o3d.t.io.read_point_cloud(path)
    np.testing.assert_array_equal(o.point.positions.numpy(), pts.xyz)
    np.testing.assert_array_equal(o.point.colors.numpy() / 255, pts.attributes["rgb"])
    np.testing.assert_array_equal(o.point.normals.numpy(), pts.attributes["normals"])
    back = read_points(path)
    np.testing.assert_array_equal(back.attributes["big"], pts.attributes["big"])
    np.testing.assert_array_equal(back.attributes["flag"], pts.attributes["flag"])


@pytest.mark.parametrize(("fields", "body", "match"), [
    ("x w y z", "1 2 3\n4 5 6\n", r"line 11: 3 values"),
    ("x x y z", "1 2 3 4\n5 6 7 8\n", r"listed twice"),
    ("y z", "1 2\n3 4\n", r"no 'x' and 'y'"),
    ("x y z", "1 2 3\n", r"truncated PCD.*2 points.*only 1"),
])
def test_pcd_header_body_mismatch_is_an_error(tmp_path, fields, body, match):
    k = len(fields.split())
    f = tmp_path / "m.pcd"
    f.write_text(f"VERSION 0.7\nFIELDS {fields}\nSIZE {' '.join(['4'] * k)}\n"
                 f"TYPE {' '.join(['F'] * k)}\nCOUNT {' '.join(['1'] * k)}\nWIDTH 2\n"
                 f"HEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n{body}")
    with pytest.raises(ValueError, match=match) as info:
        read_points(f)
    assert str(f) in str(info.value)


@pytest.mark.parametrize("how", [{"write_ascii": True}, {"compressed": True}, {}])
def test_pcd_written_by_open3d(tmp_path, how):
    import open3d as o3d

    rng = np.random.default_rng(12)
    n = 25
    pc = o3d.t.geometry.PointCloud()
    xyz = rng.random((n, 3))
    rgb = rng.integers(0, 256, (n, 3)).astype(np.uint8)
    pc.point.positions = o3d.core.Tensor(xyz)
    pc.point.colors = o3d.core.Tensor(rgb)
    pc.point.label = o3d.core.Tensor(np.arange(n, dtype=np.int32).reshape(-1, 1))
    path = str(tmp_path / "o.pcd")
    o3d.t.io.write_point_cloud(path, pc, **how)
    p = read_points(path)
    np.testing.assert_allclose(p.xyz, xyz, atol=1e-9)  # Open3D's ASCII has 10 digits
    np.testing.assert_array_equal(p.attributes["rgb"], rgb / 255)
    np.testing.assert_array_equal(p.attributes["label"], np.arange(n))


# ---- damaged files found by the red team ------------------------------------------------

def _crc32c(data: bytes) -> int:
    """CRC-32C (Castagnoli), the checksum of every 1024-byte E57 page."""
    crc = 0xFFFFFFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0x82F63B78 if crc & 1 else crc >> 1
    return crc ^ 0xFFFFFFFF


def test_e57_negative_record_count(tmp_path):
    from curveflow.nodes.io.points_io import write_points
    from curveflow.nodes.types import Points

    path = write_points(Points(np.random.default_rng(0).random((12, 3))), tmp_path / "n.e57")
    raw = bytearray(Path(path).read_bytes())
    i = raw.find(b'recordCount="12"')
    raw[i:i + 16] = b'recordCount="-8"'  # same length: only the page checksum changes
    page = i // 1024 * 1024
    assert i + 16 <= page + 1020
    raw[page + 1020:page + 1024] = _crc32c(bytes(raw[page:page + 1020])).to_bytes(4, "big")
    Path(path).write_bytes(raw)
    with pytest.raises(ValueError, match=r"n\.e57: scan 0 declares -8 points"):
        read_points(path)


def test_e57_attribute_of_object_dtype_is_refused(tmp_path, monkeypatch):
    from curveflow.nodes.io.formats import e57_write
    from curveflow.nodes.io.points_io import write_points
    from curveflow.nodes.types import Points

    real = e57_write._e57_storable
    monkeypatch.setattr(e57_write, "_e57_storable",
                        lambda name, v: (real(name, v)[0], np.dtype(object)))
    path = write_points(Points(np.random.default_rng(1).random((5, 3)),
                               attributes={"label": np.arange(5)}), tmp_path / "o.e57")
    with pytest.raises(ValueError, match=r"o\.e57.*attribute table.*'\|O'"):
        read_points(path)


def test_reader_attributes_must_be_real_numbers(tmp_path, monkeypatch):
    from curveflow.nodes.io import registry

    fake = registry.PointFormat(
        name="fake", extensions=(".fake",), write=lambda *a: None, description="test",
        read=lambda path, req: (np.zeros((2, 3)), {"tag": np.array(["a", None], object)}))
    monkeypatch.setitem(registry._FORMATS, "fake", fake)
    f = tmp_path / "a.fake"
    f.write_text("x")
    with pytest.raises(ValueError, match=r"a\.fake: the per-point field 'tag' holds object"):
        read_points(f)


def test_truncated_laz_and_las_before_allocating(tmp_path):
    from curveflow.nodes.io.points_io import write_points
    from curveflow.nodes.types import Points

    pts = Points(5e5 + np.random.default_rng(2).random((3000, 3)))
    for ext in ("laz", "las"):
        raw = Path(write_points(pts, tmp_path / f"a.{ext}")).read_bytes()
        for cut in (400, len(raw) // 2, len(raw) - 5):
            f = tmp_path / f"t.{ext}"
            f.write_bytes(raw[:cut])
            with pytest.raises(ValueError, match=rf"t\.{ext}") as info:
                read_points(f)
            assert "Traceback" not in str(info.value)
    big = bytearray(raw)  # an uncompressed LAS claiming 10^12 points
    big[247:255] = (10**12).to_bytes(8, "little")  # LAS 1.4 number of point records
    (tmp_path / "big.las").write_bytes(big)
    with pytest.raises(ValueError, match="truncated LAS"):
        read_points(tmp_path / "big.las")


def test_not_regular_files(tmp_path):
    import os

    (tmp_path / "d.xyz").mkdir()
    with pytest.raises(ValueError, match=r"d\.xyz: is a directory"):
        read_points(tmp_path / "d.xyz")
    os.symlink(tmp_path / "gone.xyz", tmp_path / "link.xyz")
    with pytest.raises(ValueError, match="broken symbolic link"):
        read_points(tmp_path / "link.xyz")
    os.mkfifo(tmp_path / "p.ply")
    with pytest.raises(ValueError, match=r"p\.ply: not a regular file \(a named pipe"):
        read_points(tmp_path / "p.ply")
    with pytest.raises(ValueError, match=r"/dev/zero: not a regular file \(a device"):
        read_points("/dev/zero", format="npy")


def test_complex_npy_is_refused(tmp_path):
    np.save(tmp_path / "c.npy", np.ones((4, 3)) * (1 + 1j))
    with pytest.raises(ValueError, match=r"c\.npy: expected a real numeric array, got complex"):
        read_points(tmp_path / "c.npy")
