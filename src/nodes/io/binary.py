"""Binary point formats: PLY/PCD (Open3D), LAS/LAZ (laspy + lazrs), E57 (pye57/libE57).

Readers return ``(xyz (n, 3) float64, attributes dict)``; writers take
``(points, tmp_path, **options)`` and write the complete file at ``tmp_path`` (the
caller renames it into place). See :mod:`curveflow.nodes.io.points_io` for the
conventions (``rgb`` in [0, 1], ``normals`` (n, 3), scalars (n,)).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import uuid
from collections.abc import Callable
from typing import Any

import numpy as np

from curveflow.nodes.io.common import Progress, colour_keys, require, scale_colours
from curveflow.nodes.types import Points

__all__ = ["E57_ATTRIBUTES_PREFIX", "E57_ATTRIBUTES_URI", "E57_NORMALS_URI",
           "e57_attribute_name", "e57_field_name", "read_e57", "read_las", "read_pcd",
           "read_ply", "write_e57", "write_las", "write_open3d"]

Attrs = dict[str, np.ndarray]

# ---------------------------------------------------------------------------------------
# PLY / PCD through Open3D's tensor API (keeps every per-point property)
# ---------------------------------------------------------------------------------------

_PLY_SIZES = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2,
              "int16": 2, "uint16": 2, "int": 4, "uint": 4, "int32": 4, "uint32": 4,
              "float": 4, "float32": 4, "double": 8, "float64": 8}


def _ply_header(path: str) -> tuple[int, str, int | None]:
    """(vertex count, format, bytes per vertex or None) from the PLY header; ValueError if
    the header is broken. Open3D only prints a warning and returns an empty cloud then."""
    with open(path, "rb") as f:
        raw = f.read(1 << 16)
    end = raw.find(b"end_header")
    if not raw.startswith(b"ply") or end < 0:
        raise ValueError(f"{path}: not a PLY file or its header is broken (no 'ply' magic "
                         f"or no 'end_header' line); re-export it from the scanning tool")
    lines = raw[:end].decode("ascii", "replace").splitlines()
    fmt, count, size, element = "", None, 0, None
    for ln in lines[1:]:
        tok = ln.split()
        if not tok or tok[0] in ("comment", "obj_info"):
            continue
        if tok[0] == "format" and len(tok) >= 2:
            fmt = tok[1]
        elif tok[0] == "element" and len(tok) == 3:
            element = tok[1]
            if element == "vertex":
                if not tok[2].isdigit():
                    raise ValueError(f"{path}: broken PLY header line {ln!r}")
                count = int(tok[2])
        elif tok[0] == "property" and element == "vertex":
            if len(tok) == 3 and tok[1] in _PLY_SIZES:
                size = size + _PLY_SIZES[tok[1]] if size is not None else None
            elif len(tok) == 5 and tok[1] == "list":
                size = None
            else:
                raise ValueError(f"{path}: broken PLY header: bad vertex property {ln!r}")
        elif tok[0] not in ("property", "element"):
            raise ValueError(f"{path}: broken PLY header: unexpected line {ln!r}")
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise ValueError(f"{path}: broken PLY header: unknown format {fmt!r}")
    if count is None:
        raise ValueError(f"{path}: the PLY header declares no 'element vertex'; it holds no "
                         f"point cloud")
    return count, fmt, size


def _pcd_header(path: str) -> int:
    """Point count from a PCD header; ValueError if it is broken."""
    with open(path, "rb") as f:
        raw = f.read(1 << 14)
    text = raw.decode("ascii", "replace")
    m = re.search(r"^POINTS\s+(\d+)", text, re.M)
    if not m or not re.search(r"^DATA\s+(ascii|binary|binary_compressed)", text, re.M):
        raise ValueError(f"{path}: not a PCD file or its header is broken (no POINTS/DATA "
                         f"line); re-export it")
    return int(m.group(1))


def _o3d_read(path: str, expected: int, kind: str) -> tuple[np.ndarray, Attrs]:
    o3d = require("open3d", f"reading .{kind}")
    pc = o3d.t.io.read_point_cloud(path)
    if "positions" not in pc.point:
        n = 0
    else:
        n = len(pc.point.positions)
    if n != expected:
        raise ValueError(f"{path}: the header declares {expected} points but {n} could be "
                         f"read: the file is truncated or damaged; re-export it")
    if n == 0:
        return np.empty((0, 3)), {}
    xyz = pc.point.positions.numpy().astype(np.float64)
    attrs: Attrs = {}
    for key in pc.point:
        if key == "positions":
            continue
        v = pc.point[key].numpy()
        v = v[:, 0] if v.ndim == 2 and v.shape[1] == 1 else v
        if key == "colors":
            attrs["rgb"] = scale_colours(v)
        elif key == "normals":
            attrs["normals"] = v.astype(np.float64)
        else:
            attrs[key.lower()] = v
    return xyz, attrs


def read_ply(path: str) -> tuple[np.ndarray, Attrs]:
    count, fmt, size = _ply_header(path)
    if fmt == "ascii" and count:
        # Open3D returns a cloud of the declared size, partly uninitialised, for a
        # truncated ASCII file: count the data lines ourselves.
        with open(path, "rb") as f:
            body = f.read()
        body = body[body.find(b"end_header") + len(b"end_header"):]
        lines = sum(1 for ln in body.splitlines() if ln.strip())
        if lines < count:
            raise ValueError(f"{path}: truncated PLY: the header declares {count} points "
                             f"but only {lines} data lines follow it")
    elif fmt != "ascii" and size is not None:
        need = count * size
        with open(path, "rb") as f:
            head = f.read(1 << 16)
        body = os.path.getsize(path) - (head.find(b"end_header") + len("end_header\n"))
        if body < need:
            raise ValueError(f"{path}: truncated PLY: the header declares {count} points "
                             f"({need} bytes) but only {body} bytes follow it")
    return _o3d_read(path, count, "ply")


def read_pcd(path: str) -> tuple[np.ndarray, Attrs]:
    return _o3d_read(path, _pcd_header(path), "pcd")


def _as_3d(points: Points) -> np.ndarray:
    p = points.to_3d()
    if p.dim == 2:
        return np.column_stack([p.xyz, np.zeros(len(p))])
    return p.xyz


_EMPTY_PLY = ("ply\nformat ascii 1.0\ncomment curveflow\nelement vertex 0\n"
              "property double x\nproperty double y\nproperty double z\nend_header\n")
_EMPTY_PCD = ("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\n"
              "SIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 0\nHEIGHT 1\n"
              "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 0\nDATA ascii\n")


def write_open3d(points: Points, tmp: str) -> None:
    """PLY (binary, double coordinates) or PCD (binary) with colours, normals, scalars."""
    o3d = require("open3d", "writing .ply/.pcd")
    if len(points) == 0:  # Open3D refuses to write an empty cloud
        with open(tmp, "w", encoding="ascii") as f:
            f.write(_EMPTY_PCD if tmp.lower().endswith(".pcd") else _EMPTY_PLY)
        return
    pc = o3d.t.geometry.PointCloud()
    pc.point.positions = o3d.core.Tensor(np.ascontiguousarray(_as_3d(points)))
    for key, v in points.attributes.items():
        v = np.asarray(v)
        if key == "rgb":
            pc.point.colors = o3d.core.Tensor(
                np.round(np.clip(v, 0, 1) * 255).astype(np.uint8))
        elif key == "normals":
            pc.point.normals = o3d.core.Tensor(np.ascontiguousarray(v, dtype=np.float64))
        elif v.ndim == 1 and (np.issubdtype(v.dtype, np.number) or v.dtype == bool):
            dt = v.dtype if v.dtype.kind in "fiu" and v.dtype.itemsize <= 8 else np.float64
            pc.point[key] = o3d.core.Tensor(np.ascontiguousarray(v.reshape(-1, 1), dtype=dt))
    if not o3d.t.io.write_point_cloud(tmp, pc):
        raise ValueError(f"{tmp}: Open3D could not write the file")


# ---------------------------------------------------------------------------------------
# LAS / LAZ through laspy (lazrs backend for LAZ)
# ---------------------------------------------------------------------------------------

_LAS_SKIP = {"X", "Y", "Z", "red", "green", "blue"}
_LAS_CHUNK = 2_000_000


def _laspy() -> Any:
    laspy = require("laspy", "reading/writing .las/.laz")
    return laspy


def read_las(path: str, progress: Progress | None = None) -> tuple[np.ndarray, Attrs]:
    """Every point record of a LAS/LAZ file, read in chunks of 2,000,000 points (so
    ``progress(fraction)`` can follow a long read) into one preallocated record array."""
    laspy = _laspy()
    is_laz = path.lower().endswith(".laz") or _is_laz(path)
    if is_laz:
        require("lazrs", "reading .laz")
    try:
        with laspy.open(path) as reader:
            header = reader.header
            n = header.point_count
            buf = np.empty(n, dtype=header.point_format.dtype())
            got = 0
            for chunk in reader.chunk_iterator(_LAS_CHUNK):
                buf[got:got + len(chunk)] = chunk.array
                got += len(chunk)
                if progress is not None:
                    progress(got / max(n, 1))
    except (laspy.errors.LaspyException, OSError, ValueError, EOFError) as exc:
        raise ValueError(f"{path}: not a readable LAS/LAZ file ({exc}); check that it is not "
                         f"truncated") from exc
    if got != n:
        raise ValueError(f"{path}: the header declares {n} points but {got} could be read: "
                         f"the file is truncated")
    las = laspy.LasData(header, laspy.ScaleAwarePointRecord(
        buf, header.point_format, header.scales, header.offsets))
    xyz = np.column_stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)])
    attrs: Attrs = {}
    names = list(las.point_format.dimension_names)
    if {"red", "green", "blue"} <= set(names):
        attrs["rgb"] = scale_colours(np.column_stack([las.red, las.green, las.blue]))
    extra = list(las.point_format.extra_dimension_names)
    for name in names:
        if name in _LAS_SKIP:
            continue
        attrs[name.lower()] = np.asarray(las[name])
    for key, idx in colour_keys(extra).items():  # normals stored as extra bytes
        attrs[key] = np.column_stack([attrs.pop(extra[i].lower()) for i in idx]).astype(float)
    return xyz, attrs


def _is_laz(path: str) -> bool:
    with open(path, "rb") as f:
        head = f.read(227)
    return len(head) > 104 and head[:4] == b"LASF" and bool(head[104] & 0x80)


#: our attribute name → standard LAS 1.4 (point format 6/7) dimension and its dtype.
_LAS_STANDARD = {"intensity": np.uint16, "classification": np.uint8,
                 "return_number": np.uint8, "number_of_returns": np.uint8,
                 "user_data": np.uint8, "point_source_id": np.uint16, "gps_time": np.float64}


def write_las(points: Points, tmp: str, scale: float = 1e-4,
              offset: tuple[float, float, float] | None = None) -> None:
    """LAS 1.4 (point format 6, or 7 with colours); LAZ when ``tmp`` ends in .laz.

    Coordinates are stored as int32 · scale + offset: ``scale`` (default 1e-4, i.e.
    0.1 mm) and ``offset`` (default the cloud's minimum corner, floored to whole
    units) keep sub-mm precision at survey-grid coordinates (e.g. UTM 5,000,000 m). If
    the extent does not fit int32 at that scale, a ValueError says which scale would.
    """
    laspy = _laspy()
    if tmp.lower().endswith(".laz"):
        require("lazrs", "writing .laz")
    xyz = _as_3d(points)
    rgb = "rgb" in points.attributes
    header = laspy.LasHeader(point_format=7 if rgb else 6, version="1.4")
    off = (np.floor(xyz.min(axis=0)) if len(xyz) else np.zeros(3)) if offset is None \
        else np.asarray(offset, float)
    span = np.max(np.abs(xyz - off)) if len(xyz) else 0.0
    if not scale > 0 or span / scale >= 2**31 - 1:
        raise ValueError(f"LAS scale {scale} cannot store coordinates {span:.6g} units from "
                         f"the offset in int32; use scale ≥ {span / (2**31 - 2):.3g}")
    header.scales = np.full(3, float(scale))
    header.offsets = off
    extra = {}
    for key, v in points.attributes.items():
        v = np.asarray(v)
        if key in _LAS_STANDARD or key == "rgb" or not np.issubdtype(v.dtype, np.number):
            continue
        if key == "normals" and v.shape == (len(xyz), 3):
            for j, c in enumerate(("nx", "ny", "nz")):
                extra[c] = v[:, j]
        elif v.ndim == 1:
            extra[key] = v
    if extra:
        header.add_extra_dims([laspy.ExtraBytesParams(name=k, type=np.float64)
                               for k in extra])
    las = laspy.LasData(header)
    las.x, las.y, las.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    for key, dt in _LAS_STANDARD.items():
        if key in points.attributes:
            v = np.asarray(points.attributes[key], dtype=np.float64)
            info = np.finfo(dt) if np.issubdtype(dt, np.floating) else np.iinfo(dt)
            las[key] = np.clip(np.round(v) if dt is not np.float64 else v,
                               info.min, info.max).astype(dt)
    if rgb:
        c = np.round(np.clip(np.asarray(points.attributes["rgb"]), 0, 1) * 65535)
        las.red, las.green, las.blue = (c[:, j].astype(np.uint16) for j in range(3))
    for k, v in extra.items():
        las[k] = v.astype(np.float64)
    las.write(tmp)


# ---------------------------------------------------------------------------------------
# E57 through pye57's libE57 bindings
# ---------------------------------------------------------------------------------------

def _quat_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = np.asarray(q, float) / (np.linalg.norm(q) or 1.0)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _prototype_kinds(libe57: Any, h: Any) -> dict[str, bool]:
    """{field name: stored as an E57 Integer} for the fields of a scan's prototype."""
    proto = libe57.StructureNode(h.points.prototype())
    return {proto.get(i).elementName(): proto.get(i).type() == libe57.E57_INTEGER
            for i in range(proto.childCount())}


