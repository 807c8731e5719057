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
from curveflow.nodes.fit.bspline.noise import SPIKE_RESIDUAL, local_noise, noise_and_stride
from curveflow.nodes.fit.bspline.outliers import detached_ends, guide_distances
from curveflow.nodes.fit.bspline.system import Normal, design, penalty
from curveflow.nodes.geometry import (
    CHI_MEDIAN,
    arc_length,
    as_coords,
    remove_consecutive_duplicates,
    total_turning,
)
from curveflow.nodes.types import Curve

__all__ = ["MAX_CONTROL", "MAX_DEFAULT_CONTROL", "PILOT_POINTS", "SPAN_TURN", "fit_bspline",
           "sample_curve", "sample_parameters", "turning_control"]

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
#: a knot span of a method's output curve turns by at most this many degrees where its
#: vertices allow (:func:`turning_control`). A least-squares cubic follows a circular
#: arc to 6.5·10⁻⁴ R with spans of 45° (1.4·10⁻² R with 90°), but not a jump of
#: curvature inside a span, where an ogee's arcs meet each other or a line: with 45°
#: spans a Trend ogee at σ = 0.03 (fresh shape 94584) kept waves 0.013 high between its
#: knots, d% 76.8 against its skeleton's 86.5; 84.7 with 30° (10 control points; on
#: 360 fresh clouds d% +0.38, 2 worse by > 1 point: docs/results.md, "Knot spans of 30°")
SPAN_TURN = 30.0
_TURN_SAMPLES = 512  # samples of a curve its turning is measured on (≤ 0.5° a step here)
OUTLIER_SIGMAS = 4.0  # farther than this × σ̂ᵢ from the curve: an outlier (as fit.primitives)
OUTLIER_ROUNDS = 2  # refits on the inliers after the first fit of the points kept
# plain σ̂ / σ̂ without the blocks' spikes above which a sequence has spikes: on clean
# clouds the two are equal but at a block where the quadratic misfits (measured 0.97 / 0.94
# at a pointed arch's apex), with spikes 1.10–1.63 at 3 %, 1.4–29.6 at 10 %
SPIKE_INFLATION = 1.2


@dataclass
class _Fit:
    t: np.ndarray  # knots
    c: np.ndarray  # (m, d) distinct control points (centred)
    u: np.ndarray  # (n,) foot-point parameters of the points on the fitted curve
    dev: np.ndarray  # (n,) |x − C(u)| (≥ the point-to-curve distance)
    lev: np.ndarray | None = None  # (n,) the points' leverages (Normal.leverage)


def _fit_at(x: np.ndarray, u0: np.ndarray, length: float, m: int, p: int, closed: bool,
            smoothing: str, variance: float | np.ndarray | None,
            project: bool = True, leverage: bool = False) -> _Fit:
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
    b = design(u0, t, p, m, closed)
    system = Normal.build(b, x, pen, closed, variance)
    lam = 0.0 if smoothing == "lsq" else system.select(x.shape[1])
    c = system.solve(lam)
    lev = system.leverage(lam, b) if leverage else None
    if not project:
        return _Fit(t, c, u0, np.full(len(x), np.nan), lev)
    spl = spline(t, c, p, closed)
    u = foot_parameters(spl, x, u0, length, closed, span)
    return _Fit(t, c, u, np.linalg.norm(spl(u) - x, axis=1), lev)


