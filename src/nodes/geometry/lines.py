"""Straight lines: principal-axis fits and least-squares intersections.

A line is a point g on it and a unit direction t, both ``(d,)`` float64 (cloud units).
The methods fit them to the ends of branches (to extrapolate free ends, to place
junctions and corners where the branches' end lines meet).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from curveflow.nodes.geometry.polyline import arc_length

__all__ = ["end_line", "end_stretch", "fit_end_line", "fit_line", "line_coordinates",
           "line_normal_equations", "meet_lines"]


def fit_line(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Total-least-squares line of ``pts`` (k, d), k ≥ 2: (centroid g, unit direction t),
    t the principal axis (first right singular vector of pts − g; its sign is
    arbitrary)."""
    g = pts.mean(axis=0)
    return g, np.linalg.svd(pts - g, full_matrices=False)[2][0]


def line_coordinates(x: np.ndarray, g: np.ndarray, t: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Coordinates of points ``x`` (q, d) relative to lines through ``g`` with unit
    direction ``t`` (each (d,) for one line, or (q, d) for a line per point):
    along s = (x − g)·t, (q,), and the offset across the line
    (x − g) − s·t, (q, d), perpendicular to t; its norm is the point's distance
    from the line, g + s·t its foot point (cloud units)."""
    rel = x - g
    s = np.einsum("...d,...d->...", rel, t)
    return s, rel - s[..., None] * t


def end_stretch(line: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Indices of the vertices of an open polyline ``line`` (m, d) that its first end's
    line is fitted to: those whose arc distance from the first vertex is in [lo, hi]
    and > 0 (the end vertex itself is left out: free ends tend to hook); with fewer than
    two there, those within (0, hi], else the second and third vertex (fewer when m < 3).
    """
    a = arc_length(np.asarray(line, dtype=np.float64))
    sel = (a >= lo) & (a <= hi) & (a > 0)
    if sel.sum() < 2:
        sel = (a > 0) & (a <= hi)
        if sel.sum() < 2:
            sel[1:3] = True
    return np.flatnonzero(sel)


def fit_end_line(line: np.ndarray, stretch: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The principal-axis line of the vertices ``line[stretch]`` (at least two), as
    (centroid g, unit direction u) with u pointing out of the polyline, from its
    interior towards its first vertex ``line[0]``."""
    g, u = fit_line(line[stretch])
    return g, (u if u @ (line[0] - g) >= 0 else -u)


def end_line(line: np.ndarray, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray] | None:
    """The line fitted to an open polyline's first end: :func:`fit_end_line` over its
    :func:`end_stretch` ``(lo, hi)``; None for a polyline of fewer than three vertices.
    """
    y = np.asarray(line, dtype=np.float64)
    stretch = end_stretch(y, lo, hi)
    return fit_end_line(y, stretch) if len(stretch) >= 2 else None


def line_normal_equations(points: Sequence[np.ndarray], dirs: Sequence[np.ndarray], dim: int,
                          prior: np.ndarray | None = None, weight: float = 0.0
                          ) -> tuple[np.ndarray, np.ndarray]:
    """Normal equations M x = b of argmin_x Σᵢ ‖(I − tᵢtᵢᵀ)(x − gᵢ)‖² + w‖x − prior‖².

    Parameters
    ----------
    points, dirs : the lines, gᵢ and unit tᵢ, each (d,) float64.
    dim : d.
    prior, weight : optional pull w ≥ 0 towards ``prior`` (d,): it fixes x along the
        directions the lines leave free (parallel lines).

    Returns
    -------
    M : (d, d) float64, w·I + Σ (I − tᵢtᵢᵀ); b : (d,) float64, w·prior + Σ (I − tᵢtᵢᵀ) gᵢ.
    """
    eye = np.eye(dim)
    M = weight * eye
    b = weight * prior if prior is not None else np.zeros(dim)
    for g, t in zip(points, dirs):
        P = eye - np.outer(t, t)
        M += P
        b += P @ g
    return M, b


def meet_lines(points: Sequence[np.ndarray], dirs: Sequence[np.ndarray], *,
               prior: np.ndarray | None = None, weight: float = 0.0,
               min_angle: float | None = None) -> np.ndarray | None:
    """The least-squares intersection of lines (gᵢ, tᵢ), see :func:`line_normal_equations`.

    ``min_angle`` (degrees): None when there are fewer than two lines or they are too
    close to parallel — the smallest eigenvalue of Σ (I − tᵢtᵢᵀ) below 1 − cos(min_angle)
    (for two lines at angle θ that eigenvalue is 1 − cos θ). Without ``min_angle`` the
    system is solved as it is (give a ``prior`` with ``weight`` > 0 when the lines may be
    parallel).

    Returns
    -------
    (d,) float64 intersection, or None (see ``min_angle``).
    """
    dim = len(prior) if prior is not None else len(dirs[0])
    M, b = line_normal_equations(points, dirs, dim, prior, weight)
    if min_angle is not None and (
            len(points) < 2 or np.linalg.eigvalsh(M)[0] < 1.0 - math.cos(math.radians(min_angle))):
        return None
    return np.linalg.solve(M, b)