def _read_scan(e57: Any, libe57: Any, index: int,
               progress: Callable[[int], None] | None = None) -> tuple[np.ndarray, Attrs]:
    """One scan in world coordinates, pose applied: every stored field, Integer fields
    read as int64 (exact), the others as float64; curveflow attributes (see
    :func:`write_e57`) get back their names, shapes and dtypes. The points are read in
    blocks of ``_E57_CHUNK``; ``progress`` gets the count read so far after each."""
    h = e57.get_header(index)
    n = int(h.point_count)
    kinds = _prototype_kinds(libe57, h)
    m = max(1, min(n, _E57_CHUNK))
    data: dict[str, np.ndarray] = {}
    block: dict[str, np.ndarray] = {}
    bufs = libe57.VectorSourceDestBuffer()
    for f, is_int in kinds.items():
        # np.longlong, not np.int64: pye57 maps the buffer format "l" (np.int64 on
        # Linux) to int32 and would read garbage; "q" is its int64.
        dtype = np.longlong if is_int else np.float64
        data[f] = np.empty(n, dtype)
        block[f] = np.empty(m, dtype)
        bufs.append(libe57.SourceDestBuffer(e57.image_file, f, block[f], m, True, True))
    fields = list(kinds)
    if n:
        reader = h.points.reader(bufs)
        done = 0
        try:
            while done < n:
                got = int(reader.read())
                if got == 0:
                    break
                got = min(got, n - done)
                for f in fields:
                    data[f][done:done + got] = block[f][:got]
                done += got
                if progress is not None:
                    progress(done)
        finally:
            reader.close()
        if done != n:
            raise ValueError(f"{e57.path}: scan {index} declares {n} points but {done} "
                             f"could be read")
    if {"cartesianX", "cartesianY", "cartesianZ"} <= set(fields):
        local = np.column_stack([data.pop(f"cartesian{c}") for c in "XYZ"]).astype(float)
        invalid = data.pop("cartesianInvalidState", None)
    elif {"sphericalRange", "sphericalAzimuth", "sphericalElevation"} <= set(fields):
        r, az, el = (data.pop(f"spherical{c}").astype(float)
                     for c in ("Range", "Azimuth", "Elevation"))
        local = np.column_stack([r * np.cos(el) * np.cos(az), r * np.cos(el) * np.sin(az),
                                 r * np.sin(el)])
        invalid = data.pop("sphericalInvalidState", None)
    else:
        raise ValueError(f"{e57.path}: scan {index} has no cartesian or spherical "
                         f"coordinates (fields {fields})")
    keep = np.ones(n, bool) if invalid is None else invalid == 0
    # pose: world = R · local + t, in float64 (the points themselves may be float32)
    xyz = local[keep] @ _quat_matrix(h.rotation).T + np.asarray(h.translation, float) \
        if h.has_pose() else local[keep]
    attrs: Attrs = {}
    if {"colorRed", "colorGreen", "colorBlue"} <= set(data):
        lim = _colour_max(h)
        attrs["rgb"] = np.column_stack([data.pop(f"color{c}")[keep]
                                        for c in ("Red", "Green", "Blue")]) / lim
    normals = [f"nor:normal{c}" for c in "XYZ"]
    if set(normals) <= set(data):
        nrm = np.column_stack([data.pop(f)[keep] for f in normals]).astype(float)
        attrs["normals"] = nrm @ _quat_matrix(h.rotation).T if h.has_pose() else nrm
    prefix = _e57_prefix(e57.image_file, E57_ATTRIBUTES_URI)
    for name, fnames, shape, dtype in _e57_attribute_table(e57, h, index, prefix):
        if set(fnames) <= set(data):  # else the fields were dropped: read them as found
            cols = [data.pop(f)[keep] for f in fnames]
            v = np.column_stack(cols) if cols else np.empty((int(keep.sum()), 0))
            attrs[name] = v.reshape((len(v), *shape)).astype(dtype)
    for f, v in data.items():
        ns, _, local_name = f.rpartition(":")
        if prefix is not None and ns == prefix:
            name = e57_attribute_name(local_name)
        else:
            name = re.sub(r"(?<!^)(?=[A-Z])", "_", local_name).lower()
        attrs[name] = v[keep]
    return xyz, attrs


