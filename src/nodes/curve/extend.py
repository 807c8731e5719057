"""Prolonging an open curve past its ends (the paper's Table 3 e, "attributes outside the
domain": extrapolated shape) — an arch whose springing is hidden behind a wall, a crack
that runs on under plaster.

What is continued: at the end the curve's point P, unit tangent T, principal normal N,
curvature κ and torsion τ (3D; exact, from the spline's derivatives,
:func:`~curveflow.nodes.curve.differential.curve_attributes`) define the *osculating
helix*: the one curve of constant κ and τ that has P, T, N (and so the binormal B) at
s = 0. Its arc-length form, with ω = √(κ² + τ²), a = κ/ω² (radius), c = τ/ω² (pitch
/ 2π), θ = ω s and e₂ = ω (a T − c B), e₃ = ω (c T + a B):

    H(s) = P + a (1 − cos θ) N + a sin θ e₂ + c θ e₃

In 2D (τ = 0) it is the osculating circle, radius 1/κ, centre P + N/κ; where the end is
straight (κ·L ≤ 1e-9) the tangent line. Why this: it is the simplest shape that agrees
with the curve to second order (point, tangent and curvature: G2) and, in 3D, also
keeps the end's rate of twist; an arc of a circle goes on as the same circle, a helical
stair rail as the same helix. It extrapolates what the curve does at its very end, so
a noisy end (a fit's end wiggle) is continued too: extend a curve fitted with enough
smoothing.

How it is joined (one B-spline, the original untouched): the knot vector keeps every
original knot below the end b, puts b at multiplicity :func:`joint_multiplicity` and
appends new
spans over the added parameter range [b, b + L/|C'(b)|] (the parameter runs on at the
end's speed), ending clamped. The control points whose B-splines reach into the old
domain are solved so the new spline equals the old one there (exactly: the spline
space restricted to the old domain is the old one; the collocation residual is checked
at round-off level), the last one is H(L) (the end is clamped, so exactly L is added
along H), the others by least squares to H sampled at the parameters, then re-fitted
twice at the parameters of the spline's foot points on H (a geometric fit).
With multiplicity p − 2 the join is C² in the parameter for p ≥ 3 (so G2: tangent and
curvature continuous); for p ≤ 2 b is no knot at all, so the first new span goes on
with the old last polynomial piece (C^∞ at b; on an exact rational arc, the same
circle) and the later spans bend towards H. Rational curves are joined the same way in
homogeneous coordinates (w·C, w), the added part at the end's weight, so an exact NURBS
stays exact where it was measured. New spans: one per 10° that H turns (at least one),
then as many as the error's fall with spans^-p predicts (at least twice as many) until
the added part lies within :data:`TOLERANCE` × (L + the curve's length) of H.

A 2D quadratic curve (the exact NURBS of :mod:`curveflow.nodes.primitives`, or any
clamped degree-2 curve) gets its circle exactly instead: the rational arc of
:func:`~curveflow.nodes.primitives.nurbs.chain_to_nurbs` appended at a knot of
multiplicity 2 (the shared end point, its homogeneous weight matched), G2 geometrically
since the arc has the end's tangent and curvature; the result is rational.

A 2D curve made of primitives (``Curve.pieces``, from ``fit.primitives``) keeps them
all, untouched, and gains one piece per extended end, marked ``"inferred": true``, whose
exact NURBS is appended the same way: past an end line, the same line produced; past an
end arc, an arc of the same circle (its centre and radius as fitted, not re-derived
from the spline); past an elliptical arc, its osculating circle (the ellipse's own
curvature changes along it: continuing the end curvature, as above). The new piece's
parameter interval is its arc length, as in :func:`~curveflow.nodes.primitives.nurbs.
chain_to_nurbs`, so exporters still draw exact LINE/ARC entities (the extension on the
inferred layer). A 3D curve of primitives (after ``curve.to_3d``: an arch section in a
vertical plane of a scan) is extended the same way in its plane: when every piece
carries the same ``plane`` (u, v) and every control point lies in it (within 1e-9 of
the curve's size), the curve is taken into that plane's coordinates (an orthogonal,
affine map: exact for the rational arcs), extended as a 2D curve of primitives and
mapped back; its pieces are kept as they were, the added ones mapped into the plane
(``plane`` recorded). A 3D curve whose pieces lie in no one plane loses them and is
extended as a spline.

The added parameter intervals are appended to ``Curve.inferred`` (the exporters put
them on the dashed ``…_inferred`` layers). A start is extended by reversing the curve,
extending its end and reversing back, so the original parameter values are kept.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from scipy.interpolate import BSpline

from curveflow.graph.errors import InputError
from curveflow.nodes.curve.differential import curve_attributes
from curveflow.nodes.geometry import polyline_distance
from curveflow.nodes.types import Curve, Frame

__all__ = ["TOLERANCE", "extend_curve", "joint_multiplicity", "osculating_helix"]

#: largest distance of the added part from H, relative to L + the curve's length
TOLERANCE = 1e-8
_STEP = np.radians(10.0)
_MAX_SPANS = 512


def osculating_helix(curve: Curve, at_end: bool = True):
    """H(s) at the end (``at_end``) or start of ``curve``, running outwards: a function
    of (k,) arc lengths s ≥ 0 returning (k, d) points, and the turn ω (radians per
    unit length: κ in 2D, √(κ² + τ²) in 3D)."""
    a, b = curve.domain
    at = curve_attributes(curve, np.array([b if at_end else a]))
    p, t, n, k = at.points[0], at.tangent[0], at.normal[0], float(at.curvature[0])
    if not np.isfinite(k):
        raise InputError("curve.extend: the curve's derivative vanishes at its "
                         f"{'end' if at_end else 'start'}; its direction there is unknown")
    if not at_end:
        t = -t  # outwards; N, κ and τ do not depend on the direction of travel
    tau = float(at.torsion[0]) if at.torsion is not None else 0.0
    if k == 0.0:
        return (lambda s: p + np.outer(s, t)), 0.0
    w = np.hypot(k, tau)
    r, c = k / w**2, tau / w**2
    bn = np.cross(t, n) if curve.dim == 3 else np.zeros(2)
    e2, e3 = w * (r * t - c * bn), w * (c * t + r * bn)

    def helix(s: np.ndarray) -> np.ndarray:
        th = w * np.asarray(s, dtype=np.float64)[:, None]
        return p + r * (1 - np.cos(th)) * n + r * np.sin(th) * e2 + c * th * e3

    return helix, float(w)


def _homogeneous(curve: Curve) -> tuple[np.ndarray, np.ndarray | None]:
    """(control in homogeneous coordinates (w P, w), weights) — (P, None) if not
    rational."""
    w = getattr(curve, "weights", None)
    if w is None:
        return np.asarray(curve.control), None
    return np.column_stack([curve.control * w[:, None], w]), np.asarray(w)


def _from_homogeneous(curve: Curve, knots: np.ndarray, hom: np.ndarray,
                      rational: bool, inferred: np.ndarray) -> Curve:
    extra = {}
    if rational:
        w = hom[:, -1]
        extra["weights"] = w
        control = hom[:, :-1] / w[:, None]
    else:
        control = hom
    out = Curve(knots, control, curve.degree, False, curve.frame, inferred, curve.meta,
                **extra)
    return replace(out, pieces=()) if getattr(curve, "pieces", ()) else out


def _reversed(curve: Curve, pivot: float) -> Curve:
    """The same curve run backwards: parameter u ↦ pivot − u."""
    hom, w = _homogeneous(curve)
    iv = pivot - np.asarray(curve.inferred)[:, ::-1]
    return _from_homogeneous(curve, pivot - curve.knots[::-1], hom[::-1], w is not None, iv)


def _quadratic_end(curve: Curve) -> bool:
    """A 2D degree-2 curve clamped at its end (an exact piece can be appended)."""
    b = curve.domain[1]
    return curve.dim == 2 and curve.degree == 2 and bool(np.all(curve.knots[-3:] == b))


def _osculating_arc(end: np.ndarray, tangent: np.ndarray, kappa: float, length: float):
    """The arc of signed curvature κ ≠ 0 that leaves ``end`` along the unit ``tangent``
    and runs ``length``."""
    from curveflow.nodes.primitives.pieces import Arc

    r = 1.0 / abs(kappa)
    centre = end + np.sign(kappa) * r * np.array([-tangent[1], tangent[0]])
    start = float(np.arctan2(*(end - centre)[::-1]))
    return Arc(centre, r, start, np.sign(kappa) * length / r)


def _append_piece(curve: Curve, piece, speed: float) -> Curve:
    """``curve`` (see :func:`_quadratic_end`) with the exact rational quadratic segments
    of ``piece`` (which starts at the curve's end) appended at a knot of multiplicity
    2: the shared end point is the curve's last control point, the homogeneous weights
    of the new segments scaled to match it; the new parameters are the piece's
    :func:`~curveflow.nodes.primitives.nurbs.chain_to_nurbs` parameters / ``speed``."""
    from curveflow.nodes.primitives.nurbs import chain_to_nurbs

    b = curve.domain[1]
    t_new, c_new, w_new, _ = chain_to_nurbs([piece])
    hom, w = _homogeneous(curve)
    w_end = float(hom[-1, -1]) if w is not None else 1.0
    scale = w_end / w_new[0]  # homogeneous weights scale freely: match the shared point
    added = np.column_stack([c_new[1:] * (scale * w_new[1:])[:, None], scale * w_new[1:]])
    hom_all = np.vstack([hom if w is not None else np.column_stack([hom, np.ones(len(hom))]),
                         added])
    du = t_new[-1] / speed
    knots = np.concatenate([curve.knots[:-1], b + t_new[3:] / speed])
    inferred = np.vstack([curve.inferred, [[b, b + du]]])
    return _from_homogeneous(curve, knots, hom_all, True, inferred)


def _exact_arc(curve: Curve, length: float) -> Curve | None:
    """For a 2D quadratic curve clamped at its end with κ > 0 there: the curve with an
    exact rational arc of the osculating circle appended (b at multiplicity 2, the
    shared control point; G2 geometrically, since the arc has the end's tangent and
    curvature); None otherwise (the fitted continuation is used)."""
    b = curve.domain[1]
    if not _quadratic_end(curve):
        return None
    at = curve_attributes(curve, np.array([b]))
    k = float(at.signed_curvature[0])
    if not (np.isfinite(k) and k != 0.0):
        return None
    arc = _osculating_arc(at.points[0], at.tangent[0], k, length)
    speed = float(np.linalg.norm(curve.evaluate(np.array([b]), 1)[0]))
    return _append_piece(curve, arc, speed)


def _continuation(piece, length: float):
    """The piece that goes on ``length`` past the end of ``piece`` (a Line, Arc or
    EllipseArc): the line produced, the arc's own circle, the ellipse's osculating
    circle at its end."""
    from curveflow.nodes.primitives.pieces import Arc, Line

    end = piece.end
    t = piece.tangent(np.array([1.0]))[0]
    if isinstance(piece, Line):
        return Line(end, end + length * t)
    if isinstance(piece, Arc):
        return Arc(piece.centre, piece.radius, piece.end_angle,
                   np.sign(piece.sweep or 1.0) * length / piece.radius)
    return _osculating_arc(end, t, float(piece.curvature(np.array([1.0]))[0]), length)


def _extend_end(curve: Curve, length: float, piece=None) -> Curve:
    """``curve`` with its end prolonged by ``length`` along the osculating helix, or by
    the exact ``piece`` (a primitive starting at the end) when given."""
    if piece is not None and _quadratic_end(curve):
        return _append_piece(curve, piece, 1.0)
    exact = _exact_arc(curve, length)
    if exact is not None:
        return exact
    p, (a, b) = curve.degree, curve.domain
    helix, turn = osculating_helix(curve, at_end=True)
    speed = float(np.linalg.norm(curve.evaluate(np.array([b]), 1)[0]))
    du = length / speed
    hom, w = _homogeneous(curve)
    w_end = float(BSpline(curve.knots, hom, p)(np.array([b]))[0, -1]) if w is not None else 1.0
    tol = TOLERANCE * (length + curve.length())
    spans = max(1, int(np.ceil(turn * length / _STEP)))
    inferred = np.vstack([curve.inferred, [[b, b + du]]])
    while True:
        knots = _joined_knots(curve.knots, p, b, du, spans)
        fixed = _kept_control(curve.knots, hom, knots, p, a, b)
        ctrl = _fit_added(knots, fixed, p, b, du, helix, speed, w_end, w is not None)
        out = _from_homogeneous(curve, knots, ctrl, w is not None, inferred)
        dev = _deviation(out, b, b + du, helix, length)
        if dev <= tol or spans >= _MAX_SPANS:
            return out
        # the error falls as spans^-p (the first new span absorbs the jump in the first
        # derivative the joint does not match) or faster: aim there, at least doubling
        spans = min(_MAX_SPANS, max(2 * spans, int(np.ceil(1.2 * spans * (dev / tol)
                                                            ** (1 / max(p, 1))))))


def joint_multiplicity(p: int) -> int:
    """Multiplicity of the old end b in the joined knot vector: p − 2 for p ≥ 3 (C²,
    hence G2), 0 for p ≤ 2 (no knot: C^∞, the last piece goes on)."""
    return p - 2 if p >= 3 else 0


def _joined_knots(t_old: np.ndarray, p: int, b: float, du: float, spans: int) -> np.ndarray:
    """The old knots below b, b at :func:`joint_multiplicity`, ``spans`` equal new
    spans over [b, b + du], clamped there."""
    new = b + du * np.arange(1, spans) / spans
    return np.concatenate([t_old[t_old < b], np.full(joint_multiplicity(p), b), new,
                           np.full(p + 1, b + du)])


def _kept_control(t_old: np.ndarray, hom: np.ndarray, knots: np.ndarray, p: int, a: float,
                  b: float) -> np.ndarray:
    """The control points (homogeneous) of the B-splines that reach into [a, b], such
    that the joined spline equals the old one there: a B-spline whose knots all lie
    below b is unchanged, and so is its control point; the last p + 1 are solved by
    collocation on the spans they cover (p + 2 points each)."""
    n_fixed = int(np.sum(t_old < b))
    first = max(0, n_fixed - p - 1)
    fixed = np.array(hom[:n_fixed], dtype=np.float64)
    br = np.unique(np.clip(t_old[first: n_fixed + p + 1], a, b))
    x = (np.arange(p + 2) + 0.5) / (p + 2)
    pts = (br[:-1, None] + np.diff(br)[:, None] * x[None, :]).ravel()
    goal = BSpline(t_old, hom, p)(pts)
    design = BSpline.design_matrix(pts, knots, p).toarray()
    rhs = goal - design[:, :first] @ fixed[:first]
    fixed[first:] = np.linalg.lstsq(design[:, first:n_fixed], rhs, rcond=None)[0]
    err = np.abs(design[:, :n_fixed] @ fixed - goal).max()
    if err > 1e-8 * max(float(np.abs(goal).max()), 1e-300):
        raise RuntimeError(f"curve.extend: the joined spline does not reproduce the curve "
                           f"(collocation residual {err:.3g})")
    return fixed


def _fit_added(knots: np.ndarray, fixed: np.ndarray, p: int, b: float, du: float, helix,
               speed: float, w_end: float, rational: bool) -> np.ndarray:
    """All control points: ``fixed``, then the rest — the last one is H(L) itself (the
    spline is clamped there, so the added part is exactly L long along H) — fitted to
    H by least squares at 8 (p + 1) samples per new span, the samples' parameters moved
    to the spline's foot points twice."""
    n_fixed, n = len(fixed), len(knots) - p - 1
    k = 8 * (p + 1) * (n - n_fixed)
    u = b + du * np.arange(1, k + 1) / k
    goal = helix((u - b) * speed)
    hom_goal = np.column_stack([goal * w_end, np.full(k, w_end)]) if rational else goal
    last = hom_goal[-1:]
    ctrl = np.vstack([fixed, np.repeat(last, n - n_fixed, axis=0)])
    for _ in range(3 if n - n_fixed > 1 else 0):
        design = BSpline.design_matrix(u, knots, p).tocsc()
        rhs = hom_goal - design[:, :n_fixed] @ fixed - design[:, n - 1:] @ last
        free = _least_squares(design[:, n_fixed:n - 1], rhs)
        ctrl = np.vstack([fixed, free, last])
        u = _foot_parameters(BSpline(knots, ctrl, p), goal, u, b, b + du, rational)
    return ctrl


def _least_squares(a, rhs: np.ndarray) -> np.ndarray:
    """argmin ‖a x − rhs‖ for a sparse banded B-spline design matrix, by the normal
    equations' Cholesky factor (well conditioned at 8 (p + 1) samples per span)."""
    from scipy.linalg import cho_factor, cho_solve

    return cho_solve(cho_factor((a.T @ a).toarray()), a.T @ rhs)


def _foot_parameters(spl: BSpline, goal: np.ndarray, u: np.ndarray, lo: float, hi: float,
                     rational: bool) -> np.ndarray:
    """Parameters of the points of ``spl`` nearest ``goal`` (three Newton steps on
    (S(u) − g)·S'(u) = 0 from ``u``), clipped to [lo, hi]."""
    for _ in range(3):
        s0, s1, s2 = (_point(spl, u, k, rational) for k in range(3))
        r = s0 - goal
        den = np.sum(s1 * s1, axis=1) + np.sum(r * s2, axis=1)
        u = np.clip(u - np.sum(r * s1, axis=1) / np.where(den > 0, den, np.inf), lo, hi)
    return u


def _point(spl: BSpline, u: np.ndarray, nu: int, rational: bool) -> np.ndarray:
    """S⁽ⁿᵘ⁾(u) of the spline, projected when homogeneous (nu ≤ 2)."""
    if not rational:
        return spl(u, nu)
    h = [spl(u, k) for k in range(nu + 1)]
    d = h[0].shape[1] - 1
    c = [h[0][:, :d] / h[0][:, d:]]
    if nu >= 1:
        c.append((h[1][:, :d] - h[1][:, d:] * c[0]) / h[0][:, d:])
    if nu >= 2:
        c.append((h[2][:, :d] - 2 * h[1][:, d:] * c[1] - h[2][:, d:] * c[0]) / h[0][:, d:])
    return c[nu]


def _deviation(curve: Curve, lo: float, hi: float, helix, length: float) -> float:
    """Largest distance of the curve on [lo, hi] (2,001 points) from H (a polyline of
    20,001 points over [0, 1.05 L])."""
    pts = curve.evaluate(np.linspace(lo, hi, 2001))
    ref = helix(np.linspace(0, 1.05 * length, 20_001))
    return float(polyline_distance(pts, [ref]).max())


def extend_curve(curve: Curve, start: float = 0.0, end: float = 0.0) -> Curve:
    """``curve`` prolonged by ``start`` before its start and ``end`` past its end (curve
    units, ≥ 0), each along the osculating helix (circle, line) of that end, the added
    parameter intervals marked inferred (see the module docstring).

    Raises InputError for a closed curve or negative / non-finite lengths.
    """
    if curve.closed:
        raise InputError("curve.extend: the curve is closed; only an open curve has ends "
                         "to prolong")
    for name, v in (("start", start), ("end", end)):
        if not (np.isfinite(v) and v >= 0):
            raise InputError(f"curve.extend: {name} length must be ≥ 0 (got {v})")
    from curveflow.nodes.primitives.pieces import piece_from_json

    if curve.dim == 3 and curve.pieces:
        flat = _in_plane(curve)
        if flat is not None:
            return _back_to_3d(curve, extend_curve(flat, start, end), start > 0, end > 0)
    pieces = tuple(curve.pieces) if curve.dim == 2 and _quadratic_end(curve) else ()
    added: dict[str, Any] = {}
    if pieces and end > 0:
        added["end"] = _continuation(piece_from_json(pieces[-1]), end)
    if pieces and start > 0:  # built outwards from the reversed first piece
        added["start"] = _continuation(piece_from_json(pieces[0]).reversed(), start)
    out = curve
    if end > 0:
        out = _extend_end(out, end, added.get("end"))
    if start > 0:
        pivot = sum(out.domain)  # reversing twice about it keeps the parameters
        out = _snapped(_reversed(_extend_end(_reversed(out, pivot), start,
                                             added.get("start")), pivot), out)
    if not pieces:
        return out
    n_old = len(curve.inferred)
    tagged = {"inferred": True}
    new = list(pieces)
    if "end" in added:
        lo, hi = (float(x) for x in out.inferred[n_old])
        new.append({**added["end"].to_json(), **tagged, "domain": [lo, hi]})
    if "start" in added:
        lo, hi = (float(x) for x in out.inferred[-1])
        new.insert(0, {**added["start"].reversed().to_json(), **tagged, "domain": [lo, hi]})
    return replace(out, pieces=tuple(new))


def _snapped(out: Curve, old: Curve) -> Curve:
    """``out`` (``old`` extended at its start through two reversals) with the knots it
    kept from ``old`` and the joint set back to their exact values (the reversals
    u ↦ pivot − u round them by an ulp)."""
    a = old.domain[0]
    keep = old.knots[old.knots > a]
    knots = np.array(out.knots)
    j = len(knots) - len(keep)
    knots[j:] = keep
    near = 1e-9 * max(abs(a), float(np.ptp(knots)), 1e-300)
    while j > 0 and abs(knots[j - 1] - a) <= near:
        knots[j - 1] = a
        j -= 1
    inferred = np.array(out.inferred)
    inferred[-1, 1] = a
    hom, w = _homogeneous(out)
    return _from_homogeneous(out, knots, hom, w is not None, inferred)


_POINT_KEYS = ("centre", "start", "end")


def _in_plane(curve: Curve) -> Curve | None:
    """A 3D curve of primitives in its pieces' common plane (see the module docstring):
    the 2D curve in that plane's coordinates (frame: origin the first control point,
    the pieces' u, v), its pieces' points mapped there; None when the pieces name
    different planes (or none) or a control point lies off the plane."""
    planes = [p.get("plane") for p in curve.pieces]
    if not all(planes):
        return None
    u, v = (np.asarray(planes[0][k], dtype=np.float64) for k in ("u", "v"))
    for pl in planes[1:]:
        if not (np.allclose(pl["u"], u, rtol=0, atol=1e-9)
                and np.allclose(pl["v"], v, rtol=0, atol=1e-9)):
            return None
    frame = Frame(curve.control[0], u, v)
    rel = curve.control - frame.origin
    size = max(float(np.linalg.norm(np.ptp(curve.control, axis=0))), 1e-300)
    if np.abs(rel @ frame.normal).max() > 1e-9 * size:
        return None

    def flat(piece) -> dict:
        out = {k: x for k, x in piece.items() if k != "plane"}
        for key in _POINT_KEYS:
            if key in out:
                out[key] = frame.to_2d(np.asarray(out[key], dtype=np.float64)[None])[0].tolist()
        return out

    return Curve(curve.knots, frame.to_2d(curve.control), curve.degree, curve.closed, frame,
                 curve.inferred, curve.meta, curve.weights,
                 tuple(flat(p) for p in curve.pieces))


def _back_to_3d(curve: Curve, flat: Curve, at_start: bool, at_end: bool) -> Curve:
    """The 2D extension ``flat`` of the 3D ``curve`` (see :func:`_in_plane`) in world
    coordinates: the control points through the frame, the original pieces as they
    were, the added ones (first if ``at_start``, last if ``at_end``) mapped into the
    plane."""
    out = flat.to_3d()
    if not flat.pieces or len(flat.pieces) != len(curve.pieces) + at_start + at_end:
        return replace(out, pieces=())  # extended as a spline: the pieces are gone
    mapped = out.pieces
    pieces = (*mapped[:int(at_start)], *curve.pieces, *mapped[len(mapped) - int(at_end):])
    return replace(out, pieces=pieces)
