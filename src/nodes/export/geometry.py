"""Shared geometry for the exporters: the item list every format writes, layer paths,
exact B-spline restriction (clamping, splitting) and polyline approximation.

Exporters receive a list of :class:`Curve`, :class:`Points` (ordered point sequences)
and :class:`Skeleton` values. :func:`export_items` checks it and flattens it into
:class:`Item` records: one B-spline piece or one polyline each, with its layer path,
whether it was measured or inferred, and its provenance properties. A curve that
carries inferred parameter intervals (``Curve.inferred``) is cut there, exactly, into
measured and inferred pieces (:func:`split_curve`).

Layer paths: a layer name may hold levels separated by ``::`` (Rhino's convention),
e.g. ``section_000_at_0.50m::branch_1``. DXF and IFC use the first level (one layer
per section), Rhino nests the levels, SVG nests groups. An inferred piece goes on the
sibling layer ``<layer>_inferred``.

Rational curves (``Curve.weights``: NURBS, exact circles and ellipses) are cut in
homogeneous coordinates, so every piece keeps its weights. A curve made of exact
primitives (``Curve.pieces``) keeps them on each item, trimmed to the item's interval
(:mod:`.pieces`); such an item's kind is ``primitives`` and the formats write it as
their own lines, arcs and ellipses, its rational B-spline kept for the polyline copies.

Adding a curve kind is one geometry class here and one writer function per format,
registered in that format's ``WRITERS`` table.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.interpolate import BSpline, make_lsq_spline

from curveflow.graph.errors import InputError
from curveflow.nodes.export.pieces import trim_pieces
from curveflow.nodes.types import Curve, Points, Skeleton

__all__ = ["INFERRED", "INFERRED_COLOUR", "Item", "clamp", "export_items", "homogeneous",
           "layer_levels", "polyline_of", "restrict", "size_of", "split_curve"]

#: suffix of the layer holding the inferred pieces of a layer
INFERRED = "_inferred"
#: colour of inferred pieces where a format or picture has colours (SVG, plots): blue,
#: dashed, against measured black / red
INFERRED_COLOUR = "#1f77b4"
SEP = "::"


@dataclass(frozen=True)
class Item:
    """One exported entity.

    layer : layer path of the measured geometry, levels joined by ``::`` (sanitised);
        an inferred piece is drawn on the ``_inferred`` sibling (see :attr:`levels`).
    curve : a B-spline piece, or None.
    points : (n, d) float64 polyline vertices when ``curve`` is None.
    closed : the piece is a closed loop.
    inferred : the piece was inferred (bridged across a gap), not measured.
    props : provenance written as properties / user strings (JSON scalars).
    pieces : the exact primitives ``curve`` is made of over this item's interval
        (``Curve.pieces`` JSON trimmed by :func:`.pieces.trim_pieces`), or ().
    """

    layer: str
    curve: Curve | None = None
    points: np.ndarray | None = None
    closed: bool = False
    inferred: bool = False
    props: Mapping[str, Any] = field(default_factory=dict)
    pieces: tuple[Mapping[str, Any], ...] = ()

    @property
    def dim(self) -> int:
        return self.curve.dim if self.curve is not None else int(self.points.shape[1])

    @property
    def kind(self) -> str:
        """The geometry kind, the key of each format's ``WRITERS`` table: ``primitives``
        (lines and arcs, ``pieces``), ``bspline`` (also rational), ``polyline``."""
        if self.pieces:
            return "primitives"
        return "bspline" if self.curve is not None else "polyline"

    @property
    def levels(self) -> list[str]:
        """The layer path's levels; an inferred piece's last level ends ``_inferred``."""
        lv = layer_levels(self.layer)
        return [*lv[:-1], lv[-1] + INFERRED] if self.inferred else lv

    @property
    def top(self) -> str:
        """The DXF/IFC layer: the first level (one per section), ``_inferred`` for an
        inferred piece."""
        return layer_levels(self.layer)[0] + (INFERRED if self.inferred else "")

    @property
    def name(self) -> str:
        """Object name: the layer path with ``/`` between levels."""
        return "/".join(layer_levels(self.layer))

    def vertices(self, per_span: int = 16) -> np.ndarray:
        """(n, d) points on the piece (curve sampled per_span times per knot span)."""
        if self.curve is None:
            return self.points
        spans = max(1, len(np.unique(self.curve.knots)) - 1)
        return self.curve.sample(per_span * spans + 1)


def _clean(name: str) -> str:
    """A layer name every CAD/BIM tool accepts (no <>/\\":;?*|=`, characters)."""
    return re.sub(r'[<>/\\":;?*|=`,]+', "_", str(name)).strip()[:255]


def layer_levels(path: str) -> list[str]:
    """The levels of a layer path (``a::b`` → ``["a", "b"]``), each sanitised."""
    levels = [_clean(p) for p in str(path).split(SEP)]
    levels = [p for p in levels if p]
    return levels or ["curves"]


def layer_path(name: str) -> str:
    return SEP.join(layer_levels(name))


def size_of(xyz: np.ndarray) -> float:
    """Bounding-box diagonal (≥ 1e-300): the scale of relative tolerances."""
    return max(float(np.linalg.norm(np.ptp(xyz, axis=0))) if len(xyz) else 0.0, 1e-300)


def _count(t: np.ndarray, x: float) -> int:
    return int(np.sum(t == x))


def homogeneous(curve: Curve) -> np.ndarray:
    """The control points a B-spline algorithm works on: P for a plain curve, the
    homogeneous (w·P, w) for a rational one ((n, d) or (n, d + 1))."""
    c = np.asarray(curve.control)
    w = curve.weights
    return c if w is None else np.column_stack([c * w[:, None], w])


def _curve_from(knots: np.ndarray, hom: np.ndarray, curve: Curve, closed: bool) -> Curve:
    """The Curve of homogeneous control points ``hom`` (inverse of :func:`homogeneous`)."""
    if curve.weights is None:
        return Curve(knots, np.ascontiguousarray(hom), curve.degree, closed, curve.frame)
    w = hom[:, -1]
    return Curve(knots, np.ascontiguousarray(hom[:, :-1] / w[:, None]), curve.degree, closed,
                 curve.frame, weights=w)


def restrict(curve: Curve, a: float, b: float, closed: bool = False) -> Curve:
    """The curve on [a, b] ⊆ domain with a clamped knot vector (same frame, same degree,
    rational when ``curve`` is; no pieces, inferred intervals or meta).

    Knot insertion (Boehm, ``scipy.interpolate.BSpline.insert_knot``) raises the
    multiplicity of a and b to p; the control points outside [a, b] are then dropped
    and the end knots set to multiplicity p + 1. A rational curve is cut in
    homogeneous coordinates (w·P, w), where it is a plain B-spline, so its weights are
    kept exactly. The geometry over [a, b] is unchanged (checked against the
    homogeneous curve at 20 points per control point; if round-off were to exceed
    1e-9·size, the control points are re-fitted by least squares on the same knots,
    which is exact up to round-off because the spline space is the same).
    ``closed`` marks the result closed (the whole domain of a closed curve).
    """
    t, p = np.asarray(curve.knots), curve.degree
    c = homogeneous(curve)
    lo, hi = curve.domain
    if not lo <= a < b <= hi:
        raise ValueError(f"restrict: [{a}, {b}] is not inside the domain [{lo}, {hi}]")
    if a == lo and b == hi and np.all(t[: p + 1] == a) and np.all(t[-p - 1:] == b):
        return _curve_from(t.copy(), c.copy(), curve, closed)
    whole = BSpline(t, c, p, extrapolate=False)
    spl = whole
    for x in (a, b):
        m = _count(spl.t, x)
        if m < p:
            spl = spl.insert_knot(x, p - m)
    t2, c2 = spl.t, spl.c
    inner = t2[(t2 > a) & (t2 < b)]
    knots = np.concatenate([np.full(p + 1, a), inner, np.full(p + 1, b)])
    ia = int(np.searchsorted(t2, a, side="left"))
    n = len(knots) - p - 1
    ctrl = c2[max(ia - 1, 0): max(ia - 1, 0) + n]
    u = np.linspace(a, b, 20 * n + 1)
    ref = whole(u)
    if len(ctrl) == n and ia >= 1:
        err = np.abs(BSpline(knots, ctrl, p)(u) - ref).max()
        if err <= 1e-9 * size_of(ref):
            return _curve_from(knots, ctrl, curve, closed)
    ctrl = make_lsq_spline(u, ref, knots, p).c
    return _curve_from(knots, ctrl, curve, closed)


def clamp(curve: Curve) -> Curve:
    """The whole curve with a clamped knot vector (:func:`restrict` on its domain; closed
    stays closed).

    CAD readers (ezdxf, LibreCAD, IFC tools) assume clamped ("open") knots; a periodic
    curve from scipy has knots running past the domain. A clamped closed curve starts
    and ends on the same control point; its C^{p-1} continuity across the seam is
    kept by the geometry (the knot insertion changes the basis, not the curve).
    """
    return restrict(curve, *curve.domain, closed=curve.closed)


def split_curve(curve: Curve, intervals: np.ndarray) -> list[tuple[Curve, bool]]:
    """Cut ``curve`` at the ends of its inferred parameter ``intervals`` ((k, 2)).

    Returns (piece, inferred) in parameter order; every piece is an open clamped
    B-spline (rational when the curve is) that coincides exactly with the curve on its
    interval (:func:`restrict`) and keeps its parameter (``piece.domain`` is the
    interval), so measured and inferred pieces meet end to end with the curve's
    continuity.
    """
    a, b = curve.domain
    iv = np.asarray(intervals, dtype=np.float64).reshape(-1, 2)
    iv = np.clip(iv, a, b)
    iv = iv[iv[:, 1] > iv[:, 0]]
    if not len(iv):
        return [(curve, False)]
    iv = iv[np.argsort(iv[:, 0])]
    merged: list[list[float]] = []
    for lo, hi in iv:
        if merged and lo <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], hi)
        else:
            merged.append([lo, hi])
    cuts: list[tuple[float, float, bool]] = []
    u = a
    for lo, hi in merged:
        if lo > u:
            cuts.append((u, lo, False))
        cuts.append((lo, hi, True))
        u = hi
    if u < b:
        cuts.append((u, b, False))
    span = b - a
    return [(restrict(curve, lo, hi), inf) for lo, hi, inf in cuts
            if hi - lo > 1e-12 * span]


