"""Moving averages along an ordered sequence of points (O(n) with cumulative sums)."""

from __future__ import annotations

from typing import Literal

import numpy as np

__all__ = ["moving_average"]

Ends = Literal["clip", "shrink", "edge"]


def moving_average(xyz: np.ndarray, half: int, closed: bool = False, ends: Ends = "clip",
                   weights: np.ndarray | None = None) -> np.ndarray:
    """Centred (weighted) moving average over the 2h + 1 vertices i − h … i + h.

    yᵢ = Σ_{j∈Wᵢ} w_j x_j / Σ_{j∈Wᵢ} w_j (w ≡ 1 without ``weights``).

    Parameters
    ----------
    xyz : (n, d) float64 ordered points.
    half : h ≥ 0 in vertices; h < 1 returns a copy. A loop's window cannot exceed the
        loop: closed sequences use min(h, (n − 1) // 2).
    closed : the sequence wraps around (Wᵢ taken modulo n).
    ends : window near the ends of an open sequence —
        ``"clip"``: Wᵢ = [i − h, i + h] ∩ [0, n) (asymmetric near the ends);
        ``"shrink"``: symmetric, Wᵢ = [i − r, i + r], r = min(i, n − 1 − i, h), so the
        end points stay where they are and nothing is pulled along the curve;
        ``"edge"``: the end vertices repeated h times beyond the ends (``np.pad`` edge).
    weights : (n,) float64 ≥ 0 per point; a window of zero total weight gives 0.

    Returns
    -------
    (n, d) float64, a new array.
    """
    x = np.asarray(xyz, dtype=np.float64)
    n = len(x)
    h = int(min(half, (n - 1) // 2)) if closed else int(half)
    if h < 1:
        return x.copy()
    idx = None
    if closed or ends == "edge":
        k = np.arange(-h, n + h)
        idx = k % n if closed else np.clip(k, 0, n - 1)
        lo = np.arange(n)
        hi = lo + 2 * h + 1
    else:
        i = np.arange(n)
        if ends == "clip":
            lo, hi = np.maximum(i - h, 0), np.minimum(i + h + 1, n)
        elif ends == "shrink":
            r = np.minimum(np.minimum(i, n - 1 - i), h)
            lo, hi = i - r, i + r + 1
        else:
            raise ValueError(f"ends must be 'clip', 'shrink' or 'edge' (got {ends!r})")
    wx = x if weights is None else x * weights[:, None]
    if idx is not None:
        wx = wx[idx]
    c = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(wx, axis=0)])
    if weights is None:
        return (c[hi] - c[lo]) / (hi - lo)[:, None]
    w = weights if idx is None else weights[idx]
    cw = np.concatenate([[0.0], np.cumsum(w)])
    den = cw[hi] - cw[lo]
    return (c[hi] - c[lo]) / np.where(den > 0, den, 1.0)[:, None]
