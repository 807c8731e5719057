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

__all__ = ["gravity_ordered", "sparse_windows"]

AUTO_FACTOR = 4.0  # auto preset: h = AUTO_FACTOR · σ̂ / spacing, see gravity_ordered


_SPARSE = 2.0  # a stretch sampled sparser than 2 × the median spacing is sparse


def sparse_windows(x: np.ndarray, h: int, closed: bool) -> np.ndarray | None:
    """(n,) int64 half-windows of the Gaussian means: h, except on sparse stretches,
    where the arc a window spans is bounded by what h points span at _SPARSE (2) × the
    median spacing: h_i = max(1, ⌊h · 2ℓ̃ / ℓ_i⌋) where ℓ_i > 2ℓ̃, ℓ_i the mean step over
    the h steps either side of i and ℓ̃ the median step. None when no stretch is sparse
    (every window h: the plain Gaussian filter).

    An index window reaches as far along the curve as its points are spaced: on the
    sparse half of a variable-density section h points span several times the arc
    they span on the dense half, the means cut its bends, and an open end's 'nearest'
    padding pulls the end in by a share of that reach (variable_density/2D σ = 0.02,
    n = 2000: Gravity → fit.bspline d% / coverage 56.9 / 31.8 on 86540–86545). A window
    bounded in arc length everywhere lost coverage at angular corners; bounded only
    where the sampling is clearly sparse, evenly sampled sections keep h (the local mean
    of h jittered steps stays within 2 × the median; at 1.5 × some windows of evenly
    sampled fresh clouds shrank and their results moved, see docs/methods.md)."""
    step = np.sqrt(np.add.reduce(np.diff(np.vstack([x, x[:1]]) if closed else x,
                                         axis=0) ** 2, axis=1))
    med = float(np.median(step))
    if not med > 0 or len(step) < 2 * h + 1:
        return None
    if closed:
        ext = np.concatenate([step[-h:], step, step[:h]])
        local = np.convolve(ext, np.ones(2 * h) / (2 * h), mode="valid")[: len(x)]
    else:  # the steps either side of point i: step[i − h … i + h − 1], cut at the ends
        cs = np.concatenate([[0.0], np.cumsum(step)])
        i = np.arange(len(x))
        lo, hi = np.maximum(i - h, 0), np.minimum(i + h, len(step))
        local = (cs[hi] - cs[lo]) / (hi - lo)
    ratio = _SPARSE * med / np.maximum(local, 1e-300)
    if (ratio >= 1.0).all():
        return None
    return np.maximum(1, np.floor(h * np.minimum(1.0, ratio))).astype(np.int64)


def _varying_gaussian(v: np.ndarray, hs: np.ndarray, closed: bool) -> np.ndarray:
    """Gaussian means of the rows of v ((n,) or (n, d)) with half-window h_i (σ_i =
    h_i/2, truncated at ±h_i: ``gaussian_filter1d(sigma=h/2, truncate=2)``'s kernel, but
    one per point), 'nearest' padding at open ends, wrapped round a loop."""
    n, hmax = len(v), int(hs.max())
    idx = np.arange(-hmax, n + hmax)
    idx = idx % n if closed else np.clip(idx, 0, n - 1)
    padded = v[idx]
    num = np.zeros_like(v, dtype=np.float64)
    den = np.zeros(n)
    sig2 = 2.0 * (hs / 2.0) ** 2
    for k in range(-hmax, hmax + 1):
        wk = np.where(np.abs(k) <= hs, np.exp(-(k * k) / sig2), 0.0)
        den += wk
        num += (wk[:, None] if v.ndim == 2 else wk) * padded[hmax + k: hmax + k + n]
    return num / (den[:, None] if v.ndim == 2 else den)


def _window_mean(x: np.ndarray, w: np.ndarray | None, h: int, closed: bool,
                 gaussian: bool, hs: np.ndarray | None = None) -> np.ndarray:
    """Weighted window means along the sequence; open ends use symmetric, truncated
    windows (uniform) so no point is pulled along the curve. ``hs``: the Gaussian means'
    per-point half-windows (:func:`sparse_windows`), None for h everywhere."""
    if gaussian:
        wx = x if w is None else x * w[:, None]
        mode = "wrap" if closed else "nearest"

        def mean(v: np.ndarray) -> np.ndarray:
            if hs is not None:
                return _varying_gaussian(v, hs, closed)
            return gaussian_filter1d(v, sigma=h / 2, axis=0, mode=mode, truncate=2.0)

        num = mean(wx)
        return num if w is None else num / mean(w)[:, None]
    return moving_average(x, h, closed, ends="shrink", weights=w)


def _reinsert_ends(y: np.ndarray, m: int | tuple[int, int]) -> np.ndarray:
    """Replace y[0] and y[-1] by line extrapolations of y[1..m] / y[-m-1..-2] (``m``:
    one count, or one per end)."""
    y = y.copy()
    m0, m1 = (m, m) if np.ndim(m) == 0 else m
    for end, m in ((0, m0), (-1, m1)):
        m = int(np.clip(m, 2, len(y) - 2))
        j = np.arange(1, m + 1, dtype=np.float64)
        seg = y[1:m + 1] if end == 0 else y[-2:-m - 2:-1]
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
    reach that far (the measurements are in ``docs/methods.md``, Gravity). On sparse
    stretches the auto preset's window is bounded in arc length (:func:`sparse_windows`),
    each end re-extrapolated from its own window.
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
    gaussian = is_gaussian(weights)
    hs = sparse_windows(x, h, closed) if preset == "auto" and half_window == 0 \
        and gaussian else None
    ends = h if hs is None else (int(hs[0]), int(hs[-1]))
    y = _passes(x, pw, h, closed, iterations, gaussian, open_ends, hs, ends)
    if preset != "auto":
        return y
    r = _passes(x - y, pw, h, closed, iterations, gaussian, False, hs, ends)
    t = tangents(y, closed)
    y = y + r - np.einsum("ij,ij->i", r, t)[:, None] * t
    return _reinsert_ends(y, ends) if open_ends else y


def _passes(x: np.ndarray, pw: np.ndarray | None, h: int, closed: bool, iterations: int,
            gaussian: bool, reinsert: bool, hs: np.ndarray | None = None,
            ends: int | tuple[int, int] | None = None) -> np.ndarray:
    """``iterations`` window means of half-width h (``hs``: per point, see
    :func:`sparse_windows`) over x (n, d); with ``reinsert`` the two end points
    re-extrapolated after each from ``ends`` points (default h)."""
    y = x
    for _ in range(iterations):
        y = _window_mean(y, pw, h, closed, gaussian, hs)
        if reinsert:
            y = _reinsert_ends(y, h if ends is None else ends)
    return y