def polyline_of(curve: Curve, tolerance: float) -> np.ndarray:
    """(n, d) vertices of a polyline within ``tolerance`` of ``curve`` (cloud units).

    Each knot span gets m segments with the sagitta bound κ_max·h²/8 ≤ tolerance
    (h = span length / m, κ_max the largest curvature seen on the span at 32
    samples), m in [2, 512]; closed curves repeat their first vertex at the end.
    """
    t = np.asarray(curve.knots)
    a, b = curve.domain
    brk = np.unique(t[(t >= a) & (t <= b)])
    s = np.linspace(0.0, 1.0, 33)
    parts = []
    for u0, u1 in itertools.pairwise(brk):
        u = u0 + s * (u1 - u0)
        d1, d2 = curve.evaluate(u, 1), curve.evaluate(u, 2)
        speed = np.linalg.norm(d1, axis=1)
        if d1.shape[1] == 2:
            cross = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
        else:
            cross = np.linalg.norm(np.cross(d1, d2), axis=1)
        kappa = float(np.max(cross / np.maximum(speed, 1e-300) ** 3))
        length = float(np.mean(speed) * (u1 - u0))
        m = int(np.clip(np.ceil(length * np.sqrt(kappa / (8 * tolerance))), 2, 512))
        parts.append(np.linspace(u0, u1, m + 1)[:-1])
    u = np.concatenate([*parts, [b]])
    pts = curve.evaluate(u)
    if curve.closed:
        pts[-1] = pts[0]
    return pts


