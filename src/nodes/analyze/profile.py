"""Along a cloud's main path: corners, turning legs (inflections), density and width.

Steps 6–8 of :mod:`curveflow.nodes.analyze.cloud` (see its docstring for the pipeline
and the thresholds). All lengths are in cloud units, angles in degrees.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from curveflow.nodes.fit.bspline.knots import initial_parameters
from curveflow.nodes.geometry import (
    arc_length,
    moving_average,
    project_to_polyline,
    resample_polyline,
)
from curveflow.nodes.geometry.scale import sorted_median

__all__ = ["Corner", "Density", "Organisation", "Profile", "corner_profile", "order_feet",
           "organisation", "path_profile"]

CORNER_DEG = 65.0
CORNER_PSI = 0.12
LEG_DEG = 30.0
ORDERED_STEP = 5.0  # organised: median consecutive step ≤ 5 × the local spacing …
ORDERED_CROSSINGS = 1  # … and each probe of the main path crossed once (one pass)
_PROBES = 9  # at 10 %, 20 %, … 90 % of the main path
_BAND = 2.0  # probe dead band: ± 2 × max(σ̂, resolution)
_PASS_RUN = 5  # a pass of the order: a run of ≥ 3 points (a 5-point running median)
_STRAY = 2.0  # a stored point out of its run by more than 2 dead bands is out of the order
_MAX_ORDER_POINTS = 200_000
_ORDER_SPAN = (1.0, 99.0)  # percentiles of the positions along an open order


@dataclass(frozen=True)
class Density:
    """Point density and band width along the main path, in 6–20 bins of equal arc
    length: ``density_cv`` = √max(CV² − 1/mean, 0) of the counts (the Poisson part
    removed), ``density_cv_raw`` their CV, ``density_ratio`` = 90th / 10th percentile
    count, ``width_cv`` = CV of the per-bin RMS distance to the path."""

    density_cv: float
    density_cv_raw: float
    density_ratio: float
    width_cv: float
    bins: int

    def to_json(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass(frozen=True)
class Organisation:
    """Does the stored order follow the curve (Table 3, 1 a/b)?

    consecutive_ratio : median distance between consecutive stored points / the local
        spacing max(resolution, σ̂, L/n).
    crossings : median over probes at 10 %, 20 %, … 90 % of the main path of how often
        the stored sequence, projected onto the path, passes the probe (with a dead band
        of ± 2 max(σ̂, resolution), so noise does not count, and a pass a run of ≥ 3
        points, so a stray does not either: :func:`_probe_crossings`): 1 for one pass
        along the curve, 2k − 1 for k scan lines each sweeping the whole section, many
        for a zig-zag.
    organised : consecutive_ratio ≤ 5 and crossings ≤ 1.
    strays : (min(n, 200 000),) bool over the stored points looked at: in an organised
        order, those out of it — their foot farther along the path than _STRAY = 2 dead
        bands (4 max(σ̂, resolution)) from their run's (:func:`_order_runs`); all False
        when the order is not organised.
    """

    organised: bool
    consecutive_ratio: float
    crossings: float
    strays: np.ndarray

    def to_json(self) -> dict[str, Any]:
        return {"organised": self.organised, "consecutive_ratio": self.consecutive_ratio,
                "order_crossings": self.crossings}


@dataclass(frozen=True)
class Corner:
    """A sharp corner of the main path: vertex ``index`` of the resampled path, its
    ``position`` ((d,) float64), corner angle θ (``angle_deg``) and side ``curvedness``
    ψ."""

    index: int
    angle_deg: float
    curvedness: float
    position: np.ndarray

    def to_json(self) -> dict[str, Any]:
        return {"index": self.index, "angle_deg": self.angle_deg,
                "curvedness": self.curvedness, "position": self.position.tolist()}


@dataclass(frozen=True)
class Profile:
    """What the main path shows: the corner scale a, the corners, the monotone turning
    legs (signed degrees; two or more = the curvature changes sign) and the density."""

    corner_scale: float
    corners: tuple[Corner, ...]
    legs: tuple[float, ...]
    density: Density


def _chord_angle(p: np.ndarray, i0: np.ndarray, i1: np.ndarray, j0: np.ndarray,
                 j1: np.ndarray) -> np.ndarray:
    """Angle (rad) between chords p[i1] − p[i0] and p[j1] − p[j0] (index arrays)."""
    u, v = p[i1] - p[i0], p[j1] - p[j0]
    cos = np.einsum("ij,ij->i", u, v) / np.maximum(
        np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1), 1e-300)
    return np.arccos(np.clip(cos, -1.0, 1.0))


def corner_profile(p: np.ndarray, step: float, a: float, blur: float, closed: bool
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Corner angle and side curvedness along a resampled path.

    For vertex i, with k = a/step and b = blur/step: the *corner angle* θ(i) between
    the side chords [i − k, i − b] and [i + b, i + k] (the blurred zone ±b around i
    left out), and the *curvedness* ψ(i) = the larger turning angle within one side
    chord (between its two halves), relative to θ(i). A corner has straight sides
    (ψ ≈ 0); an arc of radius ρ gives ψ ≈ (k − b) / (2 (k + b)).

    Returns (m,) θ in degrees (NaN where the window leaves an open path) and (m,) ψ.
    """
    m = len(p)
    k = max(3, round(a / step))
    b = int(np.clip(round(blur / step), 1, k - 2))
    mid = (k + b) // 2
    i = np.arange(m)
    idx = [i - k, i - mid, i - b, i + b, i + mid, i + k]
    if closed:
        idx = [j % m for j in idx]
        ok = np.ones(m, bool)
    else:
        ok = (i - k >= 0) & (i + k < m)
    sel = [j[ok] for j in idx]
    th = np.full(m, np.nan)
    psi = np.full(m, np.nan)
    theta = _chord_angle(p, sel[0], sel[2], sel[3], sel[5])
    left = _chord_angle(p, sel[0], sel[1], sel[1], sel[2])
    right = _chord_angle(p, sel[3], sel[4], sel[4], sel[5])
    th[ok] = np.rad2deg(theta)
    psi[ok] = np.maximum(left, right) / np.maximum(theta, 1e-9)
    return th, psi


