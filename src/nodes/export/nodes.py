"""Node declarations of the export job: dxf, ifc, 3dm, svg, json, table, lengths,
reports.

Every export refuses an input with nothing to draw (no curve, or skeletons without a
branch) and non-finite coordinates with an InputError naming the curve, so an empty or
``nan`` file is never written with exit 0. Provenance (``meta`` of each value: source
file, CRS, offset, section, method chain, σ̂) and measured / inferred lengths go into
the formats that hold properties (IFC property set, 3DM user strings, JSON).
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field

from curveflow.graph.errors import InputError
from curveflow.graph.ports import Files
from curveflow.graph.spec import Input, Output, OutputPath, Params, node
from curveflow.nodes.export.geometry import export_items
from curveflow.nodes.types import Curve, Metrics, Points, Report, Skeleton, Table

_INPUTS = {
    "curves": Input((Curve, Points, Skeleton), "Curves, ordered point sequences or "
                    "skeletons to export.", many=True),
    "layers": Input(str, "One layer name per curve (default curve_<i>).", optional=True,
                    many=True),
}
_OUTPUTS = {"files": Output(Files, "The absolute path written.")}
#: the formats that hold properties also take the quality of each curve
_WITH_METRICS = {**_INPUTS, "metrics": Input(
    Metrics, "Quality of each curve against a reference (eval.deviation), one per curve "
    "or one for all: its d% and coverage go into the provenance.", optional=True,
    many=True)}
#: the figures of a Metrics value that become provenance, under the same names
_QUALITY = ("d_percent", "coverage_percent", "hausdorff")


Units = Literal["m", "mm", "cm", "km", "in", "ft", "unitless"]


class CadExportParams(Params):
    path: OutputPath = Field(description="Target file.")
    world: bool = Field(True, description="Write 2D section curves with a frame in 3D "
                                          "world coordinates (Curve.to_3d / Points.to_3d).")
    units: Units = Field("m", description="Units of the coordinates (the cloud's), "
                         "written into the file's header.")


class IfcParams(CadExportParams):
    units: Literal["m", "mm", "cm", "km"] = Field(
        "m", description="Length unit of the coordinates (the cloud's), the IFC project "
        "unit.")
    tolerance: float | None = Field(None, gt=0, description=(
        "Largest distance of the drawn polyline from its curve (units); empty = 1e-5 × "
        "the drawing's size."))


class DxfParams(CadExportParams):
    entities: Literal["both", "spline", "polyline"] = Field("both", description=(
        "'both': the exact entities (SPLINE; LINE/ARC/CIRCLE/ELLIPSE for curves made "
        "of primitives) plus a polyline copy of every curve on a '<layer>_polyline' "
        "layer that is switched off (CAD tools show the exact geometry, CloudCompare, "
        "which reads no SPLINE, the polylines); 'spline': the exact entities only; "
        "'polyline': polylines only."))
    tolerance: float | None = Field(None, gt=0, description=(
        "Largest distance of a polyline from its curve (units); empty = 1e-5 × the "
        "drawing's size."))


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


def _values(curves: Any) -> list:
    return list(curves) if isinstance(curves, list | tuple) else [curves]


def _items(curves: Any, layers: list | None, world: bool, metrics: Any = None):
    """The export items of ``curves``, each with its value's provenance (and the
    quality figures of its ``metrics``)."""
    values = _values(curves)
    return export_items(values, layers, world, _quality(metrics, len(values)))


def _quality(metrics: Any, n: int) -> list[dict[str, float]] | None:
    """Per curve, the figures of its Metrics that are provenance (d%, coverage,
    Hausdorff): one Metrics per curve, or one for all of them."""
    if metrics is None:
        return None
    ms = _values(metrics)
    if len(ms) not in (1, n):
        raise InputError(f"metrics has {len(ms)} values for {n} curves; give one per "
                         "curve or one for all")
    figures = [{k: float(m.values[k]) for k in _QUALITY if k in m.values} for m in ms]
    return figures * n if len(ms) == 1 else figures


@node("export.dxf", version="3", inputs=_INPUTS, outputs=_OUTPUTS, requires={"ezdxf": "cad"})
def export_dxf(params: DxfParams, curves: list, layers: list | None = None
               ) -> dict[str, Any]:
    """DXF (R2018) that CAD tools, LibreCAD, CloudCompare, ezdxf and dxfgrabber open:
    SPLINEs with our exact knots/control points/degree (periodic curves clamped by knot
    insertion, same geometry, CLOSED flag; rational curves with their weights), curves
    made of primitives as LINE/ARC/CIRCLE/ELLIPSE (in the section plane's OCS), plus,
    by default, polyline copies for readers without SPLINE (``entities``);
    LWPOLYLINE/POLYLINE for point sequences; one layer per section (the first level of
    a ``section::branch`` layer path), inferred stretches on ``<layer>_inferred`` with
    a dashed linetype; units, extents and limits set so viewers frame the drawing.
    Reader support: see curveflow.nodes.export.dxf."""
    from curveflow.nodes.export.dxf import write_dxf

    items = _items(curves, layers, params.world)
    return _files(write_dxf(items, params.path, params.entities, params.tolerance,
                            params.units))


@node("export.ifc", version="3", inputs=_WITH_METRICS, outputs=_OUTPUTS,
      requires={"ifcopenshell": "ifc"})
def export_ifc(params: IfcParams, curves: list, layers: list | None = None,
               metrics: list | None = None) -> dict[str, Any]:
    """IFC4: each curve piece an IfcAnnotation with a drawn polyline (Annotation) and the
    exact IfcBSplineCurveWithKnots (IfcRationalBSplineCurveWithKnots for a rational
    curve; Axis) — a curve made of primitives is one exact IfcCompositeCurve of
    IfcTrimmedCurves over IfcLine/IfcCircle/IfcEllipse instead, which viewers draw —
    in Project/Site/Building/Storey; a
    presentation layer per section (and per ``…_inferred`` layer), a CF_Provenance
    property set, georeferencing (IfcMapConversion + IfcProjectedCRS) when the scan
    carries an offset or CRS; passes ifcopenshell.validate."""
    from curveflow.nodes.export.ifc import write_ifc

    items = _items(curves, layers, params.world, metrics)
    return _files(write_ifc(items, params.path, params.units, params.tolerance))


@node("export.3dm", version="3", inputs=_WITH_METRICS, outputs=_OUTPUTS,
      requires={"rhino3dm": "rhino"})
def export_3dm(params: CadExportParams, curves: list, layers: list | None = None,
               metrics: list | None = None) -> dict[str, Any]:
    """Rhino 8 .3dm: NurbsCurves with our exact knots (periodic curves stay periodic,
    rational ones keep their weights), curves made of primitives as LineCurve/ArcCurve
    (elliptical arcs as exact rational NurbsCurves) in a PolyCurve, polylines for point
    sequences; a parent layer per section with a sublayer per
    branch (``…_inferred`` sublayers dashed), named objects with the provenance as user
    strings (the primitives' parameters and standard errors too)."""
    from curveflow.nodes.export.rhino import write_3dm

    items = _items(curves, layers, params.world, metrics)
    return _files(write_3dm(items, params.path, params.units))


@node("export.svg", version="5", inputs=_INPUTS, outputs=_OUTPUTS)
def export_svg(params: SvgParams, curves: list, layers: list | None = None
               ) -> dict[str, Any]:
    """2D SVG drawing (y up, as in the data), grouped per layer: curves made of
    primitives exactly as <path> A/L commands, B-splines of degree ≤ 3 exactly as <path>
    Bézier segments (C/Q/L, Z when closed; periodic curves clamped by knot insertion),
    point sequences as polylines/polygons, higher degrees and rational free-form curves
    sampled per_span times per knot span; inferred stretches in a dashed ``…_inferred`` group.
    3D curves are refused: export.dxf keeps them."""
    from curveflow.nodes.export.plain import write_svg

    items = _items(curves, layers, world=False)
    return _files(write_svg(items, params.path, params.per_span, params.stroke))


@node("export.json", version="3", inputs=_INPUTS, outputs=_OUTPUTS)
def export_json(params: JsonParams, curves: list, layers: list | None = None
                ) -> dict[str, Any]:
    """curveflow curve JSON (lossless): knots, control points, weights, degree, closed,
    frame and primitives (kind, parameters, standard errors) of each curve, point
    sequences and skeletons, with their inferred stretches and
    provenance."""
    from curveflow.nodes.export.plain import write_json

    items = _values(curves)
    _items(items, layers, world=False)  # validation only
    names = list(layers) if layers else [f"curve_{i}" for i in range(len(items))]
    return _files(write_json(items, names, params.path))


class ReportsParams(Params):
    path: OutputPath = Field(description="JSON file: {\"sections\": {name: report data}}.")


@node("export.reports", version="1",
      inputs={"reports": Input(Report, "Reports to write, e.g. analyze.arch's: one per "
                               "section", many=True),
              "layers": Input(str, "One layer path per report: its first level (before "
                                   "'::') names the report's entry (default: the "
                                   "report's 'section', else report_<i>)", optional=True,
                              many=True)},
      outputs={**_OUTPUTS, "report": Output(Report, "all entries: the run summary's line "
                                                    "lists each entry's type")})
def export_reports(params: ReportsParams, reports: list[Report], layers: list | None = None
                   ) -> dict[str, Any]:
    """Write reports as one JSON file (atomically), one entry per section, each the
    report's ``data``; ``report`` gathers them (its text: one line per entry)."""
    import json

    from curveflow.nodes.export.table import write_text

    if layers is not None and len(layers) != len(reports):
        raise InputError(f"export.reports: layers: one per report ({len(reports)}), got "
                         f"{len(layers)}")
    names = [str(layers[i]).split("::")[0] if layers else
             str(r.data.get("section", f"report_{i}")) for i, r in enumerate(reports)]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise InputError(f"export.reports: layers: two reports for the same section "
                         f"{twice[:3]}: give each report its own layer")
    data = {"sections": {n: dict(r.data) for n, r in zip(names, reports)}}
    path = write_text(params.path, json.dumps(data, indent=1) + "\n")
    head = "; ".join(f"{n}: {str(r.data.get('type', '?')).replace('_', ' ')}"
                     + (f" r = {r.data['radii'][0]:.4g}" if len(r.data.get("radii", [])) == 1
                        else "") for n, r in zip(names, reports))
    body = "\n".join(f"{n}: {r.text}" for n, r in zip(names, reports))
    return {"files": Files((path,)), "report": Report(data, f"{len(reports)} reports: "
                                                      f"{head}\n{body}")}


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


class LengthsParams(Params):
    path: OutputPath = Field(description="Markdown file (.md) with one row per section.")
    csv_path: OutputPath | None = Field(None, description="Also write the table as CSV here.")
    units: str = Field("m", max_length=20, description="Units of the coordinates (the "
                       "cloud's), written in the column headers.")


@node("export.lengths", version="1", inputs=_INPUTS,
      outputs={**_OUTPUTS, "report": Output(Report, "per section: measured and inferred "
                                            "length; its first line (the run summary) "
                                            "lists every section with an inferred "
                                            "stretch")})
def export_lengths(params: LengthsParams, curves: list, layers: list | None = None
                   ) -> dict[str, Any]:
    """Measured vs inferred length per section (the first level of each layer path, as
    in the DXF/IFC layers): a Markdown (and CSV) table and a Report, so a survey
    deliverable says how much of each section was inferred across a gap rather than
    measured. Lengths are those of the exported pieces."""
    from curveflow.nodes.export.lengths import lengths_text, section_lengths
    from curveflow.nodes.export.table import table_csv, table_markdown, write_text

    rows = section_lengths(_items(curves, layers, world=False))
    u = f" ({params.units})" if params.units else ""
    columns = ("section", f"measured{u}", f"inferred{u}", "inferred %", "inferred pieces")
    cells = [(r.section, round(r.measured, 4), round(r.inferred, 4),
              round(r.inferred_percent, 2), r.inferred_pieces) for r in rows]
    paths = [write_text(params.path, table_markdown(columns, cells))]
    if params.csv_path:
        paths.append(write_text(params.csv_path, table_csv(columns, cells)))
    data = {"units": params.units,
            "measured_length": sum(r.measured for r in rows),
            "inferred_length": sum(r.inferred for r in rows),
            "sections": {r.section: {"measured_length": r.measured,
                                     "inferred_length": r.inferred,
                                     "inferred_pieces": r.inferred_pieces} for r in rows}}
    return {"files": Files(tuple(paths)),
            "report": Report(data, lengths_text(rows, params.units))}