def _finite(arr: np.ndarray, what: str) -> None:
    if not np.isfinite(arr).all():
        raise InputError(f"{what} has NaN or infinite coordinates; nothing was written")


def _curve_items(c: Curve, layer: str, props: Mapping[str, Any]) -> list[Item]:
    inferred = getattr(c, "inferred", None)
    pieces = split_curve(c, inferred) if inferred is not None and len(inferred) else \
        [(c, False)]
    lengths = [piece.length() for piece, _ in pieces]
    inferred_length = float(sum((n for n, (_, inf) in zip(lengths, pieces) if inf), 0.0))
    whole = {**props, "measured_length": sum(lengths) - inferred_length,
             "inferred_length": inferred_length}
    out = []
    for (piece, inf), n in zip(pieces, lengths):
        closed = c.closed and len(pieces) == 1
        prims = trim_pieces(c.pieces, c, *piece.domain) if c.pieces else ()
        out.append(Item(layer, curve=piece, closed=closed, inferred=inf,
                        props={**whole, "inferred": inf, "length": n}, pieces=prims))
    return out


def _polyline_props(xyz: np.ndarray, closed: bool, props: Mapping[str, Any]) -> dict:
    pts = np.vstack([xyz, xyz[:1]]) if closed else xyz
    n = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    return {**props, "measured_length": n, "inferred_length": 0.0, "inferred": False,
            "length": n}


def _branch_items(layer: str, br: np.ndarray, flags: np.ndarray,
                  props: Mapping[str, Any]) -> list[Item]:
    """A skeleton branch as polylines, cut where its segments turn from measured to
    inferred (consecutive pieces share their end vertex)."""
    seg = np.linalg.norm(np.diff(br, axis=0), axis=1)
    inferred = float(seg[flags].sum())
    whole = {**props, "measured_length": float(seg.sum()) - inferred,
             "inferred_length": inferred}
    cut = np.flatnonzero(np.diff(flags.astype(np.int8))) + 1
    out = []
    for a, b in itertools.pairwise([0, *cut.tolist(), len(flags)]):
        inf = bool(flags[a])
        out.append(Item(layer, points=br[a:b + 1], inferred=inf,
                        props={**whole, "inferred": inf, "length": float(seg[a:b].sum())}))
    return out