def _corners(p: np.ndarray, step: float, a: float, blur: float, closed: bool
             ) -> list[tuple[int, float, float]]:
    """(index, θ in degrees, ψ) of the corners: the peaks θ ≥ 65° (one per ±a window,
    strongest first) whose sides are straight (ψ ≤ 0.12)."""
    th, psi = corner_profile(p, step, a, blur, closed)
    k = max(3, round(a / step))
    found: list[tuple[int, float, float]] = []
    taken = np.zeros(len(p), bool)
    for i in np.argsort(-np.nan_to_num(th, nan=-1.0)):
        if not th[i] >= CORNER_DEG:
            break
        if taken[i]:
            continue
        taken[max(0, i - k):i + k + 1] = True
        if psi[i] <= CORNER_PSI:
            found.append((int(i), float(th[i]), float(psi[i])))
    return found


def _signed_turning(p: np.ndarray, k: int) -> np.ndarray:
    """(m,) cumulative signed tangent direction (degrees) along an open path.

    Tangents are chords over ±k steps; each step's turn is signed by its binormal
    t_i × t_{i+1} against the dominant binormal (2D: the plane normal), so in 3D the
    sign flips where the curve starts bending the other way (an inflection).
    """
    tan = p[2 * k:] - p[: -2 * k] if len(p) > 2 * k + 2 else np.diff(p, axis=0)
    tan = tan / np.maximum(np.linalg.norm(tan, axis=1, keepdims=True), 1e-300)
    t0, t1 = tan[:-1], tan[1:]
    turn = np.arccos(np.clip(np.einsum("ij,ij->i", t0, t1), -1.0, 1.0))
    if p.shape[1] == 2:
        sign = np.sign(t0[:, 0] * t1[:, 1] - t0[:, 1] * t1[:, 0])
    else:
        b = np.cross(t0, t1)
        ref = np.linalg.eigh(b.T @ b)[1][:, -1]
        sign = np.sign(b @ ref)
    return np.rad2deg(np.concatenate([[0.0], np.cumsum(sign * turn)]))


