"""PCD (Point Cloud Library) through Open3D's tensor API, which keeps every per-point
field: ``colors`` → ``rgb``, ``normals``, the others under their lower-case names."""

from __future__ import annotations

import re

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.io.common import Attrs, as_3d, scale_colours
from curveflow.nodes.io.registry import PointFormat, RawCloud, ReadRequest, register
from curveflow.nodes.types import Points


def _pcd_header(path: str) -> int:
    """Point count from a PCD header; ValueError if it is broken."""
    with open(path, "rb") as f:
        raw = f.read(1 << 14)
    text = raw.decode("ascii", "replace")
    m = re.search(r"^POINTS\s+(\d+)", text, re.M)
    if not m or not re.search(r"^DATA\s+(ascii|binary|binary_compressed)", text, re.M):
        raise InputError(f"{path}: not a PCD file or its header is broken (no POINTS/DATA "
                         f"line); re-export it")
    return int(m.group(1))


def o3d_read(path: str, expected: int, kind: str) -> tuple[np.ndarray, Attrs]:
    import open3d as o3d

    pc = o3d.t.io.read_point_cloud(path)
    if "positions" not in pc.point:
        n = 0
    else:
        n = len(pc.point.positions)
    if n != expected:
        raise InputError(f"{path}: the header declares {expected} points but {n} could be "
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


def read_pcd(path: str, request: ReadRequest) -> RawCloud:
    return o3d_read(path, _pcd_header(path), "pcd")


_EMPTY_PLY = ("ply\nformat ascii 1.0\ncomment curveflow\nelement vertex 0\n"
              "property double x\nproperty double y\nproperty double z\nend_header\n")
_EMPTY_PCD = ("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\n"
              "SIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 0\nHEIGHT 1\n"
              "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 0\nDATA ascii\n")


def write_open3d(points: Points, tmp: str) -> None:
    """PLY (binary, double coordinates) or PCD (binary) with colours, normals, scalars."""
    import open3d as o3d

    if len(points) == 0:  # Open3D refuses to write an empty cloud
        with open(tmp, "w", encoding="ascii") as f:
            f.write(_EMPTY_PCD if tmp.lower().endswith(".pcd") else _EMPTY_PLY)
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
    name="pcd", extensions=(".pcd",), read=read_pcd, write=write_open3d,
    description="Point Cloud Library PCD (Open3D), with colours, normals and scalar fields",
    requires={"open3d": None}, needs_3d=True))
