"""Outliers found before the segmentation, so that they cannot create pieces.

A spike outlier d away from the curve adds (d/σ̂)² to the residual of any segment
holding it, far more than the ln n per parameter a split costs: a least-squares
segmentation (:func:`~curveflow.nodes.primitives.segment.segment_sequence`) then cuts
the section round every outlier (3 % of uniform outliers made ~50 pieces of a
three-piece arch, and the chain fit of those never finished). The criterion must count
inliers only, so the inliers are found first, by alternating

1. segment the points still held to be inliers (BIC against σ̂, as in the final
   segmentation);
2. fit every segment robustly (:func:`~curveflow.nodes.primitives.models.fit_piece`:
   RANSAC start with inlier threshold 3σ̂, orthogonal-distance refinement on its
   inliers), so that the segment's line or circle follows its majority, not its
   outliers;
3. measure every input point — those left out before too — against the robust piece
   of its stretch of the sequence (not a neighbouring one: a spike that fell near
   the next piece would cut the sequence there): a point farther than ``trim``·σ̂
   (4σ̂) is an outlier, one within it an inlier again;

until the inliers stop changing (at most ``rounds`` times; a point at a cut may go out
and back in as the cut moves: on such a cycle the union of the two is kept). After
steps 0 and 3, an end of the sequence cut off from the other inliers by a gap wider
than MIN_PIECE_SIGMAS σ̂ and 10 × the median step between inliers, with fewer than
``min_points`` points beyond it (too few to carry a piece of their own), is left out
too: otherwise the end piece is drawn on across the gap to a stray point that happens
to lie near its extension
(unordered clouds put in order end with such strays: measured, a jamb drawn 16σ̂ too
long). With Gaussian noise a
point beyond 4σ̂ is a 6 × 10⁻⁵ event, so the clean points are kept; the next
segmentation, of the inliers alone, finds the pieces the curve is made of. Each round
costs one segmentation (vectorised, O(M²) candidate segments) and one RANSAC fit per
segment, far less than a chain fit of the spurious pieces.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import median_filter

from curveflow.nodes.geometry import length
from curveflow.nodes.primitives.models import fit_piece
from curveflow.nodes.primitives.segment import MIN_PIECE_SIGMAS, Segment, segment_sequence

__all__ = ["RobustSegmentation", "local_distances", "robust_segmentation"]

_MIN_WINDOW = 15


@dataclass(frozen=True)
class RobustSegmentation:
    """inliers: (n,) bool mask of the input points; segments: the segmentation of
    ``x[inliers]`` (indices into the inliers); rounds: segmentations made; first:
    the number of segments of the first segmentation (all the points)."""

    inliers: np.ndarray
    segments: list[Segment]
    rounds: int
    first: int


def _line_distance(x: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(n,) distance of each x[i] to the line through p[i] and q[i] (all (n, 2); to
    p[i] where q[i] = p[i])."""
    d = q - p
    norm = np.linalg.norm(d, axis=1)
    rel = x - p
    across = np.abs(rel[:, 0] * d[:, 1] - rel[:, 1] * d[:, 0]) / np.maximum(norm, 1e-300)
    return np.where(norm > 0, across, np.linalg.norm(rel, axis=1))


