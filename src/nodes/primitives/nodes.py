"""The ``fit.primitives`` node: lines, circular arcs and elliptical arcs fitted to each
branch of a section, as exact rational B-splines that carry the primitives.

Choices (the paper leaves them open):

- **Order.** Unordered points are put in curve order by the existing
  :func:`~curveflow.nodes.preprocess.order.order_points` (what ``preprocess.order``
  runs); a Skeleton's branches are fitted each as it is.
- **Noise.** σ̂ per branch from :func:`~curveflow.nodes.fit.bspline.estimate_noise` (the
  estimate ``fit.bspline`` uses) unless ``noise`` is given. A Skeleton's branches are
  already smoothed, so their own scatter underestimates the cloud's: give ``noise`` (the
  cloud's σ̂, e.g. ``analyze.cloud``'s ``noise``) when fitting a skeleton.
- **Plane.** 2D points are fitted in their plane and keep their frame (as
  ``fit.bspline`` does). 3D points are fitted in their best plane (PCA) when they lie in
  it within the noise — RMS distance to it ≤ 2 σ̂, the test ``analyze.cloud`` uses —
  and the curves are returned in world coordinates (3D control points, the pieces'
  points mapped and their ``plane`` recorded, :meth:`~curveflow.nodes.types.Curve.
  to_3d`); otherwise InputError: a line, arc or ellipse is a planar curve.
- **Rival** (auto.fit's comparison): given the free-form curves the primitives will be
  compared with, a branch is given up — skipped, with the reason in the report, no
  error — when its 3D points leave their plane systematically
  (:func:`~curveflow.nodes.primitives.select.plane_departure`), are not planar within
  the noise, or when the first chain already fits worse than the rival or folds back
  over the points unmended (:func:`~curveflow.nodes.primitives.select.fit_primitives`).
- **Closed** sections (a column, a pier, a rib loop: ``closed``, or else
  ``Points.closed``, or the loop :func:`~curveflow.nodes.preprocess.order.order_points`
  finds in the points, ordered or not — a stored order is often not flagged, and the
  test reads the band, not the order; a Skeleton's branch whose two ends are one node) get a
  closed chain: the last piece ends where the first starts, and the seam is a joint
  like every other — a corner or tangent-continuous by the same BIC test (its turn's
  Wald statistic first), placed where the fit puts it, not at the stored first point
  (the search merges the pieces on either side of the stored start into one when they
  are one primitive, which moves the seam to a real joint: a corner when there is
  one). A full circle is one closed arc (CIRCLE in a drawing), an ellipse loop one
  closed ellipse. Why tie the ends: an open chain of a loop fits the points as well
  but leaves a gap and a corner at an arbitrary seam (measured: a closed section,
  σ = 0.03, 5 % outliers, a line and two arcs within the noise but a 95° corner where
  the scan happened to start), and the form test then compares it with a closed
  spline on equal terms only when both are closed.
"""

from __future__ import annotations

import time
from typing import Any, Literal

import numpy as np
from pydantic import Field, field_validator

from curveflow.graph.errors import InputError
from curveflow.graph.spec import Input, Output, Params, node
from curveflow.nodes.evaluate.stats import run_stats
from curveflow.nodes.fit.bspline import estimate_noise
from curveflow.nodes.fit.bspline.noise import noise_and_stride
from curveflow.nodes.fit.nodes import _as_skeleton
from curveflow.nodes.geometry import pca, polyline_distance
from curveflow.nodes.preprocess.order import goes_round, order_points
from curveflow.nodes.preprocess.scan import plane_frame
from curveflow.nodes.primitives.choose import curve_lines
from curveflow.nodes.primitives.nurbs import chain_curve
from curveflow.nodes.primitives.select import (
    KINDS,
    MIN_POINTS,
    GaveUp,
    PrimitiveFit,
    fit_primitives,
)
from curveflow.nodes.types import Curve, Frame, Metrics, Points, Report, Skeleton

