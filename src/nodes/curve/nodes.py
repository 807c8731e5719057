"""Curve nodes over :mod:`.differential` (attributes inside the domain) and :mod:`.extend`
(extrapolation outside it): the paper's Table 3 d and e."""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Literal

import numpy as np
from pydantic import Field, model_validator

from curveflow.graph.errors import InputError
from curveflow.graph.spec import Input, Output, Params, node
from curveflow.nodes.curve.differential import CurveAttributes, curve_attributes, sample_count
from curveflow.nodes.curve.extend import extend_curve
from curveflow.nodes.fit.bspline import sample_parameters
from curveflow.nodes.types import Curve, Points, Table, provenance


class AttributesParams(Params):
    count: int | None = Field(None, ge=2, le=1_000_000, description=(
        "Number of sample points per curve at equal arc-length steps (open: both ends; "
        "closed: the seam once). Empty (and no spacing): 8 per knot span and at least "
        "100 steps along the length."))
    spacing: float | None = Field(None, gt=0, description=(
        "Arc-length step between samples (curve units, m) instead of count; adjusted to "
        "divide each curve's length exactly."))

    @model_validator(mode="after")
    def _one_of(self) -> AttributesParams:
        if self.count is not None and self.spacing is not None:
            raise ValueError("give count or spacing, not both")
        return self


def _columns(dim: int) -> tuple[str, ...]:
    axes = "xyz"[:dim]
    extra = ("signed_curvature",) if dim == 2 else ("torsion",)
    return ("curve", "u", "s", *axes, *(f"t{a}" for a in axes), *(f"n{a}" for a in axes),
            "curvature", *extra)


def _cells(a: np.ndarray) -> list:
    """Floats as JSON cells (NaN → empty)."""
    return [None if not np.isfinite(v) else float(v) for v in a]


def _rows(i: int, at: CurveAttributes, dim: int) -> list[tuple]:
    """Table rows of one curve's attributes in a table of ``dim`` dimensions (2D rows
    of a 3D table leave z, tz, nz and torsion empty, and lose signed curvature)."""
    d = at.points.shape[1]

    def vec(v: np.ndarray) -> list[list]:
        cols = [_cells(v[:, k]) for k in range(d)]
        return cols + [[None] * len(v)] * (dim - d)

    extra = at.signed_curvature if dim == 2 else at.torsion
    cols = [[i] * len(at.u), _cells(at.u), _cells(at.arc_length), *vec(at.points),
            *vec(at.tangent), *vec(at.normal), _cells(at.curvature),
            _cells(extra) if extra is not None else [None] * len(at.u)]
    return list(zip(*cols))


def _points(curve: Curve, at: CurveAttributes) -> Points:
    attrs = {"u": at.u, "arc_length": at.arc_length, "tangent": at.tangent,
             "normal": at.normal, "curvature": at.curvature}
    if at.signed_curvature is not None:
        attrs["signed_curvature"] = at.signed_curvature
    if at.torsion is not None:
        attrs["torsion"] = at.torsion
    return Points(at.points, ordered=True, closed=curve.closed, attributes=attrs,
                  frame=curve.frame, meta=provenance(curve.meta, "curve.attributes"))


@node("curve.attributes", version="1",
      inputs={"curves": Input(Curve, "a curve or a list of curves", many=True)},
      outputs={"points": Output(Points, "per curve: ordered sample points with the "
                                "attributes u, arc_length, tangent, normal, curvature and "
                                "signed_curvature (2D) or torsion (3D)", many=True),
               "table": Output(Table, "every sample of every curve: curve (index), u, s, "
                               "x y [z], tx ty [tz], nx ny [nz], curvature and "
                               "signed_curvature (2D) or torsion (3D)")})
def attributes(params: AttributesParams, curves: list[Curve] | Curve) -> dict[str, Any]:
    """Differential attributes along each curve (paper Table 3 d): unit tangent T,
    principal normal N (towards the centre of curvature), curvature κ = |C'×C''|/|C'|³,
    torsion τ = (C'×C'')·C'''/|C'×C''|² (3D) and arc length s from the curve's start, at
    points at equal arc-length steps. Exact: from the spline's (or NURBS's) own
    derivatives, not finite differences. On a straight stretch (κ·L ≤ 1e-9) κ = τ = 0
    and N is the left normal (2D) or zero (3D). Units: s in curve units, κ and τ in
    1 / curve units. The points go to io.write_points (CSV columns per attribute),
    plot.overlay or eval nodes; the table to export.table."""
    items = list(curves) if isinstance(curves, list | tuple) else [curves]
    dim = max((c.dim for c in items), default=2)
    points, rows = [], []
    for i, c in enumerate(items):
        if params.spacing is not None:
            u = sample_parameters(c, spacing=params.spacing)
        else:
            u = sample_parameters(c, count=params.count or sample_count(c))
        at = curve_attributes(c, u)
        points.append(_points(c, at))
        rows += _rows(i, at, dim)
    return {"points": points, "table": Table(_columns(dim), tuple(rows))}


class ExtendParams(Params):
    length: float | None = Field(None, gt=0, description=(
        "Length added at each chosen end (curve units, m). Empty: `fraction` of the "
        "curve's length."))
    fraction: float = Field(0.1, gt=0, le=10, description=(
        "Length added at each chosen end as a fraction of the curve's length (used when "
        "`length` is empty)."))
    ends: Literal["both", "start", "end"] = Field("both", description=(
        "Which ends to prolong: the curve's start (its lowest parameter), its end, or "
        "both."))


@node("curve.extend", version="1",
      inputs={"curve": Input(Curve, "an open curve")},
      outputs={"curve": Output(Curve, "the curve prolonged, the added parts marked "
                               "inferred")})
def extend(params: ExtendParams, curve: Curve) -> dict[str, Any]:
    """Prolong an open curve past its ends (paper Table 3 e: extrapolated shape; an arch
    whose springing is hidden behind a wall, a crack running on under plaster) by
    ``length`` (or ``fraction`` of its length), each end along its osculating helix —
    the circle (2D), helix (3D) or line with the end's point, tangent, curvature and
    torsion — joined G2 (C² for degree ≥ 3) as one B-spline that is unchanged where it
    was measured. The added parameter intervals are marked inferred, so plots dash them
    and the exporters put them on the ``…_inferred`` layers. A closed curve is
    refused."""
    if curve.closed:
        raise InputError("curve.extend: the curve is closed; only an open curve has ends "
                         "to prolong")
    add = params.length if params.length is not None else params.fraction * curve.length()
    start = add if params.ends in ("both", "start") else 0.0
    end = add if params.ends in ("both", "end") else 0.0
    out = extend_curve(curve, start=start, end=end)
    return {"curve": replace(out, meta=provenance(curve.meta, "curve.extend"))}
