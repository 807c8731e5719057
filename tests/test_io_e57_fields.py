"""E57 per-point attributes: every attribute stored exactly in curveflow's extension
(prefix ``cf``), read back with the same names, values, shapes and dtypes."""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from curveflow.nodes.io.formats.e57 import (
    E57_ATTRIBUTES_PREFIX,
    E57_ATTRIBUTES_URI,
    e57_attribute_name,
    e57_field_name,
)
from curveflow.nodes.io.points_io import read_points, write_points
from curveflow.nodes.types import Frame, Points

pye57 = pytest.importorskip("pye57")
from e57_readback import read_scan0  # noqa: E402
from pye57 import libe57  # noqa: E402

GRID = np.array([690_000.0, 5_000_000.0, 120.0])  # UTM-like survey-grid coordinates


def _cloud(n: int = 400, seed: int = 7) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    rng = np.random.default_rng(seed)
    xyz = GRID + rng.random((n, 3)) * [40, 30, 12]
    big = rng.integers(-2**62, 2**62, n, dtype=np.int64)
    big[:2] = np.iinfo(np.int64).min, np.iinfo(np.int64).max
    attrs = {
        "classification": rng.integers(0, 32, n).astype(np.uint8),
        "return_number": rng.integers(1, 6, n).astype(np.uint8),
        "gps_time": 3.3e8 + rng.random(n) * 1e3,  # needs all 53 bits
        "scalar_field": rng.normal(size=n).astype(np.float32),
        "curvature": rng.random((n, 3)),  # a 2D attribute: three fields
        "on_edge": rng.random(n) > 0.7,
        "point_id": big,
        "offset_mm": rng.integers(-500, 500, n).astype(np.int16),
        "intensity": rng.integers(0, 65536, n).astype(np.uint16),
    }
    return xyz, attrs




def test_attributes_stored_as_typed_extension_fields(tmp_path):
    xyz, attrs = _cloud()
    path = write_points(Points(xyz, attributes=attrs), tmp_path / "a.e57")
    data, nodes, (off, table), ext = read_scan0(path)

    assert (E57_ATTRIBUTES_PREFIX, E57_ATTRIBUTES_URI) in ext
    local = np.column_stack([data[f"cartesian{c}"] for c in "XYZ"])
    assert np.abs(local + off - xyz).max() < 1e-3  # float32 relative to the pose offset
    for name in ("classification", "return_number", "offset_mm", "point_id"):
        assert nodes[f"cf:{name}"] == ("int", attrs[name].min(), attrs[name].max(), None)
        np.testing.assert_array_equal(data[f"cf:{name}"], attrs[name])
    assert nodes["cf:on_edge"] == ("int", 0, 1, None)
    np.testing.assert_array_equal(data["cf:on_edge"], attrs["on_edge"].astype(int))
    assert nodes["cf:gps_time"][3] == libe57.E57_DOUBLE
    np.testing.assert_array_equal(data["cf:gps_time"], attrs["gps_time"])  # bit-exact
    assert nodes["cf:scalar_field"][3] == libe57.E57_SINGLE
    np.testing.assert_array_equal(data["cf:scalar_field"], attrs["scalar_field"])
    for j in range(3):
        np.testing.assert_array_equal(data[f"cf:curvature__{j}"], attrs["curvature"][:, j])
    assert nodes["intensity"][0] == "int"  # the standard field, in its own type
    np.testing.assert_array_equal(data["intensity"], attrs["intensity"])
    assert {e["name"]: (e["dtype"], e["shape"]) for e in table["attributes"]}["curvature"] \
        == ("<f8", [3])


