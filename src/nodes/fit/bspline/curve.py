"""One smoothing B-spline through an ordered point sequence (:func:`fit_bspline`) and
points sampled on a curve at equal arc-length steps (:func:`sample_curve`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.fit.bspline.knots import (
    arc_length_parameters,
    by_index,
    control_abscissae,
    extend_ends,
    filled_knots,
    foot_parameters,
    initial_parameters,
    quantile_knots,
    spline,
    wrap,
)
from curveflow.nodes.fit.bspline.noise import local_noise, noise_and_stride
from curveflow.nodes.fit.bspline.system import Normal, design, penalty
from curveflow.nodes.geometry import arc_length, as_coords, remove_consecutive_duplicates
from curveflow.nodes.types import Curve

__all__ = ["MAX_CONTROL", "MAX_DEFAULT_CONTROL", "PILOT_POINTS", "fit_bspline", "sample_curve",
           "sample_parameters"]

MAX_DEFAULT_CONTROL = 300  # default cap on control points (the penalty sets smoothness)
MAX_CONTROL = 2000  # cap for 'auto' (each GCV trial costs O(m² p))
PILOT_POINTS = 20_000  # parameters are found on a subsample of at most this size
# σ̂ ratio (90th / 10th percentile along the sequence) from which λ is chosen by the
# heteroscedastic C_p instead of GCV: measured on 384 ordered synthetic clouds of constant
# noise (open, closed, smooth joints; 2D/3D; σ 0.003–0.03; 200–5000 points) ≤ 1.73
# (median 1.2–1.4), on 96 whose width changes 3× along them ≥ 1.81 (median 2.5–2.7)
NOISE_SPREAD = 1.8
# below this many points (10 windows of local_noise) the ratio asked grows as 1/n:
# NOISE_SPREAD · SPREAD_POINTS / n, since with fewer blocks a constant noise alone
# spreads σ̂ more (measured maxima on 72 constant-noise clouds each: 6.8, 7.8, 2.8, 2.4
# at 40, 60, 100, 150 points, against asked 9.0, 6.0, 3.6, 2.4: 2 of the 360 above; of
# 24 varying clouds at each size 3, 4, 5, 19 above)
SPREAD_POINTS = 200
MIN_SPAN_POINTS = 2  # a knot span holds at least this many points (filled_knots)


@dataclass
class _Fit:
    t: np.ndarray  # knots
    c: np.ndarray  # (m, d) distinct control points (centred)
    u: np.ndarray  # (n,) foot-point parameters of the points on the fitted curve
    dev: np.ndarray  # (n,) |x − C(u)| (≥ the point-to-curve distance)


def _fit_at(x: np.ndarray, u0: np.ndarray, length: float, m: int, p: int, closed: bool,
            smoothing: str, variance: float | np.ndarray | None,
            project: bool = True) -> _Fit:
    """Fit m control points to the points x at parameters u0 (λ by C_p with the noise
    ``variance``, σ² or (n,) σᵢ², or by GCV when None); with ``project`` also the
    points' foot points on the fit and their deviations (else u0 and NaN)."""
    span = length / (m - (0 if closed else p))  # the uniform span h
    if smoothing == "lsq" and not closed:
        t = quantile_knots(u0, m, p, length)
    else:
        t = filled_knots(u0, m, p, length, closed, MIN_SPAN_POINTS)
        m = len(t) - p - 1 - (p if closed else 0)
    pen = penalty(m, closed, abscissae=control_abscissae(t, p, closed), period=length)
    system = Normal.build(design(u0, t, p, m, closed), x, pen, closed, variance)
    c = system.solve(0.0 if smoothing == "lsq" else system.select(x.shape[1]))
    if not project:
        return _Fit(t, c, u0, np.full(len(x), np.nan))
    spl = spline(t, c, p, closed)
    u = foot_parameters(spl, x, u0, length, closed, span)
    return _Fit(t, c, u, np.linalg.norm(spl(u) - x, axis=1))


def _default_control(n: int, length: float, sigma: float, need: int) -> int:
    """min(n/4, length/(4σ)), at least p + 1, at most MAX_DEFAULT_CONTROL."""
    by_noise = length / (4.0 * sigma) if sigma > 0 else np.inf
    return int(np.clip(round(min(n / 4.0, by_noise)), need, max(need, MAX_DEFAULT_CONTROL)))


