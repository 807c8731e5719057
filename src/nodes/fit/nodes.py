"""Nodes over :mod:`curveflow.nodes.fit.bspline`: B-spline fitting of ordered points or
skeleton branches, and sampling a curve back into points."""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any, Literal

import numpy as np
from pydantic import Field, model_validator

from curveflow.graph.errors import InputError
from curveflow.graph.spec import Input, Output, Params, node
from curveflow.nodes.evaluate.stats import run_stats
from curveflow.nodes.fit.bspline import fit_bspline, fit_skeleton, sample_curve, sample_parameters
from curveflow.nodes.types import Curve, Metrics, Points, Skeleton, provenance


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
        "'auto': penalised least squares with the weight chosen by C_p (noise given, "
        "or measured along the curve where it varies) or GCV; 'lsq': plain least "
        "squares on n_control control points."))
    noise: float | None = Field(None, ge=0, description=(
        "σ of the scatter across the curve (cloud units, per normal direction); unset: "
        "estimated from the points."))
    closed: bool | None = Field(None, description=(
        "Fit a closed (periodic) curve; unset: Points.closed. Skeleton inputs: ignored "
        "(a branch whose two ends are the same node is closed)."))
    corner_angle: float | None = Field(30.0, gt=0, lt=180, description=(
        "Skeleton inputs: split branches at vertices turning more than this many degrees "
        "(angular joints) and fit each piece, so corners stay sharp; empty = never split."))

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


def _sample_counts(curves: list[Curve]) -> list[int]:
    """Samples of each curve in :func:`_as_skeleton`: N = Σ_c max(400, 10·m_c) in all
    (m_c control points), shared in proportion to the curves' lengths L_c,
    count_c = max(8, round(N·L_c / Σ L)): one sampling density along all of them (one
    curve: max(400, 10·m) as before).

    A skeleton is read as its vertices (eval.deviation's G is their mean distance to
    the truth), so a fixed count per curve gave a short piece as many samples as a
    long one, and its error the weight of the whole: a Trend skeleton split by
    fit.bspline's corner test at a hook 0.02 from a sparse end (variable_density/2D
    σ = 0.01, n = 800, fresh seed 84743) put 400 of its 800 samples on that 4-control-
    point piece, d% 10.7 for curves that score 60.5 sampled evenly."""
    budget = [max(400, 10 * len(c.control)) for c in curves]
    if len(curves) < 2:
        return budget
    lengths = np.array([c.length() for c in curves])
    total = float(lengths.sum())
    if not total > 0:
        return budget
    return [max(8, round(sum(budget) * float(L) / total)) for L in lengths]


def _as_skeleton(curves: list[Curve]) -> Skeleton:  # frame: that of the curves
    """The fitted curves sampled densely, as one Skeleton item (curve ends that coincide
    share a node), so one case stays one item downstream. The ends of the curves'
    inferred intervals are vertices too, and a segment inside an interval is flagged
    inferred, so the skeleton's inferred length is the curves' (to the sampling)."""
    lines, nodes, edges, flags = [], [], [], []

    def node_of(p: np.ndarray) -> int:
        for j, q in enumerate(nodes):
            if np.array_equal(p, q):
                return j
        nodes.append(p)
        return len(nodes) - 1

    for c, count in zip(curves, _sample_counts(curves)):
        u = sample_parameters(c, count=count)
        u = np.unique(np.concatenate([u, np.clip(c.inferred.ravel(), *c.domain)]))
        pts = c.evaluate(u)
        if c.closed:
            if u[-1] >= c.domain[1]:  # an interval ending at the seam: the seam is vertex 0
                u, pts = u[:-1], pts[:-1]
            lines.append(np.vstack([pts, pts[:1]]))
            u = np.append(u, c.domain[1])
            a = node_of(pts[0])
            edges.append((a, a))
        else:
            lines.append(pts)
            edges.append((node_of(pts[0]), node_of(pts[-1])))
        flags.append(c.is_inferred((u[:-1] + u[1:]) / 2))
    return Skeleton(np.array(nodes), tuple(lines), np.array(edges, dtype=np.int64),
                    curves[0].frame, flags if any(f.any() for f in flags) else (),
                    curves[0].meta)


