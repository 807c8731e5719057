"""The penalised least-squares system of a P-spline: the sparse B-spline design matrix,
the difference penalty, the banded normal equations and the choice of λ (GCV or C_p).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import BSpline
from scipy.linalg import get_lapack_funcs
from scipy.sparse import csr_matrix

from curveflow.graph.errors import InputError

__all__ = ["Normal", "design", "penalty"]

_LOG_LAMBDA = np.arange(-9.0, 9.5, 1.0)  # coarse grid of log10(λ) (λ relative, see _Normal)
_PENALTY_ORDER = 2  # difference order of the penalty (3 measured no better)
# LAPACK's banded Cholesky factor and solve, called directly: the λ search runs them ~30
# times per fit, where scipy.linalg's cholesky_banded/cho_solve_banded wrappers cost more
# than the routines (their inputs here are finite by construction: checked on entry)
_PBTRF, _PBTRS, _TBTRS = get_lapack_funcs(("pbtrf", "pbtrs", "tbtrs"), (np.empty((1, 1)),))


def design(u: np.ndarray, t: np.ndarray, p: int, m: int, closed: bool) -> csr_matrix:
    """(n, m) sparse B-spline collocation matrix; periodic columns folded mod m (the
    p + 1 columns of a row stay distinct since m ≥ p + 1)."""
    b = BSpline.design_matrix(u, t, p)
    if closed:
        return csr_matrix((b.data, b.indices % m, b.indptr), shape=(len(u), m))
    return csr_matrix(b)


def penalty(m: int, closed: bool, order: int | None = None,
            abscissae: np.ndarray | None = None, period: float = 0.0) -> np.ndarray:
    """(m, m) DᵀD of the ``order``-th differences of the control points (cyclic when
    closed).

    abscissae : (m,) increasing positions ξ_j of the control points on the parameter
        (closed: in one period, ``period`` long; ξ_{m+j} = ξ_j + period). Given, D holds
        divided differences, δ⁰ = P, δ^k_j = (δ^{k−1}_{j+1} − δ^{k−1}_j)/g^k_j with
        g^k_j = (ξ_{j+k} − ξ_j)/k, row j weighted by √g^k_j: Σ|DP|² ≈ ∫|C^{(k)}|² on
        non-uniform knots too (a line is not penalised whatever the spacing). On equally
        spaced ξ it is the plain difference penalty times a constant, which the λ
        scaling of :class:`Normal` takes out.
    """
    order = _PENALTY_ORDER if order is None else order
    size = m + order if closed else m  # closed: the first `order` again, one period on
    if abscissae is None:
        xi = np.arange(size, dtype=np.float64)
    else:
        xi = np.asarray(abscissae, dtype=np.float64)
        if closed:
            xi = np.append(xi, xi[:order] + period)
    # D is banded: row j holds coefficients on control points j … j + order. They are
    # built as (rows, order + 1) arrays by the same recursion the dense rows follow
    # (δ^k_j = (δ^{k−1}_{j+1} − δ^{k−1}_j) / g^k_j), and DᵀD summed band by band:
    # (DᵀD)[j+a, j+b] += D[j, j+a] D[j, j+b] (a dense m × m product would cost O(m³)
    # and run multi-threaded BLAS)
    coef = np.ones((size, 1))
    gap = np.ones(size)
    for k in range(1, order + 1):
        gap = (xi[k:] - xi[:-k]) / k
        nxt = np.zeros((size - k, k + 1))
        nxt[:, :k] -= coef[:-1]
        nxt[:, 1:] += coef[1:]
        coef = nxt / gap[:, None]
    coef *= np.sqrt(gap)[:, None]
    col = np.arange(len(coef))[:, None] + np.arange(order + 1)
    if closed:  # rows j = 0..m−1, column m + i is control point i
        col %= m
    out = np.zeros((m, m))
    for a in range(order + 1):  # within one (a, b) the index pairs are distinct
        for b in range(a, order + 1):
            v = coef[:, a] * coef[:, b]
            out[col[:, a], col[:, b]] += v
            if b != a:
                out[col[:, b], col[:, a]] += v
    # exactly symmetric (a short loop's wrapped bands add in different orders)
    return np.triu(out) + np.triu(out, 1).T


def _fold_order(m: int, closed: bool) -> np.ndarray:
    """Order of the unknowns that makes the normal matrix banded: identity when open;
    closed, 0, m−1, 1, m−2, … (a cyclic band of width w becomes a band of ≈ 2w)."""
    if not closed:
        return np.arange(m)
    order = np.empty(m, dtype=np.int64)
    order[0::2] = np.arange((m + 1) // 2)
    order[1::2] = np.arange(m - 1, (m + 1) // 2 - 1, -1)
    return order


def _to_banded(mat: np.ndarray, width: int) -> np.ndarray:
    """Upper banded storage (``scipy.linalg.solveh_banded``) of the dense symmetric
    ``mat`` (m, m) of bandwidth ``width``: ab[width − k, j] = mat[j − k, j]."""
    ab = np.zeros((width + 1, mat.shape[0]))
    for k in range(width + 1):
        ab[width - k, k:] += np.diagonal(mat, k)  # += : 0 + x, as summing into zeros
    return ab


def _lower_root(ab: np.ndarray) -> np.ndarray | None:
    """(m, m) Fortran-ordered dense L = Uᵀ of the banded Cholesky factor of the matrix
    in upper banded storage ``ab``; None when it is not positive definite."""
    c, info = _PBTRF(ab, lower=0)
    if info != 0:
        return None
    w, m = c.shape[0] - 1, c.shape[1]
    root = np.zeros((m, m), order="F")
    for k in range(w + 1):  # U[j − k, j] = c[w − k, j]: L[j, j − k]
        j = np.arange(k, m)
        root[j, j - k] = c[w - k, k:]
    return root


@dataclass
class Normal:
    """Normal equations (BᵀB + λ s DᵀD) c = Bᵀx of one parametrisation, in banded form.

    s = tr(BᵀB) / tr(DᵀD) makes λ dimensionless (λ = 1: the penalty weighs as much as
    the data per control point). Periodic systems are cyclically banded; reordering the
    unknowns (:func:`_fold_order`) makes them banded too, so every solve is a banded
    Cholesky (LAPACK pbtrf/pbtrs): O(m w²), single-threaded (dense multi-threaded
    LAPACK on this shared 2-core machine ran 10–50× below its single-thread speed).
    """

    ab_a: np.ndarray  # (w+1, m) BᵀB, banded, reordered
    ab_p: np.ndarray  # (w+1, m) s·DᵀD, banded, reordered
    a_dense: np.ndarray  # (m, m) BᵀB reordered (the RSS's quadratic form)
    a_noise: np.ndarray | None  # (m, m) BᵀΣB reordered (C_p's trace); None: GCV
    r: np.ndarray  # (m, d) Bᵀx reordered
    xx: float  # Σ|x|²
    order: np.ndarray  # reordered unknown k is control point order[k]
    n: int
    # (m, m) Fortran-ordered lower factor L of the trace's matrix M = LLᵀ (BᵀB for GCV,
    # BᵀΣB for C_p), reordered; None when M is singular (the trace is then solved for)
    root: np.ndarray | None = None

    @classmethod
    def build(cls, b: csr_matrix, x: np.ndarray, pen: np.ndarray, closed: bool,
              variance: float | np.ndarray | None = None) -> Normal:
        """The system of the (n, m) design ``b``, the (n, d) points ``x`` and the
        (m, m) penalty ``pen``; ``variance`` is the noise σ² per normal direction,
        one value or (n,) one per point (Σ = diag(σᵢ²) of :meth:`select`'s C_p), or
        None when unknown (λ by GCV)."""
        m = b.shape[1]
        order = _fold_order(m, closed)
        moved = np.ix_(order, order)
        gram = (b.T @ b).toarray()  # BᵀB (m × m: the RSS's quadratic form needs it dense)
        a_dense = gram[moved]
        p_dense = (pen * (np.diagonal(gram).sum() / max(np.trace(pen), 1e-300)))[moved]
        rows, cols = np.nonzero((a_dense != 0) | (p_dense != 0))
        width = int(np.abs(rows - cols).max()) if len(rows) else 0
        if variance is None:
            a_noise = None
        elif np.ndim(variance) == 0:
            a_noise = float(variance) * a_dense
        else:
            weighted = csr_matrix(b.multiply(np.asarray(variance, dtype=float)[:, None]))
            a_noise = (b.T @ weighted).toarray()[moved]
        ab_a = _to_banded(a_dense, width)
        if variance is None:
            ab_m = ab_a
        elif np.ndim(variance) == 0:
            ab_m = float(variance) * ab_a
        else:
            ab_m = _to_banded(a_noise, width)
        return cls(ab_a, _to_banded(p_dense, width), a_dense, a_noise,
                   np.asarray(b.T @ x)[order], float((x * x).sum()), order, len(x),
                   _lower_root(ab_m))

    def _factor(self, lam: float) -> np.ndarray:
        """Upper banded Cholesky factor of A + λP (LAPACK ``pbtrf``)."""
        c, info = _PBTRF(self.ab_a + lam * self.ab_p if lam > 0 else self.ab_a, lower=0)
        if info > 0:
            raise InputError(
                "least-squares fit is singular: some control points have no points "
                "under them; use fewer control points or smoothing='auto'")
        if info < 0:
            raise RuntimeError(f"pbtrf: illegal argument {-info} (internal error)")
        return c

    @staticmethod
    def _solve(c: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(A + λP)⁻¹ b from its :meth:`_factor` (LAPACK ``pbtrs``)."""
        x, info = _PBTRS(c, b, lower=0)
        if info != 0:
            raise RuntimeError(f"pbtrs: illegal argument {-info} (internal error)")
        return x

    def solve(self, lam: float) -> np.ndarray:
        """(m, d) coefficients (control points) for λ (0: plain least squares)."""
        c = self._solve(self._factor(lam), self.r)
        out = np.empty_like(c)
        out[self.order] = c
        return out

    def leverage(self, lam: float, b: csr_matrix) -> np.ndarray:
        """(n,) diagonal of the hat matrix B (A + λP)⁻¹ Bᵀ of the design ``b`` (n, m),
        h_i = b_iᵀ (A + λP)⁻¹ b_i ∈ [0, 1): how much point i moves the fit at itself
        (e_i = (1 − h_i)·d_i, d_i its residual from the fit without it, at fixed
        parameters). Cost: one m-column banded solve, O(n p²)."""
        inv = self._solve(self._factor(lam), np.eye(len(self.order)))
        full = np.empty_like(inv)
        full[np.ix_(self.order, self.order)] = inv
        cols = b.indices.reshape(b.shape[0], -1)  # p + 1 per row
        vals = b.data.reshape(cols.shape)
        return np.einsum("na,nab,nb->n", vals, full[cols[:, :, None], cols[:, None, :]], vals)

    def _trace(self, cb: np.ndarray, mat: np.ndarray) -> float:
        """tr((A + λP)⁻¹ M) from the factor ``cb`` = U of A + λP (UᵀU): with M = LLᵀ
        (:attr:`root`) it is ‖U⁻ᵀL‖²_F, one triangular solve of m columns (``tbtrs``)
        where solving for (A + λP)⁻¹M takes two; else the trace of that solve."""
        if self.root is None:
            return float(np.trace(self._solve(cb, mat)))
        y, info = _TBTRS(cb, self.root, uplo="U", trans="T", diag="N")
        if info != 0:
            raise RuntimeError(f"tbtrs: info {info} (internal error)")
        return float(np.einsum("ij,ij->", y, y))

    def _score(self, log_lam: float, d: int) -> float:
        cb = self._factor(10.0**log_lam)
        c = self._solve(cb, self.r)
        rss = max(self.xx - 2.0 * float((c * self.r).sum())
                  + float((c * (self.a_dense @ c)).sum()), 0.0)
        if self.a_noise is None:  # GCV, edf = tr((A + λP)⁻¹ A)
            edf = self._trace(cb, self.a_dense)
            return rss / max(self.n - edf, 1e-3) ** 2
        return rss + 2.0 * max(d - 1, 1) * self._trace(cb, self.a_noise)

    def select(self, d: int) -> float:
        """λ minimising C_p when the noise is known (:meth:`build`'s ``variance``),
        else GCV, for points in d dimensions.

        C_p = RSS + 2 (d − 1) tr((A + λP)⁻¹ BᵀΣB), Σ = diag(σᵢ²), A = BᵀB: the
        unbiased risk (SURE) of the fit's normal residuals, with the noise of each
        point weighing its own leverage. Σ = σ² I gives Mallows' C_p = RSS +
        2 (d − 1) σ² edf; heteroscedastic Σ, where the scatter widens and narrows along
        the section, charges the smoothing for fitting the noisy stretches, which a
        single σ² (GCV's implicit one included) averages away. GCV = n·RSS/(n − edf)²,
        edf = tr((A + λP)⁻¹A) exactly. Grid over log10 λ ∈ [−9, 9] in steps of 1, then
        golden-section search to 0.02 around the best grid value (≈ 30 banded
        factorisations and m-column triangular solves for the trace: O(m² w) each)."""
        grid = _LOG_LAMBDA
        scores = [self._score(q, d) for q in grid]
        k = int(np.argmin(scores))
        lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
        g = (np.sqrt(5.0) - 1.0) / 2.0
        x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
        f1, f2 = self._score(x1, d), self._score(x2, d)
        while hi - lo > 0.02:
            if f1 <= f2:
                hi, x2, f2 = x2, x1, f1
                x1 = hi - g * (hi - lo)
                f1 = self._score(x1, d)
            else:
                lo, x1, f1 = x1, x2, f2
                x2 = lo + g * (hi - lo)
                f2 = self._score(x2, d)
        best = min((f1, x1), (f2, x2), (scores[k], grid[k]))
        return float(10.0 ** best[1])