def turning_control(curve: Curve, n_points: int) -> int | None:
    """The control points (distinct ones, as ``n_control`` counts them) a refit of
    ``curve`` needs so that each of its knot spans turns by at most :data:`SPAN_TURN`:
    ⌈Θ / 30°⌉ spans, Θ the curve's total turning ∫|κ| ds (from 512 samples), so
    ⌈Θ / 30°⌉ + p control points open and ⌈Θ / 30°⌉ closed; at most
    ``n_points`` / :data:`MIN_SPAN_POINTS` (two points a span). None when the curve has
    that many already, or its points hold no more.

    :func:`fit_bspline`'s default m = min(n/4, L/(4σ)) assumes points that are many per
    turn of the curve. A method's output polyline (a Trend skeleton's vertices, one
    every 0.4·r) has few: at σ = 0.04 an ogee's 25 vertices gave 6 control points, two
    knot spans of ≈ 100° each across its arcs, and the spline cut them (d% 84.5 of the
    skeleton → 60.5; ``docs/results.md``). Θ read off the fit at the default m turns
    no less than the points do where it cut the arcs (their end directions stay), and
    its smoothness keeps the vertices' jitter out of Θ.
    """
    p, closed = curve.degree, curve.closed
    m = len(curve.control) - (p if closed else 0)
    spans = int(np.ceil(np.degrees(total_turning(curve.sample(_TURN_SAMPLES), closed))
                        / SPAN_TURN))
    need = spans if closed else spans + p
    top = n_points // MIN_SPAN_POINTS
    if need <= m or top <= m:
        return None
    return min(need, top)


def _default_control(n: int, length: float, sigma: float, need: int) -> int:
    """min(n/4, length/(4σ)), at least p + 1, at most MAX_DEFAULT_CONTROL."""
    by_noise = length / (4.0 * sigma) if sigma > 0 else np.inf
    return int(np.clip(round(min(n / 4.0, by_noise)), need, max(need, MAX_DEFAULT_CONTROL)))


