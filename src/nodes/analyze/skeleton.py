"""A cloud's skeleton and topology: junctions, loops, the main path and the arms.

Steps 4 and 5 of :mod:`curveflow.nodes.analyze.cloud`: voxel centroids (cell h = R/2)
projected twice onto the principal line of their k_fit neighbours, the minimum spanning
forest of the projected centroids, leaf twigs shorter than max(1.5 R, 0.03 L) pruned;
junctions are degree-≥ 3 vertices merged within 2R, a loop two leaves within
max(3h, 2R) that are far apart along the tree. All lengths are in cloud units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra, minimum_spanning_tree
from scipy.spatial import cKDTree

from curveflow.nodes.geometry import pca
from curveflow.nodes.geometry.neighbourhood import query_workers

__all__ = ["CloudSkeleton", "cloud_skeleton"]


@dataclass(frozen=True)
class CloudSkeleton:
    """The skeleton of a curve-like cloud.

    paths : ordered polylines, each (m, d) float64: the main path (the tree's diameter,
        or the loop) first, then one arm per leaf off it when there are junctions.
    edges : (e, 2, d) float64 segments of the spanning forest before pruning, every
        component (the outlier test measures distances to them).
    closed : the main path is a loop.
    junctions : (j, d) float64 junction positions (n_junctions = j).
    n_leaves, n_loops : leaves of the main tree; leaf pairs that close a loop.
    n_components : trees at least 3 R long.
    length : length L of the main tree after pruning.
    cell : voxel cell h; gap : largest leaf distance that closes a loop.
    """

    paths: tuple[np.ndarray, ...] = field(repr=False)
    edges: np.ndarray = field(repr=False)
    closed: bool
    junctions: np.ndarray = field(repr=False)
    n_leaves: int
    n_loops: int
    n_components: int
    length: float
    cell: float
    gap: float

    @property
    def n_junctions(self) -> int:
        return len(self.junctions)


def _thin(x: np.ndarray, tree: cKDTree, h: float, kfit: int) -> np.ndarray:
    """Voxel centroids projected twice onto the principal line of their neighbours."""
    cell = np.floor((x - x.min(axis=0)) / h).astype(np.int64)
    # one integer per voxel, in the lexicographic order of its cell (what np.unique on
    # the rows would sort by, without sorting rows)
    key = np.ravel_multi_index(tuple(cell.T), tuple(cell.max(axis=0) + 1))
    _, inv = np.unique(key, return_inverse=True)
    inv = inv.reshape(-1)
    m = int(inv.max()) + 1
    c = np.zeros((m, x.shape[1]))
    np.add.at(c, inv, x)
    c /= np.bincount(inv, minlength=m)[:, None]
    k = int(min(kfit, len(x)))
    for _ in range(2):
        _, nn = tree.query(c, k=k, workers=query_workers(len(c), k))
        mu, _, v = pca(x[nn])
        t = v[:, :, 0]
        c = mu + np.einsum("qd,qd->q", c - mu, t)[:, None] * t
    return c


def _mst(c: np.ndarray, link: float) -> list[list[int]]:
    """Adjacency lists of the minimum spanning forest of ``c`` (edges ≤ link)."""
    m = len(c)
    k = min(9, m)
    d, nn = cKDTree(c).query(c, k=k, workers=query_workers(len(c), k))
    rows = np.repeat(np.arange(m), k)
    d, nn = d.reshape(-1), nn.reshape(-1)
    keep = (nn != rows) & (d <= link)
    g = coo_matrix((d[keep] + 1e-12 * link, (rows[keep], nn[keep])), shape=(m, m)).tocsr()
    t = minimum_spanning_tree(g).tocoo()
    adj: list[list[int]] = [[] for _ in range(m)]
    for a, b in zip(t.row.tolist(), t.col.tolist()):
        adj[a].append(b)
        adj[b].append(a)
    return adj


def _prune(adj: list[list[int]], c: np.ndarray, min_len: float, gap: float = math.inf
           ) -> list[set[int]]:
    """Remove leaf twigs shorter than ``min_len`` (walk leaf → first junction), their
    length counted over the edges of at most ``gap`` only.

    The spanning forest links nodes up to far apart, so a clump of a few outliers off
    the curve hangs on it by one long edge across empty space; counted, that edge made
    a twig of strays long enough to stay, a junction and a "branching" cloud
    (closed/2D σ = 0.01, 1,500 points, 5 % outliers, fresh seed 86831: four nodes of
    outliers 0.03 long, on a 0.12 jump; auto.fit then traced the strays as a branch of
    their own, d% −368.6 against 94.0 for the recommended chain)."""
    nbr = [set(a) for a in adj]
    for _ in range(4):
        changed = False
        for leaf in [i for i, a in enumerate(nbr) if len(a) == 1]:
            if len(nbr[leaf]) != 1:
                continue
            walk, prev, cur, length = [leaf], -1, leaf, 0.0
            while len(nbr[cur]) <= 2:
                nxt = [j for j in nbr[cur] if j != prev]
                if not nxt:
                    break
                step = c[nxt[0]] - c[cur]
                edge = math.sqrt(step.dot(step))  # np.linalg.norm's arithmetic
                if edge <= gap:
                    length += edge
                if length >= min_len:  # a long twig stays whatever it ends at (the
                    break  # length only grows): no need to walk a chain to its end
                prev, cur = cur, nxt[0]
                if len(nbr[cur]) <= 2:
                    walk.append(cur)
            if len(nbr[cur]) >= 3 and length < min_len:
                for j in walk:
                    for o in list(nbr[j]):
                        nbr[o].discard(j)
                    nbr[j] = set()
                changed = True
        if not changed:
            break
    return nbr


def _tree_matrix(nbr: list[set[int]], c: np.ndarray) -> csr_matrix:
    rows = [i for i, a in enumerate(nbr) for _ in a]
    cols = [j for a in nbr for j in a]
    w = np.linalg.norm(c[rows] - c[cols], axis=1) + 1e-12 if rows else np.zeros(0)
    return coo_matrix((w, (rows, cols)), shape=(len(c), len(c))).tocsr()


def _path(pred: np.ndarray, a: int, b: int) -> list[int]:
    out = [b]
    while out[-1] != a and out[-1] >= 0:
        out.append(int(pred[out[-1]]))
    return out[::-1]


def _junctions(c: np.ndarray, jn: np.ndarray, r: float) -> np.ndarray:
    """Positions (j, d) of the vertices ``jn`` (degree ≥ 3) merged within 2R."""
    if not len(jn):
        return np.empty((0, c.shape[1]))
    pairs = cKDTree(c[jn]).query_pairs(2.0 * r, output_type="ndarray")
    jg = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])) if len(pairs) else
                    (np.zeros(0), (np.zeros(0, int), np.zeros(0, int))),
                    shape=(len(jn), len(jn)))
    n, jl = connected_components(jg, directed=False)
    return np.array([c[jn[jl == i]].mean(axis=0) for i in range(n)])


def _loops(c: np.ndarray, g: csr_matrix, leaves: np.ndarray, gap: float, tree_len: float
           ) -> list[tuple[int, int, float]]:
    """Leaf pairs (i, j, distance along the tree) within ``gap`` of each other but at
    least max(3 gap, L/2) apart along the tree: the two ends of a loop."""
    dist_l = dijkstra(g, directed=False, indices=leaves) if len(leaves) else np.zeros((0, 0))
    loops = []
    for i in range(len(leaves)):
        for j in range(i + 1, len(leaves)):
            e = float(np.linalg.norm(c[leaves[i]] - c[leaves[j]]))
            along = float(dist_l[i, leaves[j]])
            if e <= gap and np.isfinite(along) and along >= max(3.0 * gap, 0.5 * tree_len):
                loops.append((i, j, along))
    return loops


def _main_path(g: csr_matrix, members: np.ndarray, leaves: np.ndarray, loop: bool
               ) -> tuple[list[int], bool]:
    """Vertex indices of the main path (the loop, else the tree diameter) and whether
    it is closed."""
    start = int(members[0]) if len(leaves) == 0 else int(leaves[0])
    d0, _ = dijkstra(g, directed=False, indices=start, return_predecessors=True)
    d0 = np.where(np.isfinite(d0), d0, -1)
    a = int(np.argmax(d0))
    da, pred = dijkstra(g, directed=False, indices=a, return_predecessors=True)
    b = int(np.argmax(np.where(np.isfinite(da), da, -1)))
    closed = False
    if loop and len(leaves) == 2:
        closed, a = True, int(leaves[0])
        _, pred = dijkstra(g, directed=False, indices=a, return_predecessors=True)
        b = int(leaves[1])
    return _path(pred, a, b), closed


def cloud_skeleton(x: np.ndarray, tree: cKDTree, radius: float, k_fit: int) -> CloudSkeleton:
    """The skeleton of the curve-like cloud ``x`` ((n, d) float64; ``tree`` its KD-tree)
    at the curve scale: R = ``radius``, neighbourhoods of ``k_fit`` points."""
    r = float(radius)
    ext = float(np.ptp(x, axis=0).max())
    h = max(r / 2.0, ext / 1500.0)
    c = _thin(x, tree, h, int(k_fit))
    # drop nodes with little support (stray outliers, thin bridges)
    support = np.asarray(tree.query_ball_point(c, r, return_length=True,
                                                 workers=query_workers(len(c))))
    c = c[support >= max(3.0, 0.1 * float(np.median(support)))]
    link = max(3.0 * h, 10.0 * r)  # the kNN graph is local already; cut only far jumps
    adj = _mst(c, link)
    ends = np.array([(i, j) for i, a in enumerate(adj) for j in a if j > i], np.int64
                    ).reshape(-1, 2)
    seg = np.linalg.norm(c[ends[:, 0]] - c[ends[:, 1]], axis=1)
    gap = max(3.0 * h, 2.0 * r)  # the longest step along a curve (see _loops)
    nbr = _prune(adj, c, max(1.5 * r, 0.03 * float(np.sum(seg))), gap)
    alive = np.array([len(a) > 0 for a in nbr])
    g = _tree_matrix(nbr, c)
    ncomp, lab = connected_components(g, directed=False)
    sizes = np.bincount(lab[alive], minlength=ncomp) if alive.any() else np.zeros(1, int)
    members = np.flatnonzero((lab == int(np.argmax(sizes))) & alive)
    deg = np.array([len(a) for a in nbr])
    junctions = _junctions(c, members[deg[members] >= 3], r)
    leaves = members[deg[members] == 1]
    tree_len = float(g[members][:, members].sum() / 2.0)
    loops = _loops(c, g, leaves, gap, tree_len)
    main, closed = _main_path(g, members, leaves, bool(loops))
    paths = [c[main]]
    if len(junctions):  # the other arms: leaf → nearest main-path vertex
        on_main = set(main)
        for leaf in leaves:
            if int(leaf) in on_main:
                continue
            dl, pl = dijkstra(g, directed=False, indices=int(leaf), return_predecessors=True)
            tgt = min(on_main, key=lambda v: dl[v])
            paths.append(c[_path(pl, int(leaf), tgt)])
    edges = c[ends].reshape(-1, 2, x.shape[1])  # every forest edge (i < j), in adj's order
    return CloudSkeleton(tuple(paths), edges, closed, junctions, len(leaves), len(loops),
                         int(np.sum(sizes * h >= 3 * r)), tree_len, h, gap)
