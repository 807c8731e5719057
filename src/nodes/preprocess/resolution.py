"""Point-cloud resolution: the mean nearest-neighbour distance (paper §2/§3).

The paper sizes every neighbourhood (search radii, group sizes) from the spacing of the
input points; this is that spacing.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from curveflow.nodes.preprocess.polyline import as_coords

__all__ = ["resolution"]


def resolution(xyz: np.ndarray) -> float:
    """Mean distance from each distinct point to its nearest distinct neighbour.

    Parameters
    ----------
    xyz : (n, d) float64, d ∈ {2, 3}, at least two distinct points.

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
    pts = np.unique(as_coords(xyz, "resolution input", 2), axis=0)
    if len(pts) < 2:
        raise ValueError("resolution needs at least two distinct points (all points coincide)")
    d, _ = cKDTree(pts).query(pts, k=2, workers=-1)
    return float(d[:, 1].mean())