def _legs(p: np.ndarray, step: float, a: float, closed: bool) -> list[float]:
    """Monotone legs (signed degrees, each ≥ LEG_DEG) of the signed tangent direction:
    a zig-zag filter with amplitude LEG_DEG over :func:`_signed_turning`."""
    if closed or len(p) < 8:
        return []
    phi = _signed_turning(p, max(1, round(0.5 * a / step)))
    legs: list[float] = []
    pivot = hi = lo = phi[0]
    trend = 0
    for v in phi[1:]:
        hi, lo = max(hi, v), min(lo, v)
        if trend >= 0 and v <= hi - LEG_DEG:
            if hi - pivot >= LEG_DEG:
                legs.append(float(hi - pivot))
            pivot, trend, lo = hi, -1, v
        elif trend <= 0 and v >= lo + LEG_DEG:
            if pivot - lo >= LEG_DEG:
                legs.append(float(lo - pivot))
            pivot, trend, hi = lo, 1, v
    last = (hi - pivot) if trend >= 0 else (lo - pivot)
    if abs(last) >= LEG_DEG:
        legs.append(float(last))
    return legs


def _bin_cv(s: np.ndarray, start: float, length: float, closed: bool, r: float
            ) -> tuple[np.ndarray, np.ndarray, int]:
    """Bin index of each arc length ``s`` among nb = clip(length / 3R, 6, 20) bins of
    equal length over [start, start + length] (open: its 5 %–95 %, the ends left out),
    the mask of those inside a bin, and nb."""
    nb = int(np.clip(length / (3.0 * r), 6, 20))
    lo, hi = (0.0, length) if closed else (0.05 * length, 0.95 * length)
    b = np.searchsorted(start + np.linspace(lo, hi, nb + 1), s, side="right") - 1
    return b, (b >= 0) & (b < nb), nb


def _count_cv(b: np.ndarray, ok: np.ndarray, nb: int) -> tuple[float, float, float]:
    """Density CV with the Poisson part removed, the raw CV and the 90th/10th percentile
    ratio of the bin counts."""
    counts = np.bincount(b[ok], minlength=nb).astype(float)
    mean = float(counts.mean())
    cv = float(counts.std() / mean) if mean > 0 else 0.0
    excess = float(np.sqrt(max(cv**2 - 1.0 / max(mean, 1e-300), 0.0)))
    return excess, cv, float(np.percentile(counts, 90) / max(np.percentile(counts, 10), 1.0))


def sequence_positions(seq: np.ndarray, closed: bool, sigma: float, length: float
                       ) -> np.ndarray:
    """(n,) arc length of each point of an ordered noisy sequence ``seq`` (n, d) along
    the curve it samples: its foot on the polyline of the means of b consecutive points
    (:func:`~curveflow.nodes.fit.bspline.knots.initial_parameters`; raw chords zig-zag
    across the noise band).

    A chord between block means Δ = bL/n apart (L = ``length``, n points) is lengthened
    by their noise σ̂/√b by ≈ 1 + σ̂²n²/(b³L²); b = (10 σ̂ n / L)^(2/3) keeps that below
    1 % (the rule of :func:`~curveflow.nodes.primitives.segment.sequence_length`)."""
    n = len(seq)
    b = round((10.0 * sigma * n / max(length, 1e-300)) ** (2.0 / 3.0))
    return initial_parameters(seq, closed, max(1, b))[0]


