"""The noise σ of an ordered point sequence: the scatter across the curve, from local
quadratic fits to blocks of consecutive points (robust medians).
"""

from __future__ import annotations

import numpy as np

from curveflow.nodes.geometry import as_coords, quadratic_scatter, scatter_sigma

__all__ = ["estimate_noise", "noise_and_stride"]



def estimate_noise(xyz: np.ndarray, window: int = 20) -> float:
    """σ of the scatter perpendicular to an ordered curve, per normal direction.

    Parameters
    ----------
    xyz : (n, d) float64 ordered points, n ≥ 8.
    window : points per local fit.

    Returns
    -------
    float σ (units of ``xyz``), comparable to the ``noise`` of ``synth_cloud``.

    Notes
    -----
    Consecutive blocks of ``window`` points get a local frame (PCA) and a quadratic
    y(x) fit of each normal coordinate; σ² = median(block RSS) / median(χ²_k),
    k = (window − 3)(d − 1), robust to outliers and corners. A block's principal axis
    must run along the sequence (|corr(index, principal coordinate)| ≥ 0.9 in the
    median block) for its frame to be meaningful; on dense clouds a block of
    consecutive points is a blob across the noise band, so blocks are taken from every
    s-th point with the smallest stride s = 1, 2, 4, … that passes.
    """
    return noise_and_stride(xyz, window)[0]


def noise_and_stride(xyz: np.ndarray, window: int = 20) -> tuple[float, int]:
    """σ (see :func:`estimate_noise`) and the stride at which ordered blocks cohere."""
    pts = as_coords(xyz, "points for noise estimation", 8)
    n, d = pts.shape
    w = int(min(window, n // 2))
    best = None
    stride = 1
    while n // (w * stride) >= 1:
        nb = min(n // (w * stride), 512)  # at most 512 evenly spread blocks per stride
        start = np.linspace(0, n - w * stride, nb).astype(np.int64)
        rss, x = quadratic_scatter(pts[start[:, None] + stride * np.arange(w)])
        sigma = scatter_sigma(rss, w, d)
        # the block's principal axis must follow the sequence, not cross the band
        idx = np.arange(w) - 0.5 * (w - 1)
        corr = np.abs(x @ idx) / (np.linalg.norm(x, axis=1) * np.linalg.norm(idx) + 1e-300)
        best = sigma
        if np.median(corr) >= 0.9 or nb < 4:
            break
        stride *= 2
    return float(best if best is not None else 0.0), stride
