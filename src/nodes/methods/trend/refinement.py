"""Refinement of the traced skeleton on the cloud: robust local regression of the points
on their foot arc, free ends moved to the cloud's end, junctions and corners to the
intersection of the incident end lines, facing free ends joined (docs/methods.md).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from scipy.spatial import cKDTree

from curveflow.nodes.geometry import (
    arc_length,
    corner_pieces,
    length,
    meet_lines,
    moving_average,
    points_at,
    resample_polyline,
)
from curveflow.nodes.geometry.neighbourhood import query_workers
from curveflow.nodes.methods.trend.network import Net
from curveflow.nodes.methods.trend.prepared import prepared
from curveflow.nodes.methods.trend.regression import (
    bend_corrected,
    local_fits,
    shrunk_local_fits,
)
from curveflow.nodes.methods.trend.tolerances import (
    _END_SPAN,
    _FIT_ANGLE,
    _FIT_COUNT,
    _FIT_MIN,
    _FIT_WIDTH,
    _FOOT_SMOOTH,
    _MIN_LOOP,
    _SPACING,
)

__all__ = ["refine"]

_CAP = 3000  # a fit window holds at most this many cloud points (evenly thinned beyond)
_BLOCK_ROWS = 1 << 16  # windows are fitted in blocks of about this many point rows


def _resample(P: np.ndarray, spacing: float) -> np.ndarray:
    """Uniform arc-length resampling at ≤ spacing, first and last rows kept."""
    if length(P) <= 0:
        return P[[0, -1]]
    return resample_polyline(P, max_spacing=spacing)


def _window_runs(s: np.ndarray, lo: np.ndarray, hi: np.ndarray, length: float,
                 cyclic: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the points of k windows [lo_j, hi_j] lie in a piece's sorted arcs ``s``: up
    to three runs per window — the window itself, then (cyclic) the wrapped parts below
    0 (from the end of s, arcs shifted by −length) and above length (from its start,
    +length). Returns (k, 3) int64 first indices, (k, 3) int64 counts, (k, 3) shifts."""
    k = len(lo)
    first = np.searchsorted(s, lo), np.searchsorted(s, hi, side="right")
    tail = np.where(cyclic & (lo < 0), np.searchsorted(s, lo + length), len(s))
    head = np.where(cyclic & (hi > length), np.searchsorted(s, hi - length, side="right"), 0)
    begin = np.column_stack([first[0], tail, np.zeros(k, np.int64)])
    count = np.maximum(np.column_stack([first[1], np.full(k, len(s)), head]) - begin, 0)
    return begin, count, np.broadcast_to([0.0, -length, length], (k, 3))


