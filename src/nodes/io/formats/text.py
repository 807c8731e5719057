"""Text point tables: ``.xyz`` ``.xyzn`` ``.xyzrgb`` ``.pts`` ``.txt``/``.asc`` ``.csv``.

One whitespace-, comma-, semicolon- or tab-separated row of numbers per point, read
with ``np.loadtxt`` in blocks. An optional header line names the columns
(CloudCompare's ``//X,Y,Z,...`` too); without one the format's standard columns
apply (:data:`_DEFAULT_COLUMNS`). Written with 17 significant digits: the float64
coordinates come back bit for bit.
"""

from __future__ import annotations

import functools
import os
import re
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.io.columns import column_map
from curveflow.nodes.io.common import Attrs, Progress, first_bad_line, scale_colours
from curveflow.nodes.io.registry import PointFormat, RawCloud, ReadRequest, register
from curveflow.nodes.types import Points

_TEXT_BLOCK = 1_000_000  # rows per np.loadtxt call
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
                        raise InputError(
                            f"{path}: line {i + 1} is not a row of numbers (the header "
                            f"line before it names {len(header)} column(s)); use "
                            f"skip_rows= to skip leading lines")
                    header = [t.strip().strip('"').strip("'") for t in tokens]
                    continue
                return i, header, delim, len(tokens)
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not a text file ({exc.reason} at byte {exc.start}); "
                         f"give the right extension or format= for a binary point "
                         f"file") from exc
    except OSError as exc:
        raise InputError(f"{path}: cannot read the file ({exc.strerror})") from exc
    return -1, header, delimiter if delimiter is not None else ("," if fmt == "csv" else None), \
        len(header or [])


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


def _data_problem(delim: str | None, ncols: int, used: list[int]
                  ) -> Callable[[str], str | None]:
    """A :func:`first_bad_line` check of a data line of a table (comments pass)."""

    def check(line: str) -> str | None:
        if _is_comment(line):
            return None
        tokens = _split(line.strip().removeprefix("//"), delim)
        if len(tokens) <= max(used):
            return f"has {len(tokens)} value(s), expected {ncols} like the first data line"
        bad = [j for j in used if not _FLOAT_RE.match(tokens[j])]
        return f"column {bad[0] + 1} is not a number" if bad else None

    return check


def read_text(path: str, request: ReadRequest, fmt: str) -> RawCloud:
    """The points of a text table; see the module docstring."""
    first, header, delim, ncols = _scan_text(path, fmt, request.delimiter, request.skip_rows)
    cmap = column_map(path, request.columns, header, ncols, _DEFAULT_COLUMNS.get(fmt)) \
        if first >= 0 or request.columns else {}
    if first < 0:  # no data lines
        return np.empty((0, 3 if "z" in cmap or not cmap else 2)), {}
    used = sorted({i for idx in cmap.values() for i in idx})
    try:
        data = _loadtxt(path, first, request.progress, delimiter=delim, usecols=used,
                        comments=list(_COMMENTS))
    except ValueError as exc:
        where = first_bad_line(path, first, _data_problem(delim, ncols, used))
        raise InputError(f"{path}: cannot parse the numbers: {where}; check delimiter= "
                         f"(now {delim!r}), skip_rows= and columns=") from exc
    pos = {c: j for j, c in enumerate(used)}
    coord_keys = ["x", "y"] + (["z"] if "z" in cmap else [])
    xyz = np.column_stack([data[:, pos[cmap[k][0]]] for k in coord_keys]) if len(data) else \
        np.empty((0, len(coord_keys)))
    attrs: Attrs = {}
    for key, idx in cmap.items():
        if key in ("x", "y", "z"):
            continue
        vals = data[:, [pos[i] for i in idx]]
        vals = vals[:, 0] if len(idx) == 1 else vals
        attrs[key] = scale_colours(vals) if key == "rgb" else vals
    return xyz, attrs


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


def write_text(points: Points, tmp: str, fmt: str) -> None:
    """``points`` as a text table of format ``fmt`` (17 significant digits)."""
    n, xyz = len(points), points.xyz
    coord = ["x", "y", "z"][: points.dim]
    if fmt == "xyz":
        names, table, header = coord, xyz, False
    elif fmt in ("xyzn", "xyzrgb"):
        key = "normals" if fmt == "xyzn" else "rgb"
        if points.dim != 3 or key not in points.attributes:
            raise InputError(f".{fmt} needs 3D points with a {key!r} attribute; write .ply, "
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


_TABLE_OPTIONS = frozenset({"columns", "delimiter", "skip_rows"})
for _name, _exts, _keeps, _doc in (
        ("xyz", (".xyz",), (), "x y z per line (or x y): coordinates only"),
        ("xyzn", (".xyzn",), ("normals",), "x y z nx ny nz per line (Open3D's .xyzn)"),
        ("xyzrgb", (".xyzrgb",), ("rgb",), "x y z r g b per line, colours in [0, 1]"),
        ("pts", (".pts",), ("intensity", "rgb"),
         "a point-count line, then x y z [intensity] [r g b] (Leica .pts)"),
        ("txt", (".txt", ".asc"), True,
         "a table with a header line naming the columns; every numeric attribute"),
        ("csv", (".csv",), True,
         "comma-separated, with a header line; every numeric attribute")):
    register(PointFormat(
        name=_name, extensions=_exts, description=_doc,
        read=functools.partial(read_text, fmt=_name),
        write=functools.partial(write_text, fmt=_name),
        attributes=_keeps, needs_3d=_name in ("xyzn", "xyzrgb"),
        read_options=_TABLE_OPTIONS, progress=True))