def _density(x: np.ndarray, path: np.ndarray, closed: bool, r: float,
             order: tuple[np.ndarray, float] | None = None) -> Density:
    """Density and width along the main path; with ``order`` = (the inliers in their
    stored order, σ̂), the density along the order instead (:func:`sequence_positions`;
    an open sequence between its 1st and 99th percentile position, as a few outliers
    within T of the skeleton may be stored before its start or after its end):
    the stored order of an ordered section runs over the whole curve, where the main path
    misses the stretches too sparse for the skeleton (the sparse end of a variable-density
    section: the bins along the path never see it)."""
    s, dist = project_to_polyline(x, path, closed=closed, extend=False)
    length = float(arc_length(path, closed)[-1])
    b, ok, nb = _bin_cv(s, 0.0, length, closed, r)
    sq = np.bincount(b[ok], weights=dist[ok] ** 2, minlength=nb)
    counts = np.bincount(b[ok], minlength=nb)
    width = np.sqrt(sq / np.maximum(counts, 1))
    wcv = float(width.std() / width.mean()) if width.mean() > 0 else 0.0
    if order is not None:
        seq, sigma = order
        pos = sequence_positions(seq, closed, sigma, length)
        lo, hi = (0.0, float(pos.max())) if closed else np.percentile(pos, _ORDER_SPAN)
        b, ok, nb = _bin_cv(pos, float(lo), float(hi - lo), closed, r)
    excess, cv, ratio = _count_cv(b, ok, nb)
    return Density(excess, cv, ratio, wcv, nb)


def path_profile(xi: np.ndarray, main: np.ndarray, closed: bool, r: float,
                 junctions: bool, order: tuple[np.ndarray, float] | None = None) -> Profile:
    """The profile of the main path ``main`` ((m, d) float64) of the inlier cloud ``xi``
    at band radius R = ``r``: the path is resampled at R/4 and smoothed, the corner scale
    is a = clip(3R, 0.05 ℓ, 0.12 ℓ) (ℓ its length); corners and legs are looked for only
    without ``junctions`` (a branching network's arms meet at angles that are no
    corners)."""
    step = r / 4.0
    count = max(int(arc_length(main, closed)[-1] / step), 4)
    p = moving_average(resample_polyline(main, count, closed=closed), 2, closed, ends="edge")
    main_len = float(arc_length(p, closed)[-1])
    a = float(np.clip(3.0 * r, 0.05 * main_len, 0.12 * main_len))
    corners = _corners(p, step, a, r, closed) if not junctions else []
    legs = _legs(p, step, a, closed) if not junctions else []
    return Profile(a, tuple(Corner(i, th, psi, p[i]) for i, th, psi in corners), tuple(legs),
                   _density(xi, main, closed, r, order))


def _probe_crossings(s: np.ndarray, probes: np.ndarray, band: float, period: float | None
                     ) -> np.ndarray:
    """(p,) times the sequence of arc lengths ``s`` passes each probe, counted with a
    dead band ± ``band`` (a pass goes from below p − band to above p + band or back).
    With a ``period`` (a loop), ``s`` is unwrapped first and every level p + k·period
    counts: k laps pass each probe k times. A pass is a run of ≥ 3 points
    (:func:`_order_runs`): a stray out of the order and back is none."""
    return _crossings(_order_runs(_unwrapped(s, period))[1], probes, band, period)


def _unwrapped(s: np.ndarray, period: float | None) -> np.ndarray:
    """Arc lengths ``s`` along a loop of length ``period`` unwrapped (each step the
    shorter way round), so laps add up; ``s`` itself on an open path (None)."""
    if period is None:
        return s
    ds = np.diff(s)
    ds = (ds + period / 2) % period - period / 2
    return s[0] + np.concatenate([[0.0], np.cumsum(ds)])