def _colour_max(h: Any) -> float:
    with contextlib.suppress(Exception):
        top = float(h["colorLimits"]["colorRedMaximum"].value())
        if top > 0:
            return top
    return 255.0


def read_e57(path: str, scan: int | None = None, progress: Progress | None = None
             ) -> tuple[np.ndarray, Attrs]:
    """All scans merged (or only ``scan``), each with its pose applied; ``progress``
    gets the share of the points read after each block of 2,000,000 points. Attributes written by
    :func:`write_e57` come back with their names, shapes and dtypes; other fields as
    snake_case names (``nor:normalX`` … → ``normals``), Integer fields as int64."""
    pye57 = require("pye57", "reading .e57")
    from pye57 import libe57

    try:
        e57 = pye57.E57(path)
    except Exception as exc:  # libE57 raises its own exception types
        raise ValueError(f"{path}: not a readable E57 file ({exc}); check that it is not "
                         f"truncated") from exc
    try:
        count = e57.scan_count
        if scan is not None and not 0 <= scan < count:
            raise ValueError(f"{path}: scan={scan} does not exist; the file has {count} "
                             f"scan(s), numbered 0..{count - 1}")
        chosen = list(range(count)) if scan is None else [scan]
        sizes = [int(e57.get_header(i).point_count) for i in chosen]
        total = max(sum(sizes), 1)
        before = np.concatenate([[0], np.cumsum(sizes)])
        parts = []
        for j, i in enumerate(chosen):
            tell = None if progress is None else \
                (lambda k, b=int(before[j]): progress((b + k) / total))
            parts.append(_read_scan(e57, libe57, i, tell))
        if progress is not None:
            progress(1.0)
    except ValueError:
        raise
    except Exception as exc:
        raise ValueError(f"{path}: cannot read the E57 point data ({exc})") from exc
    finally:
        e57.close()
    if not parts:
        return np.empty((0, 3)), {}
    xyz = np.vstack([p[0] for p in parts])
    common = set.intersection(*(set(p[1]) for p in parts))
    attrs = {k: np.concatenate([p[1][k] for p in parts]) for k in sorted(common)}
    return xyz, attrs


