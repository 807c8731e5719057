"""Neighbourhoods of a cloud: resolution, ball counts and well-spaced subsets.

The paper sizes every neighbourhood (search radii, group sizes) from the spacing of the
input points (§2/§3); these are the measurements it takes. Clouds are ``(n, d)`` float64,
d ∈ {2, 3}, in cloud units.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from curveflow.graph.errors import InputError
from curveflow.nodes.geometry.checks import as_coords

__all__ = ["PARALLEL_WORK", "KnnQuery", "ball_count", "query_workers", "resolution",
           "spaced_subset"]

PARALLEL_WORK = 24_000  # query points × neighbours from which a KD-tree query is threaded


def query_workers(queries: int, k: int = 8) -> int:
    """The ``workers`` argument of a ``cKDTree`` query of ``queries`` points for ``k``
    neighbours each (a ball query: ``k`` ≈ the points expected in a ball): ``-1`` (every
    core) when ``queries · k ≥`` :data:`PARALLEL_WORK`, else ``1``.

    SciPy splits a threaded query over Python threads it starts for that one call, which
    costs ≈ 0.3–0.8 ms a call; measured on 2 cores, batches under ≈ 24,000
    point-neighbour pairs (2,000 points × 8, 500 × 32) finish sooner in the calling thread,
    and a 400-point section makes ~50 such queries.
    """
    return -1 if queries * k >= PARALLEL_WORK else 1


@dataclass(frozen=True)
class KnnQuery:
    """One k-nearest-neighbour query of a KD-tree, kept to answer later queries of the
    same points for as many neighbours or fewer without searching again.

    tree : the KD-tree, over a pool of m points.
    centres : (s,) int indices of the pool points queried.
    dist, idx : (s, K) float64 distances and int pool indices of each centre's K
        nearest pool points (itself among them), nearest first.
    """

    tree: cKDTree
    centres: np.ndarray
    dist: np.ndarray
    idx: np.ndarray

    def of(self, points: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(c, k) distances and pool indices of the k ≥ 2 nearest pool points of the pool
        points ``points`` (c,), as ``tree.query(pool[points], k)`` gives them: the first
        k columns of the rows kept (a search for fewer neighbours finds the same ones,
        up to ties at the k-th distance, as every prefix of a larger query), the other
        points searched."""
        row = np.full(self.tree.n, -1)
        row[self.centres] = np.arange(len(self.centres))
        r = row[points]
        hit = (r >= 0) & (k <= self.idx.shape[1])
        if hit.all():
            return self.dist[r, :k], self.idx[r, :k]
        dist = np.empty((len(r), k))
        idx = np.empty((len(r), k), self.idx.dtype)
        if hit.any():
            dist[hit], idx[hit] = self.dist[r[hit], :k], self.idx[r[hit], :k]
        miss = points[~hit]
        dist[~hit], idx[~hit] = self.tree.query(self.tree.data[miss], k=k,
                                                workers=query_workers(len(miss), k))
        return dist, idx


def resolution(xyz: np.ndarray, sample: int | None = None, seed: int = 0,
               tree: cKDTree | None = None, rng: np.random.Generator | None = None) -> float:
    """Mean distance from each distinct point to its nearest distinct neighbour.

    Parameters
    ----------
    xyz : (n, d) float64, d ∈ {2, 3}, at least two distinct points.
    sample : average over at most this many random query points, each taking its
        nearest neighbour at a positive distance among its 8 nearest — the fast estimate
        the methods use on big clouds; None = exact, over every distinct point.
    seed, rng : the random query points (``rng`` when given, else ``seed``).
    tree : a KD-tree over ``xyz`` to re-use (sampled estimate only).

    Returns
    -------
    float, in the units of ``xyz``: ``mean_i min_{j≠i} |x_i − x_j|`` over the distinct
    positions.

    Raises
    ------
    InputError
        Bad coordinates, or fewer than two distinct points.

    Notes
    -----
    Exactly coincident points (duplicates from merged scans or tiled exports) would give
    zero nearest-neighbour distances and drag the mean towards 0, so duplicates are
    collapsed first (``np.unique`` on rows) and the mean is taken over distinct
    positions. Near-duplicates are kept: they are real, dense samples. O(n log n).
    """
    pts = as_coords(xyz, "resolution input", 2)
    if sample is not None:
        rng = np.random.default_rng(seed) if rng is None else rng
        return _sampled(pts, sample, rng, tree)
    pts = np.unique(pts, axis=0)
    if len(pts) < 2:
        raise InputError("resolution needs at least two distinct points (all points coincide)")
    d, _ = cKDTree(pts).query(pts, k=2, workers=query_workers(len(pts), 2))
    return float(d[:, 1].mean())


def _sampled(pts: np.ndarray, sample: int, rng: np.random.Generator,
             tree: cKDTree | None) -> float:
    tree = tree if tree is not None else cKDTree(pts)
    q = pts
    if len(pts) > sample:
        q = pts[rng.choice(len(pts), sample, replace=False)]
    # the first positive distance among the 8 nearest skips duplicates; the 2 nearest
    # (the point itself and one more) settle every point without a duplicate
    d, _ = tree.query(q, k=min(len(pts), 2), workers=query_workers(len(q), 2))
    d = d[:, -1].copy()
    dup = np.flatnonzero(d == 0)
    if len(dup):
        dd, _ = tree.query(q[dup], k=min(len(pts), 8),
                            workers=query_workers(len(dup)))
        d[dup] = np.where(dd > 0, dd, np.inf).min(axis=1)
    d = d[np.isfinite(d)]
    if len(d) == 0:
        raise InputError("resolution needs at least two distinct points (all points coincide)")
    return float(d.mean())


def ball_count(x: np.ndarray, radius: float, rng: np.random.Generator, probes: int = 64,
               tree: cKDTree | None = None, cap: int | None = None) -> float:
    """Median number of points of ``x`` within ``radius`` of ``probes`` random points of it.

    Parameters
    ----------
    x : (n, d) float64 cloud.
    radius : ball radius, cloud units.
    rng : draws the probes (first), then the counting subsample (with ``cap``).
    tree : a KD-tree over ``x`` to count on (``cap`` is then ignored).
    cap : count on a random ``cap`` points when x is larger, scaled by n / cap.

    Returns
    -------
    float, points per ball (the probe itself included).
    """
    probe = x[rng.choice(len(x), min(probes, len(x)), replace=False)]
    if tree is None:
        tree = cKDTree(x if cap is None or len(x) <= cap else
                       x[rng.choice(len(x), cap, replace=False)])
    count = np.median(tree.query_ball_point(probe, radius, workers=query_workers(len(probe)),
                                         return_length=True))
    return float(count) * len(x) / tree.n


def spaced_subset(xyz: np.ndarray, cell: float, rng: np.random.Generator) -> np.ndarray:
    """Indices of one random point per occupied cubic cell of side ``cell`` (sorted).

    The cells tile the bounding box from its minimum corner; a random permutation picks
    the representative of each, so consecutive calls with one ``rng`` differ. What a
    walk with step ``cell`` through the cloud would visit, in any order. (k,) int64.
    """
    if not cell > 0:
        raise InputError(f"cell size must be > 0 (got {cell})")
    key = np.floor((xyz - xyz.min(axis=0)) / cell).astype(np.int64)
    span = key.max(axis=0) + 1
    flat = key[:, 0]
    for j in range(1, key.shape[1]):
        flat = flat * span[j] + key[:, j]
    perm = rng.permutation(len(xyz))
    _, first = np.unique(flat[perm], return_index=True)
    return np.sort(perm[first])
