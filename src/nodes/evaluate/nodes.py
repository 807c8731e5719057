"""Quality against ground truth, and the comparative-study table."""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field

from curveflow.graph.errors import InputError
from curveflow.graph.spec import Input, Output, Params, node
from curveflow.nodes.evaluate.deviation import deviation as _deviation
from curveflow.nodes.types import Curve, Metrics, Points, Skeleton, Table

Geometry = (Points, Curve, Skeleton)


def as_polylines(value: Points | Curve | Skeleton,
                 samples: int = 4000) -> tuple[np.ndarray, list[np.ndarray] | None]:
    """(points, polylines or None) of a geometry value; closed polylines repeat their
    first vertex; unordered points have no polyline."""
    if isinstance(value, Curve):
        pts = value.sample(max(samples, 20 * len(value.control)))
        return pts, [np.vstack([pts, pts[:1]]) if value.closed else pts]
    if isinstance(value, Skeleton):
        lines = [b for b in value.branches if len(b) >= 2]
        return value.points(), lines or None
    if value.ordered and len(value) >= 2:
        line = np.vstack([value.xyz, value.xyz[:1]]) if value.closed else value.xyz
        return value.xyz, [line]
    return value.xyz, None


class DeviationParams(Params):
    method: str = Field("", description="Name of the method that produced the result "
                        "(goes into the table).")


@node("eval.deviation", version="1",
      inputs={"result": Input(Geometry, "what a method produced"),
              "reference": Input(Geometry, "the known true curve"),
              "input": Input(Points, "the noisy cloud the result came from"),
              "label": Input(str, "case label, e.g. 'open/2D'", optional=True),
              "stats": Input(Metrics, "run statistics of the method (seconds)",
                             optional=True)},
      outputs={"metrics": Output(Metrics, "G, B, d%, R, coverage%, Hausdorff, Chamfer")})
def deviation(params: DeviationParams, result: Any, reference: Any, input: Points,
              label: str | None = None, stats: Metrics | None = None) -> dict[str, Any]:
    """The paper's noise reduction d% = (1 − G/B)·100 (G: mean distance of the result to
    the reference, B: of the noisy input), plus coverage% = (1 − R/B)·100 with R the mean
    distance from the reference to the result (catches shrinkage and lost ends or
    branches, which d% rewards), Hausdorff and Chamfer distances. A Curve is sampled
    densely; ordered Points and Skeleton branches are measured as polylines."""
    res_pts, res_lines = as_polylines(result)
    ref_pts, ref_lines = as_polylines(reference)
    if ref_lines is None:
        ref_lines = [ref_pts[i:i + 1].repeat(2, axis=0) for i in range(len(ref_pts))]
    if len(res_pts) == 0:
        raise InputError("the result is empty: the method produced no points")
    values = _deviation(res_pts, ref_lines, input.xyz, res_lines)
    if stats is not None and "seconds" in stats.values:
        values["seconds"] = float(stats.values["seconds"])
    tags = {"case": label or "", "method": params.method}
    return {"metrics": Metrics(values, f"{label or ''} {params.method}".strip(), tags)}


COLUMNS = ("case", "method", "d_percent", "coverage_percent", "hausdorff", "chamfer",
           "seconds")


class TableParams(Params):
    digits: int = Field(4, ge=0, le=12, description="Significant digits kept for numbers.")


@node("eval.table", version="1",
      inputs={"metrics": Input(Metrics, "metrics of every case and method", many=True)},
      outputs={"table": Output(Table, "one row per metrics item")})
def table(params: TableParams, metrics: list[Metrics]) -> dict[str, Any]:
    """Collect metrics into a table: case, method, d%, coverage%, Hausdorff, Chamfer,
    seconds (empty when unknown). Rows keep the input order."""
    rows = []
    for m in metrics:
        nums = [m.values.get(c) for c in COLUMNS[2:]]
        nums = [None if v is None else float(f"{v:.{params.digits}g}") for v in nums]
        rows.append((m.tags.get("case", m.label), m.tags.get("method", ""), *nums))
    return {"table": Table(COLUMNS, tuple(rows))}


@node("eval.stats_sum", version="1",
      inputs={"a": Input(Metrics, "stats of the first step"),
              "b": Input(Metrics, "stats of the next step")},
      outputs={"stats": Output(Metrics, "stats of both steps: seconds added")})
def stats_sum(params: Params, a: Metrics, b: Metrics) -> dict[str, Any]:
    """Run statistics of a two-step chain (e.g. Trend → Gravity): seconds add up; chain
    longer chains by feeding the output in again."""
    from curveflow.nodes.evaluate.stats import sum_stats

    return {"stats": sum_stats(a, b)}
