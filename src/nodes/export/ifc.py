"""IFC4 export through ifcopenshell.

Each curve piece is an ``IfcAnnotation`` (contained in IfcProject/IfcSite/IfcBuilding/
IfcBuildingStorey) with two shape representations:

- ``Annotation``/``Curve3D`` in a Model ``Annotation`` sub-context: an
  ``IfcIndexedPolyCurve`` within ``tolerance`` of the curve — what viewers draw;
- ``Axis``/``Curve3D`` in a Model ``Axis`` sub-context: the exact
  ``IfcBSplineCurveWithKnots`` (our knots, control points and degree, clamped;
  ``IfcRationalBSplineCurveWithKnots`` with the weights for a rational curve).

A curve made of primitives (``Curve.pieces``) has one representation instead,
``Annotation``/``Curve3D``: an ``IfcCompositeCurve`` of ``IfcTrimmedCurve``s over
``IfcLine``, ``IfcCircle`` and ``IfcEllipse``, each conic placed by an
``IfcAxis2Placement3D`` in the section plane (Axis its normal, RefDirection the axis its
angles start from), trimmed by point and parameter (radians: the file declares the
plane-angle unit), a clockwise piece flagged by its segment's ``SameSense``. It is exact
and IfcOpenShell's iterator draws it, so no polyline is needed beside it. The pieces'
parameters and standard errors join the property set (``PieceCount``, ``Piece1Kind``,
``Piece1Radius``, ``Piece1StderrRadius`` …).

Point sequences and skeleton branches have the first only (they are polylines).

Why IfcAnnotation: the curves are survey linework, not building elements; IFC's
entity for geometric linework is IfcAnnotation, and BIM viewers draw annotation curves
while they show building elements by their ``Body`` only (an IfcBuildingElementProxy
with just an ``Axis`` is invisible in most of them). Why the polyline beside the exact
curve: IfcOpenShell 0.9's geometry iterator (the engine of Bonsai/BlenderBIM and
IfcConvert) converts an IfcBSplineCurveWithKnots on its own but drops it from a
product's shape, so an annotation holding only the B-spline shows nothing; with the
polyline, the iterator yields every annotation (tests/test_export.py checks it).

Also written: one ``IfcPresentationLayerAssignment`` per section layer (and per
``…_inferred`` layer of bridged stretches), a property set ``CF_Provenance`` on every
annotation (source file, section, method chain, σ̂, d%, coverage and Hausdorff when a
reference gave them — the export node's ``metrics`` input —, measured/inferred
length, whether the piece is inferred), georeferencing (``IfcMapConversion`` to an
``IfcProjectedCRS``) when the curves carry a survey offset or CRS — the coordinates are
then written relative to the offset, which the map conversion adds back — and a
header with the file's name, the time and the application.
"""

from __future__ import annotations

import os
import re
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.export.geometry import (
    Item,
    bounds,
    clamp,
    knot_multiplicities,
    polyline_of,
    size_of,
    with_z,
)
from curveflow.nodes.export.pieces import Segment, piece_props, placed
from curveflow.nodes.io.atomic import atomic_output
from curveflow.nodes.io.common import require

__all__ = ["PSET", "WRITERS", "build_ifc", "georeference", "write_ifc"]

PSET = "CF_Provenance"
#: IfcSIUnit prefix of each accepted length unit
_PREFIX = {"m": None, "mm": "MILLI", "cm": "CENTI", "km": "KILO"}


def _point_list(xyz: np.ndarray) -> list[list[float]]:
    return [[float(x) for x in q] for q in xyz]


def _bspline(f, it: Item, shift: np.ndarray):
    """IfcBSplineCurveWithKnots, or IfcRationalBSplineCurveWithKnots with the weights
    of a rational curve (clamped knots either way)."""
    c = clamp(it.curve)
    vals, mult = knot_multiplicities(c.knots)
    pts = [f.createIfcCartesianPoint(q) for q in _point_list(with_z(c.control) - shift)]
    args = (c.degree, pts, "UNSPECIFIED", bool(it.closed), False, mult, vals, "UNSPECIFIED")
    if c.weights is None:
        return f.createIfcBSplineCurveWithKnots(*args)
    return f.createIfcRationalBSplineCurveWithKnots(*args, [float(w) for w in c.weights])


