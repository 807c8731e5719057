"""Reading and writing point clouds in every registered format.

The formats (text tables, NumPy, PLY, PCD, LAS/LAZ, E57) are entries of
:mod:`curveflow.nodes.io.registry`, one module per family in
:mod:`curveflow.nodes.io.formats`; this module checks a request, hands it to the
format and applies the conventions below.

Conventions shared by every format
----------------------------------
- Coordinates come back as ``(n, d) float64``, ``d`` ∈ {2, 3}, in the file's units.
- Attributes found in the file come along as :attr:`Points.attributes`:
  ``rgb`` ``(n, 3) float64`` in [0, 1] (8- and 16-bit colours are scaled), ``normals``
  ``(n, 3) float64``, ``intensity`` ``(n,)`` and any other per-point field under its own
  (lower-case) name (e.g. ``classification``, ``return_number``).
- A file without points (0 bytes, blank lines, only a header) is refused with an
  :class:`~curveflow.graph.InputError` naming it; ``allow_empty=True`` returns an
  empty cloud of shape ``(0, 3)`` instead. A broken, truncated or unreadable file is an
  :class:`~curveflow.graph.InputError` that names the file and what to change.
- Optional libraries (laspy, pye57) are imported only when their format is used; a
  missing one raises ``ImportError`` with the ``pip install "curveflow[extra]"`` line
  (the format's ``requires``; validating a graph reports it before anything runs).

Writers go through :func:`curveflow.nodes.io.atomic.atomic_output`: the target is
replaced in one rename, never left half-written.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Mapping
from typing import Any

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.io.atomic import atomic_output
from curveflow.nodes.io.columns import ColumnSpec
from curveflow.nodes.io.common import Progress
from curveflow.nodes.io.registry import (
    ReadRequest,
    detect_format,
    format_names,
    get,
    load_libraries,
)
from curveflow.nodes.types import Points

__all__ = ["read_points", "write_points"]


def _make_points(path: str, xyz: np.ndarray, attrs: Mapping[str, np.ndarray], dim: str | int,
                 ordered: bool, meta: Mapping[str, Any] | None = None) -> Points:
    """Apply ``dim`` (auto/2/3) and build the Points, with errors naming the file."""
    xyz = np.asarray(xyz)
    if xyz.dtype.kind not in "iuf" or xyz.ndim != 2 or xyz.shape[1] not in (2, 3):
        raise InputError(f"{path}: expected 2 or 3 real coordinate columns, got shape "
                         f"{xyz.shape} of dtype {xyz.dtype}")
    xyz = xyz.astype(np.float64, copy=False)
    if str(dim) == "2":
        xyz = xyz[:, :2]
    elif str(dim) == "3" and xyz.shape[1] == 2:
        raise InputError(f"{path}: dim=3 was asked for but the file has only x and y "
                         f"coordinates; use dim='auto' or 2, or map a 'z' column")
    if len(xyz) and not np.isfinite(xyz).all():
        rows = np.flatnonzero(~np.isfinite(xyz).all(axis=1))
        raise InputError(f"{path}: {len(rows)} point(s) have NaN or infinite coordinates "
                         f"(first at point {int(rows[0])}); clean the file first")
    return Points(xyz, ordered=ordered, attributes=_attributes(path, attrs, len(xyz)),
                  meta=meta)


def _attributes(path: str, attrs: Mapping[str, np.ndarray], n: int) -> dict[str, np.ndarray]:
    """The attributes, each an ``(n, ...)`` array of booleans, integers or real floats.

    Anything else (Python objects, complex numbers, strings) cannot be cached without
    pickling nor written by most formats, so a file holding it is refused, naming the
    attribute; a reader never hands it on."""
    out = {}
    for key, v in attrs.items():
        v = np.asarray(v)
        if v.dtype.kind not in "biuf":
            raise InputError(f"{path}: the per-point field {key!r} holds {v.dtype} values "
                             f"(dtype {v.dtype.str!r}), not booleans, integers or real "
                             f"numbers; curveflow cannot keep it: drop or convert it")
        if v.ndim == 0 or len(v) != n:
            raise InputError(f"{path}: the per-point field {key!r} has "
                             f"{len(v) if v.ndim else 0} values for {n} points: the file "
                             f"is damaged")
        out[key] = v
    return out


def _regular_file(path: str) -> int:
    """The size of ``path`` in bytes, or an :class:`InputError` if it is not a regular
    file that can be read (checked before a byte is read: a FIFO or a device such as
    ``/dev/zero`` would block a reader or never end)."""
    try:
        info = os.stat(path)
    except FileNotFoundError as exc:
        broken = " (a broken symbolic link)" if os.path.islink(path) else ""
        raise InputError(f"{path}: no such file{broken}") from exc
    except OSError as exc:
        raise InputError(f"{path}: cannot read the file ({exc.strerror})") from exc
    if stat.S_ISDIR(info.st_mode):
        raise InputError(f"{path}: is a directory, not a point file")
    if not stat.S_ISREG(info.st_mode):
        kind = ("a named pipe (FIFO)" if stat.S_ISFIFO(info.st_mode) else
                "a device" if stat.S_ISCHR(info.st_mode) or stat.S_ISBLK(info.st_mode) else
                "a socket" if stat.S_ISSOCK(info.st_mode) else "a special file")
        raise InputError(f"{path}: not a regular file ({kind}); save the points to a "
                         f"file and read that")
    if not os.access(path, os.R_OK):
        raise InputError(f"{path}: cannot read the file (permission denied)")
    return info.st_size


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
    allow_empty: bool = False,
) -> Points:
    """Read a point cloud file into :class:`Points`.

    Parameters
    ----------
    path : the file; its extension picks the format unless ``format`` is given.
    format : a registered format (:func:`~curveflow.nodes.io.registry.format_names`:
        ``xyz``, ``xyzn``, ``xyzrgb``, ``pts``, ``txt``, ``csv``, ``npy``, ``ply``, ``pcd``,
        ``las``, ``laz``, ``e57``).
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
    allow_empty : return an empty cloud for a file that holds no points (a 0-byte file,
        only a header) instead of refusing it: a cloud that silently has no points
        would only fail later, far from the file.

    Returns
    -------
    Points : ``xyz`` ``(n, d) float64``, attributes as found (see the module docstring);
        ``meta`` the file's name (``source``) and, for LAS/LAZ and E57, the
        georeferencing its header holds (``offset``, ``crs``).

    Raises
    ------
    InputError : unknown format, unreadable/truncated/broken file, bad column mapping, an
        option the format does not take (an InputError is also a ValueError).
    ImportError : the format's optional library is missing (with its pip line).
    """
    path = os.fspath(path)
    fmt = detect_format(path, format)
    size = _regular_file(path)
    if skip_rows < 0:
        raise InputError(f"skip_rows must be ≥ 0 (got {skip_rows})")
    if str(dim) not in ("auto", "2", "3"):
        raise InputError(f"dim must be 'auto', 2 or 3 (got {dim!r})")
    request = ReadRequest(columns=columns, delimiter=delimiter, skip_rows=skip_rows,
                          scan=scan, progress=progress)
    for option in request.given():
        if option not in fmt.read_options:
            takes = [f.name for f in map(get, format_names()) if option in f.read_options]
            raise InputError(f"{path}: {option}= does not apply to .{fmt.name} files (only "
                             f"to {', '.join(takes)})")
    if size == 0 and not allow_empty:
        raise InputError(f"{path}: the file is empty (0 bytes): it holds no points")
    load_libraries(fmt, "reading")
    xyz, attrs = fmt.read(path, request)
    if progress is not None and not fmt.progress:
        progress(1.0)
    if len(xyz) == 0 and not allow_empty:
        raise InputError(f"{path}: the file holds no points (only a header, or blank "
                         f"lines); a point file needs at least one point")
    meta = {"source": os.path.basename(path),
            **(fmt.provenance(path, request) if fmt.provenance is not None else {})}
    return _make_points(path, xyz, attrs, dim, ordered, meta)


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
        raise InputError(f"write_points needs Points (got {type(points).__name__})")
    path = os.path.abspath(os.fspath(path))
    fmt = detect_format(path, format)
    load_libraries(fmt, "writing")
    with atomic_output(path) as tmp:
        fmt.write(points, tmp, **options)
    return path
