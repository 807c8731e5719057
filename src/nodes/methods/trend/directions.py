"""Trend directions of one neighbourhood (paper §3.1.3, Figure 4): central projection onto
the unit sphere around the group mean and clustering of the projected points.
"""

from __future__ import annotations

import math
from bisect import bisect_left, bisect_right
from itertools import pairwise

import numpy as np

from curveflow.nodes.methods.trend.tolerances import _CORE, _EXTRA_SEP_COS, _INNER, _MAX_CLUSTER

__all__ = ["group_trends", "sphere_clusters", "trend_directions"]


def sphere_clusters(
    u: np.ndarray, link_angle: float, min_size: int, core_fraction: float = _CORE,
) -> tuple[np.ndarray, np.ndarray]:
    """Cluster unit vectors on the sphere by single linkage on angular distance.

    Two projected points are linked when their angle is at most ``link_angle``; the
    connected components of that graph are the clusters (nearest-neighbour chaining, as
    in the paper's Figure 4 right). Only *core* points chain (DBSCAN-like): a point is
    core when it has at least ``core_fraction`` × the largest number of linked
    neighbours of any point; the other points join the cluster of their closest core
    neighbour (or are dropped). Without this the sparse noise tails between the trends
    of a junction (a Y seen from its centre) or of a dense cloud chain all trends into
    one cluster. Clusters with fewer than ``min_size`` members are discarded (outliers,
    stray points).

    Parameters
    ----------
    u : (m, d) float64 unit vectors (the centrally projected group), d ∈ {2, 3}.
    link_angle : linking threshold in radians, (0, π).
    min_size : the paper's N, the least number of projected points of a trend.
    core_fraction : density threshold of the core points, relative to the densest
        point; 0 gives plain single linkage of all points.

    Returns
    -------
    dirs : (c, d) float64 unit trend directions (normalised mean of each cluster's
        vectors), largest cluster first.
    sizes : (c,) int64 cluster sizes.
    """
    d = u.shape[1] if u.ndim == 2 else 3
    if len(u) < max(min_size, 1):
        return np.empty((0, d)), np.empty(0, dtype=np.int64)
    circle = d == 2 and core_fraction > 0 and link_angle < math.pi / 2
    if circle and len(u) <= _SMALL_GROUP:  # a sparse cloud's group: plain Python
        theta, order = _sorted_angles(u)
        counts, sums = _small_counts_sums(
            _small_core_labels_circle(theta.tolist(), order.tolist(), link_angle,
                                      core_fraction), u.tolist())
    else:
        if circle:
            labels = _core_labels_circle(u, link_angle, core_fraction)
        else:
            S = u @ u.T
            A = math.cos(link_angle) <= S
            labels = _core_labels(S, A, core_fraction) if core_fraction > 0 else _components(A)
        # rows with label −1 (noise) go to bin 0 and are dropped; each bin adds its rows
        # in row order
        n_comp = int(labels.max()) + 1
        c, s = _label_counts_sums(labels + 1, u, n_comp + 1)
        counts, sums = c.tolist()[1:], s.tolist()[1:]
    # the few clusters in plain Python (the arithmetic of the array forms: ‖s‖ =
    # √(Σ s_j²) summed in order, then s/‖s‖), largest first, ties in label order
    kept = []
    for size, s in zip(counts, sums):
        if size >= min_size:
            sq = 0.0
            for v in s:
                sq += v * v
            if sq > 0:
                norm = math.sqrt(sq)
                kept.append((size, [v / norm for v in s]))
    kept.sort(key=lambda c: -c[0])
    return (np.array([c[1] for c in kept], dtype=np.float64).reshape(len(kept), d),
            np.array([c[0] for c in kept], dtype=np.int64))


