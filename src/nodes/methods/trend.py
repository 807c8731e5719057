"""The Trend method (paper §3.1.3): trace the skeleton of an unordered cloud along local
trend directions found by central projection of neighbourhoods onto a sphere.

For a trace position the neighbours within a radius ``r`` (set from the cloud's
resolution, the mean nearest-neighbour distance) are projected centrally onto a unit
sphere around their arithmetic mean. Clusters of at least ``N`` projected points are
*trends*: two opposite clusters on an interior curve point, one at a free end, three or
more at a junction. Stepping along the trend directions traces every branch; the traced
branches meet at junctions and close into loops for closed distributions.

The traced skeleton is then refined on the full cloud (local regression of the points
on their foot arc, ends to the cloud ends, junctions and corners at the intersection of
the branches' end lines, facing free ends at a corner joined); see
:func:`trend_skeleton` Notes. Everything is plain numpy / scipy; the node declaration
lives in ``trend_nodes.py``.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from curveflow.nodes.geometry import (
    arc_length,
    as_coords,
    end_line,
    fit_line,
    length,
    line_normal_equations,
    meet_lines,
    points_at,
    resample_polyline,
    resolution,
)

__all__ = [
    "TrendResult",
    "sphere_clusters",
    "trend_directions",
    "trend_skeleton",
]

# Tolerances of the tracer, all relative to the radius r or the step s (one place).
_INNER = 0.35  # projected points closer than _INNER·r to the projection centre are skipped
_CORE = 0.25  # a projected point is core with ≥ _CORE × the densest point's neighbours
_BACK_COS = 0.5  # a cluster within 60° of −heading is the "came from" trend
_EXTRA_SEP_COS = math.cos(math.radians(45.0))  # a junction trend differs ≥ 45° from fwd/bwd
_MERGE = 0.75  # merge into an existing vertex closer than _MERGE·s
_PROBE_TOL = 0.6  # a spawn direction is already traced if a vertex lies within _PROBE_TOL·r
_EXTRA_SIZE = 0.3  # a junction trend has ≥ 0.3 × the forward trend's projected points
_CORNER_COS = math.cos(math.radians(30.0))  # fwd vs −bwd bend marking a corner
_SEED_COUNT = 0.05  # seeds need ≥ _SEED_COUNT × the median neighbour count
_LOCAL_COUNT = 0.5  # groups below _LOCAL_COUNT × the median count grow their radius
_GROW_MAX = 3.0  # …up to _GROW_MAX·r
_SPARSE_LINK = 0.6  # sparse groups: link angle ≤ 0.6 rad, N ≥ 3 (see _Tracer._sparse_n)
_SPARSE_N = 3
_END_GAP = 4.0  # a free end's extension stops at a gap > max(0.25·r, 4 × its spacing)
_MIN_LOOP = 4.0  # a piece closes into a loop only when it is ≥ _MIN_LOOP·r long
_BRIDGE_TRIM = 0.5  # a bridged end drops its last _BRIDGE_TRIM·r (end nodes hook at gaps)
_MAX_CLUSTER = 400  # at most this many projected points are clustered per group
_MIN_POINTS = 10
_PROGRESS = 0.5  # a group mean lagging > (1 − _PROGRESS)·s·(its radius / r) behind the
#                   step target means the cloud ends ahead (the lag scales with the ball)
_AHEAD = 0.35  # …unless the points ahead along the forward trend reach a median ≥ _AHEAD·r
_AHEAD_COUNT = 0.3  # …and number ≥ _AHEAD_COUNT × the points behind (see _Tracer._continues)
_FIT_MIN = 8  # least points of a local fit (refinement)
_SPACING = 0.25  # refined vertices every _SPACING·r along the branches
_FIT_COUNT = 300  # a refinement window widens (≤ _FIT_WIDTH·r) to hold this many points
_FIT_WIDTH = 3.0
_FIT_ANGLE = 0.7  # …and narrows so the curve turns ≤ _FIT_ANGLE rad over a half window
_END_SPAN = 1.5  # junction and corner end lines use ≤ _END_SPAN·r of their branch
_QCOV = 0.4  # quadratic term only when the feet cover u < −_QCOV and u > _QCOV


@dataclass(frozen=True)
class TrendResult:
    """Output of :func:`trend_skeleton` (plain arrays; the node wraps it in a Skeleton).

    nodes : (k, d) float64 branch ends and junctions.
    branches : tuple of (m_i, d) float64 ordered polylines; branch i runs from
        ``nodes[edges[i, 0]]`` to ``nodes[edges[i, 1]]`` (its first and last rows). A
        closed loop has ``edges[i, 0] == edges[i, 1]`` and repeats its node at both ends.
    edges : (len(branches), 2) int64.
    resolution : mean nearest-neighbour distance of the traced (working) cloud, in
        input units.
    radius : neighbourhood radius r actually used, input units.
    step : trace step s, input units.
    n_used : number of points of the working subsample that was traced.
    """

    nodes: np.ndarray
    branches: tuple[np.ndarray, ...]
    edges: np.ndarray
    resolution: float
    radius: float
    step: float
    n_used: int
    info: dict = field(default_factory=dict)

    @property
    def degrees(self) -> np.ndarray:
        return np.bincount(self.edges.reshape(-1), minlength=len(self.nodes))

    @property
    def junctions(self) -> np.ndarray:
        return self.nodes[self.degrees >= 3]

    @property
    def is_single_loop(self) -> bool:
        return len(self.branches) == 1 and int(self.edges[0, 0]) == int(self.edges[0, 1])

    def vertices(self) -> np.ndarray:
        """(n, d) skeleton vertices: one branch in order (a loop without its repeated
        last row), otherwise all branches stacked with shared nodes listed once."""
        d = self.nodes.shape[1]
        if not self.branches:
            return np.empty((0, d))
        if len(self.branches) == 1:
            b = self.branches[0]
            return b[:-1] if self.is_single_loop else b
        parts = [self.nodes] + [b[1:-1] for b in self.branches]
        return np.vstack(parts)


# --------------------------------------------------------------------------- helpers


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
    cos_link = math.cos(link_angle)
    S = u @ u.T
    A = cos_link <= S
    labels = _core_labels(S, A, core_fraction) if core_fraction > 0 else \
        connected_components(csr_matrix(A), directed=False)[1]
    ok = labels >= 0
    u, labels = u[ok], labels[ok]
    n_comp = int(labels.max()) + 1 if len(labels) else 0
    sizes = np.bincount(labels, minlength=n_comp)
    sums = np.zeros((n_comp, d))
    np.add.at(sums, labels, u)
    keep = np.flatnonzero(sizes >= min_size)
    norms = np.linalg.norm(sums[keep], axis=1)
    keep, norms = keep[norms > 0], norms[norms > 0]
    order = np.argsort(-sizes[keep], kind="stable")
    keep, norms = keep[order], norms[order]
    return sums[keep] / norms[:, None], sizes[keep].astype(np.int64)


def _core_labels(S: np.ndarray, A: np.ndarray, frac: float) -> np.ndarray:
    """Cluster labels of the projected points (−1: noise), linking dense points only.

    A point is *core* when its angular neighbourhood (``A``: within the link angle)
    holds at least ``frac`` × the largest neighbourhood count. Core points are linked by
    single linkage; every other point joins the cluster of its closest core neighbour
    (by the cosines ``S``), or is noise when it has none. The sparse tails of the noise
    between two trends (points of the band seen almost sideways, near a junction or on
    a dense cloud) then no longer chain the trends into one cluster.
    """
    deg = A.sum(axis=1)
    core = deg >= frac * deg.max()
    ci = np.flatnonzero(core)
    labels = np.full(len(S), -1, dtype=np.int64)
    _, lab = connected_components(csr_matrix(A[np.ix_(ci, ci)]), directed=False)
    labels[ci] = lab
    border = np.flatnonzero(~core)
    if len(border):
        Sb = np.where(A[np.ix_(border, ci)], S[np.ix_(border, ci)], -np.inf)
        j = np.argmax(Sb, axis=1)
        has = np.isfinite(Sb[np.arange(len(border)), j])
        labels[border[has]] = lab[j[has]]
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
    centre = group.mean(axis=0)
    vec = group - centre
    dist = np.linalg.norm(vec, axis=1)
    shell = dist > _INNER * radius
    u = vec[shell] / dist[shell, None]
    if len(u) > _MAX_CLUSTER:  # deterministic thinning keeps the clustering O(1) per step
        u = u[np.linspace(0, len(u) - 1, _MAX_CLUSTER).astype(np.int64)]
    n_min = max(int(min_cluster), math.ceil(min_cluster_fraction * len(u)))
    dirs, sizes = sphere_clusters(u, link_angle, n_min)
    return (*_merge_close(dirs, sizes), centre)


def _merge_close(dirs: np.ndarray, sizes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Merge trend clusters less than 45° apart (one noisy trend split by a gap on the
    sphere); the merged direction is the size-weighted mean. Largest first."""
    if len(dirs) < 2:
        return dirs, sizes
    close = (dirs @ dirs.T) > _EXTRA_SEP_COS
    _, lab = connected_components(csr_matrix(close), directed=False)
    k = lab.max() + 1
    sums = np.zeros((k, dirs.shape[1]))
    np.add.at(sums, lab, dirs * sizes[:, None])
    tot = np.bincount(lab, weights=sizes, minlength=k).astype(np.int64)
    sums /= np.linalg.norm(sums, axis=1, keepdims=True)
    order = np.argsort(-tot, kind="stable")
    return sums[order], tot[order]


