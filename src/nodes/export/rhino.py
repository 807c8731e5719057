"""Rhino .3dm export through rhino3dm.

Layers nest as the layer paths do (``section::branch_0`` → a parent layer per section
with a sublayer per branch); an inferred piece goes on the sibling sublayer
``…_inferred``, whose linetype is Rhino's ``Dashed``. Every object is named (its layer
path with ``/``) and carries the provenance as user strings (``source``, ``section``,
``chain``, ``noise``, ``measured_length``, ``inferred_length``, ``length``,
``inferred``, and ``d_percent``, ``coverage_percent``, ``hausdorff`` from the node's
``metrics`` input). NurbsCurves keep our exact knots (periodic curves stay periodic);
point sequences are PolylineCurves. Model units from ``units``.
"""

from __future__ import annotations

import json
import os
import uuid
from collections.abc import Callable

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.export.geometry import INFERRED, Item, with_z
from curveflow.nodes.io.atomic import atomic_output
from curveflow.nodes.io.common import require

__all__ = ["WRITERS", "write_3dm"]

_UNITS = {"m": "Meters", "mm": "Millimeters", "cm": "Centimeters", "km": "Kilometers",
          "in": "Inches", "ft": "Feet", "unitless": "None"}


def _nurbs(r3, it: Item):
    """NurbsCurve with our knots: openNURBS stores the knot vector without its first and
    last knot (n + p − 1 knots), so the scipy-convention t (n + p + 1 knots) is written
    as t[1:-1]; clamped and periodic (unclamped, wrapped) curves are kept exactly."""
    c = it.curve
    ctrl, t, p = with_z(c.control), np.asarray(c.knots), c.degree
    crv = r3.NurbsCurve(3, False, p + 1, len(ctrl))
    for i, q in enumerate(ctrl):
        crv.Points[i] = r3.Point4d(float(q[0]), float(q[1]), float(q[2]), 1.0)
    for i, k in enumerate(t[1:-1]):
        crv.Knots[i] = float(k)
    return crv


def _polyline(r3, it: Item):
    pts = with_z(it.points)
    if it.closed:
        pts = np.vstack([pts, pts[:1]])
    poly = r3.Polyline(0)
    for q in pts:
        poly.Add(float(q[0]), float(q[1]), float(q[2]))
    return r3.PolylineCurve(poly)


#: Rhino geometry per geometry kind (Item.kind); a new curve kind adds one entry
WRITERS: dict[str, Callable] = {"bspline": _nurbs, "polyline": _polyline}


def _user_value(v) -> str:
    if isinstance(v, list | tuple):
        return " → ".join(str(x) for x in v)
    if isinstance(v, float):
        return repr(v)
    return json.dumps(v) if isinstance(v, bool) else str(v)


class _Layers:
    """Layer table of one model: a layer per path prefix, created on first use."""

    def __init__(self, r3, model, dashed: int) -> None:
        self.r3, self.model, self.dashed = r3, model, dashed
        self.index: dict[tuple[str, ...], int] = {}
        self.ids: dict[tuple[str, ...], str] = {}

    def get(self, levels: list[str]) -> int:
        key = tuple(levels)
        if key not in self.index:
            parent = self.get(levels[:-1]) if len(levels) > 1 else None
            layer = self.r3.Layer()
            layer.Name = levels[-1]
            layer.Id = str(uuid.uuid4())
            if parent is not None:
                layer.ParentLayerId = self.ids[key[:-1]]
            if levels[-1].endswith(INFERRED):
                layer.LinetypeIndex = self.dashed
            self.index[key] = self.model.Layers.Add(layer)
            self.ids[key] = layer.Id
        return self.index[key]


def write_3dm(items: list[Item], path: str, units: str = "m") -> str:
    """Write ``items`` to a Rhino 8 .3dm file atomically; returns the absolute path."""
    if units not in _UNITS:
        raise InputError(f"units must be one of {tuple(_UNITS)} (got {units!r})")
    r3 = require("rhino3dm", "export.3dm")
    model = r3.File3dm()
    model.Settings.ModelUnitSystem = getattr(r3.UnitSystem, _UNITS[units])
    model.Linetypes.Add(r3.Linetype.Dashed)  # returns None: it is the last one
    dashed = len(model.Linetypes) - 1
    layers = _Layers(r3, model, dashed)
    for it in items:
        attr = r3.ObjectAttributes()
        attr.LayerIndex = layers.get(it.levels)
        attr.Name = it.name + (" (inferred)" if it.inferred else "")
        for key, value in it.props.items():
            if value is not None:
                attr.SetUserString(key, _user_value(value))
        model.Objects.AddCurve(WRITERS[it.kind](r3, it), attr)
    final = os.path.abspath(path)
    with atomic_output(final) as tmp:
        if not model.Write(tmp, 8):
            raise OSError(f"{final}: rhino3dm could not write the file")
    return final