def test_plain_pye57_still_reads_the_coordinates(tmp_path):
    xyz, attrs = _cloud(50)
    path = write_points(Points(xyz, attributes=attrs), tmp_path / "p.e57")
    e = pye57.E57(path)
    try:
        with pytest.raises(ValueError, match="Unsupported point fields"):
            e.read_scan_raw(0)
        raw = e.read_scan_raw(0, ignore_unsupported_fields=True)
        scan = e.read_scan(0, intensity=True, ignore_missing_fields=True)
    finally:
        e.close()
    assert set(raw) == {"cartesianX", "cartesianY", "cartesianZ", "intensity"}
    np.testing.assert_allclose(np.column_stack([scan[f"cartesian{c}"] for c in "XYZ"]),
                               xyz, atol=1e-3)  # read_scan applies the pose
    np.testing.assert_array_equal(raw["intensity"], attrs["intensity"])


def test_read_points_restores_names_values_dtypes(tmp_path):
    xyz, attrs = _cloud()
    back = read_points(write_points(Points(xyz, attributes=attrs), tmp_path / "r.e57"))
    assert set(back.attributes) == set(attrs)
    for name, v in attrs.items():
        got = back.attributes[name]
        assert got.dtype == v.dtype and got.shape == v.shape, name
        np.testing.assert_array_equal(got, v, err_msg=name)
    assert np.abs(back.xyz - xyz).max() < 1e-3


def test_chunked_write_and_2d_points_keep_attributes(tmp_path, monkeypatch):
    from curveflow.nodes.io.formats import e57

    monkeypatch.setattr(e57, "_E57_CHUNK", 7)
    frame = Frame(np.array([1.0, 2, 3]), np.array([0.0, 1, 0]), np.array([0.0, 0, 1]))
    rng = np.random.default_rng(2)
    attrs = {"label": rng.integers(0, 9, 50).astype(np.int32), "w": rng.random((50, 2)),
             "one_col": rng.random((50, 1)).astype(np.float32)}
    back = read_points(write_points(Points(rng.random((50, 2)), attributes=attrs,
                                           frame=frame), tmp_path / "c.e57"))
    for name, v in attrs.items():
        assert back.attributes[name].dtype == v.dtype
        np.testing.assert_array_equal(back.attributes[name], v)


def test_non_finite_floats_stored_as_they_are(tmp_path):
    v = np.array([np.nan, np.inf, -np.inf, 1.5, -2.0])
    attrs = {"d": v, "s": v.astype(np.float32), "all_nan": np.full(5, np.nan)}
    path = write_points(Points(np.eye(5, 3), attributes=attrs), tmp_path / "nan.e57")
    _, nodes, _, _ = read_scan0(path)
    assert nodes["cf:d"] == ("float", -2.0, 1.5, libe57.E57_DOUBLE)  # the finite range
    assert nodes["cf:s"][3] == libe57.E57_SINGLE
    back = read_points(path)
    for name, a in attrs.items():
        assert back.attributes[name].dtype == a.dtype
        np.testing.assert_array_equal(back.attributes[name], a)  # NaN == NaN here


@pytest.mark.parametrize("name", ["Scan Angle", "Reflectance", "1st_return", "_hidden",
                                  "a__b", "dégradé", "x:y", "<b>", "a__0", ""])
def test_other_names_escaped_reversibly(tmp_path, name):
    field = e57_field_name(name)
    ET.fromstring(f"<{field}/>")  # a valid XML element name
    assert field.startswith("_x") and e57_attribute_name(field) == name
    v = np.arange(4, dtype=np.int64)
    path = write_points(Points(np.eye(4, 3), attributes={name: v, "plain": v}),
                        tmp_path / "n.e57")
    data, _, _, _ = read_scan0(path)
    assert f"cf:{field}" in data and "cf:plain" in data  # snake_case names verbatim
    back = read_points(path)
    assert set(back.attributes) == {name, "plain"}
    np.testing.assert_array_equal(back.attributes[name], v)


