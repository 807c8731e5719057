"""Pictures of graphs: Mermaid and Graphviz text, and PNG/SVG through matplotlib.

Node labels show the id and type; when the state of the last run is known, nodes are
coloured by it (executed, cached, failed, skipped).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import networkx as nx

__all__ = ["draw", "to_dot", "to_mermaid"]

COLOURS = {"executed": "#f4a261", "cached": "#8ecae6", "failed": "#e63946",
           "skipped": "#cccccc", "": "#ffffff"}


def _edges(graph: Any) -> list[tuple[str, str, str]]:
    """(source node, target node, "out → in" label) for every wire."""
    out = []
    for node_id, decl in graph.nodes.items():
        for port, ref in (decl.get("inputs") or {}).items():
            for r in ref if isinstance(ref, list) else [ref]:
                src, src_port = r.split(".", 1)
                out.append((src, node_id, f"{src_port} → {port}"))
    return out


def to_mermaid(graph: Any, states: dict[str, str] | None = None) -> str:
    states = states or {}
    lines = ["flowchart LR"]
    for node_id, decl in graph.nodes.items():
        state = states.get(node_id, "")
        extra = f"<br/><i>{state}</i>" if state else ""
        lines.append(f'  {node_id}["{node_id}<br/>{decl["type"]}{extra}"]')
    for a, b, label in _edges(graph):
        lines.append(f'  {a} -->|"{label}"| {b}')
    for state, colour in COLOURS.items():
        if state:
            lines.append(f"  classDef {state} fill:{colour}")
    for node_id, state in states.items():
        if state in COLOURS and state and node_id in graph.nodes:
            lines.append(f"  class {node_id} {state}")
    return "\n".join(lines) + "\n"


def to_dot(graph: Any, states: dict[str, str] | None = None) -> str:
    states = states or {}
    lines = [f'digraph "{graph.name}" {{', "  rankdir=LR;", "  node [shape=box, style=filled];"]
    for node_id, decl in graph.nodes.items():
        state = states.get(node_id, "")
        label = f"{node_id}\\n{decl['type']}" + (f"\\n({state})" if state else "")
        lines.append(f'  "{node_id}" [label="{label}", fillcolor="{COLOURS.get(state, "#fff")}"];')
    for a, b, label in _edges(graph):
        lines.append(f'  "{a}" -> "{b}" [label="{label}"];')
    lines.append("}")
    return "\n".join(lines) + "\n"


def draw(graph: Any, states: dict[str, str], out: Path) -> None:
    """Draw the graph as PNG or SVG (by ``out``'s suffix), written atomically."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:
        raise ValueError('drawing graphs needs matplotlib: pip install "curveflow[plot]"') \
            from exc
    g = nx.DiGraph()
    g.add_nodes_from(graph.nodes)
    g.add_edges_from((a, b) for a, b, _ in _edges(graph))
    for layer, nodes in enumerate(nx.topological_generations(g)):
        for n in nodes:
            g.nodes[n]["layer"] = layer
    pos = nx.multipartite_layout(g, subset_key="layer")
    width = max(6.0, 2.6 * (1 + max((d["layer"] for _, d in g.nodes(data=True)), default=0)))
    fig, ax = plt.subplots(figsize=(width, max(3.0, 0.9 * len(g) ** 0.75 + 2)))
    nx.draw_networkx_edges(g, pos, ax=ax, arrows=True, arrowsize=14, node_size=3000)
    for n, (x, y) in pos.items():
        state = states.get(n, "")
        text = f"{n}\n{graph.nodes[n]['type']}" + (f"\n[{state}]" if state else "")
        ax.text(x, y, text, ha="center", va="center", fontsize=8,
                bbox={"boxstyle": "round", "fc": COLOURS.get(state, "#fff"), "ec": "#333"})
    ax.set_title(graph.name)
    ax.axis("off")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out.parent, suffix=out.suffix)
    os.close(fd)
    try:
        fig.savefig(tmp, format=out.suffix.lstrip("."), dpi=110)
        os.replace(tmp, out)
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.unlink(tmp)
