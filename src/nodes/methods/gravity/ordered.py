"""Gravity on an ordered sequence (paper §3.2.1, ordered sets): the neighbours of point i
are the window i − h … i + h along it; open ends re-extrapolated after every pass; the
auto preset adds a twicing pass.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

from curveflow.graph.errors import InputError
from curveflow.nodes.fit.bspline.noise import estimate_noise
from curveflow.nodes.geometry import as_coords, fit_line, moving_average, tangents
from curveflow.nodes.methods.gravity.common import Weights, is_gaussian, point_weights
from curveflow.nodes.methods.normal_vector import auto_window

__all__ = ["gravity_ordered"]

AUTO_FACTOR = 4.0  # auto preset: h = AUTO_FACTOR · σ̂ / spacing, see gravity_ordered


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
    preset : ``"paper"`` (h = 2) or ``"auto"``: h = AUTO_FACTOR · σ̂ / spacing and a
        twicing pass (below).

    Returns
    -------
    (n, d) float64 smoothed sequence, same order.

    Notes
    -----
    The auto preset's window: σ̂ is the noise per normal direction
    (:func:`~curveflow.nodes.fit.bspline.noise.estimate_noise`), the spacing that of
    :func:`~curveflow.nodes.methods.normal_vector.auto_window`, so the means reach
    ≈ ±AUTO_FACTOR · σ̂ along the curve. On a straight stretch the scatter left after the
    passes falls as 1 / √(points in the window) whatever σ, so d% there is set by h
    alone; a bend of curvature κ is cut by O(κ (h·spacing)²). Twicing then adds back
    the passes' means of the residual x − y, its part normal to y only (so the points
    do not move along the curve): the twiced smoother S + S(I − S) cuts bends by
    O(κ³ (h·spacing)⁴) for √1.44 × the scatter of S, which is what lets the window
    reach that far (the measurements are in ``docs/methods.md``, Gravity).
    """
    x = as_coords(xyz, "gravity (ordered)", 5, spread=True)
    n = len(x)
    pw = point_weights(weights, n)
    if half_window == 0:
        h = 2 if preset == "paper" else auto_window(
            x, closed, factor=AUTO_FACTOR, sigma=estimate_noise(x) if n >= 8 else None)
    else:
        h = int(half_window)
    if h < 1:
        raise InputError(f"half_window must be ≥ 1, or 0 for automatic (got {half_window})")
    h = min(h, max(1, (n - 1) // (2 if closed else 4)))
    open_ends = reinsert_ends and not closed
    y = _passes(x, pw, h, closed, iterations, is_gaussian(weights), open_ends)
    if preset != "auto":
        return y
    r = _passes(x - y, pw, h, closed, iterations, is_gaussian(weights), False)
    t = tangents(y, closed)
    y = y + r - np.einsum("ij,ij->i", r, t)[:, None] * t
    return _reinsert_ends(y, h) if open_ends else y


def _passes(x: np.ndarray, pw: np.ndarray | None, h: int, closed: bool, iterations: int,
            gaussian: bool, reinsert: bool) -> np.ndarray:
    """``iterations`` window means of half-width h over x (n, d); with ``reinsert`` the
    two end points re-extrapolated after each."""
    y = x
    for _ in range(iterations):
        y = _window_mean(y, pw, h, closed, gaussian)
        if reinsert:
            y = _reinsert_ends(y, h)
    return y