def fit_bspline(
    xyz: np.ndarray, closed: bool = False, degree: int = 3, n_control: int | None = None,
    tolerance: float | None = None, noise: float | None = None, smoothing: str = "auto",
    correct: bool = True,
) -> Curve:
    """Smoothing (or least-squares) B-spline curve through an ordered point sequence.

    Parameters
    ----------
    xyz : (n, d) float64 points in curve order, d ∈ {2, 3} (units of the cloud, m).
        Consecutive duplicates (and, closed, a last point repeating the first) are
        dropped first.
    closed : fit a periodic curve (the sequence is a loop; the start need not repeat).
    degree : spline degree p, 1–5 (3 = cubic).
    n_control : number of control points m (closed: distinct ones), ≥ p + 1; plain
        least squares also needs m ≤ the number of distinct points. Default
        clip(min(n/4, L/(4σ)), p + 1, 300), L the sequence's length, σ the noise. The
        curve can have fewer: knot spans that would hold fewer than 2 points are merged
        (step 3).
    tolerance : if given (> 0), the smallest m (doubling, then bisection, from p + 1
        up to ``n_control`` or the number of points, at most 2000 for "auto") whose
        fit keeps every point within ``tolerance`` of the curve (|x_i − C(u_i)| at the
        foot points, an upper bound of the distance). InputError when the largest m
        misses it, or when two doublings in a row shrink the deviation by < 20 %
        (it is then the points' own scatter).
    noise : σ of the scatter perpendicular to the curve per normal direction (as in
        ``synth_cloud``). Given: sets the default m and λ by C_p. Default: estimated
        (:func:`estimate_noise`) for m, and point by point (:func:`local_noise`) for
        λ (step 4).
    smoothing : "auto" — P-spline (second-difference penalty) with λ by C_p or GCV
        (step 4); "lsq" — plain least squares on m control points.
    correct : one parameter correction: fit a pilot curve (half the default m, "auto"),
        take the points' foot points on it as their parameters, then fit. Without it the
        guide-polyline parameters (step 1 below) are used directly (less accurate).

    Returns
    -------
    Curve of degree p on the domain [0, L] (parameter ≈ arc length); closed curves are
    periodic (first p control points repeated at the end, uniform periodic knots), so
    position and the first p − 1 derivatives match at the seam. ``meta["sigma"]``: the
    σ̂ of the points (``noise`` when given, else :func:`estimate_noise`'s; 0 where the
    points show no scatter), what the curve is to be held to downstream (analyze.arch).

    Notes
    -----
    Minimises Σ_i |x_i − C(u_i)|² + λ s Σ_j |Δ² P_j|² (P-spline, Eilers & Marx 1996;
    cyclic differences when closed), a discrete ∫|C''|² on uniform knots in arc length
    (where spans were merged, step 3: second divided differences of the control points
    at their abscissae, :func:`~curveflow.nodes.fit.bspline.system.penalty`).

    1. Parameters: foot points on a guide polyline of block means (block = 5 × the
       stride at which :func:`estimate_noise` finds coherent runs; open ends folding
       back by > 60° trimmed, end segments extended as rays). Chord lengths of the raw
       points would follow the noise, not the curve. Noise estimate, guide and pilot
       (step 2) use at most 20 000 evenly spread points of the sequence; the others
       start from their neighbours' parameters (by index).
    2. Correction (``correct``): the guide's corners leave parameter kinks that GCV
       reads as signal (it then under-smooths); a pilot fit on half as many control
       points is smooth, and the foot points on it (safeguarded Newton, never moving a
       point's foot farther away), mapped to arc length along the pilot, are kink-free.
       Open ends: points beyond a pilot end extend the domain by (their count / the
       point density at that end), so the ends do not shrink. One pass only: further
       project-and-refit passes lock the curve onto the noise (measured: d% drops
       1–3 points per pass on the synthetic clouds).
    3. Knots: uniform in u for "auto" and closed curves, with every span holding
       fewer than 2 points merged with its neighbours (:func:`filled_knots`): over a
       span without data a control point is held by the penalty alone, and where the
       points are nearly noise-free GCV takes λ ≈ 0, so those control points fly off
       (measured: 6× the section's size on a normal-vector-refined sparse stretch).
       Two points a span (≥ 8 under each cubic control point, ≥ 2 in each of the two
       middle spans of its support, where its basis is ≥ 1/6 on uniform knots) keep every
       control point fixed by the data; where the data are dense the knots are the
       uniform ones and the fit is unchanged. For open "lsq": halfway between
       uniform and the parameter quantiles (every span holds data).
    4. λ (:meth:`Normal.select`, grid then golden section over log λ, ≈ 30 banded
       factorisations): C_p = RSS + 2(d − 1) tr((BᵀB + λP)⁻¹BᵀΣB). Σ = σ²I when
       ``noise`` is given. Otherwise Σ = diag(σ̂ᵢ²), the noise measured along the
       sequence (:func:`local_noise`), where it varies along it: σ̂ of the noisiest
       tenth of the points ≥ 1.8 × that of the quietest tenth (``NOISE_SPREAD``, above
       the ≤ 1.73 that sampling alone gave on 384 constant-noise clouds of 200–5000
       points), × 200/n on n < 200 points (``SPREAD_POINTS``: on fewer blocks the
       ratio spreads more by sampling alone). Elsewhere GCV, edf = tr((BᵀB + λP)⁻¹BᵀB)
       exactly. GCV assumes one σ for all points: on variable-density sections, where
       the sparse stretches are also the noisy ones (far from the scanner, grazing
       incidence), its score is flat and it under-smooths the sparse stretch; C_p
       with Σ charges each point's leverage at its own noise. Where the noise is
       constant, C_p with σ̂ᵢ² ≈ C_p at the true σ ≈ GCV, but the σ̂ᵢ² of blocks at a
       change of curvature read a little high and over-smooth there (measured through
       auto.fit: −0.1 to −0.2 points of d% on average, −2.4 at worst), so GCV stays.
       Cost of the σ̂ᵢ²: +15–30 ms a fit on 400–5000 points (machine under load).

    The paper (§3.1) does not fix the curve model; the choices above are ours.
    Measured (σ = 0.02, n = 2000, ordered synthetic open / closed / ogee curves, 2D and
    3D): d% 90–94, fitted ends within 1.1σ of the true ends. Cost: O(n p) to assemble,
    O(m² p) per λ trial; 100 000 points ≈ 0.2 s.
    """
    pts = as_coords(xyz, "points to fit")
    p = int(degree)
    if not 1 <= p <= 5:
        raise InputError(f"degree must be between 1 and 5 (got {degree})")
    if smoothing not in ("auto", "lsq"):
        raise InputError(f"smoothing must be 'auto' or 'lsq' (got {smoothing!r})")
    if tolerance is not None and not tolerance > 0:
        raise InputError(f"tolerance must be > 0 (got {tolerance})")
    if noise is not None and not noise >= 0:
        raise InputError(f"noise must be ≥ 0 (got {noise})")
    pts = pts[remove_consecutive_duplicates(pts, closed)]
    n = len(pts)
    need = p + 1
    if n < need:
        raise InputError(f"a degree-{p} fit needs at least {need} distinct points "
                         f"(got {n}); lower the degree or give more points")
    top = n if smoothing == "lsq" else MAX_CONTROL
    if n_control is not None and not need <= int(n_control) <= top:
        raise InputError(f"n_control must be between {need} (degree + 1) and {top} "
                         f"{'(the number of distinct points) ' if smoothing == 'lsq' else ''}"
                         f"(got {n_control})")
    center = pts.mean(axis=0)
    x = pts - center
    # parameters (noise estimate, guide, pilot) from at most PILOT_POINTS of the points
    sub = np.unique(np.append(np.arange(0, n, -(-n // PILOT_POINTS)), n - 1))
    est_sigma, stride = noise_and_stride(x[sub]) if len(sub) >= 8 else (0.0, 1)
    sigma = est_sigma if noise is None else float(noise)
    var_sub, var = _noise_variance(x[sub], sub, n, stride, noise, smoothing)
    u, length = initial_parameters(x[sub], closed, 5 * stride)
    m_default = _default_control(n, length, sigma, need)
    if correct:
        pilot = _fit_at(x[sub], u, length, max(need, m_default // 2), p, closed, "auto",
                        var_sub)
        u = by_index(pilot.u, sub, n, length, closed)
        if len(sub) < n:  # the other points' foot points on the pilot
            span = length / (len(pilot.c) - (0 if closed else p))
            u = foot_parameters(spline(pilot.t, pilot.c, p, closed), x, u, length, closed,
                                 span, steps=2)
        u_pilot, u_end = u, length
        u, length = arc_length_parameters(pilot.t, pilot.c, p, closed, u_pilot)
        if not closed:  # points beyond the pilot's ends extend the domain (no shrinkage)
            u, length = extend_ends(spline(pilot.t, pilot.c, p, closed), x, u_pilot, u,
                                     length, u_end)
    else:
        u = by_index(u, sub, n, length, closed)
    if tolerance is None:
        m = int(n_control) if n_control is not None else m_default
        fit = _fit_at(x, u, length, m, p, closed, smoothing, var, project=False)
    else:
        fit = _search_control(
            lambda m: _fit_at(x, u, length, m, p, closed, smoothing, var), need,
            int(n_control) if n_control else min(top, n), float(tolerance))
    return Curve(fit.t, wrap(fit.c, p, closed) + center, p, closed, meta={"sigma": sigma})


def _noise_variance(x_sub: np.ndarray, sub: np.ndarray, n: int, stride: int,
                    noise: float | None, smoothing: str
                    ) -> tuple[np.ndarray | float | None, np.ndarray | float | None]:
    """C_p's noise variance for the subsample's fit and for all n points' fit: σ² of
    the given ``noise``; else σ̂ᵢ² measured along the sequence (:func:`local_noise` on
    the subsample, by index to all points) where it varies along it (the noisiest
    tenth of the points ≥ NOISE_SPREAD × the quietest tenth in σ̂, × SPREAD_POINTS / n
    on fewer than SPREAD_POINTS points); else None (GCV)."""
    if noise is not None:
        return float(noise) ** 2, float(noise) ** 2
    if smoothing != "auto" or len(x_sub) < 8:
        return None, None
    v = local_noise(x_sub, stride)
    quiet, noisy = np.percentile(v, [10.0, 90.0])
    if noisy < (NOISE_SPREAD * max(1.0, SPREAD_POINTS / len(x_sub))) ** 2 * quiet:
        return None, None
    return v, v if len(sub) == n else np.interp(np.arange(n), sub, v)


def _search_control(run: Callable[[int], _Fit], lo: int, hi: int, tol: float) -> _Fit:
    """The fit of the smallest m in [lo, hi] with max deviation ≤ tol (doubling, then
    bisection between the last failing and the first passing m). Gives up early when
    two doublings in a row shrink the max deviation by less than 20 % each: the
    deviation is then the points' own scatter, which more control points do not fix."""
    m, fail, history = lo, None, []
    while True:
        fit = run(m)
        worst = float(fit.dev.max())
        if worst <= tol:
            break
        history.append(worst)
        stalled = len(history) >= 3 and history[-1] > 0.8 * history[-2] > 0.64 * history[-3]
        if m >= hi or stalled:
            raise InputError(
                f"no fit with up to {m} control points keeps every point within "
                f"tolerance {tol:g} (max deviation {worst:.3g}"
                f"{', no longer shrinking' if stalled else ''}); the points scatter more "
                f"than that: raise tolerance or denoise first")
        fail, m = m, min(2 * m, hi)
    best, good = fit, m
    while fail is not None and good - fail > 1:
        mid = (good + fail) // 2
        trial = run(mid)
        if trial.dev.max() <= tol:
            best, good = trial, mid
        else:
            fail = mid
    return best


def sample_curve(curve: Curve, count: int | None = None,
                 spacing: float | None = None) -> np.ndarray:
    """(count, d) float64 points exactly on ``curve`` at (nearly) equal arc-length
    steps: the curve at :func:`sample_parameters`."""
    return curve.evaluate(sample_parameters(curve, count, spacing))


def sample_parameters(curve: Curve, count: int | None = None,
                      spacing: float | None = None) -> np.ndarray:
    """Parameters of points on a curve at (nearly) equal arc-length steps.

    Parameters
    ----------
    curve : the B-spline curve.
    count : number of points (≥ 2). Open: both ends included, step L/(count − 1);
        closed: the seam is not doubled, step L/count (as
        :func:`~curveflow.nodes.geometry.resample_polyline`).
    spacing : target step (curve units, > 0) instead of ``count``; the step is
        adjusted to divide the length exactly.

    Returns
    -------
    (count,) float64 increasing parameters, read off an arc-length table of 64 samples
    per knot span (relative step error ≲ 1e-6).
    """
    if (count is None) == (spacing is None):
        raise InputError("give exactly one of count (number of points) or spacing (step)")
    a, b = curve.domain
    grid = np.linspace(a, b, max(2048, 64 * len(curve.control)))
    s = arc_length(curve.evaluate(grid))
    if s[-1] <= 0:
        raise InputError("curve has zero length")
    if spacing is not None:
        if not spacing > 0:
            raise InputError(f"spacing must be > 0 (got {spacing})")
        count = max(2, round(s[-1] / spacing) + (0 if curve.closed else 1))
    if count is None or count < 2:
        raise InputError(f"count must be ≥ 2 (got {count})")
    target = np.linspace(0.0, s[-1], count, endpoint=not curve.closed)
    return np.interp(target, s, grid)
