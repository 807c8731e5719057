"""Reading and writing point clouds: text (xyz, txt, csv, pts), NumPy, PLY/PCD, LAS/LAZ, E57.

Conventions shared by every format
----------------------------------
- Coordinates come back as ``(n, d) float64``, ``d`` ∈ {2, 3}, in the file's units.
- Attributes found in the file come along as :attr:`Points.attributes`:
  ``rgb`` ``(n, 3) float64`` in [0, 1] (8- and 16-bit colours are scaled), ``normals``
  ``(n, 3) float64``, ``intensity`` ``(n,)`` and any other per-point field under its own
  (lower-case) name (e.g. ``classification``, ``return_number``).
- An empty file (zero points) gives an empty cloud of shape ``(0, 3)``; it is valid
  output of a reader. A broken, truncated or unreadable file is a ``ValueError`` that
  names the file and what to change.
- Optional libraries (laspy, pye57) are imported only when their format is used; a
  missing one raises ``ImportError`` with the ``pip install "curveflow[extra]"`` line.

Writers go through :func:`curveflow.nodes.io.atomic.atomic_output`: the target is
replaced in one rename, never left half-written.
"""

from __future__ import annotations

import os
import re
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from curveflow.nodes.io import binary
from curveflow.nodes.io.atomic import atomic_output
from curveflow.nodes.io.common import Progress, require
from curveflow.nodes.io.common import colour_keys as _colour_keys
from curveflow.nodes.io.common import scale_colours as _scale_colours
from curveflow.nodes.types import Points

__all__ = [
    "READ_FORMATS",
    "WRITE_FORMATS",
    "detect_format",
    "read_points",
    "require",
    "write_points",
]

ColumnSpec = int | str | Sequence[int | str]
_TEXT_BLOCK = 1_000_000  # rows per np.loadtxt call

#: file extension → format name (``format`` param values are these names).
_EXTENSIONS = {
    ".xyz": "xyz", ".xyzn": "xyzn", ".xyzrgb": "xyzrgb", ".pts": "pts", ".txt": "txt",
    ".csv": "csv", ".asc": "txt", ".npy": "npy", ".ply": "ply", ".pcd": "pcd",
    ".las": "las", ".laz": "laz", ".e57": "e57",
}
READ_FORMATS = ("xyz", "xyzn", "xyzrgb", "pts", "txt", "csv", "npy", "ply", "pcd",
                "las", "laz", "e57")
WRITE_FORMATS = READ_FORMATS

def detect_format(path: str, fmt: str | None = None) -> str:
    """The format name of ``path``: ``fmt`` when given, else from the file extension."""
    if fmt:
        f = fmt.lower().lstrip(".")
        if f not in READ_FORMATS:
            raise ValueError(f"{path}: unknown point format {fmt!r}; use one of "
                             f"{', '.join(READ_FORMATS)}")
        return f
    ext = os.path.splitext(path)[1].lower()
    if ext not in _EXTENSIONS:
        raise ValueError(
            f"{path}: cannot tell the point format from the extension {ext or '(none)'!r}; "
            f"rename the file to one of {', '.join(sorted(_EXTENSIONS))} or pass "
            f"format= (one of {', '.join(READ_FORMATS)})")
    return _EXTENSIONS[ext]


# ---------------------------------------------------------------------------------------
# shared helpers
# ---------------------------------------------------------------------------------------

