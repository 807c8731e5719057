"""Nodes over :mod:`curveflow.nodes.fit.bspline`: B-spline fitting of ordered points or
skeleton branches, and sampling a curve back into points."""

from __future__ import annotations

import time
from typing import Any, Literal

import numpy as np
from pydantic import Field, model_validator

from curveflow.graph.spec import Input, Output, Params, node
from curveflow.nodes.evaluate.stats import run_stats
from curveflow.nodes.fit.bspline import fit_bspline, sample_curve
from curveflow.nodes.preprocess.polyline import remove_consecutive_duplicates
from curveflow.nodes.types import Curve, Metrics, Points, Skeleton


class FitBSplineParams(Params):
    degree: int = Field(3, ge=1, le=5, description="Spline degree (3 = cubic).")
    n_control: int | None = Field(None, ge=2, description=(
        "Number of control points (closed: distinct ones), ≥ degree + 1. Default: "
        "min(n/4, length/(4σ)), capped at 300; the smoothing penalty, not this number, "
        "sets the smoothness in 'auto'. With tolerance: the largest number tried."))
    tolerance: float | None = Field(None, gt=0, description=(
        "Max distance of every point from the curve (cloud units, m): the fewest control "
        "points meeting it are used. Practical: ≥ 4 × the noise; unset: no such bound."))
    smoothing: Literal["auto", "lsq"] = Field("auto", description=(
        "'auto': penalised least squares with the weight chosen by GCV (by C_p when "
        "noise is given); 'lsq': plain least squares on n_control control points."))
    noise: float | None = Field(None, ge=0, description=(
        "σ of the scatter across the curve (cloud units, per normal direction); unset: "
        "estimated from the points."))
    closed: bool | None = Field(None, description=(
        "Fit a closed (periodic) curve; unset: Points.closed. Skeleton inputs: ignored "
        "(a branch whose two ends are the same node is closed)."))

    @model_validator(mode="after")
    def _enough_control(self) -> FitBSplineParams:
        if self.n_control is not None and self.n_control < self.degree + 1:
            raise ValueError(f"n_control must be ≥ degree + 1 = {self.degree + 1} "
                             f"(got {self.n_control})")
        return self


def _fit(xyz: Any, closed: bool, degree: int, params: FitBSplineParams) -> Curve:
    return fit_bspline(xyz, closed=closed, degree=degree, n_control=params.n_control,
                       tolerance=params.tolerance, noise=params.noise,
                       smoothing=params.smoothing)


def _as_skeleton(curves: list[Curve], source: Points | Skeleton) -> Skeleton:
    """The fitted curves sampled densely, as one Skeleton item (keeps the source
    skeleton's nodes and connectivity), so one case stays one item downstream."""
    lines = []
    for c in curves:
        pts = sample_curve(c, count=max(400, 10 * len(c.control)))
        lines.append(np.vstack([pts, pts[:1]]) if c.closed else pts)
    if isinstance(source, Skeleton):
        return Skeleton(source.nodes, tuple(lines), source.edges)
    (line,) = lines
    if curves[0].closed:
        return Skeleton(line[:1], (line,), np.array([[0, 0]]))
    return Skeleton(np.vstack([line[0], line[-1]]), (line,), np.array([[0, 1]]))


@node("fit.bspline", version="2",
      inputs={"points": Input((Points, Skeleton), "ordered points (one curve) or a "
                              "skeleton (one curve per branch)")},
      outputs={"curves": Output(Curve, "fitted B-spline curves (one for Points)", many=True),
               "skeleton": Output(Skeleton, "the same curves densely sampled, as one "
                                  "skeleton (one item per input, for evaluation)"),
               "stats": Output(Metrics, "run statistics: seconds, n_in, n_out")})
def fit_bspline_node(params: FitBSplineParams, points: Points | Skeleton) -> dict[str, Any]:
    """Fit smoothing B-spline curves (paper §3.1: the continuous curve after the
    point-set methods): P-spline with GCV-chosen smoothing, open or periodic.

    Points must be ordered (a sequence along the curve); the curve keeps their plane
    frame. A Skeleton gives one curve per branch; a branch with fewer than degree + 1
    distinct vertices gets the highest degree it supports (a 2-vertex branch: a line).
    """
    t0 = time.perf_counter()
    curves = _fit_curves(params, points)
    n_in = len(points) if isinstance(points, Points) else len(points.points())
    return {"curves": curves, "skeleton": _as_skeleton(curves, points),
            "stats": run_stats(t0, n_in, sum(len(c.control) for c in curves))}


def _fit_curves(params: FitBSplineParams, points: Points | Skeleton) -> list[Curve]:
    if isinstance(points, Skeleton):
        curves = []
        for i, (branch, (a, b)) in enumerate(zip(points.branches, points.edges)):
            closed = bool(a == b)
            distinct = len(remove_consecutive_duplicates(branch, closed))
            if distinct < 2:
                raise ValueError(f"fit.bspline: skeleton branch {i} has fewer than 2 "
                                 f"distinct vertices; clean the skeleton first")
            try:
                curves.append(_fit(branch, closed, min(params.degree, distinct - 1), params))
            except ValueError as err:
                raise ValueError(f"fit.bspline: skeleton branch {i}: {err}") from None
        return curves
    if not points.ordered:
        raise ValueError("fit.bspline needs ordered points (a sequence along the curve, "
                         f"got {points.summary()}); run preprocess.order first")
    closed = points.closed if params.closed is None else params.closed
    try:
        curve = _fit(points.xyz, closed, params.degree, params)
    except ValueError as err:
        raise ValueError(f"fit.bspline: {err}") from None
    return [Curve(curve.knots, curve.control, curve.degree, curve.closed, points.frame)]


class CurveSampleParams(Params):
    count: int = Field(100, ge=2, description=(
        "Number of points at equal arc-length steps (open: both ends included; closed: "
        "the seam not doubled)."))
    spacing: float | None = Field(None, gt=0, description=(
        "Arc-length step (cloud units, m) instead of count; adjusted to divide the "
        "length exactly."))


@node("curve.sample", version="1",
      inputs={"curve": Input(Curve)},
      outputs={"points": Output(Points, "ordered points on the curve")})
def curve_sample(params: CurveSampleParams, curve: Curve) -> dict[str, Any]:
    """Sample a curve at equal arc-length steps into ordered points (closed flag and
    plane frame from the curve); points lie exactly on the curve."""
    if params.spacing is not None:
        xyz = sample_curve(curve, spacing=params.spacing)
    else:
        xyz = sample_curve(curve, count=params.count)
    return {"points": Points(xyz, ordered=True, closed=curve.closed, frame=curve.frame)}