def _direction(f, v: np.ndarray):
    v = with_z(np.asarray(v)[None])[0]
    return f.createIfcDirection([float(x) for x in v / np.linalg.norm(v)])


def _trim(f, xyz: np.ndarray, t: float) -> list:
    return [f.createIfcCartesianPoint([float(x) for x in xyz]), f.createIfcParameterValue(t)]


def _primitive(f, g, shift: np.ndarray):
    """(IfcTrimmedCurve, same sense?) of one placed piece: over an IfcLine (parameter 0
    → 1 along a vector of the line's length), an IfcCircle or an IfcEllipse placed by
    an IfcAxis2Placement3D in the piece's plane (Axis the normal, RefDirection the
    axis U its angles start from); trimmed counter-clockwise from the smaller angle
    (radians: the file's plane-angle unit), a clockwise piece marked by SameSense =
    False on its composite segment. Trims give both the point and the parameter."""
    if isinstance(g, Segment):
        a, b = with_z(g.start[None])[0] - shift, with_z(g.end[None])[0] - shift
        length = float(np.linalg.norm(b - a))
        line = f.createIfcLine(f.createIfcCartesianPoint([float(x) for x in a]),
                               f.createIfcVector(_direction(f, b - a), length))
        return f.createIfcTrimmedCurve(line, _trim(f, a, 0.0), _trim(f, b, 1.0), True,
                                       "PARAMETER"), True
    centre = with_z(g.centre[None])[0] - shift
    place = f.createIfcAxis2Placement3D(f.createIfcCartesianPoint([float(x) for x in centre]),
                                        _direction(f, g.normal), _direction(f, g.U))
    basis = f.createIfcCircle(place, g.a) if g.kind == "arc" else \
        f.createIfcEllipse(place, g.a, g.b)
    t0 = g.t0 if g.sweep >= 0 else g.t0 + g.sweep
    t1 = t0 + abs(g.sweep)
    p0, p1 = (with_z(g.point(t))[0] - shift for t in (t0, t1))
    return f.createIfcTrimmedCurve(basis, _trim(f, p0, t0), _trim(f, p1, t1), True,
                                   "PARAMETER"), bool(g.sweep >= 0)


def _composite(f, it: Item, shift: np.ndarray):
    """IfcCompositeCurve of the item's primitives (:func:`_primitive`), joints
    CONTINUOUS (the pieces meet end to start). The last segment's Transition says how
    the curve returns to its start, and IFC derives ``ClosedCurve`` from it (closed
    unless DISCONTINUOUS): CONTINUOUS for a loop, DISCONTINUOUS for an open chain."""
    segs = []
    for i, piece in enumerate(it.pieces):
        trimmed, sense = _primitive(f, placed(piece, it.dim), shift)
        last_open = i == len(it.pieces) - 1 and not it.closed
        segs.append(f.createIfcCompositeCurveSegment(
            "DISCONTINUOUS" if last_open else "CONTINUOUS", sense, trimmed))
    return f.createIfcCompositeCurve(segs, False)


def _indexed(f, xyz: np.ndarray, closed: bool):
    xyz = with_z(xyz)
    plist = f.createIfcCartesianPointList3D(_point_list(xyz))
    idx = list(range(1, len(xyz) + 1)) + ([1] if closed else [])
    return f.createIfcIndexedPolyCurve(plist, [f.createIfcLineIndex(idx)], False)


def _polyline(f, it: Item, shift: np.ndarray):
    return _indexed(f, it.points - shift[: it.dim], it.closed)


