"""Exact rational B-spline (NURBS) form of a chain of lines, arcs and elliptical arcs.

Every piece becomes rational quadratic Bézier segments (Piegl & Tiller, *The NURBS
Book*, §7.3): a line one segment with its midpoint as middle control point; an arc of
sweep s split into m = ⌈|s| / 90°⌉ equal parts of Δ = s/m, each with control points
P₀ = p(a), P₁ = c + r/cos(Δ/2)·(cos(a + Δ/2), sin(a + Δ/2)), P₂ = p(a + Δ) and weights
(1, cos(Δ/2), 1); an elliptical arc the same in eccentric anomaly, mapped by the
ellipse's affine map (weights are affine-invariant). The segments are joined into one
clamped degree-2 curve with double interior knots (C⁰ in the parameter; where the
pieces are tangent-continuous, so is the curve). Each segment's knot span is its arc
length, so the parameter runs over [0, L] and is close to arc length.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from curveflow.nodes.primitives.pieces import Arc, EllipseArc, Line, Piece
from curveflow.nodes.types import Curve, Frame

__all__ = ["chain_curve", "chain_to_nurbs"]


def _conic_segments(a0: float, sweep: float, affine: np.ndarray, centre: np.ndarray
                    ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Control triples (3, 2) and weight triples of a unit-circle arc a0 → a0 + sweep
    mapped by x ↦ centre + affine @ x."""
    m = max(1, int(np.ceil(abs(sweep) / (0.5 * np.pi) - 1e-9)))
    d = sweep / m
    ctrl, wts = [], []
    for k in range(m):
        a = a0 + k * d
        unit = np.array([[np.cos(a), np.sin(a)],
                         [np.cos(a + d / 2) / np.cos(d / 2), np.sin(a + d / 2) / np.cos(d / 2)],
                         [np.cos(a + d), np.sin(a + d)]])
        ctrl.append(centre + unit @ affine.T)
        wts.append(np.array([1.0, np.cos(d / 2), 1.0]))
    return ctrl, wts


def _segments(piece: Piece) -> tuple[list[np.ndarray], list[np.ndarray]]:
    if isinstance(piece, Line):
        mid = 0.5 * (piece.start + piece.end)
        return [np.array([piece.start, mid, piece.end])], [np.ones(3)]
    if isinstance(piece, Arc):
        return _conic_segments(piece.start_angle, piece.sweep, piece.radius * np.eye(2),
                               piece.centre)
    if isinstance(piece, EllipseArc):
        c, s = np.cos(piece.rotation), np.sin(piece.rotation)
        affine = np.array([[c, -s], [s, c]]) @ np.diag([piece.a, piece.b])
        return _conic_segments(piece.start_param, piece.sweep, affine, piece.centre)
    raise TypeError(f"not a primitive piece: {type(piece).__name__}")


def _segment_length(ctrl: np.ndarray, w: np.ndarray, n: int = 65) -> float:
    u = np.linspace(0.0, 1.0, n)[:, None]
    b = np.hstack([(1 - u) ** 2, 2 * u * (1 - u), u**2]) * w
    pts = (b @ ctrl) / b.sum(axis=1, keepdims=True)
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


def chain_to_nurbs(pieces: Sequence[Piece]
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Knots (m,), control points (k, 2), weights (k,) of the degree-2 NURBS that
    traces ``pieces`` exactly, in order (consecutive pieces must share their end and
    start point; the shared point is taken from the earlier piece), and the parameter
    at each piece boundary ((len(pieces) + 1,), from 0 to L).

    Returns scipy-convention knots (m = k + 3), clamped at 0 and L.
    """
    ctrl: list[np.ndarray] = []
    wts: list[np.ndarray] = []
    spans: list[float] = []
    count: list[int] = []
    for piece in pieces:
        cs, ws = _segments(piece)
        count.append(len(cs))
        for c, w in zip(cs, ws):
            spans.append(max(_segment_length(c, w), 1e-300))
            if ctrl:
                c = c.copy()
                c[0] = ctrl[-1][-1]
            ctrl.append(c)
            wts.append(w)
    if not ctrl:
        raise ValueError("a chain needs at least one piece")
    control = np.vstack([ctrl[0]] + [c[1:] for c in ctrl[1:]])
    weights = np.concatenate([wts[0]] + [w[1:] for w in wts[1:]])
    edges = np.concatenate([[0.0], np.cumsum(spans)])
    knots = np.concatenate([[0.0] * 3, np.repeat(edges[1:-1], 2), [edges[-1]] * 3])
    return knots, control, weights, edges[np.concatenate([[0], np.cumsum(count)])]


def chain_curve(pieces: Sequence[Piece], closed: bool = False, frame: Frame | None = None,
                meta: dict | None = None) -> Curve:
    """The :class:`~curveflow.nodes.types.Curve` of a chain of primitives: its exact
    NURBS, with each piece's JSON (:meth:`~curveflow.nodes.primitives.pieces.Line.to_json`
    and kin, standard errors included) and its parameter ``domain`` [u0, u1] in
    ``Curve.pieces``. ``closed``: the chain returns to its start (clamped loop)."""
    knots, ctrl, w, at = chain_to_nurbs(pieces)
    if closed:
        ctrl[-1] = ctrl[0]
    js = [{**p.to_json(), "domain": [float(at[i]), float(at[i + 1])]}
          for i, p in enumerate(pieces)]
    return Curve(knots, ctrl, 2, closed, frame, meta=meta or {}, weights=w, pieces=tuple(js))
