"""``curveflow validate GRAPH.json``: check a graph file without running it — the graph,
its params and the files it reads and writes, exactly as ``run`` checks them first."""

from __future__ import annotations

import argparse

from curveflow.cli.common import load

NAME = "validate"
HELP = "check a graph file (and the files it reads and writes) without running it"


def add_arguments(v: argparse.ArgumentParser) -> None:
    v.add_argument("graph")
    v.add_argument("--set", action="append", default=[], metavar="NODE.PARAM=VALUE")


def run(args: argparse.Namespace) -> int:
    graph = load(args.graph, args.set)
    graph.check()
    print(f"{args.graph}: valid ({len(graph.nodes)} nodes)")
    return 0