__all__ = ["FitPrimitivesParams", "fit_branch", "planar_frame"]

PLANAR_SIGMAS = 2.0  # 3D points are planar when their RMS distance to the plane ≤ this × σ̂
Kind = Literal["line", "arc", "ellipse"]


class FitPrimitivesParams(Params):
    kinds: list[Kind] = Field(list(KINDS), description=(
        "Piece kinds allowed: any of line, arc, ellipse (a CAD drawing of lines and arcs "
        "only: [line, arc])."))
    noise: float | None = Field(None, gt=0, description=(
        "σ of the scatter across the curve (cloud units); unset: measured per branch. "
        "Give the cloud's σ̂ when fitting a (smoothed) skeleton."))
    seed: int = Field(0, description="Seed of the RANSAC starts (equal seeds, equal fits).")
    search_points: int = Field(1500, ge=100, le=100_000, description=(
        "The model search runs on at most this many points spread along each branch; "
        "the chosen chain is then fitted to all of them."))
    closed: bool | None = Field(None, description=(
        "The section is a closed loop (a column, pier or rib section): fit a closed "
        "chain; false: an open one. Unset: closed when Points.closed is set or "
        "preprocess.order's test finds a loop (ordered points too: their ends meet and "
        "points bridge the gap); a skeleton's looped branches are closed."))
    max_pieces: int | None = Field(None, ge=1, le=10_000, description=(
        "Give up on a branch whose first segmentation needs more pieces than this (a "
        "free-form curve: no curve for it, the report says why); empty = no limit."))

    @field_validator("kinds")
    @classmethod
    def _kinds(cls, v: list[str]) -> list[str]:
        if not v:
            raise ValueError("kinds must name at least one of line, arc, ellipse (got [])")
        return list(dict.fromkeys(v))


def planar_frame(xyz: np.ndarray, sigma: float) -> tuple[Frame, float]:
    """The best plane of 3D points (PCA: centroid, normal = least-variance axis) as a
    deterministic :func:`~curveflow.nodes.preprocess.scan.plane_frame`, and the RMS
    distance of the points to it. InputError when that exceeds 2 σ̂."""
    mu, w, v = pca(np.asarray(xyz, dtype=np.float64)[None])
    rms = float(np.sqrt(max(w[0, 2], 0.0)))
    if rms > PLANAR_SIGMAS * sigma:
        raise InputError(f"fit.primitives: points: lines, arcs and ellipses are planar, but "
                         f"these points lie {rms:.3g} (RMS) from their best plane, more than "
                         f"{PLANAR_SIGMAS:g} × the noise σ̂ = {sigma:.3g}; fit a planar "
                         "section (preprocess.section) or use fit.bspline")
    return plane_frame(mu[0], v[0, :, 2]), rms


def fit_branch(xy: np.ndarray, sigma: float | None, kinds: tuple[str, ...], seed: int = 0,
               search_points: int = 1500, max_pieces: int | None = None,
               rival: np.ndarray | None = None, depth: np.ndarray | None = None,
               closed: bool = False) -> tuple[PrimitiveFit, float]:
    """The primitive chain of one ordered 2D branch and the σ̂ it was chosen with (a
    measured σ̂ is floored at 10⁻⁷ × the branch's extent: noise-free input, whose
    scatter is round-off, would make every residual infinitely significant)."""
    sig, stride = (float(sigma), None) if sigma is not None else noise_and_stride(
        xy, drop_spikes=True)
    if sigma is None:  # the stride goes on to noise_spread, which would measure it again
        sig = max(sig, 1e-7 * float(np.ptp(np.asarray(xy), axis=0).max()))
    if not sig > 0:
        raise InputError("fit.primitives: the points have no measurable scatter "
                         "(σ̂ = 0); give noise (cloud units)")
    return fit_primitives(xy, sig, kinds, seed=seed, search_points=search_points,
                          max_pieces=max_pieces, rival=rival, depth=depth,
                          closed=closed, noise_stride=stride), sig