#: E57_EXT_surface_normals (libE57.org): the extension CloudCompare and libE57 use.
E57_NORMALS_URI = "http://www.libe57.org/E57_NOR_surface_normals.txt"
#: curveflow's E57 extension: the per-point attributes E57 has no standard field for
#: (see :func:`write_e57` for what it holds and :func:`e57_field_name` for the names).
E57_ATTRIBUTES_URI = "https://curveflow.dev/e57/attributes/1.0"
E57_ATTRIBUTES_PREFIX = "cf"
#: scan child ``cf:attributes``: a JSON table {"version": 1, "attributes": [{"name",
#: "dtype", "shape", "fields"}, ...]} giving each stored attribute's exact name, NumPy
#: dtype (``dtype.str``), per-point shape and the point fields that hold it, in order.
_E57_TABLE = "attributes"
_E57_CHUNK = 2_000_000
_PLAIN_NAME = re.compile(r"[a-z][a-z0-9]*(?:_[a-z0-9]+)*")
_ESCAPE = "_x"
_INT64_MAX = int(np.iinfo(np.int64).max)


def e57_field_name(name: str) -> str:
    """The E57 element name (without the ``cf:`` prefix) that stores attribute ``name``.

    A lower-case snake_case name (words of ``[a-z0-9]``, the first starting with a
    letter, joined by single ``_``: what every curveflow reader produces) is used as
    it is: ``scalar_field`` → ``cf:scalar_field``. Any other name (capitals, spaces,
    non-ASCII, a leading digit or ``_``, ``__``) is escaped as ``_x`` followed by the
    hex digits of its UTF-8 bytes (``"Scan Angle"`` → ``_x5363616e20416e676c65``): always
    a valid XML name, never equal to a verbatim one (those never start with ``_``), and
    decoded by :func:`e57_attribute_name`. Column ``j`` of an ``(n, k)`` attribute is
    the field ``<element name>__<j>`` (neither form contains ``__`` itself).
    """
    if _PLAIN_NAME.fullmatch(name):
        return name
    return _ESCAPE + name.encode("utf-8", "surrogatepass").hex()


