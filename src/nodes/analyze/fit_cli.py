"""``curveflow fit``: fit any cloud in one command, through an explicit graph.

The command analyses the cloud (:func:`curveflow.nodes.analyze.cloud.analyze_cloud`),
chooses the chain (:func:`curveflow.nodes.analyze.select.choose_chain`), writes the
equivalent graph document (:func:`explicit_graph`) and runs it through the engine, so
what ``--graph used.json`` saves is exactly what ran and ``curveflow run used.json``
reproduces it.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path
from typing import Any

from curveflow.nodes.analyze.cloud import analyze_cloud
from curveflow.nodes.analyze.select import choose_chain
from curveflow.nodes.io.atomic import atomic_output

__all__ = ["EXPORTERS", "explicit_graph", "fit_command"]

EXPORTERS = {".dxf": "export.dxf", ".ifc": "export.ifc", ".3dm": "export.3dm",
             ".svg": "export.svg", ".json": "export.json"}
SAMPLE = {"kind": "smooth_joints", "dim": 2, "n": 1500, "noise": 0.01, "seed": 0}


def _chain_nodes(chain: str, src: str) -> tuple[dict[str, Any], str, str]:
    """Explicit method nodes of a chain: (nodes, refined-result ref, curves ref); the
    same steps, in the same order and with the same settings, as ``run_chain``."""
    nodes: dict[str, Any] = {}
    fit_input = "smooth.points"
    if chain == "normal_vector":
        nodes["order"] = {"type": "preprocess.order", "inputs": {"points": src}}
        nodes["smooth"] = {"type": "method.normal_vector", "params": {"preset": "improved"},
                           "inputs": {"points": "order.points"}}
    elif chain == "spline":
        nodes["smooth"] = {"type": "preprocess.order", "inputs": {"points": src}}
    elif chain == "crawling":
        nodes["smooth"] = {"type": "method.crawling", "inputs": {"points": src}}
    elif chain == "gravity":
        nodes["gravity"] = {"type": "method.gravity",
                            "params": {"mode": "stochastic", "preset": "auto"},
                            "inputs": {"points": src}}
        nodes["smooth"] = {"type": "preprocess.order", "inputs": {"points": "gravity.points"}}
    elif chain == "trend":
        nodes["smooth"] = {"type": "method.trend", "inputs": {"points": src}}
        fit_input = "smooth.skeleton"
    elif chain == "trend_gravity":
        nodes["trend"] = {"type": "method.trend", "inputs": {"points": src}}
        nodes["smooth"] = {"type": "method.gravity", "params": {"mode": "guided",
                                                                "preset": "auto"},
                           "inputs": {"points": src, "guide": "trend.skeleton"}}
        fit_input = "smooth.skeleton"
    else:
        raise ValueError(f"unknown chain {chain!r}")
    nodes["fit"] = {"type": "fit.bspline", "inputs": {"points": fit_input}}
    return nodes, "fit.skeleton", "fit.curves"


def explicit_graph(report: Any, goal: str, input_path: str | None, out_path: str | None = None,
                   plot_path: str | None = None) -> dict[str, Any]:
    """The graph document equivalent to ``curveflow fit`` for an analysed cloud.

    Parameters
    ----------
    report : the analysis (a Report, a CloudAnalysis or its ``data`` dict); must hold
        ``chain`` or enough attributes for :func:`choose_chain`.
    goal : ``sketch``, ``accurate`` or ``topology``.
    input_path : the point file (node ``load``: io.read_points); None = the built-in
        sample (node ``load``: synth.cloud).
    out_path : curves file; the extension picks export.dxf/.ifc/.3dm/.svg/.json.
    plot_path : PNG of the result over the input (plot.overlay).

    Returns
    -------
    dict: a curveflow graph document (``Graph.from_json`` accepts it): ``load`` →
    ``clean`` (analyze.inliers, when the analysis found outliers) → the chain's method
    nodes → ``fit`` (fit.bspline) → export / plot, so a user can open, tweak and re-run
    exactly what was chosen.
    """
    data = getattr(report, "data", report)
    chain = data.get("chain") or choose_chain(data, goal)[0]
    nodes: dict[str, Any] = {}
    if input_path is None:
        nodes["load"] = {"type": "synth.cloud", "params": dict(SAMPLE)}
    else:
        nodes["load"] = {"type": "io.read_points", "params": {"path": str(input_path)}}
    src = "load.points"
    if data.get("outlier_fraction", 0.0) > 0.0:  # auto.fit drops them too
        nodes["clean"] = {"type": "analyze.inliers", "inputs": {"points": src}}
        src = "clean.points"
    extra, refined, curves = _chain_nodes(chain, src)
    nodes.update(extra)
    if out_path:
        ext = Path(out_path).suffix.lower()
        if ext not in EXPORTERS:
            raise ValueError(f"--out must end in {', '.join(EXPORTERS)} (got {out_path!r})")
        nodes["export"] = {"type": EXPORTERS[ext], "params": {"path": str(out_path)},
                           "inputs": {"curves": curves}}
    if plot_path:
        nodes["plot"] = {"type": "plot.overlay",
                         "params": {"path": str(plot_path), "title": f"{chain} ({goal})"},
                         "inputs": {"input": "load.points", "result": refined}}
    return {"curveflow": 1, "name": "curveflow-fit",
            "description": f"curveflow fit: {data.get('distribution')} cloud, goal {goal}, "
                           f"chain {chain}",
            "nodes": nodes}


def _load_points(path: str | None):
    if path is None:
        from curveflow.nodes.synth.clouds import synth_cloud

        return synth_cloud(**SAMPLE)[0]
    from curveflow.nodes.io.points_io import read_points

    return read_points(path)


def fit_command(args: argparse.Namespace) -> int:
    """Run ``curveflow fit`` (attributes: input, goal, out, plot, graph_out, cache_dir,
    quiet); prints the explanation and returns the exit code 0.

    Raises ValueError when the cloud is no curve (the CLI prints it, exit code 2).
    """
    from curveflow.graph import Graph

    quiet = bool(getattr(args, "quiet", False))
    say = (lambda *a: None) if quiet else print
    inp = getattr(args, "input", None)
    goal = getattr(args, "goal", None) or "accurate"
    if inp is None:
        say(f"no input given: fitting the built-in sample (synth.cloud {SAMPLE})")
    points = _load_points(inp)
    analysis = analyze_cloud(points.xyz, stored_ordered=points.ordered)
    chain, why = choose_chain(analysis.data, goal)
    data = {**analysis.data, "chain": chain}
    base = Path(inp).resolve().parent if inp else Path.cwd()
    doc = explicit_graph(data, goal, str(Path(inp).resolve()) if inp else None,
                         _abs(getattr(args, "out", None)), _abs(getattr(args, "plot", None)))
    graph_out = getattr(args, "graph_out", None)
    if graph_out:
        with atomic_output(graph_out) as tmp:
            Path(tmp).write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    cache = getattr(args, "cache_dir", None)
    with tempfile.TemporaryDirectory() as tmp:
        result = Graph.from_json(doc, base_dir=base).run(cache_dir=cache or tmp)
        n_curves = len(result.value("fit", "curves"))
    say(analysis.text)
    say(f"Chain: {chain} (goal {goal})")
    for w in why:
        say(f"  - {w}")
    say(f"{n_curves} curve(s) fitted")
    if getattr(args, "out", None):
        say(f"curves written to {args.out}")
    if getattr(args, "plot", None):
        say(f"plot written to {args.plot}")
    if graph_out:
        say(f"graph written to {graph_out} (run it again with: curveflow run {graph_out})")
    return 0


def _abs(path: str | None) -> str | None:
    return str(Path(path).resolve()) if path else None