def _drawn_bspline(f, it: Item, shift: np.ndarray, tolerance: float):
    pts = polyline_of(it.curve, tolerance) - shift[: it.dim]
    return _indexed(f, pts[:-1], True) if it.closed else _indexed(f, pts, False)


#: exact curve entity per geometry kind (Item.kind); a new curve kind adds one entry
WRITERS = {"primitives": _composite, "bspline": _bspline, "polyline": _polyline}
#: the polyline a viewer draws, for kinds whose exact entity viewers may not draw
DRAWN = {"bspline": _drawn_bspline}


def georeference(items: Sequence[Item]) -> tuple[np.ndarray, str | None, bool]:
    """(offset (3,), CRS text or None, georeferenced?) from the items' provenance.

    Every item must agree: curves from scans with different offsets or CRSs cannot
    share one IFC map conversion (InputError).
    """
    offsets = {tuple(it.props["offset"]) for it in items if it.props.get("offset")}
    crss = {str(it.props["crs"]) for it in items if it.props.get("crs")}
    if len(offsets) > 1 or len(crss) > 1:
        raise InputError(f"the curves come from scans with {len(offsets)} offsets and "
                         f"{len(crss)} CRSs; export each scan's curves to its own IFC file")
    offset = np.array(offsets.pop(), dtype=np.float64) if offsets else np.zeros(3)
    crs = crss.pop() if crss else None
    return offset, crs, bool(crs) or bool(np.any(offset))


def _crs_name(crs: str | None) -> tuple[str, str | None]:
    """IfcProjectedCRS Name (``EPSG:<code>`` when found) and Description (the WKT)."""
    if not crs:
        return "unknown (local survey grid)", None
    m = re.search(r'(?:AUTHORITY|ID)\[\s*"EPSG"\s*,\s*"?(\d+)"?\s*\]\s*\]\s*$', crs) or \
        re.fullmatch(r"\s*EPSG:(\d+)\s*", crs)
    if m:
        return f"EPSG:{m.group(1)}", (crs if len(crs) > 20 else None)
    head = re.match(r'\s*\w+\[\s*"([^"]+)"', crs)
    return (head.group(1) if head else crs[:60]), crs


def _properties(it: Item) -> dict[str, Any]:
    keep = {"source": "SourceFile", "section": "Section", "chain": "MethodChain",
            "noise": "SigmaHat", "d_percent": "DPercent", "coverage_percent": "CoveragePercent",
            "hausdorff": "Hausdorff", "measured_length": "MeasuredLength",
            "inferred_length": "InferredLength", "length": "PieceLength",
            "inferred": "Inferred", "layer": "Layer"}
    out: dict[str, Any] = {}
    for key, name in keep.items():
        v = it.props.get(key)
        if v is None:
            continue
        if isinstance(v, list | tuple):
            v = " → ".join(str(x) for x in v)
        out[name] = bool(v) if isinstance(v, bool | np.bool_) else \
            float(v) if isinstance(v, int | float | np.number) else str(v)
    for key, v in piece_props(it.pieces).items() if it.pieces else ():
        out["".join(w.capitalize() for w in key.split("_"))] = v
    return out


def _header(f, path: str) -> None:
    from curveflow import __version__

    h = f.header
    h.file_name.name = os.path.basename(path)
    h.file_name.time_stamp = time.strftime("%Y-%m-%dT%H:%M:%S", time.localtime())
    h.file_name.author = ("",)
    h.file_name.organization = ("",)
    h.file_name.originating_system = f"curveflow {__version__}"
    h.file_name.authorization = ""
    h.file_description.description = ("ViewDefinition [ReferenceView]",)


def _assign(f, api, el, props: Mapping[str, Any]) -> None:
    if props:
        pset = api.run("pset.add_pset", f, product=el, name=PSET)
        api.run("pset.edit_pset", f, pset=pset, properties=dict(props))