def e57_attribute_name(element: str) -> str:
    """Inverse of :func:`e57_field_name` (a ``__<j>`` column suffix is kept as is);
    a name that is not an escape comes back unchanged."""
    base, sep, col = element.rpartition("__")
    if not sep or not col.isdigit():
        base, col = element, ""
    digits = base[len(_ESCAPE):]
    if base.startswith(_ESCAPE) and re.fullmatch(r"(?:[0-9a-f]{2})*", digits):
        with contextlib.suppress(UnicodeDecodeError):
            base = bytes.fromhex(digits).decode("utf-8", "surrogatepass")
    return f"{base}__{col}" if col else base


def _e57_prefix(imf: Any, uri: str) -> str | None:
    """The namespace prefix the file declares for ``uri``, or None."""
    for i in range(imf.extensionsCount()):
        if imf.extensionsUri(i) == uri:
            return str(imf.extensionsPrefix(i))
    return None


def _e57_attribute_table(e57: Any, h: Any, index: int, prefix: str | None
                         ) -> list[tuple[str, list[str], tuple[int, ...], np.dtype]]:
    """(name, point fields, per-point shape, dtype) of each attribute listed in the
    scan's ``cf:attributes`` table (written by :func:`write_e57`); [] without one."""
    key = f"{prefix}:{_E57_TABLE}"
    if prefix is None or not h.node.isDefined(key):
        return []
    out = []
    try:
        table = json.loads(h.node[key].value())
        for e in table["attributes"]:
            # the fields were written with our prefix; the file may declare another one
            fields = [f"{prefix}:{f[len(E57_ATTRIBUTES_PREFIX) + 1:]}"
                      if f.startswith(f"{E57_ATTRIBUTES_PREFIX}:") else str(f)
                      for f in e["fields"]]
            shape = tuple(int(k) for k in e["shape"])
            if len(fields) != int(np.prod(shape, dtype=np.int64)):
                raise ValueError(f"{e['name']!r} lists {len(fields)} fields for per-point "
                                 f"shape {shape}")
            out.append((str(e["name"]), fields, shape, np.dtype(e["dtype"])))
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{e57.path}: scan {index}: the curveflow attribute table {key} "
                         f"is damaged ({exc}); re-export the file") from exc
    return out


