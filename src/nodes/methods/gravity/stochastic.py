"""Gravity on a fully unordered cloud (paper §3.2.1, stochastic sampling): well-spaced
random seeds move to the weighted centroid (or local quadratic fit) of the cloud
points within a radius, a few mean-shift passes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from curveflow.graph.errors import InputError
from curveflow.nodes.geometry import as_coords, ball_count, spaced_subset
from curveflow.nodes.geometry.neighbourhood import query_workers
from curveflow.nodes.methods.gravity.common import (
    BIG,
    Weights,
    auto_radius,
    is_gaussian,
    point_weights,
)

__all__ = ["gravity_stochastic"]

_K_CAP = 256
_CHUNK = 20_000
_COUNT_CAP = 50_000  # ball counts are taken on ≤ this many points and scaled
_POOL_BALL_BIG = 48  # target pool points per neighbourhood ball on big clouds
_QUAD_COUNT = 160  # quadratic fit: points per window, sd(a₀) = 1.5σ/√N ≤ 0.12σ
_QUAD_GROW = 1.5  # … reached by growing the auto radius at most this much


def _neighbour_pool(x: np.ndarray, w: np.ndarray | None, radius: float,
                    rng: np.random.Generator, target: int = 128
                    ) -> tuple[np.ndarray, np.ndarray | None, float]:
    """The cloud, or a random subsample of it when a ball of ``radius`` would hold more
    than ``target`` points (~48 for clouds over 200 000 points: the centroid of 48 random
    ball points is nearly as good and 3× cheaper), and the expected pool points per ball."""
    count = ball_count(x, radius, rng, cap=_COUNT_CAP)
    target = target if len(x) <= BIG else _POOL_BALL_BIG
    if count <= target:
        return x, w, count
    keep = rng.choice(len(x), max(int(len(x) * target / count), 64), replace=False)
    return x[keep], None if w is None else w[keep], target


@dataclass(frozen=True)
class _Fit:
    """One pass of :func:`_local_fit`: moved centres (m, d), neighbour counts (m,) and,
    for the quadratic fit, the weighted residual covariance (m, d, d) across the
    fitted parabola (None otherwise)."""

    centres: np.ndarray
    counts: np.ndarray
    rescov: np.ndarray | None = None


def _quad_fit(rel: np.ndarray, w: np.ndarray, t: np.ndarray, scale: float
              ) -> tuple[np.ndarray, np.ndarray]:
    """Weighted least squares v(u) = a₀ + a₁u + a₂u² (u along t in units of ``scale``,
    v the (m, k, d) offsets across t). Returns coefficients (m, 3, d) and residuals
    (m, k, d)."""
    u = np.einsum("mkd,md->mk", rel, t)
    vn = rel - u[:, :, None] * t[:, None, :]
    un = u / scale
    a = np.stack([np.ones_like(un), un, un * un], axis=2)  # (m, k, 3)
    aw = a * w[:, :, None]
    m_ = aw.swapaxes(1, 2) @ a + 1e-9 * np.eye(3)
    coef = np.linalg.solve(m_, aw.swapaxes(1, 2) @ vn)
    return coef, vn - a @ coef


def _principal(rel: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(m, d) weighted principal directions of the (m, k, d) neighbourhoods."""
    mu = np.einsum("mk,mkd->md", w, rel) / np.maximum(w.sum(axis=1), 1e-300)[:, None]
    dm = rel - mu[:, None, :]
    return np.linalg.eigh((dm * w[:, :, None]).swapaxes(1, 2) @ dm)[1][:, :, -1]