def _make_points(path: str, xyz: np.ndarray, attrs: Mapping[str, np.ndarray], dim: str | int,
                 ordered: bool) -> Points:
    """Apply ``dim`` (auto/2/3) and build the Points, with errors naming the file."""
    xyz = np.asarray(xyz, dtype=np.float64)
    if xyz.ndim != 2 or xyz.shape[1] not in (2, 3):
        raise ValueError(f"{path}: expected 2 or 3 coordinate columns, got shape {xyz.shape}")
    if str(dim) == "2":
        xyz = xyz[:, :2]
    elif str(dim) == "3" and xyz.shape[1] == 2:
        raise ValueError(f"{path}: dim=3 was asked for but the file has only x and y "
                         f"coordinates; use dim='auto' or 2, or map a 'z' column")
    if len(xyz) and not np.isfinite(xyz).all():
        rows = np.flatnonzero(~np.isfinite(xyz).all(axis=1))
        raise ValueError(f"{path}: {len(rows)} point(s) have NaN or infinite coordinates "
                         f"(first at point {int(rows[0])}); clean the file first")
    return Points(xyz, ordered=ordered, attributes=dict(attrs))


# ---------------------------------------------------------------------------------------
# text: xyz, xyzn, xyzrgb, pts, txt, csv
# ---------------------------------------------------------------------------------------

_FLOAT_RE = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$|^[+-]?(nan|inf)$", re.I)
_COMMENTS = ("#", "//", "%")

#: default meaning of the columns of header-less files, per format.
_DEFAULT_COLUMNS: dict[str, dict[int, list[str]]] = {
    # number of columns → names (extra columns beyond the known ones are ignored)
    "xyzn": {6: ["x", "y", "z", "nx", "ny", "nz"]},
    "xyzrgb": {6: ["x", "y", "z", "r", "g", "b"]},
    "pts": {4: ["x", "y", "z", "intensity"], 6: ["x", "y", "z", "r", "g", "b"],
            7: ["x", "y", "z", "intensity", "r", "g", "b"]},
}


def _split(line: str, delimiter: str | None) -> list[str]:
    return [t.strip() for t in (line.split(delimiter) if delimiter else line.split())]


def _sniff_delimiter(line: str) -> str | None:
    for d in (",", ";", "\t"):
        if d in line:
            return d
    return None


def _is_comment(line: str) -> bool:
    s = line.strip()
    return not s or (s.startswith(_COMMENTS) and not _looks_like_header(s))


def _looks_like_header(s: str) -> bool:
    # CloudCompare writes "//X,Y,Z,R,G,B": a comment marker followed by column names.
    return s.startswith("//") and bool(re.match(r"^//\s*[A-Za-z_]", s))


def _scan_text(path: str, fmt: str, delimiter: str | None, skip_rows: int
               ) -> tuple[int, list[str] | None, str | None, int]:
    """Find the first data line: (its line index, header names or None, delimiter, ncols)."""
    header: list[str] | None = None
    try:
        with open(path, encoding="utf-8", errors="strict") as f:
            for i, line in enumerate(f):
                if i < skip_rows or _is_comment(line):
                    continue
                s = line.strip()
                if s.startswith("//"):
                    s = s[2:]
                delim = delimiter if delimiter is not None else (
                    "," if fmt == "csv" else _sniff_delimiter(s))
                tokens = _split(s, delim)
                numeric = [bool(_FLOAT_RE.match(t)) for t in tokens]
                if fmt == "pts" and header is None and len(tokens) == 1 and numeric[0]:
                    continue  # the point count line of a .pts file
                if not all(numeric):
                    if header is not None:
                        raise ValueError(
                            f"{path}: line {i + 1} is not numeric ({s[:60]!r}); "
                            f"use skip_rows= to skip leading lines")
                    header = [t.strip().strip('"').strip("'") for t in tokens]
                    continue
                return i, header, delim, len(tokens)
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a text file ({exc.reason}); give the right "
                         f"extension or format= for a binary point file") from exc
    except OSError as exc:
        raise ValueError(f"{path}: cannot read the file ({exc.strerror})") from exc
    return -1, header, delimiter if delimiter is not None else ("," if fmt == "csv" else None), \
        len(header or [])