def _components(A: np.ndarray, among: np.ndarray | None = None) -> np.ndarray:
    """Connected components of a small dense graph: labels 0, 1, … numbered by each
    component's smallest index, as ``scipy.sparse.csgraph.connected_components`` numbers
    them (−1 outside ``among``).

    A : (n, n) bool symmetric adjacency. among : (n,) bool, the vertices of the subgraph
    to label (all when None). Breadth first, one whole frontier per vectorised step: for
    the few hundred projected points of a group that costs less than building the sparse
    matrix scipy's search needs.
    """
    n = len(A)
    free = np.ones(n, dtype=bool) if among is None else among.copy()
    labels = np.full(n, -1, dtype=np.int64)
    k = 0
    while free.any():
        front = np.zeros(n, dtype=bool)
        front[np.argmax(free)] = True  # the smallest free index seeds component k
        while front.any():
            free ^= front  # front ⊆ free
            labels[front] = k
            front = A[front].any(axis=0)
            front &= free
        k += 1
    return labels


def _label_sums(labels: np.ndarray, v: np.ndarray, k: int) -> np.ndarray:
    """(k, d) sum of the rows of v (n, d) with each label 0 … k − 1, added in row order
    (as ``np.add.at`` adds them)."""
    return _label_counts_sums(labels, v, k)[1]


def _label_counts_sums(labels: np.ndarray, v: np.ndarray, k: int
                       ) -> tuple[np.ndarray, np.ndarray]:
    """((k,) int64 count, (k, d) sum) of the rows of v (n, d) with each label 0 … k − 1,
    the sums added in row order (as ``np.add.at`` adds them): one ``np.bincount`` over
    the (label, column) cells of the flattened rows."""
    d = v.shape[1]
    cells = (labels[:, None] * d + np.arange(d)).reshape(-1)
    sums = np.bincount(cells, weights=v.reshape(-1), minlength=k * d).reshape(k, d)
    return np.bincount(labels, minlength=k), sums


def _core_labels(S: np.ndarray, A: np.ndarray, frac: float) -> np.ndarray:
    """Cluster labels of the projected points (−1: noise), linking dense points only.

    A point is *core* when its angular neighbourhood (``A``: within the link angle)
    holds at least ``frac`` × the largest neighbourhood count. Core points are linked by
    single linkage; every other point joins the cluster of its closest core neighbour
    (by the cosines ``S``; the first such core point on a tie), or is noise when it has
    none. The sparse tails of the noise between two trends (points of the band seen
    almost sideways, near a junction or on a dense cloud) then no longer chain the
    trends into one cluster.
    """
    deg = A.sum(axis=1)
    core = deg >= frac * deg.max()
    labels = _components(A, core)
    border = np.flatnonzero(~core)
    if len(border):
        Sb = np.where(A[border] & core, S[border], -np.inf)
        j = np.argmax(Sb, axis=1)
        has = np.isfinite(Sb[np.arange(len(border)), j])
        labels[border[has]] = labels[j[has]]
    return labels


