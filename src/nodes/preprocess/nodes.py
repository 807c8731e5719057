"""Resolution, ordering and resampling of curve-like clouds."""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pydantic import Field

from curveflow.graph.errors import InputError
from curveflow.graph.spec import Input, Output, Params, node
from curveflow.nodes.geometry import resample_polyline
from curveflow.nodes.geometry import resolution as _resolution
from curveflow.nodes.preprocess.order import order_points
from curveflow.nodes.types import Curve, Points


@node("preprocess.resolution", version="1", inputs={"points": Input(Points, "a cloud")},
      outputs={"value": Output(float, "mean nearest-neighbour distance (cloud units)")})
def resolution(params: Params, points: Points) -> dict[str, Any]:
    """Point-cloud resolution: the mean nearest-neighbour distance over distinct points,
    the paper's guide for every neighbourhood size."""
    return {"value": _resolution(points.xyz)}


class OrderParams(Params):
    closed: Literal["auto", "open", "closed"] = Field(
        "auto", description="Detect whether the curve closes, or force it.")
    k: int = Field(8, ge=3, le=64, description="Neighbours per point in the kNN graph.")


@node("preprocess.order", version="1",
      inputs={"points": Input(Points, "unordered curve-like cloud")},
      outputs={"points": Output(Points, "the same points in curve order")})
def order(params: OrderParams, points: Points) -> dict[str, Any]:
    """Sequence an unordered open or closed curve-like cloud (kNN graph → minimum
    spanning tree → its longest path, smoothed; every point projected onto it and sorted),
    so ordered-only methods such as method.normal_vector can run on it."""
    forced = {"auto": None, "open": False, "closed": True}[params.closed]
    idx, closed = order_points(points.xyz, forced, params.k)
    return {"points": points.take(idx, ordered=True, closed=closed)}


class ResampleParams(Params):
    count: int | None = Field(None, ge=2, description="Number of output points.")
    spacing: float | None = Field(None, gt=0, description="Target arc-length step "
                                  "(cloud units); used when count is not given.")


@node("preprocess.resample", version="2",
      inputs={"points": Input((Points, Curve), "ordered points or a curve")},
      outputs={"points": Output(Points, "uniformly spaced ordered points")})
def resample(params: ResampleParams, points: Points | Curve) -> dict[str, Any]:
    """Uniform arc-length spacing along an ordered polyline or a curve (a curve is
    sampled exactly at equal arc-length steps, as curve.sample does). Give ``count`` or
    ``spacing``; with neither, the input's point count is kept (200 for a curve)."""
    if isinstance(points, Curve):
        from curveflow.nodes.fit.bspline import sample_curve

        count, spacing = params.count, None if params.count else params.spacing
        xyz = sample_curve(points, count=count or (None if spacing else 200), spacing=spacing)
        return {"points": Points(xyz, True, points.closed, {}, points.frame, points.meta)}
    else:
        if not points.ordered:
            raise InputError("preprocess.resample needs ordered points: run "
                             "preprocess.order first")
        dense, closed, frame, meta = points.xyz, points.closed, points.frame, points.meta
    count, spacing = params.count, None if params.count else params.spacing
    if count is None and spacing is None:
        count = len(dense)
    xyz = resample_polyline(dense, count=count, spacing=spacing, closed=closed)
    return {"points": Points(np.asarray(xyz), True, closed, {}, frame, meta)}
