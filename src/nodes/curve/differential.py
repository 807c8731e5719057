"""Differential geometry of a curve from its exact derivatives (the paper's Table 3 d,
"attributes inside the domain": tangents, curvature, torsion), and arc length.

Everything is computed from ``Curve.evaluate(u, nu)`` — the B-spline's (or NURBS's)
exact derivatives C', C'', C''' — never from finite differences of samples:

    T = C' / |C'|                       unit tangent
    κ = |C' × C''| / |C'|³              curvature (1 / length), ≥ 0
    N = (C'' − (C''·T) T) / |…|         principal normal (towards the centre of curvature)
    τ = (C' × C'') · C''' / |C' × C''|²  torsion (3D; 1 / length)
    s(u) = ∫_a^u |C'(v)| dv             arc length from the start of the domain

In 2D the cross product is the scalar x'y'' − y'x'', and ``signed`` curvature
k = (x'y'' − y'x'') / |C'|³ is positive where the curve turns left (anticlockwise).

Straight stretches: where κ · L ≤ :data:`STRAIGHT` (L the curve's length; the curve
leaves its tangent by less than ~1e-9 L over its whole length) the curve is taken as
straight there: κ = 0, τ = 0 (torsion is undefined on a straight stretch; 0 is what a
planar or straight continuation means and keeps tables finite), N = the left normal
(T turned +90°) in 2D and the zero vector in 3D. Where C' = 0 (a stationary parameter,
e.g. coincident control points) T, N, κ, τ are NaN.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from curveflow.nodes.types import Curve

__all__ = ["STRAIGHT", "CurveAttributes", "arc_length_at", "curve_attributes", "sample_count"]

#: κ · L at or below which a stretch counts as straight (see the module docstring)
STRAIGHT = 1e-9
_GAUSS = np.polynomial.legendre.leggauss(8)


@dataclass(frozen=True)
class CurveAttributes:
    """Attributes of a curve at parameters ``u``.

    u : (n,) float64 parameters. points : (n, d) float64 C(u).
    arc_length : (n,) float64 s(u), curve units, from the start of the domain.
    tangent, normal : (n, d) float64 unit T and principal N (see the module docstring).
    curvature : (n,) float64 κ ≥ 0 (1 / curve units).
    signed_curvature : (n,) float64 k (2D: + where turning left) or None (3D).
    torsion : (n,) float64 τ (3D) or None (2D).
    """

    u: np.ndarray
    points: np.ndarray
    arc_length: np.ndarray
    tangent: np.ndarray
    normal: np.ndarray
    curvature: np.ndarray
    signed_curvature: np.ndarray | None
    torsion: np.ndarray | None


def arc_length_at(curve: Curve, u: np.ndarray) -> np.ndarray:
    """(n,) float64 arc length s(u) = ∫_a^u |C'| from the domain start a, for (n,)
    parameters ``u`` in any order.

    Gauss–Legendre quadrature (8 nodes) of |C'| on every piece between consecutive
    knots and requested parameters, summed: on a polynomial span |C'| is smooth, so the
    error is at round-off level unless C' nearly vanishes inside a span.
    """
    a, b = curve.domain
    u = np.clip(np.asarray(u, dtype=np.float64).reshape(-1), a, b)
    knots = curve.knots[(curve.knots > a) & (curve.knots < b)]
    cuts = np.unique(np.concatenate([[a, b], knots, u]))
    lo, hi = cuts[:-1], cuts[1:]
    x, w = _GAUSS
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    nodes = mid[:, None] + half[:, None] * x[None, :]
    speed = np.linalg.norm(curve.evaluate(nodes.ravel(), 1), axis=1).reshape(nodes.shape)
    s = np.concatenate([[0.0], np.cumsum((speed * w).sum(axis=1) * half)])
    return s[np.searchsorted(cuts, u)]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a × b: (n,) scalars in 2D, (n, 3) vectors in 3D."""
    if a.shape[1] == 2:
        return a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return np.cross(a, b)


def curve_attributes(curve: Curve, u: np.ndarray) -> CurveAttributes:
    """Tangent, principal normal, curvature, torsion (3D) and arc length of ``curve``
    at (n,) parameters ``u`` (see the module docstring for the formulas and what is
    returned on straight stretches)."""
    u = np.asarray(u, dtype=np.float64).reshape(-1)
    d1, d2 = curve.evaluate(u, 1), curve.evaluate(u, 2)
    speed = np.linalg.norm(d1, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        tangent = d1 / speed[:, None]
        cross = _cross(d1, d2)
        cross_norm = np.abs(cross) if curve.dim == 2 else np.linalg.norm(cross, axis=1)
        kappa = cross_norm / speed**3
        straight = kappa * max(float(arc_length_at(curve, np.array([curve.domain[1]]))[0]),
                                 1e-300) <= STRAIGHT
        kappa = np.where(straight, 0.0, kappa)
        along = d2 - np.sum(d2 * tangent, axis=1)[:, None] * tangent
        normal = along / np.linalg.norm(along, axis=1)[:, None]
    signed = torsion = None
    if curve.dim == 2:
        left = np.column_stack([-tangent[:, 1], tangent[:, 0]])
        with np.errstate(invalid="ignore", divide="ignore"):
            signed = np.where(straight, 0.0, cross / speed**3)
        normal = np.where(straight[:, None], left, normal)
    else:
        d3 = curve.evaluate(u, 3)
        with np.errstate(invalid="ignore", divide="ignore"):
            torsion = np.sum(cross * d3, axis=1) / cross_norm**2
        torsion = np.where(straight, 0.0, torsion)
        normal = np.where(straight[:, None], 0.0, normal)
    stationary = ~(speed > 0)
    for arr in (tangent, normal):
        arr[stationary] = np.nan
    kappa[stationary] = np.nan
    if signed is not None:
        signed[stationary] = np.nan
    if torsion is not None:
        torsion[stationary] = np.nan
    return CurveAttributes(u, curve.evaluate(u), arc_length_at(curve, u), tangent, normal,
                           kappa, signed, torsion)


def sample_count(curve: Curve) -> int:
    """Default number of attribute samples: 8 per knot span (curvature is a ratio of
    polynomials on each span; 8 points resolve its variation) and at least 100 steps
    along the length, i.e. spacing L / max(100, 8 · spans); open curves get both ends."""
    a, b = curve.domain
    spans = len(np.unique(curve.knots[(curve.knots >= a) & (curve.knots <= b)])) - 1
    return max(100, 8 * max(spans, 1)) + (0 if curve.closed else 1)
