"""The curve scale of a cloud: the smallest neighbourhoods that look like a piece of line.

A noisy band around a curve looks like a blob at small scales (neighbourhoods inside the
noise band are round) and like a line once the neighbourhood reaches across the band and
along the curve. The *curve scale* is the smallest k-nearest-neighbour group whose median
elongation √(λ₁/λ₂) (the two largest eigenvalues of the group's covariance) reaches a
threshold, 2.5 by default. Crawling sizes its groups from it, Gravity its automatic
radius, the cloud analysis its noise estimate. For a band of σ around a smooth curve the
group radius is ≈ 5σ.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from curveflow.nodes.geometry.neighbourhood import KnnQuery, query_workers

__all__ = ["CANDIDATES", "CurveScale", "GroupFrames", "ScaleTrial", "curve_scale", "elongation",
           "group_means", "pca", "robust_spread", "running_sums", "sorted_median"]

CANDIDATES = (6, 8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256)  # neighbour counts tried
_TRIM = 5.0  # robust spread: neighbours beyond 5 × the median distance from the axis out
# curve_scale asks the KD-tree for this many neighbours first (most clouds reach the
# threshold by then), 4× as many each time the search goes past them (a 256-neighbour
# query of every centre costs more than the search it serves)
_FIRST_QUERY = 32


def pca(nb: np.ndarray, mean: np.ndarray | None = None
        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Batched PCA of neighbourhoods ``nb`` (q, k, d): means (q, d), eigenvalues (q, d)
    of the covariance (divided by k) in descending order, eigenvectors (q, d, d)
    (column j ↔ eigenvalue j). ``mean``: the means when the caller has them (exactly
    ``nb.mean(axis=1)``, e.g. from :func:`running_sums`)."""
    mu, _, w, v = _centred_pca(nb, mean)
    return mu, w, v


