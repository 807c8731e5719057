"""PLY (Stanford polygon format) through plyfile: the ``vertex`` element, every property.

Why plyfile and not Open3D: Open3D's PLY reader trusts the header. A header whose
properties do not match the body (only ``y z``, ``x w y z`` over 3-value rows,
``x x y z``) makes it return uninitialised memory (x = −5.6e21) and ``float x, float y,
double x`` crashes the process (SIGSEGV). plyfile parses the header strictly (unknown
types, repeated names, misplaced lines are errors) and reads the body with NumPy, so a
mismatch is an error and never garbage.

How: plyfile parses the header (given with every element count set to 0, so it reads
no body), then the vertex rows are read with NumPy (:mod:`curveflow.nodes.io.records`):
a bounds-checked ``np.fromfile`` of the binary records, or ``np.loadtxt`` of the ASCII
lines with exactly one value per property. plyfile's own body reader is used only when
rows with variable-length lists come before the vertices or sit among them (rare: its
pure-Python ASCII reader took 22.5 s for 1M points where Open3D took 2.2 s). Measured
on 1M points with colours and normals: binary 0.32 s (Open3D 0.46 s), ASCII 2.8 s
(Open3D 1.2 s). Elements after the vertices (mesh faces) are not read at all.

Attributes: ``red green blue`` (or ``r g b``) → ``rgb`` in [0, 1], ``nx ny nz`` →
``normals``, every other vertex property under its lower-case name in its own dtype.
Written binary little-endian: double x, y, z and normals, uchar colours, scalars in
their own type (64-bit integers as 32-bit when they fit, else double when exact).
"""

from __future__ import annotations

import io
import re
from typing import Any

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.io.common import Attrs, as_3d, colour_keys, scale_colours
from curveflow.nodes.io.records import ascii_records, binary_records
from curveflow.nodes.io.registry import PointFormat, RawCloud, ReadRequest, register
from curveflow.nodes.types import Points

_HEADER_MAX = 1 << 16  # bytes searched for end_header
_ELEMENT = re.compile(rb"^(element[ \t]+\S+[ \t]+)(\S+)", re.M)
_END = re.compile(rb"^end_header[ \t]*\r?\n", re.M)


def _header(path: str) -> tuple[Any, list[int], int, int]:
    """(plyfile ``PlyData`` of the header with empty elements, the declared element
    counts, the byte offset of the body, the number of header lines);
    :class:`InputError` for a broken header."""
    import plyfile

    with open(path, "rb") as f:
        raw = f.read(_HEADER_MAX)
    end = _END.search(raw)
    if not re.match(rb"ply[ \t]*\r?\n", raw) or end is None:
        raise InputError(f"{path}: not a PLY file or its header is broken (no 'ply' magic "
                         f"line or no 'end_header' line in the first "
                         f"{_HEADER_MAX // 1024} KiB); re-export it from the scanning tool")
    head = raw[:end.end()]
    counts: list[int] = []

    def zero(m: re.Match[bytes]) -> bytes:
        if not m.group(2).isdigit():
            line = head.count(b"\n", 0, m.start()) + 1
            raise InputError(f"{path}: broken PLY header: line {line}: the element count "
                             f"must be a whole number ≥ 0")
        counts.append(int(m.group(2)))
        return m.group(1) + b"0"

    try:
        data = plyfile.PlyData.read(io.BytesIO(_ELEMENT.sub(zero, head)))
    except (plyfile.PlyParseError, ValueError) as exc:
        raise InputError(f"{path}: broken PLY header: {exc}") from exc
    if len(counts) != len(data.elements):
        raise InputError(f"{path}: broken PLY header: an 'element' line is malformed")
    return data, counts, end.end(), head.count(b"\n")


def _has_lists(element: Any) -> bool:
    import plyfile

    return any(isinstance(p, plyfile.PlyListProperty) for p in element.properties)


def _vertex_index(path: str, data: Any) -> int:
    names = [e.name for e in data.elements]
    if "vertex" not in names:
        raise InputError(f"{path}: the PLY header declares no 'vertex' element "
                         f"(elements: {', '.join(names) or 'none'}); it holds no points")
    return names.index("vertex")


def _vertices(path: str) -> np.ndarray:
    """The vertex element of ``path`` as a structured array (one field per property)."""
    import plyfile

    data, counts, body, lines = _header(path)
    k = _vertex_index(path, data)
    if _has_lists(data.elements[k]) or any(_has_lists(e) for e in data.elements[:k]):
        try:  # rows of variable length: plyfile's own reader
            return np.asarray(plyfile.PlyData.read(path)["vertex"].data)
        except (plyfile.PlyParseError, ValueError, EOFError) as exc:
            raise InputError(f"{path}: cannot read the PLY vertices ({exc})") from exc
    if data.text:  # one line per row of each element before the vertices
        return ascii_records(path, lines + sum(counts[:k]), data.elements[k].dtype(),
                             counts[k], "PLY", "vertices")
    dtypes = [e.dtype(data.byte_order) for e in data.elements]
    offset = body + sum(c * d.itemsize for c, d in zip(counts[:k], dtypes[:k]))
    return binary_records(path, offset, dtypes[k], counts[k], "PLY", "vertices")

