"""Trend on an ordered section: the stored order says the traced pieces are one curve
and where its ends are.

The tracer knows no order: where the density falls (the sparse stretch of a
variable-density section, a Poisson gap at a few hundred points) it stops, seeds
again beyond or not at all, and leaves several pieces or none; at a sparse tip its
end extension stops at the last gap wider than the spacing it measures behind. When
the points come in curve order along one open section (the Points ``ordered`` flag),
the order settles both: :func:`ordered_branch` chains the pieces in sequence order into
one branch, and carries each end on through the stored points beyond it (each
smoothed over about r of its neighbours either side, advancing along the end
direction), so the curve reaches the section's first and last points. The spline
fitted to the skeleton afterwards smooths the joins.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree
from scipy.stats import rankdata

from curveflow.nodes.geometry import (
    arc_length,
    line_coordinates,
    pca,
    points_at,
    polyline_distance,
)

__all__ = ["ordered_branch", "stored_positions"]


_NEAR = 2.0  # a tail reaching at most _NEAR·r beyond the end is smoothed across the end line
_POS_K = 5  # a vertex's stored position is checked against its _POS_K nearest stored points


def stored_positions(tree: cKDTree, P: np.ndarray, closed: bool = False) -> np.ndarray:
    """(m,) int64 position in the stored sequence (``tree``: its KD-tree, n points) of
    each vertex of ``P`` (m, d): its nearest stored point's, unless that point was
    stored out of turn — more than _POS_K positions from the median position of the
    vertex's _POS_K nearest stored points (measured round the loop when ``closed``) —
    then that median's. In an ordered scan with outliers a stray can land in the noise
    band, stored far from the points around it: the nearest to a piece's end, it turned
    or dropped the piece and cut the chain short (variable_density/2D σ = 0.01, 5,000
    points, 8 % outliers, fresh seed 86901: one branch over a third of the section,
    then straight across to the far end, d% −14.3 for the skeleton, −924 for auto.fit)."""
    n = tree.n
    k = min(_POS_K, n)
    nn = tree.query(P, k=k)[1].reshape(len(P), k)
    near = nn[:, 0]
    rel = nn - near[:, None]
    if closed:
        rel = (rel + n // 2) % n - n // 2
    mid = np.sort(rel, axis=1)[:, k // 2]
    pos = np.where(np.abs(mid) > k, near + mid, near)
    return pos % n if closed else pos


def _chain(pieces: list[np.ndarray], seq: np.ndarray, reach: float) -> np.ndarray:
    """The open pieces (each (m_i, d)) as one polyline in sequence order.

    Every vertex takes the stored position of its nearest sequence point; a piece is
    turned to run with the order (most of its steps rising: one end vertex across a
    loop's seam turned the piece the wrong way and the loop ran round twice), the folds
    at its ends resolved (:func:`_unfold`), and the pieces are laid end to end by their
    first positions. A piece whose span of positions lies inside another's (a short
    duplicate of a stretch) is dropped, and where two pieces overlap the later one
    starts past the earlier one's last position; so is one that does not follow the
    order (:func:`_follows_order`), unless no piece does.
    Consecutive pieces more than 2·``reach`` apart are joined through the stored
    points between their positions (:func:`_bridge`): the tracer stops where the
    density falls, and a straight join cut a sparse stretch's bend short
    (variable_density/2D σ = 0.003, n = 400, fresh seed 84800: the hump 5σ inside the
    curve, d% −63.6). Closer pieces keep the straight join: over a chord shorter than
    the band is wide the stored points' line runs across the curve as often as along
    it."""
    tree = cKDTree(seq)
    spans = []
    for P in pieces:
        pos = stored_positions(tree, P)
        step = np.diff(pos)
        if np.count_nonzero(step < 0) > np.count_nonzero(step > 0):
            P, pos = P[::-1], pos[::-1]
        P, pos = _unfold(P, pos, reach, seq)
        spans.append((int(pos[0]), int(pos[-1]), P, pos))
    along = [sp for sp in spans if _follows_order(sp[3])]
    spans = along or spans
    spans.sort(key=lambda sp: (sp[0], -sp[1]))
    out: list[np.ndarray] = []
    last = -1
    for a, b, P, pos in spans:
        if b <= last:
            continue  # inside a piece already laid
        P = P[pos > last] if a <= last else P
        if out and len(P) and a > last + 1 and \
                float(np.linalg.norm(P[0] - out[-1][-1])) > 2.0 * reach:
            out.append(_bridge(out[-1][-1], seq[last + 1:a], P[0], reach))
        out.append(P)
        last = b
    return np.vstack([P for P in out if len(P)])


def _unfold(P: np.ndarray, pos: np.ndarray, reach: float, seq: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """A piece ``P`` (m, d) running with the order (stored positions ``pos`` (m,) in
    ``seq``, rising along most of it) without the folds at its ends
    (:func:`_unfold_head`, at its head and at its tail)."""
    P, pos = _unfold_head(P, pos, reach, seq)
    last = len(seq) - 1
    Q, back = _unfold_head(P[::-1], last - pos[::-1], reach, seq[::-1])
    return Q[::-1], last - back[::-1]


def _unfold_head(P: np.ndarray, pos: np.ndarray, reach: float, seq: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_unfold` at the head: the vertices before the (last) lowest position go
    when they reach past the piece's other end, or, when they run on for more than
    ``reach`` of arc, the fold they make with the stretch after it that covers the same
    positions is resolved: of the two sides, the one nearer (in mean distance) the
    stored points of those positions is kept, the fold itself up to its highest
    position (a spur beyond left out).

    At a sparse, wide tip the tracer can turn back within the band and trace it down
    again (a hairpin); refined, the fold widens and runs off to strays. The piece then
    reaches the section's end in its middle and its head goes back over the positions
    it passed (variable_density/2D σ = 0.02, 1000 points, fresh shape 91201: 38 → 1 →
    997, one side on the truth, the other 0.05 off it through the band, the fold
    3.5·r long ending at a stray 0.1 off, d% −6.6). On a loop cut open at its seam an
    end vertex can take a stored point across the seam (closed/2D σ = 0.01, 400
    points, fresh shape 91410: 397, 4, 6, …, 323). A shorter hook is the noise's,
    which the stored points beyond the end settle (:func:`_reach_ends`)."""
    i0 = len(pos) - 1 - int(np.argmin(pos[::-1]))
    if i0 == 0 or i0 == len(P) - 1:
        return P, pos
    if pos[:i0].max() > pos[i0:].max():
        return P[i0:], pos[i0:]
    if arc_length(P[: i0 + 1])[-1] <= reach:
        return P, pos
    fold, fpos = P[i0::-1], pos[i0::-1]  # from the lowest position back up the fold
    k = int(np.argmax(fpos))
    fold, fpos = fold[: k + 1], fpos[: k + 1]
    after = i0 + np.flatnonzero(pos[i0:] >= fpos[-1])  # the rest past the fold's top
    if not len(after):
        return P[i0:], pos[i0:]
    j = int(after[np.argmin(np.linalg.norm(P[after] - fold[-1], axis=1))])  # nearest it
    band = seq[int(pos[i0]): int(fpos[-1]) + 1]
    if len(fold) >= 2 and j > i0 and len(band) and \
            polyline_distance(band, [fold]).mean() < polyline_distance(band, [P[i0: j + 1]]).mean():
        return np.vstack([fold, P[j:]]), np.concatenate([fpos, pos[j:]])
    return P[i0:], pos[i0:]