def _centred_pca(nb: np.ndarray, mean: np.ndarray | None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`pca`'s means, the centred groups nb − μ (q, k, d), eigenvalues, vectors."""
    mu = group_means(nb) if mean is None else mean
    c = nb - mu[:, None, :]
    w, v = np.linalg.eigh(c.swapaxes(1, 2) @ c / nb.shape[1])
    return mu, c, w[:, ::-1], v[:, :, ::-1]


def running_sums(groups: np.ndarray) -> np.ndarray:
    """(q, k, d) → (q, k, d): ``[:, j]`` the sum of each group's first j + 1 points.

    ``running_sums(g)[:, j] / (j + 1)`` is bitwise ``g[:, : j + 1].mean(axis=1)``: NumPy
    adds along a middle axis one row after the other (no pairwise summation), as the
    cumulative sum does; so the means of every prefix size cost one pass.
    """
    return np.cumsum(groups, axis=1)


def group_means(groups: np.ndarray) -> np.ndarray:
    """(q, k, d) → (q, d): bitwise ``groups.mean(axis=1)``, from :func:`running_sums`
    (NumPy's cumulative sum along the middle axis runs ~2× faster than its mean there,
    whose inner loops are only d long)."""
    return running_sums(groups)[:, -1] / groups.shape[1]


def sorted_median(a: np.ndarray) -> np.ndarray:
    """``np.median(a, axis=-1)``, bitwise for NaN-free ``a`` (..., m), from one sort:
    the middle value, or the mean of the two middle ones (NumPy sorts rows of floats
    several times faster than ``np.median`` partitions them, and without its checks)."""
    s = np.sort(a, axis=-1)
    h = a.shape[-1] // 2
    return s[..., h] if a.shape[-1] % 2 else (s[..., h - 1] + s[..., h]) / 2


def robust_spread(nb: np.ndarray, mean: np.ndarray | None = None) -> np.ndarray:
    """Eigenvalues (q, d), descending, of neighbourhoods (q, k, d) without their
    stragglers: a first PCA gives each point's distance ρ from the principal line; the
    covariance is recomputed on the points with ρ ≤ 5 × the neighbourhood's median ρ
    (in the groups where that leaves some out; the others keep the first eigenvalues).
    ``mean``: the groups' means when the caller has them (as :func:`pca`).

    A few scattered outliers in a neighbourhood (their ρ is large, and enters squared)
    would otherwise swamp λ₂ and hide an elongated band; a Gaussian band keeps all but
    ~10⁻³ of its points (a tighter cut made small clean neighbourhoods look elongated).
    Planar groups take :func:`_robust_spread_2d`: the same numbers to rounding, in
    closed form.
    """
    mu = group_means(nb) if mean is None else mean
    if nb.shape[2] == 2:
        return _robust_spread_2d(nb, mu)
    _, c, w, v = _centred_pca(nb, mu)
    # ρ = |c − (c·v₁)v₁| = ‖(c·v₂, c·v₃)‖: the coordinates across the line in the
    # (orthonormal) eigenbasis, one batched product instead of building c − (c·v₁)v₁
    # (ρ only decides which points are kept: a last-bit difference from the other form
    # matters only to a point exactly at the cut)
    across = c @ v[:, :, 1:]
    rho = np.sqrt(np.add.reduce(across * across, axis=2))
    keep = rho <= _TRIM * sorted_median(rho)[:, None]
    cut = np.flatnonzero(~keep.all(axis=1))  # the groups with stragglers
    if not len(cut):  # nothing trimmed: the second covariance is the first
        return w
    kept = keep[cut].astype(float)
    cnt = kept.sum(axis=1)
    g = nb[cut]
    mu2 = np.einsum("qk,qki->qi", kept, g) / cnt[:, None]
    c2 = (g - mu2[:, None, :]) * np.sqrt(kept)[:, :, None]
    w = w.copy()
    w[cut] = np.linalg.eigvalsh(c2.swapaxes(1, 2) @ c2 / cnt[:, None, None])[:, ::-1]
    return w


def _eigen_2x2(sxx: np.ndarray, sxy: np.ndarray, syy: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (λ₁ ≥ λ₂, each (q,)) of symmetric 2 × 2 matrices [[sxx, sxy], [sxy,
    syy]]: (sxx + syy)/2 ± √(((sxx − syy)/2)² + sxy²)."""
    mid, rad = 0.5 * (sxx + syy), np.hypot(0.5 * (sxx - syy), sxy)
    return mid + rad, mid - rad


def _robust_spread_2d(nb: np.ndarray, mean: np.ndarray) -> np.ndarray:
    """:func:`robust_spread` of planar groups (q, k, 2) in closed form: the covariance's
    three entries as sums over the group, its eigenvalues by :func:`_eigen_2x2`, the
    principal axis at φ = ½·atan2(2·sxy, sxx − syy) and ρ = |c·n| along the normal n =
    (−sin φ, cos φ); a trimmed group's covariance is Σ kept·c·cᵀ/m − c̄·c̄ᵀ over its m
    kept centred points c (mean c̄). The same numbers as the batched ``eigh`` to
    rounding (≤ 1e-15 relative on the cloud analysis' groups) in half its time: the
    curve-scale search spends most of the analysis of a noisy 400-point section here
    (variable_density/2D σ = 0.03: 6.4 → 3.9 ms of the search's 12.8 ms)."""
    cx = nb[..., 0] - mean[:, :1]  # contiguous (q, k): the sums below run ~2× faster
    cy = nb[..., 1] - mean[:, 1:]
    k = nb.shape[1]
    sxx, sxy, syy = (np.einsum("qk,qk->q", a, b) / k for a, b in ((cx, cx), (cx, cy), (cy, cy)))
    l1, l2 = _eigen_2x2(sxx, sxy, syy)
    phi = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
    rho = np.abs(cy * np.cos(phi)[:, None] - cx * np.sin(phi)[:, None])
    w = np.column_stack([l1, l2])
    keep = rho <= _TRIM * sorted_median(rho)[:, None]
    cut = np.flatnonzero(~keep.all(axis=1))  # the groups with stragglers
    if len(cut):
        kept = keep[cut].astype(float)
        cnt = kept.sum(axis=1)
        kx, ky, gx, gy = cx[cut], cy[cut], cx[cut] * kept, cy[cut] * kept
        mx, my = gx.sum(axis=1) / cnt, gy.sum(axis=1) / cnt
        w[cut, 0], w[cut, 1] = _eigen_2x2(
            np.einsum("qk,qk->q", gx, kx) / cnt - mx * mx,
            np.einsum("qk,qk->q", gx, ky) / cnt - mx * my,
            np.einsum("qk,qk->q", gy, ky) / cnt - my * my)
    return w


def _pca_frames(nb: np.ndarray, mean: np.ndarray | None) -> GroupFrames:
    """The :class:`GroupFrames` of neighbourhoods (q, k, d): their points centred and
    their covariances' eigenvectors, as :func:`pca` computes them."""
    _, c, _, v = _centred_pca(nb, mean)
    return GroupFrames(c, v[:, :, ::-1])


@dataclass(frozen=True)
class GroupFrames:
    """The PCA frames of neighbourhoods (q, k, d): ``centred`` the points minus their
    group's mean (q, k, d), ``axes`` the eigenvectors of each group's covariance (q, d,
    d), ascending (column j ↔ the j-th smallest eigenvalue: the last one is the
    principal axis), as ``numpy.linalg.eigh`` gives them."""

    centred: np.ndarray
    axes: np.ndarray


def elongation(groups: np.ndarray, robust: bool = False, mean: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """Per group (m, k, d): elongation √(λ₁/λ₂) and flatness √(λ₂/λ₃) (1 in 2D) of its
    covariance eigenvalues λ₁ ≥ λ₂ ≥ λ₃; ``robust`` uses :func:`robust_spread`;
    ``mean``: the groups' means when the caller has them (as :func:`pca`)."""
    if robust:
        return _spread_ratios(np.maximum(robust_spread(groups, mean), 1e-300)[:, ::-1])
    mu = group_means(groups) if mean is None else mean
    d = groups - mu[:, None, :]
    return _spread_ratios(np.linalg.eigvalsh(d.swapaxes(1, 2) @ d))


def _spread_ratios(lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`elongation` of the eigenvalues (m, d), ascending. A group with no spread
    across its axis (two points, or collinear ones) is infinitely elongated: the ratio
    overflows to inf, which is meant, so the overflow is not warned of."""
    with np.errstate(over="ignore"):
        el = np.sqrt(lam[:, -1] / np.maximum(lam[:, -2], 1e-300))
        if lam.shape[1] < 3:
            return el, np.ones(len(lam))
        return el, np.sqrt(np.maximum(lam[:, -2], 0.0) / np.maximum(lam[:, 0], 1e-300))


@dataclass(frozen=True)
class ScaleTrial:
    """One group size tried: pool size, k, median elongation, median flatness, median
    distance to the k-th neighbour (cloud units)."""

    pool: int
    k: int
    elongation: float
    flatness: float
    radius: float


@dataclass(frozen=True)
class CurveScale:
    """Result of :func:`curve_scale`.

    reached : some group size reached the elongation threshold.
    k : that group size (neighbours besides the centre point), or the last one tried.
    radius : median distance to the k-th neighbour on the final pool (cloud units).
    pool : (m,) int64 indices into the input of the points searched last (the input
        thinned by random halves).
    trials : every group size tried, in order.
    neighbours : when reached, the last KD-tree query: the centres (indices into
        ``pool``) and their nearest neighbours in the pool, k of them or more.
    frames : when reached with ``robust``, the :class:`GroupFrames` of the last trial's
        groups (each centre and its k nearest, rows in the order of
        ``neighbours.centres``; a local quadratic fit at that scale starts from them).
    """

    reached: bool
    k: int | None
    radius: float | None
    pool: np.ndarray
    trials: tuple[ScaleTrial, ...]
    neighbours: KnnQuery | None = None
    frames: GroupFrames | None = None


def curve_scale(x: np.ndarray, rng: np.random.Generator, *, threshold: float = 2.5,
                samples: int = 256, candidates: Sequence[int] = CANDIDATES,
                robust: bool = False, min_pool: int = 128) -> CurveScale:
    """Search the smallest elongated neighbourhood size.

    For ``samples`` random centres of the pool and k = each of ``candidates`` (ascending,
    k < pool size), the group of a centre is the centre and its k nearest neighbours; the
    search stops at the first k whose median elongation (:func:`elongation`) reaches
    ``threshold``. When none does on this pool, the pool is halved at random (which
    doubles the radius per k) and the search starts again, until the pool has fewer
    than ``min_pool`` points (or 5).

    Parameters
    ----------
    x : (n, d) float64 cloud (distinct points; duplicates make groups look smaller).
    rng : draws the centres, then the halvings.
    threshold : elongation to reach (2–4 sensible).
    robust : use :func:`robust_spread` (outliers in a group do not hide its elongation).

    Returns
    -------
    :class:`CurveScale`. O(samples · k_max log n) per pool.
    """
    pool = np.arange(len(x))
    trials: list[ScaleTrial] = []
    while True:
        px = x[pool]
        tree = cKDTree(px)
        centres = rng.choice(len(px), min(samples, len(px)), replace=False)
        seeds = px[centres]
        kmax = min(candidates[-1], len(px) - 1)
        if kmax < 4:
            break
        kq = 0  # neighbours queried so far: a few candidates' worth, 4× more when needed
        for k in candidates:
            if k > kmax:
                break
            if k > kq:
                kq = min(kmax, max(4 * kq, _FIRST_QUERY, k))
                dist, idx = tree.query(seeds, k=kq + 1,
                                       workers=query_workers(len(seeds), kq + 1))
                groups = px[idx]  # every trial up to kq takes a prefix of these
                sums = running_sums(groups)
            mean = sums[:, k] / (k + 1)
            el, flat = elongation(groups[:, : k + 1], robust, mean)
            trial = ScaleTrial(len(px), k, float(sorted_median(el)),
                               float(sorted_median(flat)), float(sorted_median(dist[:, k])))
            trials.append(trial)
            if trial.elongation >= threshold:
                frames = _pca_frames(groups[:, : k + 1], mean) if robust else None
                return CurveScale(True, k, trial.radius, pool, tuple(trials),
                                  KnnQuery(tree, centres, dist, idx), frames)
        if len(px) < min_pool:
            break
        pool = pool[rng.choice(len(pool), len(pool) // 2, replace=False)]
    last = trials[-1] if trials else None
    return CurveScale(False, last and last.k, last and last.radius, pool, tuple(trials))
