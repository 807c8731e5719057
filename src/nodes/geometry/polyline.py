"""Polylines: arc length, points at given arc lengths, resampling, duplicate removal,
self-crossing and doubling back.

A polyline is an ``(m, d)`` float64 array of vertices, d ∈ {2, 3}, in cloud units. A
*closed* polyline (a loop) does not repeat its first vertex unless a function says so:
``closed=True`` adds the closing segment from the last vertex back to the first.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from curveflow.graph.errors import InputError
from curveflow.nodes.geometry.checks import as_coords

__all__ = ["arc_length", "crosses_itself", "doubles_back", "length", "points_at",
           "remove_consecutive_duplicates", "resample_polyline", "tangents", "total_turning"]


def arc_length(xyz: np.ndarray, closed: bool = False) -> np.ndarray:
    """Cumulative chord length at every vertex: s₀ = 0, sᵢ = Σ_{j<i} ‖x_{j+1} − x_j‖.

    Parameters
    ----------
    xyz : (n, d) float64 vertices.
    closed : add the closing segment x_{n−1} → x₀.

    Returns
    -------
    s : (n,) float64 for an open polyline (s[-1] = its length), or (n + 1,) for a closed
        one (the last entry is the full loop length, back at vertex 0). Cloud units.
    """
    pts = np.vstack([xyz, xyz[:1]]) if closed else xyz
    seg = _segment_lengths(pts)
    s = np.empty(len(seg) + 1)
    s[0] = 0.0
    np.cumsum(seg, out=s[1:])
    return s


def _segment_lengths(pts: np.ndarray) -> np.ndarray:
    """(n − 1,) ‖x_{i+1} − x_i‖: ``np.linalg.norm(np.diff(pts, axis=0), axis=1)``'s
    values, without the two calls' overhead (this runs thousands of times a fit)."""
    step = pts[1:] - pts[:-1]
    return np.sqrt(np.add.reduce(step * step, axis=1))


def length(xyz: np.ndarray, closed: bool = False) -> float:
    """Total chord length Σ‖x_{i+1} − x_i‖ of a polyline (closed: with x_{n−1} → x₀), as
    a float in cloud units (pairwise summation: the same value as ``arc_length[-1]`` up
    to rounding)."""
    pts = np.vstack([xyz, xyz[:1]]) if closed else xyz
    return float(_segment_lengths(pts).sum())


def points_at(xyz: np.ndarray, u: np.ndarray | float, s: np.ndarray | None = None,
              wrap: bool = False) -> np.ndarray:
    """Points of a polyline at arc lengths ``u`` (linear between vertices).

    Parameters
    ----------
    xyz : (m, d) float64 vertices (a loop repeats its first vertex at the end).
    u : (k,) float64 arc lengths, or a scalar.
    s : (m,) its cumulative arc length (:func:`arc_length`); computed when None.
    wrap : take u modulo the length (a loop) instead of clipping it to [0, length].

    Returns
    -------
    (k, d) float64. Duplicate vertices give flat stretches of s; ``np.interp`` takes the
    first of them, so the result is still a point of the polyline.
    """
    s = arc_length(xyz) if s is None else s
    u = np.atleast_1d(np.asarray(u, dtype=np.float64))
    u = np.mod(u, s[-1]) if wrap else np.clip(u, 0.0, s[-1])
    return np.column_stack([np.interp(u, s, xyz[:, i]) for i in range(xyz.shape[1])])


def resample_polyline(
    xyz: np.ndarray, count: int | None = None, spacing: float | None = None,
    closed: bool = False, *, max_spacing: float | None = None,
) -> np.ndarray:
    """Points at equal arc-length steps along an ordered polyline.

    Parameters
    ----------
    xyz : (n, d) float64 ordered vertices, n ≥ 2 (closed: the loop closes from the last
        vertex back to the first; do not repeat the first vertex).
    count : number of output points (≥ 2). Open: both ends included, step L/(count−1).
        Closed: the seam is not doubled, step L/count.
    spacing : target step (curve units, > 0) instead of ``count``; the step is adjusted
        to divide the length exactly: count = round(L / spacing) (+1 when open).
    max_spacing : largest step (> 0) instead: count = ⌈L / max_spacing⌉ (+1 when open),
        so the points are at most ``max_spacing`` apart.

    Give exactly one of ``count``, ``spacing`` and ``max_spacing``.

    Returns
    -------
    (count, d) float64 points on the polyline (linear interpolation between vertices).

    Raises
    ------
    InputError
        Bad points, zero length, or a count/spacing out of range.
    """
    pts = as_coords(xyz, "polyline to resample", 2)
    if sum(v is not None for v in (count, spacing, max_spacing)) != 1:
        raise InputError("give exactly one of count (number of points), spacing (step) or "
                         f"max_spacing (largest step) (got count={count}, spacing={spacing}, "
                         f"max_spacing={max_spacing})")
    s = arc_length(pts, closed)
    total = s[-1]
    if total <= 0:
        raise InputError("polyline has zero length (all vertices coincide)")
    for name, step in (("spacing", spacing), ("max_spacing", max_spacing)):
        if step is not None and not step > 0:
            raise InputError(f"{name} must be > 0 (got {step})")
    if spacing is not None:
        count = max(2, round(total / spacing) + (0 if closed else 1))
    elif max_spacing is not None:
        count = max(2, int(np.ceil(total / max_spacing)) + (0 if closed else 1))
    if count is None or count < 2:
        raise InputError(f"count must be ≥ 2 (got {count})")
    verts = np.vstack([pts, pts[:1]]) if closed else pts
    u = np.linspace(0.0, total, count, endpoint=not closed)
    return points_at(verts, u, s)