def _normals_3d(points: Points) -> np.ndarray | None:
    """World-space normals (n, 3) float64 of ``points``, or None when it has none.

    2D normals (n_x, n_y) of a 2D cloud with a frame map to n_x·u + n_y·v (a direction:
    no origin); without a frame they get n_z = 0, like the coordinates. ValueError for
    another shape or non-finite values (E57 would store them as garbage)."""
    if "normals" not in points.attributes:
        return None
    v = np.asarray(points.attributes["normals"], dtype=np.float64)
    if v.ndim != 2 or v.shape[1] not in (2, 3) or (v.shape[1] == 2 and points.dim != 2):
        raise ValueError(f"the 'normals' attribute must be (n, 3), or (n, 2) for 2D points "
                         f"(got shape {v.shape} for {points.dim}D points)")
    if not np.isfinite(v).all():
        bad = int((~np.isfinite(v)).any(axis=1).sum())
        raise ValueError(f"the 'normals' attribute has {bad} non-finite row(s); E57 cannot "
                         f"store them: drop those points or the attribute first")
    if v.shape[1] == 2:
        f = points.frame
        v = v[:, :1] * f.u + v[:, 1:] * f.v if f is not None else \
            np.column_stack([v, np.zeros(len(v))])
    return v


def _e57_storable(name: str, values: Any) -> tuple[np.ndarray, np.dtype]:
    """``(n, k)`` columns of attribute ``name`` in the type E57 stores them exactly in
    (int64 for booleans and integers, float32 for floats of ≤ 32 bits, else float64)
    and the attribute's own dtype; ValueError naming the attribute if E57 cannot."""
    v = np.asarray(values)
    if v.ndim not in (1, 2):
        raise ValueError(f"attribute {name!r}: E57 stores per-point values of shape (n,) or "
                         f"(n, k), got {v.shape}; reshape it or drop it before writing")
    kind, size = v.dtype.kind, v.dtype.itemsize
    if kind == "u" and size == 8 and v.size and int(v.max()) > _INT64_MAX:
        raise ValueError(f"attribute {name!r}: uint64 values above {_INT64_MAX} do not fit "
                         f"an E57 Integer (max {int(v.max())}); convert or drop it")
    if kind in "biu":
        stored = v.astype(np.longlong)  # "q" buffers: see _read_scan
    elif kind == "f" and size <= 8:
        stored = v.astype(np.float32 if size <= 4 else np.float64)
    else:
        raise ValueError(f"attribute {name!r} has dtype {v.dtype}; E57 stores booleans, "
                         f"integers and floats of up to 64 bits: convert or drop it")
    return (stored if stored.ndim == 2 else stored[:, None]), v.dtype


def _e57_fields(points: Points, local: np.ndarray
                ) -> tuple[dict[str, np.ndarray], list[dict[str, Any]]]:
    """The point fields to write, each ``(n,)`` in the type it is stored in, and the
    attribute table (see ``_E57_TABLE``).

    float32: ``cartesian{X,Y,Z}`` (scan-local), ``nor:normal{X,Y,Z}``; int64
    ``color{Red,Green,Blue}`` (0..255); ``intensity`` and every other attribute in its
    own type (:func:`_e57_storable`), the others as ``cf:<name>`` or
    ``cf:<name>__<j>`` (:func:`e57_field_name`). ValueError, before any file is
    touched, for an attribute E57 cannot store exactly."""
    data = {f"cartesian{c}": local[:, j].astype(np.float32) for j, c in enumerate("XYZ")}
    table: list[dict[str, Any]] = []
    n = len(local)
    for name in sorted(points.attributes):
        v = np.asarray(points.attributes[name])
        if name == "normals":
            nrm = _normals_3d(points)
            data.update({f"nor:normal{c}": nrm[:, j].astype(np.float32)
                         for j, c in enumerate("XYZ")})
            continue
        if name == "rgb" and v.shape == (n, 3) and v.dtype.kind in "biuf":
            c = np.round(np.clip(v.astype(np.float64), 0, 1) * 255).astype(np.longlong)
            data.update({f"color{k}": c[:, j] for j, k in
                         enumerate(("Red", "Green", "Blue"))})
            continue
        cols, dtype = _e57_storable(name, v)
        if name == "intensity" and v.ndim == 1:
            fnames = ["intensity"]  # the standard field, in the attribute's own type
        elif v.ndim == 1:
            fnames = [f"{E57_ATTRIBUTES_PREFIX}:{e57_field_name(name)}"]
        else:
            fnames = [f"{E57_ATTRIBUTES_PREFIX}:{e57_field_name(name)}__{j}"
                      for j in range(cols.shape[1])]
        data.update({f: cols[:, j] for j, f in enumerate(fnames)})
        table.append({"name": name, "dtype": dtype.str, "shape": list(v.shape[1:]),
                      "fields": fnames})
    return data, table


