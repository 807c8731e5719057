"""IFC4 export through ifcopenshell: each curve an IfcBSplineCurveWithKnots (polylines an
IfcIndexedPolyCurve) in an 'Axis'/'Curve3D' shape representation of a placed
IfcBuildingElementProxy, contained in IfcProject/IfcSite/IfcBuilding/IfcBuildingStorey.
Lengths in metres."""

from __future__ import annotations

import os

import numpy as np

from curveflow.nodes.export.geometry import Item, clamp, knot_multiplicities, with_z
from curveflow.nodes.io.atomic import atomic_output
from curveflow.nodes.io.common import require

__all__ = ["build_ifc", "write_ifc"]


def _curve_entity(f, it: Item):
    if it.curve is not None:
        knots, ctrl, p = clamp(it.curve)
        vals, mult = knot_multiplicities(knots)
        pts = [f.createIfcCartesianPoint([float(x) for x in q]) for q in with_z(ctrl)]
        return f.createIfcBSplineCurveWithKnots(
            p, pts, "UNSPECIFIED", bool(it.closed), False, mult, vals, "UNSPECIFIED")
    xyz = with_z(it.points)
    plist = f.createIfcCartesianPointList3D([[float(x) for x in q] for q in xyz])
    idx = list(range(1, len(xyz) + 1)) + ([1] if it.closed else [])
    return f.createIfcIndexedPolyCurve(plist, [f.createIfcLineIndex(idx)], False)


def build_ifc(items: list[Item], name: str = "curveflow"):
    """An in-memory IFC4 model holding ``items`` (see the module docstring)."""
    api = require("ifcopenshell.api", "export.ifc")
    run = api.run
    f = run("project.create_file", version="IFC4")
    project = run("root.create_entity", f, ifc_class="IfcProject", name=name)
    run("unit.assign_unit", f, units=[run("unit.add_si_unit", f, unit_type="LENGTHUNIT")])
    model = run("context.add_context", f, context_type="Model")
    axis = run("context.add_context", f, context_type="Model", context_identifier="Axis",
               target_view="MODEL_VIEW", parent=model)
    site = run("root.create_entity", f, ifc_class="IfcSite", name="Site")
    building = run("root.create_entity", f, ifc_class="IfcBuilding", name="Building")
    storey = run("root.create_entity", f, ifc_class="IfcBuildingStorey", name="Curves")
    run("aggregate.assign_object", f, products=[site], relating_object=project)
    run("aggregate.assign_object", f, products=[building], relating_object=site)
    run("aggregate.assign_object", f, products=[storey], relating_object=building)
    for obj in (site, building, storey):
        run("geometry.edit_object_placement", f, product=obj, matrix=np.eye(4))
    for it in items:
        el = run("root.create_entity", f, ifc_class="IfcBuildingElementProxy", name=it.layer)
        run("geometry.edit_object_placement", f, product=el, matrix=np.eye(4))
        rep = f.createIfcShapeRepresentation(axis, "Axis", "Curve3D", [_curve_entity(f, it)])
        run("geometry.assign_representation", f, product=el, representation=rep)
        run("spatial.assign_container", f, products=[el], relating_structure=storey)
    return f


def write_ifc(items: list[Item], path: str) -> str:
    """Write ``items`` to an IFC4 file atomically; returns the absolute path."""
    f = build_ifc(items, os.path.splitext(os.path.basename(path))[0])
    final = os.path.abspath(path)
    with atomic_output(final) as tmp:
        f.write(tmp)
    return final
