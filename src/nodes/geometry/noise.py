"""Robust noise estimates: the scatter σ of a band of points across the curve it samples.

σ is per normal direction (the ``noise`` of ``synth_cloud``: offsets N(0, σ²) in each of
the d − 1 directions normal to the curve), in cloud units. Estimates take medians over
many local groups, so corners, ends and outliers (a minority of the groups) do not move
them.
"""

from __future__ import annotations

import numpy as np

from curveflow.nodes.geometry.scale import GroupFrames, group_means, sorted_median

__all__ = ["CHI_MEDIAN", "median_chi2", "quadratic_residuals", "quadratic_scatter",
           "scatter_sigma"]

# Median of the χ distribution with k degrees of freedom (the norm of a k-dimensional
# standard normal vector), to 4 digits: a half-normal (k = 1), Rayleigh (2), Maxwell (3).
# median(‖δ‖) = CHI_MEDIAN[k]·σ for δ ~ N(0, σ² I_k).
CHI_MEDIAN = {1: 0.6745, 2: 1.1774, 3: 1.5382}


def median_chi2(k: float) -> float:
    """Median of the χ²_k distribution, k(1 − 2/(9k))³ (Wilson–Hilferty; relative error
    +3.4 % at k = 1, +1.3 % at k = 2, < 1 % for k ≥ 3)."""
    return k * (1.0 - 2.0 / (9.0 * k)) ** 3


def quadratic_residuals(groups: np.ndarray, weights: np.ndarray | None = None
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Residuals of a local quadratic curve through each group.

    Each group (b, w, d) gets its PCA frame (t along the principal axis, the d − 1
    normal coordinates y); every normal coordinate is fitted by least squares as
    y ≈ β₀ + β₁t + β₂t² (the curve's local osculating parabola, so curvature does not
    count as noise). ``weights`` (b, w) ≥ 0, at least 3 positive per group: the frame
    (weighted mean and covariance) and the least squares weigh each point by it (0
    leaves a point out of the fit; its residual is still given).

    Returns
    -------
    res : (b, w, d − 1) float64 residuals of the normal coordinates, cloud units.
    t : (b, w) float64 principal coordinates of the points (centred on the (weighted)
        mean), cloud units.
    """
    if weights is None:
        blk = groups - group_means(groups)[:, None, :]
        cov = blk.swapaxes(1, 2) @ blk / groups.shape[1]
    else:
        cnt = weights.sum(axis=1)
        mean = np.einsum("bw,bwd->bd", weights, groups) / cnt[:, None]
        blk = groups - mean[:, None, :]
        cov = (blk * weights[:, :, None]).swapaxes(1, 2) @ blk / cnt[:, None, None]
    _, evecs = np.linalg.eigh(cov)
    return _fit_quadratics(GroupFrames(blk, evecs), weights)


def _fit_quadratics(frames: GroupFrames, weights: np.ndarray | None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`quadratic_residuals` of groups in their (weighted) PCA frames."""
    loc = frames.centred @ frames.axes  # last column = principal axis
    x, y = loc[:, :, -1], loc[:, :, :-1]
    v = np.stack([np.ones_like(x), x, x * x], axis=2)
    vt = v.swapaxes(1, 2) if weights is None else (v * weights[:, :, None]).swapaxes(1, 2)
    beta = np.linalg.solve(vt @ v + 1e-300 * np.eye(3), vt @ y)  # 1e-300: never singular
    return y - v @ beta, x


def quadratic_scatter(groups: np.ndarray | GroupFrames) -> tuple[np.ndarray, np.ndarray]:
    """The residual sum of squares of :func:`quadratic_residuals` (unweighted) of the
    groups (b, w, d), or of the groups whose PCA frames the caller has
    (:class:`~curveflow.nodes.geometry.scale.GroupFrames`: the same numbers, without
    computing the frames again).

    Returns
    -------
    rss : (b,) float64 residual sum of squares of each group over its (w)(d − 1) normal
        coordinates, squared cloud units; for a band of Gaussian scatter σ it is
        σ²·χ²_{(w−3)(d−1)}.
    t : (b, w) float64 principal coordinates of the points (centred), cloud units.
    """
    res, x = _fit_quadratics(groups, None) if isinstance(groups, GroupFrames) else \
        quadratic_residuals(groups)
    return (res ** 2).sum(axis=(1, 2)), x


def scatter_sigma(rss: np.ndarray, w: int, d: int) -> float:
    """σ from the residuals of :func:`quadratic_scatter` over groups of w points in d
    dimensions: σ² = median(rss) / median(χ²_k), k = (w − 3)(d − 1) (robust to the
    groups at corners, ends and outliers)."""
    return float(np.sqrt(sorted_median(rss) / median_chi2((w - 3) * (d - 1))))
