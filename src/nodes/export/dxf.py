"""DXF export through ezdxf.

What each reader supports (tried on this repository's demo outputs, see
docs/interop.md):

- **ezdxf**, **dxfgrabber**, AutoCAD-family tools: SPLINE entities with their knots,
  control points and degree, exactly; LWPOLYLINE / POLYLINE.
- **LibreCAD 2.2**: SPLINE with clamped knots (open, and closed with the CLOSED flag
  and first = last control point) drawn as written; a spline with an unclamped
  (periodic) knot vector is drawn wrongly, so periodic curves are written clamped.
  LibreCAD is 2D: 3D curves are drawn in plan (x, y).
- **CloudCompare 2.11**: no SPLINE at all ("Spline not supported"); it loads
  POLYLINE / LWPOLYLINE vertices and ignores layer on/off states.

Curves made of exact primitives (``Curve.pieces``, from ``fit.primitives``) are written
as LINE, ARC, CIRCLE (a full circle) and ELLIPSE entities, one per piece — every DXF
reader draws these (ARC/CIRCLE in the OCS of the section plane, so a vertical section
is drawn in its own plane); free-form curves as SPLINE (rational ones with their
weights).

Hence ``entities``: ``"spline"`` writes the exact entities only — SPLINEs, and the
LINE/ARC/CIRCLE/ELLIPSE of primitive curves (CloudCompare loads no SPLINE);
``"polyline"`` writes polylines within ``tolerance`` of the curves only (every reader,
but the exact curve is lost); ``"both"`` (default) writes the exact entities and, on a
companion layer ``<layer>_polyline`` that is switched off, a polyline copy of every
curve, primitives included (one polyline per exported piece of the curve, so a reader
that loads polylines only sees each curve once): CAD users see the exact geometry,
CloudCompare loads the polylines, nothing is lost.

Layers: the first level of each item's layer path (one layer per section; the
branches of a section share it); inferred pieces on ``<layer>_inferred`` drawn with
the dashed linetype ``CF_INFERRED``. Header: ``$INSUNITS`` from ``units``,
``$EXTMIN``/``$EXTMAX`` the 3D bounding box, model limits the plan bounding box padded
by 5 %, paper limits / ``$PINSBASE`` / ``$PSVPSCALE`` so that a 1:1 print of the model
(LibreCAD's ``dxf2pdf``) frames the drawing, and the active viewport centred on it.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.export.geometry import (
    INFERRED,
    Item,
    bounds,
    clamp,
    plane_normal,
    polyline_of,
    size_of,
    with_z,
)
from curveflow.nodes.export.pieces import TAU, Segment, placed
from curveflow.nodes.io.atomic import atomic_output
from curveflow.nodes.io.common import require

__all__ = ["ENTITIES", "INSUNITS", "WRITERS", "write_dxf"]

ENTITIES = ("both", "spline", "polyline")
#: DXF $INSUNITS codes of the units we accept
INSUNITS = {"unitless": 0, "in": 1, "ft": 2, "mm": 4, "cm": 5, "m": 6, "km": 7}
POLYLINE_LAYER = "_polyline"
DASHED = "CF_INFERRED"


def _spline(msp, it: Item, attribs: dict) -> None:
    """SPLINE with the exact knots/control points/degree, clamped (periodic curves by
    knot insertion, same geometry), the weights of a rational curve (RATIONAL flag);
    CLOSED flag for closed curves, PLANAR (+ normal) when the control points are
    coplanar."""
    c = clamp(it.curve)
    ctrl = c.control
    spline = msp.add_spline(dxfattribs=attribs)
    spline.dxf.degree = c.degree
    spline.control_points = with_z(ctrl)
    spline.knots = c.knots
    flags = spline.CLOSED if it.closed else 0
    if c.weights is not None:
        spline.weights = c.weights
        flags |= spline.RATIONAL
    normal = plane_normal(ctrl) if it.dim == 3 else np.array([0.0, 0.0, 1.0])
    if normal is not None:
        flags |= spline.PLANAR
        spline.dxf.extrusion = tuple(float(x) for x in normal)
    spline.dxf.flags = flags


def _polyline(msp, xyz: np.ndarray, closed: bool, attribs: dict) -> None:
    """LWPOLYLINE for 2D vertices, POLYLINE (3D) otherwise."""
    if xyz.shape[1] == 2:
        msp.add_lwpolyline(xyz, format="xy", close=closed, dxfattribs=attribs)
    else:
        msp.add_polyline3d(xyz, close=closed, dxfattribs=attribs)


def _sampled(it: Item, tolerance: float) -> tuple[np.ndarray, bool]:
    if it.curve is None:
        return it.points, it.closed
    pts = polyline_of(it.curve, tolerance)
    return (pts[:-1], True) if it.closed else (pts, False)


def _primitives(msp, it: Item, attribs: dict) -> None:
    """LINE, ARC, CIRCLE (a full arc) and ELLIPSE entities, one per piece.

    LINE and ELLIPSE are in world coordinates (ELLIPSE: centre, major-axis vector,
    ratio ≤ 1, parameters counter-clockwise about its extrusion, the plane normal);
    ARC and CIRCLE in the object coordinate system (OCS) of their plane normal
    (ezdxf's arbitrary-axis algorithm): centre and angles are converted to it, so an
    arc in a vertical section plane is drawn in that plane. Arcs turning clockwise
    in their plane are written from their end to their start (DXF arcs run
    counter-clockwise)."""
    from ezdxf.math import OCS

    for piece in it.pieces:
        g = placed(piece, it.dim)
        if isinstance(g, Segment):
            msp.add_line(tuple(with_z(g.start[None])[0]), tuple(with_z(g.end[None])[0]),
                         dxfattribs=attribs)
            continue
        n = g.normal
        sweep, t0 = abs(g.sweep), g.t0 if g.sweep >= 0 else g.t0 + g.sweep
        ext = {**attribs, "extrusion": tuple(float(x) for x in n)}
        if g.kind == "arc":
            ocs = OCS(n)
            c = ocs.from_wcs(tuple(with_z(g.centre[None])[0]))
            if g.full:
                msp.add_circle(c, g.a, dxfattribs=ext)
                continue
            ends = [ocs.from_wcs(tuple(with_z(g.point(t))[0])) for t in (t0, t0 + sweep)]
            ang = [float(np.degrees(np.arctan2(q[1] - c[1], q[0] - c[0]))) for q in ends]
            msp.add_arc(c, g.a, ang[0], ang[1], dxfattribs=ext)
            continue
        # ELLIPSE wants the major axis: when b > a, V is it and the parameter shifts
        # by −90° (p = c + b cos t' V − a sin t' U with t' = t − π/2)
        major, ratio, shift = (g.U, g.b / g.a, 0.0) if g.a >= g.b else \
            (g.V, g.a / g.b, -np.pi / 2)
        start, end = (0.0, TAU) if g.full else (t0 + shift, t0 + sweep + shift)
        msp.add_ellipse(tuple(with_z(g.centre[None])[0]),
                        tuple(with_z((max(g.a, g.b) * major)[None])[0]), ratio,
                        start, end, dxfattribs=ext)


#: exact writers per geometry kind (Item.kind); a new curve kind adds one entry
WRITERS: dict[str, Callable[..., None]] = {
    "primitives": _primitives,
    "bspline": _spline,
    "polyline": lambda msp, it, attribs: _polyline(msp, it.points, it.closed, attribs),
}


def _layers(doc, items: list[Item], entities: str) -> None:
    names = dict.fromkeys(it.top for it in items)
    for name in names:
        layer = doc.layers.add(name)
        if name.endswith(INFERRED):
            layer.dxf.linetype = DASHED
    if entities == "both":
        for name in names:
            if any(it.top == name and it.curve is not None for it in items):
                layer = doc.layers.add(name + POLYLINE_LAYER)
                if name.endswith(INFERRED):
                    layer.dxf.linetype = DASHED
                layer.off()


def _frame_drawing(doc, items: list[Item], units: str) -> None:
    lo, hi = bounds(items)
    size = max(float(np.max(hi[:2] - lo[:2])), size_of(np.vstack([lo, hi])) * 1e-3, 1e-9)
    pad = 0.05 * size
    plo, phi = lo[:2] - pad, hi[:2] + pad
    msp = doc.modelspace()
    msp.reset_extents(tuple(lo), tuple(hi))
    msp.reset_limits(tuple(plo), tuple(phi))
    doc.paperspace().reset_limits((0.0, 0.0), tuple(phi - plo))
    doc.header["$PINSBASE"] = (float(-plo[0]), float(-plo[1]), 0.0)
    doc.header["$PSVPSCALE"] = 1.0
    doc.header["$INSUNITS"] = INSUNITS[units]
    doc.header["$MEASUREMENT"] = 0 if units in ("in", "ft") else 1
    doc.set_modelspace_vport(float(max(phi[1] - plo[1], (phi[0] - plo[0]) * 0.6)),
                             center=tuple((plo + phi) / 2))


def write_dxf(items: list[Item], path: str, entities: str = "both",
              tolerance: float | None = None, units: str = "m") -> str:
    """Write ``items`` to a DXF R2018 file atomically; returns the absolute path.

    entities : ``both`` / ``spline`` / ``polyline`` (see the module docstring).
    tolerance : largest distance of a polyline copy from its curve (drawing units);
        None = 1e-5 × the drawing's bounding-box diagonal.
    units : drawing units written to ``$INSUNITS`` (the cloud's units, usually m).
    """
    if entities not in ENTITIES:
        raise InputError(f"entities must be one of {ENTITIES} (got {entities!r})")
    if units not in INSUNITS:
        raise InputError(f"units must be one of {tuple(INSUNITS)} (got {units!r})")
    ezdxf = require("ezdxf", "export.dxf")
    doc = ezdxf.new("R2018", setup=False)
    lo, hi = bounds(items)
    dash = size_of(np.vstack([lo, hi])) / 150
    doc.linetypes.add(DASHED, pattern=[1.5 * dash, dash, -0.5 * dash],
                      description="curveflow inferred (bridged) stretch __ __ __")
    tol = tolerance if tolerance else 1e-5 * size_of(np.vstack([lo, hi]))
    _layers(doc, items, entities)
    msp = doc.modelspace()
    for it in items:
        attribs = {"layer": it.top}
        if it.curve is None or entities in ("both", "spline"):
            WRITERS[it.kind](msp, it, attribs)
        if it.curve is not None and entities in ("both", "polyline"):
            layer = it.top + POLYLINE_LAYER if entities == "both" else it.top
            _polyline(msp, *_sampled(it, tol), {"layer": layer})
    _frame_drawing(doc, items, units)
    final = os.path.abspath(path)
    with atomic_output(final) as tmp:
        doc.saveas(tmp)
    return final
