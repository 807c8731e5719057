"""Corners of polylines: where a polyline turns sharply, and its pieces between them.

Angular joints (paper Table 2, type 5) must stay sharp: the methods and the spline fit
cut a branch at its corners and treat each piece as an open curve ending there.
"""

from __future__ import annotations

from itertools import pairwise

import numpy as np

__all__ = ["corner_indices", "corner_pieces"]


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
    cand = np.flatnonzero(sharp > angle)
    if len(cand):  # the chord test only where a vertex turns sharply (most have none)
        cand = cand[turn(span)[cand] > angle]
    if not closed:  # a turn within `span` vertices of a free end is an end hook
        cand = cand[(cand >= span) & (cand < m - span)]
    keep: list[int] = []
    for i in cand[np.argsort(-sharp[cand])]:  # few candidates: a loop is fine here
        gap = [min(abs(i - j), m - abs(i - j)) if closed else abs(i - j) for j in keep]
        if all(g >= span for g in gap):
            keep.append(int(i))
    return np.sort(np.asarray(keep, dtype=np.int64))


def corner_pieces(line: np.ndarray, closed: bool = False, angle: float = 30.0,
                  min_vertices: int = 0) -> list[np.ndarray] | None:
    """A polyline cut at its corners (:func:`corner_indices` with ``angle``).

    Parameters
    ----------
    line : (m, d) float64 vertices (closed: do not repeat the first at the end).
    closed : the polyline is a loop.
    angle : corner threshold in degrees.
    min_vertices : polylines with fewer vertices are never cut.

    Returns
    -------
    None when there is no corner (the polyline stays whole, open or closed); otherwise
    a list of (k_i,) int64 vertex indices into ``line``, one per open piece, in order
    along the polyline; consecutive pieces share their corner vertex. A loop is cut
    into pieces from corner to corner, the last one running across the seam back to
    the first corner.
    """
    m = len(line)
    corners = corner_indices(line, closed, angle) if m >= min_vertices else []
    if len(corners) == 0:
        return None
    if closed:
        order = np.concatenate([np.roll(np.arange(m), -corners[0]), [corners[0]]])
        cuts = [0, *(corners[1:] - corners[0]), m]
    else:
        order = np.arange(m)
        cuts = [0, *corners, m - 1]
    return [order[a:b + 1] for a, b in pairwise(cuts)]
