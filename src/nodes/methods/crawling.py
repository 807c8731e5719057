"""The Crawling method (paper §3.1.2): midpoints of least-squares lines ("FitLines")
fitted to random groups of N neighbouring points, repeated for a few iterations.

How the paper's "stochastic traversal" is realised (vectorised)
---------------------------------------------------------------
The paper walks through the cloud: take a random group of N neighbours, fit a line,
keep its midpoint, move on along the line to the next group. A Python walk is one kNN
query and one SVD per step, far too slow for 10⁶ points, and it needs rules for closed
loops and gaps. Here one iteration does the same work in batch:

1. **random groups**: a fresh random subsample of the cloud (at most ``max_points``
   points, seeded) is the pool the groups are drawn from, and the group *centres* are a
   random, well-spaced subset of it — one random point per cubic cell of side
   ``step × ρ`` (ρ the group radius), which is what a walk with step ``step × ρ``
   visits, in any order.
2. **groups**: the N nearest pool points of every centre (one batched kNN query).
3. **FitLine**: per group the principal axis of its 3×3 (2×2) covariance
   (``np.linalg.eigh`` on all groups at once).
4. **midpoint**: the middle of the group's projected extent on its FitLine,
   g + t·(τ_min + τ_max)/2 with g the centroid and τ the projections (what a fitted
   line segment's midpoint is); ``midpoint="centroid"`` keeps g itself (less noisy).
5. the midpoints are the input of the next iteration (paper Fig. 3: two iterations);
   after the last they are put in curve order (:func:`curveflow.nodes.preprocess.
   order.order_points`: kNN-MST diameter, projection on the smoothed route), which is
   the sequence the walk would have produced.

Group size N (the paper gives no value): ``neighbours=0`` chooses it from the data
(:func:`group_scale`): the smallest N whose groups are clearly elongated (median
√(λ₁/λ₂) ≥ ``elongation``), i.e. groups that reach across the noise band and along the
curve, so a line through them is meaningful. For dense clouds the pool is thinned so
that N stays ≤ 256 while the group still spans that radius.

Known limitation (paper §4): kNN groups on tight bends are lop-sided, so closed,
high-curvature shapes contract (measured in ``tests/test_methods_crawling.py``).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from scipy.spatial import cKDTree

from curveflow.graph.errors import InputError
from curveflow.nodes.geometry import as_coords, ball_count, curve_scale, spaced_subset
from curveflow.nodes.geometry.neighbourhood import query_workers

__all__ = ["crawling", "group_scale"]


def group_scale(
    xyz: np.ndarray, elongation: float = 2.5, rng: np.random.Generator | None = None,
    samples: int = 256, pool: int = 20_000,
) -> float:
    """Radius ρ of the smallest neighbourhoods that look like a piece of line.

    The curve-scale search (:func:`curveflow.nodes.geometry.curve_scale`) on a random
    pool of ≤ ``pool`` distinct points, ``samples`` random centres and N = 6 … 256
    nearest neighbours: ρ is the median N-th-neighbour distance of the smallest N whose
    median elongation √(λ₁/λ₂) reaches ``elongation``. If none does, the pool is halved
    (which doubles the radius per N) until one does or the pool has < 128 points (then
    the last radius tried is returned). For a noise band of σ around a smooth curve
    ρ ≈ 5σ.

    Returns
    -------
    float, ρ in cloud units (> 0).
    """
    rng = np.random.default_rng(0) if rng is None else rng
    x = np.asarray(xyz, dtype=np.float64)
    x = np.unique(x, axis=0) if len(x) <= 200_000 else x
    if len(x) > pool:
        x = x[rng.choice(len(x), pool, replace=False)]
    found = curve_scale(x, rng, threshold=elongation, samples=samples)
    if found.reached:
        return max(found.radius, 1e-12)
    if found.radius is None or found.radius <= 0:
        raise InputError("could not size the neighbourhoods: the cloud has fewer than 5 "
                         "distinct points; give more points or an explicit neighbour count")
    return found.radius


def _pool(x: np.ndarray, rho: float, n_group: int, max_points: int,
          rng: np.random.Generator) -> np.ndarray:
    """Random subsample such that ~n_group points fall within ρ of a point."""
    count = ball_count(x, rho, rng, probes=64, tree=cKDTree(x))
    keep = int(min(len(x), max_points, max(n_group * 4, len(x) * 2.0 * n_group / count)))
    if keep >= len(x):
        return x
    return x[rng.choice(len(x), keep, replace=False)]


def crawl_once(
    x: np.ndarray, *, neighbours: int, step: float, midpoint: str, elongation: float,
    max_points: int, rng: np.random.Generator,
) -> np.ndarray:
    """One crawling pass: (n, d) cloud → (m, d) FitLine midpoints (unordered)."""
    rho = group_scale(x, elongation, rng)
    if neighbours == 0:
        pool = _pool(x, rho, 64, max_points, rng)
        tree = cKDTree(pool)
        # N = pool points within ρ (at least 6, at most 256)
        n_group = int(np.clip(ball_count(pool, rho, rng, probes=128, tree=tree), 6, 256))
    else:
        pool = x if len(x) <= max_points else x[rng.choice(len(x), max_points, replace=False)]
        tree = cKDTree(pool)
        n_group = int(neighbours)
    n_group = min(n_group, len(pool))
    if n_group < 3:
        raise InputError(f"crawling needs groups of ≥ 3 points (got {n_group}); "
                         "increase neighbours or give more points")
    centres = pool[spaced_subset(pool, step * rho, rng)]
    _, idx = tree.query(centres, k=n_group, workers=query_workers(len(centres), n_group))
    idx = idx.reshape(len(centres), n_group)
    g = pool[idx]
    mu = g.mean(axis=1)
    dev = g - mu[:, None, :]
    cov = np.einsum("mki,mkj->mij", dev, dev)
    _, vec = np.linalg.eigh(cov)
    t = vec[:, :, -1]  # FitLine direction
    if midpoint == "extent":
        tau = np.einsum("mkd,md->mk", dev, t)
        mu = mu + (0.5 * (tau.max(axis=1) + tau.min(axis=1)))[:, None] * t
    # neighbouring centres can share the very same group: keep one midpoint per group
    return np.unique(mu, axis=0)


def crawling(
    xyz: np.ndarray,
    *,
    iterations: int = 2,
    neighbours: int = 0,
    step: float = 0.5,
    midpoint: Literal["extent", "centroid"] = "extent",
    elongation: float = 2.5,
    max_points: int = 200_000,
    closed: bool | None = None,
    seed: int = 0,
) -> tuple[np.ndarray, bool]:
    """Crawling-method curve points of an (unordered) cloud.

    Parameters
    ----------
    xyz : (n, d) float64, d ∈ {2, 3}; order is ignored.
    iterations : passes; each pass's midpoints are the next pass's cloud (paper: 2).
    neighbours : group size N of the first pass; 0 = automatic (see
        :func:`group_scale`). Later passes always size their groups automatically (the
        midpoints are far sparser than the cloud).
    step : spacing of the group centres as a fraction of the group radius ρ
        (0.5 = groups overlap by about half). Smaller → more, denser output points.
    midpoint : ``"extent"`` (middle of the FitLine segment, paper) or ``"centroid"``.
    elongation : √(λ₁/λ₂) the automatic groups must reach (2–4 sensible).
    max_points : cap on the pool the groups are drawn from per pass (speed).
    closed : force open/closed ordering; None detects it.
    seed : random seed (the traversal is stochastic; equal seeds give equal output).

    Returns
    -------
    points : (m, d) float64 ordered curve points (m ≪ n in general).
    closed : whether the ordered result is a closed loop.
    """
    x = as_coords(xyz, "crawling", 8, spread=True)
    if iterations < 1:
        raise InputError(f"iterations must be ≥ 1 (got {iterations})")
    if not 0 < step <= 4:
        raise InputError(f"step must be in (0, 4] (got {step})")
    if neighbours and neighbours < 3:
        raise InputError(f"neighbours must be ≥ 3, or 0 for automatic (got {neighbours})")
    rng = np.random.default_rng(seed)
    for it in range(iterations):
        if len(x) < 8:
            raise InputError(f"crawling pass {it + 1} has only {len(x)} points left; use "
                             "fewer iterations, a smaller step or a denser cloud")
        # an explicit N sizes the groups of the first pass; later passes work on the
        # much sparser midpoints and size their groups automatically
        x = crawl_once(x, neighbours=neighbours if it == 0 else 0, step=step,
                       midpoint=midpoint,
                       elongation=elongation, max_points=max_points, rng=rng)
    if len(x) < 3:
        raise InputError(f"crawling produced only {len(x)} points; use a smaller step")
    from curveflow.nodes.preprocess.order import order_points

    order, is_closed = order_points(x, closed=closed)
    return x[order], bool(is_closed)
