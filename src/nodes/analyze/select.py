"""Targeted method selection (paper §4 and Conclusions): choose and run a method chain.

The paper's recommendations, as rules over the measured attributes of
:func:`curveflow.nodes.analyze.cloud.analyze_cloud`:

- Normal Vector for ordered planar sections with little noise (§3.1.1, Conclusions:
  "computationally simple and highly interactive");
- for the goal ``sketch``, the topology ``accurate`` finds at a lower cost: Trend with
  two refinement passes instead of three (and no Gravity pass) where there are
  junctions or corners, Normal Vector for ordered planar sections with little noise,
  else the points ordered and fitted with the spline. Crawling, the paper's quick 3D
  sketch (§3.1.2), measured slower and less faithful than that (docs/analysis.md) and
  stays a fixed chain;
- Trend for branching, closed and variable-density clouds (§3.1.3, §4: "consistently
  high-quality smoothing for both simple and topologically complex point sets"), alone
  for variable density (Gravity "needs a stable density") and for the goal
  ``topology``;
- Trend → Gravity when the noise is high (Conclusions: "a combination of two smoothing
  methods …, first … trend …, second … gravity") on branching, angular and smoothly
  joined clouds; measured (docs/results.md): it wins there from σ ≈ 0.02 (≈ 1 % of the
  length) up, Trend alone wins below;
- Gravity along the stored order (§3.2.1, ordered sets) for every goal where the
  geometry shows no curve but the order of a section flagged ordered does
  (:mod:`~curveflow.nodes.analyze.sequence`);
- a smoothing B-spline to finish (§3.1: "additional data processing algorithms are
  required to produce a continuous curve") — and, for a single open or closed curve
  without corners or density changes, the spline alone after ordering the points
  (measured best there; docs/results.md).

Choices the paper leaves open: "little noise" is σ̂ ≤ 2 × resolution (the band is no
wider than a few point spacings); "high noise" is σ̂ > 0.01 × the skeleton length.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.analyze.chains import ORDERED
from curveflow.nodes.analyze.cloud import UNFLAGGED_HINT, CloudAnalysis

__all__ = ["GOALS", "choose_chain", "measured_params"]

GOALS = ("sketch", "accurate", "topology")
_LOW_NOISE = 2.0  # σ̂ / resolution
_HIGH_NOISE = 0.01  # σ̂ / skeleton length
_SKETCH_REFINE = 2  # Trend refinement passes for the goal sketch (3 by default)


def choose_chain(analysis: CloudAnalysis, goal: str = "accurate") -> tuple[str, list[str]]:
    """The chain (a key of :data:`~curveflow.nodes.analyze.chains.CHAINS`) for the
    measured ``analysis`` and the goal, with the reasons in plain language.

    goal : ``"sketch"`` (fastest interactive result), ``"accurate"`` (best fidelity) or
        ``"topology"`` (skeleton and branches first).
    Raises InputError for an unknown goal or a cloud that is no curve.
    """
    if goal not in GOALS:
        raise InputError(f"goal must be one of {', '.join(GOALS)} (got {goal!r})")
    if analysis.follows_order:
        return _ordered_chain(analysis)
    if not analysis.is_curve:
        order = analysis.along_order
        if order is not None and order.follows:  # a sequence not flagged ordered
            why = f"; the stored order does follow one curve: {UNFLAGGED_HINT}"
        else:
            why = f"; {order.reason}" if order is not None and analysis.stored_ordered else ""
        raise InputError(f"points: this cloud is not a curve ({analysis.reason}{why}); no "
                         "curve fitting method applies — crop it to one feature or slice "
                         "it first")
    dist = analysis.distribution
    sig, res, length = analysis.noise, analysis.resolution, analysis.length
    assert dist is not None and sig is not None and res is not None and length is not None
    low = sig <= _LOW_NOISE * res
    high = sig > _HIGH_NOISE * length
    organised_planar = analysis.organised and analysis.dimension == 2
    noise_txt = (f"noise σ ≈ {sig:.3g} is {'high' if high else 'low' if low else 'moderate'} "
                 f"({sig / res:.1f} × resolution, {100 * sig / length:.2f} % of the length)")
    why: list[str] = []
    junctions = analysis.skeleton is not None and analysis.skeleton.n_junctions > 0
    if goal == "topology":
        chain = "trend"
        why.append("goal 'topology': the Trend skeleton first, with its branches and "
                   "junctions (§3.1.3); spurs inside the noise band and junctions the "
                   "analysis did not find are pruned")
    elif goal == "sketch" and (junctions or dist == "angular"):
        chain = "trend"
        why.append("goal 'sketch' keeps the topology of 'accurate': Trend traces the "
                   + ("branches and junctions" if junctions else "corners")
                   + " (§3.1.3), with two refinement passes instead of three and no Gravity "
                   "pass, which is what makes it faster")
    elif goal == "sketch" and organised_planar and low:
        chain = "normal_vector"
        why.append("ordered planar section with little noise: Normal Vector, the fast "
                   "interactive method (§3.1.1)")
    elif goal == "sketch":
        chain = "spline"
        why.append(f"goal 'sketch' on one {'closed' if analysis.closed else 'open'} curve: "
                   "the points are put in curve order and fitted with the smoothing "
                   "B-spline directly, the fastest chain (Crawling, the paper's quick "
                   "sketch, measured slower and less faithful: docs/analysis.md)")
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


def _ordered_chain(analysis: CloudAnalysis) -> tuple[str, list[str]]:
    """The chain for an ordered section the geometry refuses but whose stored order
    follows one curve (:mod:`~curveflow.nodes.analyze.sequence`), for every goal: the
    Gravity chain on the order is the one measured on such sections (d% 83–95: angular
    and smoothly joined sections at σ 0.04, 2026-12-18), and neither a skeleton nor
    primitives can be fitted to what the geometry cannot resolve."""
    order = analysis.along_order
    assert order is not None and order.length is not None
    return ORDERED, [
        f"the geometry alone shows no curve ({analysis.reason}), but the points come in an "
        "order that follows one: Gravity smooths them along that order (§3.2.1, ordered "
        "sets; the chain for every goal: there is no skeleton to trace)",
        f"noise σ ≈ {order.sigma:.3g} across the order "
        f"({100 * order.sigma / order.length:.2f} % of its length)",
        "a smoothing B-spline fit turns the points into curves (§3.1)"]


def measured_params(analysis: CloudAnalysis, goal: str = "accurate"
                    ) -> dict[str, dict[str, Any]]:
    """Node type → the params auto.fit sets from the analysis (and the goal) on every
    node of that type in the chain it runs:

    - ``analyze.prune``: ``band`` = the spur band max(6 σ̂, 2 R) (a spur that does not
      leave the noise band and the skeleton's own error is noise) and ``junctions`` =
      the junctions the analysis found (the traced skeleton keeps no other);
    - ``fit.bspline``: no split at corners (``corner_angle`` empty) when the analysis
      looked for corners (a cloud without junctions) and found none;
    - goal ``sketch``: ``method.trend`` with two refinement passes instead of three.
    """
    if not analysis.is_curve or analysis.skeleton is None or analysis.profile is None:
        return {}
    out: dict[str, dict[str, Any]] = {
        "analyze.prune": {"band": analysis.spur_band,
                          "junctions": np.asarray(analysis.skeleton.junctions).tolist()}}
    if not analysis.skeleton.n_junctions and not analysis.profile.corners:
        out["fit.bspline"] = {"corner_angle": None}
    if goal == "sketch":
        out["method.trend"] = {"refine_iterations": _SKETCH_REFINE}
    return out