def _resolve_column(path: str, spec: int | str, header: list[str] | None, ncols: int,
                    key: str) -> int:
    if isinstance(spec, bool) or not isinstance(spec, int | str):
        raise ValueError(f"{path}: columns[{key!r}] must be a column number or header "
                         f"name (got {spec!r})")
    if isinstance(spec, str):
        if header is None:
            raise ValueError(f"{path}: columns[{key!r}] = {spec!r} names a column, but the "
                             f"file has no header line; use 0-based column numbers instead")
        low = [h.lower() for h in header]
        if spec.lower() not in low:
            raise ValueError(f"{path}: columns[{key!r}] = {spec!r} is not a column of the "
                             f"header (columns are {header})")
        return low.index(spec.lower())
    if not -ncols <= spec < ncols:
        raise ValueError(f"{path}: columns[{key!r}] = {spec} is out of range: the file has "
                         f"{ncols} column(s), numbered 0..{ncols - 1}")
    return spec % ncols


def _column_map(path: str, fmt: str, columns: Mapping[str, ColumnSpec] | None,
                header: list[str] | None, ncols: int) -> dict[str, list[int]]:
    """{target: [column indices]}: 'x', 'y', optional 'z', then attributes."""
    out: dict[str, list[int]] = {}
    if columns:
        for key, spec in columns.items():
            specs = list(spec) if isinstance(spec, list | tuple) else [spec]
            out[str(key)] = [_resolve_column(path, s, header, ncols, str(key)) for s in specs]
        missing = [k for k in ("x", "y") if k not in out]
        if missing:
            raise ValueError(f"{path}: the columns mapping must give 'x' and 'y' "
                             f"(missing {missing}); e.g. columns={{'x': 0, 'y': 1, 'z': 2}}")
        groups = _colour_keys(list(out))
        for key, idx in groups.items():
            names = list(out)
            out[key] = [out.pop(names[i])[0] for i in idx]
        return out
    if header is not None:
        names = [h.lower() for h in header]
        if len(names) != ncols:
            raise ValueError(f"{path}: the header has {len(names)} names but the data lines "
                             f"have {ncols} columns; fix the header or pass columns=")
        if "x" not in names or "y" not in names:
            raise ValueError(f"{path}: the header {header} has no 'x' and 'y' columns; pass "
                             f"columns= to say which columns hold the coordinates")
        used = {names.index("x"), names.index("y")}
        out["x"], out["y"] = [names.index("x")], [names.index("y")]
        if "z" in names:
            out["z"] = [names.index("z")]
            used.add(names.index("z"))
        for key, idx in _colour_keys(names).items():
            out[key] = idx
            used.update(idx)
        for i, n in enumerate(names):
            if i not in used and n:
                out[re.sub(r"\W+", "_", n).strip("_") or f"column_{i}"] = [i]
        return out
    names_by_count = _DEFAULT_COLUMNS.get(fmt, {})
    known = [k for k in sorted(names_by_count) if k <= ncols]
    names = names_by_count[known[-1]] if known else ["x", "y", "z"][: min(ncols, 3)]
    if ncols < 2:
        raise ValueError(f"{path}: the data lines have {ncols} column(s); point files "
                         f"need at least x and y (check delimiter=)")
    for key, idx in _colour_keys(names).items():
        out[key] = idx
    for i, n in enumerate(names):
        if n in ("x", "y", "z", "intensity"):
            out[n] = [i]
    return out


def _loadtxt(path: str, first: int, progress: Progress | None, **kw: Any) -> np.ndarray:
    """``np.loadtxt`` of the data lines from line ``first`` on, in blocks of 1,000,000
    rows from one open file (each block continues where the last one stopped), so
    ``progress`` sees the share of the file's bytes read."""
    size = max(os.path.getsize(path), 1)
    blocks: list[np.ndarray] = []
    with open(path, encoding="utf-8") as f, warnings.catch_warnings():
        warnings.filterwarnings("ignore", "loadtxt: input contained no data")
        for _ in range(first):
            f.readline()
        while True:
            block = np.loadtxt(f, max_rows=_TEXT_BLOCK, ndmin=2, dtype=np.float64, **kw)
            if len(block):
                blocks.append(block)
            if progress is not None:
                progress(min(f.buffer.tell() / size, 1.0))
            if len(block) < _TEXT_BLOCK:
                break
    return np.vstack(blocks) if len(blocks) > 1 else blocks[0] if blocks else \
        np.empty((0, len(kw["usecols"])))


