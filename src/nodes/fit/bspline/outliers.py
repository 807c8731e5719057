"""Spikes of an ordered sequence: points far from a robust guide of the sequence where
they sit in it, left out of the first fit (:func:`~curveflow.nodes.fit.bspline.curve.
fit_bspline` then tests every point against the fitted curve itself), and points cut
off beyond an open curve's ends (:func:`detached_ends`).
"""

from __future__ import annotations

import numpy as np

from curveflow.nodes.fit.bspline.knots import block_reduce

__all__ = ["END_GAP", "detached_ends", "guide_distances"]

END_GAP = 20.0  # an end point beyond a gap this many times the end's mean spacing: detached


def guide_distances(x: np.ndarray, closed: bool, block: int) -> np.ndarray:
    """(n,) distance of every point of the ordered sequence x (n, d) from the median
    guide where it sits in the sequence.

    The guide is the polyline of the coordinate-wise medians of runs of ``block``
    consecutive points (:func:`~curveflow.nodes.fit.bspline.knots.block_reduce`); a
    point of run k is measured against the guide's two segments at vertex k (its
    nearer one; open: the end segments extended as lines past the ends).

    Why the median, and why there: a spike lies anywhere whatever its place in the
    sequence. It pulls a block mean (the guide of :func:`~curveflow.nodes.fit.bspline.
    knots.initial_parameters`) by its distance / block, and the parameters of the
    points around it with it, and a spline through the sequence follows it; it does not
    move a block median while the spikes of its run are a minority. The median of b
    points scatters ≈ 1.25 σ/√b about the curve, so where the guide's segments
    (≈ b × the spacing long) follow the curve the inliers lie within their own scatter
    of it. A spike that lands near another part of the curve is far from the guide
    where it sits: it is taken for one. Cost: O(n d), vectorised.
    """
    starts, med = block_reduce(x, block, median=True)
    nb, n = len(med), len(x)
    if nb < 2 or nb == n:
        return np.zeros(n)
    run = np.searchsorted(starts, np.arange(n), side="right") - 1  # each point's run
    best = np.full(n, np.inf)
    for j in (run - 1, run):  # the segments (j, j + 1) either side of the point's vertex
        if closed:
            a, b = med[j % nb], med[(j + 1) % nb]
            lo, hi = np.zeros(n), np.ones(n)
        else:
            j = np.clip(j, 0, nb - 2)
            a, b = med[j], med[j + 1]
            lo = np.where(j == 0, -np.inf, 0.0)
            hi = np.where(j == nb - 2, np.inf, 1.0)
        d = b - a
        t = np.clip(((x - a) * d).sum(axis=1) / np.maximum((d * d).sum(axis=1), 1e-300), lo, hi)
        best = np.minimum(best, np.linalg.norm(x - a - t[:, None] * d, axis=1))
    return best


def detached_ends(u: np.ndarray, window: int = 50) -> np.ndarray:
    """(k,) bool: the points cut off from an open curve at either of its ends, from their
    parameters u (k,) along it (foot points on the fitted curve, any order).

    Sorted, the parameters s₁ ≤ … ≤ s_k leave gaps gⱼ = sⱼ₊₁ − sⱼ. At each end, of
    the w = ``window`` outermost gaps, every point outside the innermost gap above
    END_GAP × the end's spacing ḡ is detached: it does not continue the curve but lies
    beyond its end, where the extended end (the guide's end rays,
    :func:`guide_distances` and :func:`~curveflow.nodes.fit.bspline.knots.
    initial_parameters`) holds it near the curve and a fit through it has leverage ≈ 1
    there, so no residual test sees it. ḡ is the mean of the w gaps next inwards
    (s_{2w+1} − s_{w+1}) / w, which a chain of spikes beyond the end (fewer than w of
    them) does not reach.

    Why END_GAP = 20: points sampled along the curve at density ρ leave gaps that are
    ≈ exponential (mean ḡ = 1 / ρ), above 20 ḡ with probability e⁻²⁰ ≈ 2 × 10⁻⁹; a
    spike beyond the end lies as far past it as it happens to, many spacings on a
    dense sequence. Why w = 50: the spikes beyond an end, near the end's extension,
    make a chain (measured: 10 % spikes, σ = 0.03, 4943 points, five in the 0.04
    beyond the start). At most w points an end (w a quarter of the points when
    fewer); none when w < 4. Cost O(k log k).
    """
    k = len(u)
    out = np.zeros(k, dtype=bool)
    w = min(int(window), (k - 1) // 4)
    if w < 4:
        return out
    order = np.argsort(u, kind="stable")
    s = u[order]
    for ends, pick in ((s, order), (-s[::-1], order[::-1])):
        gaps = np.diff(ends[:w + 1])
        big = np.flatnonzero(gaps > END_GAP * (ends[2 * w] - ends[w]) / w)
        if len(big):
            out[pick[:big[-1] + 1]] = True
    return out
