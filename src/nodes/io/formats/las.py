"""LAS/LAZ (ASPRS lidar) through laspy, with the lazrs backend for LAZ."""

from __future__ import annotations

import contextlib
import os
from typing import Any

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.io.common import Attrs, as_3d, colour_keys, require, scale_colours
from curveflow.nodes.io.registry import PointFormat, RawCloud, ReadRequest, register
from curveflow.nodes.types import Points

_LAS_SKIP = {"X", "Y", "Z", "red", "green", "blue"}
_LAS_CHUNK = 2_000_000


def read_las(path: str, request: ReadRequest) -> RawCloud:
    """Every point record of a LAS/LAZ file, read in chunks of 2,000,000 points (so
    ``progress(fraction)`` can follow a long read) into one preallocated record array."""
    import laspy

    with open(path, "rb") as f:
        head = f.read(227)
    if head[:4] != b"LASF":
        raise InputError(f"{path}: not a LAS/LAZ file (it does not start with the LASF "
                         f"signature); give the right extension or format=")
    if _is_laz(head):
        require("lazrs", f"reading {path} (LAZ-compressed data)", "las")
    progress = request.progress
    try:
        with laspy.open(path) as reader:
            header = reader.header
            n = header.point_count
            _check_size(path, header, n, compressed=_is_laz(head))
            buf = np.empty(n, dtype=header.point_format.dtype())
            got = 0
            for chunk in reader.chunk_iterator(_LAS_CHUNK):
                buf[got:got + len(chunk)] = chunk.array
                got += len(chunk)
                if progress is not None:
                    progress(got / max(n, 1))
    except InputError:
        raise
    except _errors(laspy) as exc:
        raise InputError(f"{path}: not a readable LAS/LAZ file ({exc}); check that it is not "
                         f"truncated") from exc
    if got != n:
        raise InputError(f"{path}: the header declares {n} points but {got} could be read: "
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


#: GeoTIFF keys of a LAS GeoKeyDirectory VLR naming an EPSG CRS: projected, geographic
_GEOKEYS = (3072, 2048)


def las_provenance(path: str, request: ReadRequest) -> dict[str, Any]:
    """The georeferencing of a LAS/LAZ header: ``offset`` (its x/y/z offsets, the
    survey-grid origin the integer coordinates are stored from; left out when all zero)
    and ``crs`` (the OGC WKT of a WKT (E)VLR, else ``EPSG:<code>`` of the GeoTIFF
    projected or geographic CRS key; left out when the file has neither)."""
    import laspy

    try:
        with laspy.open(path) as reader:
            header = reader.header
            vlrs = [*header.vlrs, *(reader.evlrs or [])]
            offsets = np.asarray(header.offsets, dtype=np.float64)
    except (laspy.errors.LaspyException, OSError, ValueError, EOFError) as exc:
        raise InputError(f"{path}: not a readable LAS/LAZ header ({exc})") from exc
    out: dict[str, Any] = {}
    if np.any(offsets != 0):
        out["offset"] = offsets.tolist()
    wkt = next((str(v.string).strip("\x00 ") for v in vlrs if hasattr(v, "string")
                and isinstance(v.string, str) and v.string.strip("\x00 ")), None)
    keys = {int(k.id): int(k.value_offset) for v in vlrs for k in getattr(v, "geo_keys", [])
            if int(k.tiff_tag_location) == 0}
    code = next((keys[k] for k in _GEOKEYS if 1024 <= keys.get(k, 0) <= 32766), None)
    if wkt:
        out["crs"] = wkt
    elif code:
        out["crs"] = f"EPSG:{code}"
    return out


def _is_laz(head: bytes) -> bool:
    """The header (its first 227 bytes) marks the points as LASzip-compressed."""
    return len(head) > 104 and head[:4] == b"LASF" and bool(head[104] & 0x80)


def _check_size(path: str, header: Any, n: int, compressed: bool) -> None:
    """An uncompressed file holds its ``n`` records: refuse a truncated one (or a header
    declaring absurdly many points) before memory is set aside for them."""
    if compressed:
        return
    need = header.offset_to_point_data + n * header.point_format.size
    have = os.path.getsize(path)
    if need > have:
        raise InputError(f"{path}: truncated LAS: the header declares {n} points "
                         f"({need} bytes with the header) but the file has {have} bytes")


def _errors(laspy: Any) -> tuple[type[BaseException], ...]:
    """What laspy and lazrs raise for a broken or truncated file."""
    out: list[type[BaseException]] = [laspy.errors.LaspyException, OSError, ValueError,
                                      EOFError, MemoryError]
    with contextlib.suppress(ImportError):
        import lazrs

        out.append(lazrs.LazrsError)
    return tuple(out)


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
    the extent does not fit int32 at that scale, an InputError says which scale would.
    """
    import laspy

    xyz = as_3d(points)
    rgb = "rgb" in points.attributes
    header = laspy.LasHeader(point_format=7 if rgb else 6, version="1.4")
    if offset is None and points.meta.get("offset"):  # the grid origin it was read with
        offset = tuple(points.meta["offset"])
    off = (np.floor(xyz.min(axis=0)) if len(xyz) else np.zeros(3)) if offset is None \
        else np.asarray(offset, float)
    span = np.max(np.abs(xyz - off)) if len(xyz) else 0.0
    if not scale > 0 or span / scale >= 2**31 - 1:
        raise InputError(f"LAS scale {scale} cannot store coordinates {span:.6g} units from "
                         f"the offset in int32; use scale ≥ {span / (2**31 - 2):.3g}")
    header.scales = np.full(3, float(scale))
    header.offsets = off
    extra = {}
    # standard fields of the format (flags a LAS 1.2 file had, …): kept as they are
    fields = set(header.point_format.dimension_names) - {"X", "Y", "Z", *_LAS_STANDARD}
    for key, v in points.attributes.items():
        v = np.asarray(v)
        if key in _LAS_STANDARD or key in fields or key == "rgb" or \
                not np.issubdtype(v.dtype, np.number):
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
    for key in fields & set(points.attributes):
        v = np.asarray(points.attributes[key])
        if v.shape == (len(xyz),) and np.issubdtype(v.dtype, np.number):
            las[key] = v.astype(np.asarray(las[key]).dtype)
    if rgb:
        c = np.round(np.clip(np.asarray(points.attributes["rgb"]), 0, 1) * 65535)
        las.red, las.green, las.blue = (c[:, j].astype(np.uint16) for j in range(3))
    for k, v in extra.items():
        las[k] = v.astype(np.float64)
    las.write(tmp)


register(PointFormat(
    name="las", extensions=(".las",), read=read_las, write=write_las,
    description="ASPRS LAS 1.4 (laspy): int32 x scale (0.1 mm) + float64 offset; "
                "standard dimensions and extra bytes",
    requires={"laspy": "las"}, exact=False, offset=True, needs_3d=True, progress=True,
    provenance=las_provenance))
register(PointFormat(
    name="laz", extensions=(".laz",), read=read_las, write=write_las,
    description="LAS compressed with LASzip (laspy + lazrs)",
    requires={"laspy": "las", "lazrs": "las"}, exact=False, offset=True, needs_3d=True,
    progress=True, provenance=las_provenance))
