"""Writing E57: one scan with every per-point attribute (see :func:`write_e57`)."""

from __future__ import annotations

import contextlib
import json
import os
import uuid
from typing import Any

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.io.common import as_3d
from curveflow.nodes.io.formats import e57 as _e57
from curveflow.nodes.io.formats.e57 import (
    _E57_TABLE,
    _INT64_MAX,
    E57_ATTRIBUTES_PREFIX,
    E57_ATTRIBUTES_URI,
    E57_NORMALS_URI,
    _e57_prefix,
    e57_field_name,
)
from curveflow.nodes.types import Points


def _normals_3d(points: Points) -> np.ndarray | None:
    """World-space normals (n, 3) float64 of ``points``, or None when it has none.

    2D normals (n_x, n_y) of a 2D cloud with a frame map to n_x·u + n_y·v (a direction:
    no origin); without a frame they get n_z = 0, like the coordinates. InputError for
    another shape or non-finite values (E57 would store them as garbage)."""
    if "normals" not in points.attributes:
        return None
    v = np.asarray(points.attributes["normals"], dtype=np.float64)
    if v.ndim != 2 or v.shape[1] not in (2, 3) or (v.shape[1] == 2 and points.dim != 2):
        raise InputError(f"the 'normals' attribute must be (n, 3), or (n, 2) for 2D points "
                         f"(got shape {v.shape} for {points.dim}D points)")
    if not np.isfinite(v).all():
        bad = int((~np.isfinite(v)).any(axis=1).sum())
        raise InputError(f"the 'normals' attribute has {bad} non-finite row(s); E57 cannot "
                         f"store them: drop those points or the attribute first")
    if v.shape[1] == 2:
        f = points.frame
        v = v[:, :1] * f.u + v[:, 1:] * f.v if f is not None else \
            np.column_stack([v, np.zeros(len(v))])
    return v


def _e57_storable(name: str, values: Any) -> tuple[np.ndarray, np.dtype]:
    """``(n, k)`` columns of attribute ``name`` in the type E57 stores them exactly in
    (int64 for booleans and integers, float32 for floats of ≤ 32 bits, else float64)
    and the attribute's own dtype; InputError naming the attribute if E57 cannot."""
    v = np.asarray(values)
    if v.ndim not in (1, 2):
        raise InputError(f"attribute {name!r}: E57 stores per-point values of shape (n,) or "
                         f"(n, k), got {v.shape}; reshape it or drop it before writing")
    kind, size = v.dtype.kind, v.dtype.itemsize
    if kind == "u" and size == 8 and v.size and int(v.max()) > _INT64_MAX:
        raise InputError(f"attribute {name!r}: uint64 values above {_INT64_MAX} do not fit "
                         f"an E57 Integer (max {int(v.max())}); convert or drop it")
    if kind in "biu":
        stored = v.astype(np.longlong)  # "q" buffers: see _read_scan
    elif kind == "f" and size <= 8:
        stored = v.astype(np.float32 if size <= 4 else np.float64)
    else:
        raise InputError(f"attribute {name!r} has dtype {v.dtype}; E57 stores booleans, "
                         f"integers and floats of up to 64 bits: convert or drop it")
    return (stored if stored.ndim == 2 else stored[:, None]), v.dtype


def _e57_fields(points: Points, local: np.ndarray
                ) -> tuple[dict[str, np.ndarray], list[dict[str, Any]]]:
    """The point fields to write, each ``(n,)`` in the type it is stored in, and the
    attribute table (see ``_E57_TABLE``).

    float32: ``cartesian{X,Y,Z}`` (scan-local), ``nor:normal{X,Y,Z}``; int64
    ``color{Red,Green,Blue}`` (0..255); ``intensity`` and every other attribute in its
    own type (:func:`_e57_storable`), the others as ``cf:<name>`` or
    ``cf:<name>__<j>`` (:func:`e57_field_name`). InputError, before any file is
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
    size = min(n, _e57._E57_CHUNK)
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


def _writer(pye57: Any, libe57: Any, path: str, crs: str) -> Any:
    """A pye57 writer whose root header carries ``coordinateMetadata`` = ``crs`` (the
    E57 standard's coordinate-system text; pye57 writes it empty, and libE57 cannot
    set a field twice, so the header is written here)."""

    class _Writer(pye57.E57):
        def write_default_header(self) -> None:
            imf, root = self.image_file, self.root
            imf.extensionsAdd("", libe57.E57_V1_0_URI)
            for name, node in (
                    ("formatName", libe57.StringNode(imf, "ASTM E57 3D Imaging Data File")),
                    ("guid", libe57.StringNode(imf, f"{{{uuid.uuid4()}}}")),
                    ("versionMajor", libe57.IntegerNode(imf, libe57.E57_FORMAT_MAJOR)),
                    ("versionMinor", libe57.IntegerNode(imf, libe57.E57_FORMAT_MINOR)),
                    ("e57LibraryVersion", libe57.StringNode(imf, libe57.E57_LIBRARY_ID)),
                    ("coordinateMetadata", libe57.StringNode(imf, crs))):
                root.set(name, node)
            created = libe57.StructureNode(imf)
            created.set("dateTimeValue", libe57.FloatNode(imf, 0.0))
            created.set("isAtomicClockReferenced", libe57.IntegerNode(imf, 0))
            root.set("creationDateTime", created)
            root.set("data3D", libe57.VectorNode(imf, True))
            root.set("images2D", libe57.VectorNode(imf, True))

    return _Writer(path, mode="w")


def write_e57(points: Points, tmp: str, offset: tuple[float, float, float] | None = None
              ) -> None:
    """One scan holding every per-point attribute of ``points``.

    Coordinates are stored float32 *relative to* ``offset`` (default the ``offset`` of
    ``points.meta``, else the cloud's bounding-box centre, rounded to whole units), the
    offset kept in float64 as the scan pose's translation, so survey-grid coordinates
    keep sub-mm precision. ``points.meta["crs"]`` goes into the root's
    ``coordinateMetadata``.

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
    InputError : an attribute E57 cannot store exactly (not boolean/integer/float, more
        than 2 dimensions, uint64 above the int64 range, non-finite normals), raised
        before the file is created.
    """
    import pye57
    from pye57 import libe57

    xyz = as_3d(points)
    data = None
    if offset is None and points.meta.get("offset"):  # the grid origin it was read with
        offset = tuple(points.meta["offset"])
    if len(xyz):
        off = np.round((xyz.min(axis=0) + xyz.max(axis=0)) / 2) if offset is None \
            else np.asarray(offset, float)
        data, table = _e57_fields(points, xyz - off)  # checks the attributes before I/O
    with contextlib.suppress(FileNotFoundError):
        os.unlink(tmp)  # libE57 creates the file itself
    e57 = _writer(pye57, libe57, tmp, str(points.meta.get("crs") or ""))
    try:
        if data is not None:
            _e57_write_scan(e57, libe57, data, table, off)
    finally:
        e57.close()