@node("fit.bspline", version="8",
      inputs={"points": Input((Points, Skeleton), "ordered points (one curve) or a "
                              "skeleton (one curve per branch)"),
              "label": Input(str, "a name for these curves (e.g. the section label)",
                             optional=True)},
      outputs={"curves": Output(Curve, "fitted B-spline curves (one for Points)", many=True),
               "skeleton": Output(Skeleton, "the same curves densely sampled, as one "
                                  "skeleton (one item per input, for evaluation)"),
               "layers": Output(str, "a layer path per curve: the label (or 'curve'), "
                                "with ::<i> (a sublayer per branch) when there are "
                                "several", many=True),
               "stats": Output(Metrics, "run statistics: seconds, n_in, n_out, "
                               "measured_length and inferred_length (cloud units), "
                               "n_outliers (points left out of the fit as spikes)")})
def fit_bspline_node(params: FitBSplineParams, points: Points | Skeleton,
                     label: str | None = None) -> dict[str, Any]:
    """Fit smoothing B-spline curves (paper §3.1: the continuous curve after the
    point-set methods): P-spline with the smoothing chosen by C_p or GCV, open or
    periodic.

    Points must be ordered (a sequence along the curve); the curve keeps their plane
    frame. A Skeleton gives one curve per branch (split at corners, see
    ``corner_angle``); a branch with fewer than degree + 1 distinct vertices gets the
    highest degree it supports (a 2-vertex branch: a line), and a branch that is a single
    point is skipped. Each curve's ``meta["sigma"]`` is the σ̂ of the points it was
    fitted to (the ``noise`` param when given; for a skeleton, that of its branch's
    vertices), so analyze.arch holds a free-form curve to its noise. Spikes of ordered
    Points (points the scan put off the curve) are left out of the fit
    (``fit_bspline``'s step 5; a skeleton's vertices are all fitted);
    ``stats["n_outliers"]`` counts them.
    """
    t0 = time.perf_counter()
    meta = provenance(points.meta, "fit.bspline", section=label)
    fitted = _fit_curves(params, points)
    curves = [Curve(c.knots, c.control, c.degree, c.closed, c.frame, c.inferred,
                    {**meta, "sigma": c.meta["sigma"]} if "sigma" in c.meta else meta)
              for c in fitted]
    n_in = len(points) if isinstance(points, Points) else len(points.points())
    name = label or "curve"
    layers = [name] if len(curves) == 1 else [f"{name}::{i}" for i in range(len(curves))]
    inferred = sum(c.inferred_length() for c in curves)
    total = sum(c.length() for c in curves)
    return {"curves": curves, "skeleton": _as_skeleton(curves), "layers": layers,
            "stats": run_stats(t0, n_in, sum(len(c.control) for c in curves),
                               measured_length=total - inferred, inferred_length=inferred,
                               n_outliers=sum(c.meta.get("outliers", 0) for c in fitted))}


def _fit_curves(params: FitBSplineParams, points: Points | Skeleton) -> list[Curve]:
    if isinstance(points, Skeleton):
        curves = fit_skeleton(points.branches, points.edges, degree=params.degree,
                              corner_angle=params.corner_angle, inferred=points.inferred,
                              n_control=params.n_control, tolerance=params.tolerance,
                              noise=params.noise, smoothing=params.smoothing)
        return [replace(c, frame=points.frame) for c in curves]
    if not points.ordered:
        raise InputError("fit.bspline needs ordered points (a sequence along the curve, "
                         f"got {points.summary()}); run preprocess.order first")
    closed = points.closed if params.closed is None else params.closed
    try:
        curve = _fit(points.xyz, closed, params.degree, params)
    except InputError as err:
        raise InputError(f"fit.bspline: {err}") from err
    return [replace(curve, frame=points.frame)]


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