def _local_fit(tree: cKDTree, pool: np.ndarray, pw: np.ndarray | None, centres: np.ndarray,
               radius: float, gaussian: bool, tangents: np.ndarray | None = None,
               slab: bool = False, normal_only: bool = True, quadratic: bool = False,
               k_max: int = 256) -> _Fit:
    """Move every centre to the weighted centroid of the pool points within ``radius``.

    tangents : (m, d) unit directions; None = the weighted principal direction of the
        neighbourhood itself.
    slab : also require |(x − c)·t| ≤ radius/2.
    normal_only : keep only the part of the move across t.
    quadratic : instead of the centroid, the intercept a₀ of the weighted least-squares
        fit v(u) = a₀ + a₁u + a₂u² of the across-offsets v against the along-offset u
        (removes the inward bias O(r²κ) of a centroid on a bend; falls back to the
        centroid where a group has < 6 points).
    """
    if len(centres) > _CHUNK:  # bound the (m, k, d) temporaries
        parts = [_local_fit(tree, pool, pw, centres[i:i + _CHUNK], radius, gaussian,
                            None if tangents is None else tangents[i:i + _CHUNK],
                            slab, normal_only, quadratic, k_max)
                 for i in range(0, len(centres), _CHUNK)]
        cov = [p.rescov for p in parts]
        return _Fit(np.vstack([p.centres for p in parts]),
                    np.concatenate([p.counts for p in parts]),
                    None if cov[0] is None else np.concatenate(cov))
    k = min(k_max, tree.n)
    dist, idx = tree.query(centres, k=k, distance_upper_bound=radius,
                           workers=query_workers(len(centres), k))
    dist, idx = dist.reshape(len(centres), k), idx.reshape(len(centres), k)
    valid = np.isfinite(dist)
    rel = pool[np.where(valid, idx, 0)] - centres[:, None, :]
    w = valid.astype(np.float64)
    if gaussian:
        w *= np.exp(-0.5 * (np.where(valid, dist, 0.0) / (radius / 2)) ** 2)
    if pw is not None:
        w *= pw[np.where(valid, idx, 0)]
    if tangents is None and (normal_only or slab or quadratic):
        tangents = _principal(rel, w)
    if slab:
        w *= np.abs(np.einsum("mkd,md->mk", rel, tangents)) <= radius / 2
    wsum = w.sum(axis=1)
    counts = (w > 0).sum(axis=1)
    dv = np.einsum("mk,mkd->md", w, rel) / np.where(wsum > 0, wsum, 1.0)[:, None]
    rescov = None
    if quadratic:
        coef, res = _quad_fit(rel, w, tangents, radius)
        ok = counts >= 6
        along = np.einsum("md,md->m", dv, tangents)
        dv[ok] = coef[ok, 0, :] + along[ok, None] * tangents[ok]
        rescov = (res * w[:, :, None]).swapaxes(1, 2) @ res
        rescov /= np.maximum(wsum - 3.0, 1.0)[:, None, None]  # 3 fitted coefficients
    if normal_only and tangents is not None:
        dv = dv - tangents * np.einsum("md,md->m", dv, tangents)[:, None]
    dv[wsum <= 0] = 0.0
    return _Fit(centres + dv, counts, rescov)


def _density_shift(y: np.ndarray, rescov: np.ndarray, radius: float) -> np.ndarray:
    """(m, d) outward shift κσₙ² n of fitted curve points ``y`` (m, d).

    The cloud is a band of offsets δ ~ N(0, σ²) drawn per unit *arc length*; per unit
    along-offset u at a point of curvature κ (unit normal n towards the centre) the
    inner side is denser by 1/(1 − κ n·δ), so any window fit — centroid or parabola —
    converges to E[n·δ] = κσₙ² inside the curve (σₙ² the variance along n). κn is
    measured on the fitted points themselves (a parabola through the points within
    2·radius: their noise is ~0.1σ and the window twice as long, so κ is an order of
    magnitude less noisy than the a₂ of one cloud window, whose error cost more than
    the bias it removed), σₙ² = nᵀ C n from the
    residual covariance C of the last cloud fit; κ is clipped to 1/radius (tighter
    bends are not resolved by the window).
    """
    tree = cKDTree(y)
    k = min(96, len(y))
    dist, idx = tree.query(y, k=k, distance_upper_bound=2.0 * radius,
                           workers=query_workers(len(y), k))
    dist, idx = dist.reshape(len(y), k), idx.reshape(len(y), k)
    w = np.isfinite(dist).astype(np.float64)
    rel = y[np.where(w > 0, idx, 0)] - y[:, None, :]
    coef = _quad_fit(rel, w, _principal(rel, w), 2.0 * radius)[0]
    kv = 2.0 * coef[:, 2, :] / (2.0 * radius) ** 2  # curvature vector κ n
    kap = np.linalg.norm(kv, axis=1)
    n = kv / np.maximum(kap, 1e-300)[:, None]
    s2 = np.einsum("mi,mij,mj->m", n, rescov, n)
    shift = -(np.minimum(kap, 1.0 / radius) * s2)[:, None] * n
    shift[w.sum(axis=1) < 8] = 0.0  # too few fitted neighbours to measure κ
    return shift


