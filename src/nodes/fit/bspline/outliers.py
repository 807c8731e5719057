"""Spikes of an ordered sequence: points far from a robust guide of the sequence where
they sit in it, left out of the first fit (:func:`~curveflow.nodes.fit.bspline.curve.
fit_bspline` then tests every point against the fitted curve itself).
"""

from __future__ import annotations

import numpy as np

from curveflow.nodes.fit.bspline.knots import block_reduce

__all__ = ["guide_distances"]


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