def _e57_bounds(name: str, v: np.ndarray) -> tuple[float, float]:
    """The [min, max] a float field declares: its finite values' range (normals at
    least [−1, 1], as E57_EXT_surface_normals specifies), or the type's whole range
    when it has no finite value. NaN and ±inf are stored as they are."""
    fin = v[np.isfinite(v)]
    if not len(fin):
        top = float(np.finfo(v.dtype).max)
        return -top, top
    lo, hi = float(fin.min()), float(fin.max())
    if name.startswith("nor:"):
        lo, hi = min(lo, -1.0), max(hi, 1.0)
    return lo, hi


def _e57_element(libe57: Any, imf: Any, name: str, v: np.ndarray) -> Any:
    """The prototype node for field ``name`` holding ``v``: IntegerNode with the data's
    [min, max] (colours [0, 255]), else FloatNode, single for float32, double else."""
    if v.dtype.kind == "i":
        lo, hi = (0, 255) if name.startswith("color") else (int(v.min()), int(v.max()))
        return libe57.IntegerNode(imf, lo, lo, hi)
    lo, hi = _e57_bounds(name, v)
    precision = libe57.E57_SINGLE if v.dtype == np.float32 else libe57.E57_DOUBLE
    return libe57.FloatNode(imf, lo, precision, lo, hi)


def _e57_write_scan(e57: Any, libe57: Any, data: dict[str, np.ndarray],
                    table: list[dict[str, Any]], off: np.ndarray) -> None:
    """Append one Data3D scan (identity rotation, translation ``off``) holding ``data``
    (fields from :func:`_e57_fields`) and, when not empty, the attribute ``table`` as
    the scan's ``cf:attributes`` string.

    Written through pye57's libE57 bindings rather than ``E57.write_scan_raw``: that
    method accepts only the fields in ``pye57.e57.SUPPORTED_POINT_FIELDS`` (cartesian,
    spherical, intensity, colours, row/column index, invalid states) and raises
    "Unsupported point field" for extension fields. Each field's node follows its
    array's type (:func:`_e57_element`); normals use the E57_EXT_surface_normals
    extension (prefix ``nor``), the other attributes curveflow's (prefix ``cf``).
    """
    imf = e57.image_file
    n = len(data["cartesianX"])
    for prefix, uri, used in (
            ("nor", E57_NORMALS_URI, any(k.startswith("nor:") for k in data)),
            (E57_ATTRIBUTES_PREFIX, E57_ATTRIBUTES_URI, bool(table))):
        if used and _e57_prefix(imf, uri) is None:
            imf.extensionsAdd(prefix, uri)  # the prefix must exist before use
    proto = libe57.StructureNode(imf)
    for name, v in data.items():
        proto.set(name, _e57_element(libe57, imf, name, v))
    scan = libe57.StructureNode(imf)
    scan.set("guid", libe57.StringNode(imf, f"{{{uuid.uuid4()}}}"))
    scan.set("name", libe57.StringNode(imf, f"Scan {len(e57.data3d)}"))
    scan.set("description", libe57.StringNode(imf, "curveflow"))
    world = np.column_stack([data[f"cartesian{c}"] for c in "XYZ"]).astype(float) + off
    box = libe57.StructureNode(imf)
    for j, c in enumerate("xyz"):
        box.set(f"{c}Minimum", libe57.FloatNode(imf, float(world[:, j].min())))
        box.set(f"{c}Maximum", libe57.FloatNode(imf, float(world[:, j].max())))
    scan.set("cartesianBounds", box)
    if "intensity" in data:
        v, lim = data["intensity"], libe57.StructureNode(imf)
        if v.dtype.kind == "i":
            lo, hi = int(v.min()), int(v.max())
            lim.set("intensityMinimum", libe57.IntegerNode(imf, lo, lo, hi))
            lim.set("intensityMaximum", libe57.IntegerNode(imf, hi, lo, hi))
        else:
            for k, b in zip(("Minimum", "Maximum"), _e57_bounds("intensity", v)):
                lim.set(f"intensity{k}", libe57.FloatNode(imf, b))
        scan.set("intensityLimits", lim)
    if "colorRed" in data:
        lim = libe57.StructureNode(imf)
        for c in ("Red", "Green", "Blue"):
            lim.set(f"color{c}Minimum", libe57.IntegerNode(imf, 0))
            lim.set(f"color{c}Maximum", libe57.IntegerNode(imf, 255))
        scan.set("colorLimits", lim)
    if table:
        scan.set(f"{E57_ATTRIBUTES_PREFIX}:{_E57_TABLE}", libe57.StringNode(
            imf, json.dumps({"version": 1, "attributes": table}, ensure_ascii=True)))
    pose, rot, tr = (libe57.StructureNode(imf) for _ in range(3))
    for k, q in zip("wxyz", (1.0, 0.0, 0.0, 0.0)):
        rot.set(k, libe57.FloatNode(imf, q))
    for k, t in zip("xyz", off):
        tr.set(k, libe57.FloatNode(imf, float(t)))
    pose.set("rotation", rot)
    pose.set("translation", tr)
    scan.set("pose", pose)
    points = libe57.CompressedVectorNode(imf, proto, libe57.VectorNode(imf, True))
    scan.set("points", points)
    e57.data3d.append(scan)
    size = min(n, _E57_CHUNK)
    arrays = {k: np.empty(size, v.dtype) for k, v in data.items()}
    bufs = libe57.VectorSourceDestBuffer()
    for k, a in arrays.items():
        bufs.append(libe57.SourceDestBuffer(imf, k, a, size, True, True))
    writer = points.writer(bufs)
    try:
        for start in range(0, n, size):
            stop = min(start + size, n)
            for k, a in arrays.items():
                a[: stop - start] = data[k][start:stop]
            writer.write(stop - start)
    finally:
        writer.close()


