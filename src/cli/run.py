"""``curveflow run GRAPH.json``: run a graph, show progress and a per-node table."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from curveflow.cli.common import (
    add_cache_dir,
    cache_dir,
    last_run_file,
    load,
    positive_int,
    write_traceback,
)
from curveflow.graph.atomic import atomic_write_bytes
from curveflow.graph.executors import executor_names
from curveflow.graph.model import RunResult
from curveflow.graph.scheduler import ProgressEvent

NAME = "run"
HELP = "run a graph file"


def add_arguments(r: argparse.ArgumentParser) -> None:
    r.add_argument("graph")
    r.add_argument("--set", action="append", default=[], metavar="NODE.PARAM=VALUE",
                   help="override a param (value parsed as JSON, else taken as a string)")
    add_cache_dir(r)
    r.add_argument("--no-cache", action="store_true", help="recompute everything, store nothing")
    r.add_argument("--verify-inputs", action="store_true",
                   help="hash every input and output file instead of trusting size, times "
                        "and inode")
    r.add_argument("--executor", choices=executor_names(), default="threads")
    r.add_argument("--dask-address", help="scheduler address for --executor dask")
    r.add_argument("--workers", type=positive_int, help="number of workers")
    r.add_argument("--report", help="write a JSON run report here")
    r.add_argument("--quiet", action="store_true", help="print nothing but errors")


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
                    f"{len(result.cached)} cached, {seconds:.2f} s",
              caption="seconds: this run's time on the node (for a cached node, its lookup); "
                      "computed in: how long computing it took", caption_justify="left")
    for col in ("node", "type", "status", "seconds", "computed in", "output"):
        t.add_column(col, justify="right" if col in ("seconds", "computed in") else "left")
    for node_id, rec in result.records.items():
        computed = f"{rec.computed_seconds:.3f}" if rec.status in ("executed", "cached") else ""
        t.add_row(node_id, rec.type, rec.status, f"{rec.seconds:.3f}", computed,
                  rec.error.splitlines()[0] if rec.error else rec.summary)
    Console(width=160).print(t)


def _add_reports(report: dict[str, Any], result: RunResult) -> None:
    """Put the data of every ``Report`` output (``export.lengths``' measured and
    inferred length per section, ``analyze.cloud``'s analysis, …) into the node's entry
    of the JSON report, ``reports[port]`` (a list for a node run once per item): the
    run table shows only their first line."""
    from curveflow.nodes.types import Report

    plan = result.graph.plan()
    for node_id, rec in result.records.items():
        if rec.status not in ("executed", "cached") or node_id not in plan.nodes:
            continue
        spec = plan.nodes[node_id].spec
        ports = [p for p, out in spec.outputs.items() if out.type is Report]
        found = {}
        for port in ports:
            value = result.value(node_id, port)
            found[port] = ([v.to_json() for v in value] if isinstance(value, list)
                           else value.to_json())
        if found:
            report["nodes"][node_id]["reports"] = found


def run(args: argparse.Namespace) -> int:
    graph = load(args.graph, args.set)
    cache = cache_dir(args)
    show = not args.quiet and sys.stderr.isatty()
    bar, update = _progress() if show else (None, None)
    t0 = time.perf_counter()
    try:
        if bar is not None:
            bar.start()
        result = graph.run(cache_dir=cache, use_cache=not args.no_cache,
                           executor=args.executor, workers=args.workers,
                           dask_address=args.dask_address, progress=update,
                           raise_on_error=False, verify_inputs=args.verify_inputs)
    finally:
        if bar is not None:
            bar.stop()
    seconds = time.perf_counter() - t0
    report = result.report()
    report["seconds"] = round(seconds, 6)
    _add_reports(report, result)
    if args.report:
        atomic_write_bytes(Path(args.report), json.dumps(report, indent=2).encode())
    if not args.no_cache:
        atomic_write_bytes(last_run_file(cache, args.graph), json.dumps(report).encode())
    if not args.quiet:
        _print_table(result, seconds)
    failures = [r for r in result.records.values() if r.status == "failed"]
    for rec in failures:
        if not rec.internal:
            print(f"error: nodes.{rec.id} ({rec.type}) failed: {rec.error}", file=sys.stderr)
            continue
        where = write_traceback(rec.traceback or rec.error, f"{rec.id}",
                                None if args.no_cache else cache)
        print(f"internal error (a bug, not a problem with your graph or data) in "
              f"nodes.{rec.id} ({rec.type}): {rec.error.splitlines()[0]}\n"
              f"  the traceback is in {where} (and in --report); please report it",
              file=sys.stderr)
    if failures:
        return 1 if any(r.internal for r in failures) else 2
    return 0
