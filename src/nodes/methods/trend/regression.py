"""Weighted local polynomial regression of points on a parameter, for many windows at
once: x − q ≈ A + B·u (+ C·u²) with tricube weights and one robust refit (the
refinement's local fits), and its kernels — moments by window and their normal
equations — which the tracer's lateral fit uses too.

A batch of k windows is a stack of M rows (point, window) with (k + 1,) row offsets
``starts``: the rows of window j are ``starts[j]:starts[j + 1]``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from curveflow.nodes.methods.trend.tolerances import _FIT_MIN, _QCOV

__all__ = ["bend_corrected", "clearly_full_rank", "end_fit", "full_rank", "leading_full_rank",
           "local_fits", "moments", "shrunk_local_fits", "solve_moments"]

_HANKEL = np.add.outer(np.arange(3), np.arange(3))  # G[i, j] = Σ w·u^(i + j)
_PAD = np.array([[0, 0, 1], [0, 0, 1], [1, 1, 1]], dtype=bool)  # a line's unused row/column


def _by_window(op: np.ufunc, v: np.ndarray, starts: np.ndarray, empty: float) -> np.ndarray:
    """``op`` reduced over each window's rows v[starts[j]:starts[j + 1]] (``empty`` for a
    window without rows): (k, …) from (M, …)."""
    n = np.diff(starts)
    out = np.full((len(n), *v.shape[1:]), empty)
    has = n > 0
    if has.any():  # consecutive non-empty windows bound each other's rows
        out[has] = op.reduceat(v, starts[:-1][has], axis=0)
    return out


def _masked_median(e: np.ndarray, m: np.ndarray, starts: np.ndarray,
                   count: np.ndarray | None = None) -> np.ndarray:
    """(k,) median of e over the rows of each window where m holds (``np.median``'s
    value: the mean of the two middle values for an even count; 0 without rows).
    ``count``: (k,) the number of rows where m holds in each window, when known."""
    n = np.diff(starts)
    k, width = len(n), max(int(n.max(initial=0)), 1)
    pad = np.full(k * width, np.inf)  # row j holds window j's values, then +inf
    pad[np.arange(len(e)) + np.repeat(np.arange(k) * width - starts[:-1], n)] = \
        np.where(m, e, np.inf)
    pad = pad.reshape(k, width)
    pad.sort(axis=1)
    rows = np.arange(k)
    if count is None:
        count = np.bincount(np.repeat(rows, n), weights=m, minlength=k)
    c = count.astype(np.int64)
    lo, hi = pad[rows, np.maximum(c - 1, 0) // 2], pad[rows, c // 2]
    return np.where(c > 0, (lo + hi) / 2, 0.0)


def moments(rel: np.ndarray, u: np.ndarray, wt: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """(k, 5 + 3d) weighted moments of each window's rows: Σ w·uᵖ (p = 0 … 4) and
    Σ w·uᵖ·rel (p = 0 … 2), the entries of the normal equations of :func:`solve_moments`."""
    d = rel.shape[1]
    f = np.empty((5 + 3 * d, len(u)))
    f[0] = wt
    for p in range(1, 5):
        np.multiply(f[p - 1], u, out=f[p])
    np.multiply(f[:3, None], rel.T, out=f[5:].reshape(3, d, len(u)))
    return _by_window(np.add, f.T, starts, 0.0)


_SURE = 1e-8  # det G ≥ _SURE·(tr G)^p proves full rank (see clearly_full_rank)
_EPS = float(np.finfo(float).eps)


def _det_trace(g: Any, p: int) -> tuple[Any, Any]:
    """(det, trace) of the leading p × p block (p = 2, 3) of ``g``, indexed g[i][j]:
    nested lists of floats, or a (p', p', k) array (k matrices at once)."""
    if p == 2:
        return g[0][0] * g[1][1] - g[0][1] * g[1][0], g[0][0] + g[1][1]
    det = (g[0][0] * (g[1][1] * g[2][2] - g[1][2] * g[2][1])
           - g[0][1] * (g[1][0] * g[2][2] - g[1][2] * g[2][0])
           + g[0][2] * (g[1][0] * g[2][1] - g[1][1] * g[2][0]))
    return det, g[0][0] + g[1][1] + g[2][2]


def clearly_full_rank(g: list[list[float]], p: int, rows: int) -> bool:
    """A sufficient condition of :func:`full_rank` for the leading p × p block (p = 2, 3)
    of a normal matrix G = Σ a·aᵀ (symmetric positive semi-definite, given as nested
    lists), in plain arithmetic; False means undecided.

    det G = Π λᵢ ≤ λ_min·λ_max^(p−1) and λ_max ≤ tr G, so det G ≥ c·(tr G)^p gives
    λ_min ≥ c·λ_max. With c = 1e-8 that is ≥ 10³ × above full_rank's bound
    max(rows, p)·ε·λ_max while rows ≤ 4·10⁴ (checked), and far beyond the rounding of
    the determinant (≈ 20·ε·(tr G)^p) and of the eigenvalues (≈ p·ε·λ_max): where this
    holds (with tr G > 0: G = 0 passes the inequality), full_rank holds."""
    if rows * _EPS * 1e3 > _SURE:
        return False
    det, tr = _det_trace(g, p)
    return math.isfinite(tr) and math.isfinite(det) and tr > 0 and det >= _SURE * tr ** p


def full_rank(G: np.ndarray, rows: np.ndarray | int) -> np.ndarray:
    """(k,) bool: are the (k, p, p) normal matrices G of designs with ``rows`` rows of
    full rank? Rank deficient is λ_min(G) ≤ m·ε·λ_max(G), m = max(rows, p): a design
    whose singular values differ by more than √(m·ε), the resolution of the normal
    equations (``np.linalg.lstsq`` resolves m·ε, but only designs degenerate to rounding
    — points on ≤ p distinct parameters — come near either bound). The eigenvalues are
    computed only where :func:`clearly_full_rank`'s determinant test (p = 2, 3) leaves
    it undecided: the same answer, in a few array operations for well-posed designs."""
    p = G.shape[-1]
    m = np.maximum(rows, p)
    if p in (2, 3):
        det, tr = _det_trace(G.transpose(1, 2, 0), p)
        out = ((m * _EPS * 1e3 <= _SURE) & np.isfinite(tr) & np.isfinite(det) & (tr > 0)
               & (det >= _SURE * tr ** p))
    else:
        out = np.zeros(len(G), dtype=bool)
    if not out.all():
        rest = np.flatnonzero(~out)
        ev = np.linalg.eigvalsh(G[rest])
        out[rest] = ev[:, 0] > (m[rest] if np.ndim(m) else m) * _EPS * ev[:, -1]
    return out


def leading_full_rank(G: np.ndarray, g: list[list[float]], p: int, rows: int) -> bool:
    """:func:`full_rank` of G's leading p × p block, by :func:`clearly_full_rank` first
    (``g``: G as nested lists) and ``np.linalg.eigvalsh`` only where that is undecided."""
    return clearly_full_rank(g, p, rows) or bool(full_rank(G[None, :p, :p], rows)[0])


def solve_moments(sums: np.ndarray, quad: np.ndarray, rows: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Weighted least squares rel ≈ A + B·u (+ C·u² where ``quad``) of every window from
    its :func:`moments`, by the normal equations G·c = b with G = Σ w·a·aᵀ, b =
    Σ w·a·relᵀ, a = (1, u, u²): (k, 3, d) coefficients (C = 0 for a linear fit) and (k,)
    full rank (:func:`full_rank`, on the window's ``rows``). A linear fit pads G with
    G₃₃ = G₁₁ (inside the 2 × 2 block's eigenvalue range, so its rank test is unchanged)
    and b₃ = 0.
    """
    d = (sums.shape[1] - 5) // 3
    G = sums[:, _HANKEL]  # (k, 3, 3)
    rhs = sums[:, 5:].reshape(-1, 3, d).copy()
    rhs[:, 2] *= quad[:, None]
    if not quad.all():
        G = np.where(quad[:, None, None] | ~_PAD, G, 0.0)
        G[:, 2, 2] = np.where(quad, G[:, 2, 2], G[:, 0, 0])
    full = full_rank(G, rows)
    G[~full] = np.eye(3)  # solved, then discarded: keeps the batch non-singular
    return np.linalg.solve(G, rhs), full