def write_e57(points: Points, tmp: str, offset: tuple[float, float, float] | None = None
              ) -> None:
    """One scan holding every per-point attribute of ``points``.

    Coordinates are stored float32 *relative to* ``offset`` (default the cloud's
    bounding-box centre, rounded to whole units), the offset kept in float64 as the
    scan pose's translation, so survey-grid coordinates keep sub-mm precision.

    Stored per point:

    - x, y, z (float32, scan-local, see above);
    - ``rgb`` ((n, 3) in [0, 1]) as 8-bit ``colorRed/Green/Blue``;
    - ``normals`` (world directions, float32, E57_EXT_surface_normals fields
      ``nor:normalX/Y/Z``, as CloudCompare writes them);
    - ``intensity`` ((n,)) as the standard ``intensity`` field in its own type;
    - every other attribute, exactly, in curveflow's extension (prefix ``cf``, URI
      :data:`E57_ATTRIBUTES_URI`): an ``(n,)`` attribute as the field
      ``cf:<name>``, an ``(n, k)`` one as ``cf:<name>__0`` … ``cf:<name>__<k-1>``
      (names mapped by :func:`e57_field_name`). Booleans and integers (up to
      64 bits) are E57 Integers with the data's min/max (booleans as 0/1), floats
      of ≤ 32 bits single-precision, others double-precision Floats; NaN and ±inf
      are stored as they are. The scan's ``cf:attributes`` string holds a JSON
      table of each attribute's name, NumPy dtype, per-point shape and fields, from
      which :func:`read_e57` restores them as they were.

    Other E57 readers (CloudCompare, libE57) see the ``cf`` fields as scalar fields
    or ignore them; plain ``pye57.E57.read_scan_raw`` needs
    ``ignore_unsupported_fields=True`` (it knows no extension fields). An empty cloud
    is written as a file without scans.

    Raises
    ------
    ValueError : an attribute E57 cannot store exactly (not boolean/integer/float, more
        than 2 dimensions, uint64 above the int64 range, non-finite normals), raised
        before the file is created.
    """
    pye57 = require("pye57", "writing .e57")
    from pye57 import libe57

    xyz = _as_3d(points)
    data = None
    if len(xyz):
        off = np.round((xyz.min(axis=0) + xyz.max(axis=0)) / 2) if offset is None \
            else np.asarray(offset, float)
        data, table = _e57_fields(points, xyz - off)  # checks the attributes before I/O
    with contextlib.suppress(FileNotFoundError):
        os.unlink(tmp)  # libE57 creates the file itself
    e57 = pye57.E57(tmp, mode="w")
    try:
        if data is not None:
            _e57_write_scan(e57, libe57, data, table, off)
    finally:
        e57.close()
