"""Pictures of graphs: Mermaid and Graphviz text, and PNG/SVG through matplotlib.

The PNG/SVG picture uses the layered layout of :mod:`curveflow.graph.layout`, the one
the canvas of ``curveflow serve`` shows: boxes left to right, named input ports on the
left and outputs on the right, wires coloured by port type and routed between the
boxes, headers coloured by the status of the last run (executed, cached, failed,
skipped), with a legend of both.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from curveflow.graph.atomic import atomic_output
from curveflow.graph.errors import UserError
from curveflow.graph.layout import (
    HEADER,
    STATUS_COLOURS,
    Box,
    Layout,
    Wire,
    layered_layout,
    port_colour,
)

__all__ = ["draw", "to_dot", "to_mermaid"]

MARGIN = 40.0  # px around the drawing
TITLE = 46.0  # px above it for the title
LEGEND = 34.0  # px below it for the legend
DPI = 100  # so that one layout unit is one pixel of the PNG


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
    for state, colour in STATUS_COLOURS.items():
        if state:
            lines.append(f"  classDef {state} fill:{colour}")
    for node_id, state in states.items():
        if state in STATUS_COLOURS and state and node_id in graph.nodes:
            lines.append(f"  class {node_id} {state}")
    return "\n".join(lines) + "\n"


def to_dot(graph: Any, states: dict[str, str] | None = None) -> str:
    states = states or {}
    lines = [f'digraph "{graph.name}" {{', "  rankdir=LR;", "  node [shape=box, style=filled];"]
    for node_id, decl in graph.nodes.items():
        state = states.get(node_id, "")
        label = f"{node_id}\\n{decl['type']}" + (f"\\n({state})" if state else "")
        fill = STATUS_COLOURS.get(state, "#ffffff")
        lines.append(f'  "{node_id}" [label="{label}", fillcolor="{fill}"];')
    for a, b, label in _edges(graph):
        lines.append(f'  "{a}" -> "{b}" [label="{label}"];')
    lines.append("}")
    return "\n".join(lines) + "\n"


def _wire_path(w: Wire) -> Any:
    """A smooth path through the wire's route: one cubic Bézier per segment, leaving
    and entering every point horizontally (as wires do on a node canvas)."""
    from matplotlib.path import Path as MPath

    verts, codes = [w.points[0]], [MPath.MOVETO]
    for (x0, y0), (x1, y1) in zip(w.points, w.points[1:]):
        dx = max(abs(x1 - x0) / 2, 30.0)
        verts += [(x0 + dx, y0), (x1 - dx, y1), (x1, y1)]
        codes += [MPath.CURVE4] * 3
    return MPath(verts, codes)


def _draw_box(ax: Any, b: Box, state: str) -> None:
    from matplotlib.patches import Circle, FancyBboxPatch, Rectangle

    ax.add_patch(FancyBboxPatch((b.x, b.y), b.width, b.height, boxstyle="round,pad=0,"
                                "rounding_size=6", fc="white", ec="#343a40", lw=1.2,
                                zorder=3))
    ax.add_patch(Rectangle((b.x + 0.6, b.y + 0.6), b.width - 1.2, HEADER - 1.2,
                           fc=STATUS_COLOURS.get(state, STATUS_COLOURS[""]), ec="none",
                           zorder=3.1))
    ax.plot([b.x, b.x + b.width], [b.y + HEADER, b.y + HEADER], color="#adb5bd", lw=0.8,
            zorder=3.2)
    on_red = state == "failed"  # dark grey on the failed red is unreadable: white
    ax.text(b.x + 10, b.y + 15, b.id, fontsize=10, fontweight="bold", va="center",
            ha="left", color="#ffffff" if on_red else "#212529", zorder=4)
    kind = b.type + (f"  ·  {state}" if state else "")
    ax.text(b.x + 10, b.y + 31, kind, fontsize=7.5, va="center", ha="left",
            color="#ffffff" if on_red else "#495057", zorder=4)
    for side, ports in (("in", b.inputs), ("out", b.outputs)):
        for name, (dy, typ) in ports.items():
            x = b.x if side == "in" else b.x + b.width
            ax.add_patch(Circle((x, b.y + dy), 4.5, fc=port_colour(typ.split("/")[0]),
                                ec="#343a40", lw=0.8, zorder=5))
            ax.text(x + (9 if side == "in" else -9), b.y + dy, name, fontsize=7.5,
                    va="center", ha="left" if side == "in" else "right", color="#343a40",
                    zorder=4)


def _legend(ax: Any, layout: Layout, states: dict[str, str], y: float) -> None:
    from matplotlib.patches import Circle, Rectangle

    x = 0.0
    shown = [s for s in ("executed", "cached", "failed", "skipped")
             if s in {states.get(n, "") for n in layout.boxes}]
    for s in shown:
        ax.add_patch(Rectangle((x, y - 7), 22, 14, fc=STATUS_COLOURS[s], ec="#343a40",
                               lw=0.8))
        ax.text(x + 28, y, s, fontsize=8, va="center")
        x += 40 + 7 * len(s)
    if shown:
        x += 20
    types = sorted({t.split("/")[0] for b in layout.boxes.values()
                    for _, t in (*b.inputs.values(), *b.outputs.values())})
    for t in types:
        ax.add_patch(Circle((x + 5, y), 4.5, fc=port_colour(t), ec="#343a40", lw=0.8))
        ax.text(x + 14, y, t, fontsize=8, va="center")
        x += 30 + 6.5 * len(t)


def draw(graph: Any, states: dict[str, str], out: Path) -> None:
    """Draw the graph as PNG or SVG (by ``out``'s suffix), written atomically."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.patches import PathPatch
    except ImportError as exc:
        raise UserError('drawing graphs needs matplotlib: pip install "curveflow[plot]"') \
            from exc
    layout = layered_layout(graph.nodes, graph.registry)
    width = max(layout.width, 480.0) + 2 * MARGIN
    height = layout.height + 2 * MARGIN + TITLE + LEGEND
    fig = plt.figure(figsize=(width / DPI, height / DPI), dpi=DPI)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(-MARGIN, width - MARGIN)
    ax.set_ylim(height - MARGIN - TITLE, -MARGIN - TITLE)  # y down, as on the canvas
    ax.axis("off")
    ax.text(0, -TITLE / 2 - 6, graph.name, fontsize=13, fontweight="bold", va="center")
    for w in layout.wires:
        ax.add_patch(PathPatch(_wire_path(w), fc="none", ec=port_colour(w.type.split("/")[0]),
                               lw=1.8, alpha=0.9, zorder=2, capstyle="round"))
    for b in layout.boxes.values():
        _draw_box(ax, b, states.get(b.id, ""))
    _legend(ax, layout, states, layout.height + LEGEND / 2 + 10)
    try:
        with atomic_output(out) as tmp, matplotlib.rc_context({"svg.fonttype": "none"}):
            fig.savefig(tmp, format=out.suffix.lstrip("."), dpi=DPI)  # SVG text stays text
    finally:
        plt.close(fig)
