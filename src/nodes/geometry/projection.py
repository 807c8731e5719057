"""Point-to-polyline projection and distance.

Shared by ordering, B-spline fitting, the Gravity method and the deviation metrics. A
*set* of polylines (the branches of a skeleton) is handled by stacking the vertices and
masking the segments that would join two different branches. Exact point-to-segment
distances over the segments incident to the ``k`` nearest vertices (one KD-tree query).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from curveflow.nodes.geometry.neighbourhood import query_workers
from curveflow.nodes.geometry.polyline import arc_length

__all__ = ["polyline_distance", "project_to_polyline"]


def _stack(lines: Sequence[np.ndarray] | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices of the lines stacked, and the validity of segment (i, i+1): False where
    it would join the last vertex of one line to the first of the next."""
    if isinstance(lines, np.ndarray) and lines.ndim == 3:  # (e, m, d): e lines of m
        e, m, d = lines.shape
        valid = np.ones((e, m), dtype=bool)
        valid[:, -1] = False
        return lines.reshape(e * m, d), valid.ravel()
    verts = np.vstack(lines)
    valid = np.ones(len(verts), dtype=bool)
    valid[np.cumsum([len(v) for v in lines]) - 1] = False
    return verts, valid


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
    _, nn = cKDTree(verts).query(pts, k=k, workers=query_workers(len(pts), k))
    nn = nn.reshape(len(pts), k)
    cand = np.concatenate([nn - 1, nn], axis=1)  # segments ending / starting at vertex
    ok = (cand >= 0) & (cand < m - 1)
    np.minimum(np.maximum(cand, 0, out=cand), max(m - 2, 0), out=cand)
    ok &= np.take(valid, cand)
    if m == 1:
        d = np.linalg.norm(pts - verts[0], axis=1)
        return np.zeros(len(pts), np.int64), np.zeros(len(pts)), d
    # np.take: the same rows as fancy indexing, without its overhead on these small arrays
    a = np.take(verts, cand, axis=0)  # (n, 2k, d)
    seg = verts[1:] - verts[:-1]  # each segment's vector and squared length once
    ab = np.take(seg, cand, axis=0)
    ap = pts[:, None, :] - a
    den = np.einsum("sd,sd->s", seg, seg)
    t = np.einsum("nkd,nkd->nk", ap, ab) / np.take(np.where(den > 0, den, 1.0), cand)
    if extend:
        t = np.clip(t, np.where(cand == 0, -np.inf, 0.0), np.where(cand == m - 2, np.inf, 1.0))
    else:
        t = np.clip(t, 0.0, 1.0)
    diff = ap - t[..., None] * ab
    dist = np.where(ok, np.sqrt(np.einsum("nkd,nkd->nk", diff, diff)), np.inf)
    lone = ~ok.any(axis=1)
    if lone.any():  # no valid candidate segment (isolated vertex): the vertex distance
        dist[lone] = np.linalg.norm(pts[lone, None, :] - a[lone], axis=2)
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


def polyline_distance(pts: np.ndarray, lines: Sequence[np.ndarray] | np.ndarray, k: int = 4
                      ) -> np.ndarray:
    """(n,) float64 Euclidean distance of every point to the nearest of several polylines.

    Each line is an ``(m_i, d)`` vertex array; a closed loop repeats its first vertex at
    the end. ``lines`` may also be one (e, m, d) array of e lines of m vertices each (a
    skeleton's (e, 2, d) edges: no per-line Python work). Exact point-to-segment
    distances over the segments incident to the ``k`` nearest vertices.
    """
    verts, valid = _stack(lines if isinstance(lines, np.ndarray) else list(lines))
    return _segment_candidates(pts, verts, valid, k, False)[2]