def _lateral_fit(x: np.ndarray, q: np.ndarray, h: np.ndarray, radius: float) -> np.ndarray:
    """Centre ``q`` across the trend: q + a, with a the intercept of the least-squares fit
    lat(t) ≈ a + b·t, t = (x − q)·h, lat = x − q − t·h (the group mean for a straight,
    evenly sampled trend; b removes the offset of a tilted or one-sided group). When the
    group spans both sides of q (t/r below −0.4 and above 0.4) a quadratic term c·t² is
    added: no curvature shrinkage (plain averaging is offset by ≈ r²κ/6), at 1.5× the
    noise of the linear intercept."""
    rel = x - q
    t = rel @ h
    lat = rel - t[:, None] * h
    if len(x) < 4:
        return q + lat.mean(axis=0)
    ts = t / radius
    A = np.column_stack([np.ones_like(ts), ts])
    a = np.linalg.lstsq(A, lat, rcond=None)[0][0]
    if ts.min() < -0.4 and ts.max() > 0.4 and len(x) >= 8:
        A2 = np.column_stack([A, ts * ts])
        coef, _, rank, _ = np.linalg.lstsq(A2, lat, rcond=None)
        if rank == 3:
            a = coef[0]
    if not np.all(np.isfinite(a)) or np.linalg.norm(a) > radius:
        a = lat.mean(axis=0)
    return q + a


def _auto_radius(pts: np.ndarray, tree: cKDTree, r0: float, thickness_factor: float,
                 rng: np.random.Generator, n_probe: int = 256, iters: int = 10) -> float:
    """Grow r from r0 until it spans ``thickness_factor`` × the cloud's thickness.

    The thickness at r is the median over ``n_probe`` random points of
    sqrt(mean of the d − 1 smallest eigenvalues of the neighbourhood covariance): the
    noise σ across the curve once r exceeds the band, ≈ r/2 while r is inside it (so r
    grows ≈ 3× per round until the neighbourhood is elongated). Fixed point
    r = max(r0, thickness_factor·σ̂).
    """
    d = pts.shape[1]
    probe = pts[rng.choice(len(pts), min(n_probe, len(pts)), replace=False)]
    r = r0
    for _ in range(iters):
        lists = tree.query_ball_point(probe, r, workers=-1)
        lens = np.fromiter((len(li) for li in lists), dtype=np.int64, count=len(lists))
        ok = lens >= d + 2
        if ok.sum() < 3:
            return r
        idx = np.concatenate([np.asarray(li, dtype=np.int64) for li, o in zip(lists, ok) if o])
        starts = np.concatenate([[0], np.cumsum(lens[ok])[:-1]])
        x = pts[idx]
        n = lens[ok][:, None]
        mean = np.add.reduceat(x, starts, axis=0) / n
        s2 = np.add.reduceat(x[:, :, None] * x[:, None, :], starts, axis=0) / n[:, :, None]
        cov = s2 - mean[:, :, None] * mean[:, None, :]
        ev = np.linalg.eigvalsh(cov)[:, : d - 1]
        sig = float(np.median(np.sqrt(np.maximum(ev.mean(axis=1), 0.0))))
        r_new = max(r0, thickness_factor * sig)
        done = abs(r_new - r) < 0.05 * r
        r = r_new
        if done:
            break
    return r


# --------------------------------------------------------------------------- tracer