def _core_labels_circle(u: np.ndarray, link: float, frac: float) -> np.ndarray:
    """:func:`_core_labels` of 2D unit vectors from their sorted polar angles, in
    O(m log m) instead of the O(m²) angle matrix (the same labels; ``link`` < π/2).

    On the circle two vectors are linked when their angular distance is ≤ ``link``, so
    a point's neighbours are the sorted angles within ±link of its own (wrapped by 2π),
    the components of the core points are the runs of sorted core angles without a gap
    > link (the last run joins the first across ±π when that gap is ≤ link), and a
    border point's closest core neighbour is the nearer of the core angles just below
    and just above its own (the lower original index on a tie, as ``argmax`` of the
    cosines picks the first). Labels are numbered by each component's smallest index.
    Groups of at most ``_SMALL_GROUP`` vectors (a sparse cloud's) are labelled in plain
    Python (:func:`_small_core_labels_circle`, the same steps and arithmetic): on a few
    dozen angles the array calls cost more than the work.
    """
    m = len(u)
    t, order = _sorted_angles(u)
    if m <= _SMALL_GROUP:
        return np.array(_small_core_labels_circle(t.tolist(), order.tolist(), link, frac),
                        dtype=np.int64)
    two_pi = 2 * math.pi
    wrapped = np.concatenate([t - two_pi, t, t + two_pi])
    deg = (np.searchsorted(wrapped, t + link, side="right")
           - np.searchsorted(wrapped, t - link, side="left"))  # in sorted order
    in_core = deg >= frac * deg.max()
    ct, ci = t[in_core], order[in_core]  # core angles (sorted) and their indices
    # the runs of core angles without a gap > link: their starts and lengths
    starts = np.flatnonzero(np.concatenate([[True], ct[1:] - ct[:-1] > link]))
    size = np.empty(len(starts), dtype=np.int64)
    size[:-1] = starts[1:] - starts[:-1]
    size[-1] = len(ct) - starts[-1]
    first = np.minimum.reduceat(ci, starts)  # the smallest index of each run
    runs = len(starts)
    run_of = np.arange(runs)
    if runs > 1 and ct[0] + two_pi - ct[-1] <= link:
        # the last run continues across ±π into the first
        first[0] = min(first[0], first[-1])
        first[-1] = m
        run_of[-1] = 0
    rank = np.empty(runs, dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(runs)
    labels = np.full(m, -1, dtype=np.int64)
    labels[ci] = np.repeat(rank[run_of], size)
    if len(ct) < m:
        bt, bi = t[~in_core], order[~in_core]
        # core angles and indices extended by one wrapped neighbour at each end
        et = np.concatenate([ct[-1:] - two_pi, ct, ct[:1] + two_pi])
        ei = np.concatenate([ci[-1:], ci, ci[:1]])
        above = np.searchsorted(ct, bt, side="left")  # first core angle ≥ the border's
        d_below = bt - et[above]
        d_above = et[above + 1] - bt
        j_below, j_above = ei[above], ei[above + 1]
        pick_below = (d_below < d_above) | ((d_below == d_above) & (j_below < j_above))
        j = np.where(pick_below, j_below, j_above)
        has = np.minimum(d_below, d_above) <= link
        labels[bi[has]] = labels[j[has]]
    return labels


_SMALL_GROUP = 48  # at most this many vectors: the plain-Python circle labelling


def _sorted_angles(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The polar angles of 2D vectors (m, 2) in ascending order, and the vectors'
    indices in that order (a stable sort): (m,) float64, (m,) int64."""
    theta = np.arctan2(u[:, 1], u[:, 0])
    order = np.argsort(theta, kind="stable")
    return theta[order], order


def _small_counts_sums(labels: list[int], rows: list[list[float]]
                       ) -> tuple[list[int], list[list[float]]]:
    """:func:`_label_counts_sums` of a small group in plain Python, label −1 (noise)
    left out: per label 0 … max, the count and the sum of its rows added in row order
    (the same floats)."""
    k = max(labels, default=-1) + 1
    counts, sums = [0] * k, [[0.0] * len(rows[0]) for _ in range(k)] if rows else []
    for lab, row in zip(labels, rows):
        if lab >= 0:
            counts[lab] += 1
            s = sums[lab]
            for j, v in enumerate(row):
                s[j] += v
    return counts, sums


def _small_core_labels_circle(t: list[float], order: list[int], link: float, frac: float
                              ) -> list[int]:
    """:func:`_core_labels_circle` of m vectors from their sorted polar angles ``t`` and
    the vectors' indices in that order, one float operation for each of its array
    operations (the same labels, bitwise): degrees by bisection in the angles wrapped by
    ±2π, the core runs, their ranks by smallest index (``sorted`` is stable, as the
    stable argsort), and each border point's nearer core neighbour below or above."""
    m, two_pi = len(t), 2 * math.pi
    wrapped = [v - two_pi for v in t] + t + [v + two_pi for v in t]
    deg = [bisect_right(wrapped, v + link) - bisect_left(wrapped, v - link) for v in t]
    need = frac * max(deg)
    core = [g >= need for g in deg]
    ct = [v for v, c in zip(t, core) if c]
    ci = [i for i, c in zip(order, core) if c]
    bounds = [0, *(j for j in range(1, len(ct)) if ct[j] - ct[j - 1] > link), len(ct)]
    runs = len(bounds) - 1
    first = [min(ci[a:b]) for a, b in pairwise(bounds)]
    run_of = list(range(runs))
    if runs > 1 and ct[0] + two_pi - ct[-1] <= link:  # the last run continues across ±π
        first[0] = min(first[0], first[-1])
        first[-1] = m
        run_of[-1] = 0
    rank = [0] * runs
    for r, j in enumerate(sorted(range(runs), key=first.__getitem__)):
        rank[j] = r
    labels = [-1] * m
    for run in range(runs):
        for j in range(bounds[run], bounds[run + 1]):
            labels[ci[j]] = rank[run_of[run]]
    if len(ct) < m:
        et = [ct[-1] - two_pi, *ct, ct[0] + two_pi]
        ei = [ci[-1], *ci, ci[0]]
        for v, i, c in zip(t, order, core):
            if c:
                continue
            a = bisect_left(ct, v)  # et[a] is the core angle below v, et[a + 1] above
            below, above = v - et[a], et[a + 1] - v
            j = ei[a] if below < above or (below == above and ei[a] < ei[a + 1]) else ei[a + 1]
            if min(below, above) <= link:
                labels[i] = labels[j]
    return labels


def trend_directions(
    group: np.ndarray, radius: float, link_angle: float, min_cluster: int,
    min_cluster_fraction: float = 0.05,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Trend directions of one local group (paper §3.1.3, Figure 4).

    The group is projected centrally onto the unit sphere around its arithmetic mean
    ``c``: uᵢ = (xᵢ − c)/‖xᵢ − c‖. Points closer than 0.35·r to ``c`` are skipped (their
    direction is dominated by the noise across the curve, a choice the paper leaves
    open). The projected points are clustered by :func:`sphere_clusters`.

    Parameters
    ----------
    group : (m, d) float64 neighbours of a trace position (within ``radius``).
    radius : neighbourhood radius r, input units.
    link_angle : clustering threshold, radians.
    min_cluster : N, the least cluster size.
    min_cluster_fraction : also require at least this fraction of the projected points
        (so N scales with the group size on dense clouds).

    Returns
    -------
    dirs : (c, d) unit trend directions, largest cluster first (c = 0 when none).
    sizes : (c,) cluster sizes.
    centre : (d,) the projection centre (group mean).
    """
    dirs, sizes, centre, _, _ = group_trends(group, radius, link_angle, min_cluster,
                                             min_cluster_fraction)
    return dirs, sizes, centre


def group_trends(
    group: np.ndarray, radius: float, link_angle: float, min_cluster: int,
    min_cluster_fraction: float = 0.05,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`trend_directions`, plus the offsets of the group from its mean, (m, d),
    and their lengths, (m,), which the tracer's step uses again."""
    centre = group.mean(axis=0)
    vec = group - centre
    dist = np.sqrt(np.add.reduce(vec * vec, axis=1))  # np.linalg.norm(vec, axis=1)
    shell = dist > _INNER * radius
    u = np.compress(shell, vec, axis=0) / dist[shell, None]  # vec[shell], faster
    if len(u) > _MAX_CLUSTER:  # deterministic thinning keeps the clustering O(1) per step
        u = u[np.linspace(0, len(u) - 1, _MAX_CLUSTER).astype(np.int64)]
    n_min = max(int(min_cluster), math.ceil(min_cluster_fraction * len(u)))
    dirs, sizes = sphere_clusters(u, link_angle, n_min)
    return (*_merge_close(dirs, sizes), centre, vec, dist)


def _merge_close(dirs: np.ndarray, sizes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Merge trend clusters less than 45° apart (one noisy trend split by a gap on the
    sphere); the merged direction is the size-weighted mean. Largest first."""
    if len(dirs) < 2:
        return dirs, sizes
    close = (dirs @ dirs.T) > _EXTRA_SEP_COS
    sums = dirs * sizes[:, None]
    if close.sum() == len(dirs):  # no pair within 45°: every trend is its own
        # sizes are sorted already (largest first): the stable order keeps them
        return sums / np.sqrt(np.add.reduce(sums * sums, axis=1, keepdims=True)), sizes
    lab = _components(close)
    k = lab.max() + 1
    sums = _label_sums(lab, sums, k)
    tot = np.bincount(lab, weights=sizes, minlength=k).astype(np.int64)
    sums /= np.linalg.norm(sums, axis=1, keepdims=True)
    order = np.argsort(-tot, kind="stable")
    return sums[order], tot[order]
