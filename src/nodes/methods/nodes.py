"""Node declarations for the paper's point methods: Normal Vector (§3.1.1), Crawling
(§3.1.2) and Gravity (§3.2.1). The numerics live in ``normal_vector.py``,
``crawling.py`` and the ``gravity`` package; these bodies only unpack ports, apply the preset and
wrap the arrays back into port types.
"""

from __future__ import annotations

import time
from typing import Any, Literal

import numpy as np
from pydantic import Field

from curveflow.graph.errors import InputError
from curveflow.graph.spec import Input, Output, Params, node
from curveflow.nodes.evaluate.stats import run_stats
from curveflow.nodes.methods.crawling import crawling
from curveflow.nodes.methods.gravity import (
    gravity_guided,
    gravity_ordered,
    gravity_stochastic,
)
from curveflow.nodes.methods.normal_vector import normal_vector
from curveflow.nodes.types import Metrics, Points, Skeleton, carry

__all__ = ["CrawlingParams", "GravityParams", "NormalVectorParams"]

STATS = Output(Metrics, "run statistics: seconds, n_in, n_out")


# --- Normal Vector ------------------------------------------------------------------

_NV_PRESETS: dict[str, dict[str, Any]] = {
    "paper": {"window": 1, "adaptive": "paper", "a": 1.0, "unshrink": False},
    "improved": {"window": 0, "adaptive": "off", "a": 1.0, "unshrink": True},
}


class NormalVectorParams(Params):
    preset: Literal["paper", "improved"] = Field(
        "paper", description="'paper': immediate neighbours, literal adaptive weights; "
        "'improved': automatic neighbour-mean window and residual unshrink pass. Fields "
        "left empty (None) take the preset's value.")
    iterations: int = Field(5, ge=0, le=1000, description="Smoothing passes (paper: 5).")
    w0: float = Field(0.5, gt=0, le=1, description="Initial uniform weight (paper: 0.5).")
    a: float | None = Field(None, ge=0, description="Curvature sensitivity of "
                            "w = 1/(1 + a·k), in cloud length units.")
    adaptive: Literal["paper", "scaled", "off"] | None = Field(
        None, description="Adaptive weight: 'paper' 1/(1+a·k), 'scaled' w0/(1+a·k), 'off'.")
    min_run: int = Field(3, ge=2, description="Same-side run length that triggers "
                         "the adaptive weight (paper: 3).")
    window: int | None = Field(None, ge=0, description="Half-width of the neighbour "
                               "means (1 = paper, 0 = automatic).")
    unshrink: bool | None = Field(None, description="Final residual (twicing) pass.")


@node("method.normal_vector", version="4",
      inputs={"points": Input(Points, "ordered points (run preprocess.order first)")},
      outputs={"points": Output(Points, "smoothed points, same order and count"),
               "stats": STATS})
def normal_vector_node(params: NormalVectorParams, points: Points) -> dict[str, Any]:
    """Normal Vector method (paper §3.1.1): move each point of an ordered sequence along
    the normal of its three-point circle, with curvature-adaptive weights."""
    t0 = time.perf_counter()
    if not points.ordered:
        raise InputError("method.normal_vector needs ordered points (a sequence along the "
                         "curve); run preprocess.order first")
    cfg = dict(_NV_PRESETS[params.preset])
    for name in ("window", "adaptive", "a", "unshrink"):
        if getattr(params, name) is not None:
            cfg[name] = getattr(params, name)
    y = normal_vector(points.xyz, closed=points.closed, iterations=params.iterations,
                      w0=params.w0, min_run=params.min_run, **cfg)
    return carry({"points": points.with_xyz(y), "stats": run_stats(t0, len(points), len(y))},
                 points.meta, "method.normal_vector")


# --- Crawling -----------------------------------------------------------------------


