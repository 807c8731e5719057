"""A cloud's scale: isolated outliers, resolution, the curve scale and the noise σ̂.

Steps 1a and 2 of :mod:`curveflow.nodes.analyze.cloud` (see its docstring for the
pipeline). All lengths are in cloud units.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from curveflow.nodes.geometry import curve_scale, quadratic_scatter, scatter_sigma
from curveflow.nodes.geometry.neighbourhood import query_workers
from curveflow.nodes.geometry.scale import sorted_median

__all__ = ["CloudScale", "cloud_scale", "isolated_outliers"]

# group sizes 8, 12, 16, … 256 points (the centre and k = 7, 11, … neighbours)
GROUPS = (8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256)
ELONGATION = 2.5  # median robust √(λ1/λ2) of a curve-scale neighbourhood
OUT_K = 8
OUT_FACTOR = 3.0
_SAMPLES = 400


@dataclass(frozen=True)
class CloudScale:
    """The neighbourhood size at which a cloud looks like a curve, and what it measures.

    k_tested, pool_sizes, elongation, flatness : per tested group size (points, centre
        included), the size of the point pool it ran on, the median robust elongation
        √(λ₁/λ₂) and flatness √(λ₂/λ₃) (1 in 2D).
    k_curve : the curve scale k* (smallest group size with elongation ≥ 2.5); None = the
        cloud is no curve.
    k_fit : group size of the noise fits (min(k*, pool − 1)).
    noise : σ̂ per normal direction (as ``synth_cloud``'s ``noise``).
    radius : median distance R from a centre to the farthest point of its k* group.
    radius_fit : the same for the k_fit groups.
    pool : (m,) int indices of the points the search kept (dense clouds are thinned).
    """

    k_tested: list[int]
    pool_sizes: list[int]
    elongation: list[float]
    flatness: list[float]
    pool: np.ndarray
    k_curve: int | None = None
    k_fit: int | None = None
    noise: float | None = None
    radius: float | None = None
    radius_fit: float | None = None

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"k_tested": self.k_tested, "pool_sizes": self.pool_sizes,
                               "elongation": self.elongation, "flatness": self.flatness,
                               "k_curve": self.k_curve}
        if self.k_curve is not None:
            out.update(k_fit=self.k_fit, noise=self.noise, radius=self.radius,
                       radius_fit=self.radius_fit)
        return out


def isolated_outliers(x: np.ndarray, tree: cKDTree) -> tuple[np.ndarray, float]:
    """(n,) bool mask of the isolated points of ``x`` (``tree`` is its KD-tree) and the
    median distance d₈ to the 8th neighbour: a point is isolated when its d₈ exceeds
    3 × the median d₈ of the cloud *and* 3 × the median d₈ of its own neighbours."""
    k = min(OUT_K, len(x) - 1)
    d, nn = tree.query(x, k=k + 1, workers=query_workers(len(x), k + 1))
    dk = d[:, -1]
    med = float(sorted_median(dk))
    local = sorted_median(dk[nn[:, 1:]])
    return (dk > OUT_FACTOR * med) & (dk > OUT_FACTOR * local), med


def cloud_scale(x: np.ndarray, rng: np.random.Generator) -> CloudScale:
    """The curve scale of ``x`` ((n, d) float64, distinct-ish inliers) and the noise σ̂.

    The search is :func:`curveflow.nodes.geometry.curve_scale` with robust spreads (a few
    outliers in a group do not hide its elongation) over groups of 8 … 256 points around
    400 random centres, thinning dense clouds by random halves. At k_fit = min(k*, m − 1)
    points, a quadratic fitted to each group around 400 fresh centres of the final pool
    gives σ̂² = median(RSS) / median(χ²_{(k_fit−3)(d−1)})
    (:func:`~curveflow.nodes.geometry.quadratic_scatter`, :func:`~curveflow.nodes.
    geometry.scatter_sigma`).
    """
    d = x.shape[1]
    found = curve_scale(x, rng, threshold=ELONGATION, samples=_SAMPLES,
                        candidates=tuple(g - 1 for g in GROUPS), robust=True)
    trials = found.trials
    base = {"k_tested": [t.k + 1 for t in trials], "pool_sizes": [t.pool for t in trials],
            "elongation": [t.elongation for t in trials],
            "flatness": [t.flatness if d == 3 else 0.0 for t in trials], "pool": found.pool}
    if not found.reached:
        return CloudScale(**base)
    kstar = int(found.k) + 1  # type: ignore[arg-type]
    px = x[found.pool]
    kfit = int(min(kstar, len(px) - 1))
    q = rng.choice(len(px), min(_SAMPLES, len(px)), replace=False)
    # the search's last query holds these groups when q are among its centres (all of
    # them when the pool is no larger than the sample)
    dist, nn = found.neighbours.of(q, kfit)  # type: ignore[union-attr]
    # ... and its last trial their PCA frames, when q are all its centres (only the
    # median of rss is read: the order of the groups does not matter)
    every = len(q) == len(px) == len(found.neighbours.centres)  # type: ignore[union-attr]
    frames = found.frames if every and kfit == kstar else None
    rss, _ = quadratic_scatter(px[nn] if frames is None else frames)
    return CloudScale(**base, k_curve=kstar, k_fit=kfit, noise=scatter_sigma(rss, kfit, d),
                      radius=float(found.radius),  # type: ignore[arg-type]
                      radius_fit=float(sorted_median(dist[:, -1])))
