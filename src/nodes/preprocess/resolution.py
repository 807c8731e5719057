"""Point-cloud resolution: the mean nearest-neighbour distance (paper §2/§3).

The paper sizes every neighbourhood (search radii, group sizes) from the spacing of the
input points; this is that spacing.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from curveflow.nodes.preprocess.polyline import as_coords

__all__ = ["resolution"]


def resolution(xyz: np.ndarray, sample: int | None = None, seed: int = 0,
               tree: cKDTree | None = None) -> float:
    """Mean distance from each distinct point to its nearest distinct neighbour.

    Parameters
    ----------
    xyz : (n, d) float64, d ∈ {2, 3}, at least two distinct points.
    sample : average over at most this many random query points (``seed``), each
        taking its nearest neighbour at a positive distance among its 8 nearest — the
        fast estimate the methods use on big clouds; None = exact, over every distinct
        point.
    tree : a KD-tree over ``xyz`` to re-use (sampled estimate only).

    Returns
    -------
    float, in the units of ``xyz``: ``mean_i min_{j≠i} |x_i − x_j|`` over the distinct
    positions.

    Notes
    -----
    Exactly coincident points (duplicates from merged scans or tiled exports) would give
    zero nearest-neighbour distances and drag the mean towards 0, so duplicates are
    collapsed first (``np.unique`` on rows) and the mean is taken over distinct
    positions. Near-duplicates are kept: they are real, dense samples. O(n log n).
    """
    if sample is not None:
        return _sampled(as_coords(xyz, "resolution input", 2), sample, seed, tree)
    pts = np.unique(as_coords(xyz, "resolution input", 2), axis=0)
    if len(pts) < 2:
        raise ValueError("resolution needs at least two distinct points (all points coincide)")
    d, _ = cKDTree(pts).query(pts, k=2, workers=-1)
    return float(d[:, 1].mean())


def _sampled(pts: np.ndarray, sample: int, seed: int, tree: cKDTree | None) -> float:
    tree = tree if tree is not None else cKDTree(pts)
    q = pts
    if len(pts) > sample:
        q = pts[np.random.default_rng(seed).choice(len(pts), sample, replace=False)]
    d, _ = tree.query(q, k=min(len(pts), 8), workers=-1)
    d = np.where(d > 0, d, np.inf).min(axis=1)  # first positive distance: skips duplicates
    d = d[np.isfinite(d)]
    if len(d) == 0:
        raise ValueError("resolution needs at least two distinct points (all points coincide)")
    return float(d.mean())
