"""``curveflow graph GRAPH.json --format mermaid|dot|png|svg``: draw a graph file, nodes
coloured by the status of its last run."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from curveflow.cli.common import add_cache_dir, cache_dir, last_run_file, load
from curveflow.graph.atomic import atomic_write_bytes

NAME = "graph"
HELP = "draw a graph file"


def add_arguments(g: argparse.ArgumentParser) -> None:
    g.add_argument("graph")
    g.add_argument("--format", choices=["mermaid", "dot", "png", "svg"], default="mermaid")
    g.add_argument("--out", help="output file (png/svg: default GRAPH.<format>)")
    add_cache_dir(g)


def _last_states(record: Path) -> dict[str, str]:
    """Node statuses of the graph's last run; none when the record is missing or corrupt."""
    try:
        nodes = json.loads(record.read_bytes())["nodes"]
        return {str(n): str(r["status"]) for n, r in nodes.items()}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return {}


def run(args: argparse.Namespace) -> int:
    from curveflow.graph.drawing import draw, to_dot, to_mermaid

    graph = load(args.graph, [])
    states = _last_states(last_run_file(cache_dir(args), args.graph))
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