def local_fits(rel: np.ndarray, u: np.ndarray, starts: np.ndarray, quad: bool | np.ndarray,
               two_sided: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Robust local polynomial regression of cloud points on their foot parameter, for
    k windows at once.

    Parameters
    ----------
    rel : (M, d) float64 cloud points relative to their window's vertex q (x − q); the
        rows of window j are ``rel[starts[j]:starts[j + 1]]``.
    u : (M,) foot parameter of each point (its arc on the skeleton) relative to q, in
        window half widths (the fit uses |u| < 1).
    starts : (k + 1,) int64 row offsets of the windows.
    quad : bool or (k,) bool, allow the quadratic term (used only where the points cover
        both sides of q, u below −0.4 and above 0.4; with ``two_sided=False``, for an
        end window fitted to be extrapolated to u = 0, where they reach u > 0.4).

    Fits x − q ≈ A + B·u (+ C·u²) by weighted least squares with tricube weights
    (1 − |u|³)³, once more without the points whose residual exceeds 3 × the median
    residual (outliers, a neighbouring part of the cloud). The conditional mean of the
    points with a given foot is the curve point, so regressing on the foot (not on the
    along-tangent coordinate, where the inner side of a bend is compressed) has no
    shrinkage of order κσ² at bends; the quadratic term removes the chord bias of order
    κw²/6.

    Returns
    -------
    coef : (k, 3, d) float64 A, B, C of each window (q + A is the fitted point, B the
        tangent); ok : (k,) bool, False for a window with fewer than ``_FIT_MIN``
        weighted points or a rank-deficient design (its coef is meaningless).
    """
    n = np.diff(starts)
    seg = np.repeat(np.arange(len(n)), n)
    wt = _tricube(u)
    m = wt > 0
    cnt = np.bincount(seg, weights=m, minlength=len(n))
    ok = cnt >= _FIT_MIN
    quad = (quad & (cnt >= 2 * _FIT_MIN)
            & (_by_window(np.maximum, np.where(m, u, -np.inf), starts, -np.inf) > _QCOV))
    if two_sided:
        quad &= _by_window(np.minimum, np.where(m, u, np.inf), starts, np.inf) < -_QCOV
    sums = moments(rel, u, wt, starts)
    coef, full = solve_moments(sums, quad, n)
    ok &= full
    c = np.repeat(coef.transpose(1, 2, 0), n, axis=2)  # (3, d, M): each row's window fit
    res = c[2] * u
    res += c[1]
    res *= u
    res += c[0]
    res -= rel.T
    res *= res
    e = np.sqrt(res.sum(axis=0))
    med = _masked_median(e, m, starts, cnt)[seg]
    # refit without the outliers: their moments come off the sums (a few rows only)
    out = np.flatnonzero(m & (med > 0) & (e > 3.0 * med))
    cut = np.bincount(seg[out], minlength=len(n))
    sums -= moments(rel[out], u[out], wt[out], np.concatenate([[0], np.cumsum(cut)]))
    coef, full = solve_moments(sums, quad, n)
    return coef, ok & full & (cnt - cut >= _FIT_MIN)


def shrunk_local_fits(rel: np.ndarray, u: np.ndarray, starts: np.ndarray, count: int
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(k, d) fitted offsets Â of k windows (rows as in :func:`local_fits`) and (k,) bool
    ok (the robust local quadratic's fit succeeded): the quadratic's A_q
    with its quadratic term C shrunk by the share of it that its noise beyond the
    windows' design does not explain,

        Â = A_q + (1 − g)·γ₀·C,  g = max(0, 1 − V/‖C‖²),  V = Var(C)·max(0, 1 − n/count),

    with γ₀ = (S₂² − S₁S₃)/(S₀S₂ − S₁²) (Sₚ = Σ wᵢuᵢᵖ) the intercept of the weighted
    line through uᵢ²: the line fitted with the quadratic's weights has A_l = A_q + γ₀·C
    exactly (the quadratic's residuals are orthogonal to 1 and u), so Â = A_l +
    g·(A_q − A_l), the line moved towards the quadratic by g, in one fit. The weights wᵢ
    are the tricube weights without the quadratic's outliers (eᵢ > 3 × the window's
    median residual, eᵢ the quadratic's residuals); Var(C) = Σᵢ hᵢ²‖eᵢ‖² is the sandwich
    variance of C (hᵢ = wᵢ·(G⁻¹aᵢ)₂ its hat row, G = Σ wᵢaᵢaᵢᵀ, aᵢ = (1, uᵢ, uᵢ²)), n the
    window's points. g weighs the quadratic's correction of the line's bias (κw²·μ₂/2 at
    a bend, μ₂ = ∫u²K/∫K ≈ 0.144 for the tricube) against its variance — the
    positive-part shrinkage :func:`~curveflow.nodes.methods.trend.regression.end_fit`
    applies to an end's bend — but only the variance beyond that of the ``count`` points
    the windows widen to hold: that much the design accepts (Var(C) ∝ 1/n), and a window
    holding them fits its quadratic as before (g = 1, Â = A_q). Where a window of a
    sparse stretch holds few points at its widest (the 3·r cap), C is mostly noise, and
    the quadratic made the stretch wavy: variable_density/2D σ = 0.01, n = 800, seed
    84743, x ∈ [−0.45, −0.30], windows at the cap with 26–38 points, the quadratic's
    value's standard error 3.1 mm against the line's 2.1 mm (its bias there ≈ 1.5 mm);
    the lateral RMS went 3.2 → 3.9 → 4.1 → 4.5 mm over the three passes, the line alone
    2.6–3.4 mm but 1.8 → 2.7 mm on the dense half (its chord bias, which the downstream
    spline does not smooth away: shrunk by all of Var(C), open and smooth_joints at σ =
    0.02, n = 2000 lost 0.4–1 d% on the study's clouds). (A separate robust line fit,
    with outliers of its own, gave about the same and cost a second fit of every window
    of a sparse cloud: +15 % of auto.fit on a 400-point section.)"""
    coef, ok = local_fits(rel, u, starts, True)
    out = coef[:, 0].copy()
    n = np.diff(starts)
    seg = np.repeat(np.arange(len(n)), n)
    held = np.bincount(seg, weights=np.abs(u) < 1, minlength=len(n))
    few = held < count  # the others: g = 1, the quadratic's A_q
    if not few.any():
        return out, ok
    quad = coef
    if not few.all():  # (on a sparse section all of them: no copies)
        rows = few[seg]
        rel, u, n, quad = rel[rows], u[rows], n[few], coef[few]
        starts = np.concatenate([[0], np.cumsum(n)])
        seg = np.repeat(np.arange(len(n)), n)
    k = len(n)
    a = np.vander(u, 3, increasing=True)  # (M, 3)
    fit = np.einsum("mp,mpd->md", a, np.take(quad, seg, axis=0))
    e = np.sqrt(np.add.reduce((rel - fit) ** 2, axis=1))
    wt = _tricube(u)
    med = _masked_median(e, wt > 0, starts)[seg]
    wt[e > 3.0 * med] = 0.0
    G = moments(rel[:, :0], u, wt, starts)[:, _HANKEL]  # Σ w·a·aᵀ
    full = full_rank(G, n)
    G[~full] = np.eye(3)
    row = np.linalg.solve(G, np.broadcast_to([0.0, 0.0, 1.0], (k, 3))[..., None])[..., 0]
    h = wt * np.einsum("mp,mp->m", a, row[seg])
    var = np.bincount(seg, weights=h * h * e * e, minlength=k) * (1.0 - held[few] / count)
    c2 = np.add.reduce(quad[:, 2] ** 2, axis=1)
    gain = np.maximum(0.0, 1.0 - var / np.where(c2 > 0, c2, 1.0))
    s0, s1, s2, s3 = G[:, 0, 0], G[:, 0, 1], G[:, 0, 2], G[:, 1, 2]
    gamma = np.divide(s2 * s2 - s1 * s3, s0 * s2 - s1 * s1, out=np.zeros(k), where=full)
    out[few] = quad[:, 0] + ((1.0 - gain) * gamma)[:, None] * quad[:, 2]
    return out, ok


def _tricube(u: np.ndarray) -> np.ndarray:
    """Tricube weights (1 − |u|³)³ on |u| < 1, 0 beyond, in one buffer (the cubes as
    products: ``** 3`` calls ``pow``, several times slower on these arrays)."""
    wt = np.abs(u)
    wt *= wt * wt
    np.subtract(1.0, wt, out=wt)
    np.maximum(wt, 0.0, out=wt)
    wt *= wt * wt
    return wt


def _weighted_poly(rel: np.ndarray, u: np.ndarray, wt: np.ndarray, degree: int
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Weighted least squares rel ≈ Σₚ cₚ uᵖ (p ≤ ``degree``): the (degree + 1, d)
    coefficients and the (degree + 1, M) hat rows H (c = H·rel)."""
    X = np.vander(u, degree + 1, increasing=True)
    H = np.linalg.solve((X * wt[:, None]).T @ X, (X * wt[:, None]).T)
    return H @ rel, H


def end_fit(rel: np.ndarray, u: np.ndarray) -> np.ndarray | None:
    """Position and tangent of a curve at its end from the points of the end window:
    (2, d) A, B of x − q ≈ A + B·u at the end u = 0, or None (too few points).

    ``rel`` (M, d) are the points relative to the end vertex q, ``u`` (M,) ≥ 0 their
    foot arcs from the end in units of the window (the fit uses u < 1, tricube weights).

    A line fitted to a bending end is the chord of the bend: extrapolated to the end it
    lies κL²/12 outside the curve for a window of length L and curvature κ (the open
    arch of the study, κ ≈ 2.5, L ≈ 0.3: 19 mm, about one σ, off laterally). The
    quadratic x − q ≈ A + B·u + C·u² (the robust fit of :func:`local_fits`) removes
    that, at the price of the noise of C. So the end is the line plus g times the
    quadratic's correction, g = max(0, 1 − Var(C)/‖C‖²) (the positive-part shrinkage of
    C by its own sampling error, Var(C) = Σ hᵢ²‖eᵢ‖² the sandwich variance, hᵢ the hat
    row of C, eᵢ the quadratic's residuals, the robust fit's outliers left out); and g =
    0 where a quadratic fitted to the window's far two thirds predicts the points of its
    near third (u < u_max/3) worse than a line fitted there: the quadratic is then no
    model of the end (the curvature changes across the window). Measured on 60 noisy
    end windows (σ = 0.02, 350 points, length 0.3, tests/test_trend_end_fit.py): RMS
    end error 15.8 → 4.6 mm on an arc of radius 0.4, 2.4 → 2.7 mm on a straight end
    (the shrinkage's price under no bend). The refinement uses it on its last pass only
    (:func:`~curveflow.nodes.methods.trend.refinement.refine`).
    """
    coef, ok = local_fits(np.vstack([rel, rel]), np.concatenate([u, u]),
                          np.array([0, len(u), 2 * len(u)]), np.array([False, True]),
                          two_sided=False)
    return bend_corrected(rel, u, coef[0] if ok[0] else None, coef[1] if ok[1] else None)


def bend_corrected(rel: np.ndarray, u: np.ndarray, lin: np.ndarray | None,
                   quad: np.ndarray | None) -> np.ndarray | None:
    """:func:`end_fit` from the window's robust line and one-sided quadratic fits (the
    (3, d) coefficients of :func:`local_fits` with ``quad`` False and True,
    ``two_sided=False``; None where that fit failed), so that many ends' fits can be
    one batch."""
    if lin is None:
        return None
    if quad is None or not quad[2].any():
        return lin[:2]
    wt = _tricube(u)
    e = np.linalg.norm(rel - np.vander(u, 3, increasing=True) @ quad, axis=1)
    med = np.median(e[wt > 0])
    wt[e > 3.0 * med] = 0.0  # the robust fit's outliers
    _, H = _weighted_poly(rel, u, wt, 2)
    c2 = float(quad[2] @ quad[2])
    gain = max(0.0, 1.0 - float(np.sum(H[2] ** 2 * e**2)) / c2)
    near = u < u[wt > 0].max() / 3.0
    held, rest = (near & (wt > 0)).sum(), (~near & (wt > 0)).sum()
    if gain > 0 and held >= _FIT_MIN and rest >= 2 * _FIT_MIN:
        miss = [np.mean(rel[near] - np.vander(u[near], p + 1, increasing=True)
                        @ _weighted_poly(rel[~near], u[~near], wt[~near], p)[0], axis=0)
                for p in (1, 2)]
        if miss[1] @ miss[1] >= miss[0] @ miss[0]:
            gain = 0.0
    return lin[:2] + gain * (quad[:2] - lin[:2])