def _read_text(path: str, fmt: str, columns: Mapping[str, ColumnSpec] | None,
               delimiter: str | None, skip_rows: int, dim: str | int, ordered: bool,
               progress: Progress | None = None) -> Points:
    first, header, delim, ncols = _scan_text(path, fmt, delimiter, skip_rows)
    cmap = _column_map(path, fmt, columns, header, ncols) if first >= 0 or columns else {}
    if first < 0:  # no data lines: an empty cloud
        return _make_points(path, np.empty((0, 3 if "z" in cmap or not cmap else 2)), {},
                            dim, ordered)
    used = sorted({i for idx in cmap.values() for i in idx})
    try:
        data = _loadtxt(path, first, progress, delimiter=delim, usecols=used,
                        comments=list(_COMMENTS))
    except ValueError as exc:
        raise ValueError(f"{path}: cannot parse the numbers ({exc}); check delimiter= "
                         f"(now {delim!r}), skip_rows= and columns=") from exc
    pos = {c: j for j, c in enumerate(used)}
    coord_keys = ["x", "y"] + (["z"] if "z" in cmap else [])
    xyz = np.column_stack([data[:, pos[cmap[k][0]]] for k in coord_keys]) if len(data) else \
        np.empty((0, len(coord_keys)))
    attrs: dict[str, np.ndarray] = {}
    for key, idx in cmap.items():
        if key in ("x", "y", "z"):
            continue
        vals = data[:, [pos[i] for i in idx]]
        vals = vals[:, 0] if len(idx) == 1 else vals
        attrs[key] = _scale_colours(vals) if key == "rgb" else vals
    return _make_points(path, xyz, attrs, dim, ordered)


def _attr_columns(points: Points) -> tuple[list[str], list[np.ndarray]]:
    """Column names and (n, k) blocks of the attributes, in a stable order."""
    names, blocks = [], []
    for key in sorted(points.attributes):
        v = np.asarray(points.attributes[key])
        if v.ndim > 2 or not (np.issubdtype(v.dtype, np.number) or v.dtype == bool):
            continue  # not a numeric column: not representable in a text table
        v = v.reshape(len(v), -1).astype(np.float64)
        if key == "rgb" and v.shape[1] == 3:
            names += ["r", "g", "b"]
        elif key == "normals" and v.shape[1] == 3:
            names += ["nx", "ny", "nz"]
        elif v.shape[1] == 1:
            names.append(key)
        else:
            names += [f"{key}_{j}" for j in range(v.shape[1])]
        blocks.append(v)
    return names, blocks


def _write_text(points: Points, tmp: str, fmt: str) -> None:
    n, xyz = len(points), points.xyz
    coord = ["x", "y", "z"][: points.dim]
    if fmt == "xyz":
        names, table, header = coord, xyz, False
    elif fmt in ("xyzn", "xyzrgb"):
        key = "normals" if fmt == "xyzn" else "rgb"
        if points.dim != 3 or key not in points.attributes:
            raise ValueError(f".{fmt} needs 3D points with a {key!r} attribute; write .ply, "
                             f".csv or .txt to keep other data")
        names, table, header = coord, np.column_stack([xyz, points.attributes[key]]), False
    elif fmt == "pts":
        cols = [xyz]
        if "intensity" in points.attributes:
            cols.append(np.asarray(points.attributes["intensity"], float).reshape(n, 1))
        if "rgb" in points.attributes:
            cols.append(np.round(np.asarray(points.attributes["rgb"]) * 255.0))
        table = np.column_stack(cols)
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(f"{n}\n")
            np.savetxt(f, table, fmt="%.17g")
        return
    else:
        anames, blocks = _attr_columns(points)
        names, table, header = coord + anames, np.column_stack([xyz, *blocks]), True
    delim = "," if fmt == "csv" else " "
    np.savetxt(tmp, table, fmt="%.17g", delimiter=delim,
               header=delim.join(names) if header else "", comments="", encoding="utf-8")


