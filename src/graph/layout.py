"""A left-to-right layered layout of a graph (Sugiyama style), shared by the canvas of
``curveflow serve`` and the PNG/SVG drawings, so both show a graph the same way.

1. **Layers**: a node sits one layer right of its furthest source (longest path from
   the sources, networkx topological generations); a source feeding only later layers
   moves up to just before its first consumer.
2. **Dummies**: a wire spanning several layers gets a dummy point in each layer it
   crosses, so it is routed between the boxes instead of through them.
3. **Order** within layers: barycentre sweeps down and up over the port positions
   (a wire attached to a lower port pulls lower), keeping the order with the fewest
   crossings (counted exactly, by inversions).
4. **Coordinates**: boxes of a layer share a column; each box's y is pulled to the
   mean height of the ports it is wired to, and overlaps are removed by an isotonic
   regression (pool-adjacent-violators) that keeps the order and the gaps.

A node whose declaration has ``ui: {"x": …, "y": …}`` keeps that saved position.
Units are canvas pixels; ``(x, y)`` is a box's top-left corner, y grows downwards.
Input ports are rows on the left edge, output ports on the right edge of the box.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import networkx as nx

from curveflow.graph.registry import REGISTRY, Registry

__all__ = ["PORT_COLOURS", "STATUS_COLOURS", "Box", "Layout", "Wire", "layered_layout",
           "port_colour"]

HEADER = 40.0  # id and type lines
ROW = 20.0  # one port row
PAD = 8.0  # below the last row
MIN_WIDTH = 190.0
COLUMN_GAP = 90.0  # between the widest box of a layer and the next layer
BOX_GAP = 28.0  # between boxes of one layer
DUMMY_GAP = 14.0  # between wires passing a layer
SWEEPS = 8

#: Port colours by port type name (a wire has the colour of its source port's type).
PORT_COLOURS = {"Points": "#3a86ff", "Curve": "#e63980", "Skeleton": "#9b5de5",
                "Metrics": "#f4a300", "Report": "#2a9d8f", "Table": "#118ab2",
                "Number": "#7d8597", "Integer": "#5c677d", "Text": "#b08900",
                "Flag": "#6a994e", "Files": "#8d6e63"}
#: Node header colours by run status ("" = never run).
STATUS_COLOURS = {"executed": "#f4a261", "cached": "#8ecae6", "failed": "#e63946",
                  "skipped": "#cccccc", "stale": "#d9d9d9", "running": "#ffd166",
                  "invalid": "#ff8fa3", "": "#f1f3f5"}


def port_colour(type_name: str) -> str:
    """The colour of a port type; unknown (plugin) types get a stable hue of their name."""
    if type_name in PORT_COLOURS:
        return PORT_COLOURS[type_name]
    h = 0
    for ch in type_name:
        h = (h * 31 + ord(ch)) % 360
    r, g, b = _hsl(h / 360, 0.55, 0.48)
    return f"#{r:02x}{g:02x}{b:02x}"


def _hsl(h: float, s: float, lum: float) -> tuple[int, int, int]:
    import colorsys

    r, g, b = colorsys.hls_to_rgb(h, lum, s)
    return round(r * 255), round(g * 255), round(b * 255)


@dataclass(frozen=True)
class Box:
    """A node's box. ``inputs``/``outputs``: port → (y offset of its row centre from
    the box top, port type name)."""

    id: str
    type: str
    x: float
    y: float
    width: float
    height: float
    layer: int
    saved: bool
    inputs: Mapping[str, tuple[float, str]]
    outputs: Mapping[str, tuple[float, str]]

    def port(self, side: str, name: str) -> tuple[float, float]:
        """Canvas point of a port ("in" on the left edge, "out" on the right)."""
        ports = self.inputs if side == "in" else self.outputs
        dy = ports[name][0] if name in ports else HEADER / 2
        return (self.x if side == "in" else self.x + self.width, self.y + dy)


@dataclass(frozen=True)
class Wire:
    """One wire, with its route: source port, where it enters and leaves each layer it
    passes (a horizontal lane between that layer's boxes), target port."""

    source: str
    source_port: str
    target: str
    target_port: str
    type: str
    points: tuple[tuple[float, float], ...]


@dataclass(frozen=True)
class Layout:
    boxes: Mapping[str, Box]
    wires: tuple[Wire, ...]
    width: float
    height: float

    def to_json(self) -> dict[str, Any]:
        return {
            "width": self.width, "height": self.height,
            "nodes": {b.id: {"x": b.x, "y": b.y, "width": b.width, "height": b.height,
                             "layer": b.layer, "saved": b.saved,
                             "inputs": {p: dy for p, (dy, _) in b.inputs.items()},
                             "outputs": {p: dy for p, (dy, _) in b.outputs.items()}}
                      for b in self.boxes.values()},
            "wires": [{"source": f"{w.source}.{w.source_port}",
                       "target": f"{w.target}.{w.target_port}", "type": w.type,
                       "points": [list(p) for p in w.points]} for w in self.wires],
        }


# -- ports and wires of a document ------------------------------------------------------

def _ports(decl: Mapping[str, Any], registry: Registry, used_outputs: set[str]
           ) -> tuple[str, dict[str, str], dict[str, str]]:
    type_ = decl.get("type") if isinstance(decl.get("type"), str) else "?"
    spec = registry.get(type_) if type_ != "?" else None
    if spec is not None:
        from curveflow.graph.ports import type_name

        ins = {p: "/".join(type_name(c) for c in i.classes) for p, i in spec.inputs.items()}
        outs = {p: type_name(o.type) for p, o in spec.outputs.items()}
        return type_, ins, outs
    inputs = decl.get("inputs") if isinstance(decl.get("inputs"), Mapping) else {}
    return type_, dict.fromkeys(map(str, inputs), "?"), dict.fromkeys(sorted(used_outputs), "?")


def _wires(nodes: Mapping[str, Any]) -> list[tuple[str, str, str, str]]:
    out = []
    for node_id, decl in nodes.items():
        inputs = decl.get("inputs") if isinstance(decl, Mapping) else None
        for port, ref in (inputs or {}).items() if isinstance(inputs, Mapping) else ():
            for r in ref if isinstance(ref, list) else [ref]:
                if isinstance(r, str) and "." in r and r.split(".", 1)[0] in nodes:
                    src, src_port = r.split(".", 1)
                    out.append((src, src_port, node_id, str(port)))
    return out


def _width(node_id: str, type_: str, ins: Mapping[str, str], outs: Mapping[str, str]) -> float:
    title = max(len(node_id) * 8.0, len(type_) * 6.6) + 28
    longest_in = max((len(p) for p in ins), default=0)
    longest_out = max((len(p) for p in outs), default=0)
    return max(MIN_WIDTH, title, (longest_in + longest_out) * 6.6 + 48)


# -- layers, order, coordinates -----------------------------------------------------------

def _layers(dag: nx.DiGraph) -> dict[str, int]:
    layer: dict[str, int] = {}
    for i, gen in enumerate(nx.topological_generations(dag)):
        for n in gen:
            layer[n] = i
    for n in sorted(dag, key=lambda n: -layer[n]):  # sources move up to their consumers
        if dag.in_degree(n) == 0 and dag.out_degree(n) > 0:
            layer[n] = min(layer[s] for s in dag.successors(n)) - 1
    return layer


def _crossings(edges: Sequence[tuple[float, float]]) -> int:
    """Pairs of edges between two layers that cross: inversions of the target positions
    once sorted by source position (Fenwick tree, O(E log E))."""
    targets = [t for _, t in sorted(edges)]
    ranks = {v: i + 1 for i, v in enumerate(sorted(set(targets)))}
    tree = [0] * (len(ranks) + 1)
    count = 0
    for seen, t in enumerate(targets):
        r = ranks[t]
        i, not_above = r, 0
        while i > 0:
            not_above += tree[i]
            i -= i & -i
        count += seen - not_above
        i = r
        while i < len(tree):
            tree[i] += 1
            i += i & -i
    return count


@dataclass
class _Item:
    """A box or a dummy point in the layered graph."""

    id: str
    layer: int
    height: float
    ins: dict[str, float]  # port → y offset
    outs: dict[str, float]


def _port_offsets(names: Sequence[str]) -> dict[str, float]:
    return {p: HEADER + ROW * (i + 0.5) for i, p in enumerate(names)}


def layered_layout(nodes: Mapping[str, Any], registry: Registry = REGISTRY) -> Layout:
    """The layout of a graph document's ``nodes`` mapping (see the module docstring)."""
    nodes = {str(k): (v if isinstance(v, Mapping) else {}) for k, v in nodes.items()}
    wires = _wires(nodes)
    used: dict[str, set[str]] = {n: set() for n in nodes}
    for src, sp, _, _ in wires:
        used[src].add(sp)
    info = {n: _ports(d, registry, used[n]) for n, d in nodes.items()}
    dag = nx.DiGraph()
    dag.add_nodes_from(nodes)
    dag.add_edges_from((s, t) for s, _, t, _ in wires if s != t)
    if not nx.is_directed_acyclic_graph(dag):  # a draft with a cycle: break it for drawing
        dag = nx.DiGraph([(a, b) for a, b in dag.edges if a < b] or [])
        dag.add_nodes_from(nodes)
    layer = _layers(dag)
    items: dict[str, _Item] = {}
    for n in nodes:
        _, ins, outs = info[n]
        rows = max(len(ins), len(outs), 1)
        items[n] = _Item(n, layer[n], HEADER + ROW * rows + PAD, _port_offsets(list(ins)),
                         _port_offsets(list(outs)))
    # layered edges (a, a_port, b, b_port) between consecutive layers, through dummies;
    # the wires of one output port share their dummies (a trunk that fans out at the end)
    chains: list[list[str]] = []
    links: dict[tuple[str, str, str, str], None] = {}
    for s, sp, t, tp in wires:
        if s == t or layer[t] <= layer[s]:
            chains.append([s, t])
            continue
        chain = [s]
        for lay in range(layer[s] + 1, layer[t]):
            d = f"\0{s}.{sp}:{lay}"
            items.setdefault(d, _Item(d, lay, 0.0, {"": 0.0}, {"": 0.0}))
            chain.append(d)
        chain.append(t)
        chains.append(chain)
        for i in range(len(chain) - 1):
            links[(chain[i], sp if i == 0 else "", chain[i + 1],
                   tp if i == len(chain) - 2 else "")] = None
    order = _order(items, list(links))
    ys = _coordinates(items, list(links), order)
    # columns
    n_layers = max((it.layer for it in items.values()), default=-1) + 1
    widths = [0.0] * n_layers
    for n in nodes:
        _, ins, outs = info[n]
        widths[layer[n]] = max(widths[layer[n]], _width(n, info[n][0], ins, outs))
    xs = [0.0] * n_layers
    for i in range(1, n_layers):
        xs[i] = xs[i - 1] + widths[i - 1] + COLUMN_GAP
    boxes = {}
    for n, decl in nodes.items():
        type_, ins, outs = info[n]
        width = _width(n, type_, ins, outs)
        x, y = xs[layer[n]] + (widths[layer[n]] - width) / 2, ys[n]
        ui = decl.get("ui") if isinstance(decl.get("ui"), Mapping) else {}
        saved = all(isinstance(ui.get(k), (int, float)) and not isinstance(ui.get(k), bool)
                    and math.isfinite(ui[k]) for k in ("x", "y"))
        if saved:
            x, y = float(ui["x"]), float(ui["y"])
        boxes[n] = Box(n, type_, x, y, width, items[n].height, layer[n], saved,
                       {p: (items[n].ins[p], t) for p, t in ins.items()},
                       {p: (items[n].outs[p], t) for p, t in outs.items()})
    routed = []
    for (s, sp, t, tp), chain in zip(wires, chains):
        a, b = boxes[s], boxes[t]
        mids: list[tuple[float, float]] = []
        if not (a.saved or b.saved):  # a lane across each column it passes
            for d in chain[1:-1]:
                lay = items[d].layer
                mids += [(xs[lay], ys[d]), (xs[lay] + widths[lay], ys[d])]
        typ = b_type = a.outputs.get(sp, (0.0, "?"))[1]
        if typ == "?":
            typ = b_type
        routed.append(Wire(s, sp, t, tp, typ, (a.port("out", sp), *mids, b.port("in", tp))))
    width = max((b.x + b.width for b in boxes.values()), default=0.0)
    height = max([*(b.y + b.height for b in boxes.values()),
                  *(y for w in routed for _, y in w.points)], default=0.0)
    return Layout(boxes, tuple(routed), width, height)


def _order(items: Mapping[str, _Item], links: Sequence[tuple[str, str, str, str]]
           ) -> list[list[str]]:
    n_layers = max((it.layer for it in items.values()), default=-1) + 1
    order: list[list[str]] = [[] for _ in range(n_layers)]
    for it in items.values():  # insertion order: the document's order, dummies after
        order[it.layer].append(it.id)
    down: dict[str, list[tuple[str, str, str]]] = {k: [] for k in items}
    up: dict[str, list[tuple[str, str, str]]] = {k: [] for k in items}
    for a, ap, b, bp in links:
        down[b].append((a, ap, bp))
        up[a].append((b, bp, ap))

    def frac(item: _Item, port: str, side: str) -> float:
        ports = item.ins if side == "in" else item.outs
        n = max(len(ports), 1)
        return (list(ports).index(port) + 0.5) / n if port in ports else 0.5

    def positions(layer_nodes: list[str]) -> dict[str, int]:
        return {n: i for i, n in enumerate(layer_nodes)}

    def crossings(o: list[list[str]]) -> int:
        total = 0
        for i in range(len(o) - 1):
            pa, pb = positions(o[i]), positions(o[i + 1])
            edges = [(pa[a] + frac(items[a], ap, "out"), pb[b] + frac(items[b], bp, "in"))
                     for a, ap, b, bp in links if a in pa and b in pb]
            total += _crossings(edges)
        return total

    best, best_x = [list(lay) for lay in order], crossings(order)
    for sweep in range(SWEEPS):
        rng = range(1, n_layers) if sweep % 2 == 0 else range(n_layers - 2, -1, -1)
        for i in rng:
            ref = positions(order[i - 1] if sweep % 2 == 0 else order[i + 1])
            nbrs = down if sweep % 2 == 0 else up
            side = "out" if sweep % 2 == 0 else "in"
            own = positions(order[i])

            def key(n: str, ref: dict[str, int] = ref, nbrs: dict[str, Any] = nbrs,
                    side: str = side, own: dict[str, int] = own) -> float:
                vals = [ref[m] + frac(items[m], mp, side) for m, mp, _ in nbrs[n] if m in ref]
                return sum(vals) / len(vals) if vals else own[n]

            order[i].sort(key=key)
        x = crossings(order)
        if x < best_x:
            best, best_x = [list(lay) for lay in order], x
    return best


def _isotonic(target: Sequence[float], weight: Sequence[float]) -> list[float]:
    """Non-decreasing z minimising Σ w (z − target)² (pool adjacent violators)."""
    blocks: list[list[float]] = []  # [mean, weight, count]
    for t, w in zip(target, weight):
        blocks.append([t, w, 1])
        while len(blocks) > 1 and blocks[-2][0] > blocks[-1][0]:
            m2, w2, c2 = blocks.pop()
            m1, w1, c1 = blocks.pop()
            blocks.append([(m1 * w1 + m2 * w2) / (w1 + w2), w1 + w2, c1 + c2])
    out: list[float] = []
    for m, _, c in blocks:
        out += [m] * int(c)
    return out


def _coordinates(items: Mapping[str, _Item], links: Sequence[tuple[str, str, str, str]],
                 order: list[list[str]]) -> dict[str, float]:
    """Top y of every item: packed first, then pulled towards the wired ports."""
    def gap(a: _Item, b: _Item) -> float:
        return a.height + (DUMMY_GAP if not (a.height and b.height) else BOX_GAP)

    ys: dict[str, float] = {}
    for lay in order:
        y = 0.0
        for i, n in enumerate(lay):
            ys[n] = y
            if i + 1 < len(lay):
                y += gap(items[n], items[lay[i + 1]])
    nbr: dict[str, list[tuple[str, float, float]]] = {k: [] for k in items}
    for a, ap, b, bp in links:
        oa, ob = items[a].outs.get(ap, items[a].height / 2), items[b].ins.get(bp,
                                                                          items[b].height / 2)
        nbr[a].append((b, ob, oa))  # neighbour, its port offset, my port offset
        nbr[b].append((a, oa, ob))
    for sweep in range(SWEEPS):
        layers = order if sweep % 2 == 0 else order[::-1]
        for lay in layers:
            if not lay:
                continue
            targets, weights = [], []
            for n in lay:
                pulls = [ys[m] + om - mine for m, om, mine in nbr[n]]
                targets.append(sum(pulls) / len(pulls) if pulls else ys[n])
                weights.append(max(len(pulls), 1) * (1.0 if items[n].height else 0.5))
            offsets = [0.0]
            for i in range(1, len(lay)):
                offsets.append(offsets[-1] + gap(items[lay[i - 1]], items[lay[i]]))
            z = _isotonic([t - o for t, o in zip(targets, offsets)], weights)
            for n, zi, o in zip(lay, z, offsets):
                ys[n] = zi + o
    top = min(ys.values(), default=0.0)
    return {n: y - top for n, y in ys.items()}
