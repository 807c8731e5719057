"""``curveflow fit [INPUT]``: measure a cloud, choose and run a method chain, write the
curves and the explicit graph that ran.

The command runs one small graph through the engine: ``load`` (io.read_points, or the
built-in sample) → ``auto`` (auto.fit) → ``export`` / ``plot``. ``auto.fit`` analyses
the cloud, chooses the chain and expands into the chain's nodes
(:mod:`curveflow.nodes.analyze.chains`), which the scheduler runs and caches step by
step. ``--graph used.json`` writes the run's explicit graph (each expanded node replaced
by the nodes it ran, :meth:`~curveflow.graph.RunResult.explicit_graph`), so
``curveflow run used.json`` with the same cache recomputes nothing, and a user can open,
tweak and re-run exactly what was chosen.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from curveflow.cli.common import add_cache_dir, cache_dir
from curveflow.graph.errors import InputError

NAME = "fit"
HELP = "fit curves to a point-cloud file in one command"

__all__ = ["EXPORTERS", "SAMPLE", "fit_graph"]

EXPORTERS = {".dxf": "export.dxf", ".ifc": "export.ifc", ".3dm": "export.3dm",
             ".svg": "export.svg", ".json": "export.json"}
SAMPLE = {"kind": "smooth_joints", "dim": 2, "n": 1500, "noise": 0.01, "seed": 0}


def add_arguments(f: argparse.ArgumentParser) -> None:
    f.add_argument("input", nargs="?", help="point-cloud file (a built-in sample if omitted)")
    f.add_argument("--goal", choices=["sketch", "accurate", "topology"], default="accurate")
    f.add_argument("--form", choices=["auto", "primitives", "free_form"], default="auto",
                   help="primitives: lines and arcs only (a CAD drawing); free_form: "
                        "splines only; auto: primitives when they explain the section")
    f.add_argument("--ordered", action="store_true",
                   help="the file's rows are a sequence along the section (a profile "
                        "scan, a total-station traverse): the order is used, and tested")
    f.add_argument("--out", help="curves file (" + ", ".join(EXPORTERS) + ")")
    f.add_argument("--plot", help="PNG picture of the result")
    f.add_argument("--graph", dest="graph_out", help="write the explicit graph that ran here")
    add_cache_dir(f)
    f.add_argument("--quiet", action="store_true")


def fit_graph(input_path: str | None, goal: str = "accurate", out_path: str | None = None,
              plot_path: str | None = None, form: str = "auto", ordered: bool = False
              ) -> dict[str, Any]:
    """The graph document ``curveflow fit`` runs.

    input_path : the point file (node ``load``: io.read_points); None = the built-in
        sample (node ``load``: synth.cloud with :data:`SAMPLE`).
    goal : ``sketch``, ``accurate`` or ``topology`` (auto.fit's goal).
    out_path : curves file; its extension picks the exporter (:data:`EXPORTERS`).
    plot_path : PNG of the fitted curves over the input (plot.overlay).
    form : auto.fit's ``form`` (``auto``, ``primitives``, ``free_form``).
    ordered : the file's rows are an ordered sequence (io.read_points' ``ordered``).
    """
    nodes: dict[str, Any] = {}
    if input_path is None:
        nodes["load"] = {"type": "synth.cloud", "params": dict(SAMPLE)}
    else:
        nodes["load"] = {"type": "io.read_points", "params": {
            "path": str(input_path), **({"ordered": True} if ordered else {})}}
    nodes["auto"] = {"type": "auto.fit",
                     "params": {"goal": goal, **({"form": form} if form != "auto" else {})},
                     "inputs": {"points": "load.points"}}
    if out_path:
        ext = Path(out_path).suffix.lower()
        if ext not in EXPORTERS:
            raise InputError(f"--out must end in {', '.join(EXPORTERS)} (got {out_path!r})")
        nodes["export"] = {"type": EXPORTERS[ext], "params": {"path": str(out_path)},
                           "inputs": {"curves": "auto.curves"}}
    if plot_path:
        nodes["plot"] = {"type": "plot.overlay",
                         "params": {"path": str(plot_path), "title": f"curveflow fit ({goal})"},
                         "inputs": {"input": "load.points", "result": "auto.skeleton"}}
    return {"curveflow": 1, "name": "curveflow-fit",
            "description": f"curveflow fit, goal {goal}", "nodes": nodes}


def _abs(path: str | None) -> str | None:
    return str(Path(path).resolve()) if path else None


def run(args: argparse.Namespace) -> int:
    """Run ``curveflow fit``; prints the analysis and the choice. Exit 0, or 2 (1 for an
    internal failure) with a message naming the input file and the failing node."""
    from curveflow.graph import Graph
    from curveflow.graph.atomic import atomic_write_bytes

    say = (lambda *a: None) if args.quiet else print
    inp = args.input
    what = inp if inp else "the built-in sample"
    if inp is None:
        say(f"no input given: fitting the built-in sample (synth.cloud {SAMPLE})")
    doc = fit_graph(_abs(inp), args.goal, _abs(args.out), _abs(args.plot), args.form,
                    args.ordered)
    result = Graph.from_json(doc).run(cache_dir=cache_dir(args), raise_on_error=False)
    failed = [r for r in result.records.values() if r.status == "failed"]
    if failed:
        for rec in (r for r in failed if "/" not in r.id):  # these include inner reasons
            print(f"error: fitting {what}: nodes.{rec.id} ({rec.type}) failed: {rec.error}",
                  file=sys.stderr)
        return 1 if any(r.internal for r in failed) else 2
    report = result.value("auto", "report")
    say(report.text)
    ran = [n for n in result.records if n.startswith("auto/")]
    say(f"{len(result.value('auto', 'curves'))} curve(s) fitted by "
        + " → ".join(result.records[n].type for n in ran)
        + f" ({len(result.executed)} node(s) executed, {len(result.cached)} cached)")
    if args.out:
        say(f"curves written to {args.out}")
    if args.plot:
        say(f"plot written to {args.plot}")
    if args.graph_out:
        explicit = result.explicit_graph()
        kind = report["distribution"] or "ordered"  # None: a curve along the order only
        explicit["description"] = (f"curveflow fit: {kind} cloud, goal "
                                   f"{args.goal}, chain {report['chain']}")
        text = json.dumps(explicit, indent=2) + "\n"
        atomic_write_bytes(Path(args.graph_out), text.encode("utf-8"))
        say(f"graph written to {args.graph_out} (run it again with: "
            f"curveflow run {args.graph_out})")
    return 0
