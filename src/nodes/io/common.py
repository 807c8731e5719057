"""Helpers shared by the point readers/writers (no engine imports)."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from curveflow.nodes.types import Points

__all__ = ["Attrs", "Progress", "as_3d", "colour_keys", "first_bad_line", "install_hint",
           "is_number", "require", "row_problem", "scale_colours"]

#: a reader's progress callback: receives the fraction of the file read so far, in [0, 1].
Progress = Callable[[float], None]
#: per-point attributes of a cloud read: name → ``(n,)`` or ``(n, k)`` array.
Attrs = dict[str, np.ndarray]

#: module → pip extra of curveflow that installs it, for the libraries that are not a
#: point format's (those are declared by their format: :mod:`curveflow.nodes.io.registry`).
_EXTRAS = {"ezdxf": "cad", "ifcopenshell": "ifc", "rhino3dm": "rhino", "matplotlib": "plot"}


def install_hint(module: str, extra: str | None) -> str:
    """The pip line that installs ``module``: its curveflow extra, or the package itself
    (``extra=None``: a core dependency, e.g. Open3D)."""
    return f"pip install {module}" if extra is None else f'pip install "curveflow[{extra}]"'


def require(module: str, what: str, extra: str | None = "") -> Any:
    """Import ``module`` or raise ``ImportError`` with the pip line that installs it.

    extra : the curveflow extra that installs it; default: looked up in ``_EXTRAS``;
        ``None``: a core dependency.
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        if extra == "":
            extra = _EXTRAS.get(module.split(".")[0], module)
        raise ImportError(f"{what} needs the Python package {module!r}, which is not "
                          f"installed: {install_hint(module, extra)}") from exc


def as_3d(points: Points) -> np.ndarray:
    """World coordinates ``(n, 3) float64`` of ``points``: a 2D cloud with a frame mapped
    through it, one without a frame given z = 0."""
    p = points.to_3d()
    if p.dim == 2:
        return np.column_stack([p.xyz, np.zeros(len(p))])
    return p.xyz


def scale_colours(rgb: np.ndarray) -> np.ndarray:
    """Colours as float64 in [0, 1]: integer or >1 values are read as 8- or 16-bit."""
    rgb = np.asarray(rgb)
    top = float(np.max(rgb)) if rgb.size else 0.0
    if np.issubdtype(rgb.dtype, np.integer) or top > 1.0:
        # 16-bit when values exceed 255 (LAS files often hold 8-bit values in 16-bit fields)
        return rgb.astype(np.float64) / (65535.0 if top > 255 else 255.0)
    return rgb.astype(np.float64)


def colour_keys(names: Sequence[str]) -> dict[str, list[int]]:
    """Group column names into rgb / normals triples; returns {attribute: [indices]}."""
    low = [n.lower() for n in names]
    groups: dict[str, list[int]] = {}
    for key, triples in (("rgb", (("r", "g", "b"), ("red", "green", "blue"))),
                         ("normals", (("nx", "ny", "nz"), ("normal_x", "normal_y", "normal_z"),
                                      ("normalx", "normaly", "normalz")))):
        for t in triples:
            if all(c in low for c in t):
                groups[key] = [low.index(c) for c in t]
                break
    return groups


def is_number(token: str) -> bool:
    """``token`` parses as a float (``nan`` and ``inf`` included)."""
    try:
        float(token)
    except ValueError:
        return False
    return True


def row_problem(width: int) -> Callable[[str], str | None]:
    """A check for :func:`first_bad_line`: the line holds exactly ``width`` numbers."""

    def check(line: str) -> str | None:
        tokens = line.split()
        if len(tokens) != width:
            return f"has {len(tokens)} value(s), expected {width}"
        if not all(map(is_number, tokens)):
            return f"column {next(j for j, t in enumerate(tokens) if not is_number(t)) + 1} " \
                   f"is not a number"
        return None

    return check


def first_bad_line(path: str, first: int, problem: Callable[[str], str | None],
                   rows: int | None = None) -> str:
    """"line N <why>" for the first line from 0-based line ``first`` on (at most ``rows``
    lines) for which ``problem`` gives a reason. For messages after a parse failed: it
    names the line and what was expected but never quotes the file (a reader pointed at
    the wrong file must not echo it)."""
    with open(path, encoding="latin-1") as f:
        for i, line in enumerate(f):
            if i < first:
                continue
            if rows is not None and i >= first + rows:
                break
            why = problem(line)
            if why:
                return f"line {i + 1} {why}"
    return "a data line does not parse"

