"""Uniform arc-length resampling of ordered polylines (open or closed)."""

from __future__ import annotations

import numpy as np

from curveflow.nodes.preprocess.polyline import arc_length, as_coords

__all__ = ["resample_polyline"]


def resample_polyline(
    xyz: np.ndarray, count: int | None = None, spacing: float | None = None,
    closed: bool = False,
) -> np.ndarray:
    """Points at equal arc-length steps along an ordered polyline.

    Parameters
    ----------
    xyz : (n, d) float64 ordered vertices, n ≥ 2 (closed: the loop closes from the last
        vertex back to the first; do not repeat the first vertex).
    count : number of output points (≥ 2). Open: both ends included, step L/(count−1).
        Closed: the seam is not doubled, step L/count.
    spacing : target step (curve units, > 0) instead of ``count``; the step is adjusted
        to divide the length exactly (count = round(L / spacing) (+1 when open)).

    Returns
    -------
    (count, d) float64 points on the polyline (linear interpolation between vertices).
    """
    pts = as_coords(xyz, "polyline to resample", 2)
    if (count is None) == (spacing is None):
        raise ValueError("give exactly one of count (number of points) or spacing (step)")
    s = arc_length(pts, closed)
    length = s[-1]
    if length <= 0:
        raise ValueError("polyline has zero length (all vertices coincide)")
    if spacing is not None:
        if not spacing > 0:
            raise ValueError(f"spacing must be > 0 (got {spacing})")
        count = max(2, round(length / spacing) + (0 if closed else 1))
    if count is None or count < 2:
        raise ValueError(f"count must be ≥ 2 (got {count})")
    verts = np.vstack([pts, pts[:1]]) if closed else pts
    u = np.linspace(0.0, length, count, endpoint=not closed)
    # duplicate vertices give flat stretches in s; np.interp handles them (first match)
    return np.column_stack([np.interp(u, s, verts[:, i]) for i in range(pts.shape[1])])
