"""Gravity on an ordered sequence (paper §3.2.1, ordered sets): the neighbours of point i
are the window i − h … i + h along it; open ends re-extrapolated after every pass.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

from curveflow.graph.errors import InputError
from curveflow.nodes.geometry import as_coords, fit_line, moving_average
from curveflow.nodes.methods.gravity.common import Weights, is_gaussian, point_weights
from curveflow.nodes.methods.normal_vector import auto_window

__all__ = ["gravity_ordered"]



def _window_mean(x: np.ndarray, w: np.ndarray | None, h: int, closed: bool,
                 gaussian: bool) -> np.ndarray:
    """Weighted window means along the sequence; open ends use symmetric, truncated
    windows (uniform) so no point is pulled along the curve."""
    if gaussian:
        wx = x if w is None else x * w[:, None]
        mode = "wrap" if closed else "nearest"
        num = gaussian_filter1d(wx, sigma=h / 2, axis=0, mode=mode, truncate=2.0)
        if w is None:
            return num
        return num / gaussian_filter1d(w, sigma=h / 2, mode=mode, truncate=2.0)[:, None]
    return moving_average(x, h, closed, ends="shrink", weights=w)


def _reinsert_ends(y: np.ndarray, m: int) -> np.ndarray:
    """Replace y[0] and y[-1] by line extrapolations of y[1..m] / y[-m-1..-2]."""
    y = y.copy()
    m = int(np.clip(m, 2, len(y) - 2))
    j = np.arange(1, m + 1, dtype=np.float64)
    for end, seg in ((0, y[1:m + 1]), (-1, y[-2:-m - 2:-1])):
        g, t = fit_line(seg)
        tau = (seg - g) @ t
        _, alpha = np.polyfit(j, tau, 1)
        y[end] = g + alpha * t
    return y


def gravity_ordered(
    xyz: np.ndarray, *, closed: bool = False, iterations: int = 3, half_window: int = 0,
    weights: Weights = "uniform", reinsert_ends: bool = True, preset: str = "paper",
) -> np.ndarray:
    """Gravity centroids of an ordered sequence (one output point per input point).

    Parameters
    ----------
    xyz : (n, d) float64 ordered points.
    closed : the sequence wraps around.
    iterations : passes (paper: 3).
    half_window : h, the neighbours of i are i−h … i+h; 0 = automatic from ``preset``.
    weights : ``"uniform"``, ``"distance"`` or an (n,) array of weights ≥ 0.
    reinsert_ends : open sequences: re-extrapolate the two end points after each pass.

    Returns
    -------
    (n, d) float64 smoothed sequence, same order.
    """
    x = as_coords(xyz, "gravity (ordered)", 5, spread=True)
    n = len(x)
    pw = point_weights(weights, n)
    if half_window == 0:
        h = 2 if preset == "paper" else auto_window(x, closed, factor=3.0)
    else:
        h = int(half_window)
    if h < 1:
        raise InputError(f"half_window must be ≥ 1, or 0 for automatic (got {half_window})")
    h = min(h, max(1, (n - 1) // (2 if closed else 4)))
    y = x
    for _ in range(iterations):
        y = _window_mean(y, pw, h, closed, is_gaussian(weights))
        if reinsert_ends and not closed:
            y = _reinsert_ends(y, h)
    return y