def build_ifc(items: list[Item], name: str = "curveflow", units: str = "m",
              tolerance: float | None = None):
    """An in-memory IFC4 model holding ``items`` (see the module docstring);
    ``tolerance``: largest distance of a drawn polyline from its curve (None = 1e-5 ×
    the bounding-box diagonal)."""
    api = require("ifcopenshell.api", "export.ifc")
    run = api.run
    f = run("project.create_file", version="IFC4")
    project = run("root.create_entity", f, ifc_class="IfcProject", name=name)
    unit = run("unit.add_si_unit", f, unit_type="LENGTHUNIT", prefix=_PREFIX[units])
    angle = run("unit.add_si_unit", f, unit_type="PLANEANGLEUNIT")
    run("unit.assign_unit", f, units=[unit, angle])
    model = run("context.add_context", f, context_type="Model")
    notes = run("context.add_context", f, context_type="Model",
                context_identifier="Annotation", target_view="MODEL_VIEW", parent=model)
    axis = run("context.add_context", f, context_type="Model", context_identifier="Axis",
               target_view="MODEL_VIEW", parent=model)
    tol = tolerance or 1e-5 * size_of(np.vstack(bounds(items)))
    offset, crs, geo = georeference(items)
    if geo:
        crs_name, wkt = _crs_name(crs)
        run("georeference.add_georeferencing", f, name=crs_name)
        run("georeference.edit_georeferencing", f,
            projected_crs={"Name": crs_name, **({"Description": wkt[:2000]} if wkt else {})},
            coordinate_operation={"Eastings": float(offset[0]), "Northings": float(offset[1]),
                                  "OrthogonalHeight": float(offset[2])})
    site = run("root.create_entity", f, ifc_class="IfcSite", name="Site")
    building = run("root.create_entity", f, ifc_class="IfcBuilding", name="Building")
    storey = run("root.create_entity", f, ifc_class="IfcBuildingStorey", name="Curves")
    run("aggregate.assign_object", f, products=[site], relating_object=project)
    run("aggregate.assign_object", f, products=[building], relating_object=site)
    run("aggregate.assign_object", f, products=[storey], relating_object=building)
    for obj in (site, building, storey):
        run("geometry.edit_object_placement", f, product=obj, matrix=np.eye(4))
    layers: dict[str, Any] = {}
    annotations = []
    for it in items:
        el = run("root.create_entity", f, ifc_class="IfcAnnotation", name=it.name)
        el.Description = "inferred (bridged across a gap)" if it.inferred else "measured"
        el.ObjectType = "curveflow curve"
        run("geometry.edit_object_placement", f, product=el, matrix=np.eye(4))
        if it.kind in DRAWN:
            reps = [f.createIfcShapeRepresentation(
                        notes, "Annotation", "Curve3D", [DRAWN[it.kind](f, it, offset, tol)]),
                    f.createIfcShapeRepresentation(
                        axis, "Axis", "Curve3D", [WRITERS[it.kind](f, it, offset)])]
        else:
            reps = [f.createIfcShapeRepresentation(notes, "Annotation", "Curve3D",
                                                   [WRITERS[it.kind](f, it, offset)])]
        for rep in reps:
            run("geometry.assign_representation", f, product=el, representation=rep)
        if it.top not in layers:
            layers[it.top] = run("layer.add_layer", f, name=it.top)
        run("layer.assign_layer", f, items=reps, layer=layers[it.top])
        _assign(f, api, el, _properties(it))
        annotations.append(el)
    run("spatial.assign_container", f, products=annotations, relating_structure=storey)
    return f


def write_ifc(items: list[Item], path: str, units: str = "m",
              tolerance: float | None = None) -> str:
    """Write ``items`` to an IFC4 file atomically; returns the absolute path."""
    if units not in _PREFIX:
        raise InputError(f"units must be one of {tuple(_PREFIX)} for IFC (got {units!r})")
    final = os.path.abspath(path)
    f = build_ifc(items, os.path.splitext(os.path.basename(path))[0], units, tolerance)
    _header(f, final)
    with atomic_output(final) as tmp:
        f.write(tmp)
    return final
