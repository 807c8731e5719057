"""Traces through the scattered background: the tracer's relaxation for sparse stretches
(groups grown to 3·r, N down to 3) lets it follow a chance alignment of outliers far
from the curve; such a piece of the skeleton is held by hardly more points than the
background puts in a band of its size."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from curveflow.nodes.geometry.neighbourhood import query_workers
from curveflow.nodes.methods.trend.network import branch_paths

__all__ = ["off_background"]

_FAR = 3.0  # background points lie farther than _FAR·r from every vertex
_EXCESS = 4.0  # a free-ended branch is kept with ≥ _EXCESS × the background's count in its band
_SAMPLES = 4096  # uniform samples of the bounding box that measure the bands' volumes


def off_background(V: np.ndarray, edges: list[tuple[int, int]], pts: np.ndarray,
                   r: float) -> list[tuple[int, int]]:
    """``edges`` (of the trace's vertices ``V`` (k, d)) without the branches that end
    free (a whole component, or an arm hanging on a junction) whose band — the working
    points ``pts`` (n, d) within r of the branch's vertices and nearer them than any
    other branch's — holds fewer than _EXCESS × the points a uniform
    background would put there. The branch holding the most points is always kept.

    The background density ρ is that of the points farther than _FAR·r from every
    vertex, over the part of the cloud's bounding box that far from them; that part's
    volume, and each band's, are measured by _SAMPLES uniform samples of the box (a
    fixed draw: the same trace gives the same answer). A cloud without scattered points
    (ρ = 0) keeps every branch, so clean clouds are traced as before. Measured on fresh
    unordered clouds with 8 % outliers: an open arc at σ 0.01, 1000 points (seed and
    shape 91952) kept a second component of 0.46 through 10 outliers 0.49 off the
    curve (d% −990.7 for Trend → spline); an ogee (91953) an arm of 0.5 from a junction
    out to them (−488.8)."""
    if not edges:
        return edges
    paths = branch_paths(len(V), edges)
    deg = np.bincount(np.asarray(edges, dtype=np.int64).reshape(-1), minlength=len(V))
    free = [i for i, p in enumerate(paths) if p[0] != p[-1] and min(deg[p[0]], deg[p[-1]]) == 1]
    if len(paths) < 2 or not free:
        return edges
    used = np.unique(np.asarray(edges))
    vtree = cKDTree(V[used])
    far = np.isinf(vtree.query(pts, distance_upper_bound=_FAR * r,
                               workers=query_workers(len(pts), 1))[0])
    if not far.any():
        return edges
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    box = float(np.prod(hi - lo))
    u = lo + (hi - lo) * np.random.default_rng(0).random((_SAMPLES, V.shape[1]))
    far_volume = box * float(np.mean(np.isinf(vtree.query(u, distance_upper_bound=_FAR * r)[0])))
    if far_volume <= 0:
        return edges
    rho = float(np.count_nonzero(far)) / far_volume
    owner = np.full(len(V), -1)  # the branch a vertex belongs to (a node: its first one)
    for i, p in enumerate(paths):
        inner = np.asarray(p)
        owner[inner[owner[inner] < 0]] = i
    near_pts = _nearest(vtree, owner[used], pts, r)
    near_u = _nearest(vtree, owner[used], u, r)
    held = np.bincount(near_pts[near_pts >= 0], minlength=len(paths))
    most = int(np.argmax(held))
    drop = {i for i in free if i != most
            and held[i] < _EXCESS * rho * box * float(np.mean(near_u == i))}
    if not drop:
        return edges
    gone = {(min(a, b), max(a, b)) for i in drop for a, b in zip(paths[i], paths[i][1:])}
    return [(a, b) for a, b in edges if (min(a, b), max(a, b)) not in gone]


def _nearest(vtree: cKDTree, owner: np.ndarray, x: np.ndarray, r: float) -> np.ndarray:
    """(m,) the branch (``owner`` of its nearest vertex in ``vtree``) within r of each
    point of ``x``, −1 beyond r: a point near two branches counts for the nearer."""
    dist, j = vtree.query(x, distance_upper_bound=r, workers=query_workers(len(x), 1))
    out = np.full(len(x), -1)
    hit = np.isfinite(dist)
    out[hit] = owner[j[hit]]
    return out
