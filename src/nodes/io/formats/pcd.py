"""PCD (Point Cloud Library): header checked by curveflow, bodies read with NumPy.

Why not Open3D's reader alone: it trusts the header. An ASCII row shorter than the
FIELDS line, a short body or a repeated field make it return uninitialised memory as
points. So the header is parsed and checked here (FIELDS/SIZE/TYPE/COUNT agree, names
unique, x and y present, POINTS = WIDTH·HEIGHT) and the ``ascii`` and ``binary``
bodies are read with NumPy (:mod:`curveflow.nodes.io.records`): ``np.loadtxt`` with
exactly one value per field and row, or a bounds-checked ``np.fromfile``.
``binary_compressed`` (LZF) bodies are decoded by Open3D once the header and the
declared sizes check out. Written by Open3D (binary).

Attributes: ``rgb``/``rgba`` (packed 0xAARRGGBB, as PCL and Open3D store them) →
``rgb`` in [0, 1]; ``normal_x/y/z`` → ``normals``; every other field under its
lower-case name in its own dtype, ``(n, COUNT)`` when COUNT > 1.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.io.common import Attrs, as_3d, colour_keys, scale_colours
from curveflow.nodes.io.records import ascii_records, binary_records
from curveflow.nodes.io.registry import PointFormat, RawCloud, ReadRequest, register
from curveflow.nodes.types import Points

_HEADER_MAX = 1 << 14
_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT",
         "POINTS", "DATA")
_TYPES = {("F", 4), ("F", 8), ("I", 1), ("I", 2), ("I", 4), ("I", 8), ("U", 1), ("U", 2),
          ("U", 4), ("U", 8)}


@dataclass(frozen=True)
class _Header:
    fields: list[str]
    dtype: np.dtype  # one record (little-endian, as PCL writes)
    points: int
    data: str  # ascii, binary, binary_compressed
    body: int  # byte offset of the body
    lines: int  # header lines (for line numbers of ASCII rows)


def _ints(path: str, key: str, tokens: list[str], n: int | None = None) -> list[int]:
    if not tokens or not all(t.isdigit() for t in tokens) or (n is not None and
                                                            len(tokens) != n):
        want = f"{n} whole number(s) ≥ 0" if n is not None else "whole numbers ≥ 0"
        raise InputError(f"{path}: broken PCD header: {key} must be {want}")
    return [int(t) for t in tokens]


def _header(path: str) -> _Header:
    """The checked header of ``path``; :class:`InputError` naming what is wrong."""
    with open(path, "rb") as f:
        raw = f.read(_HEADER_MAX)
    entries: dict[str, list[str]] = {}
    offset, lines = 0, 0
    for line in raw.splitlines(keepends=True):
        offset += len(line)
        lines += 1
        text = line.decode("ascii", "replace").strip()
        if not text or text.startswith("#"):
            continue
        key, *tokens = text.split()
        if key not in _KEYS:
            raise InputError(f"{path}: not a PCD file or its header is broken (line "
                             f"{lines} is not a PCD header entry); re-export it")
        entries[key] = tokens
        if key == "DATA":
            break
    if "DATA" not in entries or "FIELDS" not in entries:
        raise InputError(f"{path}: not a PCD file or its header is broken (no FIELDS/DATA "
                         f"line); re-export it")
    fields = entries["FIELDS"]
    k = len(fields)
    sizes = _ints(path, "SIZE", entries.get("SIZE", []), k)
    types = entries.get("TYPE", [])
    counts = _ints(path, "COUNT", entries["COUNT"], k) if "COUNT" in entries else [1] * k
    if len(types) != k:
        raise InputError(f"{path}: broken PCD header: TYPE must give one type per field")
    bad = [f for f, t, s in zip(fields, types, sizes) if (t, s) not in _TYPES]
    if bad or 0 in counts:
        raise InputError(f"{path}: broken PCD header: field {(bad or fields)[0]!r} has an "
                         f"unsupported TYPE/SIZE/COUNT (types F 4|8, I or U 1|2|4|8)")
    if len(set(fields)) != k:
        raise InputError(f"{path}: broken PCD header: a field is listed twice in FIELDS")
    if "x" not in fields or "y" not in fields:
        raise InputError(f"{path}: the PCD fields have no 'x' and 'y' "
                         f"(fields: {', '.join(fields)})")
    width = _ints(path, "WIDTH", entries.get("WIDTH", []), 1)[0]
    height = _ints(path, "HEIGHT", entries.get("HEIGHT", ["1"]), 1)[0]
    points = _ints(path, "POINTS", entries.get("POINTS", [str(width * height)]), 1)[0]
    if points != width * height:
        raise InputError(f"{path}: broken PCD header: POINTS {points} ≠ WIDTH × HEIGHT "
                         f"({width} × {height})")
    data = (entries["DATA"] or [""])[0]
    if data not in ("ascii", "binary", "binary_compressed"):
        raise InputError(f"{path}: broken PCD header: DATA must be ascii, binary or "
                         f"binary_compressed")
    dtype = np.dtype([(f, f"<{t.lower()}{s}", (c,)) if c > 1 else (f, f"<{t.lower()}{s}")
                      for f, t, s, c in zip(fields, types, sizes, counts)])
    return _Header(fields, dtype, points, data, offset, lines)


def _read_compressed(path: str, h: _Header) -> np.ndarray:
    import open3d as o3d

    with open(path, "rb") as f:
        f.seek(h.body)
        sizes = np.frombuffer(f.read(8), "<u4")
    have = os.path.getsize(path) - h.body - 8
    if len(sizes) < 2 or sizes[1] != h.points * h.dtype.itemsize or sizes[0] > have:
        raise InputError(f"{path}: truncated or damaged compressed PCD: the sizes in the "
                         f"body do not match the {h.points} points the header declares")
    pc = o3d.t.io.read_point_cloud(path)
    n = len(pc.point.positions) if "positions" in pc.point else 0
    if n != h.points:
        raise InputError(f"{path}: damaged compressed PCD: {n} of the {h.points} points "
                         f"declared could be decoded; re-export it")
    out = np.empty(h.points, h.dtype)
    pos = pc.point.positions.numpy()
    for j, c in enumerate("xyz"):
        if c in h.fields:
            out[c] = pos[:, j]
    if "normal_x" in h.fields and "normals" in pc.point:
        for j, c in enumerate(("normal_x", "normal_y", "normal_z")):
            out[c] = pc.point.normals.numpy()[:, j]
    if "colors" in pc.point:
        c = pc.point.colors.numpy().astype(np.uint32)
        packed = (c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2]
        name = "rgb" if "rgb" in h.fields else "rgba"
        out[name] = packed.view(out.dtype[name]) if out.dtype[name].kind == "f" else packed
    for name in h.fields:
        if name in pc.point and name not in ("positions", "normals", "colors"):
            out[name] = pc.point[name].numpy().reshape(out[name].shape)
    return out


def read_pcd(path: str, request: ReadRequest) -> RawCloud:
    """The points of a PCD file; see the module docstring."""
    h = _header(path)
    if h.data == "ascii":
        rec = ascii_records(path, h.lines, h.dtype, h.points, "PCD", "points")
    elif h.data == "binary":
        rec = binary_records(path, h.body, h.dtype, h.points, "PCD", "points")
    else:
        rec = _read_compressed(path, h)
    coords = ["x", "y", "z"] if "z" in h.fields else ["x", "y"]
    xyz = np.column_stack([np.asarray(rec[c], np.float64) for c in coords])
    attrs: Attrs = {}
    used = set(coords)
    packed = next((f for f in ("rgb", "rgba") if f in h.fields), None)
    if packed is not None and h.dtype[packed].itemsize == 4 and not h.dtype[packed].shape:
        v = np.ascontiguousarray(rec[packed]).view(np.uint32)
        attrs["rgb"] = scale_colours(np.column_stack(
            [(v >> 16) & 255, (v >> 8) & 255, v & 255]).astype(np.uint8))
        used.add(packed)
    for key, idx in colour_keys(h.fields).items():
        if key not in attrs:
            block = np.column_stack([rec[h.fields[i]] for i in idx])
            attrs[key] = scale_colours(block) if key == "rgb" else block.astype(np.float64)
            used.update(h.fields[i] for i in idx)
    for name in h.fields:
        if name not in used:
            if name.lower() in attrs:
                raise InputError(f"{path}: the PCD fields {name!r} and another one both map "
                                 f"to the attribute {name.lower()!r}; rename one")
            attrs[name.lower()] = np.array(rec[name])
    return xyz, attrs


_EMPTY_PCD = ("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\n"
              "SIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 0\nHEIGHT 1\n"
              "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 0\nDATA ascii\n")


def write_pcd(points: Points, tmp: str) -> None:
    """Binary PCD through Open3D: double coordinates, colours, normals, scalar fields."""
    import open3d as o3d

    if len(points) == 0:  # Open3D refuses to write an empty cloud
        with open(tmp, "w", encoding="ascii") as f:
            f.write(_EMPTY_PCD)
        return
    pc = o3d.t.geometry.PointCloud()
    pc.point.positions = o3d.core.Tensor(np.ascontiguousarray(as_3d(points)))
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
        raise InputError(f"{tmp}: Open3D could not write the file")


register(PointFormat(
    name="pcd", extensions=(".pcd",), read=read_pcd, write=write_pcd,
    description="Point Cloud Library PCD: binary (Open3D), double coordinates, colours, "
                "normals and scalar fields",
    requires={"open3d": None}, needs_3d=True))
