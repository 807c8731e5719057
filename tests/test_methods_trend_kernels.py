"""Trend's vectorised kernels against plain per-item references: the component labelling
of the sphere clusters (scipy's connected components), the batched robust local fits of
the refinement (one ``np.linalg.lstsq`` per window) and the window gathering (slices and
``np.linspace`` thinning, wrapped on loops)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from curveflow.nodes.methods.trend.directions import _components
from curveflow.nodes.methods.trend.refinement import _take_runs, _window_runs
from curveflow.nodes.methods.trend.regression import local_fits
from curveflow.nodes.methods.trend.tolerances import _FIT_MIN, _QCOV


@pytest.mark.parametrize("seed", range(4))
def test_components_number_like_scipy(seed):
    rng = np.random.default_rng(seed)
    for _ in range(200):
        n, d = int(rng.integers(1, 80)), int(rng.integers(2, 4))
        u = rng.normal(size=(n, d))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        A = u @ u.T >= math.cos(rng.uniform(0.05, 1.5))
        among = rng.random(n) < rng.uniform(0.2, 1.0)
        assert np.array_equal(_components(A),
                              connected_components(csr_matrix(A), directed=False)[1])
        ref = np.full(n, -1)
        ci = np.flatnonzero(among)
        if len(ci):
            ref[ci] = connected_components(csr_matrix(A[np.ix_(ci, ci)]), directed=False)[1]
        assert np.array_equal(_components(A, among), ref)


def _reference_fit(rel, u, quad):
    """One window the unbatched way: tricube-weighted lstsq, refit without residuals
    > 3 × the median; None where too few points or rank deficient."""
    wt = np.clip(1.0 - np.abs(u) ** 3, 0.0, None) ** 3
    m = wt > 0
    if m.sum() < _FIT_MIN:
        return None
    quad = quad and m.sum() >= 2 * _FIT_MIN and u[m].min() < -_QCOV and u[m].max() > _QCOV
    A = np.column_stack([np.ones_like(u), u, u * u] if quad else [np.ones_like(u), u])
    for it in range(2):
        sw = np.sqrt(wt * m)
        coef, _, rank, _ = np.linalg.lstsq(A * sw[:, None], rel * sw[:, None], rcond=None)
        if rank < A.shape[1]:
            return None
        if it == 0:
            e = np.linalg.norm(rel - A @ coef, axis=1)
            med = float(np.median(e[m]))
            if med > 0:
                m = m & (e <= 3.0 * med)
            if m.sum() < _FIT_MIN:
                return None
    return np.vstack([coef, np.zeros((3 - len(coef), rel.shape[1]))])


@pytest.mark.parametrize("d", [2, 3])
def test_batched_local_fits_match_one_lstsq_per_window(d):
    rng = np.random.default_rng(d)
    rels, us, quads = [], [], []
    for j in range(60):
        n = int(rng.integers(0, 400))
        lo = rng.uniform(-1.2, 0.3) if j % 3 else rng.uniform(-0.3, 0.2)  # some one-sided
        u = np.sort(rng.uniform(lo, lo + rng.uniform(0.05, 2.2), n))
        curve = np.column_stack([u, 0.3 * u * u] + ([0.1 * u] if d == 3 else []))
        rel = curve + rng.normal(0, 0.02, (n, d)) + rng.normal(0, 0.05, d)
        rel[rng.random(n) < 0.05] += rng.normal(0, 0.5, d)  # outliers
        if j == 7:  # every point on two feet: rank deficient for a quadratic
            u = np.repeat([-0.5, 0.5], (n + 1) // 2)[:n]
        if j == 11:  # …and on one foot for a line
            u = np.full(n, 0.2)
        rels.append(rel)
        us.append(u)
        quads.append(j % 4 != 1)
    starts = np.concatenate([[0], np.cumsum([len(u) for u in us])])
    coef, ok = local_fits(np.vstack(rels), np.concatenate(us), starts, np.array(quads))
    n_ok = 0
    for j, (rel, u, q) in enumerate(zip(rels, us, quads)):
        ref = _reference_fit(rel, u, q)
        assert ok[j] == (ref is not None), j
        if ref is not None:
            n_ok += 1
            np.testing.assert_allclose(coef[j], ref, rtol=0, atol=1e-12)
    assert 20 < n_ok < 60  # both outcomes are exercised


@pytest.mark.parametrize("cyclic", [False, True])
def test_window_rows_are_the_slices_and_linspace_thinning(cyclic):
    rng = np.random.default_rng(0)
    L = 10.0
    s = np.sort(rng.uniform(0, L, 5000))
    lo = rng.uniform(-2, L, 40)
    hi = lo + rng.uniform(0.01, 3.0, 40)
    cap = 250
    rows, arcs, starts = _take_runs(s, *_window_runs(s, lo, hi, L, cyclic), cap=cap)
    for j in range(len(lo)):
        i0, i1 = np.searchsorted(s, lo[j]), np.searchsorted(s, hi[j], side="right")
        sel, arc = [np.arange(i0, i1)], [s[i0:i1]]
        if cyclic and lo[j] < 0:
            k = np.searchsorted(s, lo[j] + L)
            sel.append(np.arange(k, len(s)))
            arc.append(s[k:] - L)
        if cyclic and hi[j] > L:
            k = np.searchsorted(s, hi[j] - L, side="right")
            sel.append(np.arange(k))
            arc.append(s[:k] + L)
        sel, arc = np.concatenate(sel), np.concatenate(arc)
        if len(sel) > cap:
            keep = np.linspace(0, len(sel) - 1, cap).astype(np.int64)
            sel, arc = sel[keep], arc[keep]
        assert np.array_equal(rows[starts[j]:starts[j + 1]], sel)
        assert np.array_equal(arcs[starts[j]:starts[j + 1]], arc)
    assert (np.diff(starts) == cap).any()
