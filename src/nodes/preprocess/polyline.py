"""Polyline primitives: arc length, point-to-polyline projection and distance.

Shared by ordering, resampling, B-spline fitting and the deviation metrics. A polyline
is an ``(m, d)`` float64 array of vertices (d ∈ {2, 3}); a *set* of polylines (the
branches of a skeleton) is handled by stacking the vertices and masking the segments
that would join two different branches.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["arc_length", "as_coords", "end_line", "polyline_distance", "project_to_polyline",
           "remove_consecutive_duplicates"]


def as_coords(xyz: np.ndarray, what: str = "points", min_points: int = 1) -> np.ndarray:
    """``xyz`` as a float64 ``(n, d)`` array, d ∈ {2, 3}, finite, n ≥ ``min_points``."""
    arr = np.asarray(xyz, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise ValueError(f"{what} must be an (n, 2) or (n, 3) array (got shape {arr.shape})")
    if len(arr) < min_points:
        raise ValueError(f"{what} needs at least {min_points} points (got {len(arr)})")
    if not np.isfinite(arr).all():
        raise ValueError(f"{what} contains NaN or infinite coordinates; remove them first")
    return arr


def arc_length(xyz: np.ndarray, closed: bool = False) -> np.ndarray:
    """Cumulative arc length at every vertex.

    Returns
    -------
    s : (n,) float64 for an open polyline (s[0] = 0, s[-1] = length), or (n + 1,) for a
        closed one (the last entry is the full loop length, back at vertex 0).
    """
    pts = np.vstack([xyz, xyz[:1]]) if closed else xyz
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def remove_consecutive_duplicates(xyz: np.ndarray, closed: bool = False,
                                  tol: float = 0.0) -> np.ndarray:
    """Indices of the vertices kept after dropping each vertex within ``tol`` of its
    predecessor (for a closed polyline also the last vertex if it repeats the first)."""
    if len(xyz) == 0:
        return np.arange(0)
    step = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
    keep = np.concatenate([[True], step > tol])
    idx = np.flatnonzero(keep)
    if closed and len(idx) > 1 and np.linalg.norm(xyz[idx[-1]] - xyz[idx[0]]) <= tol:
        idx = idx[:-1]
    return idx


def _stack(lines: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices, per-vertex cumulative arc length within its line, segment validity."""
    verts = np.vstack(lines)
    s = np.concatenate([arc_length(v) for v in lines])
    valid = np.ones(len(verts), dtype=bool)  # segment (i, i+1) is valid
    ends = np.cumsum([len(v) for v in lines]) - 1
    valid[ends] = False
    return verts, s, valid