def export_items(curves: Sequence[Curve | Points | Skeleton] | Curve | Points | Skeleton,
                 layers: Sequence[str] | None, world: bool,
                 props: Sequence[Mapping[str, Any]] | None = None) -> list[Item]:
    """Check and flatten the export input.

    curves : Curve / Points / Skeleton values (a single value is accepted too).
    layers : one layer path per value, or None (``curve_<i>``; skeleton branches go to
        ``<layer>::branch_<j>``).
    world : map 2D values that carry a frame to 3D world coordinates.
    props : extra provenance per value, merged over the value's own ``meta`` into each
        item's ``props``.

    Raises :class:`InputError` when there is nothing to export (no value, or only
    skeletons without a branch of two points), on non-finite coordinates, a value of
    another type, or a layer count that does not match.
    """
    if isinstance(curves, Curve | Points | Skeleton):
        curves = [curves]
    curves = list(curves or [])
    if not curves:
        raise InputError("nothing to export: the curves input is empty (did an upstream "
                         "step find no curve?)")
    if layers is not None:
        layers = [str(x) for x in layers]
        if len(layers) != len(curves):
            raise InputError(f"layers has {len(layers)} names for {len(curves)} curves; "
                             f"give one layer name per curve (or none)")
    items: list[Item] = []
    for i, c in enumerate(curves):
        layer = layer_path(layers[i] if layers else f"curve_{i}")
        base = {"layer": layer, **dict(getattr(c, "meta", {}) or {}),
                **(props[i] if props else {})}
        if isinstance(c, Curve):
            _finite(c.control, f"curves[{i}] ({layer})")
            items += _curve_items(c.to_3d() if world else c, layer, base)
        elif isinstance(c, Points):
            _finite(c.xyz, f"curves[{i}] ({layer})")
            if len(c) < 2:
                raise InputError(f"curves[{i}] ({layer}): a point sequence needs at least "
                                 f"2 points (got {len(c)})")
            p = c.to_3d() if world else c
            items.append(Item(layer, points=p.xyz, closed=c.closed,
                              props=_polyline_props(p.xyz, c.closed, base)))
        elif isinstance(c, Skeleton):
            s = c.to_3d() if world else c
            for j, br in enumerate(s.branches):
                _finite(br, f"curves[{i}] ({layer}) branch {j}")
                if len(br) >= 2:
                    flags = s.inferred[j] if s.inferred else np.zeros(len(br) - 1, bool)
                    items += _branch_items(layer_path(f"{layer}{SEP}branch_{j}"), br, flags,
                                           base)
        else:
            raise InputError(f"curves[{i}] is a {type(c).__name__}; export takes Curve, "
                             f"Points or Skeleton values")
    if not items:
        raise InputError(f"nothing to export: the {len(curves)} value(s) given hold no "
                         f"curve and no branch of two or more points")
    return items


def knot_multiplicities(knots: np.ndarray) -> tuple[list[float], list[int]]:
    """Distinct knot values and their multiplicities (IFC's knot encoding)."""
    vals, counts = np.unique(np.asarray(knots), return_counts=True)
    return [float(v) for v in vals], [int(k) for k in counts]


def with_z(xyz: np.ndarray) -> np.ndarray:
    """(n, 3) coordinates: 2D gets z = 0."""
    xyz = np.asarray(xyz, dtype=np.float64)
    return xyz if xyz.shape[1] == 3 else np.column_stack([xyz, np.zeros(len(xyz))])


def bounds(items: Sequence[Item]) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) (3,) corners of the 3D bounding box of the items (curves sampled 64
    times per knot span: within ~1e-7 of the size for smooth splines)."""
    allp = np.vstack([with_z(it.vertices(64)) for it in items])
    return allp.min(axis=0), allp.max(axis=0)


def plane_normal(xyz: np.ndarray) -> np.ndarray | None:
    """The unit normal of the plane the (n, 3) points lie in (to 1e-9·size), or None."""
    xyz = with_z(xyz)
    if len(xyz) < 3:
        return None
    d = xyz - xyz.mean(axis=0)
    _, sv, vt = np.linalg.svd(d, full_matrices=False)
    if sv[-1] > 1e-9 * size_of(xyz) * np.sqrt(len(xyz)) or sv[1] <= 1e-12 * size_of(xyz):
        return None
    n = vt[-1]
    return n if n[np.argmax(np.abs(n))] > 0 else -n
