"""Plot nodes: a result over its input cloud, and a grid of results for comparison."""

from __future__ import annotations

from typing import Any

from pydantic import Field

from curveflow.graph.ports import Files
from curveflow.graph.spec import Input, Output, OutputPath, Params, node
from curveflow.nodes.types import Curve, Metrics, Points, Skeleton

_GEOMETRY = (Points, Curve, Skeleton)


class OverlayParams(Params):
    path: OutputPath = Field("overlay.png", description="PNG file to write.")
    title: str = Field("", description="Figure title (the metrics are added below it).")
    width: int = Field(1200, ge=200, le=8000, description="Image width (pixels).")
    height: int = Field(900, ge=200, le=8000, description="Image height (pixels).")
    dpi: int = Field(100, ge=50, le=600, description="Resolution (dots per inch).")
    cmap: str = Field("viridis", description="Matplotlib colour map of the deviation.")


@node("plot.overlay", version="1",
      inputs={"input": Input(Points, "the (noisy) input cloud"),
              "result": Input(_GEOMETRY, "the fitted curve / smoothed points / skeleton"),
              "reference": Input(_GEOMETRY, "ground truth, drawn dashed", optional=True),
              "metrics": Input(Metrics, "quality figures shown in the title", optional=True)},
      outputs={"files": Output(Files, "the PNG written")},
      requires={"matplotlib": "plot"})
def overlay(params: OverlayParams, input: Points, result: Any, reference: Any = None,
            metrics: Metrics | None = None) -> dict[str, Any]:
    """Draw the result over its input cloud as a PNG.

    Input light grey (≤ 50k points), result coloured by its distance to the reference
    (or, without one, to the nearest input point) with a colour bar, reference thin
    dashed; 2D: one view, 3D: plan, elevation and section views. Written atomically.
    """
    from curveflow.nodes.plot.overlay import save_overlay

    path = save_overlay(params.path, input, result, reference, metrics, params.title,
                        params.width, params.height, params.dpi, params.cmap)
    return {"files": Files((path,))}


class GridParams(Params):
    path: OutputPath = Field("grid.png", description="PNG file to write.")
    title: str = Field("", description="Figure title.")
    columns: int = Field(4, ge=1, le=50, description=(
        "Panels per row; results are laid out row-major (rows = distribution types, "
        "columns = methods for the paper's Figure 7)."))
    panel: int = Field(320, ge=100, le=2000, description="Panel size (pixels, square).")
    dpi: int = Field(100, ge=50, le=600, description="Resolution (dots per inch).")
    cmap: str = Field("viridis", description="Matplotlib colour map of the deviation.")


@node("plot.grid", version="1",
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

    Each panel: its input cloud, its result coloured by deviation (one shared scale)
    and its reference dashed, titled with its label and metrics. Written atomically.
    """
    from curveflow.nodes.plot.overlay import save_grid

    path = save_grid(params.path, inputs, results, references, labels, metrics,
                     params.columns, params.title, params.panel, params.dpi, params.cmap)
    return {"files": Files((path,))}
