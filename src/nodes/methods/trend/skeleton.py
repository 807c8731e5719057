"""The entry point of the Trend method: :func:`trend_skeleton` (sizing, tracing, clean-up,
refinement and bridging in order) and its result, :class:`TrendResult`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from curveflow.graph.errors import InputError
from curveflow.nodes.geometry import as_coords, resolution
from curveflow.nodes.geometry.neighbourhood import query_workers
from curveflow.nodes.methods.trend.background import off_background
from curveflow.nodes.methods.trend.bridges import bridge_gaps
from curveflow.nodes.methods.trend.junctions import refine_corners, refine_junctions
from curveflow.nodes.methods.trend.network import branch_paths, clean
from curveflow.nodes.methods.trend.ordered import ordered_branch
from curveflow.nodes.methods.trend.prepared import prepared
from curveflow.nodes.methods.trend.refinement import refine
from curveflow.nodes.methods.trend.tolerances import _MIN_POINTS, _SEED_COUNT
from curveflow.nodes.methods.trend.tracer import Tracer

__all__ = ["TrendResult", "ball_covariances", "ball_rows", "moment_features", "trend_skeleton"]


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
    info : run figures: ``steps`` (trace steps), ``bridges`` (length of each bridge).
    inferred : per branch, (m_i,) bool: True where a vertex was placed by a bridge
        across a gap (``bridge`` > 0), not measured; all False otherwise.
    """

    nodes: np.ndarray
    branches: tuple[np.ndarray, ...]
    edges: np.ndarray
    resolution: float
    radius: float
    step: float
    n_used: int
    info: dict = field(default_factory=dict)
    inferred: tuple[np.ndarray, ...] = ()

    @property
    def degrees(self) -> np.ndarray:
        return np.bincount(self.edges.reshape(-1), minlength=len(self.nodes))

    @property
    def junctions(self) -> np.ndarray:
        return self.nodes[self.degrees >= 3]

    @property
    def inferred_segments(self) -> tuple[np.ndarray, ...]:
        """Per branch, (m_i − 1,) bool: segment j (vertex j → j + 1) touches a vertex a
        bridge placed, so it is inferred, not measured (the convention of
        ``Skeleton.inferred``); () when nothing was bridged."""
        if not any(f.any() for f in self.inferred):
            return ()
        return tuple(f[1:] | f[:-1] for f in self.inferred)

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


def ball_rows(probe_tree: cKDTree, tree: cKDTree, r: float) -> tuple[np.ndarray, np.ndarray]:
    """The balls of radius r around the points of ``probe_tree`` in ``tree``, as flat
    arrays: (k,) int64 ball sizes and (Σ sizes,) int64 point indices, ball after ball,
    each ball's indices ascending — ``tree.query_ball_point(probes, r)``'s sorted lists
    joined, without building them as Python lists (from the pairs ‖p − x‖ ≤ r that
    ``sparse_distance_matrix`` finds in C, ordered by (probe, point))."""
    pairs = probe_tree.sparse_distance_matrix(tree, r, output_type="ndarray")
    i = pairs["i"]
    key = i * tree.n
    key += pairs["j"]
    key.sort()  # by (probe, point)
    key %= tree.n
    return np.bincount(i, minlength=probe_tree.n), key


def moment_features(x: np.ndarray) -> np.ndarray:
    """(n, d + d(d + 1)/2) the coordinates of x (n, d) and their products x_a·x_b, a ≥ b
    (``np.tril_indices`` order): the rows whose sums give a ball's first and second
    moments (:func:`ball_covariances`)."""
    a, b = np.tril_indices(x.shape[1])
    return np.concatenate([x, x[:, a] * x[:, b]], axis=1)