def local_distances(x: np.ndarray, sigma: float) -> np.ndarray:
    """(n,) distance of every ordered point x (n, 2) to the running median of its
    neighbours (step 0 of the module docstring). The window: w points spanning
    MIN_PIECE_SIGMAS·σ̂ of curve length (the points per length measured on a first
    median polyline of n/100-point windows, which outliers do not lengthen), at least
    15, at most n/4."""
    n = len(x)
    w0 = max(_MIN_WINDOW, n // 100) | 1
    rough = median_filter(x, size=(w0, 1), mode="mirror")[:: max(w0 // 2, 1)]
    per_length = n / max(length(rough), 1e-300)
    w = int(np.clip(np.ceil(MIN_PIECE_SIGMAS * sigma * per_length), _MIN_WINDOW,
                    max(_MIN_WINDOW, n // 4))) | 1
    med = median_filter(x, size=(w, 1), mode="mirror")
    a = min(max(w // 4, 1), (n - 1) // 2)
    lo = np.clip(np.arange(n) - a, 0, n - 1 - 2 * a)  # near an end: the nearest full chord
    return _line_distance(x, med[lo], med[lo + 2 * a])


def _piece_distances(x: np.ndarray, idx: np.ndarray, segs: list[Segment], sigma: float,
                     kinds: tuple[str, ...], seed: int) -> np.ndarray:
    """(n,) distance of every point of x to the robust fit of its stretch; ``idx``
    maps the segmented points (the current inliers) to x."""
    n = len(x)
    # stretch k of x runs from the first point of segment k to the first of segment k + 1
    cuts = np.array([0, *(int(idx[s.start]) for s in segs[1:]), n])
    d = np.full(n, np.inf)
    for k, s in enumerate(segs):
        part = x[idx[s.start:s.stop]]
        try:
            piece = fit_piece(s.kind, part, sigma, seed).piece
        except (ValueError, np.linalg.LinAlgError):
            other = "line" if s.kind == "arc" and "line" in kinds else None
            piece = fit_piece(other, part, sigma, seed).piece if other else None
        if piece is None:
            continue
        lo, hi = cuts[k], cuts[k + 1]
        d[lo:hi] = piece.foot(x[lo:hi])[1]
    return np.where(np.isfinite(d), d, 0.0)  # no piece fitted near it: kept


def _trim_ends(x: np.ndarray, keep: np.ndarray, sigma: float, min_points: int
               ) -> np.ndarray:
    """``keep`` without the short end runs cut off by a gap (see the module docstring)."""
    idx = np.flatnonzero(keep)
    if len(idx) < 4 * min_points:
        return keep
    steps = np.linalg.norm(np.diff(x[idx], axis=0), axis=1)
    wide = steps > max(10.0 * float(np.median(steps)), MIN_PIECE_SIGMAS * sigma)
    out = keep.copy()
    head = np.flatnonzero(wide[:min_points - 1])
    if len(head):
        out[idx[: head[-1] + 1]] = False
    tail = np.flatnonzero(wide[len(steps) - (min_points - 1):])
    if len(tail):
        out[idx[len(steps) - (min_points - 1) + tail[0] + 1:]] = False
    return out


def robust_segmentation(x: np.ndarray, sigma: float, kinds: tuple[str, ...] = ("line", "arc"),
                        seed: int = 0, trim: float = 4.0, rounds: int = 4,
                        min_points: int = 8) -> RobustSegmentation:
    """The inliers of ordered points x (n, 2) and the BIC segmentation of them alone
    (see the module docstring).

    Parameters
    ----------
    x : (n, 2) float64 ordered points, outliers included.
    sigma : noise σ̂ > 0 (units of x).
    kinds : piece kinds of the segmentation, a subset of ``("line", "arc")``.
    seed : seed of the RANSAC starts.
    trim : a point farther than ``trim``·σ̂ from its stretch's robust piece is an outlier.
    rounds : the most segmentations made.
    min_points : the fewest inliers kept (fewer: every point is kept).
    """
    n = len(x)
    keep = _trim_ends(x, local_distances(x, sigma) <= trim * sigma, sigma, min_points)
    if keep.sum() < max(min_points, 16):
        keep = np.ones(n, dtype=bool)
    first = None
    seen = {keep.tobytes()}
    made = rounds
    for r in range(1, rounds + 1):
        idx = np.flatnonzero(keep)
        segs = segment_sequence(x[idx], sigma, kinds=kinds)
        if first is None:
            first = len(segs)
        new = _trim_ends(x, _piece_distances(x, idx, segs, sigma, kinds, seed)
                         <= trim * sigma, sigma, min_points)
        if new.sum() < max(min_points, 2 * 8) or np.array_equal(new, keep):
            return RobustSegmentation(keep, segs, r, first)
        if new.tobytes() in seen:  # a cycle: a point at a cut goes out and back in
            keep, made = keep | new, r
            break
        seen.add(new.tobytes())
        keep = new
    idx = np.flatnonzero(keep)
    segs = segment_sequence(x[idx], sigma, kinds=kinds)
    return RobustSegmentation(keep, segs, made + 1, int(first or len(segs)))
