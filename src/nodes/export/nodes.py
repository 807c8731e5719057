"""Node declarations of the export job: dxf, ifc, 3dm, svg, json."""

from __future__ import annotations

from typing import Any

from pydantic import Field

from curveflow.graph.ports import Files
from curveflow.graph.spec import Input, Output, OutputPath, Params, node
from curveflow.nodes.export.geometry import export_items
from curveflow.nodes.types import Curve, Points, Skeleton, Table

_INPUTS = {
    "curves": Input((Curve, Points, Skeleton), "Curves, ordered point sequences or "
                    "skeletons to export.", many=True),
    "layers": Input(str, "One layer name per curve (default curve_<i>).", optional=True,
                    many=True),
}
_OUTPUTS = {"files": Output(Files, "The absolute path written.")}


class CadExportParams(Params):
    path: OutputPath = Field(description="Target file.")
    world: bool = Field(True, description="Write 2D section curves with a frame in 3D "
                                          "world coordinates (Curve.to_3d / Points.to_3d).")


class SvgParams(Params):
    path: OutputPath = Field(description="Target .svg file.")
    per_span: int = Field(32, ge=1, le=10000, description="Samples per knot span for "
                          "curves of degree > 3 (degree ≤ 3 is drawn exactly) and for "
                          "the drawing's bounding box.")
    stroke: float = Field(0.0, ge=0, description="Line width in drawing units; 0 = 0.2 % "
                                                 "of the drawing size.")


class JsonParams(Params):
    path: OutputPath = Field(description="Target .json file.")


def _files(path: str) -> dict[str, Any]:
    return {"files": Files((path,))}


@node("export.dxf", version="1", inputs=_INPUTS, outputs=_OUTPUTS, requires={"ezdxf": "cad"})
def export_dxf(params: CadExportParams, curves: list, layers: list | None = None
               ) -> dict[str, Any]:
    """DXF (R2018): SPLINEs with our exact knots/control points/degree (periodic curves
    clamped by knot insertion, same geometry), LWPOLYLINE/POLYLINE for point sequences,
    a layer per curve or skeleton branch."""
    from curveflow.nodes.export.dxf import write_dxf

    return _files(write_dxf(export_items(curves, layers, params.world), params.path))


@node("export.ifc", version="1", inputs=_INPUTS, outputs=_OUTPUTS,
      requires={"ifcopenshell": "ifc"})
def export_ifc(params: CadExportParams, curves: list, layers: list | None = None
               ) -> dict[str, Any]:
    """IFC4 in metres: each curve an IfcBSplineCurveWithKnots (polylines an
    IfcIndexedPolyCurve) as the Axis/Curve3D representation of an
    IfcBuildingElementProxy in Project/Site/Building/Storey; passes ifcopenshell.validate."""
    from curveflow.nodes.export.ifc import write_ifc

    return _files(write_ifc(export_items(curves, layers, params.world), params.path))


@node("export.3dm", version="1", inputs=_INPUTS, outputs=_OUTPUTS,
      requires={"rhino3dm": "rhino"})
def export_3dm(params: CadExportParams, curves: list, layers: list | None = None
               ) -> dict[str, Any]:
    """Rhino 8 .3dm: NurbsCurves with our exact knots (periodic curves stay periodic),
    polylines for point sequences, a layer per curve or skeleton branch."""
    from curveflow.nodes.export.rhino import write_3dm

    return _files(write_3dm(export_items(curves, layers, params.world), params.path))


@node("export.svg", version="2", inputs=_INPUTS, outputs=_OUTPUTS)
def export_svg(params: SvgParams, curves: list, layers: list | None = None
               ) -> dict[str, Any]:
    """2D SVG drawing (y up, as in the data), grouped per layer: B-splines of degree ≤ 3
    exactly as <path> Bézier segments (C/Q/L, Z when closed; periodic curves clamped by
    knot insertion), point sequences as polylines/polygons, higher degrees sampled
    per_span times per knot span. 3D curves are refused: export.dxf keeps them."""
    from curveflow.nodes.export.plain import write_svg

    items = export_items(curves, layers, world=False)
    return _files(write_svg(items, params.path, params.per_span, params.stroke))


@node("export.json", version="1", inputs=_INPUTS, outputs=_OUTPUTS)
def export_json(params: JsonParams, curves: list, layers: list | None = None
                ) -> dict[str, Any]:
    """curveflow curve JSON (lossless): knots, control points, degree, closed and frame
    of each curve, point sequences and skeletons."""
    from curveflow.nodes.export.plain import write_json

    items = list(curves) if isinstance(curves, list | tuple) else [curves]
    export_items(items, layers, world=False)  # validation only
    names = list(layers) if layers else [f"curve_{i}" for i in range(len(items))]
    return _files(write_json(items, names, params.path))


class TableExportParams(Params):
    path: OutputPath = Field(description="Markdown file (.md).")
    csv_path: OutputPath | None = Field(None, description="Also write the table as CSV here.")
    title: str = Field("", description="Heading written above the Markdown table.")


@node("export.table", version="1", inputs={"table": Input(Table, "the table to write")},
      outputs=_OUTPUTS)
def export_table(params: TableExportParams, table: Table) -> dict[str, Any]:
    """Write a table as Markdown (and optionally CSV), atomically."""
    from curveflow.nodes.export.table import table_csv, table_markdown, write_text

    head = f"# {params.title}\n\n" if params.title else ""
    paths = [write_text(params.path, head + table_markdown(table.columns, table.rows))]
    if params.csv_path:
        paths.append(write_text(params.csv_path, table_csv(table.columns, table.rows)))
    return {"files": Files(tuple(paths))}
