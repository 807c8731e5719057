"""Parameters and knots: where each point sits along the curve (foot points on a guide,
then on a pilot fit, mapped to arc length) and the knot vectors on that parameter.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import BSpline, CubicHermiteSpline

from curveflow.graph.errors import InputError
from curveflow.nodes.geometry import arc_length, project_to_polyline, remove_consecutive_duplicates

__all__ = ["arc_length_parameters", "block_reduce", "by_index", "control_abscissae",
           "extend_ends", "filled_knots", "foot_parameters", "guide_polyline",
           "initial_parameters", "quantile_knots", "spline", "uniform_knots", "wrap"]

_GAUSS5 = np.polynomial.legendre.leggauss(5)  # nodes, weights of arc_length_parameters

_NEWTON_STEPS = 3  # safeguarded Newton steps per foot-point projection


def initial_parameters(x: np.ndarray, closed: bool, block: int) -> tuple[np.ndarray, float]:
    """Arc-length parameters of the points' foot points on a coarse guide polyline.

    The guide is the polyline of the means of ``block`` consecutive points: on a dense
    noisy sequence the raw chords zig-zag across the noise band (their sum grows with
    σ, not with the curve), while block means are ≈ σ/√block off the curve and
    ≈ block·spacing apart. Open ends: the end segments are extended as rays, so points
    beyond the first / last block mean get parameters outside the guide, and the
    extreme data projections fix the curve's ends (no end shrinkage).

    Returns (u, length): open u ∈ [0, length], closed u ∈ [0, length) (the period).
    """
    guide = guide_polyline(x, closed, block)
    if len(guide) < 2 or arc_length(guide, closed)[-1] <= 0:
        raise InputError("the points to fit span zero length (all points coincide)")
    s, _ = project_to_polyline(x, guide, closed=closed, extend=not closed, k=2)
    if closed:
        return s, float(arc_length(guide, True)[-1])
    s = s - s.min()
    if s.max() <= 0:
        raise InputError("the points to fit span zero length (all points coincide)")
    return s, float(s.max())


def guide_polyline(x: np.ndarray, closed: bool, block: int) -> np.ndarray:
    """The polyline of the means of ``block`` consecutive points of x (n, d)
    (:func:`block_reduce`); consecutive duplicates dropped, open ends folding back
    trimmed (:func:`_trim_folds`). block = 1: the points themselves."""
    starts, guide = block_reduce(x, block)
    if len(starts) == len(x):
        return x
    guide = guide[remove_consecutive_duplicates(guide, closed)]
    return guide if closed else _trim_folds(guide)


def block_reduce(x: np.ndarray, block: int, median: bool = False
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(starts (b,), values (b, d)): x (n, d) cut into b = ⌊n/block⌋ runs of ⌊n/b⌋ or
    ⌈n/b⌉ consecutive points (block clipped to [1, n/8]; run k starts at starts[k]) and
    the mean of each (``median``: the coordinate-wise median of its first ⌊n/b⌋
    points, which a minority of spikes among them does not move)."""
    n = len(x)
    block = int(min(max(block, 1), max(1, n // 8)))
    if block == 1:
        return np.arange(n), x
    starts = np.linspace(0, n, n // block + 1).astype(np.int64)[:-1]
    counts = np.diff(np.append(starts, n))
    if not median:
        return starts, np.add.reduceat(x, starts, axis=0) / counts[:, None]
    # the median of the first counts.min() points of each run (a run holds one more at most)
    return starts, np.median(x[starts[:, None] + np.arange(counts.min())], axis=1)


def _trim_folds(guide: np.ndarray) -> np.ndarray:
    """Drop end vertices of an open guide polyline where it folds back (turns by more
    than 60°): a sequence ordered from a noisy band is often shuffled near its ends,
    and a folded last segment would send the end ray back into the curve."""
    lo, hi = 0, len(guide)

    def cos(a: int, b: int, c: int) -> float:
        u, v = guide[b] - guide[a], guide[c] - guide[b]
        return float(u @ v) / max(float(np.linalg.norm(u) * np.linalg.norm(v)), 1e-300)

    while hi - lo > 3 and cos(hi - 3, hi - 2, hi - 1) < 0.5:
        hi -= 1
    while hi - lo > 3 and cos(lo, lo + 1, lo + 2) < 0.5:
        lo += 1
    return guide[lo:hi]


def extend_ends(spl: BSpline, x: np.ndarray, u: np.ndarray, s: np.ndarray,
                 length: float, u_end: float) -> tuple[np.ndarray, float]:
    """Open curve: extend the arc-length parameters s past an end of ``spl`` where
    points lie beyond it (their foot point is the end, u = 0 or u_end).

    The shortfall is estimated from how many points lie beyond, k, and the point
    density next to the end, ρ (points per length over the last 5 % of the curve):
    Δ = k / ρ; those points move up to Δ past the end along the end tangent. (The
    farthest point alone would be a noisy estimate: the end would then rest on a
    single point.) Returns (s shifted to start at 0, new length)."""
    s = s.copy()
    window = 0.05 * length
    for at, sign, base in ((0.0, -1.0, 0.0), (u_end, 1.0, length)):
        hit = u == at
        near = np.abs(s - base) <= window
        if not hit.any() or near.sum() <= hit.sum():
            continue
        delta = hit.sum() * window / (near.sum() - hit.sum())
        tan = spl(np.array([at]), 1)[0]
        tan = tan / max(float(np.linalg.norm(tan)), 1e-300)
        beyond = np.clip(sign * ((x[hit] - spl(np.array([at]))[0]) @ tan), 0.0, delta)
        s[hit] = base + sign * beyond
    s -= s.min()
    return s, float(s.max())


def uniform_knots(m: int, p: int, length: float, closed: bool) -> np.ndarray:
    """Uniform knots on [0, length]: clamped (open) or periodic with period length."""
    if closed:
        return np.arange(-p, m + p + 1, dtype=np.float64) * (length / m)
    inner = np.linspace(0.0, length, m - p + 1)
    return np.concatenate([np.zeros(p), inner, np.full(p, length)])


def filled_knots(u: np.ndarray, m: int, p: int, length: float, closed: bool,
                 min_points: int) -> np.ndarray:
    """The :func:`uniform_knots` of m control points with every span that holds fewer
    than ``min_points`` of the parameters u merged with the spans after it (the last
    run with the spans before it), so every knot span holds at least that many points.

    Why: in a span without data a control point is held by the penalty alone, and when
    the data there are nearly noise-free GCV picks λ ≈ 0; the few points in the span's
    neighbours then set control points whose basis functions barely reach them, which
    fly off and the curve loops out to them (measured: a normal-vector-refined section
    with a sparse stretch, 12 empty spans of 97, control points 6× the section's size
    away). Merged spans are whole multiples of the uniform span h, so where the data are
    dense the knots are the uniform ones. On a span k·h wide the second-difference
    penalty weighs the curvature about k³ times more than on one of width h: the curve
    is held stiffer where the data are sparse, which is what they can support.

    Returns the knot vector (clamped open, or periodic with period ``length``); its
    number of control points, len(t) − p − 1 (closed: len(t) − 2p − 1 distinct), is
    ≤ m. A closed loop whose merged spans would number fewer than p + 1 keeps the
    uniform knots (too few points for the rule; the penalty then holds the curve)."""
    spans = m if closed else m - p
    grid = np.linspace(0.0, length, spans + 1)
    if min_points <= 0 or spans <= 1:
        return uniform_knots(m, p, length, closed)
    counts = np.bincount(np.clip((np.asarray(u) * (spans / length)).astype(np.int64),
                                 0, spans - 1), minlength=spans)
    keep, held = [0], 0
    for k in range(spans):  # a loop over spans (≤ 2000), not over points
        held += int(counts[k])
        if held >= min_points and k + 1 < spans:
            keep.append(k + 1)
            held = 0
    if held < min_points and len(keep) > 1:  # the last run joins the span before it
        keep.pop()
    if len(keep) == spans:  # nothing merged
        return uniform_knots(m, p, length, closed)
    breaks = np.append(grid[keep], length)
    if not closed:
        return np.concatenate([np.zeros(p), breaks, np.full(p, length)])
    if len(breaks) - 1 < p + 1:
        return uniform_knots(m, p, length, closed)
    return np.concatenate([breaks[-p - 1:-1] - length, breaks, breaks[1:p + 1] + length])


def control_abscissae(t: np.ndarray, p: int, closed: bool) -> np.ndarray:
    """(m,) positions of the control points on the parameter: Greville abscissae
    ξ_j = (t_{j+1} + … + t_{j+p})/p, for an open curve of the knots with the clamped ends
    replaced by a continuation of the end spans (so uniform knots give equally spaced
    ξ, and :func:`~curveflow.nodes.fit.bspline.system.penalty` is the plain difference
    penalty there). Closed: of the periodic knots, the m distinct control points."""
    if closed:
        m = len(t) - 2 * p - 1
        ext = t
    else:
        m = len(t) - p - 1
        inner = t[p:len(t) - p]
        steps = np.arange(p, 0, -1, dtype=np.float64)
        ext = np.concatenate([inner[0] - (inner[1] - inner[0]) * steps, inner,
                              inner[-1] + (inner[-1] - inner[-2]) * steps[::-1]])
    return np.convolve(ext[1:m + p], np.ones(p) / p, mode="valid")


def quantile_knots(u: np.ndarray, m: int, p: int, length: float) -> np.ndarray:
    """Clamped knots halfway between uniform and the parameter quantiles: each span
    holds at least about half its share of the points (least squares needs data under
    every control point), while the random gaps of the quantiles, whose wide spans
    would dominate the error of a noise-free fit, are halved."""
    spans = m - p
    levels = np.linspace(0.0, 1.0, spans + 1)
    inner = 0.5 * (np.quantile(u, levels) + levels * length)
    inner[0], inner[-1] = 0.0, length  # exactly, so every parameter is inside the domain
    return np.concatenate([np.zeros(p), inner, np.full(p, length)])


def wrap(c: np.ndarray, p: int, closed: bool) -> np.ndarray:
    """Control points in scipy's convention (periodic: the first p repeated at the end)."""
    return np.vstack([c, c[:p]]) if closed else c


def spline(t: np.ndarray, c: np.ndarray, p: int, closed: bool) -> BSpline:
    return BSpline(t, wrap(c, p, closed), p, extrapolate="periodic" if closed else True)


def foot_parameters(spl: BSpline, x: np.ndarray, u: np.ndarray, length: float,
                     closed: bool, span: float, steps: int = _NEWTON_STEPS) -> np.ndarray:
    """Parameters of the points' foot points on ``spl``, by safeguarded Newton steps on
    g(u) = (C(u) − x)·C'(u) = 0 from ``u``: each step is capped at one knot span and
    kept only where it brings the point closer to the curve (so it never diverges).
    Open curves: parameters stay in [0, length]; closed: taken mod length."""
    d1 = spl.derivative(1)
    d2 = spl.derivative(2) if spl.k >= 2 else None
    res = spl(u) - x
    dist2 = (res * res).sum(axis=1)
    for _ in range(steps):
        t1 = d1(u)
        g = (res * t1).sum(axis=1)
        h = (t1 * t1).sum(axis=1) + ((res * d2(u)).sum(axis=1) if d2 is not None else 0.0)
        h = np.where(h > 1e-300, h, (t1 * t1).sum(axis=1) + 1e-300)  # Gauss–Newton fallback
        new = u - np.clip(g / h, -span, span)
        new = np.mod(new, length) if closed else np.clip(new, 0.0, length)
        res_new = spl(new) - x
        d_new = (res_new * res_new).sum(axis=1)
        better = d_new < dist2
        u = np.where(better, new, u)
        res = np.where(better[:, None], res_new, res)
        dist2 = np.where(better, d_new, dist2)
    return u


def arc_length_parameters(t: np.ndarray, c: np.ndarray, p: int, closed: bool,
                           u: np.ndarray) -> tuple[np.ndarray, float]:
    """Parameters u on the spline (t, c, p) mapped to arc length along it.

    s(u) = ∫|C'| by 5-point Gauss–Legendre on 16 sub-intervals per knot span (the
    integrand is smooth inside a span), interpolated by the cubic Hermite spline
    through (u_k, s_k, |C'(u_k)|): O(h⁴)-accurate and smooth, so the parameter map
    adds no kinks for the final fit to follow. Returns (s, length)."""
    d1 = spline(t, c, p, closed).derivative(1)
    knots = np.unique(t[p:len(t) - p])
    sub = knots[:-1, None] + np.diff(knots)[:, None] * (np.arange(16) / 16.0)
    grid = np.append(sub.reshape(-1), knots[-1])
    xg, wg = _GAUSS5
    half = 0.5 * np.diff(grid)
    q = (grid[:-1] + half)[:, None] + half[:, None] * xg
    speed = np.linalg.norm(d1(q.reshape(-1)), axis=1).reshape(q.shape)
    s = np.concatenate([[0.0], np.cumsum(half * (speed @ wg))])
    if s[-1] <= 0:
        raise InputError("the points to fit span zero length (all points coincide)")
    smap = CubicHermiteSpline(grid, s, np.linalg.norm(d1(grid), axis=1))
    s_u = np.clip(smap(u), 0.0, s[-1])
    if closed:
        s_u = np.where(s_u >= s[-1], 0.0, s_u)
    return s_u, float(s[-1])


def by_index(u_sub: np.ndarray, sub: np.ndarray, n: int, length: float,
              closed: bool) -> np.ndarray:
    """Parameters of all n points interpolated by sequence index from those of the
    points ``sub`` (closed: unwrapped across the seam first, then taken mod length)."""
    if len(sub) == n:
        return u_sub
    if closed:
        u = np.interp(np.arange(n), sub, np.unwrap(u_sub, period=length))
        return np.mod(u, length)
    return np.interp(np.arange(n), sub, u_sub)