class CrawlingParams(Params):
    iterations: int = Field(2, ge=1, le=20, description="Passes (paper: 2); each pass "
                            "crawls the previous pass's midpoints.")
    neighbours: int = Field(0, ge=0, description="Group size N (0 = automatic: the "
                            "smallest clearly elongated groups).")
    step: float = Field(0.5, gt=0, le=4, description="Group-centre spacing as a fraction "
                        "of the group radius.")
    midpoint: Literal["extent", "centroid"] = Field(
        "extent", description="FitLine midpoint: middle of the projected extent (paper) "
        "or the group centroid.")
    elongation: float = Field(2.5, gt=1, description="Automatic N: required √(λ1/λ2).")
    max_points: int = Field(200_000, ge=100, description="Cap on the random pool the "
                            "groups are drawn from per pass.")
    seed: int = Field(0, description="Random seed of the stochastic traversal.")


@node("method.crawling", version="3",
      inputs={"points": Input(Points, "cloud (order ignored)")},
      outputs={"points": Output(Points, "ordered FitLine midpoints"), "stats": STATS})
def crawling_node(params: CrawlingParams, points: Points) -> dict[str, Any]:
    """Crawling method (paper §3.1.2): midpoints of least-squares lines fitted to random
    groups of N neighbours, two passes, then put in curve order."""
    t0 = time.perf_counter()
    y, closed = crawling(points.xyz, iterations=params.iterations,
                         neighbours=params.neighbours, step=params.step,
                         midpoint=params.midpoint, elongation=params.elongation,
                         max_points=params.max_points, seed=params.seed)
    return carry({"points": Points(y, ordered=True, closed=closed, frame=points.frame),
                  "stats": run_stats(t0, len(points), len(y))}, points.meta, "method.crawling")


# --- Gravity ------------------------------------------------------------------------


class GravityParams(Params):
    preset: Literal["paper", "auto"] = Field(
        "paper", description="'paper': density-based neighbourhood (5 × resolution; "
        "ordered: window 2), uniform weights; 'auto': width-based neighbourhood, "
        "distance weights (ordered) or local quadratic fit with the κσ² density "
        "correction (unordered).")
    mode: Literal["auto", "ordered", "guided", "stochastic"] = Field(
        "auto", description="'auto': guided when a guide is connected, ordered when the "
        "points are ordered, else stochastic.")
    iterations: int = Field(3, ge=1, le=100, description="Passes (paper: 3).")
    radius: float = Field(0.0, ge=0, description="Neighbourhood radius (guided, "
                          "stochastic), cloud units; 0 = automatic.")
    half_window: int = Field(0, ge=0, description="Ordered mode: neighbours i−h…i+h; "
                             "0 = automatic.")
    weights: str | None = Field(None, description="'uniform', 'distance' or the name of a "
                                "per-point attribute; None = the preset's.")
    reinsert_ends: bool = Field(True, description="Anti-shrinkage: re-extrapolate open "
                                "ends (ordered), move only across the curve (unordered).")
    quadratic: bool | None = Field(None, description="Stochastic: local quadratic fit "
                                   "instead of the centroid; None = the preset's.")
    joints: Literal["fixed", "meet"] | None = Field(
        None, description="Guided: junction vertices stay ('fixed', the paper preset's) "
        "or branches are also cut at corners and junction and corner vertices move to "
        "the least-squares intersection of the incident end lines ('meet', auto's).")
    step: float = Field(0.33, gt=0, le=4, description="Stochastic: seed spacing as a "
                        "fraction of the radius.")
    seed: int = Field(0, description="Random seed (stochastic mode).")


def _weights(params: GravityParams, points: Points, mode: str) -> str | np.ndarray:
    auto = "distance" if mode == "ordered" else "uniform"
    w = params.weights or ("uniform" if params.preset == "paper" else auto)
    if w in ("uniform", "distance"):
        return w
    if w not in points.attributes:
        have = ", ".join(sorted(points.attributes)) or "none"
        raise InputError(f"method.gravity: weights {w!r} is not 'uniform', 'distance' or a "
                         f"point attribute (attributes: {have})")
    return np.asarray(points.attributes[w], dtype=np.float64)