def read_ply(path: str, request: ReadRequest) -> RawCloud:
    """The vertices of a PLY file; see the module docstring."""
    v = _vertices(path)
    names = list(v.dtype.names or ())
    missing = [c for c in ("x", "y") if c not in names]
    if missing:
        raise InputError(f"{path}: the PLY vertices have no {' or '.join(map(repr, missing))} "
                         f"property (they have: {', '.join(names) or 'none'})")
    coords = ["x", "y", "z"] if "z" in names else ["x", "y"]
    xyz = np.column_stack([np.asarray(v[c], np.float64) for c in coords])
    attrs: Attrs = {}
    used = set(coords)
    for key, idx in colour_keys(names).items():
        block = np.column_stack([v[names[i]] for i in idx])
        attrs[key] = scale_colours(block) if key == "rgb" else block.astype(np.float64)
        used.update(names[i] for i in idx)
    for name in names:
        key = name.lower()
        if name in used:
            continue
        if key in attrs:
            raise InputError(f"{path}: the PLY properties {name!r} and another one both map "
                             f"to the attribute {key!r}; rename one")
        attrs[key] = np.array(v[name])
        if attrs[key].dtype.kind == "O":  # a list property: one list per vertex
            raise InputError(f"{path}: the vertex property {name!r} is a list; curveflow "
                             f"reads one value per vertex and property")
    return xyz, attrs


def _ply_type(key: str, v: np.ndarray) -> np.dtype | None:
    """The PLY type that stores ``v`` exactly (PLY has no 64-bit integers), or None for
    a non-numeric attribute (not written, as in the text formats)."""
    kind, size = v.dtype.kind, v.dtype.itemsize
    if kind == "b":
        return np.dtype(np.uint8)
    if kind in "iu":
        if size <= 4:
            return v.dtype.newbyteorder("<")
        for t in ((np.int32, np.uint32) if kind == "i" else (np.uint32,)):
            info = np.iinfo(t)
            if not v.size or (v.min() >= info.min and v.max() <= info.max):
                return np.dtype(t)
        if not v.size or np.abs(v.astype(np.float64)).max() <= 2.0 ** 53:
            return np.dtype(np.float64)
        raise InputError(f"attribute {key!r}: 64-bit integers beyond ±2**53 do not fit a PLY "
                         f"property; write .e57 (exact int64) or convert it")
    if kind == "f":
        return np.dtype(np.float32 if size <= 4 else np.float64)
    return None


def write_ply(points: Points, tmp: str) -> None:
    """Binary little-endian PLY with every numeric per-point attribute."""
    import plyfile

    xyz = as_3d(points)
    n = len(xyz)
    cols: dict[str, np.ndarray] = {c: xyz[:, j] for j, c in enumerate("xyz")}
    for key in sorted(points.attributes):
        v = np.asarray(points.attributes[key])
        if key == "rgb" and v.shape == (n, 3):
            c = np.round(np.clip(v.astype(np.float64), 0, 1) * 255).astype(np.uint8)
            cols.update({k: c[:, j] for j, k in enumerate(("red", "green", "blue"))})
            continue
        if key == "normals" and v.shape == (n, 3):
            cols.update({k: v[:, j].astype(np.float64) for j, k in enumerate(("nx", "ny", "nz"))})
            continue
        t = _ply_type(key, v) if v.ndim in (1, 2) else None
        if t is None:
            continue
        name = re.sub(r"[^\w.-]", "_", key)
        if v.ndim == 1:
            cols[name] = v.astype(t)
        else:
            cols.update({f"{name}_{j}": v[:, j].astype(t) for j in range(v.shape[1])})
    record = np.empty(n, dtype=[(k, c.dtype.newbyteorder("<")) for k, c in cols.items()])
    for k, c in cols.items():
        record[k] = c
    plyfile.PlyData([plyfile.PlyElement.describe(record, "vertex")], text=False,
                    byte_order="<", comments=["curveflow"]).write(tmp)


register(PointFormat(
    name="ply", extensions=(".ply",), read=read_ply, write=write_ply,
    description="Stanford PLY (plyfile): binary, double coordinates, colours, normals and "
                "every numeric attribute",
    requires={"plyfile": None}, needs_3d=True))