_ORDER_VERTICES = 8  # a piece this long or longer is checked to follow the order
_ORDER_RANK = 0.5  # … with a rank correlation of its vertices' positions at least this


def _follows_order(pos: np.ndarray) -> bool:
    """Do a piece's vertices, in turn, take stored positions ``pos`` (m,) that rise
    along it — |Spearman ρ| of vertex index and position ≥ _ORDER_RANK (pieces shorter
    than _ORDER_VERTICES pass)? A piece traced along the section does (on 247 pieces of
    fresh ordered clouds, five kinds, 400–5,000 points, σ 0.003–0.03, 0–8 % outliers:
    ρ ≥ 0.87); one traced through strays the cleaning kept, each stored anywhere in
    the sequence, does not (variable_density/2D σ = 0.01, 5,000 points, 8 % outliers,
    fresh seed 86901: 25 vertices near the sparse tip, ρ = 0.08, which the chain laid
    before the main piece: the skeleton zig-zagged there, auto.fit d% 68.8)."""
    if len(pos) < _ORDER_VERTICES or np.ptp(pos) == 0:
        return True
    rank = rankdata(pos)
    return abs(float(np.corrcoef(np.arange(len(pos)), rank)[0, 1])) >= _ORDER_RANK


def _bridge(p: np.ndarray, gap: np.ndarray, q: np.ndarray, reach: float) -> np.ndarray:
    """The stored points ``gap`` ((k, d), in order) between a piece ending at ``p`` and
    the next one starting at ``q``, smoothed as a tail (:func:`_tail`, over ``reach``
    of their spacing either side, led by p and closed by q), each kept when its foot on
    the chord p → q lies inside it and beyond every point kept before it: (k', d). A
    stray point stored out of turn cannot fold the join back."""
    chord = q - p
    length = float(np.linalg.norm(chord))
    if not len(gap) or length == 0:
        return gap[:0]
    spacing = length / (len(gap) + 1)
    pts = _tail(np.vstack([p, gap, q]), max(1, round(reach / spacing)))[1:-1]
    t = (pts - p) @ (chord / length)
    ahead = t > np.maximum.accumulate(np.concatenate([[0.0], t[:-1]]))
    return pts[ahead & (t < length)]


