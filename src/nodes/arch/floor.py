"""A floor under an arch: a straight line below the springings joining the jambs' feet
(a closed section through a room or corridor is walls + vault + floor), found so that
the arch models are fitted to the rest.

In the frame where "up" is +y (given, or the chord rule of
:func:`~curveflow.nodes.arch.models.chord_up`), a floor is a dense, level band of
points at the bottom of the section:

1. **Peak.** Heights are binned at 2σ̂; the floor is the lowest run of three bins
   holding at least max(10, 3 % of the points) and at least 5× the median of the
   non-empty runs (a jamb spreads its points evenly over its height; a level line puts
   them all in a band of ± 2σ̂; uniform outliers are spread thinner still).
2. **Line.** A total-least-squares line through the points of that band, refitted
   twice on the points within 4σ̂ of it.
3. **A floor, not a part of the arch**, when: the line is within 10° of level; its
   points cover at least half of the section's width, with no gap wider than 20 % of
   it (a level row of points, not the two feet of the jambs); at least 20 points and
   80 % of the others lie more than 4σ̂ above it (it is the bottom of the section, not
   a flat crown); and both of its ends have another point (a jamb's foot) within
   4σ̂ + 5 s, s the larger of the resolution and the floor's mean point spacing (a
   sparse scan's walls thin out towards the floor).

Ordered points stay ordered: without the floor's points, the sequence is rolled so
that it starts after the largest gap in the original order (a closed loop opened at
the floor; an open section whose floor is at an end keeps its order).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from curveflow.nodes.geometry.lines import fit_line
from curveflow.nodes.geometry.neighbourhood import resolution
from curveflow.nodes.primitives.pieces import Line

__all__ = ["split_floor"]

_TRUNCATE = 4.0  # σ̂: the band of a line's points
_MIN_SHARE = 0.03  # of the points, in the floor's band
_PEAK = 5.0  # × the median run of three bins
_LEVEL = np.radians(10.0)
_COVER = 0.5  # of the section's width
_GAP = 0.2  # of the section's width
_ABOVE = 0.8  # of the other points


def _rot_up(up: np.ndarray) -> np.ndarray:
    """The rotation taking ``up`` onto +y (apply as x @ R.T)."""
    u = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
    return np.array([[u[1], -u[0]], [u[0], u[1]]])


def split_floor(x: np.ndarray, sigma: float, up: np.ndarray
                ) -> tuple[np.ndarray, Line | None]:
    """(the ordered points without the floor's, the floor as a line from its left to
    its right end in the plane) — or (x, None) without a floor (module docstring).

    x : (n, 2) section points in order along the section; sigma : their σ̂ (> 0);
    up : (2,) the plane's up direction.
    """
    x = np.asarray(x, dtype=np.float64)
    n = len(x)
    rot = _rot_up(up)
    q = x @ rot.T
    y = q[:, 1]
    width = float(np.ptp(q[:, 0]))
    need = max(10, int(_MIN_SHARE * n))
    if n < 2 * need or width <= 0:
        return x, None
    b = 2.0 * sigma
    bins = int(min(np.ceil(np.ptp(y) / b) + 1, 20_000))
    counts = np.bincount(np.minimum(((y - y.min()) / b).astype(np.int64), bins - 1),
                         minlength=bins)
    run = np.convolve(counts, np.ones(3, dtype=np.int64), mode="same")
    base = float(np.median(run[run > 0]))
    peaks = np.flatnonzero((run >= need) & (run >= _PEAK * base))
    if not len(peaks):
        return x, None
    lo = y.min() + (peaks[0] - 1.5) * b
    on = (y >= lo) & (y <= lo + 3 * b)
    for _ in range(3):
        if on.sum() < need:
            return x, None
        g, t = fit_line(q[on])
        nrm = np.array([-t[1], t[0]])
        on = np.abs((q - g) @ nrm) <= _TRUNCATE * sigma
    if abs(np.arctan2(t[1], t[0]) % np.pi - np.pi / 2) < np.pi / 2 - _LEVEL:
        return x, None  # not level
    along = np.sort(q[on, 0])
    if (along[-1] - along[0] < _COVER * width or on.sum() < need
            or np.max(np.diff(along), initial=0.0) > _GAP * width):
        return x, None
    rest = ~on
    height = (q[rest] - g) @ (nrm if nrm[1] > 0 else -nrm)
    if rest.sum() < 20 or np.mean(height > _TRUNCATE * sigma) < _ABOVE:
        return x, None
    others = cKDTree(x[rest])
    spacing = max(resolution(x, sample=2000), (along[-1] - along[0]) / (len(along) - 1))
    reach = _TRUNCATE * sigma + 5.0 * spacing
    ends = np.array([g + (a - g[0]) / t[0] * t for a in (along[0], along[-1])])
    if np.any(others.query(ends @ rot)[0] > reach):
        return x, None  # no jamb's foot at an end
    kept = np.flatnonzero(rest)
    gaps = np.diff(np.r_[kept, kept[0] + n])
    start = (int(np.argmax(gaps)) + 1) % len(kept)
    floor = Line(ends[0] @ rot, ends[1] @ rot)
    return x[np.roll(kept, -start)], floor