def _segment_candidates(
    pts: np.ndarray, verts: np.ndarray, valid: np.ndarray, k: int, extend: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For every point the best segment among those touching its k nearest vertices.

    Returns (segment start index j, parameter t ∈ [0, 1] along j → j+1, distance).
    With ``extend`` the first and last segment are treated as rays (t unclamped below 0
    resp. above 1), so points beyond an open end project past it.
    """
    m = len(verts)
    k = min(k, m)
    _, nn = cKDTree(verts).query(pts, k=k, workers=-1)
    nn = nn.reshape(len(pts), k)
    cand = np.concatenate([nn - 1, nn], axis=1)  # segments ending / starting at vertex
    ok = (cand >= 0) & (cand < m - 1)
    cand = np.clip(cand, 0, max(m - 2, 0))
    ok &= valid[cand]
    if m == 1:
        d = np.linalg.norm(pts - verts[0], axis=1)
        return np.zeros(len(pts), np.int64), np.zeros(len(pts)), d
    a = verts[cand]  # (n, 2k, d)
    ab = verts[cand + 1] - a
    ap = pts[:, None, :] - a
    den = np.einsum("nkd,nkd->nk", ab, ab)
    t = np.einsum("nkd,nkd->nk", ap, ab) / np.where(den > 0, den, 1.0)
    lo = np.where(extend & (cand == 0), -np.inf, 0.0)
    hi = np.where(extend & (cand == m - 2), np.inf, 1.0)
    t = np.clip(t, lo, hi)
    diff = ap - t[..., None] * ab
    dist = np.sqrt(np.einsum("nkd,nkd->nk", diff, diff))
    # a point with no valid candidate segment (isolated vertex) falls back to vertex distance
    vdist = np.linalg.norm(pts[:, None, :] - a, axis=2)
    dist = np.where(ok, dist, np.where(ok.any(axis=1, keepdims=True), np.inf, vdist))
    t = np.where(ok, t, 0.0)
    best = np.argmin(dist, axis=1)
    rows = np.arange(len(pts))
    return cand[rows, best], t[rows, best], dist[rows, best]


def project_to_polyline(
    pts: np.ndarray, line: np.ndarray, closed: bool = False, extend: bool = False, k: int = 4,
) -> tuple[np.ndarray, np.ndarray]:
    """Foot-point arc-length parameter and distance of points on one polyline.

    Parameters
    ----------
    pts : (n, d) float64 query points.
    line : (m, d) float64 polyline vertices.
    closed : the polyline closes back from the last vertex to the first.
    extend : open polyline only: extend the end segments as rays, so points beyond an end
        get a parameter < 0 or > length (used to avoid end shrinkage when re-fitting).
    k : nearest vertices whose incident segments are tested (the exact nearest segment
        touches one of them except in pathological configurations).

    Returns
    -------
    s : (n,) float64 arc length of the foot point (closed: in [0, length)).
    dist : (n,) float64 Euclidean distance to the polyline.
    """
    verts = np.vstack([line, line[:1]]) if closed else line
    valid = np.ones(len(verts), dtype=bool)
    valid[-1] = False
    j, t, dist = _segment_candidates(pts, verts, valid, k, extend and not closed)
    cum = arc_length(verts)
    seg = np.diff(cum)
    s = cum[j] + t * seg[j] if len(seg) else np.zeros(len(pts))
    if closed:
        s = np.mod(s, cum[-1])
    return s, dist


def polyline_distance(pts: np.ndarray, lines: Sequence[np.ndarray], k: int = 4) -> np.ndarray:
    """(n,) float64 Euclidean distance of every point to the nearest of several polylines.

    Each line is an ``(m_i, d)`` vertex array; a closed loop repeats its first vertex at
    the end. Exact point-to-segment distances over the segments incident to the ``k``
    nearest vertices.
    """
    verts, _, valid = _stack(list(lines))
    return _segment_candidates(pts, verts, valid, k, False)[2]



def end_line(line: np.ndarray, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray] | None:
    """The line fitted to an open polyline's first end: (centroid g, unit direction u).

    Fitted (principal axis) to the vertices whose arc distance from the first vertex is
    in [lo, hi] and > 0 (the end vertex itself is left out: free ends tend to hook);
    with fewer than two there, those within (0, hi], else the second and third vertex.
    u points out of the polyline, from its interior towards the first vertex. None for
    a polyline of fewer than three vertices.
    """
    y = np.asarray(line, dtype=np.float64)
    a = arc_length(y)
    sel = (a >= lo) & (a <= hi) & (a > 0)
    if sel.sum() < 2:
        sel = (a > 0) & (a <= hi)
        if sel.sum() < 2:
            sel[1:3] = True
    seg = y[sel]
    if len(seg) < 2:
        return None
    g = seg.mean(axis=0)
    u = np.linalg.svd(seg - g, full_matrices=False)[2][0]
    return g, (u if u @ (y[0] - g) >= 0 else -u)

def corner_indices(line: np.ndarray, closed: bool = False, angle: float = 30.0,
                   span: int = 3) -> np.ndarray:
    """Vertices where a polyline turns sharply: its corners.

    A vertex i is a corner when the turning angle between its two segments exceeds
    ``angle`` (degrees) *and* so does the angle between the chords to the vertices
    ``span`` steps before and after it — a sharp turn concentrated at one vertex, not a
    bend spread over many (a smooth arc turns by only a few degrees per vertex). Of
    corners closer than ``span`` vertices the sharpest is kept.

    Parameters
    ----------
    line : (m, d) float64 vertices (closed: do not repeat the first at the end).
    closed : the polyline is a loop; corners may lie anywhere on it.

    Returns
    -------
    (c,) int64 sorted corner indices; open polylines report none within ``span``
    vertices of their ends (a short piece there is an end hook, not a joint).
    """
    m = len(line)
    if m < 3:
        return np.zeros(0, dtype=np.int64)
    idx = np.arange(m)

    def turn(k: int) -> np.ndarray:
        prev = line[(idx - k) % m] if closed else line[np.clip(idx - k, 0, m - 1)]
        nxt = line[(idx + k) % m] if closed else line[np.clip(idx + k, 0, m - 1)]
        a, b = line - prev, nxt - line
        na, nb = np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1)
        ok = (na > 0) & (nb > 0)
        cos = np.einsum("ij,ij->i", a, b) / np.where(ok, na * nb, 1.0)
        return np.where(ok, np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))), 0.0)

    sharp = turn(1)
    cand = np.flatnonzero((sharp > angle) & (turn(span) > angle))
    if not closed:  # a turn within `span` vertices of a free end is an end hook
        cand = cand[(cand >= span) & (cand < m - span)]
    keep: list[int] = []
    for i in cand[np.argsort(-sharp[cand])]:  # few candidates: a loop is fine here
        gap = [min(abs(i - j), m - abs(i - j)) if closed else abs(i - j) for j in keep]
        if all(g >= span for g in gap):
            keep.append(int(i))
    return np.sort(np.asarray(keep, dtype=np.int64))
