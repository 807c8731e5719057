"""The tracer: steps along the trend directions from seed points, records junctions and
corners, merges into existing traces and extends free ends to the cloud's end.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import get_lapack_funcs
from scipy.spatial import cKDTree

from curveflow.nodes.methods.trend.directions import group_trends, trend_directions
from curveflow.nodes.methods.trend.regression import leading_full_rank
from curveflow.nodes.methods.trend.tolerances import (
    _AHEAD,
    _AHEAD_COUNT,
    _BACK_COS,
    _CORNER_COS,
    _END_GAP,
    _EXTRA_SEP_COS,
    _EXTRA_SIZE,
    _GROW_MAX,
    _INNER,
    _LOCAL_COUNT,
    _MERGE,
    _PROBE_TOL,
    _PROGRESS,
    _SPARSE_LINK,
    _SPARSE_N,
)

__all__ = ["Tracer", "lateral_fit"]

_CONE_COS = math.cos(math.radians(50.0))  # a step centres on the points within 50° of fwd/bwd
# LAPACK's LU solve called directly: np.linalg.solve's wrapper costs ~4× the 3 × 3 solve
_GESV = get_lapack_funcs("gesv", (np.empty((1, 1)),))


def lateral_fit(x: np.ndarray, q: np.ndarray, h: np.ndarray, radius: float) -> np.ndarray:
    """Centre ``q`` across the trend: q + a, with a the intercept of the least-squares fit
    lat(t) ≈ a + b·t, t = (x − q)·h, lat = x − q − t·h (the group mean for a straight,
    evenly sampled trend; b removes the offset of a tilted or one-sided group). When the
    group spans both sides of q (t/r below −0.4 and above 0.4) a quadratic term c·t² is
    added: no curvature shrinkage (plain averaging is offset by ≈ r²κ/6), at 1.5× the
    noise of the linear intercept. Both fits solve their normal equations (power sums
    Σtᵖ, Σtᵖ·lat); a degenerate design (:func:`full_rank`) falls back to the line, and a
    degenerate line (every point at one t) to ``np.linalg.lstsq``'s minimum-norm
    intercept."""
    rel = x - q
    t = rel @ h
    lat = rel - t[:, None] * h
    if len(x) < 4:
        return q + lat.mean(axis=0)
    V = np.empty((3, len(x)))
    V[0] = 1.0
    ts = np.divide(t, radius, out=V[1])
    np.multiply(ts, ts, out=V[2])
    G, b = V @ V.T, V @ lat  # Σtⁱ⁺ʲ and Σtⁱ·lat
    a = None
    g = G.tolist()
    if len(x) >= 8 and ts.min() < -0.4 and ts.max() > 0.4 and leading_full_rank(G, g, 3, len(x)):
        a = _GESV(G, b)[2][0]
    if a is None:
        if leading_full_rank(G, g, 2, len(x)):
            a = _GESV(G[:2, :2], b[:2])[2][0]
        else:
            a = np.linalg.lstsq(V[:2].T, lat, rcond=None)[0][0]
    aa = float(a @ a)  # ‖a‖² (inf or nan when a is not finite)
    if not (math.isfinite(aa) and math.sqrt(aa) <= radius):
        a = lat.mean(axis=0)
    return q + a


class Tracer:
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
        D = self.V[: self.nv] - x
        d = np.sqrt(np.add.reduce(D * D, axis=1))  # np.linalg.norm(D, axis=1)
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
        p0 = lateral_fit(self.pts[idx], p0, dirs[0], self.r)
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
            D = P - p
            if np.any((np.sqrt(np.add.reduce(D * D, axis=1)) < self.r) & (H @ h > _CORNER_COS)):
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
        x = np.take(self.pts, idx, axis=0)
        # where the density changes along the curve the group's two halves differ: the
        # trend ahead is found among the sparser half's points (a uniform group of that
        # density holds twice as many), so the relaxation follows the sparser side
        ahead = int(np.count_nonzero((x - q) @ h > 0.0))
        n_min, link = self._sparse_n(2 * min(ahead, len(x) - ahead))
        dirs, sizes, c, rel, dist = group_trends(x, r, link, n_min, self.frac)
        if len(dirs) == 0:
            return None
        dots = (dirs @ h).tolist()
        lowest = min(dots)
        back = dots.index(lowest) if lowest < -_BACK_COS else -1  # argmin: the first
        cand = [j for j in range(len(dirs)) if j != back]
        if not cand:
            return None
        f = max(cand, key=dots.__getitem__)
        if dots[f] < self.turn_cos:
            return None
        fwd = dirs[f]
        if dots[f] < _CORNER_COS and turns > 0:
            hb = h + fwd
            return self._step(p, hb / math.sqrt(float(hb @ hb)), turns - 1)  # ‖hb‖
        lag = (q - c) @ h  # ≈ 0 inside the cloud, ≈ r/2 past its end
        if lag > (1.0 - _PROGRESS) * self.s * (r / self.r) and \
                not self._continues(x, q, fwd, r, n_min):
            return None  # the group mean lags behind: the cloud ends ahead
        bwd = dirs[back] if back >= 0 else -h
        extras = [dirs[j] for j in cand if j != f and dirs[j] @ fwd < _EXTRA_SEP_COS
                  and dirs[j] @ bwd < _EXTRA_SEP_COS and sizes[j] >= _EXTRA_SIZE * sizes[f]]
        # centre across the trend on the points of the through trends (side branches and
        # outliers outside both cones are left out)
        u = rel / np.maximum(dist, 1e-300)[:, None]
        keep = (dist <= _INNER * r) | (u @ fwd > _CONE_COS) | (u @ bwd > _CONE_COS)
        hf = h + fwd
        nh = math.sqrt(float(hf @ hf))  # ‖hf‖
        hf = hf / nh if nh > 1e-9 else fwd
        m = lateral_fit(np.compress(keep, x, axis=0), q, hf, r)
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
        Where the cloud thins out ahead (``n_min`` relaxed below N by the sparser half,
        see :meth:`_step`) the group mean lags for that reason alone — by
        (r/2)(λ_behind − λ_ahead)/(λ_behind + λ_ahead) on a line of densities λ — and
        the count ratio is the density ratio, not a sign of an end: there the ahead
        points need only be a trend's worth (≥ ``n_min``) spread ahead as above.
        """
        rel = x - q
        t = rel @ fwd
        lat = rel - t[:, None] * fwd
        band = np.sqrt(np.add.reduce(lat * lat, axis=1)) < 0.5 * r  # np.linalg.norm(lat, axis=1)
        ahead = t[band & (t > 0)]
        behind = int(np.count_nonzero(band & (t <= 0)))
        need = n_min if n_min < self.n_min else max(n_min, _AHEAD_COUNT * behind)
        if len(ahead) < need:
            return False
        return float(np.median(ahead)) >= _AHEAD * r

    def trace(self, v0: int, h: np.ndarray) -> None:
        cur, p = v0, self.V[v0].copy()
        trail = [v0]
        run: list[tuple[int, list[np.ndarray]]] = []
        D = self.V[: self.nv] - p
        near_start = np.flatnonzero(np.sqrt(np.add.reduce(D * D, axis=1)) < 1.5 * self.r).tolist()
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
        lat = rel - t[:, None] * h
        lat = np.sqrt(np.add.reduce(lat * lat, axis=1))  # np.linalg.norm(lat, axis=1)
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
