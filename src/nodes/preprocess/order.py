"""Sequencing an unordered curve-like cloud (open or closed) into curve order.

Several of the paper's methods (the Normal Vector method, §3.1.1, and every spline fit)
need the points in the order they follow along the curve; scans deliver them unordered.
"""

from __future__ import annotations

import statistics

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra, minimum_spanning_tree
from scipy.spatial import cKDTree

from curveflow.nodes.geometry import (
    arc_length,
    as_coords,
    fit_line,
    length,
    moving_average,
    project_to_polyline,
)
from curveflow.nodes.geometry.neighbourhood import query_workers

__all__ = ["LOOP_GAP", "goes_round", "order_points"]

#: a spanning-tree edge longer than this × the median edge is cut (a gap or a stray)
_LONG_EDGE = 8.0
#: a loop's route ends closer than this × its length (order_points' closed test, step 4)
LOOP_GAP = 0.2


def _knn_mst(pts: np.ndarray, k: int
             ) -> tuple[csr_matrix, np.ndarray, float, cKDTree]:
    """Minimum spanning forest of the symmetric kNN graph without its edges longer than
    :data:`_LONG_EDGE` × the median edge, each point's mean distance to its k nearest
    neighbours, their mean (the mean neighbour distance) and the tree."""
    n = len(pts)
    k = min(k + 1, n)
    tree = cKDTree(pts)
    d, nn = tree.query(pts, k=k, workers=query_workers(len(pts), k))
    own = nn == np.arange(n)[:, None]
    spacing = np.where(own, 0.0, d).sum(axis=1) / np.maximum(k - own.sum(axis=1), 1)
    rows = np.repeat(np.arange(n), k)
    d, nn = d.reshape(-1), nn.reshape(-1)
    keep = nn != rows
    pos = d[keep][d[keep] > 0]
    res = float(pos.mean()) if len(pos) else 1.0
    # csgraph treats stored zeros as missing edges: lift coincident pairs to a tiny weight
    w = d[keep] + 1e-9 * res
    g = csr_matrix((w, (rows[keep], nn[keep])), shape=(n, n))
    # the MST routine reads a directed kNN graph as undirected: no symmetrisation needed
    mst = minimum_spanning_tree(g).tocsr()
    # edges far longer than the band's own steps cross a gap or reach a stray point:
    # cut, they leave the strays as specks and the stretches either side of a gap as
    # components of their own, which the ordering chains (a stray between two stretches
    # would otherwise join them, and the route wander out to it)
    if mst.nnz:
        mst.data[mst.data > _LONG_EDGE * float(np.median(mst.data))] = 0.0
        mst.eliminate_zeros()
    return mst, spacing, res, tree


def _gap_is_bridged(route: np.ndarray, tree: cKDTree, band: float, res: float) -> bool:
    """True when the segment joining the route's ends runs inside the point band: the
    loop continues through the gap (closed), instead of crossing empty space (open)."""
    gap = float(np.linalg.norm(route[-1] - route[0]))
    m = max(2, int(np.ceil(gap / max(band, 1e-300))) + 1)
    probe = route[0] + np.linspace(0.0, 1.0, m)[:, None] * (route[-1] - route[0])
    d, _ = tree.query(probe, k=1, workers=query_workers(len(probe), 1))
    return bool(d.max() < max(2.0 * band, 3.0 * res))


def _tree_diameter(mst: csr_matrix, members: np.ndarray) -> np.ndarray:
    """Vertex indices of the longest path of the tree of the forest holding the
    vertices ``members`` (the indices of one connected component)."""
    d0 = dijkstra(mst, directed=False, indices=int(members[0]))
    a = int(np.argmax(np.where(np.isfinite(d0), d0, -1)))
    da, pred = dijkstra(mst, directed=False, indices=a, return_predecessors=True)
    b = int(np.argmax(np.where(np.isfinite(da), da, -1)))
    path = [b]
    while path[-1] != a:  # O(path length); the walk itself is cheap next to the graph work
        path.append(int(pred[path[-1]]))
    return np.asarray(path[::-1], dtype=np.int64)


def _major_components(mst: csr_matrix, k: int) -> list[np.ndarray]:
    """The point indices of each component of the forest large enough to be a stretch
    of the curve (≥ max(3 (k + 1), 2 % of the points)), largest first; the largest is
    always one. Smaller ones are outliers or specks and are only projected."""
    _, lab = connected_components(mst, directed=False)
    sizes = np.bincount(lab)
    floor = max(3 * (k + 1), 0.02 * len(lab))
    order = np.argsort(-sizes, kind="stable")
    keep = [c for i, c in enumerate(order) if i == 0 or sizes[c] >= floor]
    return [np.flatnonzero(lab == c) for c in keep]