def _tail(seq: np.ndarray, half: int) -> np.ndarray:
    """The stored points ``seq`` ((m, d), in order) each projected onto the principal
    line of the w = min(2·``half`` + 1, m) consecutive points around it (the window
    shifted inside the sequence at its ends): the noise across the curve is averaged
    out over w points, the position along it kept, so the last point stays the
    section's end (a running mean would pull it in by ``half`` points)."""
    m = len(seq)
    if m < 3:
        return seq
    w = min(2 * half + 1, m)
    first = np.clip(np.arange(m) - half, 0, m - w)
    mu, _, v = pca(seq[first[:, None] + np.arange(w)])
    t = v[:, :, 0]
    return mu + line_coordinates(seq, mu, t)[0][:, None] * t


def _across(seq: np.ndarray, e: np.ndarray, u: np.ndarray, half: int) -> np.ndarray:
    """The stored points ``seq`` ((m, d), in order) each moved across the line through
    ``e`` along the unit ``u`` to the mean offset from it of the w = min(2·``half`` + 1,
    m) consecutive points around it (the window shifted inside the sequence at its
    ends), its coordinate along u kept."""
    t, off = line_coordinates(seq, e, u)
    m = len(seq)
    if m == 0:
        return seq
    w = min(2 * half + 1, m)
    first = np.clip(np.arange(m) - half, 0, m - w)
    run = np.vstack([np.zeros((1, seq.shape[1])), np.cumsum(off, axis=0)])
    return e + t[:, None] * u + (run[first + w] - run[first]) / w


def _reach_ends(P: np.ndarray, seq: np.ndarray, reach: float) -> np.ndarray:
    """``P`` (running with the order: P[0] near seq[0]) prolonged at each end e through
    the stored points the trace did not reach — those beyond e's nearest sequence
    point, when they run on more than ``reach`` ahead of e (else the trace's own end
    extension stands: a few stray points of the noise band past it are no stretch) —,
    smoothed over ``reach`` of their spacing either side — across u (:func:`_across`,
    on the points inside the cone below only, so that strays stored past the end do
    not pull the mean) when they run on at most _NEAR·reach, else along their own
    principal lines (:func:`_tail`, which follow a long tail's bends) —, each kept when
    it lies ahead of e within 45° of u, its offset across u at most its advance along
    it plus reach/2 (u the unit chord over P's last ``reach`` of arc),
    and advances beyond every point kept before it ((x − e)·u above their running
    maximum): the tail never folds back over the branch, zig-zags across the band, or
    runs off to stray points stored past the section's end (variable_density/2D
    σ = 0.01, 1500 points, 5 % outliers: the tails hooked to the strays at both ends
    and the spline fitted to the skeleton looped out there, d% −75.5). Near the end, u
    is the curve's direction (it turns by ≤ 2·reach·κ there), and a sparse tip's
    points, spread across the band as far as they run on, have no principal line of
    their own: smoothed along theirs the tail zig-zagged across the band to the last
    stored point (variable_density/2D σ = 0.01, 600 points, fresh shape 91306: a hook
    0.038 off the truth, d% −51.9 for Trend and the spline; 0.007 and 83.0 across u)."""
    tree = cKDTree(seq)
    for side in (0, 1):
        Q = P[::-1] if side == 0 else P
        arc = arc_length(Q)
        e = Q[-1]
        u = e - points_at(Q, max(arc[-1] - reach, 0.0), arc)[0]
        nu = float(np.linalg.norm(u))
        if nu == 0:
            continue
        u /= nu
        pos = int(stored_positions(tree, e[None])[0])
        rest = seq[:pos][::-1] if side == 0 else seq[pos + 1:]
        if not len(rest):
            continue
        t = (rest - e) @ u
        if t.max() <= reach:
            continue  # the trace reached the end: its own end extension stands
        spacing = (t.max() - min(t.min(), 0.0)) / len(rest)  # along the curve
        half = max(1, round(reach / spacing))
        if t.max() <= _NEAR * reach:
            along, off = line_coordinates(rest, e, u)
            tail = _across(rest[np.linalg.norm(off, axis=1) <= along + 0.5 * reach], e, u, half)
        else:
            tail = _tail(rest, half)
        t, off = line_coordinates(tail, e, u)
        cone = np.linalg.norm(off, axis=1) <= t + 0.5 * reach
        tail, t = tail[cone], t[cone]
        tail = tail[t > np.maximum.accumulate(np.concatenate([[0.0], t[:-1]]))]
        Q = np.vstack([Q, tail])
        P = Q[::-1] if side == 0 else Q
    return P


