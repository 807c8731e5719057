"""Smoothing B-spline fit of an ordered point sequence (open or periodic).

The paper's methods output discrete point sets; "additional data processing algorithms
are required to produce a continuous curve" (§3.1). This is that step: a penalised
least-squares B-spline (P-spline, Eilers & Marx 1996) on a fixed knot vector, with the
smoothing weight chosen by generalised cross-validation (GCV, Craven & Wahba 1979), or
by Mallows' C_p / UBRE when the noise level is given, or plain least squares.

Why not ``scipy.interpolate.make_splprep`` / ``splprep``: FITPACK's knot search needs
≈ 30 s for 100 000 points, repeated points break ``splprep``, and in scipy 1.17
``make_splprep(s=0, bc_type='periodic')`` silently returns a non-periodic spline. Here
one sparse design matrix (:meth:`scipy.interpolate.BSpline.design_matrix`), one m × m
banded normal matrix and ≈ 30 banded Cholesky factorisations of it (one per trial λ) fit
100 000 points in a fraction of a second.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.interpolate import BSpline, CubicHermiteSpline
from scipy.linalg import LinAlgError, cho_solve_banded, cholesky_banded
from scipy.sparse import csr_matrix, diags

from curveflow.nodes.geometry import (
    arc_length,
    as_coords,
    corner_pieces,
    project_to_polyline,
    quadratic_scatter,
    remove_consecutive_duplicates,
    scatter_sigma,
)
from curveflow.nodes.types import Curve

__all__ = ["estimate_noise", "fit_bspline", "fit_skeleton", "sample_curve"]

MAX_DEFAULT_CONTROL = 300  # default cap on control points (the penalty sets smoothness)
MAX_CONTROL = 2000  # cap for 'auto' (each GCV trial costs O(m² p))
_LOG_LAMBDA = np.arange(-9.0, 9.5, 1.0)  # coarse grid of log10(λ) (λ relative, see _Normal)
_PENALTY_ORDER = 2  # difference order of the penalty (3 measured no better)
PILOT_POINTS = 20_000  # parameters are found on a subsample of at most this size
_NEWTON_STEPS = 3  # safeguarded Newton steps per foot-point projection


def estimate_noise(xyz: np.ndarray, window: int = 20) -> float:
    """σ of the scatter perpendicular to an ordered curve, per normal direction.

    Parameters
    ----------
    xyz : (n, d) float64 ordered points, n ≥ 8.
    window : points per local fit.

    Returns
    -------
    float σ (units of ``xyz``), comparable to the ``noise`` of ``synth_cloud``.

    Notes
    -----
    Consecutive blocks of ``window`` points get a local frame (PCA) and a quadratic
    y(x) fit of each normal coordinate; σ² = median(block RSS) / median(χ²_k),
    k = (window − 3)(d − 1), robust to outliers and corners. A block's principal axis
    must run along the sequence (|corr(index, principal coordinate)| ≥ 0.9 in the
    median block) for its frame to be meaningful; on dense clouds a block of
    consecutive points is a blob across the noise band, so blocks are taken from every
    s-th point with the smallest stride s = 1, 2, 4, … that passes.
    """
    return _noise_and_stride(xyz, window)[0]


def _noise_and_stride(xyz: np.ndarray, window: int = 20) -> tuple[float, int]:
    """σ (see :func:`estimate_noise`) and the stride at which ordered blocks cohere."""
    pts = as_coords(xyz, "points for noise estimation", 8)
    n, d = pts.shape
    w = int(min(window, n // 2))
    best = None
    stride = 1
    while n // (w * stride) >= 1:
        nb = min(n // (w * stride), 512)  # at most 512 evenly spread blocks per stride
        start = np.linspace(0, n - w * stride, nb).astype(np.int64)
        rss, x = quadratic_scatter(pts[start[:, None] + stride * np.arange(w)])
        sigma = scatter_sigma(rss, w, d)
        # the block's principal axis must follow the sequence, not cross the band
        idx = np.arange(w) - 0.5 * (w - 1)
        corr = np.abs(x @ idx) / (np.linalg.norm(x, axis=1) * np.linalg.norm(idx) + 1e-300)
        best = sigma
        if np.median(corr) >= 0.9 or nb < 4:
            break
        stride *= 2
    return float(best if best is not None else 0.0), stride


# --- parameters and knots -------------------------------------------------------------


def _initial_parameters(x: np.ndarray, closed: bool, block: int) -> tuple[np.ndarray, float]:
    """Arc-length parameters of the points' foot points on a coarse guide polyline.

    The guide is the polyline of the means of ``block`` consecutive points: on a dense
    noisy sequence the raw chords zig-zag across the noise band (their sum grows with
    σ, not with the curve), while block means are ≈ σ/√block off the curve and
    ≈ block·spacing apart. Open ends: the end segments are extended as rays, so points
    beyond the first / last block mean get parameters outside the guide, and the
    extreme data projections fix the curve's ends (no end shrinkage).

    Returns (u, length): open u ∈ [0, length], closed u ∈ [0, length) (the period).
    """
    n = len(x)
    block = int(min(max(block, 1), max(1, n // 8)))
    if block > 1:
        starts = np.linspace(0, n, n // block + 1).astype(np.int64)[:-1]
        counts = np.diff(np.append(starts, n))
        guide = np.add.reduceat(x, starts, axis=0) / counts[:, None]
        guide = guide[remove_consecutive_duplicates(guide, closed)]
        if not closed:
            guide = _trim_folds(guide)
    else:
        guide = x
    if len(guide) < 2 or arc_length(guide, closed)[-1] <= 0:
        raise ValueError("the points to fit span zero length (all points coincide)")
    s, _ = project_to_polyline(x, guide, closed=closed, extend=not closed, k=2)
    if closed:
        return s, float(arc_length(guide, True)[-1])
    s = s - s.min()
    if s.max() <= 0:
        raise ValueError("the points to fit span zero length (all points coincide)")
    return s, float(s.max())


def _trim_folds(guide: np.ndarray) -> np.ndarray:
    """Drop end vertices of an open guide polyline where it folds back (turns by more
    than 60°): a sequence ordered from a noisy band is often shuffled near its ends,
    and a folded last segment would send the end ray back into the curve."""
    lo, hi = 0, len(guide)

    def cos(a: int, b: int, c: int) -> float:
        u, v = guide[b] - guide[a], guide[c] - guide[b]
        return float(u @ v) / max(float(np.linalg.norm(u) * np.linalg.norm(v)), 1e-300)

    while hi - lo > 3 and cos(hi - 3, hi - 2, hi - 1) < 0.5:
        hi -= 1
    while hi - lo > 3 and cos(lo, lo + 1, lo + 2) < 0.5:
        lo += 1
    return guide[lo:hi]


def _extend_ends(spl: BSpline, x: np.ndarray, u: np.ndarray, s: np.ndarray,
                 length: float, u_end: float) -> tuple[np.ndarray, float]:
    """Open curve: extend the arc-length parameters s past an end of ``spl`` where
    points lie beyond it (their foot point is the end, u = 0 or u_end).

    The shortfall is estimated from how many points lie beyond, k, and the point
    density next to the end, ρ (points per length over the last 5 % of the curve):
    Δ = k / ρ; those points move up to Δ past the end along the end tangent. (The
    farthest point alone would be a noisy estimate: the end would then rest on a
    single point.) Returns (s shifted to start at 0, new length)."""
    s = s.copy()
    window = 0.05 * length
    for at, sign, base in ((0.0, -1.0, 0.0), (u_end, 1.0, length)):
        hit = u == at
        near = np.abs(s - base) <= window
        if not hit.any() or near.sum() <= hit.sum():
            continue
        delta = hit.sum() * window / (near.sum() - hit.sum())
        tan = spl(np.array([at]), 1)[0]
        tan = tan / max(float(np.linalg.norm(tan)), 1e-300)
        beyond = np.clip(sign * ((x[hit] - spl(np.array([at]))[0]) @ tan), 0.0, delta)
        s[hit] = base + sign * beyond
    s -= s.min()
    return s, float(s.max())


def _uniform_knots(m: int, p: int, length: float, closed: bool) -> np.ndarray:
    """Uniform knots on [0, length]: clamped (open) or periodic with period length."""
    if closed:
        return np.arange(-p, m + p + 1, dtype=np.float64) * (length / m)
    inner = np.linspace(0.0, length, m - p + 1)
    return np.concatenate([np.zeros(p), inner, np.full(p, length)])


def _quantile_knots(u: np.ndarray, m: int, p: int, length: float) -> np.ndarray:
    """Clamped knots halfway between uniform and the parameter quantiles: each span
    holds at least about half its share of the points (least squares needs data under
    every control point), while the random gaps of the quantiles, whose wide spans
    would dominate the error of a noise-free fit, are halved."""
    spans = m - p
    levels = np.linspace(0.0, 1.0, spans + 1)
    inner = 0.5 * (np.quantile(u, levels) + levels * length)
    inner[0], inner[-1] = 0.0, length  # exactly, so every parameter is inside the domain
    return np.concatenate([np.zeros(p), inner, np.full(p, length)])


def _design(u: np.ndarray, t: np.ndarray, p: int, m: int, closed: bool) -> csr_matrix:
    """(n, m) sparse B-spline collocation matrix; periodic columns folded mod m (the
    p + 1 columns of a row stay distinct since m ≥ p + 1)."""
    b = BSpline.design_matrix(u, t, p)
    if closed:
        return csr_matrix((b.data, b.indices % m, b.indptr), shape=(len(u), m))
    return csr_matrix(b)


def _penalty(m: int, closed: bool, order: int | None = None) -> np.ndarray:
    """(m, m) DᵀD of the ``order``-th differences of the control points (cyclic when
    closed)."""
    order = _PENALTY_ORDER if order is None else order
    coef = np.diff(np.eye(order + 1), n=order, axis=0)[0]  # e.g. [1, -2, 1], [-1, 3, -3, 1]
    if closed:
        dmat = diags(list(coef), list(range(order + 1)), shape=(m, m + order)).toarray()
        dmat[:, :order] += dmat[:, m:]
        dmat = dmat[:, :m]
    else:
        dmat = diags(list(coef), list(range(order + 1)), shape=(m - order, m)).toarray()
    return dmat.T @ dmat


def _wrap(c: np.ndarray, p: int, closed: bool) -> np.ndarray:
    """Control points in scipy's convention (periodic: the first p repeated at the end)."""
    return np.vstack([c, c[:p]]) if closed else c