def _branch_report(i: int, fit: PrimitiveFit, sigma: float, closed: bool) -> dict[str, Any]:
    spec = fit.fit.spec
    return {"branch": i, "pieces": [p.to_json() for p in fit.pieces],
            "corners": list(fit.corners), "closed": spec.closed,
            "seam_corner": spec.seam_corner if spec.closed else None,
            "bic": fit.bic, "rms": fit.rms, "sigma": sigma,
            "n_params": fit.n_params, "n_points": len(fit.inliers),
            "n_inliers": int(fit.inliers.sum()), "closed_input": closed,
            "log": list(fit.log)}


def _branches(points: Points | Skeleton, closed: bool | None = None
              ) -> tuple[list[tuple[np.ndarray, bool]], Points]:
    """The branches to fit (ordered coordinates, closed) and the points in that order;
    ``closed`` (a Points input) overrides Points.closed and order_points' finding."""
    if isinstance(points, Skeleton):
        return ([(b, bool(e[0] == e[1])) for b, e in zip(points.branches, points.edges)],
                Points(points.points(), frame=points.frame))
    if points.ordered:
        # unset: a stored order not flagged closed may still go round a loop (a scan's
        # order, a CSV): order_points' finding decides, as for unordered points
        loop = closed if closed is not None else bool(
            points.closed or goes_round(points.xyz, points.xyz))
        return [(points.xyz, loop)], points.with_xyz(points.xyz, closed=loop)
    idx, closed = order_points(points.xyz, closed=closed)
    return [(points.xyz[idx], closed)], points.take(idx, ordered=True, closed=closed)


@node("fit.primitives", version="4",
      inputs={"points": Input((Points, Skeleton), "a section's points (ordered or not: "
                              "one curve) or a skeleton (one curve per branch)"),
              "label": Input(str, "a name for these curves (e.g. the section label)",
                             optional=True),
              "rival": Input(Curve, "the free-form curves the primitives will be "
                             "compared with (auto.fit's spline chain): a branch whose "
                             "first chain already fits worse than them is given up "
                             "before the search", optional=True, many=True)},
      outputs={"curves": Output(Curve, "exact rational B-splines of lines, arcs and "
                                "ellipses, one per branch (Curve.pieces: the primitives)",
                                many=True),
               "skeleton": Output(Skeleton, "the same curves densely sampled, as one "
                                  "skeleton (one item per input, for evaluation)"),
               "points": Output(Points, "the points in the order fitted (Points input; a "
                                "skeleton's vertices)"),
               "layers": Output(str, "a layer path per curve: the label (or 'curve'), "
                                "with ::<i> when there are several", many=True),
               "report": Output(Report, "per branch: the pieces with their standard "
                                "errors, BIC, σ̂, RMS and the selection log"),
               "stats": Output(Metrics, "run statistics: seconds, n_in, n_out")})
