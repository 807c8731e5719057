"""Rhino .3dm export through rhino3dm.

Layers nest as the layer paths do (``section::branch_0`` → a parent layer per section
with a sublayer per branch); an inferred piece goes on the sibling sublayer
``…_inferred``, whose linetype is Rhino's ``Dashed``. Every object is named (its layer
path with ``/``) and carries the provenance as user strings (``source``, ``section``,
``chain``, ``noise``, ``measured_length``, ``inferred_length``, ``length``,
``inferred``, and ``d_percent``, ``coverage_percent``, ``hausdorff`` from the node's
``metrics`` input). NurbsCurves keep our exact knots (periodic curves stay periodic)
and a rational curve's weights; point sequences are PolylineCurves. Curves made of
primitives (``Curve.pieces``) are LineCurves and ArcCurves (a full circle a closed
ArcCurve), elliptical arcs rational NurbsCurves (exact), joined in a PolyCurve when
there are several; their parameters and standard errors are user strings too
(``piece_count``, ``piece_<i>_kind``, ``piece_<i>_radius``, ``piece_<i>_stderr_radius``
…, see :func:`curveflow.nodes.export.pieces.piece_props`). Model units from ``units``.
"""

from __future__ import annotations

import json
import os
import uuid
from collections.abc import Callable

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.export.geometry import INFERRED, Item, restrict, with_z
from curveflow.nodes.export.pieces import Segment, piece_props, placed
from curveflow.nodes.io.atomic import atomic_output
from curveflow.nodes.io.common import require
from curveflow.nodes.types import Curve

__all__ = ["WRITERS", "write_3dm"]

_UNITS = {"m": "Meters", "mm": "Millimeters", "cm": "Centimeters", "km": "Kilometers",
          "in": "Inches", "ft": "Feet", "unitless": "None"}


def _nurbs_curve(r3, c: Curve):
    """NurbsCurve with our knots: openNURBS stores the knot vector without its first and
    last knot (n + p − 1 knots), so the scipy-convention t (n + p + 1 knots) is written
    as t[1:-1]; clamped and periodic (unclamped, wrapped) curves are kept exactly. A
    rational curve's control points are written homogeneous, (w·x, w·y, w·z, w), as
    openNURBS stores them."""
    ctrl, t, p = with_z(c.control), np.asarray(c.knots), c.degree
    w = np.ones(len(ctrl)) if c.weights is None else c.weights
    crv = r3.NurbsCurve(3, c.weights is not None, p + 1, len(ctrl))
    for i, (q, wi) in enumerate(zip(ctrl, w)):
        crv.Points[i] = r3.Point4d(*(float(x) for x in (wi * q)), float(wi))
    for i, k in enumerate(t[1:-1]):
        crv.Knots[i] = float(k)
    return crv


def _nurbs(r3, it: Item):
    return _nurbs_curve(r3, it.curve)


def _point(r3, xyz: np.ndarray):
    q = with_z(np.asarray(xyz)[None])[0]
    return r3.Point3d(*(float(x) for x in q))


def _vector(r3, xyz: np.ndarray):
    q = with_z(np.asarray(xyz)[None])[0]
    return r3.Vector3d(*(float(x) for x in q))


def _piece(r3, it: Item, piece):
    """One primitive: LineCurve; ArcCurve on a circle whose plane has its x axis
    through the arc's start and its normal the side the arc turns about (so the arc
    runs from 0 to |sweep| in it, start to end); an elliptical arc — rhino3dm has no
    ellipse curve — as the item's exact rational NurbsCurve over the piece's domain
    (degree 2, weights cos(Δ/2))."""
    g = placed(piece, it.dim)
    if isinstance(g, Segment):
        return r3.LineCurve(_point(r3, g.start), _point(r3, g.end))
    if g.kind == "ellipse":
        return _nurbs_curve(r3, restrict(it.curve, *piece["domain"]))
    x = np.cos(g.t0) * g.U + np.sin(g.t0) * g.V
    y = -np.sin(g.t0) * g.U + np.cos(g.t0) * g.V
    circle = r3.Circle(g.a)
    circle.Plane = r3.Plane(_point(r3, g.centre), _vector(r3, x),
                            _vector(r3, y if g.sweep >= 0 else -y))
    if g.full:
        return r3.ArcCurve.CreateFromCircle(circle)
    return r3.ArcCurve.CreateFromArc(r3.Arc(circle, abs(g.sweep)))


def _primitives(r3, it: Item):
    """The item's primitives (:func:`_piece`): the one curve, or a PolyCurve of them in
    order."""
    parts = [_piece(r3, it, piece) for piece in it.pieces]
    if len(parts) == 1:
        return parts[0]
    poly = r3.PolyCurve()
    for part in parts:
        poly.Append(part)
    return poly


def _polyline(r3, it: Item):
    pts = with_z(it.points)
    if it.closed:
        pts = np.vstack([pts, pts[:1]])
    poly = r3.Polyline(0)
    for q in pts:
        poly.Add(float(q[0]), float(q[1]), float(q[2]))
    return r3.PolylineCurve(poly)


#: Rhino geometry per geometry kind (Item.kind); a new curve kind adds one entry
WRITERS: dict[str, Callable] = {"primitives": _primitives, "bspline": _nurbs,
                                "polyline": _polyline}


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
        extra = piece_props(it.pieces) if it.pieces else {}
        for key, value in {**it.props, **extra}.items():
            if value is not None:
                attr.SetUserString(key, _user_value(value))
        model.Objects.AddCurve(WRITERS[it.kind](r3, it), attr)
    final = os.path.abspath(path)
    with atomic_output(final) as tmp:
        if not model.Write(tmp, 8):
            raise OSError(f"{final}: rhino3dm could not write the file")
    return final
