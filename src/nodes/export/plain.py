"""Exports written by us: SVG (2D drawing) and curveflow curve JSON (lossless)."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from xml.sax.saxutils import quoteattr

import numpy as np

from curveflow.nodes.export.geometry import Item
from curveflow.nodes.io.atomic import atomic_output
from curveflow.nodes.types import Curve, Points, Skeleton

__all__ = ["curve_json", "write_json", "write_svg"]

JSON_FORMAT = "curveflow.curves"


def _sample(it: Item, per_span: int) -> np.ndarray:
    if it.curve is None:
        return it.points
    spans = max(1, len(np.unique(it.curve.knots)) - 1)
    return it.curve.sample(per_span * spans + (0 if it.curve.closed else 1))


def write_svg(items: list[Item], path: str, per_span: int = 32, stroke: float = 0.0) -> str:
    """2D SVG: one ``<polyline>``/``<polygon>`` per item (curves sampled ``per_span``
    times per knot span), grouped per layer, in a viewBox around the drawing with y
    flipped (SVG's y axis points down). ``stroke`` 0 → 0.2 % of the drawing size."""
    if per_span < 1:
        raise ValueError(f"per_span must be ≥ 1 (got {per_span})")
    polys = []
    for it in items:
        if it.dim != 2:
            raise ValueError(f"export.svg draws 2D curves; layer {it.layer!r} is 3D (use "
                             f"world=False for 2D section curves, or export.dxf)")
        polys.append((it, _sample(it, per_span)))
    allp = np.vstack([p for _, p in polys])
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    size = float(max(np.max(hi - lo), 1e-12))
    pad = 0.02 * size
    sw = stroke or 0.002 * size
    x0, y0, w, h = lo[0] - pad, -hi[1] - pad, hi[0] - lo[0] + 2 * pad, hi[1] - lo[1] + 2 * pad
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="{x0:.17g} {y0:.17g} '
           f'{w:.17g} {h:.17g}">',
           f'<g transform="scale(1,-1)" fill="none" stroke="black" stroke-width="{sw:.6g}">']
    layers: dict[str, list[str]] = {}
    for it, p in polys:
        coords = " ".join(f"{x:.17g},{y:.17g}" for x, y in p)
        tag = "polygon" if it.closed else "polyline"
        layers.setdefault(it.layer, []).append(f'<{tag} points="{coords}"/>')
    for name, els in layers.items():
        out.append(f"<g id={quoteattr(name)}>")
        out.extend(els)
        out.append("</g>")
    out += ["</g>", "</svg>", ""]
    final = os.path.abspath(path)
    with atomic_output(final) as tmp, open(tmp, "w", encoding="utf-8") as f:
        f.write("\n".join(out))
    return final


def curve_json(value: Curve | Points | Skeleton, layer: str) -> dict:
    """One value as curveflow JSON (exact: floats written with repr precision)."""
    if isinstance(value, Curve):
        return {"type": "bspline", "layer": layer, "degree": value.degree,
                "closed": value.closed, "knots": value.knots.tolist(),
                "control": value.control.tolist(),
                "frame": value.frame.to_json() if value.frame else None}
    if isinstance(value, Points):
        return {"type": "polyline", "layer": layer, "closed": value.closed,
                "points": value.xyz.tolist(),
                "frame": value.frame.to_json() if value.frame else None}
    return {"type": "skeleton", "layer": layer, "nodes": value.nodes.tolist(),
            "edges": value.edges.tolist(), "branches": [b.tolist() for b in value.branches]}


def write_json(values: Sequence[Curve | Points | Skeleton], layers: Sequence[str], path: str
               ) -> str:
    """Our own curve JSON: ``{"format": "curveflow.curves", "version": 1, "items": [...]}``
    with knots, control points, degree, closed and frame of every curve (in its own
    coordinates: 2D section curves stay 2D with their frame), and point sequences."""
    for v in values:
        arr = v.control if isinstance(v, Curve) else v.xyz if isinstance(v, Points) else \
            v.nodes
        if not np.isfinite(arr).all():
            raise ValueError("export.json: non-finite coordinates")
    doc = {"format": JSON_FORMAT, "version": 1,
           "items": [curve_json(v, ly) for v, ly in zip(values, layers)]}
    text = json.dumps(doc, allow_nan=False)
    final = os.path.abspath(path)
    with atomic_output(final) as tmp, open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
    return final