def fit_bspline(
    xyz: np.ndarray, closed: bool = False, degree: int = 3, n_control: int | None = None,
    tolerance: float | None = None, noise: float | None = None, smoothing: str = "auto",
    correct: bool = True, outliers: bool = True,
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
    outliers : leave spikes out of the fit (step 5). False: fit every point, as for the
        vertices of a method's output polyline (:func:`~curveflow.nodes.fit.bspline.
        skeleton.fit_skeleton`), which are not scan points: they are smoothed and
        thinned, so their scatter about a median guide is not the Gaussian one the
        spike test reads (measured: on the Gravity skeleton of the study's open/3D
        cell, step 5 left out end vertices and cost 2.1 points of coverage).

    Returns
    -------
    Curve of degree p on the domain [0, L] (parameter ≈ arc length); closed curves are
    periodic (first p control points repeated at the end, uniform periodic knots), so
    position and the first p − 1 derivatives match at the seam. ``meta["sigma"]``: the
    σ̂ of the points (``noise`` when given, else :func:`estimate_noise`'s, without the
    spikes where the sequence has some, step 5; 0 where the points show no scatter),
    what the curve is to be held to downstream (analyze.arch); ``meta["outliers"]``:
    the number of points left out as spikes.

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

    5. Outliers (spikes: points the scan put off the curve, anywhere along the
       sequence). A point farther than 6σ̂ᵢ (``SPIKE_RESIDUAL``, as
       :func:`~curveflow.nodes.fit.bspline.noise.block_scatter`) from the median guide
       where it sits in the sequence (:func:`~curveflow.nodes.fit.bspline.outliers.
       guide_distances`), or a plain σ̂ above 1.2 × the σ̂ without the blocks' spikes
       (``SPIKE_INFLATION``: many spikes inflate σ̂ᵢ until none is 6σ̂ᵢ out), says the
       sequence has spikes; Gaussian scatter reaches 6σ for ~10⁻⁹ of its points, so a
       clean sequence is fitted as in steps 1–4, bitwise.
       With spikes, σ̂, the stride and σ̂ᵢ are measured again, without the blocks'
       spikes (``drop_spikes``) and of the points within 4σ̂ᵢ of the guide
       (``OUTLIER_SIGMAS``, fit.primitives' rule), and the guide test repeated with
       them; steps 1–4 run on the points within 4σ̂ᵢ, then every point is tested
       against that curve by its deleted residual and the inliers refitted
       (:func:`_without_outliers`, at most 2 refits); on an open curve the points
       beyond a gap of 20 × the end's spacing at an end are left out too (a spike past
       the end is near the guide's end ray, and the fit through it has leverage ≈ 1
       there). Each fit of the inliers sets its own ends (steps 1–2), so the curve
       covers the inliers' ends; ``meta["outliers"]`` counts the points left out.
       Measured on 300 fresh ordered clouds (82940–82999: open, closed, ogee,
       variable density; 2D/3D; 400–5000 points; σ 0.005–0.03)
       with 1–10 % uniform spikes: mean d% −131 → 88 (236 of 240 better by > 1 point,
       none worse), coverage 69 → 89; the same clouds without spikes bitwise as before.
       Cost on a clean sequence: the guide test and the second σ̂, ≈ 1 ms on 400 points.
       The end-gap test and the place test of the blocks' spikes (:func:`~curveflow.
       nodes.fit.bspline.noise.block_scatter`), on 400 fresh spiked clouds of the same
       kinds (83540–83599, 83700–83739; 1–10 %): mean d% 88.6 → 89.6, 23 better by
       > 1 point, 4 worse (variable density, σ̂ᵢ read differently: −1.0 to −3.2); open
       ends farther than 3σ from the true ones 24 → 14; without spikes bitwise.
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
    sigma, stride, v = _measure_noise(x, noise, smoothing, drop_spikes=False)
    z = _spike_scores(x, closed, sigma, stride, v) if outliers else np.zeros(n)
    if (z > SPIKE_RESIDUAL).any() or (outliers and noise is None and _inflated(x, sigma)):
        # the noise again without the blocks' spikes, of the points off no guide
        inliers = np.flatnonzero(z <= OUTLIER_SIGMAS)
        sigma, stride, v = _measure_noise(x[inliers], noise, smoothing, drop_spikes=True)
        v = None if v is None else np.interp(np.arange(n), inliers, v)
        z = _spike_scores(x, closed, sigma, stride, v)
    setup = _Setup(closed, p, smoothing, correct, n_control, tolerance, sigma, stride,
                   _noise_variance(v, _spread(n), noise, smoothing))
    if (z > SPIKE_RESIDUAL).any():
        keep, fit = _without_outliers(x, z <= OUTLIER_SIGMAS, setup,
                                      np.sqrt(v) if v is not None else sigma)
    else:
        keep, fit = np.ones(n, dtype=bool), _fit_sequence(x, setup)
    return Curve(fit.t, wrap(fit.c, p, closed) + center, p, closed,
                 meta={"sigma": sigma, "outliers": int(n - keep.sum())})


def _measure_noise(x: np.ndarray, noise: float | None, smoothing: str, drop_spikes: bool
                   ) -> tuple[float, int, np.ndarray | None]:
    """σ (the given ``noise``, else :func:`noise_and_stride`'s σ̂), the stride at which
    blocks follow the sequence (in points of the subsample of at most PILOT_POINTS that
    both are measured on) and, for "auto" without ``noise``, the (n,) σ̂ᵢ² of every
    point (:func:`_local_variance`), of the ordered points x (n, d); with
    ``drop_spikes``, the blocks' spikes left out of both (:func:`~curveflow.nodes.fit.
    bspline.noise.block_scatter`)."""
    sub = _spread(len(x))
    if len(sub) < 8:
        return (0.0 if noise is None else float(noise)), 1, None
    est, stride = noise_and_stride(x[sub], drop_spikes=drop_spikes)
    if noise is not None:
        return float(noise), stride, None
    if smoothing != "auto":
        return est, stride, None
    return est, stride, _local_variance(x, sub, stride, drop_spikes)


def _inflated(x: np.ndarray, sigma: float) -> bool:
    """Do spikes inflate the plain σ̂ of x: is it more than SPIKE_INFLATION × the σ̂ of
    the blocks without their spikes (:func:`noise_and_stride`, ``drop_spikes``)? With
    many spikes (above ≈ 3 %, where most blocks hold one) the plain σ̂ᵢ grow with them
    and the guide test, read in those units, misses them (measured: 10 % on an ogee
    at σ = 0.005, σ̂ 0.035 and σ̂ᵢ 0.12, no point beyond 6σ̂ᵢ)."""
    sub = _spread(len(x))
    return sigma > 0 and len(sub) >= 8 and \
        sigma > SPIKE_INFLATION * noise_and_stride(x[sub], drop_spikes=True)[0]


def _spike_scores(x: np.ndarray, closed: bool, sigma: float, stride: int,
                  v: np.ndarray | None) -> np.ndarray:
    """(n,) each point's distance from the median guide where it sits in the sequence
    (:func:`guide_distances`, runs of 5 × the stride, in points of x), in units of its
    σ̂ᵢ (of σ where ``v`` is None). Zeros when σ = 0, or when the median score is above
    twice that of Gaussian scatter (the χ_{d−1} median): the points then lie off the
    guide by more than their noise (exact or nearly noise-free points, whose σ̂ is
    round-off, against the guide's own chord error), which says nothing of spikes."""
    n, d = x.shape
    if not sigma > 0:
        return np.zeros(n)
    sub = _spread(n)
    step = int(sub[1] - sub[0]) if len(sub) > 1 else 1
    level = np.sqrt(v) if v is not None else sigma
    z = guide_distances(x, closed, 5 * stride * step) / np.maximum(level, 1e-300)
    return z if np.median(z) <= 2.0 * CHI_MEDIAN[d - 1] else np.zeros(n)


def _spread(n: int) -> np.ndarray:
    """Indices of at most PILOT_POINTS evenly spread points of n, the last included."""
    return np.unique(np.append(np.arange(0, n, -(-n // PILOT_POINTS)), n - 1))


@dataclass(frozen=True)
class _Setup:
    """What the fit of the sequence, or of its inliers, is asked and what was measured
    on all its points: σ̂, the stride at which blocks follow the sequence, and C_p's
    noise variance (σ², (n,) σ̂ᵢ² of every point, or None for GCV)."""

    closed: bool
    p: int
    smoothing: str
    correct: bool
    n_control: int | None
    tolerance: float | None
    sigma: float
    stride: int
    variance: float | np.ndarray | None


def _fit_sequence(x: np.ndarray, setup: _Setup, keep: np.ndarray | None = None,
                  leverage: bool = False) -> _Fit:
    """The fit of the (centred) points x, or of x[keep] (steps 1–4 of
    :func:`fit_bspline`); its ``u`` the parameters of those points (and with
    ``leverage`` their leverages)."""
    var = setup.variance
    if keep is not None:
        x = x[keep]
        var = var[keep] if isinstance(var, np.ndarray) else var
    closed, p, smoothing = setup.closed, setup.p, setup.smoothing
    n, need = len(x), setup.p + 1
    sub = _spread(n)
    var_sub = var[sub] if isinstance(var, np.ndarray) else var
    u, length = initial_parameters(x[sub], closed, 5 * setup.stride)
    m_default = _default_control(n, length, setup.sigma, need)
    if setup.correct:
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
    m = int(setup.n_control) if setup.n_control is not None else m_default
    if smoothing == "lsq":  # at most one control point a point (the inliers: fewer)
        m = min(m, n)
    if setup.tolerance is None:
        return _fit_at(x, u, length, m, p, closed, smoothing, var, project=False,
                       leverage=leverage)
    return _search_control(
        lambda m: _fit_at(x, u, length, m, p, closed, smoothing, var, leverage=leverage), need,
        m if setup.n_control else n if smoothing == "lsq" else min(MAX_CONTROL, n),
        float(setup.tolerance))


def _without_outliers(x: np.ndarray, keep: np.ndarray, setup: _Setup,
                      level: np.ndarray | float) -> tuple[np.ndarray, _Fit]:
    """The fit of the inliers of x (n, d) and their (n,) mask, from ``keep`` (the points
    within OUTLIER_SIGMAS σ̂ᵢ of the median guide, :func:`guide_distances`) and the
    points' noise σ̂ᵢ ``level`` ((n,) or one value).

    Fit the points kept; then test every point against that curve C: its distance
    e_i = |x_i − C(u_i)| (foot point by safeguarded Newton from its neighbours'
    parameters), for a point in the fit its deleted residual d_i = e_i / (1 − h_i),
    h_i its leverage (:meth:`~curveflow.nodes.fit.bspline.system.Normal.leverage`; at
    fixed parameters, d_i is its distance from the fit of the others, so a point the
    curve bends out to, at an end or in a sparse stretch, is not judged by a curve it
    made), for a point left out d_i = e_i. A point with d_i > OUTLIER_SIGMAS · σ̂ᵢ is
    an outlier, every other an inlier (a point wrongly left out comes back), except
    that on an open curve a point left out whose foot point is an end of the curve
    stays out (beyond the ends there is no curve to measure it by, and one such point
    back in would extend the curve to itself); and, on an open curve, the inliers cut
    off from the rest at an end, their foot points beyond a gap of more than 20 × the
    end's spacing (:func:`~curveflow.nodes.fit.bspline.outliers.detached_ends`), are
    outliers: a spike just past an end, near the end's extension, is near the guide
    (its end segments extended as rays) and is fitted with leverage ≈ 1, so the curve
    is drawn out to it and its deleted residual is small. Refit while the inliers
    change, at most OUTLIER_ROUNDS times; an inlier set of fewer than half the points
    (the curve does not follow the points: no spikes) is not taken."""
    p, closed = setup.p, setup.closed
    fit = _fit_sequence(x, setup, keep, leverage=True)
    for _ in range(OUTLIER_ROUNDS):
        length = float(fit.t[len(fit.t) - p - 1] - fit.t[p])
        spl = spline(fit.t, fit.c, p, closed)
        u = by_index(fit.u, np.flatnonzero(keep), len(x), length, closed)
        u = foot_parameters(spl, x, u, length, closed,
                            length / (len(fit.c) - (0 if closed else p)))
        d = np.linalg.norm(spl(u) - x, axis=1)
        d[keep] /= np.maximum(1.0 - fit.lev, 1e-12)  # the fit without the point
        new = d <= OUTLIER_SIGMAS * level
        if not closed:  # no curve beyond its ends to hold a point left out there to
            new &= keep | ((u > 0.0) & (u < length))
            inl = np.flatnonzero(new)
            new[inl[detached_ends(u[inl])]] = False
        if np.array_equal(new, keep) or new.sum() < max(len(x) // 2, p + 1):
            break
        keep = new
        fit = _fit_sequence(x, setup, keep, leverage=True)
    return keep, fit


def _local_variance(x: np.ndarray, sub: np.ndarray, stride: int, drop_spikes: bool
                    ) -> np.ndarray:
    """(n,) σ̂ᵢ² of every point of x (n, d): the :func:`local_noise` of the points
    ``sub``, by index to the others."""
    v = local_noise(x[sub], stride, drop_spikes=drop_spikes)
    return v if len(sub) == len(x) else np.interp(np.arange(len(x)), sub, v)


def _noise_variance(v: np.ndarray | None, sub: np.ndarray, noise: float | None,
                    smoothing: str) -> np.ndarray | float | None:
    """C_p's noise variance: σ² of the given ``noise``; else the points' σ̂ᵢ² ``v`` (n,)
    where the noise varies along the sequence (the noisiest tenth of the points ``sub``
    it was measured on ≥ NOISE_SPREAD × the quietest tenth in σ̂, × SPREAD_POINTS / n
    on fewer than SPREAD_POINTS of them); else None (GCV)."""
    if noise is not None:
        return float(noise) ** 2
    if smoothing != "auto" or v is None:
        return None
    quiet, noisy = np.percentile(v[sub], [10.0, 90.0])
    if noisy < (NOISE_SPREAD * max(1.0, SPREAD_POINTS / len(sub))) ** 2 * quiet:
        return None
    return v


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
