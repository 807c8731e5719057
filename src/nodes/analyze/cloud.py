"""Measuring a cloud's input attributes (paper §2, Tables 2 and 3) from the points alone.

The paper selects an approximation method from the input attributes of Table 3:
organisation (1 a/b), point distribution (2 a–f: open, closed, smoothly joined,
branching, angular joints, density/width variation) and spatial dimension (3 a/b), plus
resolution, noise and outliers (§2, §3.1.3). The paper classifies by eye; here every
attribute is measured and comes with the number behind it.

Pipeline (choices the paper leaves open, all made here):

1. **outliers**, in two passes. (a) Before anything else, isolated points: the distance
   to the 8th neighbour exceeds 3 × its median over the cloud *and* 3 × the median over
   the point's own neighbours (absolute and relative, so the sparse end of a
   variable-density cloud is not flagged). That misses outliers whose neighbours are
   outliers too (a scatter of them). (b) Once the skeleton is known (step 4: every
   edge of its spanning forest before pruning, all components), every point farther
   from it than T = max(6 σ̂, 2 R) is an outlier as well: 6 σ̂ is beyond the noise band
   (a Gaussian band leaves ~10⁻⁸ of its points out), 2 R beyond the skeleton's own
   error at ends and junctions. Measured over 216 synthetic clouds
   (``python benchmarks/sweep_outliers.py``): 81 % of the outliers farther than
   max(0.1, 6σ) from the true curve are found, against 11 % by (a) alone; 0.018 % of
   the inliers are flagged.
2. **local scale** — kNN neighbourhoods of k = 8, 12, 16, … points around 400 sample
   points; the smallest k whose median elongation √(λ₁/λ₂) ≥ 2.5 is the *curve scale*
   k* (λ from the neighbours within 5 × the median distance of the principal line, so
   a few scattered outliers do not swamp λ₂: :func:`_robust_spread`). A cloud that
   never reaches it at any k ≤ n/2 is no curve (it fills an area,
   a surface or a volume). With k_fit = 2k*, a quadratic y(x) fitted to each
   neighbourhood in its PCA frame gives the noise σ̂ (per normal direction, as
   ``synth_cloud``'s ``noise``): σ̂² = median(RSS) / median(χ²_{(k−3)(d−1)}).
3. **dimension** — PCA of the inliers; 3D input is planar (→ 2D, with its plane) when
   the RMS distance to the best plane is ≤ max(2 σ̂, 0.005 × extent).
4. **skeleton** — voxel centroids (cell h = R/2, R the median radius of the k*
   neighbourhoods), each projected twice onto the principal line of its k_fit inlier
   neighbours (which collapses the noise band onto its centre line), minimum spanning
   tree of the projected centroids (edges ≤ 3h), leaf twigs shorter than
   max(3R, 0.05 L) pruned (L = tree length).
5. **topology** — junctions: tree nodes of degree ≥ 3 merged within 2R; *branching*
   when ≥ 1 junction remains. Loops: two leaves within max(3h, 2R) of each other but
   ≥ max(8 × that, L/4) apart along the tree; *closed* when the main path is such a loop.
6. **main path** — the tree diameter (or the loop), resampled at spacing R/4; turning
   angle θ_a(s) between the chords p(s) − p(s − a) and p(s + a) − p(s) at the corner
   scale a = clip(2.5 R, 0.04 L, 0.1 L). A *corner* is a peak θ_a ≥ 50° whose angle
   stays at half scale (θ_{a/2} / θ_a ≥ 0.7: a corner's turn does not depend on the
   window, an arc's turn halves with it).
7. **inflections** — the tangent direction of the main path in its best plane, unwrapped;
   its monotone legs of ≥ 30° turn (zig-zag filter). Two or more legs = the curvature
   changes sign: segments joined smoothly with varying curvature (Table 2, type 3).
8. **density / width** — inliers projected onto the main path, counted in 6–20 bins of
   equal arc length; CV of the counts with the Poisson part removed,
   √max(CV² − 1/mean, 0); width CV = CV of the per-bin RMS distance to the path.

Decision order for the single ``distribution`` label (a cloud may carry several
``features``): not a curve → branching → closed → angular → variable_density →
smooth_joints → open. Variable density is tested before smooth joints because an
uneven cloud along a wave also turns both ways; a user who needs both sees both flags.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra, minimum_spanning_tree
from scipy.spatial import cKDTree

from curveflow.nodes.preprocess.polyline import (
    arc_length,
    as_coords,
    polyline_distance,
    project_to_polyline,
)

__all__ = ["CloudAnalysis", "analyze_cloud"]

# Tolerances, one place.
MIN_POINTS = 10
_K_CANDIDATES = (8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256)
_ELONGATION = 2.5  # median √(λ1/λ2) of a curve-scale neighbourhood
_OUT_K = 8
_OUT_FACTOR = 3.0
_FAR_SIGMAS = 6.0  # a point farther than max(6 σ̂, 2 R) from the skeleton is an outlier
_FAR_RADII = 2.0
_TRIM = 5.0  # elongation: neighbours farther than 5 × the median from the principal line out
_PLANAR_SIGMAS = 2.0
_PLANAR_EXTENT = 0.005
_CORNER_DEG = 65.0
_CORNER_PSI = 0.12
_LEG_DEG = 30.0
_DENSITY_CV = 0.35
_SAMPLES = 400


@dataclass(frozen=True)
class CloudAnalysis:
    """Result of :func:`analyze_cloud`.

    data : JSON-able attributes and the numbers behind them (see :func:`analyze_cloud`).
    text : the plain-language explanation.
    inliers : (n,) bool mask of the points that are not outliers.
    paths : ordered skeleton polylines (the main path first), each (m, d) float64, in
        the input's coordinates; empty when the cloud is no curve.
    closed : the main path is a closed loop.
    """

    data: dict[str, Any]
    text: str
    inliers: np.ndarray = field(repr=False)
    paths: tuple[np.ndarray, ...] = field(default=(), repr=False)
    closed: bool = False

    @property
    def is_curve(self) -> bool:
        return bool(self.data["is_curve"])


# --- small helpers --------------------------------------------------------------------


def _pca(nb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Batched PCA of neighbourhoods (q, k, d): means (q, d), eigenvalues (q, d)
    descending, eigenvectors (q, d, d) (column j ↔ eigenvalue j)."""
    mu = nb.mean(axis=1)
    c = nb - mu[:, None, :]
    w, v = np.linalg.eigh(np.einsum("qki,qkj->qij", c, c) / nb.shape[1])
    return mu, w[:, ::-1], v[:, :, ::-1]


