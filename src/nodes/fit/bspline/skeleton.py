"""Splines for a whole skeleton: one B-spline per branch, cut at its corners so angular
joints stay sharp.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.fit.bspline.curve import fit_bspline, turning_control
from curveflow.nodes.geometry import (
    arc_length,
    corner_pieces,
    project_to_polyline,
    remove_consecutive_duplicates,
)
from curveflow.nodes.types import Curve

__all__ = ["fit_skeleton", "inferred_intervals"]



def _pieces(branch: np.ndarray, flags: np.ndarray, closed: bool, angle: float | None
            ) -> tuple[list[tuple[np.ndarray, np.ndarray]], bool]:
    """A branch cut at its corners: open pieces sharing the corner vertices, each with
    its segments' inferred flags (or the whole branch and its closed flag when it has
    no corner). ``flags`` (m − 1,): segment j joins vertex j to j + 1."""
    line = branch[:-1] if closed and np.array_equal(branch[0], branch[-1]) else branch
    cut = corner_pieces(line, closed, angle) if angle is not None else None
    if cut is None:
        return [(branch, flags)], closed
    # closed: segment i joins vertex i to i + 1 (mod m); a loop that does not repeat its
    # first vertex has no flag for the closing segment: measured
    wrap = np.append(flags, False) if closed and len(flags) < len(line) else flags
    return [(line[idx], wrap[idx[:-1]]) for idx in cut], False


def inferred_intervals(curve: Curve, vertices: np.ndarray, flags: np.ndarray
                       ) -> np.ndarray:
    """(k, 2) parameter intervals of ``curve`` over its inferred stretches.

    vertices : (m, d) the polyline the curve was fitted to; flags : (m − 1,) bool,
    segment j (vertex j → j + 1) inferred. Each run of inferred segments, vertices a to
    b, becomes [u_a, u_b] with u the vertices' foot parameters on the curve (projected
    onto the curve sampled at 64 points per knot span, then read off its parameter
    grid: within 1/64 span). On a closed curve a run across the seam is split there.
    """
    flags = np.asarray(flags, dtype=bool)
    if not flags.any():
        return np.empty((0, 2))
    a, b = curve.domain
    grid = np.linspace(a, b, max(2048, 64 * len(curve.control)))
    line = curve.evaluate(grid)
    s, _ = project_to_polyline(np.asarray(vertices, dtype=np.float64), line, extend=False)
    u = np.interp(s, arc_length(line), grid)
    cut = np.flatnonzero(np.diff(np.concatenate([[0], flags.astype(np.int8), [0]])))
    out = []
    for first, last in zip(cut[::2], cut[1::2]):  # segments first..last-1
        run = u[first: last + 1]
        if curve.closed:  # unwrap across the seam, then split at it
            period = b - a
            run = a + np.unwrap(run - a, period=period)
            lo, hi = float(run.min()), float(run.max())
            if hi > b:
                out += [[lo, b], [a, hi - period]]
                continue
            if lo < a:
                out += [[lo + period, b], [a, hi]]
                continue
        out.append([float(run.min()), float(run.max())])
    return np.array(out, dtype=np.float64).reshape(-1, 2)


def _snap_ends(curve: Curve, start: np.ndarray, end: np.ndarray) -> Curve:
    """Make a clamped open curve start and end exactly at two corner points (only the
    end control points move, so the change is local)."""
    ctrl = np.array(curve.control)
    ctrl[0], ctrl[-1] = start, end
    return replace(curve, control=ctrl, closed=False)


def fit_skeleton(branches: Sequence[np.ndarray], edges: np.ndarray, *, degree: int = 3,
                 corner_angle: float | None = 30.0,
                 inferred: Sequence[np.ndarray] = (), **fit: Any) -> list[Curve]:
    """One smoothing B-spline per skeleton branch, split at corners.

    Parameters
    ----------
    branches : (m_i, d) float64 ordered branch polylines (e.g. a Trend skeleton's).
    edges : (len(branches), 2) int64 node indices; a branch whose two ends are the same
        node is a closed loop (fitted periodic unless it has corners).
    degree : spline degree; a branch with fewer than degree + 1 distinct vertices gets the
        highest degree it supports (2 vertices: a line); a single-vertex branch is skipped.
    corner_angle : split branches at vertices turning more than this many degrees
        (:func:`curveflow.nodes.geometry.corner_indices`) and fit each piece,
        its ends snapped exactly onto the corner vertex, so angular joints stay sharp
        (C0 there); None = never split.
    inferred : per branch, (m_i − 1,) bool segment flags (``Skeleton.inferred``; () =
        all measured): each curve gets the parameter intervals of its inferred
        stretches (:func:`inferred_intervals`), so the exporters cut them out.
    fit : keyword arguments of :func:`fit_bspline` (n_control, tolerance, noise,
        smoothing); the branches' vertices are fitted without its outlier step
        (``outliers=False``: a method's output, not scan points). Without n_control,
        tolerance or "lsq", a piece whose default fit has fewer control points than its
        turning needs is fitted again with them (:func:`~curveflow.nodes.fit.bspline.
        curve.turning_control`: a knot span per 30° of turning, while each span keeps
        two vertices): a method's polyline holds few vertices per turn of the curve.

    Returns
    -------
    list of Curve, in branch order.
    """
    curves = []
    by_turning = fit.get("n_control") is None and fit.get("tolerance") is None and \
        fit.get("smoothing", "auto") == "auto"
    for i, (whole, (a, b)) in enumerate(zip(branches, edges)):
        whole = np.asarray(whole)
        flags = np.asarray(inferred[i], dtype=bool) if len(inferred) else \
            np.zeros(max(len(whole) - 1, 0), dtype=bool)
        pieces, closed = _pieces(whole, flags, bool(a == b), corner_angle)
        for branch, piece_flags in pieces:
            distinct = len(remove_consecutive_duplicates(branch, closed))
            if distinct < 2:
                continue  # a single-vertex branch (a dot) carries no curve
            try:
                p = min(degree, distinct - 1)
                c = fit_bspline(branch, closed=closed, degree=p, outliers=False, **fit)
                m = turning_control(c, distinct) if by_turning else None
                if m is not None:
                    c = fit_bspline(branch, closed=closed, degree=p, outliers=False,
                                    **{**fit, "n_control": m})
            except InputError as err:
                raise InputError(f"skeleton branch {i}: {err}") from err
            if len(pieces) > 1:
                c = _snap_ends(c, branch[0], branch[-1])
            if piece_flags.any():
                c = replace(c, inferred=inferred_intervals(c, branch, piece_flags))
            curves.append(c)
    if not curves:
        raise InputError("the skeleton has no branch with two distinct vertices (nothing "
                         "to fit); check the method before it")
    return curves