class _Tracer:
    """Sequential tracer over a working cloud: vertices, edges and a spawn queue."""

    def __init__(self, pts: np.ndarray, tree: cKDTree, radius: float, step: float,
                 link: float, min_cluster: int, frac: float, max_turn: float,
                 resolution: float, max_steps: int, median_count: float) -> None:
        self.pts, self.tree = pts, tree
        self.r, self.s, self.link = radius, step, link
        self.n_min, self.frac = min_cluster, frac
        self.turn_cos = math.cos(math.radians(max_turn))
        self.res = resolution
        self.med = median_count
        self.max_steps = max_steps
        self.visited = np.zeros(len(pts), dtype=bool)
        self.V = np.empty((256, pts.shape[1]))
        self.nv = 0
        self.edges: list[tuple[int, int]] = []
        self.queue: list[tuple[int, np.ndarray]] = []
        self.corners: set[int] = set()
        self.spawns: list[tuple[np.ndarray, np.ndarray]] = []
        self.steps = 0
        self.trail_len = math.ceil(2.0 * radius / step) + 1

    # -- small primitives
    def ball(self, c: np.ndarray, r: float | None = None) -> np.ndarray:
        return np.asarray(self.tree.query_ball_point(c, self.r if r is None else r),
                          dtype=np.int64)

    def add_vertex(self, p: np.ndarray) -> int:
        if self.nv == len(self.V):
            self.V = np.vstack([self.V, np.empty_like(self.V)])
        self.V[self.nv] = p
        self.nv += 1
        return self.nv - 1

    def nearest_vertex(self, x: np.ndarray, exclude: list[int]) -> tuple[int, float]:
        if self.nv == 0:
            return -1, math.inf
        d = np.linalg.norm(self.V[: self.nv] - x, axis=1)
        d[exclude] = math.inf
        i = int(np.argmin(d))
        return i, float(d[i])

    def directions(self, c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        idx, r = self._local_ball(c)
        if len(idx) < self.n_min:
            return np.empty((0, self.pts.shape[1])), np.empty(0, np.int64), idx
        dirs, sizes, _ = trend_directions(self.pts[idx], r, self.link, self.n_min, self.frac)
        return dirs, sizes, idx

    # -- seeds
    def seed(self, i: int) -> None:
        """Start tracing from working point ``i`` (its group mean is the first vertex)."""
        idx = self.ball(self.pts[i])
        self.visited[idx] = True
        if len(idx) < self.n_min:
            return
        p0 = self.pts[idx].mean(axis=0)
        if self.nearest_vertex(p0, [])[1] < self.r:
            return
        dirs, sizes, idx = self.directions(p0)
        self.visited[idx] = True
        dirs = dirs[sizes >= _EXTRA_SIZE * sizes.max()] if len(dirs) else dirs
        if len(dirs) == 0:
            return
        p0 = _lateral_fit(self.pts[idx], p0, dirs[0], self.r)
        v0 = self.add_vertex(p0)
        if len(dirs) == 1:
            self.extend_end(v0, -dirs[0])
        self.queue.extend((v0, d) for d in dirs)
        self.run_queue()

    def run_queue(self) -> None:
        while self.queue and self.steps < self.max_steps:
            v, h = self.queue.pop(0)
            probe = self.V[v] + self.r * h
            _, dw = self.nearest_vertex(probe, [v])
            if dw < _PROBE_TOL * self.r or self._spawned_before(self.V[v], h):
                continue  # this direction was traced already
            self.trace(v, h)

    def _spawned_before(self, p: np.ndarray, h: np.ndarray) -> bool:
        """Was a trace already started within r of p in a direction within 30° of h?
        (Records this one otherwise.) Near a corner the short traces from spawned trends
        can end just outside each other's probe and spawn each other again forever."""
        if self.spawns:
            P, H = np.asarray([a for a, _ in self.spawns]), np.asarray([b for _, b in self.spawns])
            if np.any((np.linalg.norm(P - p, axis=1) < self.r) & (H @ h > _CORNER_COS)):
                return True
        self.spawns.append((p.copy(), h.copy()))
        return False

    # -- one branch
    def _local_ball(self, q: np.ndarray) -> tuple[np.ndarray, float]:
        """Group at q and its radius: r, grown (≤ 3·r) where the cloud is sparser than
        0.5 × the median group size, so sparse, wide stretches keep enough points."""
        idx = self.ball(q)
        target = _LOCAL_COUNT * self.med
        if 0 < len(idx) < target:
            r = min(_GROW_MAX * self.r, self.r * target / len(idx))
            return self.ball(q, r), r
        return idx, self.r

    def _sparse_n(self, count: int) -> tuple[int, float]:
        """(N, link angle) for a group of ``count`` points: relaxed where even the grown
        group holds fewer than the target count (sparse stretches), by the shortfall f:
        N/f (≥ 3) and link·f (≤ 0.6 rad), as the projected points lie f× farther apart on
        the sphere there."""
        f = max(1.0, _LOCAL_COUNT * self.med / max(count, 1))
        return max(_SPARSE_N, round(self.n_min / f)), min(_SPARSE_LINK, self.link * f)

    def _step(self, p: np.ndarray, h: np.ndarray, turns: int = 2):
        """One trend step from p along h: (m, heading, extra trends, group, corner flag)
        or None at a cloud end. When the forward trend turns by > 30° the step is retried
        along the bisector of heading and trend (≤ ``turns`` times), so corners are
        rounded instead of overshot."""
        q = p + self.s * h
        idx, r = self._local_ball(q)
        if len(idx) < self.n_min:
            return None
        x = self.pts[idx]
        n_min, link = self._sparse_n(len(x))
        dirs, sizes, c = trend_directions(x, r, link, n_min, self.frac)
        if len(dirs) == 0:
            return None
        dots = dirs @ h
        back = int(np.argmin(dots)) if dots.min() < -_BACK_COS else -1
        cand = [j for j in range(len(dirs)) if j != back]
        if not cand:
            return None
        f = max(cand, key=lambda j: dots[j])
        if dots[f] < self.turn_cos:
            return None
        fwd = dirs[f]
        if dots[f] < _CORNER_COS and turns > 0:
            hb = h + fwd
            return self._step(p, hb / np.linalg.norm(hb), turns - 1)
        lag = (q - c) @ h  # ≈ 0 inside the cloud, ≈ r/2 past its end
        if lag > (1.0 - _PROGRESS) * self.s * (r / self.r) and \
                not self._continues(x, q, fwd, r, n_min):
            return None  # the group mean lags behind: the cloud ends ahead
        bwd = dirs[back] if back >= 0 else -h
        extras = [dirs[j] for j in cand if j != f and dirs[j] @ fwd < _EXTRA_SEP_COS
                  and dirs[j] @ bwd < _EXTRA_SEP_COS and sizes[j] >= _EXTRA_SIZE * sizes[f]]
        # centre across the trend on the points of the through trends (side branches and
        # outliers outside both cones are left out)
        rel = x - c
        dist = np.linalg.norm(rel, axis=1)
        cone = math.cos(math.radians(50.0))
        u = rel / np.maximum(dist, 1e-300)[:, None]
        keep = (dist <= _INNER * r) | (u @ fwd > cone) | (u @ bwd > cone)
        hf = h + fwd
        nh = np.linalg.norm(hf)
        hf = hf / nh if nh > 1e-9 else fwd
        m = _lateral_fit(x[keep], q, hf, r)
        corner = back >= 0 and float(fwd @ -bwd) < _CORNER_COS
        return m, fwd, extras, idx, corner

    def _continues(self, x: np.ndarray, q: np.ndarray, fwd: np.ndarray, r: float,
                   n_min: int) -> bool:
        """Veto of the end test: does the forward trend continue well beyond q?

        The group mean also lags behind q just past a junction, where the other branches
        add points behind (≈ 0.45·s instead of ≈ s at 1·r from a Y junction). A cloud end
        within the lag test's reach (less than r − s ahead of q) leaves the points of the
        band along ``fwd`` (lateral offset < 0.5·r) ahead of q with a median
        along-trend coordinate below (r − s)/2; a continuing trend has ≈ r/2. The end is
        vetoed when that median is ≥ _AHEAD·r and the band holds at least _AHEAD_COUNT ×
        as many points ahead of q as behind it (a few outliers ahead do not count).
        """
        rel = x - q
        t = rel @ fwd
        band = np.linalg.norm(rel - t[:, None] * fwd, axis=1) < 0.5 * r
        ahead = t[band & (t > 0)]
        behind = int(np.count_nonzero(band & (t <= 0)))
        if len(ahead) < max(n_min, _AHEAD_COUNT * behind):
            return False
        return float(np.median(ahead)) >= _AHEAD * r

    def trace(self, v0: int, h: np.ndarray) -> None:
        cur, p = v0, self.V[v0].copy()
        trail = [v0]
        run: list[tuple[int, list[np.ndarray]]] = []
        near_start = np.flatnonzero(
            np.linalg.norm(self.V[: self.nv] - p, axis=1) < 1.5 * self.r).tolist()
        n = 0
        ended = True
        while self.steps < self.max_steps:
            self.steps += 1
            n += 1
            out = self._step(p, h)
            if out is None:
                break
            m, fwd, extras, idx, corner = out
            exclude = trail[-self.trail_len:] + (near_start if n <= self.trail_len else [])
            w, dw = self.nearest_vertex(m, exclude)
            self.visited[idx] = True
            if dw < _MERGE * self.s:
                if w != cur:
                    self.edges.append((cur, w))
                ended = False
                break
            new = self.add_vertex(m)
            self.edges.append((cur, new))
            if corner and not extras:
                self.corners.add(new)
            if extras:
                run.append((new, extras))
            else:
                self._flush(run)
            cur, p, h = new, m, fwd
            trail.append(new)
        self._flush(run)
        if ended:
            self.extend_end(cur, h)

    def _flush(self, run: list[tuple[int, list[np.ndarray]]]) -> None:
        """A run of vertices seeing extra trends ends: spawn from its middle vertex."""
        if run:
            v, extras = run[len(run) // 2]
            self.queue.extend((v, e) for e in extras)
            run.clear()

    def extend_end(self, v: int, h: np.ndarray) -> None:
        """Extend a free end along h to the end of the cloud.

        Among the points within 1.5·r of the last vertex p and 0.5·r of the axis, with
        along-axis coordinates t = (x − p)·h, the cloud of a curve ending at T is a
        uniform density λ convolved with the noise σ, so ≈ 0.4·σ·λ points lie beyond T
        (E[max(0, ε)]·λ = σ/√(2π)·λ). T is the t with that many points beyond it; λ is
        counted on t ∈ (−r, 0], σ from the lateral offsets, and runs of t separated by
        gaps > 0.25·r (isolated outliers) are cut off first.
        """
        p = self.V[v]
        idx = self.ball(p, 1.5 * self.r)
        rel = self.pts[idx] - p
        t = rel @ h
        lat = np.linalg.norm(rel - t[:, None] * h, axis=1)
        near = lat < 0.5 * self.r
        t, lat = t[near], lat[near]
        ahead = np.sort(t[t > 0])
        if len(ahead) == 0:
            return
        behind = (t > -self.r) & (t <= 0)
        lam = behind.sum() / self.r
        gap = max(0.25 * self.r, _END_GAP / lam) if lam > 0 else 0.25 * self.r
        gaps = np.flatnonzero(np.diff(np.concatenate([[0.0], ahead])) > gap)
        if len(gaps):
            ahead = ahead[: gaps[0]]
        dof = max(self.pts.shape[1] - 1, 1)
        sig = math.sqrt(float(np.mean(lat[behind] ** 2)) / dof) if behind.any() else 0.0
        k = round(0.4 * sig * lam)
        if len(ahead) <= k:
            return
        tmax = float(ahead[len(ahead) - 1 - k])
        if tmax < 0.25 * self.s:
            return
        e = p + tmax * h
        new = self.add_vertex(e)
        self.edges.append((v, new))
        self.visited[self.ball(e)] = True


# --------------------------------------------------------------------------- graph


def _paths(nv: int, edges: list[tuple[int, int]]) -> list[list[int]]:
    """Split the vertex graph into branches: vertex paths between nodes of degree ≠ 2;
    components where every vertex has degree 2 come out as loops [v, …, v]."""
    adj: list[list[tuple[int, int]]] = [[] for _ in range(nv)]
    for k, (a, b) in enumerate(edges):
        adj[a].append((b, k))
        adj[b].append((a, k))
    deg = [len(a) for a in adj]
    used = [False] * len(edges)
    paths = []

    def walk(start: int, first: tuple[int, int]) -> list[int]:
        path, (cur, k) = [start], first
        used[k] = True
        while deg[cur] == 2 and cur != start:
            path.append(cur)
            nxt = [(x, e) for x, e in adj[cur] if not used[e]]
            if not nxt:
                break
            cur, k = nxt[0]
            used[k] = True
        path.append(cur)
        return path

    for v in range(nv):
        if deg[v] not in (0, 2):
            for nb in adj[v]:
                if not used[nb[1]]:
                    paths.append(walk(v, nb))
    for k, (a, _) in enumerate(edges):
        if not used[k]:
            nb = next(x for x in adj[a] if x[1] == k)
            paths.append(walk(a, nb))
    return paths


def _defects(V: np.ndarray, paths: list[list[int]], deg: np.ndarray, r: float,
             prune: float) -> list[tuple[float, str, list[int]]]:
    """Branches that are tracing artefacts, as (length, action, path)."""
    bad = []
    pair_len: dict[tuple[int, int], tuple[float, list[int]]] = {}
    for path in paths:
        a, b = path[0], path[-1]
        ln = length(V[path])
        key = (min(a, b), max(a, b))
        if a == b:
            if deg[a] > 2 and ln < 4 * r:  # small loop hanging on a junction
                bad.append((ln, "dup", path))
        elif key in pair_len:  # parallel branches between the same nodes
            ln0, path0 = pair_len[key]
            if max(ln, ln0) < 4 * r:
                bad.append((max(ln, ln0), "dup", path if ln >= ln0 else path0))
            if ln < ln0:
                pair_len[key] = (ln, path)
        else:
            pair_len[key] = (ln, path)
            if deg[a] >= 3 and deg[b] >= 3 and ln < r:  # one junction seen twice
                bad.append((ln, "contract", path))
            elif min(deg[a], deg[b]) == 1 and max(deg[a], deg[b]) >= 3 and ln < prune:
                bad.append((ln, "drop", path))  # noise spur
    return bad


def _clean(V: np.ndarray, edges: list[tuple[int, int]], r: float,
           prune: float) -> list[tuple[int, int]]:
    """Contract junction–junction branches shorter than r, prune end spurs shorter than
    ``prune``, drop junction loops and parallel duplicate branches shorter than 4·r; one
    change at a time, shortest first, until nothing changes. Edits ``V`` (a private
    copy) in place when contracting."""
    edges = sorted({(min(a, b), max(a, b)) for a, b in edges if a != b})
    for _ in range(len(edges) + 1):
        if not edges:
            break
        paths = _paths(len(V), edges)
        deg = np.bincount(np.asarray(edges, dtype=np.int64).reshape(-1), minlength=len(V))
        bad = _defects(V, paths, deg, r, prune)
        if not bad:
            break
        # loops and duplicates first (they make spurs look like ends), then the shortest
        _, what, path = min(bad, key=lambda x: (x[1] != "dup", x[0]))
        pe = {(min(a, b), max(a, b)) for a, b in itertools.pairwise(path)}
        edges = [e for e in edges if e not in pe]
        if what == "contract":
            keep = path[0]
            V[keep] = 0.5 * (V[path[0]] + V[path[-1]])
            remap = dict.fromkeys(path[1:], keep)
            ed = {tuple(sorted((remap.get(a, a), remap.get(b, b)))) for a, b in edges}
            edges = sorted(e for e in ed if e[0] != e[1])
    return edges


def _refine_junctions(V: np.ndarray, paths: list[list[int]], r: float) -> list[list[int]]:
    """Move each junction to the least-squares intersection of its branches' tangent
    lines (fitted to the branch vertices 0.75·r–3·r from the junction), then drop the
    branch vertices within 0.75·r of it (they are averaged across branches)."""
    ends: dict[int, list[tuple[int, int]]] = {}
    for i, path in enumerate(paths):
        ends.setdefault(path[0], []).append((i, 0))
        ends.setdefault(path[-1], []).append((i, 1))
    paths = [list(p) for p in paths]
    d = V.shape[1]
    for j, inc in ends.items():
        if len(inc) < 3:
            continue
        lines = []
        for i, side in inc:
            pts = V[paths[i] if side == 0 else paths[i][::-1]]
            arc = arc_length(pts)
            sel = pts[(arc >= 0.75 * r) & (arc <= 3.0 * r)]
            if len(sel) < 2:
                sel = pts[1:4]
            if len(sel) >= 2:
                lines.append(fit_line(sel))
        M, b = line_normal_equations([c for c, _ in lines], [t for _, t in lines], d)
        if np.linalg.cond(M) > 1e6:
            continue
        x = np.linalg.solve(M, b)
        if np.linalg.norm(x - V[j]) < r:
            V[j] = x
        for i, side in inc:
            p = paths[i] if side == 0 else paths[i][::-1]
            far = [k for k in p[1:-1] if np.linalg.norm(V[k] - V[j]) >= 0.75 * r]
            first = next((n for n, k in enumerate(p[1:-1], 1) if k in far), len(p) - 1)
            p = [p[0], *p[first:]]
            paths[i] = p if side == 0 else p[::-1]
    return paths


def _refine_corners(V: np.ndarray, paths: list[list[int]], corners: set[int],
                    r: float) -> tuple[np.ndarray, list[list[int]], set[int]]:
    """Replace each run of corner vertices (where the forward and backward trends bend by
    > 30°) by the least-squares intersection of the lines fitted to the branch vertices
    0.25·r–3·r before and after the run; averaging cuts corners, the apex does not. The
    apex is kept only if the lines differ by ≥ 20° and it lies within 1.5·r of the run."""
    extra: list[np.ndarray] = []
    out = []
    for path in paths:
        flags = [k in corners for k in path]
        if not any(flags[1:-1]):
            out.append(path)
            continue
        pts = V[path]
        arc = arc_length(pts)
        new, i = [path[0]], 1
        while i < len(path) - 1:
            if not flags[i]:
                new.append(path[i])
                i += 1
                continue
            j = i
            while j + 1 < len(path) - 1 and flags[j + 1]:
                j += 1
            if arc[j] - arc[i] > 2.5 * r:  # a long bend is a curve, not a corner
                new.extend(path[i:j + 1])
                i = j + 1
                continue
            before = pts[(arc >= arc[i] - 3 * r) & (arc <= arc[i] - 0.25 * r)]
            after = pts[(arc >= arc[j] + 0.25 * r) & (arc <= arc[j] + 3 * r)]
            apex = None
            if len(before) >= 2 and len(after) >= 2:
                (c1, d1), (c2, d2) = fit_line(before), fit_line(after)
                if abs(float(d1 @ d2)) < math.cos(math.radians(20.0)):
                    x = meet_lines([c1, c2], [d1, d2])
                    if np.linalg.norm(x - pts[(i + j) // 2]) < 1.5 * r:
                        apex = x
            if apex is None:
                new.extend(path[i:j + 1])
            else:
                extra.append(apex)
                new.append(len(V) + len(extra) - 1)
            i = j + 1
        new.append(path[-1])
        out.append(new)
    apex = set(range(len(V), len(V) + len(extra)))
    if extra:
        V = np.vstack([V, np.asarray(extra)])
    return V, out, apex


# --------------------------------------------------------------------------- refinement


@dataclass
class _Net:
    """The skeleton as pieces between nodes, for the refinement on the cloud.

    nodes : (k, d) float64 positions of free ends, junctions and corners.
    pieces : (m_i, d) float64 polylines whose first/last rows sit at their nodes; a
        cyclic piece (a loop without any node) repeats its first row at the end.
    ends : (a, b) node ids of each piece, (-1, -1) for a cyclic piece.
    corners : ids of corner nodes (degree 2, kept sharp; the pieces end there).
    """

    nodes: np.ndarray
    pieces: list[np.ndarray]
    ends: list[tuple[int, int]]
    corners: set[int]

    def degrees(self) -> np.ndarray:
        e = np.asarray([ab for ab in self.ends if ab[0] >= 0], dtype=np.int64).reshape(-1)
        return np.bincount(e, minlength=len(self.nodes))

    @classmethod
    def from_paths(cls, V: np.ndarray, paths: list[list[int]], apex: set[int]) -> _Net:
        """Split vertex paths at corner apexes (``apex``: vertex ids) into pieces."""
        deg: dict[int, int] = {}
        for p in paths:
            for v in (p[0], p[-1]):
                deg[v] = deg.get(v, 0) + 1
        ids: dict[int, int] = {}
        pieces, ends = [], []
        for path in paths:
            if len(path) < 2:
                continue
            cuts = [i for i in range(1, len(path) - 1) if path[i] in apex]
            if path[0] == path[-1] and deg[path[0]] == 2:  # a loop with no node on it
                if not cuts:
                    pieces.append(V[path])
                    ends.append((-1, -1))
                    continue
                ring = path[:-1]
                ring = ring[cuts[0]:] + ring[:cuts[0]]
                path = [*ring, ring[0]]
                cuts = [i for i in range(1, len(path) - 1) if path[i] in apex]
            bounds = [0, *cuts, len(path) - 1]
            for i0, i1 in itertools.pairwise(bounds):
                a = ids.setdefault(path[i0], len(ids))
                b = ids.setdefault(path[i1], len(ids))
                pieces.append(V[path[i0:i1 + 1]])
                ends.append((a, b))
        nodes = np.empty((len(ids), V.shape[1]))
        for v, k in ids.items():
            nodes[k] = V[v]
        return cls(nodes, pieces, ends, {ids[v] for v in apex if v in ids})

    def to_paths(self) -> tuple[np.ndarray, list[list[int]]]:
        """(V, branch vertex paths between nodes of degree ≠ 2); corners stay inside."""
        verts = [self.nodes]
        n = len(self.nodes)
        edges: list[tuple[int, int]] = []
        for P, (a, b) in zip(self.pieces, self.ends):
            inner = P[:-1] if a < 0 else P[1:-1]
            ids = list(range(n, n + len(inner)))
            verts.append(inner)
            n += len(inner)
            chain = [*ids, ids[0]] if a < 0 else [a, *ids, b]
            edges.extend(itertools.pairwise(chain))
        V = np.vstack(verts)
        # the corner nodes have degree 2: _paths walks through them
        return V, _paths(len(V), edges)


def _resample(P: np.ndarray, spacing: float) -> np.ndarray:
    """Uniform arc-length resampling at ≤ spacing, first and last rows kept."""
    if length(P) <= 0:
        return P[[0, -1]]
    return resample_polyline(P, max_spacing=spacing)


def _local_fit(x: np.ndarray, q: np.ndarray, h: np.ndarray, u: np.ndarray, quad: bool):
    """Robust local polynomial regression of cloud points on their foot parameter.

    Parameters
    ----------
    x : (m, d) float64 cloud points assigned to a piece near q.
    q : (d,) current vertex; h : (d,) unit tangent there (orients the result).
    u : (m,) foot parameter of each point (its arc on the skeleton) relative to q, in
        window half widths (the fit uses |u| < 1).
    quad : allow the quadratic term (used only when the points cover both sides of q,
        u below −0.4 and above 0.4).

    Fits x − q ≈ A + B·u (+ C·u²) by weighted least squares with tricube weights
    (1 − |u|³)³, once more without the points whose residual exceeds 3 × the median
    residual (outliers, a neighbouring part of the cloud). The conditional mean of the
    points with a given foot is the curve point, so regressing on the foot (not on the
    along-tangent coordinate, where the inner side of a bend is compressed) has no
    shrinkage of order κσ² at bends; the quadratic term removes the chord bias of order
    κw²/6.

    Returns
    -------
    (q + A, unit tangent B/‖B‖ oriented along h), or None with fewer than ``_FIT_MIN``
    weighted points or a rank-deficient design.
    """
    wt = np.clip(1.0 - np.abs(u) ** 3, 0.0, None) ** 3
    m = wt > 0
    if m.sum() < _FIT_MIN:
        return None
    quad = quad and m.sum() >= 2 * _FIT_MIN and u[m].min() < -_QCOV and u[m].max() > _QCOV
    rel = x - q
    A = np.column_stack([np.ones_like(u), u, u * u] if quad else [np.ones_like(u), u])
    coef = None
    for it in range(2):
        sw = np.sqrt(wt * m)
        coef, _, rank, _ = np.linalg.lstsq(A * sw[:, None], rel * sw[:, None], rcond=None)
        if rank < A.shape[1]:
            return None
        if it == 0:
            e = np.linalg.norm(rel - A @ coef, axis=1)
            med = float(np.median(e[m]))
            if med > 0:
                m = m & (e <= 3.0 * med)
            if m.sum() < _FIT_MIN:
                return None
    tan = coef[1]
    nt = np.linalg.norm(tan)
    tan = h if nt == 0 else tan / nt
    return q + coef[0], (tan if tan @ h >= 0 else -tan)


class _Refiner:
    """Moving least squares of the skeleton pieces on the (full) cloud, see
    :func:`trend_skeleton` Notes."""

    def __init__(self, cloud: np.ndarray, r: float, spacing: float, min_count: int,
                 max_width: float, max_angle: float) -> None:
        self.x, self.r, self.h = cloud, r, spacing
        self.k, self.wmax, self.amax = min_count, max_width, max_angle
        self.tree = cKDTree(cloud)

    # -- assignment of cloud points to pieces
    def assign(self, net: _Net) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per piece: (arc of the nearest skeleton sample, point ids), sorted by arc."""
        samples, pid, sarc = [], [], []
        for i, P in enumerate(net.pieces):
            arc = arc_length(P)
            u = np.linspace(0.0, arc[-1], max(2, math.ceil(arc[-1] / (0.25 * self.h)) + 1))
            samples.append(points_at(P, u, arc))
            pid.append(np.full(len(u), i))
            sarc.append(u)
        S, pid, sarc = np.vstack(samples), np.concatenate(pid), np.concatenate(sarc)
        dist, j = cKDTree(S).query(self.x, distance_upper_bound=1.5 * self.r, workers=-1)
        ok = np.isfinite(dist)
        ids, j = np.flatnonzero(ok), j[ok]
        out = []
        for i in range(len(net.pieces)):
            sel = pid[j] == i
            s, idx = sarc[j[sel]], ids[sel]
            order = np.argsort(s, kind="stable")
            out.append((s[order], idx[order]))
        return out

    def window(self, P: np.ndarray, arc: np.ndarray, s: np.ndarray, s0: float,
               cyclic: bool) -> float:
        """Half width w of the fit window at arc s0: r, widened (≤ max_width) until it
        holds ``min_count`` points, then narrowed while the polyline turns by more than
        max_angle between the chords [s0 − w, s0] and [s0, s0 + w] (≈ κ·w)."""
        L = arc[-1]
        w = self.r
        n = np.searchsorted(s, s0 + w) - np.searchsorted(s, s0 - w)
        if cyclic:
            n += np.searchsorted(s, s0 + w - L) + len(s) - np.searchsorted(s, s0 - w + L)
        if n < self.k:
            w = min(self.wmax, w * self.k / max(n, 1))
        for _ in range(3):
            a, o, b = points_at(P, [s0 - w, s0, s0 + w], arc, cyclic)
            h1, h2 = o - a, b - o
            n1, n2 = np.linalg.norm(h1), np.linalg.norm(h2)
            if min(n1, n2) < 0.25 * w:
                break
            turn = math.acos(float(np.clip(h1 @ h2 / (n1 * n2), -1.0, 1.0)))
            if turn <= self.amax or w <= 0.5 * self.r:
                break
            w = max(0.5 * self.r, w * self.amax / turn)
        return w

    def points(self, s: np.ndarray, idx: np.ndarray, lo: float, hi: float, length: float,
               cyclic: bool, cap: int = 3000) -> tuple[np.ndarray, np.ndarray]:
        """Cloud points of a piece whose arc lies in [lo, hi] (wrapped when cyclic) and
        their arcs (shifted by ∓length where wrapped, so they lie in [lo, hi])."""
        i0, i1 = np.searchsorted(s, lo), np.searchsorted(s, hi, side="right")
        parts, arcs = [idx[i0:i1]], [s[i0:i1]]
        if cyclic:
            if lo < 0:
                k = np.searchsorted(s, lo + length)
                parts.append(idx[k:])
                arcs.append(s[k:] - length)
            if hi > length:
                k = np.searchsorted(s, hi - length, side="right")
                parts.append(idx[:k])
                arcs.append(s[:k] + length)
        sel, arc = np.concatenate(parts), np.concatenate(arcs)
        if len(sel) > cap:  # deterministic thinning keeps dense scans fast
            keep = np.linspace(0, len(sel) - 1, cap).astype(np.int64)
            sel, arc = sel[keep], arc[keep]
        return self.x[sel], arc

    # -- one pass
    def fit_piece(self, P: np.ndarray, s: np.ndarray, idx: np.ndarray,
                  cyclic: bool) -> tuple[np.ndarray, np.ndarray]:
        """Moved vertices of one piece and their window half widths (a vertex without
        enough points, or whose fit would move it by more than r, stays)."""
        arc = arc_length(P)
        L = arc[-1]
        out, ws = P.copy(), np.zeros(len(P))
        for j, s0 in enumerate(arc):
            w = ws[j] = self.window(P, arc, s, s0, cyclic)
            a, b = points_at(P, [s0 - 0.5 * w, s0 + 0.5 * w], arc, cyclic)
            h = b - a
            if np.linalg.norm(h) == 0:
                continue
            h /= np.linalg.norm(h)
            x, xa = self.points(s, idx, s0 - w, s0 + w, L, cyclic)
            fit = _local_fit(x, P[j], h, (xa - s0) / w, True)
            if fit is not None and np.linalg.norm(fit[0] - P[j]) <= self.r:
                out[j] = fit[0]  # a jump > r is a fit on stray points: keep the vertex
        return out, ws

    def end_line(self, P: np.ndarray, s: np.ndarray, idx: np.ndarray, side: int, w: float,
                 skip: float):
        """Line (point, outward unit direction) fitted to a piece's points with arc
        distance in [skip, skip + 1.5·w] from its end ``side`` (0 first, 1 last row)."""
        arc = arc_length(P)
        L = arc[-1]
        span = min(skip + (min(1.5 * w, _END_SPAN * self.r) if skip > 0 else 1.5 * w), L)
        if side == 0:
            x, xa = self.points(s, idx, skip, span, L, False)
            q, far = P[0], points_at(P, span, arc)[0]
        else:
            x, xa = self.points(s, idx, L - span, L - skip, L, False)
            xa = L - xa
            q, far = P[-1], points_at(P, L - span, arc)[0]
        h = q - far
        if np.linalg.norm(h) == 0 or len(x) < _FIT_MIN:
            return None
        h /= np.linalg.norm(h)
        wspan = max(span, 1e-12) * 1.5
        fit = _local_fit(x, q, h, xa / wspan, False)
        if fit is None:
            return None
        c, u = fit
        return c, (u if u @ h > 0 else -u)

    def extend(self, c: np.ndarray, u: np.ndarray, x: np.ndarray, w: float) -> np.ndarray:
        """Free end on the line (c, u): the robust last point of the cloud along u.

        With t = (x − c)·u of the piece's points near the end within 0.5·r of the line,
        runs separated by a gap > clip(6/λ, 0.25·r, 0.5·r) (λ: points per unit length on
        t ∈ (−w, 0]) are cut off (isolated outliers); the end is the second largest t
        plus 1/λ (the expected spacing of the last points of a uniform sampling), moved
        by at most r per pass (later passes continue along the refitted end line)."""
        rel = x - c
        t = rel @ u
        lat = np.linalg.norm(rel - t[:, None] * u, axis=1)
        t = np.sort(t[(lat < 0.5 * self.r) & (t > -w)])
        if len(t) < _FIT_MIN:
            return c
        lam = max(int(np.sum(t <= 0)), 1) / w  # density behind the end, not the tail
        tol = min(max(0.25 * self.r, 6.0 / lam), 0.5 * self.r)
        gaps = np.flatnonzero((np.diff(t) > tol) & (t[1:] > -0.5 * w))
        if len(gaps):
            t = t[: gaps[0] + 1]
        if len(t) < 2:
            return c
        return c + float(np.clip(t[-2] + 1.0 / lam, -self.r, self.r)) * u

    def run(self, net: _Net) -> tuple[_Net, dict]:
        """One pass: resample, assign, fit every piece, then move the nodes (free ends
        to the cloud end, junctions and corners to the intersection of the incident end
        lines). Returns the new net and its free ends {node: (position, outward unit
        direction, piece, side)}."""
        pieces = [_resample(P, self.h) for P in net.pieces]
        net = _Net(net.nodes.copy(), pieces, list(net.ends), set(net.corners))
        asg = self.assign(net)
        new, widths = [], []
        for P, (s, idx), (a, _) in zip(pieces, asg, net.ends):
            Q, ws = self.fit_piece(P, s, idx, a < 0)
            new.append(Q)
            widths.append(ws)
        deg = net.degrees()
        lines: dict[int, list[tuple[np.ndarray, np.ndarray, int, int]]] = {}
        for i, (a, b) in enumerate(net.ends):
            if a < 0:
                continue
            for side, nd in ((0, a), (1, b)):
                w = widths[i][0 if side == 0 else -1]
                skip = 0.0 if deg[nd] == 1 else 0.5 * self.r
                ln = self.end_line(new[i], *asg[i], side, w, skip)
                if ln is not None:
                    lines.setdefault(nd, []).append((*ln, i, side))
        nodes = net.nodes.copy()
        free: dict[int, tuple[np.ndarray, np.ndarray, int, int]] = {}
        for nd, inc in lines.items():
            if deg[nd] == 1:
                c, u, i, side = inc[0]
                s, idx = asg[i]
                L = arc_length(new[i])[-1]
                w = widths[i][0 if side == 0 else -1]
                x = (self.points(s, idx, 0.0, 2 * w, L, False) if side == 0 else
                     self.points(s, idx, L - 2 * w, L, L, False))[0]
                nodes[nd] = self.extend(c, u, x, w)
                free[nd] = (nodes[nd], u, i, side)
            else:
                nodes[nd] = _meet([ln[0] for ln in inc], [ln[1] for ln in inc], nodes[nd],
                                  self.r)
        for i, (a, b) in enumerate(net.ends):
            if a < 0:
                new[i][-1] = new[i][0]
                continue
            Q = new[i]
            Q[0], Q[-1] = nodes[a], nodes[b]
            new[i] = _trim_ends(Q, 2.0 * self.r)
        return _Net(nodes, new, list(net.ends), set(net.corners)), free


def _refine(cloud: np.ndarray, V: np.ndarray, paths: list[list[int]], apex: set[int],
            r: float, iterations: int) -> tuple[np.ndarray, list[list[int]]]:
    """Refine the traced skeleton on the cloud: ``iterations`` passes of
    :class:`_Refiner`, joining facing free ends after the first."""
    net = _Net.from_paths(V, paths, apex)
    ref = _Refiner(cloud, r, _SPACING * r, _FIT_COUNT, _FIT_WIDTH * r, _FIT_ANGLE)
    for it in range(iterations):
        net, free = ref.run(net)
        if it == 0 and len(free) >= 2:
            verts = np.vstack(net.pieces)
            med = float(np.median(ref.tree.query_ball_point(verts, 0.5 * r, return_length=True)))
            net = _join_ends(net, free, ref.tree, r, max(3.0, 0.05 * med))
    return net.to_paths()


def _meet(points: list[np.ndarray], dirs: list[np.ndarray], fallback: np.ndarray,
          r: float) -> np.ndarray:
    """Least-squares intersection of lines (p_i, u_i): argmin Σ‖(I − u_i u_iᵀ)(x − p_i)‖².
    Nearly parallel lines (< 20° apart) or an intersection farther than r from
    ``fallback`` give the mean of the p_i instead."""
    x = meet_lines(points, dirs, min_angle=20.0)
    mean = np.mean(points, axis=0)
    return x if x is not None and np.linalg.norm(x - fallback) <= r else mean


def _trim_ends(Q: np.ndarray, reach: float) -> np.ndarray:
    """Drop inner vertices within ``reach`` (arc) of an end that lie beyond the end
    along the end direction (a moved end node would fold the polyline back)."""
    if len(Q) < 4:
        return Q
    keep = np.ones(len(Q), dtype=bool)
    for side in (0, 1):
        Qs = Q if side == 0 else Q[::-1]
        arc = arc_length(Qs)
        u = Qs[0] - points_at(Qs, min(reach, arc[-1]), arc)[0]
        if np.linalg.norm(u) == 0:
            continue
        bad = (arc <= reach) & ((Qs - Qs[0]) @ u > 0)
        bad[0] = False
        keep &= ~(bad if side == 0 else bad[::-1])
    return Q[keep]


def _join_ends(net: _Net, free: dict, tree: cKDTree, r: float, need: float) -> _Net:
    """Join facing free ends: a corner the tracer stopped at leaves two ends that face.

    Two free ends with end lines (c_i, u_i) (u pointing out of the piece) within 2·r
    are joined when the lines meet near both ends (t_i = (X − c_i)·u_i in [−r, 2·r]:
    an end that reached the corner overshoots it by about the noise width; X within
    0.5·r of both lines): X becomes a corner node. Ends facing each other along one
    line (u_i·u_j < −cos 20°, gap ahead) merge the pieces into one (a cyclic piece when
    both ends belong to it). The joining segments must be backed by the cloud: ≥
    ``need`` points within 0.5·r every 0.25·r. Closest pairs first.
    """
    cand = []
    keys = sorted(free)
    for i, j in itertools.combinations(keys, 2):
        (ci, ui, pi, _), (cj, uj, pj, _) = free[i], free[j]
        gap = float(np.linalg.norm(cj - ci))
        if gap > 2 * r:
            continue
        if ui @ uj < -math.cos(math.radians(20.0)):
            if (cj - ci) @ ui < -0.25 * r:
                continue
            if pi == pj and arc_length(net.pieces[pi])[-1] < _MIN_LOOP * r:
                continue  # a stub's two ends face each other too: no loop
            X = None
            via = [ci, cj]
        else:
            X = meet_lines([ci, cj], [ui, uj])
            ok = True
            for c, u in ((ci, ui), (cj, uj)):
                t = float((X - c) @ u)
                ok &= -r <= t <= 2 * r
                ok &= float(np.linalg.norm(X - c - t * u)) <= 0.5 * r
            if not ok:
                continue
            via = [ci, X, cj]
        probes = []
        for a, b in itertools.pairwise(via):
            k = max(2, math.ceil(np.linalg.norm(b - a) / (0.25 * r)) + 1)
            probes.append(a + np.linspace(0.0, 1.0, k)[:, None] * (b - a))
        cnt = tree.query_ball_point(np.vstack(probes), 0.5 * r, return_length=True)
        if np.min(cnt) >= need:
            cand.append((gap, i, j, X))
    done: set[int] = set()
    nodes = [*net.nodes]
    pieces, ends, corners = list(net.pieces), list(net.ends), set(net.corners)
    drop: set[int] = set()
    for _, i, j, X in sorted(cand, key=lambda c: c[0]):
        if i in done or j in done:
            continue
        done |= {i, j}
        pi, si, pj, sj = free[i][2], free[i][3], free[j][2], free[j][3]
        if X is not None:  # corner node at the intersection of the end lines
            k = len(nodes)
            nodes.append(X)
            corners.add(k)
            for p, sd in ((pi, si), (pj, sj)):
                P, (a, b) = pieces[p], ends[p]
                pieces[p] = np.vstack([X, P]) if sd == 0 else np.vstack([P, X])
                ends[p] = (k, b) if sd == 0 else (a, k)
            continue
        if pi == pj:  # both ends of one piece: it closes into a loop
            P = pieces[pi]
            pieces[pi] = np.vstack([P, P[:1]])
            ends[pi] = (-1, -1)
            continue
        A = pieces[pi] if si == 1 else pieces[pi][::-1]
        B = pieces[pj] if sj == 0 else pieces[pj][::-1]
        ea = ends[pi][0] if si == 1 else ends[pi][1]
        eb = ends[pj][1] if sj == 0 else ends[pj][0]
        pieces[pi], ends[pi] = np.vstack([A, B]), (ea, eb)
        drop.add(pj)
        for f, (c, u, p, _sd) in list(free.items()):  # the merged piece's other free ends
            if p in (pi, pj):  # A may be reversed: its free end is now the first vertex
                free[f] = (c, u, pi, 0 if f == ea else 1)
    keep = [k for k in range(len(pieces)) if k not in drop]
    return _Net(np.asarray(nodes), [pieces[k] for k in keep], [ends[k] for k in keep],
                corners)


def _corner(ca: np.ndarray, ua: np.ndarray, cb: np.ndarray, ub: np.ndarray, gap: float,
            r: float) -> np.ndarray | None:
    """Where the end lines ca + t·ua and cb + s·ub meet, when both ends run into it: the
    corner X (midpoint of the lines' closest points) for t, s > 0, t + s ≤ ``gap``, the
    lines within 0.25·r of each other there and turning by ≥ 30° (else None)."""
    M = np.array([[ua @ ua, -(ua @ ub)], [ua @ ub, -(ub @ ub)]])
    rhs = np.array([(cb - ca) @ ua, (cb - ca) @ ub])
    if abs(np.linalg.det(M)) < 1e-9 or -(ua @ ub) > _CORNER_COS:
        return None
    t, s_ = np.linalg.solve(M, rhs)
    pa, pb = ca + t * ua, cb + s_ * ub
    if t <= 0 or s_ <= 0 or t + s_ > gap or np.linalg.norm(pa - pb) > 0.25 * r:
        return None
    return 0.5 * (pa + pb)


def _bridge_gaps(V: np.ndarray, paths: list[list[int]], r: float, gap: float
                 ) -> tuple[np.ndarray, list[list[int]], list[float]]:
    """Join facing free ends across gaps of the cloud (occlusions) up to ``gap`` long.

    Each free end (a path end of degree 1) first gives up its last _BRIDGE_TRIM·r (end
    nodes next to a gap hook off the data, their end line pulled by the gap's ragged
    edge); its outward direction u is the end line (:func:`end_line`) of the 2·r before
    that. Free ends i, j
    at distance g = ‖c_j − c_i‖ ≤ ``gap`` are joined when each points at the other within
    45° (u_i·d ≥ cos 45°, −u_j·d ≥ cos 45°, d = (c_j − c_i)/g), closest
    pairs first, each end once; both ends of one branch only when it is at least
    _MIN_LOOP·r long (it closes into a loop). The bridge is the cubic Hermite curve
    with end tangents g·u_i and −g·u_j (so it continues both branches' directions),
    sampled every _SPACING·r. Ends whose end lines meet ahead of both, turning by ≥ 30°
    and by more than twice what the ends' own curvature κ (the turn between their end
    lines over [0, ℓ] and [ℓ, 2ℓ] per unit length, ℓ = max(2r, g/2)) gives over the
    gap, θ > 2·κ̄·g —
    a gap at a corner, floor and wall of a section — are joined instead by two
    straight legs through that corner (:func:`_corner`), so it stays sharp; an arc
    turns as its ends curve, so it gets the smooth bridge. Returns the
    new vertices, the branches re-split at their nodes, and the bridge lengths (they
    are inferred, not measured).
    """
    deg: dict[int, int] = {}
    for p in paths:
        for v in (p[0], p[-1]):
            deg[v] = deg.get(v, 0) + 1
    ends = []  # (end vertex, path index, trimmed end vertex, outward direction)
    for k, p in enumerate(paths):
        if p[0] == p[-1]:
            continue
        for path in (p, p[::-1]):
            if deg[path[-1]] == 1:
                back = arc_length(V[path[::-1]])
                cut = int(np.searchsorted(back, min(_BRIDGE_TRIM * r, 0.25 * back[-1])))
                tail = V[path[len(path) - 1 - cut::-1]]
                line = end_line(tail, 0.0, 2.0 * r)
                if line is not None:
                    ends.append((path[-1], k, path[-1 - cut], line[1], tail))
    cos45 = math.cos(math.radians(45.0))
    cand = []
    def curvature(tail: np.ndarray, span: float) -> float:
        """Turn per unit length between the end lines over [0, span] and [span, 2 span]
        (at the gap's own scale: short windows see only noise)."""
        near, far = end_line(tail, 0.0, span), end_line(tail, span, 2.0 * span)
        if near is None or far is None:
            return math.inf
        return math.acos(float(np.clip(near[1] @ far[1], -1.0, 1.0))) / span

    for (a, ka, ta, ua, pa), (b, kb, tb, ub, pb) in itertools.combinations(ends, 2):
        dv = V[tb] - V[ta]
        g = float(np.linalg.norm(dv))
        if not 0 < g <= gap or (ka == kb and length(V[paths[ka]]) < _MIN_LOOP * r):
            continue
        # a corner (floor and wall): the end lines meet ahead of both and turn far more
        # than the ends' own curvature would over the gap; otherwise an arc continues
        # and ends that face each other get a smooth bridge
        turn = math.acos(float(np.clip(-(ua @ ub), -1.0, 1.0)))
        span = max(2.0 * r, 0.5 * g)
        X = _corner(V[ta], ua, V[tb], ub, gap, r) \
            if turn > (curvature(pa, span) + curvature(pb, span)) * g else None
        if X is not None or (ua @ dv >= cos45 * g and -(ub @ dv) >= cos45 * g):
            cand.append((g, a, b, ta, tb, ua, ub, X))
    edges = {tuple(sorted(e)) for p in paths for e in itertools.pairwise(p)}
    verts, used, lengths = [V], set(), []
    n = len(V)
    for g, a, b, ta, tb, ua, ub, X in sorted(cand, key=lambda c: c[0]):
        if a in used or b in used:
            continue
        used |= {a, b}
        for end, trim in ((a, ta), (b, tb)):  # drop the end's last stretch (hooks)
            p = next(q for q in paths if end in (q[0], q[-1]))
            q = p if p[-1] == end else p[::-1]
            for e in itertools.pairwise(q[q.index(trim):]):
                edges.discard(tuple(sorted(e)))
        if X is None:
            m = max(2, math.ceil(g / (_SPACING * r)))
            t = np.linspace(0.0, 1.0, m + 1)[1:-1, None]
            h = ((2 * t**3 - 3 * t**2 + 1) * V[ta] + (t**3 - 2 * t**2 + t) * g * ua
                 + (-2 * t**3 + 3 * t**2) * V[tb] + (t**3 - t**2) * g * -ub)
        else:  # two straight legs meeting at the corner X (kept sharp)
            legs = []
            for p0, p1, last in ((V[ta], X, True), (X, V[tb], False)):
                m = max(1, math.ceil(np.linalg.norm(p1 - p0) / (_SPACING * r)))
                t = np.linspace(0.0, 1.0, m + 1)[1:, None] if last else \
                    np.linspace(0.0, 1.0, m + 1)[1:-1, None]
                legs.append(p0 + t * (p1 - p0))
            h = np.vstack(legs)
        ids = list(range(n, n + len(h)))
        n += len(h)
        verts.append(h)
        edges.update(tuple(sorted(e)) for e in itertools.pairwise([ta, *ids, tb]))
        lengths.append(length(np.vstack([V[ta], h, V[tb]])))
    if not lengths:
        return V, paths, []
    V2 = np.vstack(verts)
    return V2, _paths(len(V2), sorted(edges)), lengths


# --------------------------------------------------------------------------- public


def trend_skeleton(
    xyz: np.ndarray,
    *,
    radius: float | None = None,
    radius_factor: float = 10.0,
    thickness_factor: float = 5.0,
    step_factor: float = 0.4,
    min_cluster: int = 5,
    min_cluster_fraction: float = 0.05,
    link_factor: float = 3.0,
    max_turn: float = 120.0,
    prune_factor: float = 1.5,
    max_points: int = 5000,
    max_steps: int = 100_000,
    refine_iterations: int = 3,
    refine_points: int = 200_000,
    bridge: float = 0.0,
    seed: int = 0,
) -> TrendResult:
    """Trace the curve skeleton of an unordered 2D/3D cloud with the Trend method.

    Paper §3.1.3. For a trace position p the local group G = {x : ‖x − p‖ ≤ r} is
    projected centrally onto the unit sphere around its mean c (uᵢ = (xᵢ − c)/‖xᵢ − c‖);
    clusters of ≥ N projected points (single linkage on angle of the dense core points,
    threshold ``link_factor``·resolution/r, see :func:`sphere_clusters`) are the trend
    directions. The tracer steps
    s = ``step_factor``·r along the trend most aligned with its heading and re-centres on
    the group (one averaging iteration per group, Figure 7), records where ≥ 3 trends
    are seen (junctions) and spawns tracers along the extra trends, merges into an
    existing trace when it reaches one (junction, or loop closure for closed
    distributions) and stops where no forward trend is left (a cloud end), extending to
    the extreme point of the cloud.

    Parameters
    ----------
    xyz : (n, d) float64, d ∈ {2, 3}: the unordered cloud, input units (usually m).
    radius : neighbourhood radius r in input units; default ``radius_factor`` ×
        resolution. Practical range: 3–10 × the noise σ and well below the curve's
        radius of curvature and branch lengths.
    radius_factor : r / resolution when ``radius`` is None (default 10; 6–15 works); with
        ``thickness_factor`` > 0 this is the starting (and least) auto radius.
    thickness_factor : auto radius: grow r from ``radius_factor``·resolution until it is
        at least thickness_factor × the cloud's thickness across the curve (the noise σ),
        so the local group is elongated along the curve; 0 disables (r is then
        radius_factor·resolution exactly).
    step_factor : trace step s / r, (0, 1]; 0.4 keeps the chord error ≈ (0.4·r)²κ/8 small.
    min_cluster : N, the least projected points of a trend (paper's N).
    min_cluster_fraction : a trend also needs this fraction of the group's projected
        points, so N grows with density (outlier clumps stay below it).
    link_factor : angular linking threshold = link_factor × resolution / r radians,
        clipped to [0.2, 0.6] rad (the spacing of projected points at distance ≈ r).
    max_turn : largest heading change per step in degrees; sharper turns end a branch.
    prune_factor : end spurs shorter than prune_factor·r hanging on a junction are noise
        and removed.
    max_points : the trace runs on a random subsample of at most this many points
        (fixed ``seed``); the resolution and r are measured on that subsample, so r does
        not shrink as scans get denser.
    max_steps : safety bound on trace steps.
    refine_iterations : passes of the refinement on the cloud (see Notes); 0 returns
        the raw trace (vertices every s, the pre-refinement behaviour).
    refine_points : the refinement runs on at most this many points of the *input*
        cloud (all of them up to this size; a random subsample, fixed ``seed``, beyond).
    bridge : join facing free ends across gaps up to this long (cloud units; 0 = off,
        the paper's behaviour): occlusions in a scan cut an arch or a rib into pieces
        that the modeller wants as one curve. The bridges are cubic Hermite curves that
        continue both ends' directions (:func:`_bridge_gaps`); their lengths are listed
        in ``info["bridges"]`` because they are inferred, not measured.
    seed : random seed of the subsamples.

    Returns
    -------
    TrendResult : nodes (k, d), branches (tuple of (m_i, d)), edges (b, 2) int64, plus
        resolution, radius and step used (input units).

    Raises
    ------
    ValueError
        Fewer than 10 points, non-finite coordinates, a zero-extent cloud, or a radius
        that finds (almost) no neighbours.

    Notes
    -----
    Choices the paper leaves open, made here:

    * Resolution = mean nearest-neighbour distance of the working subsample. The
      resolution measures sampling, not noise: a radius of a few resolutions can be
      smaller than the noise band, where no trend is visible. The auto radius therefore
      starts at radius_factor·resolution and grows to thickness_factor × the measured
      thickness (see ``thickness_factor``).
    * Points within 0.35·r of the projection centre are not projected (their direction
      is noise across the curve).
    * Trace position: the step target q = p + s·h is centred across the trend by the
      intercept of a least-squares fit of the lateral offsets against the along-trend
      coordinate (linear, plus quadratic when the group spans both sides). For a
      straight trend this is the group mean; it avoids the shrinkage of plain averaging
      on curved trends. Only points in the forward/backward cones (50°) and the inner
      core are used, which keeps side branches and outliers out of the average.
    * Ends: a group centred at a free end is symmetric about its own mean, so its
      projection shows two clusters like an interior group; the end is recognised by
      the group mean lagging behind the step target (progress < 0.5·s along the
      heading), then the branch is extended to the end of the cloud (see
      ``_Tracer.extend_end``). Just past a junction the other branches pull the mean
      back as well; the end is therefore vetoed when the points in the band along the
      forward trend ahead of the step target reach a median ≥ 0.35·r and number ≥ 0.3 ×
      those behind (``_Tracer._continues``), else a branch leaving the junction stopped
      after one step and was re-traced from its far end as a parallel spur.
    * Variable density: a group with fewer than 0.5 × the median neighbour count grows
      its radius (≤ 3·r) so sparse, wider stretches keep enough points; seeds need only
      0.05 × the median count.
    * Backward trend: the cluster within 60° of −heading. Forward: the remaining
      cluster best aligned with the heading (within ``max_turn``). Extra trends (≥ 45°
      from both, ≥ 0.3 × the forward trend's size) mark a junction; the middle vertex
      of a run of such vertices becomes the junction and spawns the new branches.
      Clusters less than 45° apart are merged first (a trend split by a gap).
    * The link angle is clipped to [0.2, 0.6] rad. Only core points chain: points with
      ≥ 0.25 × the largest number of projected neighbours within the link angle (the
      rest join their nearest core point's cluster). Plain single linkage (the paper's
      nearest-neighbour grouping taken literally) chains the three trends of a Y
      through the sparse noise seen sideways near the junction (σ ≈ r/5), which lost a
      branch on about one seed in four, and merges even the two trends of a curve
      point on dense clouds.
    * Merging: a tracer whose next vertex is within 0.75·s of an existing vertex (other
      than its last ≈ 2·r of trail) connects to it and stops; this closes loops and
      creates junctions where branches meet.
    * Seeds: unvisited points with at least max(N, 0.2 × median) neighbours, farthest
      from the centroid first (so open curves start at an end).
    * Clean-up: junction–junction branches shorter than r are contracted, spurs shorter
      than prune_factor·r and junction loops shorter than 4·r dropped; junctions are
      moved to the least-squares intersection of their branches' tangent lines.
    * Corners: where the forward and backward trends bend by > 30° the run of such
      vertices is replaced by the intersection of the straight pieces on either side
      (see ``_refine_corners``), so angular junctions keep their apex.
    * Refinement (the paper says the trend line "is not a final approximating curve"
      and is refined by another method; it is done here so the skeleton itself is
      accurate). The skeleton is cut into pieces at ends, junctions and corners. Each
      pass resamples every piece at 0.25·r, assigns each cloud point within 1.5·r to
      its nearest piece and foot arc, and moves every vertex to the intercept of a
      robust tricube-weighted quadratic regression of the points on their foot arc
      (``_local_fit``; on the foot, not on the along-tangent coordinate, which would
      shrink bends by ≈ κσ²). The window half width starts at r, widens to hold 300
      points (≤ 3·r: sparse, wide stretches) and narrows until the polyline turns
      ≤ 0.7 rad per half window (bends). Free ends move to the robust last cloud point
      along the end line (≤ r per pass, gaps of outliers cut); junctions and corners
      to the least-squares intersection of the incident end lines (fitted on 0.5·r–2·r
      of each piece, the first 0.5·r being shared by the branches). After the first
      pass, free ends whose end lines meet within 2·r are joined at a new corner (a
      corner the tracer stopped at), collinear facing ends are merged. 3 passes.
    * Branches meeting at < 45° or corners sharper than ``max_turn`` are not resolved.
    """
    pts = full = as_coords(xyz, "trend", _MIN_POINTS, spread=True)
    if radius is not None and not radius > 0:
        raise ValueError(f"trend: radius must be > 0 (got {radius})")
    if not 0 < step_factor <= 1:
        raise ValueError(f"trend: step_factor must be in (0, 1] (got {step_factor})")
    rng = np.random.default_rng(seed)
    if len(pts) > max_points:
        pts = pts[np.sort(rng.choice(len(pts), max_points, replace=False))]
    tree = cKDTree(pts)
    res = resolution(pts, sample=20_000, seed=seed, tree=tree)
    if res <= 0:
        raise ValueError("trend: all points are duplicates; the cloud has no resolution")
    if radius is not None:
        r = float(radius)
    elif thickness_factor > 0:
        r = _auto_radius(pts, tree, radius_factor * res, thickness_factor, rng)
    else:
        r = radius_factor * res
    counts = np.asarray(tree.query_ball_point(pts, r, return_length=True, workers=-1))
    med = float(np.median(counts))
    need = max(min_cluster, 3)
    if med < 2 * need:
        raise ValueError(
            f"trend: radius {r:.4g} finds a median of {med:.0f} neighbours per point "
            f"(resolution {res:.4g}); at least {2 * need} are needed: increase radius "
            "or radius_factor"
        )
    extent = float(np.ptp(pts, axis=0).max())
    if r >= extent:
        raise ValueError(
            f"trend: radius {r:.4g} is not smaller than the cloud extent {extent:.4g}; "
            "decrease radius or radius_factor"
        )
    link = float(np.clip(link_factor * res / r, 0.2, 0.6))
    s = step_factor * r
    # each working point accounts for at most ~ one resolution of curve length, so a
    # trace longer than 4·n·res/s steps is circling (e.g. a second lap around a loop
    # that misses the merge tolerance); bound it instead of running to max_steps
    max_steps = min(max_steps, int(4 * len(pts) * res / s) + 100)
    tr = _Tracer(pts, tree, r, s, link, min_cluster, min_cluster_fraction, max_turn, res,
                 max_steps, med)
    eligible = counts >= max(min_cluster, _SEED_COUNT * med)
    far = np.linalg.norm(pts - pts.mean(axis=0), axis=1)
    while tr.steps < max_steps:
        cand = np.flatnonzero(eligible & ~tr.visited)
        if len(cand) == 0:
            break
        tr.seed(int(cand[np.argmax(far[cand])]))
    V = tr.V[: tr.nv].copy()
    edges = _clean(V, tr.edges, r, prune_factor * r)
    paths = _refine_junctions(V, _paths(len(V), edges), r)
    V, paths, apex = _refine_corners(V, paths, tr.corners, r)
    if refine_iterations > 0 and paths:
        cloud = full if len(full) <= refine_points else \
            full[np.sort(rng.choice(len(full), refine_points, replace=False))]
        V, paths = _refine(cloud, V, paths, apex, r, refine_iterations)
    bridges: list[float] = []
    if bridge > 0 and paths:
        V, paths, bridges = _bridge_gaps(V, paths, r, float(bridge))
    out = _result(V, paths, res, r, s, len(pts), tr.steps)
    out.info["bridges"] = bridges
    return out


def _result(V: np.ndarray, paths: list[list[int]], res: float, r: float, s: float,
            n_used: int, steps: int) -> TrendResult:
    d = V.shape[1]
    paths = [p for p in paths if len(p) >= 2]
    node_ids = sorted({p[0] for p in paths} | {p[-1] for p in paths})
    index = {v: i for i, v in enumerate(node_ids)}
    nodes = V[node_ids] if node_ids else np.empty((0, d))
    edges = np.array([[index[p[0]], index[p[-1]]] for p in paths], dtype=np.int64).reshape(-1, 2)
    branches = tuple(V[p] for p in paths)
    return TrendResult(nodes, branches, edges, res, r, s, n_used, {"steps": steps})
