"""Sequencing an unordered curve-like cloud (open or closed) into curve order.

Several of the paper's methods (the Normal Vector method, §3.1.1, and every spline fit)
need the points in the order they follow along the curve; scans deliver them unordered.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra, minimum_spanning_tree
from scipy.spatial import cKDTree

from curveflow.nodes.geometry import (
    arc_length,
    as_coords,
    fit_line,
    moving_average,
    project_to_polyline,
)

__all__ = ["order_points"]


def _knn_mst(pts: np.ndarray, k: int) -> tuple[csr_matrix, float, cKDTree]:
    """Minimum spanning forest of the symmetric kNN graph, mean neighbour distance, tree."""
    n = len(pts)
    k = min(k + 1, n)
    tree = cKDTree(pts)
    d, nn = tree.query(pts, k=k, workers=-1)
    rows = np.repeat(np.arange(n), k)
    d, nn = d.reshape(-1), nn.reshape(-1)
    keep = nn != rows
    pos = d[keep][d[keep] > 0]
    res = float(pos.mean()) if len(pos) else 1.0
    # csgraph treats stored zeros as missing edges: lift coincident pairs to a tiny weight
    w = d[keep] + 1e-9 * res
    g = csr_matrix((w, (rows[keep], nn[keep])), shape=(n, n))
    # the MST routine reads a directed kNN graph as undirected: no symmetrisation needed
    return minimum_spanning_tree(g), res, tree


def _gap_is_bridged(route: np.ndarray, tree: cKDTree, band: float, res: float) -> bool:
    """True when the segment joining the route's ends runs inside the point band: the
    loop continues through the gap (closed), instead of crossing empty space (open)."""
    gap = float(np.linalg.norm(route[-1] - route[0]))
    m = max(2, int(np.ceil(gap / max(band, 1e-300))) + 1)
    probe = route[0] + np.linspace(0.0, 1.0, m)[:, None] * (route[-1] - route[0])
    d, _ = tree.query(probe, k=1, workers=-1)
    return bool(d.max() < max(2.0 * band, 3.0 * res))


def _tree_diameter(mst: csr_matrix) -> np.ndarray:
    """Vertex indices of the longest path of the largest tree in the forest."""
    _, lab = connected_components(mst, directed=False)
    main = np.argmax(np.bincount(lab))
    start = int(np.flatnonzero(lab == main)[0])
    d0 = dijkstra(mst, directed=False, indices=start)
    a = int(np.argmax(np.where(np.isfinite(d0), d0, -1)))
    da, pred = dijkstra(mst, directed=False, indices=a, return_predecessors=True)
    b = int(np.argmax(np.where(np.isfinite(da), da, -1)))
    path = [b]
    while path[-1] != a:  # O(path length); the walk itself is cheap next to the graph work
        path.append(int(pred[path[-1]]))
    return np.asarray(path[::-1], dtype=np.int64)


def order_points(
    xyz: np.ndarray, closed: bool | None = None, k: int = 8,
) -> tuple[np.ndarray, bool]:
    """Order of the points along the curve they sample, and whether it is closed.

    Parameters
    ----------
    xyz : (n, d) float64, d ∈ {2, 3}, n ≥ 3: a noisy band around one open or closed
        curve (no branching; a branching cloud gets the order of its longest route).
    closed : force open (False) or closed (True); ``None`` detects it.
    k : neighbours per point in the kNN graph (6–16; 8 is plenty for curve bands).

    Returns
    -------
    order : (n,) int64 permutation; ``xyz[order]`` follows the curve. Every point is
        kept. Open curves run from one end to the other (direction arbitrary); closed
        loops start anywhere and run once around.
    closed : the decision used.

    Notes
    -----
    1. kNN graph (symmetrised, edge weight = distance) → minimum spanning tree.
    2. The tree's diameter (two Dijkstra sweeps) is the main route along the band; for a
       loop it is the loop cut where the tree broke it.
    3. The route zig-zags across the noise band, so it is smoothed by a moving average
       over about four band half-widths (the band half-width b is the mean distance of
       all points to a first, lightly smoothed route).
    4. Closed detection: the smoothed route's two ends are closer than 20 % of its
       length and the straight gap between them is bridged by points (every probe
       along it within max(2 b, 3 r) of a point, r the mean neighbour distance): a
       loop's band continues through the gap, an open curve's ends face empty space.
    5. Every point (on the route or on a side twig of the tree, and points of other
       components such as outliers) is projected onto the smoothed route — open
       routes are extended as rays past their ends — and sorted by the arc length of
       its foot point. O(n log n): kNN, MST and Dijkstra dominate; 100 000 points take
       well under a second.
    """
    pts = as_coords(xyz, "points to order", 3)
    mst, res, tree = _knn_mst(pts, k)
    path = _tree_diameter(mst)
    route = pts[path]
    if len(route) < 4:  # degenerate: order along the first principal axis
        axis = fit_line(pts)[1]
        return np.argsort(pts @ axis, kind="stable"), bool(closed)
    step = float(np.mean(np.linalg.norm(np.diff(route, axis=0), axis=1))) or res
    cap = (len(route) - 1) // 2  # moving averages over at most the whole route
    rough = moving_average(route, min(4, cap), bool(closed))
    band = float(project_to_polyline(pts, rough, closed=bool(closed), extend=True)[1].mean())
    half = max(2, int(np.ceil(2.0 * band / step)))
    half = min(half, max(1, len(route) // 8))
    if closed is None:
        trial = moving_average(route, min(half, cap), False)
        gap = float(np.linalg.norm(trial[0] - trial[-1]))
        length = float(arc_length(trial)[-1])
        closed = gap < 0.2 * length and _gap_is_bridged(trial, tree, band, res)
    smooth = moving_average(route, min(half, cap), closed)
    s, _ = project_to_polyline(pts, smooth, closed=closed, extend=not closed)
    return np.argsort(s, kind="stable").astype(np.int64), bool(closed)
