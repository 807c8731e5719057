"""Fixed-layout point records (the bodies of PLY and PCD files) read with NumPy, checked
against the layout their header declares: a body that disagrees is an
:class:`~curveflow.graph.InputError` naming the file and the line, never garbage."""

from __future__ import annotations

import os
import warnings

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.io.common import first_bad_line, row_problem

__all__ = ["ascii_records", "binary_records"]


def binary_records(path: str, offset: int, dtype: np.dtype, rows: int, fmt: str,
                   what: str) -> np.ndarray:
    """``rows`` records of ``dtype`` from byte ``offset`` of ``path``; a file too short
    for them is refused before anything is read (``fmt``/``what``: e.g. "PLY",
    "vertices", for the message)."""
    need = rows * dtype.itemsize
    have = os.path.getsize(path) - offset
    if have < need:
        raise InputError(f"{path}: truncated {fmt}: the header declares {rows} {what} "
                         f"({need} bytes) but only {max(have, 0)} bytes follow it")
    return np.fromfile(path, dtype=dtype, count=rows, offset=offset)


def ascii_records(path: str, first: int, dtype: np.dtype, rows: int, fmt: str, what: str
                  ) -> np.ndarray:
    """``rows`` lines from 0-based line ``first`` of ``path`` as records of ``dtype``.

    Each line holds exactly one value per scalar of ``dtype`` (a field of shape ``(k,)``
    takes ``k``), in field order; integer fields take integers within their type's
    range. Parsed by ``np.loadtxt`` as float64, exact for integers below 2**53."""
    names = list(dtype.names or ())
    width = sum(int(np.prod(dtype[n].shape, dtype=int)) for n in names)
    fields = ", ".join(names)
    with open(path, encoding="latin-1") as f:
        for _ in range(first):
            f.readline()
        try:
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", "loadtxt: input contained no data")
                table = np.loadtxt(f, dtype=np.float64, max_rows=rows, ndmin=2,
                                   comments=None) if rows else np.empty((0, width))
        except ValueError as exc:
            where = first_bad_line(path, first, row_problem(width), rows)
            raise InputError(f"{path}: {where} (one value per field: {fields})") from exc
    if len(table) < rows:
        raise InputError(f"{path}: truncated {fmt}: the header declares {rows} {what} but "
                         f"only {len(table)} lines follow it")
    if table.shape[1] != width:
        raise InputError(f"{path}: line {first + 1}: {table.shape[1]} values, but the "
                         f"header declares {width} fields ({fields})")
    out = np.empty(rows, dtype)
    j = 0
    for name in names:
        base, shape = dtype[name].base, dtype[name].shape
        k = int(np.prod(shape, dtype=int))
        col = table[:, j:j + k]
        j += k
        if base.kind in "iu":
            info = np.iinfo(base)
            bad = ((col != np.round(col)) | (col < info.min) | (col > info.max)).any(axis=1)
            if bad.any():
                raise InputError(f"{path}: line {first + 1 + int(np.argmax(bad))}: field "
                                 f"{name!r} must hold integers in [{info.min}, {info.max}]")
        out[name] = col.reshape((rows, *shape))
    return out
