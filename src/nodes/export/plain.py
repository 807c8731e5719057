"""Exports written by us: SVG (2D drawing: B-splines as exact Bézier paths, primitives as
exact arc and line commands) and curveflow curve JSON (lossless, weights and primitives
included)."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from xml.sax.saxutils import quoteattr

import numpy as np
from scipy.interpolate import BSpline

from curveflow.graph.errors import InputError
from curveflow.nodes.export.geometry import INFERRED_COLOUR, SEP, Item, clamp
from curveflow.nodes.export.pieces import Segment, placed
from curveflow.nodes.io.atomic import atomic_output
from curveflow.nodes.types import Curve, Points, Skeleton

__all__ = ["bezier_segments", "curve_json", "primitive_path_data", "svg_path_data",
           "write_json", "write_svg"]

JSON_FORMAT = "curveflow.curves"


#: SVG path command of a Bézier segment of degree p (line, quadratic, cubic).
_SVG_COMMAND = {1: "L", 2: "Q", 3: "C"}


def bezier_segments(curve: Curve) -> list[np.ndarray]:
    """The Bézier pieces of a B-spline of degree p ≤ 3, in parameter order.

    Returns one ``(p + 1, d) float64`` control polygon Q_0..Q_p per non-empty knot
    span [u_k, u_{k+1}]; on that span C(u) = Σ_i B_{i,p}(s) Q_i with the Bernstein
    polynomials B_{i,p}(s) = C(p, i) s^i (1 − s)^(p−i), s = (u − u_k)/(u_{k+1} − u_k).

    Method: the knot vector is first clamped (:func:`geometry.clamp`; periodic curves
    get end knots of multiplicity p + 1, same geometry), then every interior knot is
    raised to multiplicity p by Boehm knot insertion (``BSpline.insert_knot``), which
    changes the basis but not the curve. With knots t_{i−p+1} = … = t_i = u_k and
    t_{i+1} = … = t_{i+p} = u_{k+1}, the p + 1 B-splines N_{i−p..i,p} that are non-zero
    on [u_k, u_{k+1}) are exactly B_{0..p,p}(s), so the segment's Bézier points are the
    control points P_{i−p}..P_i. Consecutive segments share their end point except at a
    knot of multiplicity p + 1 (a break in the curve).
    """
    p = curve.degree
    if p > 3:
        raise InputError(f"bezier_segments handles degree ≤ 3 (got {p})")
    if curve.weights is not None:
        raise InputError("bezier_segments handles plain B-splines (got a rational curve)")
    cc = clamp(curve)
    t = cc.knots
    spl = BSpline(t, cc.control, p)
    for x in np.unique(t[p + 1: len(t) - p - 1]):
        m = int(np.sum(spl.t == x))
        if m < p:
            spl = spl.insert_knot(x, p - m)
    t, c = spl.t, spl.c
    return [np.array(c[i - p: i + 1]) for i in range(p, len(t) - p - 1) if t[i] < t[i + 1]]


def _fmt(xy: np.ndarray, origin: np.ndarray | None = None) -> str:
    """``x,y`` pairs with 17 significant digits (exact float64 round trip), relative to
    ``origin`` (2,) when given."""
    xy = np.asarray(xy).reshape(-1, 2)
    if origin is not None:
        xy = xy - origin
    return " ".join(f"{x:.17g},{y:.17g}" for x, y in xy)


def svg_path_data(curve: Curve, origin: np.ndarray | None = None) -> str:
    """SVG path data drawing ``curve`` (2D, degree ≤ 3) exactly: ``M`` to C(a), then one
    ``L``/``Q``/``C`` command per Bézier segment (:func:`bezier_segments`), a new ``M``
    where the curve breaks, ``Z`` at the end of a closed curve. Coordinates are the
    curve's own, less ``origin`` when given (the caller's SVG transform flips y)."""
    cmd = _SVG_COMMAND[curve.degree]
    parts: list[str] = []
    prev: np.ndarray | None = None
    for q in bezier_segments(curve):
        if prev is None or not np.array_equal(prev, q[0]):
            parts.append(f"M {_fmt(q[0], origin)}")
        parts.append(f"{cmd} {_fmt(q[1:], origin)}")
        prev = q[-1]
    if curve.closed:
        parts.append("Z")
    return " ".join(parts)


#: largest sweep of one SVG arc command (radians): see :func:`primitive_path_data`
_ARC_PART = 2 * np.pi / 3


def primitive_path_data(pieces, dim: int = 2, origin: np.ndarray | None = None) -> str:
    """SVG path data drawing 2D primitives exactly: ``M`` to the first start, then per
    piece ``L x,y`` (a line) or ``A rx ry rotation large-arc sweep x,y`` (an arc: rx =
    ry = radius; an elliptical arc: its semi-axes and the direction of its axis a in
    degrees), a new ``M`` where a piece does not start where the last ended (beyond
    1e-9 of its size). The sweep flag is 1 for a counter-clockwise piece: in the
    curve's own coordinates (the caller's transform flips y) SVG's positive-angle
    direction runs from +x towards +y, as ours does.

    An SVG arc is given by its end points, from which a reader recovers the centre;
    with the ends nearly opposite (a half circle) that is ill-conditioned (the centre
    moves by ≈ √ε·r ≈ 1e-8·r), and with them equal (a full circle) nothing is drawn.
    So an arc of more than 120° is written as equal parts of at most 120°, each
    exactly on the piece (a full circle is three)."""
    parts: list[str] = []
    prev: np.ndarray | None = None
    for piece in pieces:
        g = placed(piece, dim)
        if prev is None or np.linalg.norm(g.start - prev) > 1e-9 * max(
                float(np.abs(g.start).max()), 1.0):
            parts.append(f"M {_fmt(g.start, origin)}")
        if isinstance(g, Segment):
            parts.append(f"L {_fmt(g.end, origin)}")
        else:
            rot = float(np.degrees(np.arctan2(g.U[1], g.U[0])))
            sweep = 1 if g.sweep >= 0 else 0
            m = max(1, int(np.ceil(abs(g.sweep) / _ARC_PART - 1e-9)))
            for k in range(1, m + 1):
                end = g.end if k == m else g.point(g.t0 + k / m * g.sweep)[0]
                parts.append(f"A {g.a:.17g} {g.b:.17g} {rot:.17g} 0 {sweep} "
                             f"{_fmt(end, origin)}")
        prev = g.end
    return " ".join(parts)


def _sample(it: Item, per_span: int) -> np.ndarray:
    if it.curve is None:
        return it.points
    spans = max(1, len(np.unique(it.curve.knots)) - 1)
    return it.curve.sample(per_span * spans + (0 if it.curve.closed else 1))


def _element(it: Item, sampled: np.ndarray, origin: np.ndarray | None) -> str:
    """``<path>`` of ``A``/``L`` commands for primitives, ``<path>`` of Bézier segments
    for a plain B-spline of degree ≤ 3 (exact), else ``<polyline>``/``<polygon>``
    (point sequences as given; rational free-form curves, which SVG's Béziers cannot
    hold, and higher-degree curves sampled); coordinates less ``origin``."""
    if it.pieces:
        close = " Z" if it.closed else ""
        return f'<path d="{primitive_path_data(it.pieces, origin=origin)}{close}"/>'
    if it.curve is not None and it.curve.degree <= 3 and it.curve.weights is None:
        return f'<path d="{svg_path_data(it.curve, origin)}"/>'
    tag = "polygon" if it.closed else "polyline"
    return f'<{tag} points="{_fmt(sampled, origin)}"/>'


#: a drawing farther from 0 than this many times its size is written relative to a
#: round origin near it (see :func:`write_svg`)
_FAR = 1000.0


def _drawing_origin(lo: np.ndarray, hi: np.ndarray, size: float) -> np.ndarray | None:
    """The origin an SVG drawing of bounding box [lo, hi] and size ``size`` is written
    relative to: None where its coordinates are within _FAR × its size of 0, else lo
    rounded down to a multiple of the power of ten at or above its size, at least 1 (an
    integer, exact in the file: the drawing's coordinates then lie within
    [0, size + that power))."""
    if max(float(np.abs(lo).max()), float(np.abs(hi).max())) <= _FAR * size:
        return None
    step = max(1.0, 10.0 ** np.ceil(np.log10(size)))
    return np.floor(lo / step) * step


def write_svg(items: list[Item], path: str, per_span: int = 32, stroke: float = 0.0) -> str:
    """2D SVG drawing, one element per item, grouped per layer (``<g id=layer>``).

    Curves made of primitives are written exactly as ``<path>`` ``A`` (arcs,
    elliptical arcs) and ``L`` (lines) commands (:func:`primitive_path_data`);
    plain B-splines of degree ≤ 3 exactly as ``<path>`` Bézier segments (``C``
    cubic, ``Q`` quadratic, ``L`` linear; ``Z`` closes a closed curve), see
    :func:`svg_path_data`; rational free-form curves sampled like degree > 3; point
    sequences as ``<polyline>``/``<polygon>``; curves of
    degree > 3 (no SVG primitive) as polylines sampled ``per_span`` times per knot
    span. Coordinates are the data's own, 17 significant digits, inside
    ``<g transform="scale(1,-1)">`` (SVG's y axis points down, so user (x, y) is drawn
    at (x, −y)); the viewBox is the bounding box of the (sampled) drawing in those
    flipped coordinates, padded by 2 % of its size. ``stroke`` 0 → 0.2 % of the size.
    A drawing farther from 0 than 1000 × its size (a section in UTM or state-plane
    coordinates) is written relative to a round origin near it instead, given in the
    group's ``data-origin="x y"`` and the file's ``<desc>``: browsers draw SVG in
    single precision (24 bits), which at northings of 4·10⁶ m resolves 0.25 m, and
    Chromium drew a 0.8 m section there as a blank page.
    Groups nest as the layer paths do (``id`` = the path); inferred pieces are in a
    ``…_inferred`` group drawn dashed and blue. 3D items are refused (InputError).
    """
    if per_span < 1:
        raise InputError(f"per_span must be ≥ 1 (got {per_span})")
    polys = []
    for it in items:
        if it.dim != 2:
            raise InputError(f"export.svg draws 2D curves; layer {it.layer!r} is 3D (use "
                             f"world=False for 2D section curves, or export.dxf)")
        polys.append((it, _sample(it, per_span)))
    allp = np.vstack([p for _, p in polys])
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    size = float(max(np.max(hi - lo), 1e-12))
    origin = _drawing_origin(lo, hi, size)
    if origin is not None:
        lo, hi = lo - origin, hi - origin
    pad = 0.02 * size
    sw = stroke or 0.002 * size
    x0, y0, w, h = lo[0] - pad, -hi[1] - pad, hi[0] - lo[0] + 2 * pad, hi[1] - lo[1] + 2 * pad
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="{x0:.17g} {y0:.17g} '
           f'{w:.17g} {h:.17g}">']
    at = ""
    if origin is not None:
        ox, oy = (f"{v:.17g}" for v in origin)
        out.append(f"<desc>coordinates relative to the origin ({ox}, {oy}) in the data's "
                   "units: add it for the data's own</desc>")
        at = f' data-origin="{ox} {oy}"'
    out.append(f'<g transform="scale(1,-1)"{at} fill="none" stroke="black" '
               f'stroke-width="{sw:.6g}">')
    out += _groups(polys, sw, origin)
    out += ["</g>", "</svg>", ""]
    final = os.path.abspath(path)
    with atomic_output(final) as tmp, open(tmp, "w", encoding="utf-8") as f:
        f.write("\n".join(out))
    return final


def _groups(polys: list[tuple[Item, np.ndarray]], stroke: float,
            origin: np.ndarray | None = None) -> list[str]:
    """Nested ``<g>`` per layer path level; inferred leaves are dashed, in
    :data:`INFERRED_COLOUR`."""
    tree: dict = {}
    for it, p in polys:
        node = tree
        for level in it.levels:
            node = node.setdefault(level, {})
        node.setdefault("", []).append(_element(it, p, origin))
    dash = f' stroke-dasharray="{6 * stroke:.6g} {4 * stroke:.6g}" stroke="{INFERRED_COLOUR}"'

    def emit(node: dict, path: list[str]) -> list[str]:
        lines: list[str] = list(node.get("", []))
        for name, child in node.items():
            if name == "":
                continue
            full = SEP.join([*path, name])
            extra = dash if name.endswith("_inferred") else ""
            lines += [f"<g id={quoteattr(full)}{extra}>", *emit(child, [*path, name]), "</g>"]
        return lines

    return emit(tree, [])


def curve_json(value: Curve | Points | Skeleton, layer: str) -> dict:
    """One value as curveflow JSON (exact: floats written with repr precision)."""
    if isinstance(value, Curve):
        return {"type": "bspline", "layer": layer, "degree": value.degree,
                "closed": value.closed, "knots": value.knots.tolist(),
                "control": value.control.tolist(),
                "weights": None if value.weights is None else value.weights.tolist(),
                "pieces": [dict(p) for p in value.pieces],
                "frame": value.frame.to_json() if value.frame else None,
                "inferred": value.inferred.tolist(), "meta": dict(value.meta)}
    if isinstance(value, Points):
        return {"type": "polyline", "layer": layer, "closed": value.closed,
                "points": value.xyz.tolist(),
                "frame": value.frame.to_json() if value.frame else None,
                "meta": dict(value.meta)}
    return {"type": "skeleton", "layer": layer, "nodes": value.nodes.tolist(),
            "edges": value.edges.tolist(), "branches": [b.tolist() for b in value.branches],
            "inferred": [f.tolist() for f in value.inferred],
            "frame": value.frame.to_json() if value.frame else None,
            "meta": dict(value.meta)}


def write_json(values: Sequence[Curve | Points | Skeleton], layers: Sequence[str], path: str
               ) -> str:
    """Our own curve JSON: ``{"format": "curveflow.curves", "version": 3, "items": [...]}``
    with knots, control points, degree, closed and frame of every curve (in its own
    coordinates: 2D section curves stay 2D with their frame), ``weights`` (a rational
    curve's, else null) and ``pieces`` (a curve's exact primitives, ``Curve.pieces``:
    kind, parameters, standard errors, parameter domain; [] for a free-form curve),
    point sequences and skeletons. ``inferred`` flags what was inferred, not measured:
    a curve's parameter intervals [[u0, u1], …], a skeleton's per-branch segment flags.
    ``meta`` is the provenance (source file, CRS, offset, section, method chain, σ̂)."""
    for v in values:
        arr = v.control if isinstance(v, Curve) else v.xyz if isinstance(v, Points) else \
            v.nodes
        if not np.isfinite(arr).all():
            raise InputError("export.json: non-finite coordinates; nothing was written")
    doc = {"format": JSON_FORMAT, "version": 3,
           "items": [curve_json(v, ly) for v, ly in zip(values, layers)]}
    text = json.dumps(doc, allow_nan=False)
    final = os.path.abspath(path)
    with atomic_output(final) as tmp, open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
    return final
