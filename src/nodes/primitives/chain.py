"""A connected chain of primitives fitted as one, joints exact by construction.

The chain is written intrinsically, as a pen that starts at (x₀, y₀) with heading h₀
and draws its pieces one after the other:

- a line draws a length L (1 parameter);
- an arc a length L at signed curvature κ (κ > 0 turns left; 2 parameters);
- an elliptical arc of semi-axes a, b from eccentric anomaly t_s through a signed
  sweep Δt, placed so that it starts at the pen with the pen's heading (4 parameters);
- a corner turns the heading by Δh before the next piece (1 parameter); a smooth
  (tangent-continuous, G¹) joint has none.

Each piece starts exactly where the previous one ends (C⁰), and at a smooth joint with
its tangent (G¹), so no constraint is ever violated and none has to be weighted. A
closed chain adds two residuals pinning the end to the start (and, when the seam is
smooth, one pinning the end heading), weighted 100, from a start moved onto the
closed chains (:func:`_closing`); the last end is then snapped onto the first start.
The seam of a closed chain of several pieces is a joint like any other, placed where
the data put it (nothing ties it to the first point); a closed chain of one piece (a
full circle or ellipse) has no joint, and its start — a gauge, free to slide round
the loop — is pinned to the first point's foot.

The fit minimises Σ dᵢ², dᵢ the distance of point i to the nearest piece (clamped to
the pieces' extents), by SciPy's Levenberg–Marquardt (MINPACK, through
:mod:`~curveflow.nodes.primitives.lm`, which keeps it deterministic;
lengths and semi-axes enter as |L|, |a|, |b|, so no bounds are needed; Jacobian by the
envelope theorem, see :class:`_Problem`). Standard errors of every piece parameter
(centres, radii, end points, angles) follow by the delta method from
cov(β) = s² (JᵀJ)⁺, s² = RSS/(n − p).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from curveflow.nodes.primitives.lm import levenberg_marquardt
from curveflow.nodes.primitives.pieces import Arc, EllipseArc, Line, Piece

__all__ = ["ChainFit", "ChainSpec", "build_pieces", "chain_distances", "derived_params",
           "fit_chain", "initial_beta", "piece_stderr", "seam_turn", "turn_index"]

SIZE = {"line": 1, "arc": 2, "ellipse": 4}  # intrinsic parameters per piece
# The closure's residuals are weighted so: the gap LM leaves is ≈ 1e-4 σ̂ (then snapped,
# :func:`_snap_end`), and the closure rows do not swamp the Jacobian's column norms,
# by which LM scales its steps (x_scale="jac"). Measured on a rounded rectangle (1,200
# points, its cornered chain made smooth all round): weight 10⁴ took 60 evaluations to
# BIC 1285 and 10 s to reach 1245.7; weight 100 reached 1245.6 in 0.6 s, gap 4e-7.
_CLOSURE_WEIGHT = 100.0
_FLAT = 1e-9  # |κ|·L below this: the arc is drawn as a line


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2.0 * np.pi) - np.pi)


@dataclass(frozen=True)
class ChainSpec:
    """kinds: 'line' | 'arc' | 'ellipse' per piece; corners: one flag per joint (True
    = corner, False = tangent-continuous); closed: the chain returns to its start
    (``seam_corner``: with a corner there)."""

    kinds: tuple[str, ...]
    corners: tuple[bool, ...]
    closed: bool = False
    seam_corner: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "kinds", tuple(self.kinds))
        object.__setattr__(self, "corners", tuple(bool(c) for c in self.corners))
        if len(self.corners) != max(len(self.kinds) - 1, 0):
            raise ValueError(f"a chain of {len(self.kinds)} pieces has "
                             f"{len(self.kinds) - 1} joints (got {len(self.corners)} flags)")
        for k in self.kinds:
            if k not in SIZE:
                raise ValueError(f"unknown piece kind {k!r}")

    @property
    def n_params(self) -> int:
        """Free parameters: start, heading, pieces, corners, less the closure's. A
        closed chain of one piece (a full circle, a full ellipse) closes by a single
        condition (its sweep is a full turn) and its start slides round the loop: 3
        for a circle (centre, radius), 5 for an ellipse."""
        p = 3 + sum(SIZE[k] for k in self.kinds) + sum(self.corners)
        if self.closed:
            p -= 2 if len(self.kinds) == 1 else 2 if self.seam_corner else 3
        return p

    @property
    def joints(self) -> tuple[bool, ...]:
        """Corner flags of every joint in order: joint j between pieces j and j + 1,
        and, closed, the seam (last piece → first) last."""
        return (*self.corners, self.seam_corner) if self.closed else self.corners

    @classmethod
    def loop(cls, kinds: Sequence[str], joints: Sequence[bool]) -> ChainSpec:
        """The closed chain of ``kinds`` with corner flags ``joints`` (one per piece,
        the seam's last; a single piece closes smoothly)."""
        kinds = tuple(kinds)
        if len(kinds) == 1:
            return cls(kinds, (), True, False)
        return cls(kinds, tuple(joints[:-1]), True, bool(joints[-1]))

    def with_corner(self, joint: int, corner: bool) -> ChainSpec:
        c = list(self.corners)
        c[joint] = corner
        return ChainSpec(self.kinds, tuple(c), self.closed, self.seam_corner)


def _ellipse_tangent_angle(a: float, b: float, t: float, forward: bool) -> float:
    """Direction of travel of (a cos t, b sin t) in the ellipse frame."""
    ang = float(np.arctan2(b * np.cos(t), -a * np.sin(t)))
    return ang if forward else ang + np.pi


def _draw(kind: str, p: np.ndarray, h: float, prm: np.ndarray) -> tuple[Piece, float]:
    """One piece drawn from pen position p (2,) and heading h with its intrinsic
    parameters ``prm``; returns the piece and the heading at its end."""
    if kind == "line":
        length = abs(float(prm[0]))
        return Line(p, p + length * np.array([np.cos(h), np.sin(h)])), h
    if kind == "arc":
        kappa, length = float(prm[0]), abs(float(prm[1]))
        if abs(kappa) * length < _FLAT:
            return Line(p, p + length * np.array([np.cos(h), np.sin(h)])), h
        c = p + np.array([-np.sin(h), np.cos(h)]) / kappa
        a0 = float(np.arctan2(p[1] - c[1], p[0] - c[0]))
        return Arc(c, 1.0 / abs(kappa), a0, kappa * length), h + kappa * length
    a, b, ts, dt = abs(float(prm[0])), abs(float(prm[1])), float(prm[2]), float(prm[3])
    fwd = dt >= 0
    theta = h - _ellipse_tangent_angle(a, b, ts, fwd)
    c, s = np.cos(theta), np.sin(theta)
    local = np.array([a * np.cos(ts), b * np.sin(ts)])
    centre = p - np.array([c * local[0] - s * local[1], s * local[0] + c * local[1]])
    return (EllipseArc(centre, a, b, theta, ts, dt),
            theta + _ellipse_tangent_angle(a, b, ts + dt, fwd))


def turn_index(spec: ChainSpec, joint: int) -> int:
    """Index in beta of the turn at corner ``joint`` (between pieces joint and
    joint + 1; ``spec.corners[joint]`` must be set)."""
    turn = _layout(spec)[joint + 1][0]
    if turn is None:
        raise ValueError(f"joint {joint} of the chain is smooth: it has no turn")
    return turn


def _layout(spec: ChainSpec) -> list[tuple[int | None, int]]:
    """Per piece: the beta index of the corner turn before it (None if smooth or
    first) and the index of its first own parameter."""
    out, i = [], 3
    for k, kind in enumerate(spec.kinds):
        turn = None
        if k > 0 and spec.corners[k - 1]:
            turn, i = i, i + 1
        out.append((turn, i))
        i += SIZE[kind]
    return out


def _pen_states(spec: ChainSpec, beta: np.ndarray
                ) -> tuple[list[Piece], list[tuple[np.ndarray, float]], list[float]]:
    """Pieces, the pen state (start point, heading) each is drawn from, and the
    heading at each piece's end (the last one: the chain's final heading)."""
    p = np.array(beta[:2], dtype=np.float64)
    h = float(beta[2])
    pieces, states, ends = [], [], []
    for kind, (turn, at) in zip(spec.kinds, _layout(spec)):
        if turn is not None:
            h += float(beta[turn])
        states.append((p, h))
        piece, h = _draw(kind, p, h, beta[at:at + SIZE[kind]])
        pieces.append(piece)
        ends.append(h)
        p = piece.end
    return pieces, states, ends


def build_pieces(spec: ChainSpec, beta: np.ndarray) -> tuple[list[Piece], float]:
    """The pieces drawn by parameters ``beta`` and the final heading."""
    pieces, _, ends = _pen_states(spec, beta)
    return pieces, ends[-1]


def chain_distances(pieces: Sequence[Piece], pts: np.ndarray) -> np.ndarray:
    """(n,) distance of every point to the nearest piece."""
    return np.min(np.stack([pc.foot(pts)[1] for pc in pieces]), axis=0)


def _closure(spec: ChainSpec, beta: np.ndarray, pieces: list[Piece], h_end: float,
             scale: float) -> np.ndarray:
    gap = pieces[-1].end - np.asarray(beta[:2])
    res = [gap[0], gap[1]]
    if not spec.seam_corner:
        res.append(scale * _wrap(h_end - float(beta[2])))
    return _CLOSURE_WEIGHT * np.array(res)


@dataclass(frozen=True)
class ChainFit:
    """A fitted chain: spec, parameters beta, pieces, rss (Σ d² over the points
    fitted), n (points fitted), cov (covariance of beta), sigma (σ̂ the criterion
    used), bic = rss/σ̂² + p·ln n."""

    spec: ChainSpec
    beta: np.ndarray
    pieces: list[Piece]
    rss: float
    n: int
    cov: np.ndarray
    sigma: float

    @property
    def bic(self) -> float:
        return self.rss / max(self.sigma, 1e-300) ** 2 + self.spec.n_params * np.log(self.n)

    @property
    def rms(self) -> float:
        return float(np.sqrt(self.rss / max(self.n, 1)))


def _sizes(spec: ChainSpec, scale: float) -> np.ndarray:
    """The typical size of each parameter (finite-difference steps are 1e-7 of it)."""
    size = [scale, scale, 1.0]
    for k, kind in enumerate(spec.kinds):
        if k > 0 and spec.corners[k - 1]:
            size.append(1.0)
        size += {"line": [scale], "arc": [1.0 / scale, scale],
                 "ellipse": [scale, scale, 1.0, 1.0]}[kind]
    return np.array(size)


class _Problem:
    """Residuals and Jacobian of a chain fit.

    Residuals: the distance dᵢ of every point to its nearest piece, then the extras —
    open chains: the along-tangent offsets of the first and last points from the
    chain's start and end (the data fix where a chain stops: without them, extending
    an end piece past the data costs nothing); closed chains: the closure, and for a
    one-piece loop the start's offset from the first point (its gauge). Jacobian of dᵢ
    by the envelope theorem: ∂dᵢ/∂β = −n̂ᵢ·∂q(fᵢ; β)/∂β with qᵢ = q(fᵢ) the nearest
    point, n̂ᵢ = (xᵢ − qᵢ)/dᵢ and fᵢ held fixed (no foot-point search). A parameter of
    piece k changes that piece (forward difference of its points) and moves every later
    piece rigidly by its end's shift Δp and turn Δh: ∂q = Δp + Δh·R₉₀(q − end_k); the
    start and corner turns are rigid motions too. Extras by forward differences.
    """

    def __init__(self, pts: np.ndarray, spec: ChainSpec, scale: float, size: np.ndarray,
                 pins: Sequence[int] = ()):
        self.pts, self.spec, self.scale, self.size = pts, spec, scale, size
        self.pins = np.asarray(pins, dtype=np.int64)  # beta indices of turns held at 0
        self._key: bytes | None = None
        self._which: np.ndarray | None = None
        # the pen states and end headings of the pieces last drawn (for self._key)
        self._states: list[tuple[np.ndarray, float]] = []
        self._ends: list[float] = []

    def _feet(self, beta: np.ndarray):
        """Pieces, final heading, and per point: nearest piece, its fraction, distance.
        After the first call a point is only compared with the piece it was nearest
        to last time and that piece's two neighbours (the pieces move little between
        evaluations)."""
        key = beta.tobytes()
        if key != self._key:
            pieces, self._states, self._ends = _pen_states(self.spec, beta)
            h_end = self._ends[-1]
            n = len(self.pts)
            dist = np.full((len(pieces), n), np.inf)
            frac = np.zeros((len(pieces), n))
            for k, pc in enumerate(pieces):
                sel = slice(None) if self._which is None else np.flatnonzero(
                    np.abs(self._which - k) <= 1)
                frac[k, sel], dist[k, sel] = pc.foot(self.pts[sel])
            which = np.argmin(dist, axis=0)
            rows = np.arange(n)
            self._cache = (pieces, h_end, which, frac[which, rows], dist[which, rows])
            self._key, self._which = key, which
        return self._cache

    @property
    def _pinned(self) -> bool:
        """The start is pinned to the first point (open chains, one-piece loops)."""
        return not self.spec.closed or len(self.spec.kinds) == 1

    def _extras(self, beta: np.ndarray, pieces: list[Piece], h_end: float) -> np.ndarray:
        first, last = self.pts[0], self.pts[-1]
        h0 = float(beta[2])
        out = [(first - np.asarray(beta[:2])) @ np.array([np.cos(h0), np.sin(h0)])
               ] if self._pinned else []
        if self.spec.closed:
            out += list(_closure(self.spec, beta, pieces, h_end, self.scale))
        else:
            out.append((last - pieces[-1].end) @ np.array([np.cos(h_end), np.sin(h_end)]))
        out += list(_CLOSURE_WEIGHT * self.scale * np.asarray(beta)[self.pins])
        return np.array(out)

    def _points(self, pieces: list[Piece], which: np.ndarray, frac: np.ndarray) -> np.ndarray:
        q = np.empty_like(self.pts)
        for k, pc in enumerate(pieces):
            sel = which == k
            if sel.any():
                q[sel] = pc.point(frac[sel])
        return q

    def residuals(self, beta: np.ndarray) -> np.ndarray:
        pieces, h_end, _, _, d = self._feet(beta)
        return np.concatenate([d, self._extras(beta, pieces, h_end)])

    def jacobian(self, beta: np.ndarray) -> np.ndarray:
        pieces, h_end, which, frac, d = self._feet(beta)
        spec, n, m = self.spec, len(self.pts), len(beta)
        states = self._states  # those of the pieces _feet drew from this beta
        q0 = self._points(pieces, which, frac)
        nrm = (self.pts - q0) / np.maximum(d, 1e-300)[:, None]
        jac = np.zeros((n + self._pinned + (3 - spec.seam_corner if spec.closed else 1)
                        + len(self.pins), m))
        # each parameter moves the pieces after some piece rigidly:
        # δq = shift + turn·R90(q − pivot); the chain's end E moves the same way
        motion: list[tuple[int, np.ndarray, float, np.ndarray]] = [
            (0, np.array([1.0, 0.0]), 0.0, np.zeros(2)),
            (0, np.array([0.0, 1.0]), 0.0, np.zeros(2)),
            (0, np.zeros(2), 1.0, states[0][0])] + [None] * (m - 3)  # type: ignore[list-item]
        for k, (kind, (turn, at)) in enumerate(zip(spec.kinds, _layout(spec))):
            p, h = states[k]
            if turn is not None:
                motion[turn] = (k, np.zeros(2), 1.0, p)
            own = np.flatnonzero(which == k)
            f_own, n_own = frac[own], nrm[own]
            base, h0 = pieces[k], self._ends[k]  # _draw(kind, p, h, beta[at:…])
            q_base = base.point(f_own)
            for j in range(at, at + SIZE[kind]):
                step = 1e-7 * (abs(beta[j]) + self.size[j])
                prm = np.array(beta[at:at + SIZE[kind]], dtype=np.float64)
                prm[j - at] += step
                moved, h1 = _draw(kind, p, h, prm)
                dq = (moved.point(f_own) - q_base) / step
                jac[own, j] = -np.einsum("ij,ij->i", n_own, dq)
                motion[j] = (k + 1, (moved.end - base.end) / step, (h1 - h0) / step, base.end)
        # the rigid motions at once: −n̂·(shift + turn·R90(q − pivot)) is linear in
        # (n̂x, n̂y, n̂·R90 q) with coefficients (sx + turn·py, sy − turn·px, turn)
        feats = np.column_stack([nrm, nrm[:, 1] * q0[:, 0] - nrm[:, 0] * q0[:, 1]])
        first = np.array([mo[0] for mo in motion])
        shift = np.array([mo[1] for mo in motion])
        turn_by = np.array([mo[2] for mo in motion])
        pivot = np.array([mo[3] for mo in motion])
        coef = np.column_stack([shift[:, 0] + turn_by * pivot[:, 1],
                                shift[:, 1] - turn_by * pivot[:, 0], turn_by])
        later = which[:, None] >= first[None, :]
        jac[:n] -= np.where(later, feats @ coef.T, 0.0)
        end = pieces[-1].end
        d_end = shift + turn_by[:, None] * _r90(end[None, :] - pivot)
        t_end = turn_by
        jac[n:] = self._extras_jacobian(beta, pieces, h_end, d_end, t_end)
        return jac

    def _extras_jacobian(self, beta: np.ndarray, pieces: list[Piece], h_end: float,
                         d_end: np.ndarray, t_end: np.ndarray) -> np.ndarray:
        """Rows of the extras (see :meth:`_extras`) from the end's motion per parameter."""
        m = len(beta)
        p0, h0 = np.asarray(beta[:2]), float(beta[2])
        u0 = np.array([np.cos(h0), np.sin(h0)])
        d_p0 = np.zeros((m, 2))
        d_p0[0, 0] = d_p0[1, 1] = 1.0
        d_h0 = np.zeros(m)
        d_h0[2] = 1.0
        rows = [-d_p0 @ u0 + ((self.pts[0] - p0) @ _r90(u0)[0]) * d_h0] if self._pinned else []
        end = pieces[-1].end
        if self.spec.closed:
            rows += list((_CLOSURE_WEIGHT * (d_end - d_p0)).T)
            if not self.spec.seam_corner:
                rows.append(_CLOSURE_WEIGHT * self.scale * (t_end - d_h0))
        else:
            ue = np.array([np.cos(h_end), np.sin(h_end)])
            rows.append(-d_end @ ue + ((self.pts[-1] - end) @ _r90(ue)[0]) * t_end)
        for i in self.pins:
            row = np.zeros(m)
            row[i] = _CLOSURE_WEIGHT * self.scale
            rows.append(row)
        return np.array(rows)


def _r90(v: np.ndarray) -> np.ndarray:
    """Vectors (…, 2) turned by +90°, as (m, 2)."""
    v = np.atleast_2d(v)
    return np.column_stack([-v[:, 1], v[:, 0]])


def fit_chain(pts: np.ndarray, spec: ChainSpec, beta0: np.ndarray, sigma: float,
              max_nfev: int | None = None, ftol: float = 1e-8,
              flatten: Sequence[int] = ()) -> ChainFit:
    """Least-squares fit of the chain ``spec`` to ordered points (n, 2) from ``beta0``
    (see :class:`_Problem` for the residuals). RSS and n count the points only.
    ``ftol``: stop when a step lowers the RSS by less than this fraction (SciPy's
    default 1e-8; a model search needs the RSS to a fraction of σ̂², ≈ 0.01/n).
    ``flatten``: corners (joint indices) whose turns are held near 0 by a residual
    100 × extent × turn (as the closure's): the chain of those joints made smooth,
    reached from the cornered chain by LM's damped steps, which bend the pieces on
    both sides, where dropping a turn outright swings the rest of the chain round
    the joint."""
    scale = float(np.linalg.norm(np.ptp(pts, axis=0))) or 1.0
    x0 = np.asarray(beta0, dtype=np.float64)
    if spec.closed:
        x0 = _closing(spec, x0, scale)
    pins = [turn_index(spec, j) for j in flatten]
    prob = _Problem(pts, spec, scale, _sizes(spec, scale), pins)
    sol = levenberg_marquardt(prob.residuals, x0, prob.jacobian, max_nfev=max_nfev, ftol=ftol)
    beta = _canonical(spec, sol.x)
    pieces, _ = build_pieces(spec, beta)
    if spec.closed:  # snap the last end onto the first start (≈ 1e-4·σ away)
        pieces[-1] = _snap_end(pieces[-1], np.asarray(beta[:2]), len(pieces) == 1)
    d = sol.fun[: len(pts)]
    rss = float(d @ d)
    jac = prob.jacobian(beta)
    jac = jac[: len(jac) - len(pins)]  # the covariance of the chain, not of the pins
    dof = max(len(pts) - spec.n_params, 1)
    cov = (rss / dof) * np.linalg.pinv(jac.T @ jac)
    return ChainFit(spec, beta, pieces, rss, len(pts), cov, float(sigma))


def _gap(spec: ChainSpec, beta: np.ndarray, scale: float) -> np.ndarray:
    """The closure's residuals unweighted: the end's offset from the start and, at a
    smooth seam, ``scale`` × the heading's."""
    pieces, h_end = build_pieces(spec, beta)
    return _closure(spec, beta, pieces, h_end, scale) / _CLOSURE_WEIGHT


def _closing(spec: ChainSpec, beta: np.ndarray, scale: float, steps: int = 8) -> np.ndarray:
    """``beta`` moved onto the closed chains (Gauss–Newton on the closure alone, each
    step the least change in the parameters scaled by their sizes): a start that
    does not close — a joint made smooth turns every later piece, a merge or drop
    changes the run's turn — leaves LM a heavily weighted residual that it reduces first
    by whatever moves are nearest, not by spreading the change along the loop
    (measured: a rounded rectangle whose cornered chain, made smooth at once, ended
    at RMS 1.5 σ̂ from a start that did not close, at 1.0 σ̂ from a closed one)."""
    size = _sizes(spec, scale)
    b = beta.copy()
    for _ in range(steps):
        r = _gap(spec, b, scale)
        if np.abs(r).max() <= 1e-9 * scale:
            break
        jac = np.empty((len(r), len(b)))
        for j in range(len(b)):
            step = 1e-7 * (abs(b[j]) + size[j])
            bj = b.copy()
            bj[j] += step
            jac[:, j] = (_gap(spec, bj, scale) - r) / step
        b = b - size * (np.linalg.pinv(jac * size) @ r)
    return b


def seam_turn(fit: ChainFit) -> tuple[float, float]:
    """The turn of the heading at a closed chain's seam, wrap(h₀ − h_end) (radians;
    0 at a smooth seam), and its standard error by the delta method (forward
    differences of h_end(β) − β₂, the gradient taken against cov(β), which holds the
    closure)."""
    spec, beta = fit.spec, fit.beta
    h0 = build_pieces(spec, beta)[1] - float(beta[2])
    grad = np.empty(len(beta))
    for j in range(len(beta)):
        step = 1e-7 * (abs(beta[j]) + 1e-3)
        b = beta.copy()
        b[j] += step
        grad[j] = (build_pieces(spec, b)[1] - float(b[2]) - h0) / step
    var = float(grad @ fit.cov @ grad)
    return _wrap(-h0), float(np.sqrt(max(var, 0.0)))


def _canonical(spec: ChainSpec, beta: np.ndarray) -> np.ndarray:
    """beta with lengths and semi-axes positive and corner turns in (−π, π] (the
    fit runs unconstrained on |L|, |a|, |b|)."""
    out = beta.copy()
    i = 3
    for k, kind in enumerate(spec.kinds):
        if k > 0 and spec.corners[k - 1]:
            out[i] = _wrap(out[i])
            i += 1
        if kind == "line":
            out[i] = abs(out[i])
        elif kind == "arc":
            out[i + 1] = abs(out[i + 1])
        else:
            out[i:i + 2] = np.abs(out[i:i + 2])
        i += SIZE[kind]
    return out


def _snap_end(piece: Piece, target: np.ndarray, alone: bool = False) -> Piece:
    """The last piece of a closed chain ending exactly at ``target`` (the first start;
    the weighted closure leaves ≈ 1e-4 σ̂, which a CAD reader's closed test, or the
    1e-6 of the export round trips, may see): a line's end moved there; an arc
    redrawn from its start with its start tangent through the target (its curvature
    changes by that much); a one-piece loop (``alone``) swept exactly a full turn; an
    elliptical arc among others kept as it is."""
    if isinstance(piece, Line):
        return Line(piece.start, target, piece.stderr)
    if alone and isinstance(piece, Arc | EllipseArc):
        return replace(piece, sweep=float(np.copysign(2.0 * np.pi, piece.sweep)))
    if isinstance(piece, Arc):
        p = piece.start
        t = piece.tangent(np.array([0.0]))[0]
        left = np.array([-t[1], t[0]])
        d = np.asarray(target, dtype=np.float64) - p
        kappa = 2.0 * float(left @ d) / max(float(d @ d), 1e-300)
        if abs(kappa) * piece.length < _FLAT:
            return piece
        c = p + left / kappa
        a0 = float(np.arctan2(p[1] - c[1], p[0] - c[0]))
        a1 = float(np.arctan2(d[1] + p[1] - c[1], d[0] + p[0] - c[0]))
        sign = 1.0 if kappa > 0 else -1.0
        return Arc(c, 1.0 / abs(kappa), a0, sign * ((sign * (a1 - a0)) % (2.0 * np.pi)),
                   piece.stderr)
    return piece


def initial_beta(spec: ChainSpec, pieces: Sequence[Piece]) -> np.ndarray:
    """Chain parameters that draw approximately the given independently fitted, oriented
    ``pieces`` (their kinds must match ``spec``): start and heading of the first piece,
    each piece's own length, curvature or ellipse shape, and the heading jump at each
    corner."""
    if [p.kind for p in pieces] != list(spec.kinds):
        raise ValueError("the pieces do not match the chain's kinds")
    first = pieces[0]
    t0 = first.tangent(np.array([0.0]))[0]
    beta = [float(first.start[0]), float(first.start[1]), float(np.arctan2(t0[1], t0[0]))]
    for k, pc in enumerate(pieces):
        if k > 0 and spec.corners[k - 1]:
            prev = pieces[k - 1].tangent(np.array([1.0]))[0]
            nxt = pc.tangent(np.array([0.0]))[0]
            beta.append(_wrap(np.arctan2(nxt[1], nxt[0]) - np.arctan2(prev[1], prev[0])))
        if isinstance(pc, Line):
            beta.append(pc.length)
        elif isinstance(pc, Arc):
            beta += [np.sign(pc.sweep or 1.0) / pc.radius, pc.length]
        else:
            beta += [pc.a, pc.b, pc.start_param, pc.sweep]
    return np.array(beta, dtype=np.float64)


def derived_params(piece: Piece) -> dict[str, np.ndarray]:
    """The reported parameters of a piece (what its standard errors are given for)."""
    out: dict[str, np.ndarray] = {"start": piece.start, "end": piece.end}
    if isinstance(piece, Arc):
        out.update(centre=piece.centre, radius=np.array([piece.radius]),
                   start_angle=np.array([np.degrees(piece.start_angle)]),
                   sweep=np.array([np.degrees(piece.sweep)]))
    elif isinstance(piece, EllipseArc):
        out.update(centre=piece.centre, axes=np.array([piece.a, piece.b]),
                   rotation=np.array([np.degrees(piece.rotation)]))
    return out


_ANGLES = ("start_angle", "sweep", "rotation")  # degrees: differences wrap at ±180°


def _flatten(spec: ChainSpec, beta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    parts = [derived_params(p) for p in build_pieces(spec, beta)[0]]
    vals = np.concatenate([np.concatenate(list(d.values())) for d in parts])
    angle = np.concatenate([np.full(len(v), k in _ANGLES) for d in parts
                            for k, v in d.items()])
    return vals, angle


def piece_stderr(fit: ChainFit) -> list[dict[str, list[float] | float]]:
    """Standard errors of each piece's :func:`derived_params` by the delta method
    (forward differences of the parameters as functions of beta)."""
    spec, beta = fit.spec, fit.beta
    flat0, angle = _flatten(spec, beta)
    scale = np.maximum(np.abs(beta), 1e-3 * (np.abs(beta[:2]).max() + 1.0))
    jac = np.empty((len(flat0), len(beta)))
    for j in range(len(beta)):
        step = 1e-7 * scale[j]
        b = beta.copy()
        b[j] += step
        diff = _flatten(spec, b)[0] - flat0
        diff[angle] = (diff[angle] + 180.0) % 360.0 - 180.0
        jac[:, j] = diff / step
    se = np.sqrt(np.clip(np.einsum("ij,jk,ik->i", jac, fit.cov, jac), 0.0, None))
    out, at = [], 0
    for d in (derived_params(p) for p in fit.pieces):
        entry: dict[str, list[float] | float] = {}
        for key, val in d.items():
            vals = se[at:at + len(val)]
            at += len(val)
            entry[key] = float(vals[0]) if len(val) == 1 else vals.tolist()
        out.append(entry)
    return out