def ball_covariances(f: np.ndarray, lens: np.ndarray, d: int) -> np.ndarray:
    """(k, d, d) covariances Σx·xᵀ/n − x̄·x̄ᵀ of k balls of d-dimensional points from the
    :func:`moment_features` of their rows stacked in f (M, ·), ball j the next
    ``lens[j]`` (> 0) rows, each sum added in row order."""
    a, b = np.tril_indices(d)
    starts = np.concatenate([[0], np.cumsum(lens)[:-1]])
    m = np.add.reduceat(f, starts, axis=0) / lens[:, None]  # Σx/n and Σx_a·x_b/n
    mean = m[:, :d]
    s2 = np.empty((len(m), d, d))
    s2[:, a, b] = s2[:, b, a] = m[:, d:]
    return s2 - mean[:, :, None] * mean[:, None, :]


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
    probe_tree = cKDTree(probe)
    r = r0
    for _ in range(iters):
        lens, idx = ball_rows(probe_tree, tree, r)
        ok = lens >= d + 2
        if ok.sum() < 3:
            return r
        # the moments of each ball's points relative to its probe point: those of the
        # coordinates themselves lose the thickness to cancellation far from the origin
        # (a band σ = 0.02 at UTM northings ≈ 4·10⁶ m: x² ≈ 1.6·10¹³, its rounding 2·10⁻³
        # against σ² = 4·10⁻⁴, and r fell to r0; np.take gathers rows in a fifth of the
        # time of fancy indexing)
        rel = np.take(pts, idx[np.repeat(ok, lens)], axis=0)
        rel -= np.repeat(probe[ok], lens[ok], axis=0)
        cov = ball_covariances(moment_features(rel), lens[ok], d)
        ev = np.linalg.eigvalsh(cov)[:, : d - 1]
        sig = float(np.median(np.sqrt(np.maximum(ev.mean(axis=1), 0.0))))
        r_new = max(r0, thickness_factor * sig)
        done = abs(r_new - r) < 0.05 * r
        r = r_new
        if done:
            break
    return r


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
    ordered: bool = False,
    closed: bool = False,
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
    refine_iterations : passes of the refinement on the cloud (``docs/methods.md``);
        0 returns the raw trace (vertices every s, the pre-refinement behaviour).
    refine_points : the refinement runs on at most this many points of the *input*
        cloud (all of them up to this size; a random subsample, fixed ``seed``, beyond).
    bridge : join facing free ends across gaps up to this long (cloud units; 0 = off,
        the paper's behaviour): occlusions in a scan cut an arch or a rib into pieces
        that the modeller wants as one curve. The bridges are cubic Hermite curves that
        continue both ends' directions (:func:`bridge_gaps`); their lengths are listed
        in ``info["bridges"]`` because they are inferred, not measured.
    ordered : ``xyz`` comes in curve order along one section (the Points flag): the
        traced pieces are chained in that order into one branch and its ends
        prolonged to the first and last stored points
        (:func:`~curveflow.nodes.methods.trend.ordered.ordered_branch`).
    closed : with ``ordered``, the section is stored round a loop (the Points flag):
        the chained pieces are closed into one loop instead.
    seed : random seed of the subsamples.

    Returns
    -------
    TrendResult : nodes (k, d), branches (tuple of (m_i, d)), edges (b, 2) int64, plus
        resolution, radius and step used (input units).

    Raises
    ------
    InputError
        Fewer than 10 points, non-finite coordinates, a zero-extent cloud, or a radius
        that finds (almost) no neighbours.

    Notes
    -----
    The choices the paper leaves open (radius from resolution and thickness, the
    projection shell, the trace position, end detection and extension, variable
    density, which cluster is forward, backward or a junction trend, core linkage,
    merging, seeds, clean-up, corners and the refinement on the cloud) are derived and
    measured in ``docs/methods.md`` (Trend). Branches meeting at < 45° or corners sharper
    than ``max_turn`` are not resolved.
    """
    pts = full = as_coords(xyz, "trend", _MIN_POINTS, spread=True)
    if radius is not None and not radius > 0:
        raise InputError(f"trend: radius must be > 0 (got {radius})")
    if not 0 < step_factor <= 1:
        raise InputError(f"trend: step_factor must be in (0, 1] (got {step_factor})")
    rng = np.random.default_rng(seed)
    if len(pts) > max_points:
        pts = pts[np.sort(rng.choice(len(pts), max_points, replace=False))]
    tree = prepared("tree", pts, lambda: cKDTree(pts))
    res = prepared("resolution", pts,
                   lambda: resolution(pts, sample=20_000, seed=seed, tree=tree), seed)
    if res <= 0:
        raise InputError("trend: all points are duplicates; the cloud has no resolution")
    if radius is not None:
        r = float(radius)
    elif thickness_factor > 0:
        r = _auto_radius(pts, tree, radius_factor * res, thickness_factor, rng)
    else:
        r = radius_factor * res
    # counted on a tree of larger leaves (the counts are the same; 64 points a leaf cut
    # the time of this all-points query by a quarter on 5,000 points)
    count_tree = prepared("count-tree", pts, lambda: cKDTree(pts, leafsize=64))
    counts = np.asarray(count_tree.query_ball_point(pts, r, return_length=True,
                                                    workers=query_workers(len(pts))))
    med = float(np.median(counts))
    need = max(min_cluster, 3)
    if med < 2 * need:
        raise InputError(
            f"trend: radius {r:.4g} finds a median of {med:.0f} neighbours per point "
            f"(resolution {res:.4g}); at least {2 * need} are needed: increase radius "
            "or radius_factor"
        )
    extent = float(np.ptp(pts, axis=0).max())
    if r >= extent:
        raise InputError(
            f"trend: radius {r:.4g} is not smaller than the cloud extent {extent:.4g}; "
            "decrease radius or radius_factor"
        )
    link = float(np.clip(link_factor * res / r, 0.2, 0.6))
    s = step_factor * r
    # each working point accounts for at most ~ one resolution of curve length, so a
    # trace longer than 4·n·res/s steps is circling (e.g. a second lap around a loop
    # that misses the merge tolerance); bound it instead of running to max_steps
    max_steps = min(max_steps, int(4 * len(pts) * res / s) + 100)
    tr = Tracer(pts, tree, r, s, link, min_cluster, min_cluster_fraction, max_turn, res,
                 max_steps, med)
    eligible = counts >= max(min_cluster, _SEED_COUNT * med)
    far = np.linalg.norm(pts - pts.mean(axis=0), axis=1)
    while tr.steps < max_steps:
        cand = np.flatnonzero(eligible & ~tr.visited)
        if len(cand) == 0:
            break
        tr.seed(int(cand[np.argmax(far[cand])]))
    V = tr.V[: tr.nv].copy()
    edges = off_background(V, clean(V, tr.edges, r, prune_factor * r), pts, r)
    paths = refine_junctions(V, branch_paths(len(V), edges), r)
    V, paths, apex = refine_corners(V, paths, tr.corners, r)
    if refine_iterations > 0 and paths:
        cloud = full if len(full) <= refine_points else \
            full[np.sort(rng.choice(len(full), refine_points, replace=False))]
        V, paths = refine(cloud, V, paths, apex, r, refine_iterations)
    if ordered:
        V, paths = ordered_branch(V, paths, full, r, closed)
    bridges: list[float] = []
    inferred = np.zeros(len(V), dtype=bool)
    if bridge > 0 and paths:
        bridged = bridge_gaps(V, paths, r, float(bridge))
        V, paths, bridges, inferred = (bridged.vertices, bridged.paths, bridged.lengths,
                                       bridged.inferred)
    out = _result(V, paths, inferred, res, r, s, len(pts), tr.steps)
    out.info["bridges"] = bridges
    return out


def _result(V: np.ndarray, paths: list[list[int]], inferred: np.ndarray, res: float,
            r: float, s: float, n_used: int, steps: int) -> TrendResult:
    d = V.shape[1]
    paths = [p for p in paths if len(p) >= 2]
    node_ids = sorted({p[0] for p in paths} | {p[-1] for p in paths})
    index = {v: i for i, v in enumerate(node_ids)}
    nodes = V[node_ids] if node_ids else np.empty((0, d))
    edges = np.array([[index[p[0]], index[p[-1]]] for p in paths], dtype=np.int64).reshape(-1, 2)
    branches = tuple(V[p] for p in paths)
    return TrendResult(nodes, branches, edges, res, r, s, n_used, {"steps": steps},
                       tuple(inferred[p] for p in paths))
