"""E57 (ASTM E2807) through pye57's libE57 bindings: reading, and the attribute names of
curveflow's E57 extension (writing: :mod:`.e57_write`)."""

from __future__ import annotations

import contextlib
import json
import re
from collections.abc import Callable
from typing import Any

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.io.common import Attrs
from curveflow.nodes.io.registry import PointFormat, RawCloud, ReadRequest, register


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
    if n < 0:
        raise InputError(f"{e57.path}: scan {index} declares {n} points (its recordCount "
                         f"must be ≥ 0): the file is damaged; re-export it")
    kinds = _prototype_kinds(libe57, h)
    m = max(1, min(n, _E57_CHUNK))
    data: dict[str, np.ndarray] = {}
    block: dict[str, np.ndarray] = {}
    bufs = libe57.VectorSourceDestBuffer()
    for f, is_int in kinds.items():
        # np.longlong, not np.int64: pye57 maps the buffer format "l" (np.int64 on
        # Linux) to int32 and would read garbage; "q" is its int64.
        dtype = np.longlong if is_int else np.float64
        try:
            data[f] = np.empty(n, dtype)
        except (MemoryError, ValueError) as exc:
            raise InputError(f"{e57.path}: scan {index} declares {n} points, more than "
                             f"fit in memory: the file is damaged or too large") from exc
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
            raise InputError(f"{e57.path}: scan {index} declares {n} points but {done} "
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
        raise InputError(f"{e57.path}: scan {index} has no cartesian or spherical "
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


def _reason(exc: Exception) -> str:
    """The first line of a libE57 error (the rest is its debug report)."""
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0]


def read_e57(path: str, request: ReadRequest) -> RawCloud:
    """All scans merged (or only ``scan``), each with its pose applied; ``progress``
    gets the share of the points read after each block of 2,000,000 points. Attributes written by
    :func:`write_e57` come back with their names, shapes and dtypes; other fields as
    snake_case names (``nor:normalX`` … → ``normals``), Integer fields as int64."""
    import pye57
    from pye57 import libe57

    scan, progress = request.scan, request.progress

    with open(path, "rb") as f:
        if f.read(8) != b"ASTM-E57":
            raise InputError(f"{path}: not an E57 file (it does not start with the "
                             f"ASTM-E57 signature); give the right extension or format=")
    try:
        e57 = pye57.E57(path)
    except libe57.E57Exception as exc:
        raise InputError(f"{path}: not a readable E57 file ({_reason(exc)}); check that it "
                         f"is not truncated") from exc
    try:
        count = e57.scan_count
        if scan is not None and not 0 <= scan < count:
            raise InputError(f"{path}: scan={scan} does not exist; the file has {count} "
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
    except libe57.E57Exception as exc:
        raise InputError(f"{path}: cannot read the E57 point data ({_reason(exc)})") from exc
    finally:
        e57.close()
    if not parts:
        return np.empty((0, 3)), {}
    xyz = np.vstack([p[0] for p in parts])
    common = set.intersection(*(set(p[1]) for p in parts))
    attrs = {k: np.concatenate([p[1][k] for p in parts]) for k in sorted(common)}
    return xyz, attrs


def e57_provenance(path: str, request: ReadRequest) -> dict[str, Any]:
    """The georeferencing of an E57 file: ``crs`` (the root's ``coordinateMetadata``,
    the standard's WKT / EPSG text of the coordinate system, when set) and, with a
    CRS, ``offset`` (the pose translation of the scans read, which places them in that
    system; their mean rounded to whole units when they differ, one grid origin near
    all of them; left out when zero). Without a CRS a pose is a scanner station in
    local coordinates, not a grid origin, and no offset is reported."""
    import pye57
    from pye57 import libe57

    try:
        e57 = pye57.E57(path)
    except Exception as exc:  # libE57 raises its own exception types
        raise InputError(f"{path}: not a readable E57 file ({exc})") from exc
    try:
        root = e57.root
        crs = libe57.StringNode(root.get("coordinateMetadata")).value().strip() \
            if root.isDefined("coordinateMetadata") else ""
        chosen = range(e57.scan_count) if request.scan is None else [request.scan]
        moves = [np.asarray(h.translation, dtype=np.float64) for h in
                 (e57.get_header(i) for i in chosen) if h.has_pose()]
    finally:
        e57.close()
    out: dict[str, Any] = {}
    if crs and moves:
        same = all(np.array_equal(m, moves[0]) for m in moves)
        offset = moves[0] if same else np.round(np.mean(moves, axis=0))
        if np.any(offset != 0):
            out["offset"] = offset.tolist()
    if crs:
        out["crs"] = crs
    return out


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
                raise InputError(f"{e['name']!r} lists {len(fields)} fields for per-point "
                                 f"shape {shape}")
            dtype = np.dtype(e["dtype"])
            if dtype.kind not in "biuf":
                raise InputError(f"{e['name']!r} has dtype {dtype.str!r}; curveflow writes "
                                 f"booleans, integers and real floats only")
            out.append((str(e["name"]), fields, shape, dtype))
    except (ValueError, KeyError, TypeError) as exc:
        raise InputError(f"{e57.path}: scan {index}: the curveflow attribute table {key} "
                         f"is damaged ({exc}); re-export the file") from exc
    return out


def _write_e57(points: Any, tmp: str, **options: Any) -> None:
    from curveflow.nodes.io.formats.e57_write import write_e57

    write_e57(points, tmp, **options)


register(PointFormat(
    name="e57", extensions=(".e57",), read=read_e57, write=_write_e57,
    description="ASTM E57 (pye57): all scans merged with their poses, or one; float32 "
                "relative to a float64 pose offset; every attribute kept",
    requires={"pye57": "e57"}, exact=False, offset=True, needs_3d=True,
    provenance=e57_provenance,
    read_options=frozenset({"scan"}), progress=True))
