"""Generic smoothers the paper's methods must beat on ordered inputs.

Both take an ordered (n, d) sequence and return smoothed points, the same count.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import splev, splprep
from scipy.signal import savgol_filter

from curveflow.nodes.geometry import as_coords, remove_consecutive_duplicates

__all__ = ["savgol_baseline", "splprep_baseline"]


def savgol_baseline(xyz: np.ndarray, window: int = 31, order: int = 3,
                    closed: bool = False) -> np.ndarray:
    """Savitzky–Golay filter of each coordinate along the sequence (window points,
    polynomial order); closed sequences wrap around the seam."""
    pts = as_coords(xyz, "ordered points", order + 2)
    w = min(window, len(pts) - (1 - len(pts) % 2))
    return savgol_filter(pts, w, order, axis=0, mode="wrap" if closed else "interp")


def splprep_baseline(xyz: np.ndarray, noise: float, closed: bool = False) -> np.ndarray:
    """FITPACK smoothing spline with s = n·(d − 1)·σ² (``scipy.interpolate.splprep``),
    the expected sum of squared residuals of n points scattered with σ = ``noise`` in
    each of the d − 1 directions normal to the curve, sampled at the chord-length
    parameters of the input. Consecutive duplicates are removed first (they break
    FITPACK). (With s = n·σ² in 3D, half that sum, it followed the noise: d% ≈ 37
    where the 2D sections score 84-89, benchmarks/bench_floors.py.)"""
    pts = as_coords(xyz, "ordered points", 5)
    pts = pts[remove_consecutive_duplicates(pts, closed)]
    if closed:
        pts = np.vstack([pts, pts[:1]])
    tck, u = splprep(pts.T, s=len(pts) * (pts.shape[1] - 1) * noise**2, per=int(closed),
                     quiet=2)
    out = np.column_stack(splev(u, tck))
    return out[:-1] if closed else out