def _spline(t: np.ndarray, c: np.ndarray, p: int, closed: bool) -> BSpline:
    return BSpline(t, _wrap(c, p, closed), p, extrapolate="periodic" if closed else True)


# --- the penalised least-squares system ------------------------------------------------


def _fold_order(m: int, closed: bool) -> np.ndarray:
    """Order of the unknowns that makes the normal matrix banded: identity when open;
    closed, 0, m−1, 1, m−2, … (a cyclic band of width w becomes a band of ≈ 2w)."""
    if not closed:
        return np.arange(m)
    order = np.empty(m, dtype=np.int64)
    order[0::2] = np.arange((m + 1) // 2)
    order[1::2] = np.arange(m - 1, (m + 1) // 2 - 1, -1)
    return order


def _to_banded(mat: csr_matrix, pos: np.ndarray, width: int) -> np.ndarray:
    """Upper banded storage (``scipy.linalg.solveh_banded``) of the symmetric ``mat``
    with its unknowns moved to positions ``pos``."""
    coo = mat.tocoo()
    i, j = pos[coo.row], pos[coo.col]
    keep = i <= j
    ab = np.zeros((width + 1, mat.shape[0]))
    np.add.at(ab, (width + i[keep] - j[keep], j[keep]), coo.data[keep])
    return ab


@dataclass
class _Normal:
    """Normal equations (BᵀB + λ s DᵀD) c = Bᵀx of one parametrisation, in banded form.

    s = tr(BᵀB) / tr(DᵀD) makes λ dimensionless (λ = 1: the penalty weighs as much as
    the data per control point). Periodic systems are cyclically banded; reordering the
    unknowns (:func:`_fold_order`) makes them banded too, so every solve is a banded
    Cholesky (LAPACK pbtrf/pbtrs): O(m w²), single-threaded (dense multi-threaded
    LAPACK on this shared 2-core machine ran 10–50× below its single-thread speed).
    """

    ab_a: np.ndarray  # (w+1, m) BᵀB, banded, reordered
    ab_p: np.ndarray  # (w+1, m) s·DᵀD, banded, reordered
    a_dense: np.ndarray  # (m, m) BᵀB reordered (right-hand side of the edf trace)
    r: np.ndarray  # (m, d) Bᵀx reordered
    xx: float  # Σ|x|²
    order: np.ndarray  # reordered unknown k is control point order[k]
    n: int

    @classmethod
    def build(cls, b: csr_matrix, x: np.ndarray, pen: np.ndarray, closed: bool) -> _Normal:
        m = b.shape[1]
        a = csr_matrix(b.T @ b)
        p = csr_matrix(pen * (a.diagonal().sum() / max(np.trace(pen), 1e-300)))
        order = _fold_order(m, closed)
        pos = np.argsort(order)
        both = (abs(a) + abs(p)).tocoo()
        width = int(np.abs(pos[both.row] - pos[both.col]).max()) if both.nnz else 0
        a_dense = a.toarray()[np.ix_(order, order)]
        return cls(_to_banded(a, pos, width), _to_banded(p, pos, width), a_dense,
                   np.asarray(b.T @ x)[order], float((x * x).sum()), order, len(x))

    def _factor(self, lam: float) -> np.ndarray:
        try:
            return cholesky_banded(self.ab_a + lam * self.ab_p if lam > 0 else self.ab_a)
        except LinAlgError:
            raise ValueError(
                "least-squares fit is singular: some control points have no points "
                "under them; use fewer control points or smoothing='auto'") from None

    def solve(self, lam: float) -> np.ndarray:
        """(m, d) coefficients (control points) for λ (0: plain least squares)."""
        c = cho_solve_banded((self._factor(lam), False), self.r)
        out = np.empty_like(c)
        out[self.order] = c
        return out

    def _score(self, log_lam: float, sigma: float | None, d: int) -> float:
        cb = (self._factor(10.0**log_lam), False)
        c = cho_solve_banded(cb, self.r)
        edf = float(np.trace(cho_solve_banded(cb, self.a_dense)))  # tr((A + λP)⁻¹ A)
        rss = max(self.xx - 2.0 * float((c * self.r).sum())
                  + float((c * (self.a_dense @ c)).sum()), 0.0)
        if sigma is None:
            return rss / max(self.n - edf, 1e-3) ** 2
        return rss + 2.0 * max(d - 1, 1) * sigma**2 * edf

    def select(self, sigma: float | None, d: int) -> float:
        """λ minimising GCV = n·RSS/(n − edf)², or C_p = RSS + 2 (d−1) σ² edf when σ is
        known; edf = tr((A + λP)⁻¹A) exactly. Grid over log10 λ ∈ [−9, 9] in steps of
        1, then golden-section search to 0.02 around the best grid value."""
        grid = _LOG_LAMBDA
        scores = [self._score(q, sigma, d) for q in grid]
        k = int(np.argmin(scores))
        lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
        g = (np.sqrt(5.0) - 1.0) / 2.0
        x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
        f1, f2 = self._score(x1, sigma, d), self._score(x2, sigma, d)
        while hi - lo > 0.02:
            if f1 <= f2:
                hi, x2, f2 = x2, x1, f1
                x1 = hi - g * (hi - lo)
                f1 = self._score(x1, sigma, d)
            else:
                lo, x1, f1 = x1, x2, f2
                x2 = lo + g * (hi - lo)
                f2 = self._score(x2, sigma, d)
        best = min((f1, x1), (f2, x2), (scores[k], grid[k]))
        return float(10.0 ** best[1])


def _foot_parameters(spl: BSpline, x: np.ndarray, u: np.ndarray, length: float,
                     closed: bool, span: float, steps: int = _NEWTON_STEPS) -> np.ndarray:
    """Parameters of the points' foot points on ``spl``, by safeguarded Newton steps on
    g(u) = (C(u) − x)·C'(u) = 0 from ``u``: each step is capped at one knot span and
    kept only where it brings the point closer to the curve (so it never diverges).
    Open curves: parameters stay in [0, length]; closed: taken mod length."""
    d1 = spl.derivative(1)
    d2 = spl.derivative(2) if spl.k >= 2 else None
    res = spl(u) - x
    dist2 = (res * res).sum(axis=1)
    for _ in range(steps):
        t1 = d1(u)
        g = (res * t1).sum(axis=1)
        h = (t1 * t1).sum(axis=1) + ((res * d2(u)).sum(axis=1) if d2 is not None else 0.0)
        h = np.where(h > 1e-300, h, (t1 * t1).sum(axis=1) + 1e-300)  # Gauss–Newton fallback
        new = u - np.clip(g / h, -span, span)
        new = np.mod(new, length) if closed else np.clip(new, 0.0, length)
        res_new = spl(new) - x
        d_new = (res_new * res_new).sum(axis=1)
        better = d_new < dist2
        u = np.where(better, new, u)
        res = np.where(better[:, None], res_new, res)
        dist2 = np.where(better, d_new, dist2)
    return u


# --- the fit ------------------------------------------------------------------------


@dataclass
class _Fit:
    t: np.ndarray  # knots
    c: np.ndarray  # (m, d) distinct control points (centred)
    u: np.ndarray  # (n,) foot-point parameters of the points on the fitted curve
    dev: np.ndarray  # (n,) |x − C(u)| (≥ the point-to-curve distance)


def _fit_at(x: np.ndarray, u0: np.ndarray, length: float, m: int, p: int, closed: bool,
            smoothing: str, sigma: float | None, project: bool = True) -> _Fit:
    """Fit m control points to the points x at parameters u0; with ``project`` also
    the points' foot points on the fit and their deviations (else u0 and NaN)."""
    if smoothing == "lsq" and not closed:
        t = _quantile_knots(u0, m, p, length)
    else:
        t = _uniform_knots(m, p, length, closed)
    system = _Normal.build(_design(u0, t, p, m, closed), x, _penalty(m, closed), closed)
    c = system.solve(0.0 if smoothing == "lsq" else system.select(sigma, x.shape[1]))
    if not project:
        return _Fit(t, c, u0, np.full(len(x), np.nan))
    spl = _spline(t, c, p, closed)
    span = length / (m - (0 if closed else p))
    u = _foot_parameters(spl, x, u0, length, closed, span)
    return _Fit(t, c, u, np.linalg.norm(spl(u) - x, axis=1))


def _arc_length_parameters(t: np.ndarray, c: np.ndarray, p: int, closed: bool,
                           u: np.ndarray) -> tuple[np.ndarray, float]:
    """Parameters u on the spline (t, c, p) mapped to arc length along it.

    s(u) = ∫|C'| by 5-point Gauss–Legendre on 16 sub-intervals per knot span (the
    integrand is smooth inside a span), interpolated by the cubic Hermite spline
    through (u_k, s_k, |C'(u_k)|): O(h⁴)-accurate and smooth, so the parameter map
    adds no kinks for the final fit to follow. Returns (s, length)."""
    d1 = _spline(t, c, p, closed).derivative(1)
    knots = np.unique(t[p:len(t) - p])
    sub = knots[:-1, None] + np.diff(knots)[:, None] * (np.arange(16) / 16.0)
    grid = np.append(sub.reshape(-1), knots[-1])
    xg, wg = np.polynomial.legendre.leggauss(5)
    half = 0.5 * np.diff(grid)
    q = (grid[:-1] + half)[:, None] + half[:, None] * xg
    speed = np.linalg.norm(d1(q.reshape(-1)), axis=1).reshape(q.shape)
    s = np.concatenate([[0.0], np.cumsum(half * (speed @ wg))])
    if s[-1] <= 0:
        raise ValueError("the points to fit span zero length (all points coincide)")
    smap = CubicHermiteSpline(grid, s, np.linalg.norm(d1(grid), axis=1))
    s_u = np.clip(smap(u), 0.0, s[-1])
    if closed:
        s_u = np.where(s_u >= s[-1], 0.0, s_u)
    return s_u, float(s[-1])


def _by_index(u_sub: np.ndarray, sub: np.ndarray, n: int, length: float,
              closed: bool) -> np.ndarray:
    """Parameters of all n points interpolated by sequence index from those of the
    points ``sub`` (closed: unwrapped across the seam first, then taken mod length)."""
    if len(sub) == n:
        return u_sub
    if closed:
        u = np.interp(np.arange(n), sub, np.unwrap(u_sub, period=length))
        return np.mod(u, length)
    return np.interp(np.arange(n), sub, u_sub)


def _default_control(n: int, length: float, sigma: float, need: int) -> int:
    """min(n/4, length/(4σ)), at least p + 1, at most MAX_DEFAULT_CONTROL."""
    by_noise = length / (4.0 * sigma) if sigma > 0 else np.inf
    return int(np.clip(round(min(n / 4.0, by_noise)), need, max(need, MAX_DEFAULT_CONTROL)))


def fit_bspline(
    xyz: np.ndarray, closed: bool = False, degree: int = 3, n_control: int | None = None,
    tolerance: float | None = None, noise: float | None = None, smoothing: str = "auto",
    correct: bool = True,
) -> Curve:
    """Smoothing (or least-squares) B-spline curve through an ordered point sequence.

    Parameters
    ----------
    xyz : (n, d) float64 points in curve order, d ∈ {2, 3} (units of the cloud, m).
        Consecutive duplicates (and, closed, a last point repeating the first) are
        dropped first.
    closed : fit a periodic curve (the sequence is a loop; the start need not repeat).
    degree : spline degree p, 1–5 (3 = cubic).
    n_control : number of control points m (closed: distinct ones), ≥ p + 1; plain
        least squares also needs m ≤ the number of distinct points. Default
        clip(min(n/4, L/(4σ)), p + 1, 300), L the sequence's length, σ the noise.
    tolerance : if given (> 0), the smallest m (doubling, then bisection, from p + 1
        up to ``n_control`` or the number of points, at most 2000 for "auto") whose
        fit keeps every point within ``tolerance`` of the curve (|x_i − C(u_i)| at the
        foot points, an upper bound of the distance). ValueError when the largest m
        misses it, or when two doublings in a row shrink the deviation by < 20 %
        (it is then the points' own scatter).
    noise : σ of the scatter perpendicular to the curve per normal direction (as in
        ``synth_cloud``). Given: sets the default m and λ by C_p. Default: estimated
        (:func:`estimate_noise`) for m; λ by GCV.
    smoothing : "auto" — P-spline (second-difference penalty) with λ by GCV (C_p when
        ``noise`` is given); "lsq" — plain least squares on m control points.
    correct : one parameter correction: fit a pilot curve (half the default m, "auto"),
        take the points' foot points on it as their parameters, then fit. Without it the
        guide-polyline parameters (step 1 below) are used directly (less accurate).

    Returns
    -------
    Curve of degree p on the domain [0, L] (parameter ≈ arc length); closed curves are
    periodic (first p control points repeated at the end, uniform periodic knots), so
    position and the first p − 1 derivatives match at the seam.

    Notes
    -----
    Minimises Σ_i |x_i − C(u_i)|² + λ s Σ_j |Δ² P_j|² (P-spline, Eilers & Marx 1996;
    cyclic differences when closed), a discrete ∫|C''|² on uniform knots in arc length.

    1. Parameters: foot points on a guide polyline of block means (block = 5 × the
       stride at which :func:`estimate_noise` finds coherent runs; open ends folding
       back by > 60° trimmed, end segments extended as rays). Chord lengths of the raw
       points would follow the noise, not the curve. Noise estimate, guide and pilot
       (step 2) use at most 20 000 evenly spread points of the sequence; the others
       start from their neighbours' parameters (by index).
    2. Correction (``correct``): the guide's corners leave parameter kinks that GCV
       reads as signal (it then under-smooths); a pilot fit on half as many control
       points is smooth, and the foot points on it (safeguarded Newton, never moving a
       point's foot farther away), mapped to arc length along the pilot, are kink-free.
       Open ends: points beyond a pilot end extend the domain by (their count / the
       point density at that end), so the ends do not shrink. One pass only: further
       project-and-refit passes lock the curve onto the noise (measured: d% drops
       1–3 points per pass on the synthetic clouds).
    3. Knots: uniform in u for "auto" and closed curves; for open "lsq" halfway
       between uniform and the parameter quantiles (every span holds data).
    4. λ: GCV (or C_p) with the exact edf = tr((BᵀB + λP)⁻¹BᵀB), minimised over
       log λ (grid, then golden section; ≈ 30 banded factorisations).

    The paper (§3.1) does not fix the curve model; the choices above are ours.
    Measured (σ = 0.02, n = 2000, ordered synthetic open / closed / ogee curves, 2D and
    3D): d% 90–94, fitted ends within 1.1σ of the true ends. Cost: O(n p) to assemble,
    O(m² p) per λ trial; 100 000 points ≈ 0.2 s.
    """
    pts = as_coords(xyz, "points to fit")
    p = int(degree)
    if not 1 <= p <= 5:
        raise ValueError(f"degree must be between 1 and 5 (got {degree})")
    if smoothing not in ("auto", "lsq"):
        raise ValueError(f"smoothing must be 'auto' or 'lsq' (got {smoothing!r})")
    if tolerance is not None and not tolerance > 0:
        raise ValueError(f"tolerance must be > 0 (got {tolerance})")
    if noise is not None and not noise >= 0:
        raise ValueError(f"noise must be ≥ 0 (got {noise})")
    pts = pts[remove_consecutive_duplicates(pts, closed)]
    n = len(pts)
    need = p + 1
    if n < need:
        raise ValueError(f"a degree-{p} fit needs at least {need} distinct points "
                         f"(got {n}); lower the degree or give more points")
    top = n if smoothing == "lsq" else MAX_CONTROL
    if n_control is not None and not need <= int(n_control) <= top:
        raise ValueError(f"n_control must be between {need} (degree + 1) and {top} "
                         f"{'(the number of distinct points) ' if smoothing == 'lsq' else ''}"
                         f"(got {n_control})")
    center = pts.mean(axis=0)
    x = pts - center
    # parameters (noise estimate, guide, pilot) from at most PILOT_POINTS of the points
    sub = np.unique(np.append(np.arange(0, n, -(-n // PILOT_POINTS)), n - 1))
    est_sigma, stride = _noise_and_stride(x[sub]) if len(sub) >= 8 else (0.0, 1)
    sigma = est_sigma if noise is None else float(noise)
    known = None if noise is None else sigma
    u, length = _initial_parameters(x[sub], closed, 5 * stride)
    m_default = _default_control(n, length, sigma, need)
    if correct:
        pilot = _fit_at(x[sub], u, length, max(need, m_default // 2), p, closed, "auto",
                        known)
        u = _by_index(pilot.u, sub, n, length, closed)
        if len(sub) < n:  # the other points' foot points on the pilot
            span = length / (len(pilot.c) - (0 if closed else p))
            u = _foot_parameters(_spline(pilot.t, pilot.c, p, closed), x, u, length, closed,
                                 span, steps=2)
        u_pilot, u_end = u, length
        u, length = _arc_length_parameters(pilot.t, pilot.c, p, closed, u_pilot)
        if not closed:  # points beyond the pilot's ends extend the domain (no shrinkage)
            u, length = _extend_ends(_spline(pilot.t, pilot.c, p, closed), x, u_pilot, u,
                                     length, u_end)
    else:
        u = _by_index(u, sub, n, length, closed)
    if tolerance is None:
        m = int(n_control) if n_control is not None else m_default
        fit = _fit_at(x, u, length, m, p, closed, smoothing, known, project=False)
    else:
        fit = _search_control(
            lambda m: _fit_at(x, u, length, m, p, closed, smoothing, known), need,
            int(n_control) if n_control else min(top, n), float(tolerance))
    return Curve(fit.t, _wrap(fit.c, p, closed) + center, p, closed)


def _search_control(run: Callable[[int], _Fit], lo: int, hi: int, tol: float) -> _Fit:
    """The fit of the smallest m in [lo, hi] with max deviation ≤ tol (doubling, then
    bisection between the last failing and the first passing m). Gives up early when
    two doublings in a row shrink the max deviation by less than 20 % each: the
    deviation is then the points' own scatter, which more control points do not fix."""
    m, fail, history = lo, None, []
    while True:
        fit = run(m)
        worst = float(fit.dev.max())
        if worst <= tol:
            break
        history.append(worst)
        stalled = len(history) >= 3 and history[-1] > 0.8 * history[-2] > 0.64 * history[-3]
        if m >= hi or stalled:
            raise ValueError(
                f"no fit with up to {m} control points keeps every point within "
                f"tolerance {tol:g} (max deviation {worst:.3g}"
                f"{', no longer shrinking' if stalled else ''}); the points scatter more "
                f"than that: raise tolerance or denoise first")
        fail, m = m, min(2 * m, hi)
    best, good = fit, m
    while fail is not None and good - fail > 1:
        mid = (good + fail) // 2
        trial = run(mid)
        if trial.dev.max() <= tol:
            best, good = trial, mid
        else:
            fail = mid
    return best


def sample_curve(curve: Curve, count: int | None = None,
                 spacing: float | None = None) -> np.ndarray:
    """Points on a curve at (nearly) equal arc-length steps.

    Parameters
    ----------
    curve : the B-spline curve.
    count : number of points (≥ 2). Open: both ends included, step L/(count − 1);
        closed: the seam is not doubled, step L/count (as
        :func:`~curveflow.nodes.geometry.resample_polyline`).
    spacing : target step (curve units, > 0) instead of ``count``; the step is
        adjusted to divide the length exactly.

    Returns
    -------
    (count, d) float64 points exactly on the curve, at the parameters of an
    arc-length table of 64 samples per knot span (relative step error ≲ 1e-6).
    """
    if (count is None) == (spacing is None):
        raise ValueError("give exactly one of count (number of points) or spacing (step)")
    a, b = curve.domain
    grid = np.linspace(a, b, max(2048, 64 * len(curve.control)))
    s = arc_length(curve.evaluate(grid))
    if s[-1] <= 0:
        raise ValueError("curve has zero length")
    if spacing is not None:
        if not spacing > 0:
            raise ValueError(f"spacing must be > 0 (got {spacing})")
        count = max(2, round(s[-1] / spacing) + (0 if curve.closed else 1))
    if count is None or count < 2:
        raise ValueError(f"count must be ≥ 2 (got {count})")
    target = np.linspace(0.0, s[-1], count, endpoint=not curve.closed)
    return curve.evaluate(np.interp(target, s, grid))


def _pieces(branch: np.ndarray, closed: bool, angle: float | None
            ) -> tuple[list[np.ndarray], bool]:
    """A branch cut at its corners: open pieces sharing the corner vertices (or the
    whole branch and its closed flag when it has no corner)."""
    line = branch[:-1] if closed and np.array_equal(branch[0], branch[-1]) else branch
    cut = corner_pieces(line, closed, angle) if angle is not None else None
    if cut is None:
        return [branch], closed
    return [line[idx] for idx in cut], False


def _snap_ends(curve: Curve, start: np.ndarray, end: np.ndarray) -> Curve:
    """Make a clamped open curve start and end exactly at two corner points (only the
    end control points move, so the change is local)."""
    ctrl = np.array(curve.control)
    ctrl[0], ctrl[-1] = start, end
    return Curve(curve.knots, ctrl, curve.degree, False, curve.frame)


def fit_skeleton(branches: Sequence[np.ndarray], edges: np.ndarray, *, degree: int = 3,
                 corner_angle: float | None = 30.0, **fit: Any) -> list[Curve]:
    """One smoothing B-spline per skeleton branch, split at corners.

    Parameters
    ----------
    branches : (m_i, d) float64 ordered branch polylines (e.g. a Trend skeleton's).
    edges : (len(branches), 2) int64 node indices; a branch whose two ends are the same
        node is a closed loop (fitted periodic unless it has corners).
    degree : spline degree; a branch with fewer than degree + 1 distinct vertices gets the
        highest degree it supports (2 vertices: a line); a single-vertex branch is skipped.
    corner_angle : split branches at vertices turning more than this many degrees
        (:func:`curveflow.nodes.geometry.corner_indices`) and fit each piece,
        its ends snapped exactly onto the corner vertex, so angular joints stay sharp
        (C0 there); None = never split.
    fit : keyword arguments of :func:`fit_bspline` (n_control, tolerance, noise,
        smoothing).

    Returns
    -------
    list of Curve, in branch order.
    """
    curves = []
    for i, (whole, (a, b)) in enumerate(zip(branches, edges)):
        pieces, closed = _pieces(np.asarray(whole), bool(a == b), corner_angle)
        for branch in pieces:
            distinct = len(remove_consecutive_duplicates(branch, closed))
            if distinct < 2:
                continue  # a single-vertex branch (a dot) carries no curve
            try:
                c = fit_bspline(branch, closed=closed, degree=min(degree, distinct - 1), **fit)
            except ValueError as err:
                raise ValueError(f"skeleton branch {i}: {err}") from None
            if len(pieces) > 1:
                c = _snap_ends(c, branch[0], branch[-1])
            curves.append(c)
    if not curves:
        raise ValueError("the skeleton has no branch with two distinct vertices (nothing "
                         "to fit); check the method before it")
    return curves
