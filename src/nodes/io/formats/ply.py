"""PLY (Stanford polygon format): the ``vertex`` element, every per-vertex property."""

from __future__ import annotations

import os

from curveflow.graph.errors import InputError
from curveflow.nodes.io.formats.pcd import o3d_read, write_open3d
from curveflow.nodes.io.registry import PointFormat, RawCloud, ReadRequest, register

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
        raise InputError(f"{path}: not a PLY file or its header is broken (no 'ply' magic "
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
                    raise InputError(f"{path}: broken PLY header line {ln!r}")
                count = int(tok[2])
        elif tok[0] == "property" and element == "vertex":
            if len(tok) == 3 and tok[1] in _PLY_SIZES:
                size = size + _PLY_SIZES[tok[1]] if size is not None else None
            elif len(tok) == 5 and tok[1] == "list":
                size = None
            else:
                raise InputError(f"{path}: broken PLY header: bad vertex property {ln!r}")
        elif tok[0] not in ("property", "element"):
            raise InputError(f"{path}: broken PLY header: unexpected line {ln!r}")
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise InputError(f"{path}: broken PLY header: unknown format {fmt!r}")
    if count is None:
        raise InputError(f"{path}: the PLY header declares no 'element vertex'; it holds no "
                         f"point cloud")
    return count, fmt, size


def read_ply(path: str, request: ReadRequest) -> RawCloud:
    count, fmt, size = _ply_header(path)
    if fmt == "ascii" and count:
        # Open3D returns a cloud of the declared size, partly uninitialised, for a
        # truncated ASCII file: count the data lines ourselves.
        with open(path, "rb") as f:
            body = f.read()
        body = body[body.find(b"end_header") + len(b"end_header"):]
        lines = sum(1 for ln in body.splitlines() if ln.strip())
        if lines < count:
            raise InputError(f"{path}: truncated PLY: the header declares {count} points "
                             f"but only {lines} data lines follow it")
    elif fmt != "ascii" and size is not None:
        need = count * size
        with open(path, "rb") as f:
            head = f.read(1 << 16)
        body = os.path.getsize(path) - (head.find(b"end_header") + len("end_header\n"))
        if body < need:
            raise InputError(f"{path}: truncated PLY: the header declares {count} points "
                             f"({need} bytes) but only {body} bytes follow it")
    return o3d_read(path, count, "ply")


register(PointFormat(
    name="ply", extensions=(".ply",), read=read_ply, write=write_open3d,
    description="Stanford PLY, binary with double coordinates, colours, normals, scalars",
    requires={"open3d": None}, needs_3d=True))
