"""``curveflow validate GRAPH.json``: check a graph file without running it."""

from __future__ import annotations

import argparse

from curveflow.cli.common import load

NAME = "validate"
HELP = "check a graph file without running it"


def add_arguments(v: argparse.ArgumentParser) -> None:
    v.add_argument("graph")
    v.add_argument("--set", action="append", default=[], metavar="NODE.PARAM=VALUE")


def run(args: argparse.Namespace) -> int:
    graph = load(args.graph, args.set)
    print(f"{args.graph}: valid ({len(graph.nodes)} nodes)")
    return 0
