"""Red team of point files: every bad file a user can hand ``io.read_points`` (and
``curveflow fit``) ends in a clear exit-2 message naming the node and the file, and
every good one in the right points; never a traceback, a hang, an empty cloud or a NaN
written.

Files come from Hypothesis strategies (small ``max_examples``, no example database):
empty and header-only files of every format, one point, all duplicates, NaN/inf rows,
survey-grid coordinates, wrong columns, truncated and garbage binaries, ``.npy`` of
object and complex dtype, a directory, a missing file. Each runs as a two-node graph
``io.read_points`` → ``io.write_points`` (csv) through :func:`curveflow.cli.main`.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from curveflow.cli import main
from curveflow.nodes.io.points_io import read_points, write_points
from curveflow.nodes.types import Points

pytest.importorskip("laspy")
pytest.importorskip("pye57")

FAST = settings(max_examples=12, deadline=None, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])
EXACT = ("xyz", "csv", "txt", "npy", "ply", "pcd")
BINARY = ("ply", "pcd", "las", "laz", "e57", "npy")
ALL = ("xyz", "xyzn", "xyzrgb", "pts", "txt", "csv", "npy", "ply", "pcd", "las", "laz",
       "e57")


def _run(tmp: Path, src: Path, capsys: pytest.CaptureFixture[str], **params: object
         ) -> tuple[int, str, Path]:
    """Run read → write csv on ``src``; (exit code, stderr, output path)."""
    out = tmp / "out" / "points.csv"
    graph = {"curveflow": 1, "nodes": {
        "read": {"type": "io.read_points", "params": {"path": str(src), **params}},
        "save": {"type": "io.write_points", "params": {"path": str(out)},
                 "inputs": {"points": "read.points"}}}}
    g = tmp / "g.json"
    g.write_text(json.dumps(graph))
    capsys.readouterr()
    code = main(["run", str(g), "--no-cache", "--quiet", "--executor", "serial"])
    return code, capsys.readouterr().err, out


def _refused(code: int, err: str, out: Path, src: Path, *words: str) -> None:
    """Exit 2, one message naming the node and the file (and ``words``), no output."""
    assert code == 2, err
    # the CLI's own words for a bug; a library's message may say "internal" (pye57 on a
    # cut E57: "inconsistent internal state ... (ErrorInternal)") and still be ours to
    # refuse as a user error
    assert "Traceback" not in err and "internal error" not in err.lower(), err
    assert "read" in err and str(src) in err, err
    for w in words:
        assert w in err, (w, err)
    assert not out.exists()


def _csv_points(out: Path) -> np.ndarray:
    text = out.read_text()
    assert "nan" not in text.lower() and "inf" not in text.lower()
    return np.loadtxt(out, delimiter=",", skiprows=1, ndmin=2)


# ---- good clouds come back right -----------------------------------------------------

_coord = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
_offset = st.sampled_from([0.0, 5e5, 5.4e6, -3.2e5])


@st.composite
def _clouds(draw: st.DrawFn) -> np.ndarray:
    n = draw(st.sampled_from([1, 2, 7, 40]))
    base = np.array([draw(_offset), draw(_offset), draw(st.sampled_from([0.0, 250.0]))])
    if draw(st.booleans()):  # all duplicates
        row = [draw(_coord) for _ in range(3)]
        return base + np.array([row] * n)
    seed = draw(st.integers(0, 2**32 - 1))
    return base + np.random.default_rng(seed).random((n, 3)) * draw(st.sampled_from(
        [1e-3, 1.0, 80.0]))


@FAST
@given(xyz=_clouds(), fmt=st.sampled_from(ALL))
def test_good_clouds_are_read_right(tmp_path_factory, capsys, xyz, fmt):
    tmp = tmp_path_factory.mktemp("good")
    attrs = {}
    if fmt == "xyzn":
        attrs["normals"] = np.tile([0.0, 0.0, 1.0], (len(xyz), 1))
    if fmt == "xyzrgb":
        attrs["rgb"] = np.full((len(xyz), 3), 0.5)
    src = Path(write_points(Points(xyz, attributes=attrs), tmp / f"in.{fmt}"))
    code, err, out = _run(tmp, src, capsys)
    assert code == 0, err
    back = _csv_points(out)[:, :3]
    # exact formats bit for bit; LAS 0.1 mm; E57 float32 about a whole-unit pose offset
    tol = 0.0 if fmt in EXACT + ("xyzn", "xyzrgb", "pts") else (
        1e-4 if fmt in ("las", "laz") else 1e-3)
    assert np.abs(back - xyz).max() <= tol


# ---- empty, whitespace-only, header-only ---------------------------------------------

def _empty_files(tmp: Path) -> dict[str, Path]:
    files = {}
    for fmt in ALL:
        files[f"0-byte .{fmt}"] = tmp / f"zero.{fmt}"
        files[f"0-byte .{fmt}"].write_bytes(b"")
    (tmp / "blank.xyz").write_text("  \n\n\t\n")
    (tmp / "head.csv").write_text("x,y,z\n")
    (tmp / "head.pts").write_text("0\n")
    files.update({"whitespace": tmp / "blank.xyz", "header csv": tmp / "head.csv",
                  "pts count 0": tmp / "head.pts"})
    for fmt in ("ply", "pcd", "las", "laz", "e57", "npy", "xyz"):
        files[f"no points .{fmt}"] = Path(write_points(Points(np.empty((0, 3))),
                                                       tmp / f"none.{fmt}"))
    return files


def test_empty_files_are_refused(tmp_path, capsys):
    for what, src in _empty_files(tmp_path).items():
        code, err, out = _run(tmp_path, src, capsys)
        _refused(code, err, out, src)
        assert "no points" in err or "empty" in err or "broken" in err or "not a" in err, \
            (what, err)


@pytest.mark.parametrize("name", ["minimal-ply-1.0_ascii-unmodified-unknown.ply",
                                  "minimal-e57-1.0-unmodified-valid.e57"])
def test_real_empty_scenes_are_refused(tmp_path, capsys, name):
    src = Path(__file__).parents[1].parent / "shared/data/formats" / name
    if not src.exists():
        pytest.skip("../shared/data not here")
    code, err, out = _run(tmp_path, src, capsys)
    _refused(code, err, out, src, "no points")


# ---- NaN / inf, wrong columns ---------------------------------------------------------

@FAST
@given(xyz=_clouds(), bad=st.sampled_from(["nan", "inf", "-inf", "NaN"]),
       fmt=st.sampled_from(["xyz", "csv", "npy", "ply", "pcd"]), data=st.data())
def test_non_finite_coordinates_are_refused(tmp_path_factory, capsys, xyz, bad, fmt, data):
    tmp = tmp_path_factory.mktemp("nan")
    xyz = xyz.copy()
    xyz[data.draw(st.integers(0, len(xyz) - 1)), data.draw(st.integers(0, 2))] = float(bad)
    src = tmp / f"in.{fmt}"
    if fmt == "xyz":
        np.savetxt(src, xyz, fmt="%.17g")
    elif fmt == "csv":
        np.savetxt(src, xyz, fmt="%.17g", delimiter=",", header="x,y,z", comments="")
    elif fmt == "npy":
        np.save(src, xyz)
    else:  # a third-party writer that lets NaN through
        import open3d as o3d

        pc = o3d.t.geometry.PointCloud()
        pc.point.positions = o3d.core.Tensor(xyz)
        o3d.t.io.write_point_cloud(str(src), pc)
    code, err, out = _run(tmp, src, capsys)
    _refused(code, err, out, src, "NaN or infinite")


@pytest.mark.parametrize(("text", "params", "words"), [
    ("1\n2\n3\n", {}, ["1 column"]),
    ("1 2 3\n4 5\n", {}, ["line 2", "2 value"]),
    ("a,b,c\n1,2,3\n", {}, ["no 'x' and 'y'"]),
    ("1 2 3\n4 5 6\n", {"columns": {"x": 0, "y": 7}}, ["out of range"]),
    ("1 2 3\n", {"scan": 1}, ["scan= does not apply"]),
])
def test_wrong_columns_are_refused(tmp_path, capsys, text, params, words):
    src = tmp_path / "c.csv" if text.startswith("a,") else tmp_path / "c.xyz"
    src.write_text(text)
    code, err, out = _run(tmp_path, src, capsys, **params)
    _refused(code, err, out, src, *words)


def test_messages_do_not_echo_the_file(tmp_path, capsys):
    secret = "root:x:0:0:SECRET-PASSWORD:/root:/bin/bash"
    for name, text in (("p.csv", f"{secret}\n{secret}\n"), ("p.xyz", f"1 2 3\n{secret}\n"),
                       ("p.txt", f"{secret}\n1 2 3\n"), ("p.ply", f"ply\n{secret}\n"),
                       ("p.pcd", f"{secret}\n"), ("p.las", secret), ("p.e57", secret),
                       ("p.npy", secret)):
        src = tmp_path / name
        src.write_text(text)
        code, err, out = _run(tmp_path, src, capsys)
        _refused(code, err, out, src)
        assert "SECRET" not in err and "root:x" not in err, err


# ---- truncated, garbage, odd dtypes, not a file ----------------------------------------

@pytest.fixture(scope="module")
def good_binaries(tmp_path_factory) -> dict[str, bytes]:
    tmp = tmp_path_factory.mktemp("bin")
    rng = np.random.default_rng(3)
    pts = Points(5e5 + rng.random((300, 3)) * 10, attributes={
        "rgb": rng.random((300, 3)), "intensity": rng.integers(0, 999, 300)})
    return {fmt: Path(write_points(pts, tmp / f"g.{fmt}")).read_bytes()
            for fmt in ("ply", "pcd", "las", "laz", "e57", "npy")}


@FAST
@given(fmt=st.sampled_from(BINARY), cut=st.floats(0.0, 0.995))
def test_truncated_binaries_are_refused(tmp_path_factory, capsys, good_binaries, fmt, cut):
    tmp = tmp_path_factory.mktemp("cut")
    raw = good_binaries[fmt]
    src = tmp / f"t.{fmt}"
    src.write_bytes(raw[: int(len(raw) * cut)])
    code, err, out = _run(tmp, src, capsys)
    _refused(code, err, out, src)


@FAST
@given(fmt=st.sampled_from(ALL), raw=st.binary(min_size=1, max_size=600))
def test_garbage_bytes_are_refused(tmp_path_factory, capsys, fmt, raw):
    tmp = tmp_path_factory.mktemp("junk")
    src = tmp / f"j.{fmt}"
    src.write_bytes(raw)
    code, err, out = _run(tmp, src, capsys)
    if code == 0:  # a few bytes of digits are a valid text table: then read right
        assert fmt not in BINARY
        got = _csv_points(out)
        assert len(got) and np.isfinite(got).all()
    else:
        _refused(code, err, out, src)


@pytest.mark.parametrize(("arr", "words"), [
    (np.array([[1 + 2j, 3, 4], [5, 6, 7j]]), ["complex"]),
    (np.array([[1, 2, 3], [4, 5, None]], dtype=object), ["object"]),
    (np.array([(1.0, 2.0, 3 + 1j)], dtype=[("x", "f8"), ("y", "f8"), ("z", "c16")]),
     ["complex"]),
    (np.array([["1", "2", "3"]]), ["numeric"]),
])
def test_npy_of_odd_dtypes_is_refused(tmp_path, capsys, arr, words):
    src = tmp_path / "a.npy"
    np.save(src, arr, allow_pickle=True)
    code, err, out = _run(tmp_path, src, capsys)
    _refused(code, err, out, src, *words)


def test_directory_missing_file_and_devices_are_refused(tmp_path, capsys):
    folder = tmp_path / "scan.ply"
    folder.mkdir()
    code, err, out = _run(tmp_path, folder, capsys)
    _refused(code, err, out, folder, "directory")
    missing = tmp_path / "nope.las"
    code, err, out = _run(tmp_path, missing, capsys)
    assert code == 2 and str(missing) in err and "Traceback" not in err
    # the readers themselves refuse what is not a regular file, before reading a byte
    fifo = tmp_path / "pipe.xyz"
    os.mkfifo(fifo)
    for path in (fifo, "/dev/zero"):
        with pytest.raises(ValueError, match="not a regular file"):
            read_points(path, format="xyz")


# ---- curveflow fit on the same files ---------------------------------------------------

def test_fit_refuses_bad_files_naming_them(tmp_path, capsys, good_binaries):
    files = _empty_files(tmp_path)
    cut = tmp_path / "cut.laz"
    cut.write_bytes(good_binaries["laz"][:700])
    nan = tmp_path / "nan.xyz"
    nan.write_text("1 2 3\nnan 1 2\n")
    folder = tmp_path / "dir.xyz"
    folder.mkdir()
    for src in [files["0-byte .xyz"], files["header csv"], files["no points .e57"], cut,
                nan, folder, tmp_path / "missing.ply"]:
        capsys.readouterr()
        code = main(["fit", str(src), "--quiet", "--out", str(tmp_path / "c.json")])
        err = capsys.readouterr().err
        assert code == 2 and str(src) in err and "Traceback" not in err, (src, err)
        assert not (tmp_path / "c.json").exists()


def test_fit_on_survey_grid_coordinates(tmp_path, capsys):
    t = np.linspace(0, math.pi, 400)
    xyz = np.column_stack([5.4e6 + 3 * np.cos(t), 5e5 + 3 * np.sin(t), np.zeros_like(t)])
    xyz += np.random.default_rng(0).normal(scale=0.01, size=xyz.shape)
    src = Path(write_points(Points(xyz), tmp_path / "arc.laz"))
    out = tmp_path / "c.json"
    code = main(["fit", str(src), "--quiet", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    text = out.read_text()
    assert "NaN" not in text and "Infinity" not in text


@pytest.mark.parametrize("voxel", [1e-300, 5e-324])
def test_a_voxel_too_small_for_the_cloud_names_node_and_field(tmp_path, capsys, voxel):
    src = tmp_path / "c.xyz"
    np.savetxt(src, np.random.default_rng(0).random((50, 3)))
    graph = {"curveflow": 1, "nodes": {
        "read": {"type": "io.read_points", "params": {"path": str(src)}},
        "down": {"type": "preprocess.downsample", "params": {"voxel": voxel},
                 "inputs": {"points": "read.points"}}}}
    (tmp_path / "g.json").write_text(json.dumps(graph))
    capsys.readouterr()
    code = main(["run", str(tmp_path / "g.json"), "--no-cache", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "nodes.down" in err and "voxel must be ≥" in err, err
    assert "Traceback" not in err and "RuntimeError" not in err