def fit_primitives_node(params: FitPrimitivesParams, points: Points | Skeleton,
                        label: str | None = None, rival: list[Curve] | None = None
                        ) -> dict[str, Any]:
    """Fit each branch with straight lines, circular arcs and elliptical arcs (Table 3's
    output forms an architect reads): their number and kind, and whether each joint is
    a corner or tangent-continuous, chosen by BIC against the measured noise σ̂; robust
    starts (RANSAC) and an orthogonal-distance least-squares chain fit; points beyond
    4σ̂ are left out as outliers. Each curve is the exact NURBS of its chain, with every
    piece's parameters (centre, radius, angles; ends; ellipse axes and rotation) and
    standard errors in ``Curve.pieces``. Unordered points are put in curve order first;
    3D points must lie in a plane within the noise (see the module notes)."""
    t0 = time.perf_counter()
    kinds = tuple(params.kinds)
    frame = points.frame
    world = points.dim == 3 if isinstance(points, Points) else points.nodes.shape[1] == 3
    curves, branches, skipped = [], [], []
    todo, ordered = _branches(points, params.closed)
    rival_lines = curve_lines(rival) if rival else None
    for i, (xyz, closed) in enumerate(todo):
        if len(xyz) < 2 * MIN_POINTS:
            skipped.append(f"branch {i}: {len(xyz)} points (a primitive fit needs "
                           f"≥ {2 * MIN_POINTS})")
            continue
        xy, depth = xyz, None
        if world:
            sig0 = params.noise if params.noise is not None else estimate_noise(
                xyz, drop_spikes=True)
            try:
                frame, _ = planar_frame(xyz, sig0)
            except InputError as err:
                if params.max_pieces is None and not rival:
                    raise
                # auto.fit's comparison: the analysis found the cloud planar within its
                # σ̂, this branch's own σ̂ says otherwise — no primitives, no error
                skipped.append(f"branch {i}: {err}")
                continue
            xy = frame.to_2d(xyz)
            depth = (xyz - frame.origin) @ np.cross(frame.u, frame.v)
        to_rival = None if rival_lines is None or any(
            v.shape[1] != xyz.shape[1] for v in rival_lines) else polyline_distance(
            xyz, rival_lines)
        try:
            fit, sigma = fit_branch(xy, params.noise, kinds, params.seed,
                                    params.search_points, params.max_pieces, to_rival, depth,
                                    closed)
        except GaveUp as err:
            skipped.append(f"branch {i}: {err}")
            continue
        except np.linalg.LinAlgError as err:  # the chain fit broke down numerically
            if params.max_pieces is None and rival is None:
                raise
            skipped.append(f"branch {i}: the chain fit did not converge ({err})")
            continue
        except InputError as err:
            raise InputError(f"fit.primitives: points: {err}") from err
        curve = chain_curve(fit.pieces, closed=fit.fit.spec.closed, frame=frame,
                            meta={"noise": sigma})
        curves.append(curve.to_3d() if world else curve)
        branches.append(_branch_report(i, fit, sigma, closed))
    if not curves and params.max_pieces is None and not rival:  # no giving up asked for
        raise InputError("fit.primitives: points: no branch could be drawn with primitives ("
                         + "; ".join(skipped) + ")")
    name = label or "curve"
    layers = [name] if len(curves) == 1 else [f"{name}::{i}" for i in range(len(curves))]
    data = {"kinds": list(kinds), "branches": branches, "skipped": skipped}
    n_in = len(points) if isinstance(points, Points) else len(points.points())
    empty = Skeleton(np.empty((0, ordered.dim)), (), np.empty((0, 2), np.int64), frame)
    return {"curves": curves, "skeleton": _as_skeleton(curves) if curves else empty,
            "points": ordered, "layers": layers,
            "report": Report(data, _text(branches, skipped)),
            "stats": run_stats(t0, n_in, sum(len(b["pieces"]) for b in branches))}


def _text(branches: list[dict[str, Any]], skipped: list[str]) -> str:
    lines = []
    for b in branches:
        kinds = [p["kind"] for p in b["pieces"]]
        lines.append(f"Branch {b['branch']}: {len(kinds)} primitives ({', '.join(kinds)}), "
                     f"RMS {b['rms']:.3g} against σ̂ {b['sigma']:.3g}, BIC {b['bic']:.1f}, "
                     f"{b['n_points'] - b['n_inliers']} outliers left out"
                     + (_seam(b) if b["closed_input"] else "") + ".")
        for p in b["pieces"]:
            lines.append("  - " + _describe(p))
        lines += [f"  · {entry}" for entry in b["log"]]
    lines += [f"Skipped {s}." for s in skipped]
    return "\n".join(lines)


def _seam(b: dict[str, Any]) -> str:
    if not b["closed"]:
        return "; closed input fitted as an open chain (one line cannot close)"
    if len(b["pieces"]) == 1:
        return "; a closed loop of one piece"
    return (f"; a closed loop, {'a corner' if b['seam_corner'] else 'tangent-continuous'} "
            "at the seam (last piece → first)")


