"""NumPy ``.npy``: an ``(n, 2)`` or ``(n, 3+)`` numeric array, or a structured array whose
field names act as a header (``columns`` maps them as for text tables). Written as the
``(n, d) float64`` coordinates only."""

from __future__ import annotations

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.io.columns import column_map
from curveflow.nodes.io.common import scale_colours
from curveflow.nodes.io.registry import PointFormat, RawCloud, ReadRequest, register
from curveflow.nodes.types import Points


def read_npy(path: str, request: ReadRequest) -> RawCloud:
    """The points of a ``.npy`` array (never unpickled)."""
    with open(path, "rb") as f:
        if f.read(6) != b"\x93NUMPY":
            raise InputError(f"{path}: not a .npy file (it does not start with the NumPy "
                             f"magic bytes); give the right extension or format=")
    try:
        arr = np.load(path, allow_pickle=False)
    except ValueError as exc:
        if "allow_pickle" in str(exc):
            raise InputError(f"{path}: the array holds Python objects (dtype object), not "
                             f"numbers; save it as a float array") from exc
        raise InputError(f"{path}: not a readable .npy array ({exc})") from exc
    except (OSError, EOFError) as exc:
        raise InputError(f"{path}: not a readable .npy array ({exc})") from exc
    kinds = [arr.dtype[n].base.kind for n in arr.dtype.names] if arr.dtype.names else \
        [arr.dtype.kind]
    if any(k not in "biuf" for k in kinds):
        what = "complex" if "c" in kinds else str(arr.dtype)
        raise InputError(f"{path}: expected a real numeric array, got {what} values (dtype "
                         f"{arr.dtype}); store the real coordinates as floats")
    if arr.dtype.names:  # structured array with named fields
        names = list(arr.dtype.names)
        arr = np.column_stack([np.asarray(arr[n], np.float64).reshape(len(arr), -1)
                               for n in names]) if len(arr) else np.empty((0, len(names)))
        header: list[str] | None = names
    else:
        header = None
    if arr.ndim != 2 or arr.shape[1] < 2:
        raise InputError(f"{path}: expected an (n, 2) or (n, 3+) array, got shape {arr.shape}")
    cmap = column_map(path, request.columns, header, arr.shape[1])
    coord_keys = ["x", "y"] + (["z"] if "z" in cmap else [])
    xyz = arr[:, [cmap[k][0] for k in coord_keys]].astype(np.float64)
    attrs = {k: (arr[:, v[0]] if len(v) == 1 else arr[:, v]) for k, v in cmap.items()
             if k not in ("x", "y", "z")}
    if "rgb" in attrs:
        attrs["rgb"] = scale_colours(attrs["rgb"])
    return xyz, attrs


def write_npy(points: Points, tmp: str) -> None:
    """The coordinates as an ``(n, d) float64`` array."""
    with open(tmp, "wb") as f:
        np.save(f, np.asarray(points.xyz, dtype=np.float64))


register(PointFormat(
    name="npy", extensions=(".npy",), read=read_npy, write=write_npy,
    description="NumPy array (n, 2|3+), or structured with named fields; "
                "written as coordinates only",
    attributes=(), read_options=frozenset({"columns"})))
