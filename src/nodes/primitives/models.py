"""One primitive fitted to one stretch of ordered points: line, circular arc, elliptical arc.

Each fit is robust first and geometric last: a RANSAC start (scikit-image's
``LineModelND``, ``CircleModel``, ``EllipseModel`` with :func:`skimage.measure.ransac`,
inlier threshold 3σ̂), then an orthogonal-distance least-squares refinement on the
inliers (total least squares for the line, which is exact; SciPy's ``least_squares``
(Levenberg–Marquardt, :mod:`~curveflow.nodes.primitives.lm`) on the point-to-curve
distances for circles and ellipses, not the algebraic residual
the starts minimise). The points' order fixes where the piece starts and ends and its
direction of travel.

Standard errors: cov(β) = s²(JᵀJ)⁻¹ with J the Jacobian of the distances at the
solution and s² = RSS/(n − p), the usual least-squares estimate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.geometry import fit_line as principal_line
from curveflow.nodes.primitives.lm import levenberg_marquardt
from curveflow.nodes.primitives.pieces import Arc, EllipseArc, Line, Piece, ellipse_foot

__all__ = ["PieceFit", "angular_range", "fit_arc", "fit_ellipse", "fit_line", "fit_piece"]

_RANSAC_TRIALS = 50
PARAMS = {"line": 2, "arc": 3, "ellipse": 5}  # shape parameters of each kind


@dataclass(frozen=True)
class PieceFit:
    """piece: the fitted primitive (oriented along the points); rss: Σ d² over the
    inliers; inliers: (n,) bool; cov: covariance of the shape parameters (line: angle,
    offset; arc: cx, cy, r; ellipse: cx, cy, a, b, rotation)."""

    piece: Piece
    rss: float
    inliers: np.ndarray
    cov: np.ndarray

    @property
    def n(self) -> int:
        return int(self.inliers.sum())


def _ransac(pts: np.ndarray, model_class, min_samples: int, sigma: float, seed: int):
    """RANSAC inliers of ``model_class`` (all points when RANSAC finds no model)."""
    from skimage.measure import ransac

    if len(pts) <= min_samples + 2 or sigma <= 0:
        return np.ones(len(pts), dtype=bool)
    try:
        model, inl = ransac(pts, model_class, min_samples=min_samples,
                            residual_threshold=3.0 * sigma, max_trials=_RANSAC_TRIALS,
                            stop_probability=0.999, rng=seed)
    except (ValueError, np.linalg.LinAlgError):
        return np.ones(len(pts), dtype=bool)
    if model is None or inl is None or inl.sum() < min_samples + 2:
        return np.ones(len(pts), dtype=bool)
    return np.asarray(inl, dtype=bool)


def _cov(jac: np.ndarray, rss: float, n: int) -> np.ndarray:
    p = jac.shape[1]
    s2 = rss / max(n - p, 1)
    return s2 * np.linalg.pinv(jac.T @ jac)


def _refine(dist, beta: np.ndarray, pts: np.ndarray, inl: np.ndarray, sigma: float,
            jac, max_nfev: int | None = None):
    """Geometric least squares of signed distances ``dist(beta, q)`` on the inliers,
    which are then re-selected from the refined model (|d| ≤ 4σ̂) and refitted once
    (the RANSAC model is fitted to a few points and misses good ones at its edges);
    ``max_nfev``: at most this many evaluations per fit (None: SciPy's default)."""
    for _ in range(2):
        q = pts[inl]
        sol = levenberg_marquardt(dist, beta, jac, args=(q,), max_nfev=max_nfev)
        beta = sol.x
        if sigma <= 0:
            break
        again = np.abs(dist(beta, pts)) <= 4.0 * sigma
        if again.sum() < len(beta) + 2 or np.array_equal(again, inl):
            break
        inl = again
    return sol, inl


def _line_distances(b: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Signed distances to the line {x : n(φ)·x = δ}, n = (−sin φ, cos φ); b = (φ, δ)."""
    return -np.sin(b[0]) * q[:, 0] + np.cos(b[0]) * q[:, 1] - b[1]


def _line_jac(b: np.ndarray, q: np.ndarray) -> np.ndarray:
    return np.column_stack([-np.cos(b[0]) * q[:, 0] - np.sin(b[0]) * q[:, 1],
                            -np.ones(len(q))])


def fit_line(pts: np.ndarray, sigma: float = 0.0, seed: int = 0) -> PieceFit:
    """Total-least-squares line through ordered points (n ≥ 2), robust start by RANSAC
    when ``sigma`` > 0; the segment runs between the feet of the first and last inlier.
    Shape parameters: direction angle φ and offset δ of n(φ)·x = δ."""
    from skimage.measure import LineModelND

    inl = _ransac(pts, LineModelND, 2, sigma, seed)
    mu, d = principal_line(pts[inl])
    phi = float(np.arctan2(d[1], d[0]))
    beta = np.array([phi, -np.sin(phi) * mu[0] + np.cos(phi) * mu[1]])
    # the SVD start is the exact total-least-squares line: one LM step confirms it
    sol, inl = _refine(_line_distances, beta, pts, inl, sigma, jac=_line_jac)
    q = pts[inl]
    phi, delta = sol.x
    d = np.array([np.cos(phi), np.sin(phi)])
    if (q[-1] - q[0]) @ d < 0:
        d = -d
    foot = delta * np.array([-np.sin(phi), np.cos(phi)])
    t = (q - foot) @ d
    rss = float(sol.fun @ sol.fun)
    return PieceFit(Line(foot + t[0] * d, foot + t[-1] * d), rss, inl,
                    _cov(sol.jac, rss, len(q)))


def angular_range(ang: np.ndarray, blocks: int = 32) -> tuple[float, float]:
    """Start angle and signed sweep of ordered angles (radians) round a centre.

    Raw angles are unwrapped through the means of ``blocks`` consecutive blocks of b
    points (as unit vectors), not point by point: near a centre closer than the noise
    the point-to-point steps jump by ±π at random and a plain unwrap counts spurious
    turns. A block mean sits at its block's middle, so each end is extrapolated from a
    line through the four block means next to it (angle against point index)."""
    ang = np.asarray(ang, dtype=np.float64)
    n = len(ang)
    b = max(1, n // blocks)
    starts = np.arange(0, n, b)
    cs = np.add.reduceat(np.column_stack([np.cos(ang), np.sin(ang)]), starts, axis=0)
    mean = np.unwrap(np.arctan2(cs[:, 1], cs[:, 0]))
    if len(mean) < 2:
        return float(ang[0]), float(ang[-1] - ang[0])
    mid = starts + 0.5 * (np.diff(np.append(starts, n)) - 1)  # index of each block mean
    k = min(4, len(mean))
    first = np.polyval(np.polyfit(mid[:k], mean[:k], 1), 0.0)
    last = np.polyval(np.polyfit(mid[-k:], mean[-k:], 1), n - 1.0)
    return float(first), float(last - first)


def _circle_distances(b: np.ndarray, q: np.ndarray) -> np.ndarray:
    return np.hypot(q[:, 0] - b[0], q[:, 1] - b[1]) - b[2]


def _circle_jac(b: np.ndarray, q: np.ndarray) -> np.ndarray:
    dx, dy = q[:, 0] - b[0], q[:, 1] - b[1]
    rho = np.maximum(np.hypot(dx, dy), 1e-300)
    return np.column_stack([-dx / rho, -dy / rho, -np.ones(len(q))])


def fit_arc(pts: np.ndarray, sigma: float = 0.0, seed: int = 0) -> PieceFit:
    """Circular arc through ordered points (n ≥ 3): RANSAC start, then geometric least
    squares on dᵢ = ‖pᵢ − c‖ − r; the arc runs from the first to the last inlier's angle
    (unwrapped along the order, so sweeps beyond 180° are kept)."""
    from skimage.measure import CircleModel

    inl = _ransac(pts, CircleModel, 3, sigma, seed)
    q = pts[inl]
    start = CircleModel.from_estimate(q)
    if start:
        beta = np.array([*start.center, start.radius], dtype=np.float64)
    else:  # collinear: a huge circle on the chord's normal
        mu, big = q.mean(axis=0), 1e6 * float(np.ptp(q, axis=0).max())
        beta = np.array([mu[0], mu[1] + big, big])
    sol, inl = _refine(_circle_distances, beta, pts, inl, sigma, jac=_circle_jac)
    q = pts[inl]
    c, r = sol.x[:2], abs(float(sol.x[2]))
    a0, sweep = angular_range(np.arctan2(q[:, 1] - c[1], q[:, 0] - c[0]))
    rss = float(sol.fun @ sol.fun)
    return PieceFit(Arc(c, r, a0, sweep), rss, inl, _cov(sol.jac, rss, len(q)))


def _ellipse_local(b: np.ndarray, q: np.ndarray) -> np.ndarray:
    c, s = np.cos(b[4]), np.sin(b[4])
    dx, dy = q[:, 0] - b[0], q[:, 1] - b[1]
    return np.column_stack([dx * c + dy * s, -dx * s + dy * c])


def _ellipse_distances(b: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Signed orthogonal distances (< 0 inside) to the ellipse b = (cx, cy, a, b, θ)."""
    loc = _ellipse_local(b, q)
    a, bb = abs(b[2]), abs(b[3])
    _, d = ellipse_foot(loc, a, bb)
    inside = (loc[:, 0] / a) ** 2 + (loc[:, 1] / bb) ** 2 < 1.0
    return np.where(inside, -d, d)


def _ellipse_jac(b: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Jacobian of :func:`_ellipse_distances` by the envelope theorem: with x(t*) the
    foot point and n̂ the outward unit normal there, ∂d/∂β = −n̂·∂x(t*)/∂β."""
    a, bb, th = abs(b[2]), abs(b[3]), b[4]
    t, _ = ellipse_foot(_ellipse_local(b, q), a, bb)
    c, s = np.cos(th), np.sin(th)
    ct, st = np.cos(t), np.sin(t)
    g = np.column_stack([ct / a, st / bb])  # outward normal in the ellipse frame
    g /= np.linalg.norm(g, axis=1, keepdims=True)
    n = np.column_stack([c * g[:, 0] - s * g[:, 1], s * g[:, 0] + c * g[:, 1]])
    loc = np.column_stack([a * ct, bb * st])
    rel = np.column_stack([c * loc[:, 0] - s * loc[:, 1], s * loc[:, 0] + c * loc[:, 1]])
    d_a = np.column_stack([c * ct, s * ct]) * np.sign(b[2] or 1.0)
    d_b = np.column_stack([-s * st, c * st]) * np.sign(b[3] or 1.0)
    d_th = np.column_stack([-rel[:, 1], rel[:, 0]])
    return -np.column_stack([n[:, 0], n[:, 1], (n * d_a).sum(1), (n * d_b).sum(1),
                             (n * d_th).sum(1)])


def _fast_ellipse_model():
    """scikit-image's EllipseModel whose residuals are the Sampson distances
    |F| / ‖∇F‖ of the conic F = (u/a)² + (v/b)² − 1 (first-order orthogonal distances,
    vectorised; scikit-image solves one scalar optimisation per point, ≈ 1000× slower
    inside RANSAC). The refinement uses exact distances."""
    from skimage.measure import EllipseModel

    class FastEllipseModel(EllipseModel):
        def residuals(self, data: np.ndarray) -> np.ndarray:
            a, b = self.axis_lengths
            beta = np.array([*self.center, a, b, self.theta], dtype=np.float64)
            loc = _ellipse_local(beta, np.asarray(data, dtype=np.float64))
            f = (loc[:, 0] / a) ** 2 + (loc[:, 1] / b) ** 2 - 1.0
            grad = 2.0 * np.hypot(loc[:, 0] / a**2, loc[:, 1] / b**2)
            return np.abs(f) / np.maximum(grad, 1e-300)

    return FastEllipseModel


def fit_ellipse(pts: np.ndarray, sigma: float = 0.0, seed: int = 0,
                max_nfev: int | None = None) -> PieceFit:
    """Elliptical arc through ordered points (n ≥ 5): RANSAC start (Halir–Flusser
    direct fit), then geometric least squares on the signed orthogonal distances to the
    ellipse (Eberly's foot points, :func:`~curveflow.nodes.primitives.pieces.ellipse_foot`).
    Raises ValueError when no ellipse fits (e.g. collinear points).

    ``max_nfev`` caps the evaluations of each refinement: on a short or nearly circular
    run the ellipse is ill-determined and Levenberg–Marquardt crawls along a valley
    (measured: 500 evaluations, 9 s on 1,000 points, where a well-posed fit converges in
    10–40); a model search that only screens a candidate passes a cap."""
    model = _fast_ellipse_model()
    inl = _ransac(pts, model, 5, sigma, seed)
    start = model.from_estimate(pts[inl])
    if not start:
        raise ValueError("no ellipse fits these points")
    (a, b), th = start.axis_lengths, start.theta
    beta = np.array([*start.center, a, b, th], dtype=np.float64)
    sol, inl = _refine(_ellipse_distances, beta, pts, inl, sigma, jac=_ellipse_jac,
                       max_nfev=max_nfev)
    q = pts[inl]
    cx, cy, a, b, th = sol.x
    a, b = abs(a), abs(b)
    t0, sweep = angular_range(ellipse_foot(_ellipse_local(sol.x, q), a, b)[0])
    rss = float(sol.fun @ sol.fun)
    return PieceFit(EllipseArc([cx, cy], a, b, th, t0, sweep), rss, inl,
                    _cov(sol.jac, rss, len(q)))


def fit_piece(kind: str, pts: np.ndarray, sigma: float = 0.0, seed: int = 0,
              max_nfev: int | None = None) -> PieceFit:
    """:func:`fit_line`, :func:`fit_arc` or :func:`fit_ellipse` by ``kind``
    (``max_nfev``: the ellipse's evaluation cap; lines and arcs converge at once)."""
    fits = {"line": fit_line, "arc": fit_arc, "ellipse": fit_ellipse}
    if kind not in fits:
        raise InputError(f"kind must be one of {', '.join(fits)} (got {kind!r})")
    x = np.asarray(pts, dtype=np.float64)
    if kind == "ellipse":
        return fit_ellipse(x, sigma, seed, max_nfev)
    return fits[kind](x, sigma, seed)