def _smoothed_route(pts: np.ndarray, route: np.ndarray, own: np.ndarray, res: float,
                    closed: bool | None) -> tuple[np.ndarray, float, int, int]:
    """The route smoothed over about four band half-widths (see :func:`order_points`,
    step 3), with the band half-width b measured on the points ``own`` of its
    component; returns (smoothed route, b, the window's half-width, its cap)."""
    step = float(np.mean(np.linalg.norm(np.diff(route, axis=0), axis=1))) or res
    cap = (len(route) - 1) // 2  # moving averages over at most the whole route
    rough = moving_average(route, min(4, cap), bool(closed))
    band = float(project_to_polyline(own, rough, closed=bool(closed), extend=True)[1].mean())
    half = max(2, int(np.ceil(2.0 * band / step)))
    half = min(half, max(1, len(route) // 8))
    return moving_average(route, min(half, cap), bool(closed)), band, half, cap


def _run_on(pts: np.ndarray, line: np.ndarray, specks: tuple[np.ndarray, np.ndarray],
            tree: cKDTree, k: int) -> list[int]:
    """The speck points that continue the open polyline ``line`` past its last vertex,
    in the order they follow it (their indices). ``specks`` = (free, spacing): the
    mask of the speck points (those chained are unmarked) and every point's mean
    distance ℓ to its k nearest neighbours.

    The run is the line's last k + 1 vertices; its next point is the speck point q
    nearest its end p within the reach R = :data:`_LONG_EDGE` × the median of its last
    k steps (the tree's cut, measured along the run), ahead of it ((q − p)·u ≥
    ½ ‖q − p‖, u the unit chord of its last k steps: within 60° of its heading) and
    with ℓ_q ≤ R (a point of a stretch has neighbours along it; a stray's are all far);
    then q is the run's end. A stretch sampled more thinly than the rest falls apart
    into specks (its steps are long against the median edge of the whole tree), and
    projected onto the end ray of a bending route they came out in a zig-zag."""
    free, spacing = specks
    run = list(line[-(k + 1):])
    steps = [float(v) for v in np.linalg.norm(np.diff(line[-(k + 1):], axis=0), axis=1)]
    out: list[int] = []
    while True:  # one pass per point chained on: a few, next to the graph work
        reach = _LONG_EDGE * statistics.median(steps[-k:])
        p, u = run[-1], run[-1] - run[max(len(run) - k - 1, 0)]
        u = u / (np.linalg.norm(u) or 1.0)
        cand = np.asarray(tree.query_ball_point(p, reach), dtype=np.int64)
        cand = cand[free[cand]]
        step = pts[cand] - p
        dist = np.linalg.norm(step, axis=1)
        ahead = (step @ u >= 0.5 * dist) & (spacing[cand] <= reach)
        if not ahead.any():
            return out
        j = int(np.argmin(np.where(ahead, dist, np.inf)))
        free[cand[j]] = False
        out.append(int(cand[j]))
        run.append(pts[cand[j]])
        steps.append(float(dist[j]))


def _grown(pts: np.ndarray, line: np.ndarray, specks: tuple[np.ndarray, np.ndarray],
           tree: cKDTree, k: int) -> np.ndarray:
    """The open polyline ``line`` run on at both ends through the specks that continue
    it (:func:`_run_on`)."""
    if not specks[0].any():
        return line
    tail = _run_on(pts, line, specks, tree, k)
    head = _run_on(pts, line[::-1], specks, tree, k)
    return np.vstack([pts[head[::-1]], line, pts[tail]])


def _chained(routes: list[np.ndarray]) -> np.ndarray:
    """One open polyline through several open routes (the first one first): the route
    whose end lies nearest an end of the chain so far is joined there (reversed as
    needed), by the straight segment between the two ends — across a gap in the data."""
    chain, rest = routes[0], list(routes[1:])
    while rest:
        best = None
        for j, r in enumerate(rest):
            for at_tail in (True, False):
                end = chain[-1] if at_tail else chain[0]
                for flip in (False, True):
                    rr = r[::-1] if flip else r
                    d = float(np.linalg.norm((rr[0] if at_tail else rr[-1]) - end))
                    if best is None or d < best[0]:
                        best = (d, j, at_tail, rr)
        _, j, at_tail, rr = best
        chain = np.vstack([chain, rr] if at_tail else [rr, chain])
        rest.pop(j)
    return chain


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
    1. kNN graph (symmetrised, edge weight = distance) → minimum spanning tree, its
       edges longer than 8 × the median edge cut (they cross a gap or reach a stray
       point; see 6).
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
    6. Gaps (occlusions): where the band is broken into several components of the kNN
       graph, each one large enough to be a stretch of the curve (≥ max(3 (k + 1), 2 %
       of the points)) gets its own route (steps 2–3); the routes are chained end to
       end, each joined at its end nearest an end of the chain so far, by the straight
       segment across the gap, and step 5 projects onto that chain (closed only when its
       two ends pass the test of step 4). Projecting the other components onto the
       largest one's end rays instead interleaves them wherever the curve turns back
       beside that ray (an arch's far jamb beside its near one).
    7. Sparse ends: a stretch sampled more thinly than the rest (its steps long against
       the median edge) falls apart into specks. Before steps 4–5, the route (or the
       chain of step 6) is run on at each end through the specks that continue it, in
       their own order (:func:`_run_on`: the nearest speck point ahead, within 8 × the
       median of the run's last k steps, whose own neighbours are that near), and
       everything is projected onto the route so grown; the specks' polyline replaces
       the end ray, which a bending stretch leaves (its points came out in a zig-zag),
       and a loop's specks in the gap between its route's ends close it. Unless
       specks continue the route, steps 4–5 are as above.
    """
    pts = as_coords(xyz, "points to order", 3)
    mst, spacing, res, tree = _knn_mst(pts, k)
    parts = _major_components(mst, k)
    paths = [_tree_diameter(mst, members) for members in parts]
    if len(paths[0]) < 4:  # degenerate: order along the first principal axis
        axis = fit_line(pts)[1]
        return np.argsort(pts @ axis, kind="stable"), bool(closed)
    free = np.ones(len(pts), dtype=bool)
    for members in parts:
        free[members] = False
    if len(parts) > 1:
        return _order_across_gaps(pts, parts, paths, res, tree, (free, spacing, k), closed)
    route = pts[paths[0]]
    _, band, half, cap = _smoothed_route(pts, route, pts, res, closed)
    trial = moving_average(route, min(half, cap), False)
    grown = _grown(pts, trial, (free, spacing), tree, k) if closed is not True else trial
    if closed is None:
        gap = float(np.linalg.norm(grown[0] - grown[-1]))
        length = float(arc_length(grown)[-1])
        closed = gap < LOOP_GAP * length and _gap_is_bridged(grown, tree, band, res)
    if len(grown) > len(trial):  # specks ran the route on: project onto the grown route
        s, _ = project_to_polyline(pts, grown, closed=closed, extend=not closed)
        return np.argsort(s, kind="stable").astype(np.int64), bool(closed)
    smooth = moving_average(route, min(half, cap), closed)
    s, _ = project_to_polyline(pts, smooth, closed=closed, extend=not closed)
    return np.argsort(s, kind="stable").astype(np.int64), bool(closed)


def _order_across_gaps(pts: np.ndarray, parts: list[np.ndarray], paths: list[np.ndarray],
                       res: float, tree: cKDTree,
                       specks: tuple[np.ndarray, np.ndarray, int],
                       closed: bool | None) -> tuple[np.ndarray, bool]:
    """:func:`order_points` for a band broken by gaps (occlusions) into several large
    components: each component's route smoothed on its own, the routes chained end to
    end across the gaps (:func:`_chained`) and run on through the specks past the
    chain's ends (:func:`_grown`), every point projected onto the chain."""
    free, spacing, k = specks
    routes, bands = [], []
    for members, path in zip(parts, paths):
        if len(path) < 4:
            continue  # a speck that passed the size floor: projected like an outlier
        smooth, band, _, _ = _smoothed_route(pts, pts[path], pts[members], res, False)
        routes.append(smooth)
        bands.append(band)
    chain = _chained(routes)
    if closed is not True:
        chain = _grown(pts, chain, (free, spacing), tree, k)
    if closed is None:
        gap = float(np.linalg.norm(chain[0] - chain[-1]))
        closed = gap < LOOP_GAP * float(arc_length(chain)[-1]) and _gap_is_bridged(
            chain, tree, float(np.mean(bands)), res)
    s, _ = project_to_polyline(pts, chain, closed=closed, extend=not closed)
    return np.argsort(s, kind="stable").astype(np.int64), bool(closed)


def goes_round(path: np.ndarray, xyz: np.ndarray) -> bool:
    """Do the points ``xyz`` (n, d) go round a loop? :func:`order_points`' closed test,
    asked only when the polyline ``path`` (m, d) that follows them — their stored
    order, or a skeleton's main path — has ends closer than :data:`LOOP_GAP` × its
    length (a loop's route must, for that test to say closed; a noisy path's length
    overstates the route's, so this lets through every case the test could close):
    an open section's far-apart ends skip the kNN graph and its spanning tree
    (measured: 19 ms on 400 points, ≈ 15 % of auto.fit's time on a 400-point free-form
    section)."""
    p = np.asarray(path, dtype=np.float64)
    if len(p) < 3 or np.linalg.norm(p[-1] - p[0]) >= LOOP_GAP * length(p):
        return False
    return order_points(xyz)[1]
