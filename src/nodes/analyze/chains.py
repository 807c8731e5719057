"""The method chains of ``auto.fit``, each defined once, as a graph fragment.

A chain is data: the nodes it runs (type, params, wiring), written as graph-document node
declarations. Settings come from the node declarations' own presets (``preset:
"improved"``, ``preset: "auto"``), never repeated here. ``"@points"`` is the cloud the
chain receives; every chain ends in a node ``smooth`` (its refined point result) and
``fit`` (fit.bspline, or fit.primitives), so :data:`OUTPUTS` is shared.

Everything that runs a chain reads this table: ``auto.fit`` expands into it at run time
(:mod:`curveflow.graph.expansion`), so the scheduler runs and caches each step;
``curveflow fit --graph`` writes the same nodes; :func:`run_chain` runs one in memory
for the method comparison. Adding a chain is one entry in :data:`CHAINS` (and, to have
it chosen automatically, a rule in :func:`~curveflow.nodes.analyze.select.choose_chain`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from curveflow.graph.expansion import Expansion, run_fragment
from curveflow.graph.registry import REGISTRY
from curveflow.nodes.types import Curve, Points

__all__ = ["CHAINS", "INPUT", "ORDERED", "OUTPUTS", "PRIMITIVES", "chain_expansion", "chain_nodes",
           "form_expansion", "run_chain"]

INPUT = "@points"
OUTPUTS = {"curves": "fit.curves", "points": "smooth.points", "skeleton": "fit.skeleton"}


def _step(type_name: str, /, inputs: dict[str, str], **params: Any) -> dict[str, Any]:
    decl: dict[str, Any] = {"type": type_name}
    if params:
        decl["params"] = params
    decl["inputs"] = inputs
    return decl


def _fit(source: str) -> dict[str, Any]:
    return _step("fit.bspline", {"points": source})


CHAINS: dict[str, dict[str, dict[str, Any]]] = {
    # ordered planar sections with little noise (§3.1.1)
    "normal_vector": {
        "order": _step("preprocess.order", {"points": INPUT}),
        "smooth": _step("method.normal_vector", {"points": "order.points"}, preset="improved"),
        "fit": _fit("smooth.points"),
    },
    # quick sketches of unordered or 3D single curves (§3.1.2)
    "crawling": {
        "smooth": _step("method.crawling", {"points": INPUT}),
        "fit": _fit("smooth.points"),
    },
    # stochastic Gravity, then put in curve order (§3.2.1)
    "gravity": {
        "gravity": _step("method.gravity", {"points": INPUT}, mode="stochastic", preset="auto"),
        "smooth": _step("preprocess.order", {"points": "gravity.points"}),
        "fit": _fit("smooth.points"),
    },
    # branching, closed and variable-density clouds (§3.1.3), the spurs the analysis does
    # not support pruned; the spline is split at corners
    "trend": {
        "trend": _step("method.trend", {"points": INPUT}),
        "smooth": _step("analyze.prune", {"skeleton": "trend.skeleton"}),
        "fit": _fit("smooth.skeleton"),
    },
    # the paper's pair for noisy clouds (Conclusions): Trend skeleton refined by Gravity
    "trend_gravity": {
        "trend": _step("method.trend", {"points": INPUT}),
        "prune": _step("analyze.prune", {"skeleton": "trend.skeleton"}),
        "smooth": _step("method.gravity", {"points": INPUT, "guide": "prune.skeleton"},
                        mode="guided", preset="auto"),
        "fit": _fit("smooth.skeleton"),
    },
    # one curve without corners or density changes: order the points, fit the spline
    "spline": {
        "smooth": _step("preprocess.order", {"points": INPUT}),
        "fit": _fit("smooth.points"),
    },
    # an ordered section the geometry alone refuses, whose stored order follows one curve
    # (analyze.sequence): Gravity along the order (§3.2.1, ordered sets)
    "gravity_ordered": {
        "smooth": _step("method.gravity", {"points": INPUT}, mode="ordered", preset="auto"),
        "fit": _fit("smooth.points"),
    },
    # a section drawn as lines, circular and elliptical arcs (exact NURBS with the pieces);
    # fit.primitives orders unordered points itself and keeps an ordered input's order
    "primitives": {
        "fit": _step("fit.primitives", {"points": INPUT}),
    },
}
CHAIN_OUTPUTS = {"primitives": {**OUTPUTS, "points": "fit.points"}}  # else OUTPUTS
PRIMITIVES = "primitives"
ORDERED = "gravity_ordered"  # chosen only where the geometry refuses an ordered section
FORM_MAX_PIECES = 12  # an arch, rib or moulding drawn by hand has fewer pieces
_PRIM = "prim_"  # prefix of the primitives chain's nodes in a comparison fragment


def chain_nodes(chain: str, *, seed: int = 0, clean: bool = False,
                params: Mapping[str, Mapping[str, Any]] | None = None) -> dict[str, Any]:
    """The node declarations of ``chain`` (a copy).

    seed : given to every node that takes one.
    clean : put an ``analyze.inliers`` node (id ``clean``) in front, the cleaning
        auto.fit applies when the analysis found outliers.
    params : node type → params set on every node of that type (what auto.fit takes
        from the analysis, :func:`~curveflow.nodes.analyze.select.measured_params`).
    """
    nodes: dict[str, Any] = {}
    source = INPUT
    if clean:
        nodes["clean"] = _step("analyze.inliers", {"points": INPUT})
        source = "clean.points"
    for node_id, decl in CHAINS[chain].items():
        nodes[node_id] = {**decl, "inputs": {p: source if r == INPUT else r
                                             for p, r in decl["inputs"].items()}}
    for node_id, decl in nodes.items():
        spec = REGISTRY.get(decl["type"])
        extra = dict((params or {}).get(decl["type"], {}))
        if spec is not None and "seed" in spec.params.model_fields:
            extra["seed"] = seed
        if extra:
            nodes[node_id] = _step(decl["type"], decl["inputs"], **{**decl.get("params", {}),
                                                                     **extra})
    return nodes


def chain_expansion(chain: str, *, seed: int = 0, clean: bool = False,
                    params: Mapping[str, Mapping[str, Any]] | None = None,
                    values: dict[str, Any] | None = None) -> Expansion:
    """``chain`` as the expansion of a node with input ``points`` and outputs
    :data:`OUTPUTS` (plus ``values`` it computed itself); see :func:`chain_nodes`."""
    return Expansion(chain_nodes(chain, seed=seed, clean=clean, params=params),
                     CHAIN_OUTPUTS.get(chain, OUTPUTS), values or {})


def form_expansion(chain: str, report: Any, *, seed: int = 0, clean: bool = False,
                   params: Mapping[str, Mapping[str, Any]] | None = None,
                   max_pieces: int = FORM_MAX_PIECES) -> Expansion:
    """``chain`` and the :data:`PRIMITIVES` chain side by side on the same (cleaned)
    points, and ``fit.choose_form`` between them (primitives when they explain the
    section within the noise as well as the spline does): the expansion auto.fit's goal
    ``accurate`` uses on planar single-branch sections. ``report`` (a Report) gets the
    decision added; its outputs are those of :func:`chain_expansion` plus ``report``.
    ``max_pieces``: fit.primitives gives up on a section whose first segmentation needs
    more pieces (a free-form curve; the search would cost seconds to find a chain no
    simpler than the spline); it also gets the spline chain's curves as its ``rival``
    and gives up when its first chain already fails the form test's residual half
    against them."""
    nodes = chain_nodes(chain, seed=seed, clean=clean, params=params)
    prim = chain_nodes(PRIMITIVES, seed=seed, clean=clean, params={
        **(params or {}), "fit.primitives": {
            **(params or {}).get("fit.primitives", {}), "max_pieces": max_pieces}})
    for node_id, decl in prim.items():
        if node_id == "clean":
            continue
        nodes[_PRIM + node_id] = {**decl, "inputs": {
            p: r if r.startswith("@") or r.startswith("clean.") else _PRIM + r
            for p, r in decl["inputs"].items()}}
    # the spline chain's curves go to fit.primitives too, which gives up before its
    # search when its first chain already fits worse than they do
    nodes[_PRIM + "fit"]["inputs"]["rival"] = OUTPUTS["curves"]
    nodes["choose"] = _step("fit.choose_form", {
        "points": f"{_PRIM}fit.points", "primitives": f"{_PRIM}fit.curves",
        "primitives_report": f"{_PRIM}fit.report",
        "primitives_skeleton": f"{_PRIM}fit.skeleton", "splines": OUTPUTS["curves"],
        "splines_skeleton": OUTPUTS["skeleton"], "splines_points": OUTPUTS["points"]},
        report=report.to_json())
    outputs = {port: f"choose.{port}" for port in (*OUTPUTS, "report")}
    return Expansion(nodes, outputs, {})


def run_chain(points: Points, chain: str, analysis: Any = None, seed: int = 0,
              goal: str = "accurate") -> tuple[list[Curve], Points]:
    """Run one chain in memory on ``points`` without the outliers ``analysis`` (a
    :class:`~curveflow.nodes.analyze.cloud.CloudAnalysis`) found, with the params
    auto.fit takes from it for ``goal``; returns (curves, the refined points). The same
    nodes as auto.fit's expansion, without the cache."""
    if chain not in CHAINS:
        from curveflow.graph.errors import InputError

        raise InputError(f"chain must be one of {', '.join(CHAINS)} (got {chain!r})")
    params = None
    if analysis is not None:
        from curveflow.nodes.analyze.select import measured_params

        params = measured_params(analysis, goal)
        if analysis.inliers.shape == (len(points),) and not analysis.inliers.all():
            points = points.take(analysis.inliers)
    out = run_fragment(chain_expansion(chain, seed=seed, params=params), {"points": points})
    return list(out["curves"]), out["points"]