def _describe(p: dict[str, Any]) -> str:
    se = p.get("stderr", {})

    def pm(key: str) -> str:
        v = se.get(key)
        return f" ± {v:.2g}" if isinstance(v, int | float) else ""

    if p["kind"] == "line":
        return (f"line from ({p['start'][0]:.4g}, {p['start'][1]:.4g}) to "
                f"({p['end'][0]:.4g}, {p['end'][1]:.4g}), length {p['length']:.4g}")
    c = p["centre"]
    if p["kind"] == "arc":
        return (f"arc centre ({c[0]:.4g}, {c[1]:.4g}), radius {p['radius']:.4g}"
                f"{pm('radius')}, sweep {p['sweep']:.1f}°")
    return (f"ellipse centre ({c[0]:.4g}, {c[1]:.4g}), semi-axes {p['axes'][0]:.4g}, "
            f"{p['axes'][1]:.4g}, rotation {p['rotation']:.1f}°, sweep {p['sweep']:.1f}°")


class ChooseFormParams(Params):
    report: dict[str, Any] = Field(default_factory=dict, description=(
        "A report (``data``, ``text``) the decision is added to (auto.fit passes its "
        "analysis and chain choice)."))


@node("fit.choose_form", version="1",
      inputs={"points": Input(Points, "the section's ordered points both forms were "
                              "fitted to"),
              "primitives": Input(Curve, "the fit.primitives curves", many=True),
              "primitives_report": Input(Report, "fit.primitives' report (σ̂)"),
              "splines": Input(Curve, "the best spline chain's curves", many=True),
              "primitives_skeleton": Input(Skeleton, "fit.primitives' skeleton"),
              "splines_skeleton": Input(Skeleton, "the spline chain's skeleton"),
              "splines_points": Input(Points, "the spline chain's refined points")},
      outputs={"curves": Output(Curve, "the chosen curves", many=True),
               "points": Output(Points, "the chosen form's points"),
               "skeleton": Output(Skeleton, "the chosen curves densely sampled"),
               "report": Output(Report, "the given report with the decision and why")})
def choose_form_node(params: ChooseFormParams, points: Points, primitives: list[Curve],
                     primitives_report: Report, splines: list[Curve],
                     primitives_skeleton: Skeleton, splines_skeleton: Skeleton,
                     splines_points: Points) -> dict[str, Any]:
    """Primitives or free form (auto.fit, goal ``accurate``): the exact lines, arcs and
    ellipses when they explain the section as well as the best spline within the noise
    (RSS on the same points within 1 + 3√(2/m) of the spline's; see
    :mod:`curveflow.nodes.primitives.choose`), else the spline."""
    from curveflow.nodes.primitives.choose import compare_forms

    data = dict(params.report.get("data", {}))
    text = params.report.get("text", "")
    if not primitives:  # fit.primitives gave up (max_pieces): a free-form curve
        why = ("no primitives: " + "; ".join(primitives_report["skipped"])
               + ": the free-form spline is used")
        data.update({"form": "spline", "reasons": [*data.get("reasons", []), why]})
        return {"curves": splines, "points": splines_points, "skeleton": splines_skeleton,
                "report": Report(data, f"Form: spline.\n- {why}\n" + text)}
    sigma = float(np.median([b["sigma"] for b in primitives_report["branches"]]))
    choice = compare_forms(points.xyz, primitives, splines, sigma)
    reasons = [*data.get("reasons", []), choice.reason()]
    form = "primitives" if choice.primitives else "spline"
    data.update({"form": form, "form_test": choice.to_json(), "reasons": reasons})
    if choice.primitives:
        data["primitives"] = primitives_report["branches"]
    text = (f"Form: {form}.\n- {choice.reason()}\n" + text) if text else choice.reason()
    if choice.primitives:
        text += "\n" + primitives_report.text
        return {"curves": primitives, "points": points, "skeleton": primitives_skeleton,
                "report": Report(data, text)}
    return {"curves": splines, "points": splines_points, "skeleton": splines_skeleton,
            "report": Report(data, text)}
