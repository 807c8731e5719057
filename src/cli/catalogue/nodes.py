"""``curveflow nodes``: list the registered node types."""

from __future__ import annotations

import argparse
import json

from curveflow.graph.registry import REGISTRY

NAME = "nodes"
HELP = "list node types"


def add_arguments(n: argparse.ArgumentParser) -> None:
    n.add_argument("--json", action="store_true", help="full descriptions as JSON")


def run(args: argparse.Namespace) -> int:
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