def remove_consecutive_duplicates(xyz: np.ndarray, closed: bool = False,
                                  tol: float = 0.0) -> np.ndarray:
    """Indices of the vertices kept after dropping each vertex within ``tol`` of its
    predecessor (for a closed polyline also the last vertex if it repeats the first).

    Returns
    -------
    (k,) int64 sorted indices into ``xyz``.
    """
    if len(xyz) == 0:
        return np.arange(0)
    step = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
    keep = np.concatenate([[True], step > tol])
    idx = np.flatnonzero(keep)
    if closed and len(idx) > 1 and np.linalg.norm(xyz[idx[-1]] - xyz[idx[0]]) <= tol:
        idx = idx[:-1]
    return idx


def tangents(xyz: np.ndarray, closed: bool = False) -> np.ndarray:
    """(n, d) float64 unit tangents at the vertices by central differences,
    tᵢ ∝ x_{i+1} − x_{i−1} (one-sided at the ends of an open polyline, wrapped when
    closed); 0 where the neighbours coincide."""
    if closed:
        t = np.roll(xyz, -1, axis=0) - np.roll(xyz, 1, axis=0)
    else:
        t = np.gradient(xyz, axis=0)
    nrm = np.linalg.norm(t, axis=1, keepdims=True)
    return t / np.where(nrm > 0, nrm, 1.0)


def total_turning(xyz: np.ndarray, closed: bool = False) -> float:
    """The total absolute turning of a polyline (m, d), radians: the sum of the angles
    between consecutive segments (round the seam too, ``closed``; zero-length segments
    skipped) — for a finely sampled smooth curve ∫|κ| ds."""
    p = np.asarray(xyz, dtype=np.float64)
    seg = np.diff(np.vstack([p, p[:1]]) if closed else p, axis=0)
    n = np.sqrt(np.add.reduce(seg * seg, axis=1))
    t = seg[n > 0] / n[n > 0, None]
    if len(t) < 2:
        return 0.0
    nxt = np.roll(t, -1, axis=0) if closed else t[1:]
    cos = np.add.reduce((t if closed else t[:-1]) * nxt, axis=1)
    return float(np.arccos(np.clip(cos, -1.0, 1.0)).sum())


def crosses_itself(xy: np.ndarray) -> bool:
    """Whether an open 2D polyline ``xy`` (m, 2) crosses itself: two segments that are
    not neighbours along it meet at a point interior to both (the orientation test:
    each segment's ends lie strictly on opposite sides of the other's line). Touching
    or collinear overlaps do not count: an orientation within 10⁻⁹ (relative) of zero
    is collinear — the cross products of points sampled on one straight line are
    rounding noise of either sign, which read as crossings (measured: 1 of 200 random
    lines of 40 samples). Only segments whose midpoints lie within the longest
    segment's length of each other can meet (KD-tree pairs): O(m log m)."""
    p = np.asarray(xy, dtype=np.float64)
    if len(p) < 4:
        return False
    a, d = p[:-1], p[1:] - p[:-1]
    reach = float(np.sqrt(np.add.reduce(d * d, axis=1)).max())
    pairs = cKDTree(a + 0.5 * d).query_pairs(reach, output_type="ndarray")
    pairs = pairs[pairs[:, 1] - pairs[:, 0] >= 2] if len(pairs) else pairs
    if not len(pairs):
        return False
    i, j = pairs[:, 0], pairs[:, 1]

    def side(o: np.ndarray, u: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Sign of the cross product u × (q − o) per row, 0 within the tolerance."""
        w = q - o
        cross = u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0]
        tol = 1e-9 * np.sqrt(np.add.reduce(u * u, axis=1) * np.add.reduce(w * w, axis=1))
        return np.where(np.abs(cross) > tol, np.sign(cross), 0.0)

    proper = (side(a[i], d[i], a[j]) * side(a[i], d[i], a[j] + d[j]) < 0) & \
        (side(a[j], d[j], a[i]) * side(a[j], d[j], a[i] + d[i]) < 0)
    return bool(proper.any())


def doubles_back(xyz: np.ndarray, within: float, apart: float, closed: bool = False,
                 max_samples: int = 20000) -> bool:
    """Whether a polyline comes back within ``within`` of itself: two of its points
    more than ``apart`` from each other along it (round it, ``closed``: the shorter
    way, the last vertex equal to the first) lie closer than ``within``.

    The line is sampled every ``within``/2 of arc length (linear between vertices; at
    most ``max_samples`` samples, spaced wider beyond that) and the sample pairs closer
    than ``within`` are found with a KD-tree, so a return closer than ≈ 0.97·within
    is always seen. Points δ apart along a bend of radius r lie 2r·sin(δ/2r) apart, at
    a corner of angle θ between straight legs δ·sin(θ/2): with ``apart`` = 2π·r_min a
    line bending nowhere tighter than r_min ≥ within doubles back only by a full turn
    or by two legs closer than ``within`` (a line traced out and back, a spiral), and
    a corner only when sharper than 2·asin(within/apart).

    xyz : (m, d) float64 vertices; within, apart : > 0, cloud units.
    """
    p = np.asarray(xyz, dtype=np.float64)
    s = arc_length(p)
    total = float(s[-1])
    if len(p) < 2 or total <= apart:
        return False
    m = min(max_samples, int(np.ceil(2.0 * total / within)) + 1)
    u = np.linspace(0.0, total, m)
    pairs = cKDTree(points_at(p, u, s)).query_pairs(within, output_type="ndarray")
    sep = np.abs(u[pairs[:, 0]] - u[pairs[:, 1]])
    if closed:
        sep = np.minimum(sep, total - sep)
    return bool((sep > apart).any())
