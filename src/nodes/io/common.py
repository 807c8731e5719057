"""Helpers shared by the point readers/writers (no engine imports)."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = ["Progress", "colour_keys", "require", "scale_colours"]

#: a reader's progress callback: receives the fraction of the file read so far, in [0, 1].
Progress = Callable[[float], None]

#: module → pip extra of curveflow that installs it.
_EXTRAS = {"laspy": "las", "lazrs": "las", "pye57": "e57", "open3d": "open3d",
           "ezdxf": "cad", "ifcopenshell": "ifc", "rhino3dm": "rhino", "matplotlib": "plot"}


def require(module: str, what: str) -> Any:
    """Import ``module`` or raise ``ImportError`` with the pip line that installs it."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        extra = _EXTRAS.get(module.split(".")[0], module)
        hint = ("pip install open3d" if extra == "open3d"
                else f'pip install "curveflow[{extra}]"')
        raise ImportError(f"{what} needs the Python package {module!r}, which is not "
                          f"installed: {hint}") from exc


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


