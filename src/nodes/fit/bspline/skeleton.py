"""Splines for a whole skeleton: one B-spline per branch, cut at its corners so angular
joints stay sharp.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.fit.bspline.curve import fit_bspline
from curveflow.nodes.geometry import corner_pieces, remove_consecutive_duplicates
from curveflow.nodes.types import Curve

__all__ = ["fit_skeleton"]



def _pieces(branch: np.ndarray, closed: bool, angle: float | None
            ) -> tuple[list[np.ndarray], bool]:
    """A branch cut at its corners: open pieces sharing the corner vertices (or the
    whole branch and its closed flag when it has no corner)."""
    line = branch[:-1] if closed and np.array_equal(branch[0], branch[-1]) else branch
    cut = corner_pieces(line, closed, angle) if angle is not None else None
    if cut is None:
        return [branch], closed
    return [line[idx] for idx in cut], False


def _snap_ends(curve: Curve, start: np.ndarray, end: np.ndarray) -> Curve:
    """Make a clamped open curve start and end exactly at two corner points (only the
    end control points move, so the change is local)."""
    ctrl = np.array(curve.control)
    ctrl[0], ctrl[-1] = start, end
    return Curve(curve.knots, ctrl, curve.degree, False, curve.frame)


def fit_skeleton(branches: Sequence[np.ndarray], edges: np.ndarray, *, degree: int = 3,
                 corner_angle: float | None = 30.0, **fit: Any) -> list[Curve]:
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
    fit : keyword arguments of :func:`fit_bspline` (n_control, tolerance, noise,
        smoothing).

    Returns
    -------
    list of Curve, in branch order.
    """
    curves = []
    for i, (whole, (a, b)) in enumerate(zip(branches, edges)):
        pieces, closed = _pieces(np.asarray(whole), bool(a == b), corner_angle)
        for branch in pieces:
            distinct = len(remove_consecutive_duplicates(branch, closed))
            if distinct < 2:
                continue  # a single-vertex branch (a dot) carries no curve
            try:
                c = fit_bspline(branch, closed=closed, degree=min(degree, distinct - 1), **fit)
            except InputError as err:
                raise InputError(f"skeleton branch {i}: {err}") from err
            if len(pieces) > 1:
                c = _snap_ends(c, branch[0], branch[-1])
            curves.append(c)
    if not curves:
        raise InputError("the skeleton has no branch with two distinct vertices (nothing "
                         "to fit); check the method before it")
    return curves
