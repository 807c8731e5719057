"""Draw the package map of curveflow: which part imports which (docs/architecture.md).

Run: ``python docs/figures/module_graph.py`` (writes docs/figures/modules.svg; with
``--png`` also a PNG next to it, to look at).
Every module under ``src/`` is read with ``ast``; its ``curveflow.*`` imports are folded
to parts (the engine ``graph``, ``cli``, ``serve``, ``nodes.types``, ``nodes.geometry``
and each job folder ``nodes.<job>``), and the parts are drawn in layers: a part sits
above everything it imports, so arrows point down. Box labels give the line count.
"""

from __future__ import annotations

import ast
import sys
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import networkx as nx

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "src"
OUT = Path(__file__).resolve().parent / "modules"


def part(module: str) -> str | None:
    """The part a dotted ``curveflow.…`` module belongs to."""
    bits = module.split(".")
    if bits[0] != "curveflow" or len(bits) < 2:
        return None
    if bits[1] != "nodes":
        return bits[1] if bits[1] in ("graph", "cli", "serve") else None
    return "nodes" if len(bits) < 3 else f"nodes.{bits[2]}"


def module_name(path: Path) -> str:
    rel = path.relative_to(SRC).with_suffix("")
    bits = [b for b in rel.parts if b != "__init__"]
    return ".".join(["curveflow", *bits])


def collect() -> tuple[nx.DiGraph, dict[str, int]]:
    g, size = nx.DiGraph(), defaultdict(int)
    for path in SRC.rglob("*.py"):
        if "static" in path.parts:
            continue
        me = module_name(path)
        mine = part(me)
        if mine is None or mine == "nodes":
            continue
        text = path.read_text()
        size[mine] += len(text.splitlines())
        g.add_node(mine)
        for node in ast.walk(ast.parse(text)):
            names = []
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            for name in names:
                other = part(name)
                if other and other not in (mine, "nodes"):
                    g.add_edge(mine, other)
    return g, dict(size)


def layers(g: nx.DiGraph) -> dict[str, int]:
    """Height of each part: 0 for parts importing nothing, else 1 + the highest part it
    imports (cycles, if any, are cut at their first edge found)."""
    h = g.copy()
    while not nx.is_directed_acyclic_graph(h):
        h.remove_edge(*nx.find_cycle(h)[0][:2])
    level: dict[str, int] = {}
    for n in reversed(list(nx.topological_sort(h))):
        level[n] = 1 + max((level[m] for m in h.successors(n)), default=-1)
    return level


def draw(png: bool = False) -> None:
    g, size = collect()
    level = layers(g)
    rows: dict[int, list[str]] = defaultdict(list)
    for n, lv in level.items():
        rows[lv].append(n)
    pos = {}
    for lv, names in rows.items():
        names.sort()
        for i, n in enumerate(names):
            pos[n] = ((i + 0.5) / len(names), lv)
    fig, ax = plt.subplots(figsize=(14, 1.6 * (max(rows) + 1) + 1))
    for a, b in g.edges:
        (x0, y0), (x1, y1) = pos[a], pos[b]
        engine = b == "graph"  # everything imports the engine: drawn faint
        ax.annotate("", xy=(x1, y1 + 0.18), xytext=(x0, y0 - 0.18),
                    arrowprops={"arrowstyle": "->", "color": "#c8c8c8" if engine else "#555555",
                                "lw": 0.6 if engine else 1.0, "shrinkA": 0, "shrinkB": 0})
    colour = {"graph": "#8ecae6", "cli": "#f4a261", "serve": "#f4a261",
              "nodes.types": "#b7e4c7", "nodes.geometry": "#b7e4c7"}
    for n, (x, y) in pos.items():
        ax.text(x, y, f"{n}\n{size.get(n, 0):,} lines", ha="center", va="center",
                fontsize=10, bbox={"boxstyle": "round,pad=0.4", "fc": colour.get(n, "#ffffff"),
                                   "ec": "#333333"})
    ax.set_xlim(-0.02, 1.02)
    ax.set_ylim(-0.6, max(rows) + 0.6)
    ax.axis("off")
    ax.set_title("curveflow: who imports whom (arrows point to the imported part)")
    fig.tight_layout()
    for ext in ("svg", "png") if png else ("svg",):
        fig.savefig(OUT.with_suffix(f".{ext}"), dpi=110)
    print(f"wrote {OUT}.svg: {g.number_of_nodes()} parts, {g.number_of_edges()} imports")


if __name__ == "__main__":
    draw(png="--png" in sys.argv)
