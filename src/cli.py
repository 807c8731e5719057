"""The ``curveflow`` command line.

Exit codes: 0 success; 2 a user error (invalid graph, bad params, missing file, bad
input data), printed as a message without a traceback; 1 an internal failure of a node
(printed with its traceback).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from curveflow.graph.errors import GraphError, Problem, UserError
from curveflow.graph.executors import EXECUTORS
from curveflow.graph.keys import digest
from curveflow.graph.model import Graph, RunResult, load_graph_document
from curveflow.graph.registry import REGISTRY
from curveflow.graph.scheduler import ProgressEvent, resolve_path
from curveflow.graph.store import DiskStore, atomic_write_bytes, default_cache_dir

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="curveflow", description="Node-based curve fitting for "
                                "point clouds (HBIM).")
    sub = p.add_subparsers(dest="command", required=True)

    def cache_opts(sp: argparse.ArgumentParser) -> None:
        sp.add_argument("--cache-dir", help=f"disk cache folder (default {default_cache_dir()})")

    r = sub.add_parser("run", help="run a graph file")
    r.add_argument("graph")
    r.add_argument("--set", action="append", default=[], metavar="NODE.PARAM=VALUE",
                   help="override a param (value parsed as JSON, else taken as a string)")
    cache_opts(r)
    r.add_argument("--no-cache", action="store_true", help="recompute everything, store nothing")
    r.add_argument("--executor", choices=EXECUTORS, default="threads")
    r.add_argument("--dask-address", help="scheduler address for --executor dask")
    r.add_argument("--workers", type=int, help="number of workers")
    r.add_argument("--report", help="write a JSON run report here")
    r.add_argument("--quiet", action="store_true", help="print nothing but errors")

    v = sub.add_parser("validate", help="check a graph file without running it")
    v.add_argument("graph")
    v.add_argument("--set", action="append", default=[], metavar="NODE.PARAM=VALUE")

    n = sub.add_parser("nodes", help="list node types")
    n.add_argument("--json", action="store_true", help="full descriptions as JSON")

    sub.add_parser("schema", help="print the JSON Schema of graph files")

    g = sub.add_parser("graph", help="draw a graph file")
    g.add_argument("graph")
    g.add_argument("--format", choices=["mermaid", "dot", "png", "svg"], default="mermaid")
    g.add_argument("--out", help="output file (png/svg: default GRAPH.<format>)")
    cache_opts(g)

    c = sub.add_parser("cache", help="inspect or clear the disk cache")
    c.add_argument("action", choices=["info", "clear"])
    cache_opts(c)

    f = sub.add_parser("fit", help="fit curves to a point-cloud file in one command")
    f.add_argument("input", nargs="?", help="point-cloud file (a built-in sample if omitted)")
    f.add_argument("--goal", choices=["sketch", "accurate", "topology"], default="accurate")
    f.add_argument("--out", help="curves file (.dxf, .ifc, .3dm, .svg, .json)")
    f.add_argument("--plot", help="PNG picture of the result")
    f.add_argument("--graph", dest="graph_out", help="write the equivalent graph here")
    cache_opts(f)
    f.add_argument("--quiet", action="store_true")
    return p


def _parse_value(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def apply_overrides(doc: dict[str, Any], sets: Sequence[str]) -> dict[str, Any]:
    """A copy of ``doc`` with ``NODE.PARAM=VALUE`` overrides; relative path params given
    on the command line resolve against the working directory."""
    doc = json.loads(json.dumps(doc))
    problems = []
    nodes = doc.get("nodes") if isinstance(doc.get("nodes"), dict) else {}
    for item in sets:
        target, sep, raw = item.partition("=")
        node_id, dot, param = target.partition(".")
        if not sep or not dot or not param:
            problems.append(Problem(f"--set {item}", "must look like NODE.PARAM=VALUE"))
            continue
        if node_id not in nodes or not isinstance(nodes[node_id], dict):
            problems.append(Problem(f"--set {item}", f"there is no node {node_id!r}"))
            continue
        value = _parse_value(raw)
        spec = REGISTRY.get(nodes[node_id].get("type", ""))
        if spec is not None and isinstance(value, str) and (
                param in spec.path_params("read") or param in spec.path_params("write")):
            value = resolve_path(value, Path.cwd())
        nodes[node_id].setdefault("params", {})[param] = value
    if problems:
        raise GraphError(problems)
    return doc


def _load(path: str, sets: Sequence[str]) -> Graph:
    doc = apply_overrides(load_graph_document(path), sets)
    return Graph.from_json(doc, base_dir=Path(path).resolve().parent)


def _last_run_file(cache_dir: Path, graph_path: str) -> Path:
    return cache_dir / "runs" / f"{digest('run', str(Path(graph_path).resolve()))}.json"


def _progress() -> tuple[Any, Any]:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                   TextColumn("tasks {task.fields[tasks]}"), transient=True)
    tid = bar.add_task("running", total=None, tasks="0/0")

    def update(ev: ProgressEvent) -> None:
        inside = "" if ev.task_fraction is None else \
            f" {ev.message} {ev.task_fraction:.0%}".replace("  ", " ")
        bar.update(tid, completed=ev.nodes_done, total=ev.nodes_total,
                   description=f"node {ev.node_id}{inside}",
                   tasks=f"{ev.tasks_done}/{ev.tasks_total}")

    return bar, update


def _print_table(result: RunResult, seconds: float) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"{result.graph.name}: {len(result.executed)} executed, "
                    f"{len(result.cached)} cached, {seconds:.2f} s")
    for col in ("node", "type", "status", "seconds", "output"):
        t.add_column(col, justify="right" if col == "seconds" else "left")
    for node_id, rec in result.records.items():
        t.add_row(node_id, rec.type, rec.status, f"{rec.seconds:.3f}",
                  rec.error.splitlines()[0] if rec.error else rec.summary)
    Console(width=160).print(t)


def cmd_run(args: argparse.Namespace) -> int:
    graph = _load(args.graph, args.set)
    cache_dir = Path(args.cache_dir) if args.cache_dir else default_cache_dir()
    show = not args.quiet and sys.stderr.isatty()
    bar, update = _progress() if show else (None, None)
    t0 = time.perf_counter()
    try:
        if bar is not None:
            bar.start()
        result = graph.run(cache_dir=cache_dir, use_cache=not args.no_cache,
                           executor=args.executor, workers=args.workers,
                           dask_address=args.dask_address, progress=update,
                           raise_on_error=False)
    finally:
        if bar is not None:
            bar.stop()
    seconds = time.perf_counter() - t0
    report = result.report()
    report["seconds"] = round(seconds, 6)
    if args.report:
        atomic_write_bytes(Path(args.report), json.dumps(report, indent=2).encode())
    if not args.no_cache:
        atomic_write_bytes(_last_run_file(cache_dir, args.graph), json.dumps(report).encode())
    if not args.quiet:
        _print_table(result, seconds)
    failures = [r for r in result.records.values() if r.status == "failed"]
    if failures:
        for rec in failures:
            print(f"error: nodes.{rec.id} ({rec.type}) failed: {rec.error}", file=sys.stderr)
        return 1 if any(r.internal for r in failures) else 2
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    graph = _load(args.graph, args.set)
    print(f"{args.graph}: valid ({len(graph.nodes)} nodes)")
    return 0


def cmd_nodes(args: argparse.Namespace) -> int:
    specs = list(REGISTRY)
    if args.json:
        print(json.dumps([s.describe() for s in specs], indent=2, default=str))
        return 0
    for s in specs:
        first = s.doc.splitlines()[0] if s.doc else ""
        ins = ", ".join(s.inputs) or "-"
        outs = ", ".join(s.outputs)
        print(f"{s.type_name:<24} v{s.version:<4} ({ins}) -> ({outs})  {first}")
    return 0


def graph_schema() -> dict[str, Any]:
    """JSON Schema of graph files: one alternative per registered node type."""
    defs: dict[str, Any] = {}
    alternatives = []
    for s in REGISTRY:
        schema = s.params.model_json_schema(ref_template="#/$defs/{model}")
        defs.update(schema.pop("$defs", {}))
        name = s.type_name.replace(".", "_") + "_params"
        defs[name] = schema
        ref = {"type": "string", "pattern": r"^[A-Za-z_][A-Za-z0-9_\-]*\.[A-Za-z_]\w*$"}
        alternatives.append({
            "type": "object", "additionalProperties": False, "required": ["type"],
            "properties": {
                "type": {"const": s.type_name}, "params": {"$ref": f"#/$defs/{name}"},
                "inputs": {"type": "object", "additionalProperties": False,
                           "properties": {p: {"anyOf": [ref, {"type": "array", "items": ref}]}
                                          for p in s.inputs}},
                "comment": {"type": "string"}, "ui": {}}})
    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": "curveflow graph", "type": "object", "additionalProperties": False,
            "required": ["curveflow", "nodes"],
            "properties": {"curveflow": {"const": 1}, "name": {"type": "string"},
                           "description": {"type": "string"},
                           "nodes": {"type": "object",
                                     "propertyNames": {"pattern": r"^[A-Za-z_][A-Za-z0-9_\-]*$"},
                                     "additionalProperties": {"oneOf": alternatives}}},
            "$defs": defs}


def cmd_schema(args: argparse.Namespace) -> int:
    print(json.dumps(graph_schema(), indent=2))
    return 0


def cmd_graph(args: argparse.Namespace) -> int:
    from curveflow.graph.drawing import draw, to_dot, to_mermaid

    graph = _load(args.graph, [])
    cache_dir = Path(args.cache_dir) if args.cache_dir else default_cache_dir()
    states: dict[str, str] = {}
    last = _last_run_file(cache_dir, args.graph)
    if last.exists():
        states = {n: r["status"] for n, r in json.loads(last.read_text())["nodes"].items()}
    if args.format in ("mermaid", "dot"):
        text = (to_mermaid if args.format == "mermaid" else to_dot)(graph, states)
        if args.out:
            atomic_write_bytes(Path(args.out), text.encode())
        else:
            print(text)
        return 0
    out = Path(args.out or Path(args.graph).with_suffix(f".{args.format}"))
    draw(graph, states, out)
    print(f"wrote {out}")
    return 0


def cmd_cache(args: argparse.Namespace) -> int:
    store = DiskStore(Path(args.cache_dir) if args.cache_dir else default_cache_dir())
    if args.action == "info":
        info = store.info()
        print(f"cache {info['path']}: {info['tasks']} task entries, {info['blobs']} blobs, "
              f"{info['bytes'] / 1e6:.1f} MB")
    else:
        store.clear()
        print(f"cleared {store.root}")
    return 0


def cmd_fit(args: argparse.Namespace) -> int:
    from curveflow.nodes.analyze.fit_cli import fit_command

    return fit_command(args)


COMMANDS = {"run": cmd_run, "validate": cmd_validate, "nodes": cmd_nodes, "schema": cmd_schema,
            "graph": cmd_graph, "cache": cmd_cache, "fit": cmd_fit}


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except GraphError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (UserError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