def _seam(pieces: list[np.ndarray], tree: cKDTree, n: int) -> int | None:
    """Where to cut a closed sequence of ``n`` stored points so that no traced piece
    crosses the cut: the middle of the longest run of the order that no piece covers
    (a piece covers the shorter way round between the nearest sequence positions of
    each two consecutive vertices); None when the pieces cover all of it."""
    covered = np.zeros(2 * n + 1, dtype=np.int64)  # a difference array over two laps
    for P in pieces:
        pos = stored_positions(tree, P, closed=True)
        a, b = pos[:-1], pos[1:]
        ahead = (b - a) % n
        fwd = ahead <= n // 2
        lo = np.where(fwd, a, b)
        span = np.where(fwd, ahead, n - ahead)
        np.add.at(covered, lo, 1)
        np.add.at(covered, lo + span + 1, -1)
    run = np.cumsum(covered)[:2 * n]
    free = (run[:n] + run[n:]) == 0  # the second lap folds back onto the first
    if free.all() or not free.any():
        return None
    # the longest cyclic run of free positions: start from a covered one
    shift = int(np.argmin(free))
    f = np.roll(free, -shift)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], f.astype(np.int8), [0]])))
    starts, stops = edges[::2], edges[1::2]
    j = int(np.argmax(stops - starts))
    return (shift + (starts[j] + stops[j]) // 2) % n


def _loop(pieces: list[np.ndarray], seq: np.ndarray, reach: float) -> np.ndarray | None:
    """The open pieces of a trace of a closed section ``seq`` ((n, d), stored round the
    loop) as one closed polyline ((m + 1, d), its last row its first): the sequence cut
    where no piece covers it (:func:`_seam`), the pieces chained in that order
    (:func:`_chain`) and the loop closed from the chain's last vertex to its first —
    through the stored points between them where that gap is longer than 2·``reach``
    (:func:`_bridge`), straight otherwise. None when the pieces cover the whole order
    (no cut keeps them whole)."""
    tree, n = cKDTree(seq), len(seq)
    cut = _seam(pieces, tree, n)
    if cut is None:
        return None
    seq = np.roll(seq, -cut, axis=0)
    chain = _chain(pieces, seq, reach)
    a, b = ((stored_positions(tree, chain[[0, -1]], closed=True) - cut) % n).tolist()
    join = chain[:0]
    if b >= a and float(np.linalg.norm(chain[0] - chain[-1])) > 2.0 * reach:
        join = _bridge(chain[-1], np.vstack([seq[b + 1:], seq[:a]]), chain[0], reach)
    return np.vstack([chain, join, chain[:1]])


def ordered_branch(V: np.ndarray, paths: list[list[int]], seq: np.ndarray, r: float,
                   closed: bool = False) -> tuple[np.ndarray, list[list[int]]]:
    """The traced skeleton (vertices ``V`` (k, d), ``paths`` of vertex ids) of an
    ordered section ``seq`` ((n, d), the cloud in stored curve order) as one branch: its
    open pieces chained in sequence order (:func:`_chain`) and, on an open section,
    its ends carried on through the stored points beyond them (:func:`_reach_ends`);
    on a ``closed`` one (stored round a loop) the chain closed into a loop
    (:func:`_loop`): a sparse stretch where the tracer stopped is no end of a loop
    (closed/2D σ = 0.003, n = 400, fresh seed 85976: three pieces, the fitted curve
    open across two sparse stretches, coverage −71.8 %). A trace with a junction or a
    loop (some vertex on three path ends, or a path that closes) is returned as it is:
    the order of one section cannot place it; but on a closed section a trace that
    closed its one loop is that loop, without the spurs hanging off it (closed/2D
    σ = 0.02, 600 points, fresh shape 91308: a spur of 6 vertices 0.03 off the loop)."""
    if not paths or len(seq) < 2:
        return V, paths
    ends = np.bincount(np.array([[p[0], p[-1]] for p in paths]).reshape(-1),
                       minlength=len(V))
    loops = [p for p in paths if p[0] == p[-1]]
    if closed and len(loops) == 1:
        return V, loops
    if loops or ends.max() > 2:
        return V, paths
    pieces = [V[p] for p in paths if len(p) >= 2]
    if closed:
        loop = _loop(pieces, seq, r) if len(seq) >= 3 else None
        if loop is None:
            return V, paths
        return loop[:-1], [[*range(len(loop) - 1), 0]]
    branch = _reach_ends(_chain(pieces, seq, r), seq, r)
    return branch, [list(range(len(branch)))]
