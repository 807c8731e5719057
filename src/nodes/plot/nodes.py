"""Plot nodes: a result over its input cloud, and a grid of results for comparison."""

from __future__ import annotations

from typing import Any

from pydantic import Field

from curveflow.graph.ports import Files
from curveflow.graph.spec import Input, Output, OutputPath, Params, node
from curveflow.nodes.types import Curve, Metrics, Points, Skeleton

_GEOMETRY = (Points, Curve, Skeleton)
_UNITS = Field("m", max_length=20, description=(
    "Units of the coordinates (the cloud's), written on the colour bar and scale bars."))


class OverlayParams(Params):
    path: OutputPath = Field("overlay.png", description="PNG file to write.")
    title: str = Field("", description="Figure title (the metrics are added below it).")
    width: int = Field(1200, ge=200, le=8000, description="Image width (pixels).")
    height: int | None = Field(None, ge=200, le=8000, description=(
        "Image height (pixels); empty: from the drawing's aspect, so it fills the image."))
    dpi: int = Field(100, ge=50, le=600, description="Resolution (dots per inch).")
    cmap: str = Field("viridis", description="Matplotlib colour map of the distances.")
    units: str = _UNITS
    comb: bool = Field(False, description=(
        "Draw the result curve's curvature comb: teeth along the normal, on the convex "
        "side, length ∝ curvature, the longest 12 % of the drawing (a Curve result "
        "only)."))


@node("plot.overlay", version="3",
      inputs={"input": Input(Points, "the (noisy) input cloud"),
              "result": Input(_GEOMETRY, "the fitted curve / smoothed points / skeleton, or a "
                              "list of them (drawn together)", many=True),
              "reference": Input(_GEOMETRY, "ground truth, drawn dashed", optional=True),
              "metrics": Input(Metrics, "quality figures shown in the title", optional=True)},
      outputs={"files": Output(Files, "the PNG written")},
      requires={"matplotlib": "plot"})
def overlay(params: OverlayParams, input: Points, result: Any, reference: Any = None,
            metrics: Metrics | None = None) -> dict[str, Any]:
    """Draw the result over its input cloud as a PNG: the cloud coloured by each
    point's distance to the result (colour bar in ``units``), the result red (dashed
    where inferred; a list of results is drawn together), the reference dashed black, a
    legend. 2D data in its plane; 3D data in the cloud's best-fit plane, with a side
    view when the cloud is not flat.
    With ``comb``, the curve's curvature comb (κ from the spline's exact derivatives).
    Written atomically."""
    from curveflow.nodes.plot.overlay import save_overlay

    path = save_overlay(params.path, input, result, reference, metrics, params.title,
                        params.width, params.height, params.dpi, params.cmap, params.units,
                        params.comb)
    return {"files": Files((path,))}


class GridParams(Params):
    path: OutputPath = Field("grid.png", description="PNG file to write.")
    title: str = Field("", description="Figure title.")
    columns: int = Field(4, ge=1, le=50, description=(
        "Panels per row; results are laid out row-major (rows = methods, columns = "
        "distribution types for the paper's Figure 7)."))
    panel: int = Field(320, ge=100, le=2000, description="Panel size (pixels, square).")
    dpi: int = Field(100, ge=50, le=600, description="Resolution (dots per inch).")
    units: str = _UNITS
    row_labels: list[str] = Field(default_factory=list, description=(
        "A header per row; empty: the metrics' 'method' tags when each row has one."))
    column_labels: list[str] = Field(default_factory=list, description=(
        "A header per column; empty: the metrics' 'case' tags when each column has one."))


@node("plot.grid", version="2",
      inputs={"inputs": Input(Points, "input cloud per result (or one for all)", many=True),
              "results": Input(_GEOMETRY, "results, row-major", many=True),
              "references": Input(_GEOMETRY, "reference per result (or one for all)",
                                  optional=True, many=True),
              "labels": Input(str, "panel labels", optional=True, many=True),
              "metrics": Input(Metrics, "metrics per panel", optional=True, many=True)},
      outputs={"files": Output(Files, "the PNG written")},
      requires={"matplotlib": "plot"})
def grid(params: GridParams, inputs: list[Points], results: list[Any],
         references: list[Any] | None = None, labels: list[str] | None = None,
         metrics: list[Metrics] | None = None) -> dict[str, Any]:
    """One PNG with a grid of small panels (comparative study, cf. the paper's Fig. 7).

    Each panel: its input cloud grey, its result red (dashed where inferred), its
    reference dashed black, 3D panels in their cloud's best-fit plane, a scale bar, a
    one-line title of its metrics (and inferred length); row and column headers when
    the panels form a methods × cases table; one legend. Written atomically.
    """
    from curveflow.nodes.plot.grid import save_grid

    path = save_grid(params.path, inputs, results, references, labels, metrics,
                     params.columns, params.title, params.panel, params.dpi, params.units,
                     params.row_labels, params.column_labels)
    return {"files": Files((path,))}