# ---------------------------------------------------------------------------------------
# NumPy
# ---------------------------------------------------------------------------------------

def _read_npy(path: str, columns: Mapping[str, ColumnSpec] | None, dim: str | int,
              ordered: bool) -> Points:
    try:
        arr = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise ValueError(f"{path}: not a readable .npy array ({exc})") from exc
    if arr.dtype.names:  # structured array with named fields
        names = list(arr.dtype.names)
        arr = np.column_stack([np.asarray(arr[n], np.float64).reshape(len(arr), -1)
                               for n in names]) if len(arr) else np.empty((0, len(names)))
        header: list[str] | None = names
    else:
        header = None
    if arr.ndim != 2 or arr.shape[1] < 2:
        raise ValueError(f"{path}: expected an (n, 2) or (n, 3+) array, got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.number):
        raise ValueError(f"{path}: expected a numeric array, got dtype {arr.dtype}")
    cmap = _column_map(path, "npy", columns, header, arr.shape[1])
    coord_keys = ["x", "y"] + (["z"] if "z" in cmap else [])
    xyz = arr[:, [cmap[k][0] for k in coord_keys]].astype(np.float64)
    attrs = {k: (arr[:, v[0]] if len(v) == 1 else arr[:, v]) for k, v in cmap.items()
             if k not in ("x", "y", "z")}
    if "rgb" in attrs:
        attrs["rgb"] = _scale_colours(attrs["rgb"])
    return _make_points(path, xyz, attrs, dim, ordered)


def _write_npy(points: Points, tmp: str) -> None:
    with open(tmp, "wb") as f:
        np.save(f, np.asarray(points.xyz, dtype=np.float64))


# ---------------------------------------------------------------------------------------
# public API
# ---------------------------------------------------------------------------------------

def read_points(
    path: str | os.PathLike[str],
    format: str | None = None,
    *,
    columns: Mapping[str, ColumnSpec] | None = None,
    delimiter: str | None = None,
    skip_rows: int = 0,
    dim: str | int = "auto",
    ordered: bool = False,
    scan: int | None = None,
    progress: Progress | None = None,
) -> Points:
    """Read a point cloud file into :class:`Points`.

    Parameters
    ----------
    path : the file; its extension picks the format unless ``format`` is given.
    format : one of :data:`READ_FORMATS` (``xyz``, ``xyzn``, ``xyzrgb``, ``pts``, ``txt``,
        ``csv``, ``npy``, ``ply``, ``pcd``, ``las``, ``laz``, ``e57``).
    columns : text and npy only: target → column, a 0-based number or a header name, e.g.
        ``{"x": 0, "y": 1, "z": 2, "intensity": 3}``; ``"r"/"g"/"b"`` (or ``"rgb": [3, 4,
        5]``) become the ``rgb`` attribute, ``"nx"/"ny"/"nz"`` the ``normals``. Default: the
        header's ``x``/``y``/``z`` names (case-insensitive, CloudCompare's ``//X`` too),
        else the first two or three columns (plus the format's standard extra columns,
        e.g. normals of ``.xyzn``).
    delimiter : text only: column separator; default ``,`` for csv, else sniffed from the
        first data line (``,``, ``;``, tab, else whitespace).
    skip_rows : text only: lines to skip before the header/data.
    dim : ``"auto"`` (3 when a z column exists), ``2`` (drop z) or ``3`` (require z).
    ordered : mark the points as an ordered sequence (a polyline) rather than a cloud.
    scan : e57 only: index of the one scan to read; default all scans merged. Each scan's
        pose (rotation + translation) is applied in float64.
    progress : called with the fraction read so far while a long read runs: text files
        every 1,000,000 rows, LAS/LAZ and E57 every 2,000,000 points; PLY,
        PCD and npy are read in one library call and report only their end.

    Returns
    -------
    Points : ``xyz`` ``(n, d) float64``, attributes as found (see the module docstring).

    Raises
    ------
    ValueError : unknown format, unreadable/truncated/broken file, bad column mapping.
    ImportError : the format's optional library is missing (with its pip line).
    """
    path = os.fspath(path)
    fmt = detect_format(path, format)
    if not os.path.isfile(path):
        raise ValueError(f"{path}: no such file")
    if skip_rows < 0:
        raise ValueError(f"skip_rows must be ≥ 0 (got {skip_rows})")
    if str(dim) not in ("auto", "2", "3"):
        raise ValueError(f"dim must be 'auto', 2 or 3 (got {dim!r})")
    if fmt in ("xyz", "xyzn", "xyzrgb", "pts", "txt", "csv"):
        return _read_text(path, fmt, columns, delimiter, skip_rows, dim, ordered, progress)
    if fmt == "npy":
        points = _read_npy(path, columns, dim, ordered)
        if progress is not None:
            progress(1.0)
        return points
    if columns is not None:
        raise ValueError(f"{path}: columns= applies to text and .npy files only, not .{fmt}")
    reader = _BINARY_READERS.get(fmt)
    if reader is None:
        raise ValueError(f"{path}: reading .{fmt} is not supported yet")
    if fmt == "e57":
        xyz, attrs = reader(path, scan, progress)
    elif fmt in ("las", "laz"):
        xyz, attrs = reader(path, progress)
    else:
        xyz, attrs = reader(path)
        if progress is not None:
            progress(1.0)
    return _make_points(path, xyz, attrs, dim, ordered)


def write_points(points: Points, path: str | os.PathLike[str], format: str | None = None,
                 **options: Any) -> str:
    """Write ``points`` atomically; returns the absolute path written.

    Parameters
    ----------
    points : the cloud; 2D points with a frame are written as 2D (call ``to_3d()`` first
        for world coordinates). Formats that need 3D (ply, pcd, las, laz, e57, xyzn,
        xyzrgb) get z = 0 for 2D points without a frame.
    path : target; the extension picks the format unless ``format`` is given.
    options : format specific, e.g. ``scale`` (las/laz coordinate resolution, default
        1e-4 m) or ``offset``.

    Text formats write every float with 17 significant digits (exact round trip); csv
    and txt carry a header line with the attribute columns, xyz holds coordinates only.
    """
    if not isinstance(points, Points):
        raise ValueError(f"write_points needs Points (got {type(points).__name__})")
    path = os.path.abspath(os.fspath(path))
    fmt = detect_format(path, format)
    with atomic_output(path) as tmp:
        if fmt in ("xyz", "xyzn", "xyzrgb", "pts", "txt", "csv"):
            _write_text(points, tmp, fmt)
        elif fmt == "npy":
            _write_npy(points, tmp)
        elif fmt in _BINARY_WRITERS:
            _BINARY_WRITERS[fmt](points, tmp, **options)
        else:
            raise ValueError(f"{path}: writing .{fmt} is not supported yet")
    return path


_BINARY_READERS: dict[str, Callable[..., tuple[np.ndarray, dict[str, np.ndarray]]]] = {
    "ply": binary.read_ply, "pcd": binary.read_pcd, "las": binary.read_las,
    "laz": binary.read_las, "e57": binary.read_e57,
}
_BINARY_WRITERS: dict[str, Callable[..., None]] = {
    "ply": binary.write_open3d, "pcd": binary.write_open3d, "las": binary.write_las,
    "laz": binary.write_las, "e57": binary.write_e57,
}
