"""Rhino .3dm export through rhino3dm: NurbsCurves (periodic kept periodic) and
polylines, one layer per item."""

from __future__ import annotations

import os

import numpy as np

from curveflow.nodes.export.geometry import Item, with_z
from curveflow.nodes.io.atomic import atomic_output
from curveflow.nodes.io.common import require

__all__ = ["write_3dm"]


def write_3dm(items: list[Item], path: str) -> str:
    """Write ``items`` to a Rhino 8 .3dm file atomically; returns the absolute path.

    openNURBS stores the knot vector without its first and last knot (n + p − 1
    knots); our scipy-convention vector t (n + p + 1 knots) is written as t[1:-1], so
    both clamped and periodic (unclamped, wrapped) curves are kept exactly.
    """
    r3 = require("rhino3dm", "export.3dm")
    model = r3.File3dm()
    model.Settings.ModelUnitSystem = r3.UnitSystem.Meters
    layer_index: dict[str, int] = {}
    for it in items:
        if it.layer not in layer_index:
            layer = r3.Layer()
            layer.Name = it.layer
            layer_index[it.layer] = model.Layers.Add(layer)
        attr = r3.ObjectAttributes()
        attr.LayerIndex = layer_index[it.layer]
        if it.curve is not None:
            c = it.curve
            ctrl, t, p = with_z(c.control), np.asarray(c.knots), c.degree
            crv = r3.NurbsCurve(3, False, p + 1, len(ctrl))
            for i, q in enumerate(ctrl):
                crv.Points[i] = r3.Point4d(float(q[0]), float(q[1]), float(q[2]), 1.0)
            for i, k in enumerate(t[1:-1]):
                crv.Knots[i] = float(k)
            model.Objects.AddCurve(crv, attr)
        else:
            pts = with_z(it.points)
            if it.closed:
                pts = np.vstack([pts, pts[:1]])
            poly = r3.Polyline(0)
            for q in pts:
                poly.Add(float(q[0]), float(q[1]), float(q[2]))
            model.Objects.AddCurve(r3.PolylineCurve(poly), attr)
    final = os.path.abspath(path)
    with atomic_output(final) as tmp:
        if not model.Write(tmp, 8):
            raise ValueError(f"{final}: rhino3dm could not write the file")
    return final
