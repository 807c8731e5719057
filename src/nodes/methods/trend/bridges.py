"""Gap bridging: facing free ends joined across occlusion gaps of a scan. Everything a
bridge adds is inferred, not measured; :func:`bridge_gaps` says which vertices.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from curveflow.nodes.geometry import arc_length, corner_indices, end_line, length
from curveflow.nodes.methods.trend.network import branch_paths
from curveflow.nodes.methods.trend.tolerances import _BRIDGE_TRIM, _CORNER_COS, _MIN_LOOP, _SPACING

__all__ = ["Bridges", "bridge_gaps"]


@dataclass(frozen=True)
class Bridges:
    """The skeleton after :func:`bridge_gaps`.

    vertices : (k, d) float64; the first rows are the input vertices, unchanged.
    paths : branches re-split at their nodes (vertex index lists into ``vertices``).
    lengths : length of each bridge (cloud units), in the order they were made.
    inferred : (k,) bool, True for every vertex a bridge placed: it is inferred across a
        gap of the cloud, not measured. A branch segment is inferred when either of its
        two vertices is (every bridge places at least one vertex).
    """

    vertices: np.ndarray
    paths: list[list[int]]
    lengths: list[float]
    inferred: np.ndarray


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


def _straight_span(tail: np.ndarray, span: float) -> float:
    """The arc of ``tail`` (a branch from its free end inwards) its end line is fitted
    over: ``span``, cut at the first corner of the tail (:func:`corner_indices`), so the
    end line of a short piece between a gap and a corner (floor and wall) follows the
    piece, not the wall beyond the corner."""
    corners = corner_indices(tail)
    if not len(corners):
        return span
    return min(span, float(arc_length(tail[: corners[0] + 1])[-1]))


def bridge_gaps(V: np.ndarray, paths: list[list[int]], r: float, gap: float) -> Bridges:
    """Join facing free ends across gaps of the cloud (occlusions) up to ``gap`` long.

    Each free end (a path end of degree 1) first gives up its last _BRIDGE_TRIM·r (end
    nodes next to a gap hook off the data, their end line pulled by the gap's ragged
    edge); its outward direction u is the end line (:func:`end_line`) of the 2·r before
    that, or of the stretch before the first corner when it is shorter
    (:func:`_straight_span`). Free ends i, j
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
    turns as its ends curve, so it gets the smooth bridge.

    Returns
    -------
    :class:`Bridges`: the vertices (input rows first, then the bridges'), the branches
    re-split at their nodes, the bridge lengths and which vertices are inferred.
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
                line = end_line(tail, 0.0, _straight_span(tail, 2.0 * r))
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
        return Bridges(V, paths, [], np.zeros(len(V), dtype=bool))
    V2 = np.vstack(verts)
    return Bridges(V2, branch_paths(len(V2), sorted(edges)), lengths,
                   np.arange(len(V2)) >= len(V))
