"""Targeted method selection (paper §4 and Conclusions): choose and run a method chain.

The paper's recommendations, as rules over the measured attributes of
:func:`curveflow.nodes.analyze.cloud.analyze_cloud`:

- Normal Vector for ordered planar sections with little noise (§3.1.1, Conclusions:
  "computationally simple and highly interactive");
- Crawling for quick 3D sketches (§3.1.2);
- Trend for branching, closed and variable-density clouds (§3.1.3, §4: "consistently
  high-quality smoothing for both simple and topologically complex point sets"), alone
  for variable density (Gravity "needs a stable density") and for the goal
  ``topology``;
- Trend → Gravity when the noise is high (Conclusions: "a combination of two smoothing
  methods …, first … trend …, second … gravity") on branching, angular and smoothly
  joined clouds; measured (docs/results.md): it wins there from σ ≈ 0.02 (≈ 1 % of the
  length) up, Trend alone wins below;
- a smoothing B-spline to finish (§3.1: "additional data processing algorithms are
  required to produce a continuous curve") — and, for a single open or closed curve
  without corners or density changes, the spline alone after ordering the points
  (measured best there; docs/results.md).

Choices the paper leaves open: "little noise" is σ̂ ≤ 2 × resolution (the band is no
wider than a few point spacings); "high noise" is σ̂ > 0.01 × the skeleton length.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from curveflow.nodes.analyze.cloud import CloudAnalysis, analyze_cloud
from curveflow.nodes.types import Curve, Points

__all__ = ["CHAINS", "GOALS", "AutoResult", "auto_fit", "choose_chain", "run_chain"]

GOALS = ("sketch", "accurate", "topology")
CHAINS = ("normal_vector", "crawling", "gravity", "trend", "trend_gravity", "spline")
_LOW_NOISE = 2.0  # σ̂ / resolution
_HIGH_NOISE = 0.01  # σ̂ / skeleton length

_STEPS = {
    "normal_vector": ["order", "normal_vector", "bspline"],
    "crawling": ["crawling", "bspline"],
    "gravity": ["gravity", "order", "bspline"],
    "trend": ["trend", "bspline"],
    "trend_gravity": ["trend", "gravity", "bspline"],
    "spline": ["order", "bspline"],
}


@dataclass(frozen=True)
class AutoResult:
    """curves: fitted B-splines (one per branch); points: the method's refined points;
    chain: the chain name; reasons: plain-language reasons of the choice; seconds."""

    curves: list[Curve]
    points: Points
    chain: str
    reasons: list[str]
    analysis: CloudAnalysis
    seconds: float


def choose_chain(data: dict[str, Any], goal: str = "accurate") -> tuple[str, list[str]]:
    """The chain for the measured attributes ``data`` and the goal, with the reasons.

    goal : ``"sketch"`` (fastest interactive result), ``"accurate"`` (best fidelity) or
        ``"topology"`` (skeleton and branches first).
    """
    if goal not in GOALS:
        raise ValueError(f"goal must be one of {', '.join(GOALS)} (got {goal!r})")
    if not data.get("is_curve"):
        raise ValueError(f"this cloud is not a curve ({data.get('reason')}); no curve "
                         "fitting method applies — crop it to one feature or slice it first")
    dist = data["distribution"]
    sig, res, length = data["noise"], data["resolution"], data["length"]
    low = sig <= _LOW_NOISE * res
    high = sig > _HIGH_NOISE * length
    organised_planar = data["organised"] and data["dimension"] == 2
    noise_txt = (f"noise σ ≈ {sig:.3g} is {'high' if high else 'low' if low else 'moderate'} "
                 f"({sig / res:.1f} × resolution, {100 * sig / length:.2f} % of the length)")
    why: list[str] = []
    if goal == "topology":
        chain = "trend"
        why.append("goal 'topology': the Trend skeleton first, with its branches and "
                   "junctions (§3.1.3)")
    elif goal == "sketch":
        if organised_planar and low:
            chain = "normal_vector"
            why.append("ordered planar section with little noise: Normal Vector, the "
                       "fast interactive method (§3.1.1)")
        else:
            chain = "crawling"
            why.append("goal 'sketch': Crawling gives a quick sketch of unordered or 3D "
                       "clouds (§3.1.2)")
    elif organised_planar and low and dist in ("open", "closed", "smooth_joints"):
        chain = "normal_vector"
        why.append("ordered planar section with little noise: Normal Vector (§3.1.1)")
    elif dist in ("open", "closed"):
        chain = "spline"
        why.append(f"one {dist} curve without corners or density changes: the points are "
                   "put in curve order and fitted directly with the smoothing B-spline "
                   "(GCV-chosen smoothing), which measured best on this type "
                   "(docs/results.md); the point methods add nothing here")
    elif dist == "variable_density":
        chain = "trend"
        why.append("variable density: Trend handles uneven density (§3.1.3); Gravity needs "
                   "a stable density (Conclusions) and measured worse here, so it is not "
                   "added")
    elif high:
        chain = "trend_gravity"
        why.append(f"{dist.replace('_', ' ')} distribution with high noise: Trend traces "
                   "the skeleton" + (" with its branches and junctions" if dist ==
                                     "branching" else "")
                   + " (§3.1.3) and Gravity then refines it across the curve — the "
                   "paper's pair for noisy clouds (Conclusions), measured better than "
                   "Trend alone at high noise (docs/results.md)")
    else:
        chain = "trend"
        why.append(f"{dist.replace('_', ' ')} distribution: Trend delivers consistently "
                   "high-quality smoothing (§4); at this noise level a Gravity pass "
                   "measured slightly worse (docs/results.md), so it is not added")
    if dist == "angular" and chain.startswith("trend"):
        why.append("the spline is split at the corners, so they stay sharp")
    why.append(noise_txt)
    why.append("a smoothing B-spline fit turns the points into curves (§3.1)")
    return chain, why


def _order(xyz: np.ndarray, closed: bool | None) -> tuple[np.ndarray, bool]:
    from curveflow.nodes.preprocess.order import order_points

    o, c = order_points(xyz, closed=closed)
    return xyz[o], bool(c)


def _fit(lines: list[tuple[np.ndarray, bool]], corners: bool) -> list[Curve]:
    """One spline per polyline, as fit.bspline does; skeleton branches (``corners``) are
    split at their corners, raw point sequences are not (their noise would read as
    corners)."""
    from curveflow.nodes.fit.bspline import fit_skeleton

    edges = np.array([(0, 0) if closed else (0, 1) for _, closed in lines])
    return fit_skeleton([y for y, _ in lines], edges,
                        corner_angle=30.0 if corners else None)


def run_chain(points: Points, chain: str, analysis: CloudAnalysis | None = None,
              seed: int = 0) -> tuple[list[Curve], Points]:
    """Run one chain on the inliers of ``points``; returns (curves, refined points)."""
    if chain not in CHAINS:
        raise ValueError(f"chain must be one of {', '.join(CHAINS)} (got {chain!r})")
    xyz = points.xyz
    if analysis is not None and analysis.inliers.shape == (len(xyz),):
        xyz = xyz[analysis.inliers]
    closed_hint = analysis.closed if analysis is not None and analysis.is_curve else None
    if chain == "normal_vector":
        from curveflow.nodes.methods.normal_vector import normal_vector

        if points.ordered and (analysis is None or analysis.inliers.all()):
            seq, closed = xyz, points.closed
        else:
            seq, closed = _order(xyz, closed_hint)
        y = normal_vector(seq, closed=closed, iterations=5, window=0, adaptive="off",
                          unshrink=True)
        lines = [(y, closed)]
    elif chain == "spline":
        seq, closed = _order(xyz, closed_hint)
        y, lines = seq, [(seq, closed)]
    elif chain == "crawling":
        from curveflow.nodes.methods.crawling import crawling

        y, closed = crawling(xyz, closed=closed_hint, seed=seed)
        lines = [(y, closed)]
    elif chain == "gravity":
        from curveflow.nodes.methods.gravity import gravity_stochastic

        g = gravity_stochastic(xyz, preset="auto", quadratic=True, seed=seed)
        y, closed = _order(g, closed_hint)
        lines = [(y, closed)]
    else:
        from curveflow.nodes.methods.trend import trend_skeleton

        tr = trend_skeleton(xyz, seed=seed)
        if not tr.branches:
            raise ValueError("the Trend method found no branch in this cloud")
        loops = [bool(a == b) for a, b in tr.edges]
        branches = [np.asarray(b) for b in tr.branches]
        if chain == "trend_gravity":
            from curveflow.nodes.methods.gravity import gravity_guided

            deg = tr.degrees
            fixed = [(bool(deg[a] >= 3), bool(deg[b] >= 3)) for a, b in tr.edges]
            branches = gravity_guided(xyz, branches, closed_branches=loops,
                                      fixed_ends=fixed, preset="auto", seed=seed)
        lines = list(zip(branches, loops))
        y = np.vstack(branches)
    curves = _fit(lines, corners=chain in ("trend", "trend_gravity"))
    single = len(lines) == 1
    return curves, Points(y, ordered=single, closed=single and lines[0][1],
                          frame=points.frame)


def auto_fit(points: Points, goal: str = "accurate", seed: int = 0) -> AutoResult:
    """Analyse ``points``, choose the chain for ``goal`` and run it.

    Raises ValueError (with the reason) when the cloud is no curve.
    """
    t0 = time.perf_counter()
    analysis = analyze_cloud(points.xyz, stored_ordered=points.ordered, seed=seed)
    chain, why = choose_chain(analysis.data, goal)
    curves, refined = run_chain(points, chain, analysis, seed=seed)
    return AutoResult(curves, refined, chain, why, analysis, time.perf_counter() - t0)