@pytest.mark.parametrize(("value", "match"), [
    (np.array(["a", "b", "c"]), r"'bad'.*dtype"),
    (np.zeros((3, 2, 2)), r"'bad'.*shape"),
    (np.ones(3, complex), r"'bad'.*dtype"),
    (np.array([0, 1, 2**63], np.uint64), r"'bad'.*uint64"),
])
def test_unstorable_attribute_is_an_error_and_nothing_written(tmp_path, value, match):
    target = tmp_path / "keep.e57"
    write_points(Points(np.eye(3)), target)
    before = target.read_bytes()
    with pytest.raises(ValueError, match=match):
        write_points(Points(np.eye(3), attributes={"bad": value}), target)
    assert target.read_bytes() == before  # the old file untouched
    assert os.listdir(tmp_path) == ["keep.e57"]  # no temporary file left


def _foreign(path: str, prefix: str, table: str | None) -> None:
    """A file written by "another tool": our URI under another prefix."""
    e = pye57.E57(path, mode="w")
    imf = e.image_file
    imf.extensionsAdd(prefix, E57_ATTRIBUTES_URI)
    proto = libe57.StructureNode(imf)
    for c in "XYZ":
        proto.set(f"cartesian{c}", libe57.FloatNode(imf, 0.0, libe57.E57_DOUBLE, 0.0, 2.0))
    proto.set(f"{prefix}:{e57_field_name('Scan Angle')}", libe57.IntegerNode(imf, 0, 0, 9))
    proto.set(f"{prefix}:pair__0", libe57.FloatNode(imf, 0.0))
    proto.set(f"{prefix}:pair__1", libe57.FloatNode(imf, 0.0))
    scan = libe57.StructureNode(imf)
    scan.set("guid", libe57.StringNode(imf, "{0}"))
    if table is not None:
        scan.set(f"{prefix}:attributes", libe57.StringNode(imf, table))
    points = libe57.CompressedVectorNode(imf, proto, libe57.VectorNode(imf, True))
    scan.set("points", points)
    e.data3d.append(scan)
    data = {f"cartesian{c}": np.array([0.0, 1.0, 2.0]) for c in "XYZ"}
    data[f"{prefix}:{e57_field_name('Scan Angle')}"] = np.array([3, 9, 0], np.longlong)
    data[f"{prefix}:pair__0"] = np.array([0.5, 1.5, 2.5])
    data[f"{prefix}:pair__1"] = np.array([-0.5, -1.5, -2.5])
    bufs = libe57.VectorSourceDestBuffer()
    for f, a in data.items():
        bufs.append(libe57.SourceDestBuffer(imf, f, a, 3, True, True))
    writer = points.writer(bufs)
    writer.write(3)
    writer.close()
    e.close()


def test_table_found_under_another_prefix(tmp_path):
    table = json.dumps({"version": 1, "attributes": [
        {"name": "pair", "dtype": "<f4", "shape": [2], "fields": ["cf:pair__0", "cf:pair__1"]}]})
    _foreign(str(tmp_path / "f.e57"), "cvf", table)
    back = read_points(tmp_path / "f.e57")
    assert back.attributes["pair"].dtype == np.float32
    np.testing.assert_array_equal(back.attributes["pair"], [[0.5, -0.5], [1.5, -1.5],
                                                            [2.5, -2.5]])
    # a field the table does not list: the name decoded, the Integer read as int64
    assert back.attributes["Scan Angle"].dtype == np.int64
    np.testing.assert_array_equal(back.attributes["Scan Angle"], [3, 9, 0])


def test_without_table_fields_read_one_by_one(tmp_path):
    _foreign(str(tmp_path / "g.e57"), "cf", None)
    back = read_points(tmp_path / "g.e57")
    assert set(back.attributes) == {"Scan Angle", "pair__0", "pair__1"}


def test_damaged_table_is_a_clear_error(tmp_path):
    _foreign(str(tmp_path / "d.e57"), "cf", '{"attributes": [{"name": "pair"}]')
    with pytest.raises(ValueError, match=r"d\.e57.*attribute table.*damaged"):
        read_points(tmp_path / "d.e57")
