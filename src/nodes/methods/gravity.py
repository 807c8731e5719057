"""The Gravity method (paper §3.2.1): every output point is the weighted centroid of its
neighbours, c₀ = Σ cᵢ kᵢ / Σ kᵢ, repeated for a few iterations.

Three ways of choosing "its neighbours" (paper: ordered sets, unordered sets with a known
direction from Trend, fully unordered sets by stochastic sampling):

- :func:`gravity_ordered` — the input is a sequence; the neighbours of point i are the
  window i−h … i+h along it (uniform weights: O(n) with cumulative sums; ``distance``
  weights: a Gaussian of the offset along the sequence, σ = h/2).
- :func:`gravity_guided` — a guide polyline (e.g. the Trend skeleton) is refined: for
  every guide vertex v with tangent t the neighbours are the cloud points within
  ``radius`` of v *and* inside the slab |(x − v)·t| ≤ radius/2, and v moves by the
  normal part (I − t tᵀ)(c₀ − v) only, so the curve cannot shrink along itself.
- :func:`gravity_stochastic` — fully unordered: the seeds are a random, well-spaced subset
  of the cloud (one random point per cell of side ``step × radius``) and move to the
  weighted centroid of the cloud points within ``radius`` (mean shift); with
  ``anti_shrink`` the move is restricted to the normal space of the local principal
  direction (the unordered analogue of reinserting the ends).

Weights kᵢ: ``"uniform"``, ``"distance"`` (Gaussian exp(−d²/2s²), s = radius/2, or h/2
in index units for ordered input) or a per-point array (e.g. a Points attribute).

Neighbourhood size (paper: "depends on the width or density"): ``radius=0`` means
automatic. ``preset="paper"`` uses 5 × resolution (the mean nearest-neighbour distance;
for ordered input the window h = 2), i.e. a density-based neighbourhood, uniform weights;
``preset="auto"`` uses 0.7 × the width-based group radius ρ of
:func:`curveflow.nodes.methods.crawling.group_scale` (ρ ≈ 5σ for a noise band σ) and, for
ordered input, h = 3·σ̂/spacing (σ̂ the roughness noise estimate of
:func:`curveflow.nodes.methods.normal_vector.auto_window`). The node's auto preset also
switches ordered input to ``distance`` weights and unordered input to the local quadratic
fit (uniform weights: measured better than Gaussian ones together with the fit).

Speed (unordered modes): neighbours come from one batched kNN query per pass
(``distance_upper_bound`` = radius, ≤ 256 neighbours), processed in chunks of 20 000
centres. When a ball would hold more than ~128 points (~48 above 200 000 points) the
neighbours are drawn from a random subsample of the cloud instead, and at most
``max_seeds`` (10 000) seeds are kept: 10⁶ points, 3 passes take ~2 s (paper preset) and
~0.3 s (auto) on one core (``benchmarks/bench_methods.py``).

End points (paper: "endpoints tend to vanish … mitigated by extrapolating and
reinserting them after each step"): for open ordered input the first/last point is
replaced after every iteration by the extrapolation of a line fitted to the next h
smoothed points, at the index-regression intercept (τⱼ = α + βj, end = g + α t).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial import cKDTree

from curveflow.nodes.methods.crawling import _check, group_scale, spaced_subset
from curveflow.nodes.methods.normal_vector import auto_window
from curveflow.nodes.preprocess.resolution import resolution

__all__ = ["gravity_guided", "gravity_ordered", "gravity_stochastic"]

Weights = str | np.ndarray
_K_CAP = 256
_CHUNK = 20_000
_BIG = 200_000  # clouds above this many points are thinned harder (speed)
_POOL_BALL_BIG = 48  # target pool points per neighbourhood ball on big clouds


def _point_weights(weights: Weights, n: int) -> np.ndarray | None:
    if isinstance(weights, str):
        if weights not in ("uniform", "distance"):
            raise ValueError(f"weights must be 'uniform', 'distance' or a per-point array "
                             f"(got {weights!r})")
        return None
    w = np.asarray(weights, dtype=np.float64).reshape(-1)
    if len(w) != n or not np.isfinite(w).all() or (w < 0).any() or not (w > 0).any():
        raise ValueError(f"per-point weights must be {n} finite values ≥ 0, not all zero")
    return w


def _is_gaussian(weights: Weights) -> bool:
    return isinstance(weights, str) and weights == "distance"


# --- ordered ------------------------------------------------------------------------


def _window_mean(x: np.ndarray, w: np.ndarray | None, h: int, closed: bool,
                 gaussian: bool) -> np.ndarray:
    """Weighted window means along the sequence; open ends use symmetric, truncated
    windows (uniform) so no point is pulled along the curve."""
    n = len(x)
    wx = x if w is None else x * w[:, None]
    if gaussian:
        mode = "wrap" if closed else "nearest"
        num = gaussian_filter1d(wx, sigma=h / 2, axis=0, mode=mode, truncate=2.0)
        if w is None:
            return num
        return num / gaussian_filter1d(w, sigma=h / 2, mode=mode, truncate=2.0)[:, None]
    ww = np.ones(n) if w is None else w
    if closed:
        idx = np.arange(-h, n + h) % n
        wx, ww = wx[idx], ww[idx]
        lo = np.arange(n)
        hi = lo + 2 * h + 1
    else:
        i = np.arange(n)
        r = np.minimum(np.minimum(i, n - 1 - i), h)
        lo, hi = i - r, i + r + 1
    cx = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(wx, axis=0)])
    cw = np.concatenate([[0.0], np.cumsum(ww)])
    den = cw[hi] - cw[lo]
    return (cx[hi] - cx[lo]) / np.where(den > 0, den, 1.0)[:, None]


def _reinsert_ends(y: np.ndarray, m: int) -> np.ndarray:
    """Replace y[0] and y[-1] by line extrapolations of y[1..m] / y[-m-1..-2]."""
    y = y.copy()
    m = int(np.clip(m, 2, len(y) - 2))
    j = np.arange(1, m + 1, dtype=np.float64)
    for end, seg in ((0, y[1:m + 1]), (-1, y[-2:-m - 2:-1])):
        g = seg.mean(axis=0)
        t = np.linalg.svd(seg - g, full_matrices=False)[2][0]
        tau = (seg - g) @ t
        _, alpha = np.polyfit(j, tau, 1)
        y[end] = g + alpha * t
    return y


def gravity_ordered(
    xyz: np.ndarray, *, closed: bool = False, iterations: int = 3, half_window: int = 0,
    weights: Weights = "uniform", reinsert_ends: bool = True, preset: str = "paper",
) -> np.ndarray:
    """Gravity centroids of an ordered sequence (one output point per input point).

    Parameters
    ----------
    xyz : (n, d) float64 ordered points.
    closed : the sequence wraps around.
    iterations : passes (paper: 3).
    half_window : h, the neighbours of i are i−h … i+h; 0 = automatic from ``preset``.
    weights : ``"uniform"``, ``"distance"`` or an (n,) array of weights ≥ 0.
    reinsert_ends : open sequences: re-extrapolate the two end points after each pass.

    Returns
    -------
    (n, d) float64 smoothed sequence, same order.
    """
    x = _check(xyz, "gravity (ordered)", 5)
    n = len(x)
    pw = _point_weights(weights, n)
    if half_window == 0:
        h = 2 if preset == "paper" else auto_window(x, closed, factor=3.0)
    else:
        h = int(half_window)
    if h < 1:
        raise ValueError(f"half_window must be ≥ 1, or 0 for automatic (got {half_window})")
    h = min(h, max(1, (n - 1) // (2 if closed else 4)))
    y = x
    for _ in range(iterations):
        y = _window_mean(y, pw, h, closed, _is_gaussian(weights))
        if reinsert_ends and not closed:
            y = _reinsert_ends(y, h)
    return y


# --- neighbourhood centroids ----------------------------------------------------------


def _radius(x: np.ndarray, radius: float, preset: str, rng: np.random.Generator) -> float:
    if radius > 0:
        return float(radius)
    if preset == "paper":
        return 5.0 * resolution(x, sample=20_000, seed=int(rng.integers(2**31)))
    return 0.7 * group_scale(x, 2.5, rng)


def _neighbour_pool(x: np.ndarray, w: np.ndarray | None, radius: float,
                    rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray | None, float]:
    """The cloud, or a random subsample of it when a ball of ``radius`` would hold more
    than ~128 points (~48 for clouds over 200 000 points: the centroid of 48 random ball
    points is nearly as good and 3× cheaper), and the expected pool points per ball."""
    probe = x[rng.choice(len(x), min(64, len(x)), replace=False)]
    tree = cKDTree(x if len(x) <= 50_000 else x[rng.choice(len(x), 50_000, replace=False)])
    scale = len(x) / tree.n
    count = np.median(tree.query_ball_point(probe, radius, workers=-1, return_length=True))
    count *= scale
    target = 128 if len(x) <= _BIG else _POOL_BALL_BIG
    if count <= target:
        return x, w, count
    keep = rng.choice(len(x), max(int(len(x) * target / count), 64), replace=False)
    return x[keep], None if w is None else w[keep], target


def _local_fit(tree: cKDTree, pool: np.ndarray, pw: np.ndarray | None, centres: np.ndarray,
               radius: float, gaussian: bool, tangents: np.ndarray | None = None,
               slab: bool = False, normal_only: bool = True, quadratic: bool = False,
               k_max: int = 256):
    """Move every centre to the weighted centroid of the pool points within ``radius``.

    tangents : (m, d) unit directions; None = the weighted principal direction of the
        neighbourhood itself.
    slab : also require |(x − c)·t| ≤ radius/2.
    normal_only : keep only the part of the move across t.
    quadratic : instead of the centroid, the intercept a₀ of the weighted least-squares
        fit v(u) = a₀ + a₁u + a₂u² of the across-offsets v against the along-offset u
        (removes the inward bias O(r²κ) of a centroid on a bend; falls back to the
        centroid where a group has < 6 points).
    Returns (new centres (m, d), neighbour counts (m,)).
    """
    if len(centres) > _CHUNK:  # bound the (m, k, d) temporaries
        parts = [_local_fit(tree, pool, pw, centres[i:i + _CHUNK], radius, gaussian,
                            None if tangents is None else tangents[i:i + _CHUNK],
                            slab, normal_only, quadratic, k_max)
                 for i in range(0, len(centres), _CHUNK)]
        return np.vstack([p[0] for p in parts]), np.concatenate([p[1] for p in parts])
    k = min(k_max, tree.n)
    dist, idx = tree.query(centres, k=k, distance_upper_bound=radius, workers=-1)
    dist, idx = dist.reshape(len(centres), k), idx.reshape(len(centres), k)
    valid = np.isfinite(dist)
    rel = pool[np.where(valid, idx, 0)] - centres[:, None, :]
    w = valid.astype(np.float64)
    if gaussian:
        w *= np.exp(-0.5 * (np.where(valid, dist, 0.0) / (radius / 2)) ** 2)
    if pw is not None:
        w *= pw[np.where(valid, idx, 0)]
    if tangents is None and (normal_only or slab or quadratic):
        mu = np.einsum("mk,mkd->md", w, rel) / np.maximum(w.sum(axis=1), 1e-300)[:, None]
        dm = rel - mu[:, None, :]
        cov = np.einsum("mki,mkj->mij", dm * w[:, :, None], dm)
        tangents = np.linalg.eigh(cov)[1][:, :, -1]
    if slab:
        w *= np.abs(np.einsum("mkd,md->mk", rel, tangents)) <= radius / 2
    wsum = w.sum(axis=1)
    counts = (w > 0).sum(axis=1)
    dv = np.einsum("mk,mkd->md", w, rel) / np.where(wsum > 0, wsum, 1.0)[:, None]
    if quadratic:
        u = np.einsum("mkd,md->mk", rel, tangents)
        vn = rel - u[:, :, None] * tangents[:, None, :]
        scale = radius
        un = u / scale
        a = np.stack([np.ones_like(un), un, un * un], axis=2)  # (m, k, 3)
        aw = a * w[:, :, None]
        m_ = np.einsum("mki,mkj->mij", aw, a) + 1e-9 * np.eye(3)
        rhs = np.einsum("mki,mkd->mid", aw, vn)
        coef = np.linalg.solve(m_, rhs)
        ok = counts >= 6
        along = np.einsum("md,md->m", dv, tangents)
        dv[ok] = coef[ok, 0, :] + along[ok, None] * tangents[ok]
    if normal_only and tangents is not None:
        dv = dv - tangents * np.einsum("md,md->m", dv, tangents)[:, None]
    dv[wsum <= 0] = 0.0
    return centres + dv, counts


def _require(counts: np.ndarray, radius: float, what: str) -> None:
    med = float(np.median(counts)) if len(counts) else 0.0
    if med < 3:
        raise ValueError(f"gravity ({what}): radius {radius:.4g} finds a median of {med:g} "
                         "neighbours per point; increase radius (or use radius=0 for "
                         "automatic)")


def _neighbourhoods(x: np.ndarray, weights: Weights, radius: float, preset: str,
                    rng: np.random.Generator
                    ) -> tuple[float, np.ndarray, np.ndarray | None, cKDTree, int]:
    """Radius, neighbour pool (with its weights), its KD-tree and the query size k of the
    unordered modes."""
    pw = _point_weights(weights, len(x))
    r = _radius(x, radius, preset, rng)
    pool, ppw, expect = _neighbour_pool(x, pw, r, rng)
    return r, pool, ppw, cKDTree(pool), int(np.clip(2.5 * expect, 16, _K_CAP))


def gravity_stochastic(
    xyz: np.ndarray, *, iterations: int = 3, radius: float = 0.0, step: float = 0.33,
    weights: Weights = "uniform", anti_shrink: bool = True, quadratic: bool = False,
    preset: str = "paper", max_seeds: int = 10_000, seed: int = 0,
) -> np.ndarray:
    """Gravity centroids of a fully unordered cloud around well-spaced random seeds.

    Parameters
    ----------
    xyz : (n, d) float64, order ignored.
    iterations : mean-shift passes (paper: 3).
    radius : neighbourhood radius in cloud units; 0 = automatic from ``preset``.
    step : seed spacing as a fraction of ``radius`` (smaller → more output points).
    weights : ``"uniform"``, ``"distance"`` or an (n,) array.
    anti_shrink : move seeds only across the local principal direction (no drift or
        shrinkage along the curve, ends stay).
    quadratic : local quadratic fit instead of the plain centroid (see
        :func:`_local_fit`); removes the shrinkage on bends.
    max_seeds : cap on the number of seeds (output points): when the spaced subset is
        larger, a random ``max_seeds`` of it are kept.
    seed : random seed of the seed selection and subsampling.

    Returns
    -------
    (m, d) float64 unordered curve points, m ≈ curve length / (step × radius).
    """
    x = _check(xyz, "gravity (stochastic)", 5)
    rng = np.random.default_rng(seed)
    r, pool, ppw, tree, k_max = _neighbourhoods(x, weights, radius, preset, rng)
    cand = pool if len(pool) <= 8 * max_seeds else \
        pool[rng.choice(len(pool), 8 * max_seeds, replace=False)]
    y = cand[spaced_subset(cand, step * r, rng)]
    if len(y) > max_seeds:  # very dense output: a random part of the spaced seeds
        y = y[np.sort(rng.choice(len(y), max_seeds, replace=False))]
    for it in range(iterations):
        y, counts = _local_fit(tree, pool, ppw, y, r, _is_gaussian(weights),
                               normal_only=anti_shrink, quadratic=quadratic, k_max=k_max)
        if it == 0:
            _require(counts, r, "stochastic")
    return y


def _tangents(line: np.ndarray, closed: bool) -> np.ndarray:
    if closed:
        t = np.roll(line, -1, axis=0) - np.roll(line, 1, axis=0)
    else:
        t = np.gradient(line, axis=0)
    nrm = np.linalg.norm(t, axis=1, keepdims=True)
    return t / np.where(nrm > 0, nrm, 1.0)


def gravity_guided(
    xyz: np.ndarray, branches: list[np.ndarray], *, closed_branches: list[bool] | None = None,
    fixed_ends: list[tuple[bool, bool]] | None = None, iterations: int = 3,
    radius: float = 0.0, weights: Weights = "uniform", quadratic: bool = False,
    preset: str = "paper", seed: int = 0,
) -> list[np.ndarray]:
    """Refine guide polylines: each vertex moves (normally) to the slab centroid.

    Parameters
    ----------
    xyz : (n, d) float64 cloud.
    branches : guide polylines, each (m_i, d), e.g. the branches of a Trend skeleton.
    closed_branches : per branch, it is a loop (first vertex == last vertex allowed).
    fixed_ends : per branch, (start, end) vertices that stay put (junctions).
    iterations, radius, weights, preset, seed : as in :func:`gravity_stochastic`.

    Returns
    -------
    list of refined (m_i, d) polylines (same vertex counts).
    """
    x = _check(xyz, "gravity (guided)", 5)
    if not branches:
        raise ValueError("gravity (guided): the guide skeleton has no branches; run "
                         "method.trend first or use mode='stochastic'")
    rng = np.random.default_rng(seed)
    r, pool, ppw, tree, k_max = _neighbourhoods(x, weights, radius, preset, rng)
    closed_branches = closed_branches or [False] * len(branches)
    fixed_ends = fixed_ends or [(False, False)] * len(branches)
    out = []
    for line, cl, (f0, f1) in zip(branches, closed_branches, fixed_ends):
        y = np.asarray(line, dtype=np.float64)
        if y.shape[1] != x.shape[1]:
            raise ValueError(f"guide is {y.shape[1]}D but the cloud is {x.shape[1]}D")
        dup = cl and len(y) > 1 and np.allclose(y[0], y[-1])
        if dup:
            y = y[:-1]
        for _ in range(iterations):
            t = _tangents(y, cl)
            c, counts = _local_fit(tree, pool, ppw, y, r, _is_gaussian(weights), t,
                                   slab=True, quadratic=quadratic, k_max=k_max)
            if f0:
                c[0] = y[0]
            if f1:
                c[-1] = y[-1]
            y = c
        _require(counts, r, "guided")
        out.append(np.vstack([y, y[:1]]) if dup else y)
    return out


Mode = Literal["ordered", "guided", "stochastic"]