def _robust_spread(nb: np.ndarray) -> np.ndarray:
    """Eigenvalues (q, d), descending, of neighbourhoods (q, k, d) without their
    stragglers: a first PCA gives each point's distance ρ from the principal line; the
    covariance is recomputed on the points with ρ ≤ 5 × the neighbourhood's median ρ.
    A few scattered outliers in a neighbourhood (their ρ is large, and enters squared)
    would otherwise swamp λ₂ and hide an elongated band; a Gaussian band keeps all but
    ~10⁻³ of its points (a tighter cut made small clean neighbourhoods look elongated)."""
    mu, _, v = _pca(nb)
    c = nb - mu[:, None, :]
    along = np.einsum("qki,qi->qk", c, v[:, :, 0])
    rho = np.linalg.norm(c - along[:, :, None] * v[:, None, :, 0], axis=2)
    keep = (rho <= _TRIM * np.median(rho, axis=1, keepdims=True)).astype(float)
    cnt = keep.sum(axis=1)
    mu2 = np.einsum("qk,qki->qi", keep, nb) / cnt[:, None]
    c2 = (nb - mu2[:, None, :]) * np.sqrt(keep)[:, :, None]
    w = np.linalg.eigvalsh(np.einsum("qki,qkj->qij", c2, c2) / cnt[:, None, None])
    return w[:, ::-1]


def _median_chi2(k: float) -> float:
    return k * (1.0 - 2.0 / (9.0 * k)) ** 3


def _outliers(x: np.ndarray, tree: cKDTree) -> tuple[np.ndarray, float]:
    """(n,) bool outlier mask and the median kth-neighbour distance."""
    k = min(_OUT_K, len(x) - 1)
    d, nn = tree.query(x, k=k + 1, workers=-1)
    dk = d[:, -1]
    med = float(np.median(dk))
    local = np.median(dk[nn[:, 1:]], axis=1)
    return (dk > _OUT_FACTOR * med) & (dk > _OUT_FACTOR * local), med