def _require(counts: np.ndarray, radius: float, what: str) -> None:
    med = float(np.median(counts)) if len(counts) else 0.0
    if med < 3:
        raise InputError(f"gravity ({what}): radius {radius:.4g} finds a median of {med:g} "
                         "neighbours per point; increase radius (or use radius=0 for "
                         "automatic)")


def _neighbourhoods(x: np.ndarray, weights: Weights, radius: float, preset: str,
                    rng: np.random.Generator, quadratic: bool = False
                    ) -> tuple[float, np.ndarray, np.ndarray | None, cKDTree, int]:
    """Radius, neighbour pool (with its weights), its KD-tree and the query size k of the
    unordered modes.

    With ``quadratic`` the pool keeps ``_QUAD_COUNT`` points per ball, and the automatic
    radius of ``preset="auto"`` grows (≤ ``_QUAD_GROW`` ×) until a ball holds that many.
    """
    pw = point_weights(weights, len(x))
    r = auto_radius(x, radius, preset, rng)
    target = _QUAD_COUNT if quadratic else 128
    if quadratic and radius <= 0 and preset == "auto" and len(x) <= BIG:
        count = ball_count(x, r, rng, cap=_COUNT_CAP)
        if count < _QUAD_COUNT:
            r *= min(_QUAD_COUNT / max(count, 1.0), _QUAD_GROW)
    pool, ppw, expect = _neighbour_pool(x, pw, r, rng, target)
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
        :func:`_local_fit`); removes the shrinkage on bends. It also keeps 160 points
        per window, grows the automatic ``preset="auto"`` radius to reach them, and
        ends with the density correction (Notes).
    max_seeds : cap on the number of seeds (output points): when the spaced subset is
        larger, a random ``max_seeds`` of it are kept.
    seed : random seed of the seed selection and subsampling.

    Returns
    -------
    (m, d) float64 unordered curve points, m ≈ curve length / (step × radius).

    Notes
    -----
    With ``quadratic`` the auto radius grows (≤ 1.5×) until a window holds 160 points and
    the points are moved out by the inward density bias κσ² of a bent band; the
    derivation and the measured d% are in ``docs/methods.md`` (Gravity).
    """
    x = as_coords(xyz, "gravity (stochastic)", 5, spread=True)
    rng = np.random.default_rng(seed)
    r, pool, ppw, tree, k_max = _neighbourhoods(x, weights, radius, preset, rng, quadratic)
    cand = pool if len(pool) <= 8 * max_seeds else \
        pool[rng.choice(len(pool), 8 * max_seeds, replace=False)]
    y = cand[spaced_subset(cand, step * r, rng)]
    if len(y) > max_seeds:  # very dense output: a random part of the spaced seeds
        y = y[np.sort(rng.choice(len(y), max_seeds, replace=False))]
    for it in range(iterations):
        fit = _local_fit(tree, pool, ppw, y, r, is_gaussian(weights),
                         normal_only=anti_shrink, quadratic=quadratic, k_max=k_max)
        if it == 0:
            _require(fit.counts, r, "stochastic")
        y = fit.centres
    if quadratic and fit.rescov is not None and len(y) >= 8:
        y = y + _density_shift(y, fit.rescov, r)
    return y
