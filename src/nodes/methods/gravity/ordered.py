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
ICI_SCALES = 4  # the auto preset's windows h, h/2, h/4, h/8 …
ICI_MIN_WINDOW = 2  # … of at least 2 points either side
ICI_GAMMA = 2.5  # the intersection-of-confidence-intervals rule's half-width, in SDs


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

    The window is then chosen point by point (auto preset, automatic window, distance
    weights): the same smoother runs at h, h/2, h/4, h/8 (≥ ICI_MIN_WINDOW) and each
    point keeps the largest window the intersection-of-confidence-intervals rule accepts
    (:func:`_ici`). A corner, a tight bend or a free end is where the means of the
    largest window leave the band: Gravity rounded each corner of an angular section by
    ≈ 2σ̂, pulled its free ends in, and lost coverage there. Measured on fresh shapes
    (95200–95205, 95300–95305, 95400–95405; → fit.bspline; n 1000 / 2000, σ 0.02 / 0.03):
    coverage +1.2 to +4.6 per cell on angular 2D/3D, smoothly joined, open sections,
    +28 to +38 on variable density 2D (d% +15 to +20), ±0.0 on closed ones; d% −0.0 to
    +1.3 per cell, the worst single cloud −0.9 (docs/methods.md, Gravity).
    """
    x = as_coords(xyz, "gravity (ordered)", 5, spread=True)
    n = len(x)
    pw = point_weights(weights, n)
    sigma = None
    if half_window == 0:
        sigma = estimate_noise(x) if n >= 8 and preset != "paper" else None
        h = 2 if preset == "paper" else auto_window(x, closed, factor=AUTO_FACTOR, sigma=sigma)
    else:
        h = int(half_window)
    if h < 1:
        raise InputError(f"half_window must be ≥ 1, or 0 for automatic (got {half_window})")
    h = min(h, max(1, (n - 1) // (2 if closed else 4)))
    open_ends = reinsert_ends and not closed
    gaussian = is_gaussian(weights)
    if preset != "auto":
        return _passes(x, pw, h, closed, iterations, gaussian, open_ends)
    adaptive = half_window == 0 and gaussian
    scales = [h] + ([h >> j for j in range(1, ICI_SCALES) if h >> j >= ICI_MIN_WINDOW]
                    if adaptive else [])
    ys, spread = [], []
    for hj in scales:
        hs = sparse_windows(x, hj, closed) if adaptive else None
        ys.append(_twiced(x, pw, hj, closed, iterations, gaussian, open_ends, hs))
        spread.append(_spread(hj if hs is None else hs))
    if len(ys) == 1 or not sigma:
        return ys[0]
    return _ici(ys, spread, float(sigma), float(scales[-1]), closed)


def _twiced(x: np.ndarray, pw: np.ndarray | None, h: int, closed: bool, iterations: int,
            gaussian: bool, open_ends: bool, hs: np.ndarray | None) -> np.ndarray:
    """The auto preset's smoother at half-window h (``hs``: per point): the passes, then
    their means of the residual added back across the curve (twicing)."""
    ends = h if hs is None else (int(hs[0]), int(hs[-1]))
    y = _passes(x, pw, h, closed, iterations, gaussian, open_ends, hs, ends)
    r = _passes(x - y, pw, h, closed, iterations, gaussian, False, hs, ends)
    t = tangents(y, closed)
    y = y + r - np.einsum("ij,ij->i", r, t)[:, None] * t
    return _reinsert_ends(y, ends) if open_ends else y


def _spread(h: int | np.ndarray) -> float | np.ndarray:
    """‖T_h‖₂, the standard deviation of the twiced smoother's output for unit white
    noise: T = 2K − K∗K, K three passes of the normalised Gaussian kernel
    exp(−k²/(2(h/2)²)), |k| ≤ h (``gaussian_filter1d(sigma=h/2, truncate=2)``). Per
    point for an array of half-windows. Within 10 % of the spread measured on a noisy
    straight line with distance weights (h 5–44)."""
    if np.ndim(h):
        hs = np.asarray(h)
        uniq, inv = np.unique(hs, return_inverse=True)
        return np.array([_spread(int(u)) for u in uniq])[inv]
    k = np.arange(-int(h), int(h) + 1)
    g = np.exp(-(k * k) / (2.0 * (h / 2.0) ** 2))
    g /= g.sum()
    kk = np.convolve(np.convolve(g, g), g)
    t = 2.0 * np.pad(kk, len(kk) // 2) - np.convolve(kk, kk)
    return float(np.linalg.norm(t))


def _ici(ys: list[np.ndarray], spread: list[float | np.ndarray], sigma: float,
         blend: float, closed: bool) -> np.ndarray:
    """Each point's estimate from the largest window the intersection-of-confidence-
    intervals rule accepts (Goldenshluger & Nemirovski 1997; Katkovnik 1999).

    ``ys``: the (n, d) estimates at decreasing half-windows h₀ > h₁ > …, ``spread`` their
    standard deviations per unit noise (:func:`_spread`), ``sigma`` the noise σ̂. From
    the smallest window up, the intervals yⱼ ± Γ σ̂ sⱼ (each coordinate, Γ = ICI_GAMMA)
    are intersected; a point keeps the largest window whose interval still meets all the
    smaller ones'. Where the curve is straight or gently bent the windows agree within
    their noise and the largest is kept; where a window reaches round a corner or a
    tight bend its mean leaves the smaller windows' intervals and a smaller one is
    taken: the bias there is traded for noise, point by point, with no corner
    threshold. The result blends the windows' estimates with the one-hot choice smoothed
    along the sequence by a Gaussian of σ = ``blend`` (the smallest half-window;
    wrapped round a ``closed`` loop), so it stays continuous: picked point by point, the
    estimates of two windows meet with a step of up to ≈ 1 σ̂ (across, or along the
    curve where their free ends differ), and fit.bspline took such a step at a free end
    for a gap and cut the end off (angular 2D, 95607: coverage 71.9 → 66.7; blended
    75.3). The intervals are the points' own coordinates, not only their offsets
    across the curve: at a free end and along a sparse stretch the large window's bias
    is along the curve too (its end pulled in), and read across the curve alone the
    rule lost what it gains there (measured: variable density 2D n 2000 σ 0.02 d% 85.6
    → 13.5, one open section 92 → 75).
    """
    lo = np.full(ys[0].shape, -np.inf)
    hi = np.full(ys[0].shape, np.inf)
    take = np.full(len(ys[0]), len(ys) - 1)
    alive = np.ones(len(ys[0]), dtype=bool)
    for j in range(len(ys) - 1, -1, -1):
        half = ICI_GAMMA * sigma * np.asarray(spread[j])
        half = half[:, None] if np.ndim(half) else half
        lo = np.maximum(lo, ys[j] - half)
        hi = np.minimum(hi, ys[j] + half)
        alive &= (lo <= hi).all(axis=1)
        take[alive] = j
    if not take.any():
        return ys[0]
    w = np.zeros((len(take), len(ys)))
    w[np.arange(len(take)), take] = 1.0
    w = gaussian_filter1d(w, sigma=blend, axis=0, mode="wrap" if closed else "nearest")
    out = np.einsum("ij,jik->ik", w, np.stack(ys))
    whole = w[:, 0] >= 1.0 - 1e-12  # the largest window's estimate, bitwise
    out[whole] = ys[0][whole]
    return out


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