def _curve_scale(x: np.ndarray, rng: np.random.Generator) -> dict[str, Any]:
    """Smallest kNN size whose neighbourhoods are elongated, and the noise σ̂ there.

    Dense clouds are thinned (random halves) until the curve scale is reached with
    k ≤ 256, so the search stays cheap; ``pool`` holds the indices of the points used.
    """
    n, d = x.shape
    pool = np.arange(n)
    elong, flat, ktest, sizes = [], [], [], []
    kstar = None
    while kstar is None:
        m = len(pool)
        px = x[pool]
        tree = cKDTree(px)
        q = px[rng.choice(m, min(_SAMPLES, m), replace=False)]
        ks = [k for k in _K_CANDIDATES if k <= m // 2] or [max(3, m // 2)]
        if elong:  # after thinning, continue above the scale already tested
            ks = [k for k in ks if k >= _K_CANDIDATES[-1] // 2] or ks
        for k in ks:
            _, nn = tree.query(q, k=k, workers=-1)
            w = np.maximum(_robust_spread(px[nn]), 1e-300)
            e = float(np.median(np.sqrt(w[:, 0] / w[:, 1])))
            elong.append(e)
            ktest.append(k)
            sizes.append(m)
            flat.append(float(np.median(np.sqrt(w[:, 1] / w[:, -1]))) if d == 3 else 0.0)
            if e >= _ELONGATION:
                kstar = k
                break
        if kstar is None:
            if m < 128:
                break
            pool = np.sort(rng.choice(pool, m // 2, replace=False))
    out: dict[str, Any] = {"k_tested": ktest, "pool_sizes": sizes, "elongation": elong,
                           "flatness": flat, "k_curve": kstar, "pool": pool}
    if kstar is None:
        return out
    px = x[pool]
    tree = cKDTree(px)
    kfit = int(min(kstar, len(px) - 1))
    dist, nn = tree.query(q, k=kfit, workers=-1)
    nb = px[nn]
    mu, _, v = _pca(nb)
    loc = np.einsum("qki,qij->qkj", nb - mu[:, None, :], v)
    t, y = loc[:, :, 0], loc[:, :, 1:]
    a = np.stack([np.ones_like(t), t, t * t], axis=2)
    ata = np.einsum("qki,qkj->qij", a, a) + 1e-12 * np.eye(3)
    beta = np.linalg.solve(ata, np.einsum("qki,qkm->qim", a, y))
    rss = ((y - np.einsum("qki,qim->qkm", a, beta)) ** 2).sum(axis=(1, 2))
    sigma = float(np.sqrt(np.median(rss) / _median_chi2((kfit - 3) * (d - 1))))
    _, nn_s = tree.query(q, k=kstar, workers=-1)
    radius = float(np.median(np.linalg.norm(px[nn_s[:, -1]] - q, axis=1)))
    out.update(k_fit=kfit, noise=sigma, radius=radius,
               radius_fit=float(np.median(dist[:, -1])))
    return out


def _plane(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centroid, singular values / √n (RMS extents per axis), axes (rows)."""
    mu = x.mean(axis=0)
    _, s, vt = np.linalg.svd(x - mu, full_matrices=False)
    return mu, s / np.sqrt(len(x)), vt


# --- skeleton -------------------------------------------------------------------------


def _thin(x: np.ndarray, tree: cKDTree, h: float, kfit: int) -> np.ndarray:
    """Voxel centroids projected twice onto the principal line of their neighbours."""
    cell = np.floor((x - x.min(axis=0)) / h).astype(np.int64)
    _, inv = np.unique(cell, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    m = int(inv.max()) + 1
    c = np.zeros((m, x.shape[1]))
    np.add.at(c, inv, x)
    c /= np.bincount(inv, minlength=m)[:, None]
    k = int(min(kfit, len(x)))
    for _ in range(2):
        _, nn = tree.query(c, k=k, workers=-1)
        mu, _, v = _pca(x[nn])
        t = v[:, :, 0]
        c = mu + np.einsum("qd,qd->q", c - mu, t)[:, None] * t
    return c


def _mst(c: np.ndarray, link: float) -> tuple[list[list[int]], np.ndarray]:
    """Adjacency lists of the minimum spanning forest (edges ≤ link) and edge weights."""
    m = len(c)
    k = min(9, m)
    d, nn = cKDTree(c).query(c, k=k, workers=-1)
    rows = np.repeat(np.arange(m), k)
    d, nn = d.reshape(-1), nn.reshape(-1)
    keep = (nn != rows) & (d <= link)
    g = coo_matrix((d[keep] + 1e-12 * link, (rows[keep], nn[keep])), shape=(m, m)).tocsr()
    t = minimum_spanning_tree(g).tocoo()
    adj: list[list[int]] = [[] for _ in range(m)]
    for a, b in zip(t.row.tolist(), t.col.tolist()):
        adj[a].append(b)
        adj[b].append(a)
    return adj, t


def _prune(adj: list[list[int]], c: np.ndarray, min_len: float) -> list[set[int]]:
    """Remove leaf twigs shorter than ``min_len`` (walk leaf → first junction)."""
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
                length += float(np.linalg.norm(c[nxt[0]] - c[cur]))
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


def _tree_matrix(nbr: list[set[int]], c: np.ndarray):
    rows = [i for i, a in enumerate(nbr) for _ in a]
    cols = [j for a in nbr for j in a]
    w = np.linalg.norm(c[rows] - c[cols], axis=1) + 1e-12 if rows else np.zeros(0)
    return coo_matrix((w, (rows, cols)), shape=(len(c), len(c))).tocsr()


def _path(pred: np.ndarray, a: int, b: int) -> list[int]:
    out = [b]
    while out[-1] != a and out[-1] >= 0:
        out.append(int(pred[out[-1]]))
    return out[::-1]


def _skeleton(x: np.ndarray, tree: cKDTree, scale: dict[str, Any]) -> dict[str, Any]:
    r = float(scale["radius"])
    ext = float(np.ptp(x, axis=0).max())
    h = max(r / 2.0, ext / 1500.0)
    c = _thin(x, tree, h, int(scale["k_fit"]))
    # drop nodes with little support (stray outliers, thin bridges)
    support = np.asarray(tree.query_ball_point(c, r, return_length=True, workers=-1))
    c = c[support >= max(3.0, 0.1 * float(np.median(support)))]
    link = max(3.0 * h, 10.0 * r)  # the kNN graph is local already; cut only far jumps
    adj, _ = _mst(c, link)
    seg = [float(np.linalg.norm(c[i] - c[j])) for i, a in enumerate(adj) for j in a if j > i]
    total = float(np.sum(seg))
    nbr = _prune(adj, c, max(1.5 * r, 0.03 * total))
    alive = np.array([len(a) > 0 for a in nbr])
    g = _tree_matrix(nbr, c)
    ncomp, lab = connected_components(g, directed=False)
    sizes = np.bincount(lab[alive], minlength=ncomp) if alive.any() else np.zeros(1, int)
    main = int(np.argmax(sizes))
    members = np.flatnonzero((lab == main) & alive)
    deg = np.array([len(a) for a in nbr])
    # junctions: degree ≥ 3 nodes of the main tree, merged within 2R
    jn = members[deg[members] >= 3]
    n_junctions, junctions = 0, np.empty((0, x.shape[1]))
    if len(jn):
        pairs = cKDTree(c[jn]).query_pairs(2.0 * r, output_type="ndarray")
        jg = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])) if len(pairs) else
                        (np.zeros(0), (np.zeros(0, int), np.zeros(0, int))),
                        shape=(len(jn), len(jn)))
        n_junctions, jl = connected_components(jg, directed=False)
        junctions = np.array([c[jn[jl == i]].mean(axis=0) for i in range(n_junctions)])
    leaves = members[deg[members] == 1]
    tree_len = float(g[members][:, members].sum() / 2.0)
    dist_l = dijkstra(g, directed=False, indices=leaves) if len(leaves) else np.zeros((0, 0))
    gap = max(3.0 * h, 2.0 * r)
    loops = []
    for i in range(len(leaves)):
        for j in range(i + 1, len(leaves)):
            e = float(np.linalg.norm(c[leaves[i]] - c[leaves[j]]))
            along = float(dist_l[i, leaves[j]])
            if e <= gap and np.isfinite(along) and along >= max(3.0 * gap, 0.5 * tree_len):
                loops.append((i, j, along))
    # main path: the loop if there is one, else the tree diameter
    start = int(members[0]) if len(leaves) == 0 else int(leaves[0])
    d0, _ = dijkstra(g, directed=False, indices=start, return_predecessors=True)
    d0 = np.where(np.isfinite(d0), d0, -1)
    a = int(np.argmax(d0))
    da, pred = dijkstra(g, directed=False, indices=a, return_predecessors=True)
    b = int(np.argmax(np.where(np.isfinite(da), da, -1)))
    closed = False
    if loops and len(leaves) == 2:
        closed, a = True, int(leaves[0])
        _, pred = dijkstra(g, directed=False, indices=a, return_predecessors=True)
        b = int(leaves[1])
    main_path = c[_path(pred, a, b)]
    paths = [main_path]
    if n_junctions:  # the other arms: leaf → nearest main-path vertex
        on_main = set(_path(pred, a, b))
        for leaf in leaves:
            if int(leaf) in on_main:
                continue
            dl, pl = dijkstra(g, directed=False, indices=int(leaf), return_predecessors=True)
            tgt = min(on_main, key=lambda v: dl[v])
            paths.append(c[_path(pl, int(leaf), tgt)])
    edges = np.array([(c[i], c[j]) for i, a in enumerate(adj) for j in a if j > i]
                     ).reshape(-1, 2, x.shape[1])
    return {"paths": paths, "edges": edges, "closed": closed, "n_junctions": int(n_junctions),
            "junctions": junctions, "n_leaves": len(leaves), "n_loops": len(loops),
            "n_components": int(np.sum(sizes * h >= 3 * r)), "length": tree_len,
            "cell": h, "gap": gap}


# --- along the main path --------------------------------------------------------------


def _resample(path: np.ndarray, step: float, closed: bool) -> np.ndarray:
    s = arc_length(path, closed)
    pts = np.vstack([path, path[:1]]) if closed else path
    m = max(int(s[-1] / step), 4)
    t = np.linspace(0.0, s[-1], m, endpoint=not closed)
    return np.column_stack([np.interp(t, s, pts[:, i]) for i in range(path.shape[1])])


def _smooth(p: np.ndarray, half: int, closed: bool) -> np.ndarray:
    if half < 1 or len(p) < 2 * half + 2:
        return p
    q = 2 * half + 1
    ext = np.vstack([p[-half:], p, p[:half]]) if closed else np.pad(p, ((half, half), (0, 0)),
                                                                    mode="edge")
    cs = np.vstack([np.zeros((1, p.shape[1])), np.cumsum(ext, axis=0)])
    return (cs[q:] - cs[:-q]) / q


def _turning(p: np.ndarray, k: int, closed: bool) -> np.ndarray:
    """(m,) turning angle (rad) between chords over k steps back and k steps ahead;
    NaN where the window leaves an open path."""
    m = len(p)
    idx = np.arange(m)
    back, ahead = idx - k, idx + k
    if closed:
        back, ahead = back % m, ahead % m
    ok = (back >= 0) & (ahead < m)
    out = np.full(m, np.nan)
    u = p[idx[ok]] - p[back[ok]]
    v = p[ahead[ok]] - p[idx[ok]]
    cos = np.einsum("ij,ij->i", u, v) / np.maximum(
        np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1), 1e-300)
    out[ok] = np.arccos(np.clip(cos, -1.0, 1.0))
    return out


def _chord_angle(p: np.ndarray, i0: np.ndarray, i1: np.ndarray, j0: np.ndarray,
                 j1: np.ndarray) -> np.ndarray:
    """Angle (rad) between chords p[i1] − p[i0] and p[j1] − p[j0] (index arrays)."""
    u, v = p[i1] - p[i0], p[j1] - p[j0]
    cos = np.einsum("ij,ij->i", u, v) / np.maximum(
        np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1), 1e-300)
    return np.arccos(np.clip(cos, -1.0, 1.0))


def corner_profile(p: np.ndarray, step: float, a: float, blur: float, closed: bool
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Corner angle and side curvedness along a resampled path.

    For vertex i, with k = a/step and b = blur/step: the *corner angle* θ(i) between
    the side chords [i − k, i − b] and [i + b, i + k] (the blurred zone ±b around i
    left out), and the *curvedness* ψ(i) = the larger turning angle within one side
    chord (between its two halves), relative to θ(i). A corner has straight sides
    (ψ ≈ 0); an arc of radius ρ gives ψ ≈ (k − b) / (2 (k + b)).

    Returns (m,) θ in degrees (NaN where the window leaves an open path) and (m,) ψ.
    """
    m = len(p)
    k = max(3, round(a / step))
    b = int(np.clip(round(blur / step), 1, k - 2))
    mid = (k + b) // 2
    i = np.arange(m)
    idx = [i - k, i - mid, i - b, i + b, i + mid, i + k]
    if closed:
        idx = [j % m for j in idx]
        ok = np.ones(m, bool)
    else:
        ok = (i - k >= 0) & (i + k < m)
    sel = [j[ok] for j in idx]
    th = np.full(m, np.nan)
    psi = np.full(m, np.nan)
    theta = _chord_angle(p, sel[0], sel[2], sel[3], sel[5])
    left = _chord_angle(p, sel[0], sel[1], sel[1], sel[2])
    right = _chord_angle(p, sel[3], sel[4], sel[4], sel[5])
    th[ok] = np.rad2deg(theta)
    psi[ok] = np.maximum(left, right) / np.maximum(theta, 1e-9)
    return th, psi


def _corners(p: np.ndarray, step: float, a: float, blur: float, closed: bool
             ) -> list[dict[str, float]]:
    th, psi = corner_profile(p, step, a, blur, closed)
    k = max(3, round(a / step))
    found: list[dict[str, float]] = []
    taken = np.zeros(len(p), bool)
    for i in np.argsort(-np.nan_to_num(th, nan=-1.0)):
        if not th[i] >= _CORNER_DEG:
            break
        if taken[i]:
            continue
        taken[max(0, i - k):i + k + 1] = True
        if psi[i] <= _CORNER_PSI:
            found.append({"index": int(i), "angle_deg": float(th[i]),
                          "curvedness": float(psi[i])})
    return found


def _signed_turning(p: np.ndarray, k: int) -> np.ndarray:
    """(m,) cumulative signed tangent direction (degrees) along an open path.

    Tangents are chords over ±k steps; each step's turn is signed by its binormal
    t_i × t_{i+1} against the dominant binormal (2D: the plane normal), so in 3D the
    sign flips where the curve starts bending the other way (an inflection).
    """
    tan = p[2 * k:] - p[: -2 * k] if len(p) > 2 * k + 2 else np.diff(p, axis=0)
    tan = tan / np.maximum(np.linalg.norm(tan, axis=1, keepdims=True), 1e-300)
    t0, t1 = tan[:-1], tan[1:]
    turn = np.arccos(np.clip(np.einsum("ij,ij->i", t0, t1), -1.0, 1.0))
    if p.shape[1] == 2:
        sign = np.sign(t0[:, 0] * t1[:, 1] - t0[:, 1] * t1[:, 0])
    else:
        b = np.cross(t0, t1)
        ref = np.linalg.eigh(b.T @ b)[1][:, -1]
        sign = np.sign(b @ ref)
    return np.rad2deg(np.concatenate([[0.0], np.cumsum(sign * turn)]))


def _legs(p: np.ndarray, step: float, a: float, closed: bool) -> list[float]:
    """Monotone legs (signed degrees, each ≥ _LEG_DEG) of the signed tangent direction:
    a zig-zag filter with amplitude _LEG_DEG over :func:`_signed_turning`."""
    if closed or len(p) < 8:
        return []
    phi = _signed_turning(p, max(1, round(0.5 * a / step)))
    legs: list[float] = []
    pivot = hi = lo = phi[0]
    trend = 0
    for v in phi[1:]:
        hi, lo = max(hi, v), min(lo, v)
        if trend >= 0 and v <= hi - _LEG_DEG:
            if hi - pivot >= _LEG_DEG:
                legs.append(float(hi - pivot))
            pivot, trend, lo = hi, -1, v
        elif trend <= 0 and v >= lo + _LEG_DEG:
            if pivot - lo >= _LEG_DEG:
                legs.append(float(lo - pivot))
            pivot, trend, hi = lo, 1, v
    last = (hi - pivot) if trend >= 0 else (lo - pivot)
    if abs(last) >= _LEG_DEG:
        legs.append(float(last))
    return legs


def _density(x: np.ndarray, path: np.ndarray, closed: bool, r: float) -> dict[str, float]:
    s, dist = project_to_polyline(x, path, closed=closed, extend=False)
    length = float(arc_length(path, closed)[-1])
    nb = int(np.clip(length / (3.0 * r), 6, 20))
    lo, hi = (0.0, length) if closed else (0.05 * length, 0.95 * length)
    edges = np.linspace(lo, hi, nb + 1)
    b = np.searchsorted(edges, s, side="right") - 1
    ok = (b >= 0) & (b < nb)
    counts = np.bincount(b[ok], minlength=nb).astype(float)
    mean = float(counts.mean())
    cv = float(counts.std() / mean) if mean > 0 else 0.0
    excess = float(np.sqrt(max(cv**2 - 1.0 / max(mean, 1e-300), 0.0)))
    sq = np.bincount(b[ok], weights=dist[ok] ** 2, minlength=nb)
    width = np.sqrt(sq / np.maximum(counts, 1))
    wcv = float(width.std() / width.mean()) if width.mean() > 0 else 0.0
    return {"density_cv": excess, "density_cv_raw": cv, "density_ratio":
            float(np.percentile(counts, 90) / max(np.percentile(counts, 10), 1.0)),
            "width_cv": wcv, "bins": nb}


# --- the public function ----------------------------------------------------------------


def _not_curve(data: dict[str, Any], reason: str, mask: np.ndarray) -> CloudAnalysis:
    data.update(is_curve=False, reason=reason, distribution=None, features=[])
    text = f"Not a curve: {reason}."
    return CloudAnalysis(data, text, mask)


def analyze_cloud(xyz: np.ndarray, *, stored_ordered: bool | None = None, seed: int = 0,
                  max_points: int = 20_000) -> CloudAnalysis:
    """Classify a cloud as the paper's Table 3 does, from the points alone.

    Parameters
    ----------
    xyz : (n, d) float64, d ∈ {2, 3}, finite; coordinates in cloud units (usually m).
    stored_ordered : the ``ordered`` flag the points came with (reported next to the
        measured organisation; does not change it).
    seed : seed of the random subsamples (equal seeds give equal reports).
    max_points : the neighbourhood analysis runs on a random subsample of at most this
        many points (the resolution is measured on all of them).

    Returns
    -------
    CloudAnalysis whose ``data`` holds (all lengths in cloud units):

    ``is_curve`` / ``reason``; ``n_points``, ``input_dim``; ``organised`` (bool) with
    ``consecutive_ratio`` = median distance between consecutive stored points / local
    scale max(resolution, σ̂, L/n); ``dimension`` (2 or 3) with ``planarity_rms`` and
    ``planarity_tolerance`` and, for planar 3D input, ``plane`` (origin, normal);
    ``distribution`` (one of open, closed, smooth_joints, branching, angular,
    variable_density) and ``features`` (every type that applies); ``n_junctions`` and
    ``junctions``; ``corners`` (positions, angles); ``inflection_legs`` (degrees);
    ``density_cv``, ``width_cv``; ``resolution`` (mean nearest-neighbour distance);
    ``noise`` (σ̂ per normal direction); ``outlier_fraction``; ``length`` (skeleton
    length); ``scale`` (the neighbourhood sizes used).

    Notes
    -----
    See the module docstring for the pipeline and thresholds. Cost: O(n log n) for the
    resolution and outliers, then O(max_points · k) — about 0.1–0.3 s for 20 000 points.
    """
    x = as_coords(xyz, "points to analyse")
    n, d = x.shape
    data: dict[str, Any] = {"n_points": int(n), "input_dim": int(d),
                            "stored_ordered": stored_ordered}
    mask = np.ones(n, bool)
    uniq = np.unique(x, axis=0) if n else x
    if len(uniq) < MIN_POINTS:
        return _not_curve(data, f"only {len(uniq)} distinct point(s); at least {MIN_POINTS} "
                          "are needed to see a curve", mask)
    rng = np.random.default_rng(seed)
    sub = np.sort(rng.choice(n, max_points, replace=False)) if n > max_points else np.arange(n)
    w = x[sub]
    tree_all = cKDTree(w)
    out, _ = _outliers(w, tree_all)
    mask = ~out
    if n > max_points:  # the rest: isolated (absolute test) against the subsample
        k = min(_OUT_K, len(w) - 1)
        dk, _ = tree_all.query(x, k=k, workers=-1)
        med = float(np.median(tree_all.query(w, k=k + 1, workers=-1)[0][:, -1]))
        mask = dk[:, -1] <= _OUT_FACTOR * med
        mask[sub] = ~out
    data["outlier_fraction"] = float(out.mean())
    xi = w[~out]
    dq, _ = cKDTree(xi).query(xi[: min(len(xi), 200_000)], k=2, workers=-1)
    pos = dq[:, 1][dq[:, 1] > 0]
    res_w = float(pos.mean()) if len(pos) else 0.0
    data["resolution"] = _full_resolution(x, rng) if n > max_points else res_w
    if len(xi) < MIN_POINTS or res_w <= 0:
        return _not_curve(data, "almost every point is an isolated outlier", mask)
    scale = _curve_scale(xi, rng)
    pool = scale.pop("pool")
    data["scale"] = dict(scale)
    extent = float(np.ptp(xi, axis=0).max())
    mu, rms, axes = _plane(xi)
    if scale["k_curve"] is None:
        e = max(scale["elongation"])
        if d == 3 and max(scale["flatness"]) >= _ELONGATION:
            what = "the points fill a surface patch (locally flat, no dominant direction)"
        else:
            what = f"the points fill an area or volume (locally {'2D' if d == 2 else '3D'})"
        return _not_curve(data, f"{what}: no neighbourhood size makes them elongated "
                          f"(best median √(λ₁/λ₂) = {e:.2f} < {_ELONGATION})", mask)
    sigma = float(scale["noise"])
    data["noise"] = sigma
    # dimension
    tol = max(_PLANAR_SIGMAS * sigma, _PLANAR_EXTENT * extent)
    if d == 2:
        data.update(dimension=2, planarity_rms=0.0, planarity_tolerance=tol)
    else:
        planar = bool(rms[2] <= tol)
        data.update(dimension=2 if planar else 3, planarity_rms=float(rms[2]),
                    planarity_tolerance=tol)
        if planar:
            data["plane"] = {"origin": mu.tolist(), "normal": axes[2].tolist(),
                             "u": axes[0].tolist(), "v": axes[1].tolist()}
    xp = xi[pool]
    sk = _skeleton(xp, cKDTree(xp), scale)
    length = float(sk["length"])
    r = float(scale["radius"])
    data.update(length=length, n_junctions=sk["n_junctions"],
                junctions=np.asarray(sk["junctions"]).tolist(), n_loops=sk["n_loops"],
                n_leaves=sk["n_leaves"], n_components=sk["n_components"],
                skeleton_cell=sk["cell"])
    if length < 4.0 * max(r, sigma):
        return _not_curve(data, f"the skeleton is only {length:.3g} long for a band "
                          f"{r:.3g} wide: a compact blob, not a curve", mask)
    # organisation
    local = max(data["resolution"], sigma, length / n)
    consec = float(np.median(np.linalg.norm(np.diff(x, axis=0), axis=1))) if n > 1 else 0.0
    data["consecutive_ratio"] = consec / local
    data["organised"] = bool(consec <= 5.0 * local)
    # along the main path
    main = sk["paths"][0]
    closed = bool(sk["closed"])
    step = r / 4.0
    p = _smooth(_resample(main, step, closed), 2, closed)
    main_len = float(arc_length(p, closed)[-1])
    a = float(np.clip(3.0 * r, 0.05 * main_len, 0.12 * main_len))
    corners = _corners(p, step, a, r, closed) if not sk["n_junctions"] else []
    legs = _legs(p, step, a, closed) if not sk["n_junctions"] else []
    dens = _density(xi, main, closed, r)
    data.update(corner_scale=a, corners=[{**cn, "position": p[cn["index"]].tolist()}
                                         for cn in corners],
                inflection_legs=legs, **dens)
    feats = []
    if sk["n_junctions"] >= 1:
        feats.append("branching")
    if closed:
        feats.append("closed")
    if corners:
        feats.append("angular")
    if dens["density_cv"] >= _DENSITY_CV:
        feats.append("variable_density")
    if len(legs) >= 2:
        feats.append("smooth_joints")
    dist = feats[0] if feats else "open"
    data.update(is_curve=True, reason="", distribution=dist, features=feats or ["open"])
    paths = tuple(np.asarray(q) for q in sk["paths"])
    far = max(_FAR_SIGMAS * sigma, _FAR_RADII * r)
    mask &= polyline_distance(x, list(sk["edges"])) <= far
    data.update(outlier_fraction=float(1.0 - mask.mean()), outlier_distance=far)
    return CloudAnalysis(data, _explain(data), mask, paths, closed)


def _full_resolution(x: np.ndarray, rng: np.random.Generator) -> float:
    q = x[rng.choice(len(x), min(len(x), 100_000), replace=False)]
    dd, _ = cKDTree(x).query(q, k=2, workers=-1)
    pos = dd[:, 1][dd[:, 1] > 0]
    return float(pos.mean()) if len(pos) else 0.0


_TYPE_TEXT = {
    "open": "an open curve (Table 2, type 1)",
    "closed": "a closed loop (Table 2, type 2)",
    "smooth_joints": "smoothly joined segments with varying curvature (Table 2, type 3)",
    "branching": "a branching network (Table 2, type 4)",
    "angular": "segments meeting at sharp angles (Table 2, type 5)",
    "variable_density": "a curve with varying point density/width (Table 2, type 6)",
}


def _explain(dd: dict[str, Any]) -> str:
    lines = [f"The cloud is {_TYPE_TEXT[dd['distribution']]}."]
    lines.append(
        f"{dd['n_points']:,} points; resolution (mean nearest-neighbour distance) "
        f"{dd['resolution']:.4g}; noise σ ≈ {dd['noise']:.3g} (local quadratic fits); "
        f"{100 * dd['outlier_fraction']:.1f} % outliers (isolated points, or farther "
        f"than {dd['outlier_distance']:.3g} from the skeleton).")
    org = "organised: the stored order follows the curve" if dd["organised"] else \
        "unorganised: the stored order does not follow the curve"
    lines.append(f"It is {org} (median step between consecutive points = "
                 f"{dd['consecutive_ratio']:.1f} × the local spacing; ≤ 5 means ordered).")
    if dd["input_dim"] == 2:
        lines.append("It is 2D (planar input).")
    elif dd["dimension"] == 2:
        nrm = ", ".join(f"{v:.3f}" for v in dd["plane"]["normal"])
        lines.append(f"It is planar (2D): RMS distance {dd['planarity_rms']:.3g} from the "
                     f"best plane (normal {nrm}) ≤ tolerance {dd['planarity_tolerance']:.3g}.")
    else:
        lines.append(f"It is 3D: RMS distance {dd['planarity_rms']:.3g} from the best plane "
                     f"exceeds the tolerance {dd['planarity_tolerance']:.3g}.")
    lines.append(f"Skeleton length {dd['length']:.3g}; {dd['n_junctions']} junction(s); "
                 f"{'a closed loop' if 'closed' in dd['features'] else 'no loop'}; "
                 f"{len(dd['corners'])} sharp corner(s)"
                 + (" at " + ", ".join(f"{c['angle_deg']:.0f}°" for c in dd["corners"])
                    if dd["corners"] else "")
                 + f"; {len(dd['inflection_legs'])} turning leg(s) ≥ {_LEG_DEG:.0f}° "
                 f"(two or more = the curvature changes sign).")
    lines.append(f"Point density along the curve varies with CV {dd['density_cv']:.2f} "
                 f"(≥ {_DENSITY_CV} = variable density); width CV {dd['width_cv']:.2f}.")
    if len(dd["features"]) > 1:
        lines.append("Also shows: " + ", ".join(dd["features"][1:]) + ".")
    return "\n".join(lines)