def _order_runs(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The runs of a sequence of (unwrapped) arc lengths ``s`` (n,): (n,) each point's
    distance |s − run| from its run, and (n,) the run, the running median of ``s`` over
    _PASS_RUN = 5 consecutive points (the ends repeated), which leaves every run of 3
    or more points and takes out excursions of 1 or 2.

    A stray the outlier test kept (near the band, its foot anywhere along the path) is
    such an excursion: out to its foot and back counted two passes of every probe
    between, and a few of them made a section in curve order read as unorganised
    (fresh ordered sections, five kinds × 2D/3D × σ 0.3/1/3 % of the length, seeds
    88200–88202, with 2 % uniform outliers: 46 of 90, now none; with 8 %: 75 of 90,
    now 8). A scan line sweeps the section in a run of many points and still counts."""
    if len(s) < _PASS_RUN:
        return np.zeros(len(s)), s
    h = _PASS_RUN // 2
    run = sorted_median(sliding_window_view(np.pad(s, h, mode="edge"), _PASS_RUN))
    return np.abs(s - run), run


def _crossings(s: np.ndarray, probes: np.ndarray, band: float, period: float | None
               ) -> np.ndarray:
    """:func:`_probe_crossings` of the runs ``s`` (unwrapped)."""
    out = np.zeros(len(probes))
    for i, p in enumerate(probes):
        q = s - p
        if period is None:
            side = q[np.abs(q) > band] > 0
        else:
            frac = q - period * np.round(q / period)
            side = np.floor(q[np.abs(frac) > band] / period)
        out[i] = np.abs(np.diff(side.astype(np.float64))).sum() if len(side) > 1 else 0.0
    return out


def order_feet(x: np.ndarray, main: np.ndarray, closed: bool) -> np.ndarray:
    """(min(n, 200 000),) arc lengths of the feet on the path ``main`` (m, d) of the
    first 200 000 points of ``x`` (n, d): what :func:`organisation` reads."""
    return project_to_polyline(x[:_MAX_ORDER_POINTS], main, closed=closed)[0]


def grown_feet(x: np.ndarray, before: np.ndarray, after: np.ndarray, feet: np.ndarray,
               main: np.ndarray, closed: bool) -> np.ndarray:
    """:func:`order_feet` of ``x[after]`` from ``feet``, those of ``x[before]`` (``before``
    ⊆ ``after``, (n,) bool masks over x): only the added points are projected (a foot
    is its own point's; the same values as projecting them all)."""
    idx = np.flatnonzero(after)
    if len(idx) > _MAX_ORDER_POINTS:
        return order_feet(x[idx], main, closed)
    was = before[idx]
    out = np.empty(len(idx))
    out[was] = feet
    out[~was] = order_feet(x[idx[~was]], main, closed)
    return out


def organisation(x: np.ndarray, main: np.ndarray, closed: bool, resolution: float,
                 sigma: float, length: float, feet: np.ndarray | None = None
                 ) -> Organisation:
    """How the stored order of the inliers ``x`` ((n, d) float64, as stored) runs along
    the main path ``main`` of a skeleton of length ``length`` (see
    :class:`Organisation`; the first 200 000 points are looked at: ``feet``, the arc
    lengths of their feet on ``main`` (:func:`order_feet`) when the caller has them).

    A scan section whose points come in scan-line order has small consecutive steps but
    sweeps the curve once per scan line (or zig-zags across it), so the step test alone
    took it for ordered; the probe crossings tell it apart. A path whose ends are within
    a quarter of its length is treated as a loop here (a loop the skeleton left open),
    which cannot hide a second pass.
    """
    n = len(x)
    local = max(resolution, sigma, length / max(n, 1))
    consec = float(sorted_median(np.linalg.norm(np.diff(x, axis=0), axis=1))) if n > 1 else 0.0
    s = order_feet(x, main, closed) if feet is None else feet
    total = float(arc_length(main, closed)[-1])
    gap = 0.0 if closed else float(np.linalg.norm(main[-1] - main[0]))
    period = total + gap if closed or gap <= 0.25 * total else None
    probes = np.linspace(0.1, 0.9, _PROBES) * total
    band = _BAND * max(sigma, resolution)
    off, run = _order_runs(_unwrapped(s, period))
    cross = float(np.median(_crossings(run, probes, band, period)))
    ordered = consec <= ORDERED_STEP * local and cross <= ORDERED_CROSSINGS
    return Organisation(bool(ordered), consec / local, cross,
                        off > _STRAY * band if ordered else np.zeros(len(s), dtype=bool))