def _take_runs(s: np.ndarray, begin: np.ndarray, count: np.ndarray, shift: np.ndarray,
               cap: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rows of :func:`_window_runs`' windows, window after window: (M,) indices into
    s, (M,) their (shifted) arcs and (k + 1,) row offsets of the windows. A window of more
    than ``cap`` (default ``_CAP``) rows keeps ``cap`` of them evenly spread in arc order,
    ``np.linspace(0, n − 1, cap)`` as int (deterministic thinning keeps dense scans
    fast)."""
    cap = _CAP if cap is None else cap
    c = count.reshape(-1)
    n = count.sum(axis=1)
    rows = np.repeat(begin.reshape(-1) - np.cumsum(c) + c, c) + np.arange(n.sum())
    arcs = s[rows] + np.repeat(shift.reshape(-1), c)
    starts = np.concatenate([[0], np.cumsum(n)])
    over = np.flatnonzero(n > cap)
    if len(over):
        keep = np.ones(len(rows), dtype=bool)
        for j in over:
            keep[starts[j]:starts[j + 1]] = False
            keep[starts[j] + np.linspace(0, n[j] - 1, cap).astype(np.int64)] = True
        rows, arcs = rows[keep], arcs[keep]
        starts = np.concatenate([[0], np.cumsum(np.minimum(n, cap))])
    return rows, arcs, starts


def _foot_lines(P: np.ndarray, half: int, cyclic: bool) -> tuple[np.ndarray, np.ndarray]:
    """The piece ``P`` (m, d) averaged over ``half`` vertices either side (a loop
    wrapped round, an open piece with its ends fixed, see
    :func:`~curveflow.nodes.geometry.moving_average`), twice: with the corners the
    tracer did not cut it at (:func:`~curveflow.nodes.geometry.corner_pieces`) kept,
    each side averaged corner to corner — the line the points' feet are taken on —
    and averaged across them (the line the windows' turn rates are measured on); the
    same array when the piece has no corner. Each (m, d), a loop's last row its first.

    A point farther from the piece than the radius of curvature of a wiggle of it has
    its nearest point on the wiggle's crest: the points on the outer side of a bump
    crowd onto it, the bump's fit moves out, and the passes grow the wiggle (on a
    sparse stretch whose noise band is wide against r: variable_density/2D σ = 0.03,
    n = 5000, the mean distance from the truth after 1–5 passes went 0.0049, 0.0062,
    0.0087, 0.0108, 0.0119 on the sparse half). Averaged over ±r (≥ 5 σ̂: the auto
    radius is at least 5 σ̂) the wiggles at the noise's scale are gone and the passes
    settle (0.0047, 0.0035, 0.0037, 0.0036, 0.0036; over ±r/2 they still drifted,
    0.0048 to 0.0056); the fit still regresses the cloud's points, so the averaging
    moves no vertex. The windows' turn rates are measured on it too
    (:func:`_turn_rate`). Averaged across a corner, the feet near it slid round the
    rounded corner and the fit rounded it too (angular 2D, σ = 0.01, 2000 points, seeds
    0–3: d% / coverage 84.8 / 84.5 before the averaging, 84.6 / 82.7 averaged across
    the corners, 87.6 / 87.2 corner to corner)."""
    line = P[:-1] if cyclic else P
    plain = moving_average(line, half, closed=cyclic, ends="shrink")
    if cyclic:
        plain = np.vstack([plain, plain[:1]])
    pieces = corner_pieces(line, cyclic)
    if pieces is None:
        return plain, plain
    S = line.copy()  # a corner inside the piece stays sharp: each side averaged on its own
    for idx in pieces:
        S[idx] = moving_average(line[idx], half, ends="shrink")
    return (np.vstack([S, S[:1]]) if cyclic else S), plain


def _chord_turn(P: np.ndarray, arc: np.ndarray, h: float | np.ndarray, cyclic: bool,
                inset: int = 0) -> np.ndarray:
    """(m,) angle θ (rad) between the chords [c − h, c] and [c, c + h] of the polyline
    ``P`` at each vertex (arc ``arc``, c the vertex' arc, h a scalar or (m,)); with
    ``inset`` ≥ 1, on an open piece c is moved inside [inset·h, L − inset·h] (h ≤
    L / (2·inset)), so a vertex near an end takes the turn of the stretch it ends, the
    last (inset − 1)·h left out. 0 where a chord is shorter than h/4 (cut by the end
    of an open piece, or folded)."""
    L = arc[-1]
    c = arc
    if inset and not cyclic:
        h = np.minimum(h, L / (2 * inset))
        c = np.clip(arc, inset * h, L - inset * h)
    a, o, b = np.split(points_at(P, np.concatenate([c - h, c, c + h]), arc, cyclic), 3)
    h1, h2 = o - a, b - o
    n1, n2 = np.sqrt(np.add.reduce(h1 * h1, axis=1)), np.sqrt(np.add.reduce(h2 * h2, axis=1))
    ok = np.minimum(n1, n2) >= 0.25 * h
    cos = np.einsum("ij,ij->i", h1, h2) / np.where(ok, n1 * n2, 1.0)
    return np.where(ok, np.arccos(np.clip(cos, -1.0, 1.0)), 0.0)


def _turn_rate(P: np.ndarray, arc: np.ndarray, h: float, cyclic: bool) -> np.ndarray:
    """(m,) turn per unit length θ/h (rad per cloud unit, ≈ κ) of the polyline ``P``
    (the piece averaged across its corners, :func:`_foot_lines`: wiggles and hooks
    shorter than r are no bend to narrow the windows for) at each vertex, θ its
    :func:`_chord_turn` at scale h (≤ L/4 on an open piece) with the last h of an open
    piece left out: a traced free end may hook back over it (the refinement moves that
    end onto its end line). Measured on the raw piece, or with that last h in, a hook
    at a free end of branching/3D σ = 0.005 (comparison suite) narrowed its end
    windows to 0.5·r and the end line followed the hook (the fitted branch split there
    into three curves)."""
    if not cyclic:
        h = min(h, arc[-1] / 4)
    return _chord_turn(P, arc, h, cyclic, inset=2) / max(h, 1e-300)


class _Refiner:
    """Moving least squares of the skeleton pieces on the (full) cloud, see
    :func:`trend_skeleton` Notes."""

    def __init__(self, cloud: np.ndarray, r: float, spacing: float, min_count: int,
                 max_width: float, max_angle: float) -> None:
        self.x, self.r, self.h = cloud, r, spacing
        self.k, self.wmax, self.amax = min_count, max_width, max_angle
        self.tree = prepared("tree", cloud, lambda: cKDTree(cloud))

    # -- assignment of cloud points to pieces
    def assign(self, net: Net) -> tuple[list[tuple[np.ndarray, np.ndarray]], list[np.ndarray]]:
        """Per piece: (arc of the foot, point ids), sorted by arc; and the piece averaged
        across its corners (for :meth:`windows`). The foot is the nearest sample of the
        piece averaged over ±_FOOT_SMOOTH·r of its vertices, corner to corner
        (:func:`_foot_lines`); its arc is carried back to the piece vertex by vertex."""
        samples, pid, sarc, plain = [], [], [], []
        half = max(1, round(_FOOT_SMOOTH * self.r / self.h))
        for i, (P, (a, _)) in enumerate(zip(net.pieces, net.ends)):
            arc = arc_length(P)
            S, smooth = _foot_lines(P, half, a < 0)
            plain.append(smooth)
            sa = arc_length(S)
            if sa[-1] <= 0:
                S, sa = P, arc
            u = np.linspace(0.0, sa[-1], max(2, math.ceil(sa[-1] / (0.25 * self.h)) + 1))
            samples.append(points_at(S, u, sa))
            pid.append(np.full(len(u), i))
            sarc.append(np.interp(u, sa, arc))
        S, pid, sarc = np.vstack(samples), np.concatenate(pid), np.concatenate(sarc)
        dist, j = cKDTree(S).query(self.x, distance_upper_bound=1.5 * self.r,
                                     workers=query_workers(len(self.x), 1))
        ok = np.isfinite(dist)
        ids, j = np.flatnonzero(ok), j[ok]
        out = []
        for i in range(len(net.pieces)):
            sel = pid[j] == i
            s, idx = sarc[j[sel]], ids[sel]
            order = np.argsort(s, kind="stable")
            out.append((s[order], idx[order]))
        return out, plain

    def windows(self, P: np.ndarray, arc: np.ndarray, s: np.ndarray, cyclic: bool,
                S: np.ndarray) -> np.ndarray:
        """(m,) half width w of the fit window at every vertex (arc ``arc``; ``S`` the
        piece averaged across its corners, :func:`_foot_lines`): r, widened
        (≤ max_width) until it holds ``min_count`` points, then narrowed (≥ 0.5·r, ≤ 3
        rounds, w ← w·max_angle/θ) while the curve turns by θ > max_angle over a half
        window, θ the larger of

        - the turn between the chords of length w either side of the vertex
          (:func:`_chord_turn`; none where a chord is cut by the piece's end), and
        - κ̄·w, κ̄ the mean :func:`_turn_rate` (at scale r) of the vertices within the
          window (evenly spaced along the piece).

        The two agree where the curve bends one way; the chord turn sees all of a
        corner's turn (κ̄·w only half of it), κ̄·w adds the turns of a wave instead of
        letting them cancel: a chord as long as half a wave spans its turn back and
        sees none (a wide window of a sparse stretch then cut the wave's crest), and
        near a piece's end it measures the stretch the end closes (there the chords
        are cut: the end windows stayed as wide as the count asked, and their end
        line, fitted over 1.5·w, missed a sparse tip that bends away —
        variable_density/3D σ = 0.03, n = 400: its sparse end 0.14 from the true one,
        the Trend chain's coverage 42.9 %, now 76 %)."""
        L = arc[-1]
        w = np.full(len(arc), self.r)
        n = np.searchsorted(s, arc + w) - np.searchsorted(s, arc - w)
        if cyclic:
            n += np.searchsorted(s, arc + w - L) + len(s) - np.searchsorted(s, arc - w + L)
        few = n < self.k
        w[few] = np.minimum(self.wmax, w[few] * self.k / np.maximum(n[few], 1))
        rate = _turn_rate(S, arc_length(S), self.r, cyclic)
        at = arc
        if cyclic:  # the laps before and after, for the windows that wrap
            at = np.concatenate([arc[:-1] - L, arc[:-1], arc[:-1] + L])
            rate = np.tile(rate[:-1], 3)
        total = np.concatenate([[0.0], np.cumsum(rate)])
        for _ in range(3):
            lo = np.searchsorted(at, arc - w)
            hi = np.searchsorted(at, arc + w, side="right")  # > lo: the vertex is inside
            turn = np.maximum((total[hi] - total[lo]) / (hi - lo) * w,
                              _chord_turn(P, arc, w, cyclic))
            bend = (turn > self.amax) & (w > 0.5 * self.r)
            if not bend.any():
                break
            w[bend] = np.maximum(0.5 * self.r, w[bend] * self.amax / turn[bend])
        return w

    def points(self, s: np.ndarray, idx: np.ndarray, lo: float, hi: float
               ) -> tuple[np.ndarray, np.ndarray]:
        """Cloud points of an open piece whose arc lies in [lo, hi] and their arcs: (m, d)
        and (m,); at most ``_CAP`` of them, thinned as :func:`_take_runs` thins a window
        (one window of :func:`_window_runs` without its wrapped runs, in a few calls)."""
        i0 = int(np.searchsorted(s, lo))
        rows = np.arange(i0, max(i0, int(np.searchsorted(s, hi, side="right"))))
        if len(rows) > _CAP:
            rows = rows[np.linspace(0, len(rows) - 1, _CAP).astype(np.int64)]
        return np.take(self.x, idx[rows], axis=0), s[rows]

    # -- one pass
    def fit_pieces(self, work: list[tuple[np.ndarray, np.ndarray, np.ndarray, bool, np.ndarray]]
                   ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Moved vertices and window half widths of every piece of ``work`` (P, s, idx,
        cyclic, S: the piece, its points' sorted foot arcs and ids, whether it is a loop,
        and the piece averaged across its corners, see :meth:`windows`). A vertex without
        enough points, a zero tangent chord, or whose fit would move it by more than r,
        stays. The windows of all pieces are fitted together, in blocks of about
        ``_BLOCK_ROWS`` point rows (each window's fit is its own: the blocks change no
        result, and one batch for a pass's few pieces saves a batch's fixed cost each)."""
        prep, sizes = [], []
        for P, s, _, cyclic, S in work:
            arc = arc_length(P)
            ws = self.windows(P, arc, s, cyclic, S)
            runs = _window_runs(s, arc - ws, arc + ws, arc[-1], cyclic)
            prep.append((arc, ws, runs))
            sizes.append(np.minimum(runs[1].sum(axis=1), _CAP))
        # the blocks: consecutive windows (piece by piece) of ≤ _BLOCK_ROWS rows each,
        # a window that alone holds more in a block of its own
        owner = np.repeat(np.arange(len(work)), [len(z) for z in sizes])
        local = np.concatenate([np.arange(len(z)) for z in sizes])
        size = np.concatenate(sizes)
        cut = np.searchsorted(np.cumsum(size), np.arange(1, size.sum() // _BLOCK_ROWS + 1)
                              * _BLOCK_ROWS)
        fits = [np.zeros_like(P) for P, *_ in work]
        oks = [np.zeros(len(P), dtype=bool) for P, *_ in work]
        bounds = np.unique([0, *(cut[cut < len(size)] + 1), len(size)])
        for j0, j1 in itertools.pairwise(bounds.tolist()):
            rels, arcs, counts, spans = [], [], [], []
            for i in np.unique(owner[j0:j1]).tolist():
                sel = local[j0:j1][owner[j0:j1] == i]
                v0, v1 = int(sel[0]), int(sel[-1]) + 1
                P, s, idx, _, _ = work[i]
                arc, ws, runs = prep[i]
                rows, xa, starts = _take_runs(s, *(v[v0:v1] for v in runs))
                n = np.diff(starts)
                xa -= np.repeat(arc[v0:v1], n)
                xa /= np.repeat(ws[v0:v1], n)
                rels.append(np.take(self.x, np.take(idx, rows), axis=0)
                            - np.repeat(P[v0:v1], n, axis=0))
                arcs.append(xa)
                counts.append(n)
                spans.append((i, v0, v1))
            n = np.concatenate(counts)
            fit, ok = shrunk_local_fits(np.concatenate(rels), np.concatenate(arcs),
                                        np.concatenate([[0], np.cumsum(n)]), self.k)
            at = 0
            for i, v0, v1 in spans:
                fits[i][v0:v1], oks[i][v0:v1] = fit[at:at + v1 - v0], ok[at:at + v1 - v0]
                at += v1 - v0
        out = []
        for (P, _, _, cyclic, _), (arc, ws, _), fit, ok in zip(work, prep, fits, oks):
            a, b = np.split(points_at(P, np.concatenate([arc - 0.5 * ws, arc + 0.5 * ws]),
                                      arc, cyclic), 2)
            moved = P + fit
            chord, jump = b - a, moved - P
            ok &= (np.add.reduce(chord * chord, axis=1) != 0) & \
                (np.sqrt(np.add.reduce(jump * jump, axis=1)) <= self.r)  # > r: a fit on strays
            out.append((np.where(ok[:, None], moved, P), ws))
        return out

    def end_window(self, P: np.ndarray, s: np.ndarray, idx: np.ndarray, side: int,
                   w: float, skip: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """The points of a piece's end window, arc distance in [skip, skip + 1.5·w] from
        its end ``side`` (0 first, 1 last row): (m, d) offsets x − q from the end vertex
        q, (m,) their arcs from the end in units of 1.5 × the span, q and the unit
        outward chord direction h; None for fewer than ``_FIT_MIN`` points or a
        zero chord."""
        arc = arc_length(P)
        L = arc[-1]
        span = min(skip + (min(1.5 * w, _END_SPAN * self.r) if skip > 0 else 1.5 * w), L)
        if side == 0:
            x, xa = self.points(s, idx, skip, span)
            q, far = P[0], points_at(P, span, arc)[0]
        else:
            x, xa = self.points(s, idx, L - span, L - skip)
            xa = L - xa
            q, far = P[-1], points_at(P, L - span, arc)[0]
        h = q - far
        nh = math.sqrt(float(h @ h))  # np.linalg.norm(h)
        if nh == 0 or len(x) < _FIT_MIN:
            return None
        return x - q, xa / (max(span, 1e-12) * 1.5), q, h / nh

    @staticmethod
    def end_lines(windows: list, bent: list[bool]) -> list:
        """Per :meth:`end_window` (or None): the line (point, outward unit direction)
        fitted to it, all in one batch of :func:`local_fits`; where ``bent`` (a free
        end on the last pass) the point and tangent of the curve at the end instead
        (:func:`~curveflow.nodes.methods.trend.regression.end_fit`: the line's bend
        bias corrected, its two fits in the same batch). None where the fit fails."""
        coefs: list[np.ndarray | None] = [None] * len(windows)
        # one batch: the line of every window, and a bent one's quadratic after its line
        fits = [(k, q) for k, (win, b) in enumerate(zip(windows, bent)) if win is not None
                for q in ((False, True) if b else (False,))]
        if fits:
            starts = np.concatenate([[0], np.cumsum([len(windows[k][1]) for k, _ in fits])])
            coef, ok = local_fits(np.vstack([windows[k][0] for k, _ in fits]),
                                  np.concatenate([windows[k][1] for k, _ in fits]), starts,
                                  np.array([q for _, q in fits]), two_sided=False)
            got = {(k, q): c if f else None for (k, q), c, f in zip(fits, coef, ok)}
            for k, (win, b) in enumerate(zip(windows, bent)):
                if win is None:
                    continue
                lin = got[k, False]
                coefs[k] = bend_corrected(*win[:2], lin, got[k, True]) if b else \
                    None if lin is None else lin[:2]
        out = []
        for win, cf in zip(windows, coefs):
            if cf is None:
                out.append(None)
                continue
            q, h = win[2], win[3]
            c, u = q + cf[0], cf[1]
            nu = math.sqrt(float(u @ u))  # np.linalg.norm(u)
            u = h if nu == 0 else u / nu
            out.append((c, u if u @ h > 0 else -u))
        return out

    def extend(self, c: np.ndarray, u: np.ndarray, x: np.ndarray, w: float) -> np.ndarray:
        """Free end on the line (c, u): the robust last point of the cloud along u.

        With t = (x − c)·u of the piece's points near the end within 0.5·r of the line,
        the points beyond a gap g > clip(6/λ, 0.25·r, 0.5·r) (λ: points per unit length
        on t ∈ (−w, 0]) are cut off where they are fewer than ``_FIT_MIN`` (isolated
        outliers) or g > 0.5·r (a gap in the section, where the tracer stops too); the
        end is the second largest t plus 1/λ (the expected spacing of the last points
        of a uniform sampling), moved by at most r per pass (later passes continue along
        the refitted end line).

        A run of a fit's worth of points beyond a gap of at most 0.5·r is the section
        going on: on a sparse, wide end the band within 0.5·r of the line holds a fifth
        of the points in 3D, and among the ≈ λ·w/2 gaps tested one of > 6/λ comes by
        chance (P ≈ e⁻⁶ each). Cut there, the end moved back by r a pass
        (variable_density/3D σ = 0.02, n = 2000, fresh seed 86819: 15 points beyond a
        gap of 0.029 = 0.39·r, the end 0.07 short and the order's tail through the
        sparse stored points spiking off it, d% 65.1 → 83.4); on 252 fresh
        variable-density ends (86820–86825) 12 cuts had 8–20 points beyond, on 356
        branching ends 8 had 11–38."""
        rel = x - c
        t = rel @ u
        lat = rel - t[:, None] * u
        lat = np.sqrt(np.add.reduce(lat * lat, axis=1))  # np.linalg.norm(lat, axis=1)
        t = np.sort(t[(lat < 0.5 * self.r) & (t > -w)])
        if len(t) < _FIT_MIN:
            return c
        lam = max(int(np.sum(t <= 0)), 1) / w  # density behind the end, not the tail
        tol = min(max(0.25 * self.r, 6.0 / lam), 0.5 * self.r)
        beyond = len(t) - 1 - np.arange(len(t) - 1)  # points past each gap
        step = np.diff(t)
        gaps = np.flatnonzero((step > tol) & (t[1:] > -0.5 * w)
                              & ((beyond < _FIT_MIN) | (step > 0.5 * self.r)))
        if len(gaps):
            t = t[: gaps[0] + 1]
        if len(t) < 2:
            return c
        return c + float(np.clip(t[-2] + 1.0 / lam, -self.r, self.r)) * u

    def run(self, net: Net, bend: bool = False) -> tuple[Net, dict]:
        """One pass: resample, assign, fit every piece, then move the nodes (free ends
        to the cloud end, a stub's (shorter than r) by at most r: its end line may put
        its point far off; junctions and corners to the intersection of the incident end
        lines; ``bend``: the free end lines with their bend bias corrected, see
        :func:`refine`). Returns the new net and its free ends {node: (position, outward
        unit direction, piece, side)}."""
        pieces = [_resample(P, self.h) for P in net.pieces]
        net = Net(net.nodes.copy(), pieces, list(net.ends), set(net.corners))
        asg, plain = self.assign(net)
        fitted = self.fit_pieces([(P, s, idx, a < 0, S) for P, (s, idx), (a, _), S
                                  in zip(pieces, asg, net.ends, plain)])
        new, widths = [Q for Q, _ in fitted], [ws for _, ws in fitted]
        deg = net.degrees()
        keys, windows, bent = [], [], []
        for i, (a, b) in enumerate(net.ends):
            if a < 0:
                continue
            for side, nd in ((0, a), (1, b)):
                w = widths[i][0 if side == 0 else -1]
                skip = 0.0 if deg[nd] == 1 else 0.5 * self.r
                keys.append((nd, i, side))
                windows.append(self.end_window(new[i], *asg[i], side, w, skip))
                bent.append(bend and skip == 0)
        lines: dict[int, list[tuple[np.ndarray, np.ndarray, int, int]]] = {}
        for (nd, i, side), win, ln in zip(keys, windows, self.end_lines(windows, bent)):
            # an end line through a point more than 2·r from the end vertex is a fit
            # on strays or on a window whose few points leave it free: the node keeps
            # its place (angular/3D σ = 0.03, n = 800, seed 85622: 15 points, the
            # line's point 0.43 = 2.4·r beyond the cloud's end, and the end ran out
            # 1.0 past it over the passes). Within 2·r it is a refit of this end: the
            # vertex lies within r of the curve across it and moves ≤ r along it per
            # pass (extend); a bound of r cut an end at an occlusion (1.06·r) short of
            # its bridge (tests/test_export_inferred.py)
            if ln is not None and math.dist(ln[0], win[2]) <= 2.0 * self.r:
                lines.setdefault(nd, []).append((*ln, i, side))
        nodes = net.nodes.copy()
        free: dict[int, tuple[np.ndarray, np.ndarray, int, int]] = {}
        for nd, inc in lines.items():
            if deg[nd] == 1:
                c, u, i, side = inc[0]
                s, idx = asg[i]
                L = arc_length(new[i])[-1]
                w = widths[i][0 if side == 0 else -1]
                x = (self.points(s, idx, 0.0, 2 * w) if side == 0 else
                     self.points(s, idx, L - 2 * w, L))[0]
                end = self.extend(c, u, x, w)
                step = float(np.linalg.norm(end - net.nodes[nd]))
                stub = arc_length(net.pieces[i])[-1] < self.r
                if stub and step > self.r:  # fresh cornice 82024: 0.23 off a stub
                    end = net.nodes[nd] + (self.r / step) * (end - net.nodes[nd])
                nodes[nd] = end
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
        return Net(nodes, new, list(net.ends), set(net.corners)), free


def refine(cloud: np.ndarray, V: np.ndarray, paths: list[list[int]], apex: set[int],
            r: float, iterations: int) -> tuple[np.ndarray, list[list[int]]]:
    """Refine the traced skeleton on the cloud: ``iterations`` passes of
    :class:`_Refiner`, joining facing free ends after the first.

    The last pass places the free ends on the curve's end point and tangent, the bend
    bias of the end line corrected (:func:`~curveflow.nodes.methods.trend.regression.
    end_fit`); the earlier passes on the end line. Corrected on every pass, a bent end
    fed back: the next pass's feet and one-sided fits near the moved end took in its
    bend and the end hooked further, pass after pass (variable_density 2D, σ = 0.02,
    n = 2000, seeds 0–2, the sparse end: lateral error 0.6–4 mm → 8–12 mm, the
    skeleton's d% 83.25 → 81.99; on the last pass only 83.17, while open 2D went 87.18
    → 90.66 and branching 2D 86.49 → 88.60; 8 fresh seeds each: variable_density
    2D / 3D 83.84 / 85.49 → 83.88 / 85.70, open 2D / 3D 85.67 / 87.61 → 89.12 / 89.70,
    branching 2D / 3D 85.33 / 85.65 → 86.90 / 87.08, smooth_joints and angular
    unchanged within 0.15)."""
    net = Net.from_paths(V, paths, apex)
    ref = _Refiner(cloud, r, _SPACING * r, _FIT_COUNT, _FIT_WIDTH * r, _FIT_ANGLE)
    for it in range(iterations):
        net, free = ref.run(net, bend=it == iterations - 1)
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
    along the end direction (a moved end node would fold the polyline back). The end
    direction is the chord from the point 2·``reach`` along: an end node moved inwards
    by about r leaves a fold of ≈ 2r of arc, and the chord over ``reach`` (2r) ended on
    the fold's way back and pointed inwards (variable_density/2D σ = 0.003, 400
    points, 8 % outliers, seed 88632 with its sparse tip kept: the end moved 0.032
    inwards, nothing was trimmed, and the ordered branch read the end direction
    backwards and did not carry it on to the tip)."""
    if len(Q) < 4:
        return Q
    keep = np.ones(len(Q), dtype=bool)
    for side in (0, 1):
        Qs = Q if side == 0 else Q[::-1]
        arc = arc_length(Qs)
        u = Qs[0] - points_at(Qs, min(2.0 * reach, arc[-1]), arc)[0]
        if np.linalg.norm(u) == 0:
            continue
        bad = (arc <= reach) & ((Qs - Qs[0]) @ u > 0)
        bad[0] = False
        keep &= ~(bad if side == 0 else bad[::-1])
    return Q[keep]


def _join_ends(net: Net, free: dict, tree: cKDTree, r: float, need: float) -> Net:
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
    return Net(np.asarray(nodes), [pieces[k] for k in keep], [ends[k] for k in keep],
                corners)
