"""A cloud's scale: isolated outliers, resolution, the curve scale and the noise σ̂.

Steps 1a and 2 of :mod:`curveflow.nodes.analyze.cloud` (see its docstring for the
pipeline). All lengths are in cloud units.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["CurveScale", "curve_scale", "isolated_outliers", "pca", "resolution"]

K_CANDIDATES = (8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256)
ELONGATION = 2.5  # median √(λ1/λ2) of a curve-scale neighbourhood
OUT_K = 8
OUT_FACTOR = 3.0
_TRIM = 5.0  # elongation: neighbours farther than 5 × the median from the principal line out
_SAMPLES = 400


@dataclass(frozen=True)
class CurveScale:
    """The neighbourhood size at which a cloud looks like a curve, and what it measures.

    k_tested, pool_sizes, elongation, flatness : per tested kNN size k, the size of the
        point pool it ran on, the median elongation √(λ₁/λ₂) and (3D) flatness √(λ₂/λ₃).
    k_curve : the curve scale k* (smallest k with elongation ≥ 2.5); None = no curve.
    k_fit : neighbourhood size of the noise fits (min(k*, pool − 1)).
    noise : σ̂ per normal direction (as ``synth_cloud``'s ``noise``).
    radius : median distance to the k*-th neighbour, R.
    radius_fit : median distance to the k_fit-th neighbour.
    pool : (m,) int indices of the points the search kept (dense clouds are thinned).
    """

    k_tested: list[int]
    pool_sizes: list[int]
    elongation: list[float]
    flatness: list[float]
    k_curve: int | None = None
    k_fit: int | None = None
    noise: float | None = None
    radius: float | None = None
    radius_fit: float | None = None
    pool: np.ndarray = field(default_factory=lambda: np.arange(0), repr=False)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"k_tested": self.k_tested, "pool_sizes": self.pool_sizes,
                               "elongation": self.elongation, "flatness": self.flatness,
                               "k_curve": self.k_curve}
        if self.k_curve is not None:
            out.update(k_fit=self.k_fit, noise=self.noise, radius=self.radius,
                       radius_fit=self.radius_fit)
        return out


def pca(nb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Batched PCA of neighbourhoods (q, k, d): means (q, d), eigenvalues (q, d)
    descending, eigenvectors (q, d, d) (column j ↔ eigenvalue j)."""
    mu = nb.mean(axis=1)
    c = nb - mu[:, None, :]
    w, v = np.linalg.eigh(np.einsum("qki,qkj->qij", c, c) / nb.shape[1])
    return mu, w[:, ::-1], v[:, :, ::-1]


def _robust_spread(nb: np.ndarray) -> np.ndarray:
    """Eigenvalues (q, d), descending, of neighbourhoods (q, k, d) without their
    stragglers: a first PCA gives each point's distance ρ from the principal line; the
    covariance is recomputed on the points with ρ ≤ 5 × the neighbourhood's median ρ.
    A few scattered outliers in a neighbourhood (their ρ is large, and enters squared)
    would otherwise swamp λ₂ and hide an elongated band; a Gaussian band keeps all but
    ~10⁻³ of its points (a tighter cut made small clean neighbourhoods look elongated)."""
    mu, _, v = pca(nb)
    c = nb - mu[:, None, :]
    along = np.einsum("qki,qi->qk", c, v[:, :, 0])
    rho = np.linalg.norm(c - along[:, :, None] * v[:, None, :, 0], axis=2)
    keep = (rho <= _TRIM * np.median(rho, axis=1, keepdims=True)).astype(float)
    cnt = keep.sum(axis=1)
    mu2 = np.einsum("qk,qki->qi", keep, nb) / cnt[:, None]
    c2 = (nb - mu2[:, None, :]) * np.sqrt(keep)[:, :, None]
    w = np.linalg.eigvalsh(np.einsum("qki,qkj->qij", c2, c2) / cnt[:, None, None])
    return w[:, ::-1]


def _median_chi2(k: float) -> float:
    return k * (1.0 - 2.0 / (9.0 * k)) ** 3


def isolated_outliers(x: np.ndarray, tree: cKDTree) -> tuple[np.ndarray, float]:
    """(n,) bool mask of the isolated points of ``x`` (``tree`` is its KD-tree) and the
    median distance d₈ to the 8th neighbour: a point is isolated when its d₈ exceeds
    3 × the median d₈ of the cloud *and* 3 × the median d₈ of its own neighbours."""
    k = min(OUT_K, len(x) - 1)
    d, nn = tree.query(x, k=k + 1, workers=-1)
    dk = d[:, -1]
    med = float(np.median(dk))
    local = np.median(dk[nn[:, 1:]], axis=1)
    return (dk > OUT_FACTOR * med) & (dk > OUT_FACTOR * local), med


def resolution(x: np.ndarray, rng: np.random.Generator | None = None,
               max_queries: int = 200_000) -> float:
    """Mean distance from a point to its nearest distinct neighbour (0.0 if there is
    none), over at most ``max_queries`` points (the first ones, or a random sample when
    ``rng`` is given)."""
    if rng is None:
        q = x[:max_queries]
    else:
        q = x[rng.choice(len(x), min(len(x), max_queries), replace=False)]
    dd, _ = cKDTree(x).query(q, k=2, workers=-1)
    pos = dd[:, 1][dd[:, 1] > 0]
    return float(pos.mean()) if len(pos) else 0.0


def curve_scale(x: np.ndarray, rng: np.random.Generator) -> CurveScale:
    """Smallest kNN size whose neighbourhoods are elongated, and the noise σ̂ there.

    Around 400 random points, k runs through 8, 12, 16, … 256 (≤ n/2); the curve scale
    k* is the first k whose median robust elongation is ≥ 2.5. Dense clouds are thinned
    (random halves) until k* is reached with k ≤ 256, so the search stays cheap. At
    k_fit = min(k*, m − 1) a quadratic y(t) fitted to each neighbourhood in its PCA
    frame gives σ̂² = median(RSS) / median(χ²_{(k_fit−3)(d−1)}).
    """
    n, d = x.shape
    pool = np.arange(n)
    elong, flat, ktest, sizes = [], [], [], []
    kstar = None
    while kstar is None:
        m = len(pool)
        px = x[pool]
        tree = cKDTree(px)
        q = px[rng.choice(m, min(_SAMPLES, m), replace=False)]
        ks = [k for k in K_CANDIDATES if k <= m // 2] or [max(3, m // 2)]
        if elong:  # after thinning, continue above the scale already tested
            ks = [k for k in ks if k >= K_CANDIDATES[-1] // 2] or ks
        for k in ks:
            _, nn = tree.query(q, k=k, workers=-1)
            w = np.maximum(_robust_spread(px[nn]), 1e-300)
            e = float(np.median(np.sqrt(w[:, 0] / w[:, 1])))
            elong.append(e)
            ktest.append(k)
            sizes.append(m)
            flat.append(float(np.median(np.sqrt(w[:, 1] / w[:, -1]))) if d == 3 else 0.0)
            if e >= ELONGATION:
                kstar = k
                break
        if kstar is None:
            if m < 128:
                break
            pool = np.sort(rng.choice(pool, m // 2, replace=False))
    if kstar is None:
        return CurveScale(ktest, sizes, elong, flat, pool=pool)
    px = x[pool]
    tree = cKDTree(px)
    kfit = int(min(kstar, len(px) - 1))
    dist, nn = tree.query(q, k=kfit, workers=-1)
    nb = px[nn]
    mu, _, v = pca(nb)
    loc = np.einsum("qki,qij->qkj", nb - mu[:, None, :], v)
    t, y = loc[:, :, 0], loc[:, :, 1:]
    a = np.stack([np.ones_like(t), t, t * t], axis=2)
    ata = np.einsum("qki,qkj->qij", a, a) + 1e-12 * np.eye(3)
    beta = np.linalg.solve(ata, np.einsum("qki,qkm->qim", a, y))
    rss = ((y - np.einsum("qki,qim->qkm", a, beta)) ** 2).sum(axis=(1, 2))
    sigma = float(np.sqrt(np.median(rss) / _median_chi2((kfit - 3) * (d - 1))))
    _, nn_s = tree.query(q, k=kstar, workers=-1)
    radius = float(np.median(np.linalg.norm(px[nn_s[:, -1]] - q, axis=1)))
    return CurveScale(ktest, sizes, elong, flat, kstar, kfit, sigma, radius,
                      float(np.median(dist[:, -1])), pool)