def _line_skeleton(y: np.ndarray, closed: bool, frame: Any = None) -> Skeleton:
    if closed:
        return Skeleton(y[:1], (np.vstack([y, y[:1]]),), np.array([[0, 0]]), frame)
    return Skeleton(np.vstack([y[0], y[-1]]), (y,), np.array([[0, 1]]), frame)


@node("method.gravity", version="6",
      inputs={"points": Input(Points, "cloud or ordered sequence"),
              "guide": Input(Skeleton, "trend skeleton to refine", optional=True)},
      outputs={"points": Output(Points, "gravity points"),
               "skeleton": Output(Skeleton, "refined branches (guided), one branch "
                                  "(ordered) or empty (unordered output)"),
               "stats": STATS})
def gravity_node(params: GravityParams, points: Points,
                 guide: Skeleton | None = None) -> dict[str, Any]:
    """Gravity method (paper §3.2.1): weighted centroids c₀ = Σcᵢkᵢ/Σkᵢ of local
    neighbourhoods, ordered, guided by a Trend skeleton, or stochastic."""
    t0 = time.perf_counter()
    out = _gravity(params, points, guide)
    meta = guide.meta if guide is not None and guide.meta else points.meta  # its chain
    return carry({**out, "stats": run_stats(t0, len(points), len(out["points"]))}, meta,
                 "method.gravity")


def _gravity(params: GravityParams, points: Points, guide: Skeleton | None) -> dict[str, Any]:
    mode = params.mode
    if mode == "auto":
        mode = "guided" if guide is not None else "ordered" if points.ordered else "stochastic"
    w = _weights(params, points, mode)
    quad = params.quadratic if params.quadratic is not None else params.preset == "auto"
    if mode == "ordered":
        if not points.ordered:
            raise InputError("method.gravity mode 'ordered' needs ordered points; run "
                             "preprocess.order first or use mode 'stochastic'")
        y = gravity_ordered(points.xyz, closed=points.closed, iterations=params.iterations,
                            half_window=params.half_window, weights=w,
                            reinsert_ends=params.reinsert_ends, preset=params.preset)
        return {"points": points.with_xyz(y),
                "skeleton": _line_skeleton(y, points.closed, points.frame)}
    if mode == "guided":
        if guide is None:
            raise InputError("method.gravity mode 'guided' needs a guide skeleton "
                             "(connect method.trend's skeleton)")
        deg = guide.degrees()
        loops = [bool(a == b) for a, b in guide.edges]
        fixed = [(bool(deg[a] >= 3), bool(deg[b] >= 3)) for a, b in guide.edges]
        lines = gravity_guided(points.xyz, list(guide.branches), closed_branches=loops,
                               fixed_ends=fixed, iterations=params.iterations,
                               radius=params.radius, weights=w, preset=params.preset,
                               joints=params.joints, seed=params.seed)
        nodes = np.array(guide.nodes, dtype=np.float64)
        for (a, b), ln in zip(guide.edges, lines):  # junctions move too with "meet"
            nodes[a], nodes[b] = ln[0], ln[-1]
        skel = Skeleton(nodes, tuple(lines), guide.edges, guide.frame or points.frame)
        single = len(lines) == 1
        out = np.vstack(lines)
        closed = single and loops[0]
        if closed and np.allclose(out[0], out[-1]):
            out = out[:-1]
        return {"points": Points(out, ordered=single, closed=closed, frame=points.frame),
                "skeleton": skel}
    y = gravity_stochastic(points.xyz, iterations=params.iterations, radius=params.radius,
                           step=params.step, weights=w, anti_shrink=params.reinsert_ends,
                           quadratic=quad, preset=params.preset, seed=params.seed)
    empty = Skeleton(np.empty((0, points.dim)), (), np.empty((0, 2), np.int64))
    return {"points": Points(y, frame=points.frame), "skeleton": empty}
