"""Each arch type's own constrained geometric model, fitted to section points by
orthogonal distance, and the choice among them by BIC against the measured noise σ̂.

**Models.** Every model is an arch in its own frame (springings at (∓w, 0), crown on
x = 0, the constructions of :mod:`~curveflow.nodes.arch.shapes`) plus a *jamb ray*
running straight down from each springing, placed in the plane by a pose: the
springing line's midpoint t and the tilt θ (world = R(θ)·local + t, so "up" is
(−sin θ, cos θ)). The parameters are p = (t_x, t_y, θ, w, shape…):

================ ===================================== ================ ====
model            shape parameters                      types            k
================ ===================================== ================ ====
semicircular     —                                     semicircular     4
circle           rise/w                                segmental (< 1), 5
                                                       horseshoe (> 1)
pointed          ρ/span                                pointed_*        5
three_centred    rise/w, haunch radius/rise            three_centred    6
elliptical       rise/w (axis-aligned half ellipse)    elliptical       5
four_centred     rise/w, haunch radius/w, haunch turn  four_centred     7
ogee             haunch turn φ, crown angle ψ/φ        ogee             6
================ ===================================== ================ ====

Symmetry is built in (the left half mirrored), as are tangency and the corners
(pointed, four-centred and ogee crowns; the corner where an arch other than the
semicircle meets its jambs). A pointed arch is *equilateral* when |ρ/span − 1| ≤ z·se,
else lancet (> 1) or drop (< 1).

**Fit** (:func:`fit_arch`): ``scipy.optimize.least_squares`` (trust region, bounds on
the shape parameters) on the orthogonal distance of each point to the nearest piece
(the clamped distances of :meth:`Piece.foot`) and of each springing to the nearest
point (:class:`~curveflow.nodes.arch.objective.Objective`, with its analytic
Jacobian: what places a jambless arch's springing line). Starts: the
data's own frame, span and rise (:func:`data_frame`) and lower springing lines
(:func:`_pose_starts`), × each model's own shape starts; the best three by truncated
χ² on a subsample of 300 points are optimised there with the soft-L1 loss scaled by
2σ̂, so that outliers barely pull. The models within ΔBIC 100 of the best after that
pass (the others cannot win) are refitted by plain least squares on all points within
4σ̂, re-trimmed until the kept set is stable. Standard errors: cov = (JᵀJ)⁻¹ s² with
s² = max(RSS/(n − k), σ̂²) on the kept points (never below what the measured noise
gives: the samples of a smooth curve scatter less about it than the cloud it was
fitted to did); the report's numbers (centres, radii, axes, springings, apex) get
theirs by the delta method.

**Choice** (:func:`fit_arch`): BIC with the noise known, on *all* n points and with
the residuals truncated at 4σ̂ (a point no model explains costs every model the same
16), plus a *gap term* for arch the model draws where there are no points:
BIC = Σ min(rᵢ², (4σ̂)²)/σ̂² + 2ρℓ + k·ln n. ℓ is the stray length (the drawn arch
farther than T = 4σ̂ + 2 × resolution from every point), ρ the points per unit length
on the rest of the arch; 2ρℓ is −2 ln of the Poisson chance that a stretch expected
to hold ρℓ points holds none. Without it a jambless segmental arch is also a
semicircle on a lower springing line whose lower quarters have no data (the distances
point → model cannot see them). Where the scan has a gap every model crosses, they
all pay it alike. The smallest wins; a model with one more
parameter must lower the χ² by ln n ≈ 7 (about 2.7 standard errors on that
parameter). The arch is ``unknown`` when even the best model does not explain the
points within the noise: the kept points' RMS above 1.5σ̂, or more than 10 % of the
points farther than 4σ̂.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import median_filter
from scipy.optimize import least_squares
from scipy.spatial import cKDTree

from curveflow.graph.errors import InputError
from curveflow.nodes.arch.objective import Objective, jamb_rays, residuals, rot, to_local
from curveflow.nodes.arch.shapes import (
    four_centred_arcs,
    ogee_arcs,
    pointed_arcs,
    single_arc,
    three_centred_arcs,
)
from curveflow.nodes.geometry.neighbourhood import resolution
from curveflow.nodes.primitives.choose import stray_length
from curveflow.nodes.primitives.pieces import Arc, EllipseArc, Line, Piece

__all__ = ["ARCH_MODELS", "ArchModel", "FittedModel", "chord_up", "data_frame", "derived_stderr",
           "fit_arch", "jamb_rays", "placed", "residuals", "to_local"]

TRUNCATE = 4.0  # residuals beyond 4 σ̂ are outliers (trimmed in the fit, truncated in BIC)
MISFIT_RMS = 1.5  # best model's RMS / σ̂ above this: no model explains the points
MISFIT_SHARE = 0.10  # share of points beyond 4 σ̂ above this: likewise
_SUBSAMPLE = 300  # points of the start search
_TRIED = 3  # starts optimised on the subsample (the best by truncated χ² are tried)
_REFINE_WITHIN = 100.0  # models searched this far behind the best BIC are not refined


@dataclass(frozen=True)
class ArchModel:
    """One arch type's construction: ``build(w, shape)`` gives its pieces in the local
    frame (or None where the shape parameters draw no valid arch); ``starts(w, h)``
    the shape parameters to start from for half-span w and rise h."""

    name: str
    shape: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    build: Callable[[float, np.ndarray], list[Piece] | None]
    starts: Callable[[float, float], list[tuple[float, ...]]]

    @property
    def k(self) -> int:
        """Free parameters: pose (t_x, t_y, θ), half-span w, shape."""
        return 4 + len(self.shape)


def _four(w: float, s: np.ndarray) -> list[Piece] | None:
    h, r1, phi = s[0] * w, s[1] * w, s[2]
    try:
        pieces = four_centred_arcs(2 * w, h, r1, phi)
    except (FloatingPointError, ValueError):
        return None
    upper = pieces[1]
    if not (upper.radius > pieces[0].radius and -np.pi < upper.sweep < 0
            and np.isfinite(upper.radius)):
        return None
    return pieces


def _ogee_starts(w: float, h: float) -> list[tuple[float, float]]:
    grid = [(np.radians(f), g) for f in (45.0, 55.0, 65.0, 75.0) for g in (0.2, 0.35, 0.5)]
    rise = [ogee_arcs(2 * w, f, g * f)[1].end[1] for f, g in grid]
    best = np.argsort(np.abs(np.array(rise) - h))[:3]
    return [grid[i] for i in best]


ARCH_MODELS: tuple[ArchModel, ...] = (
    ArchModel("semicircular", (), (), (),
              lambda w, s: [Arc([0.0, 0.0], w, np.pi, -np.pi)], lambda w, h: [()]),
    ArchModel("circle", ("rise/w",), (0.02,), (2.5,),
              lambda w, s: single_arc(2 * w, s[0] * w), lambda w, h: [(h / w,)]),
    ArchModel("pointed", ("radius/span",), (0.5005,), (5.0,),
              lambda w, s: pointed_arcs(2 * w, s[0]),
              lambda w, h: [((h * h + w * w) / (4 * w * w),)]),
    ArchModel("three_centred", ("rise/w", "haunch radius/rise"), (0.1, 0.05), (0.995, 0.97),
              lambda w, s: three_centred_arcs(2 * w, s[0] * w, s[1] * s[0] * w),
              lambda w, h: [(h / w, v) for v in (0.35, 0.55, 0.75)]),
    ArchModel("elliptical", ("rise/w",), (0.1,), (3.0,),
              lambda w, s: [EllipseArc([0.0, 0.0], w, s[0] * w, 0.0, np.pi, -np.pi)],
              lambda w, h: [(h / w,)]),
    ArchModel("four_centred", ("rise/w", "haunch radius/w", "haunch turn"),
              (0.1, 0.05, np.radians(15.0)), (1.5, 0.95, np.radians(85.0)), _four,
              lambda w, h: [(h / w, v, np.radians(f)) for v in (0.25, 0.4) for f in (45, 60)]),
    ArchModel("ogee", ("haunch turn", "crown angle/turn"), (np.radians(20.0), 0.02),
              (np.radians(88.0), 0.98), lambda w, s: ogee_arcs(2 * w, s[0], s[1] * s[0]),
              _ogee_starts),
)


@dataclass(frozen=True)
class FittedModel:
    """A model fitted to points: parameters p, their covariance, the kept points'
    RMS, the share of points beyond 4σ̂, BIC and the stray length (module docstring)."""

    model: ArchModel
    p: np.ndarray
    cov: np.ndarray
    rms: float
    outside: float
    bic: float
    n: int
    stray: float = 0.0

    def local(self, p: np.ndarray | None = None) -> list[Piece]:
        """The arch pieces in the local frame."""
        q = self.p if p is None else p
        return self.model.build(float(q[3]), q[4:]) or []

    def world(self, p: np.ndarray | None = None) -> list[Piece]:
        """The arch pieces in the plane (left springing to right springing)."""
        q = self.p if p is None else p
        return [placed(pc, q[:2], float(q[2])) for pc in self.local(q)]


def placed(piece: Piece, t: np.ndarray, theta: float) -> Piece:
    """A local piece moved into the plane: R(θ)·x + t."""
    m = rot(theta)
    if isinstance(piece, Line):
        return Line(m @ piece.start + t, m @ piece.end + t)
    if isinstance(piece, Arc):
        return Arc(m @ piece.centre + t, piece.radius, piece.start_angle + theta,
                   piece.sweep)
    return EllipseArc(m @ piece.centre + t, piece.a, piece.b, piece.rotation + theta,
                      piece.start_param, piece.sweep)


def _truncated(r: np.ndarray, sigma: float) -> float:
    return float(np.minimum(r * r, (TRUNCATE * sigma) ** 2).sum() / sigma**2)


def chord_up(x: np.ndarray) -> np.ndarray:
    """"Up" of ordered section points (n, 2) with nothing else to tell it: the unit
    normal of the chord between the section's two ends (the medians of its first and
    last 2 %), on the side the points bulge to."""
    m = max(3, len(x) // 50)
    e0, e1 = np.median(x[:m], axis=0), np.median(x[-m:], axis=0)
    chord = e1 - e0
    normal = np.array([-chord[1], chord[0]]) / max(np.linalg.norm(chord), 1e-300)
    return normal if float(((x - e0) @ normal).mean()) >= 0 else -normal


def data_frame(x: np.ndarray, sigma: float, up: np.ndarray | None
               ) -> tuple[float, np.ndarray, float, float]:
    """The frame read off ordered points: tilt θ, springing-line midpoint t (2,),
    half-span w, rise h.

    Up, when not given, is perpendicular to the chord between the two ends of the
    section (the medians of its first and last 2 %), on the side the points bulge to.
    In that frame a jamb is the run from an end over which the x coordinate (running
    median of 9) stays within 4σ̂ of the end's; the springing is where the run stops
    (the end itself without a jamb). Span from the two springings' x, the springing
    line at their mean height, rise to the highest point (99.5th percentile).
    """
    n = len(x)
    m = max(3, n // 50)
    up = chord_up(x) if up is None else np.asarray(up, dtype=np.float64)
    up = up / np.linalg.norm(up)
    theta = float(np.arctan2(-up[0], up[1]))
    q = x @ rot(theta)
    xs = median_filter(q[:, 0], size=9, mode="nearest")
    ends = []
    for idx in (np.arange(n), np.arange(n)[::-1]):
        ref = np.median(xs[idx[:m]])
        away = np.abs(xs[idx] - ref) > TRUNCATE * sigma
        i = int(np.argmax(away)) if away.any() else 0
        ends.append(q[idx[max(i - 1, 0)]])
    left, right = sorted(ends, key=lambda e: e[0])
    w = max(0.5 * float(right[0] - left[0]), 10 * sigma)
    mid = 0.5 * (left + right)
    h = max(float(np.percentile(q[:, 1], 99.5) - mid[1]), 0.05 * w)
    return theta, rot(theta) @ mid, w, h


def _pose_starts(theta: float, mid: np.ndarray, w: float, h: float
                 ) -> list[tuple[np.ndarray, float]]:
    """(pose, rise) starts: the springing line where the jambs end, and lower ones with
    the crown kept (a tangent haunch leaves its jamb unseen: the springing read off the
    data is too high), as rises of 1.25 and 1.5 × h and 0.5, 1 and 1.35 × w."""
    up = np.array([-np.sin(theta), np.cos(theta)])
    rises = [h, 1.25 * h, 1.5 * h, *(f * w for f in (0.5, 1.0, 1.35) if f * w > h)]
    return [(np.r_[mid - (r - h) * up, theta], r) for r in rises]


def _bounds(model: ArchModel, theta: float, w: float) -> tuple[np.ndarray, np.ndarray]:
    lo = np.r_[-np.inf, -np.inf, theta - np.pi / 3, 0.2 * w, model.lower]
    hi = np.r_[np.inf, np.inf, theta + np.pi / 3, 5.0 * w, model.upper]
    return lo, hi


def _search(model: ArchModel, x: np.ndarray, sigma: float, theta: float, mid: np.ndarray,
            w: float, h: float, rng: np.random.Generator,
            fitted: np.ndarray | None = None) -> np.ndarray:
    """Parameters of ``model`` near its best fit: the starts of :func:`_pose_starts`
    × the model's own, the best three by truncated χ² on a subsample optimised there
    with the soft-L1 loss (f_scale 2σ̂). ``fitted``: another model's fitted pose and
    half span (t_x, t_y, tilt, w), tried with this model's shape starts too."""
    lo, hi = _bounds(model, theta, w)
    inner = 1e-6 * np.where(np.isfinite(hi - lo), hi - lo, 0.0)
    sub = x if len(x) <= _SUBSAMPLE else x[rng.choice(len(x), _SUBSAMPLE, replace=False)]
    length = 10.0 * float(np.ptp(x, axis=0).max())
    poses = [(np.r_[pose, w], rise) for pose, rise in _pose_starts(theta, mid, w, h)]
    if fitted is not None:
        poses.append((np.asarray(fitted, dtype=np.float64), h))
    starts = [np.clip(np.r_[pose, s], lo + inner, hi - inner)
              for pose, rise in poses for s in model.starts(pose[3], rise)]
    fun = Objective(model, sub, length, cKDTree(sub))
    cost = [_truncated(fun(s), sigma) for s in starts]
    tried = [least_squares(fun, starts[k], jac=fun.jac, bounds=(lo, hi), loss="soft_l1",
                           f_scale=2 * sigma, max_nfev=15 * model.k, x_scale="jac")
             for k in np.argsort(cost)[:_TRIED]]
    return min(tried, key=lambda r: _truncated(r.fun, sigma)).x


@dataclass(frozen=True)
class _Points:
    """The section's points with what the gap term needs: their KD-tree and the
    distance T = 4σ̂ + 2 × resolution beyond which a drawn point has no data."""

    x: np.ndarray
    tree: cKDTree
    far: float

    @classmethod
    def of(cls, x: np.ndarray, sigma: float) -> _Points:
        tree = cKDTree(x)
        return cls(x, tree, TRUNCATE * sigma + 2.0 * resolution(x, sample=2000, tree=tree))


def _gap(model: ArchModel, p: np.ndarray, pts: _Points, r_all: np.ndarray,
         sigma: float) -> tuple[float, float]:
    """(stray length, its cost 2ρℓ) of the arch at p (module docstring)."""
    arch = [placed(pc, p[:2], float(p[2])) for pc in model.build(float(p[3]), p[4:]) or []]
    if not arch:
        return 0.0, 0.0
    step = 0.25 * pts.far
    lines = [pc.point(np.linspace(0.0, 1.0, int(min(4000, pc.length // step)) + 2))
             for pc in arch]
    stray = stray_length(lines, pts.tree, pts.far)
    on = int(np.sum((r_all <= TRUNCATE * sigma) & (to_local(pts.x, p)[:, 1] >= 0)))
    seen = sum(pc.length for pc in arch) - stray
    return stray, (2.0 * on * stray / seen if seen > 0 else 0.0)


def _scored(model: ArchModel, x: np.ndarray, sigma: float, p: np.ndarray,
            jac: np.ndarray | None = None, kept: np.ndarray | None = None,
            pts: _Points | None = None) -> FittedModel:
    """A fit at parameters p: BIC (with the gap term), RMS and share beyond 4σ̂ on all
    points; the covariance from the Jacobian of the kept points' residuals (NaN without
    one), s² = max(RSS/(n − k), σ̂²)."""
    r_all = residuals(p, model, x, 10.0 * float(np.ptp(x, axis=0).max()))
    if kept is None:
        kept = r_all[r_all <= TRUNCATE * sigma]
    if jac is None or not len(kept):
        cov = np.full((len(p),) * 2, np.nan)
    else:
        s2 = max(float(kept @ kept) / max(len(kept) - model.k, 1), sigma**2)
        cov = np.linalg.pinv(jac.T @ jac) * s2
    rms = float(np.sqrt(np.mean(kept**2))) if len(kept) else np.inf
    stray, cost = _gap(model, p, pts or _Points.of(x, sigma), r_all, sigma)
    bic = _truncated(r_all, sigma) + cost + model.k * np.log(len(x))
    return FittedModel(model, p, cov, rms, float(np.mean(r_all > TRUNCATE * sigma)),
                       float(bic), len(x), stray)


def _refined(fit: FittedModel, x: np.ndarray, sigma: float, theta: float, w: float,
             pts: _Points | None = None) -> FittedModel:
    """Plain least squares on all points within 4σ̂, re-trimmed until the kept set is
    stable (at most three times), with the covariance."""
    model, p = fit.model, fit.p
    lo, hi = _bounds(model, theta, w)
    length = 10.0 * float(np.ptp(x, axis=0).max())
    jac, kept = None, None
    keep = np.zeros(len(x), dtype=bool)
    for _ in range(3):
        now = residuals(p, model, x, length) <= TRUNCATE * sigma
        if now.sum() <= model.k + 2 or np.array_equal(now, keep):
            break
        keep = now
        fun = Objective(model, x[keep], length, cKDTree(x[keep]))
        r = least_squares(fun, p, jac=fun.jac, bounds=(lo, hi), max_nfev=20 * model.k,
                          x_scale="jac")
        p, jac, kept = r.x, r.jac, r.fun[:-2]
    return _scored(model, x, sigma, p, jac, kept, pts)


def fit_arch(x: np.ndarray, sigma: float, up: np.ndarray | None = None, seed: int = 0,
             models: Sequence[ArchModel] = ARCH_MODELS) -> list[FittedModel]:
    """Every model fitted to the ordered section points x (n, 2), best BIC first.

    Each model is searched on a subsample (:func:`_search`); one left more than
    ``_REFINE_WITHIN`` behind the best BIC searches again from the best model's pose and
    half span (kept if better); those within ``_REFINE_WITHIN`` of the best BIC are then
    refined on all points
    (:func:`_refined`, with their covariance); the others, far behind, keep their
    searched parameters (no covariance: ``cov`` is NaN)."""
    x = np.asarray(x, dtype=np.float64)
    if len(x) < 20:
        raise InputError(f"analyze.arch: a section needs at least 20 points to fit an "
                         f"arch (got {len(x)})")
    if not sigma > 0:
        raise InputError(f"analyze.arch: sigma must be > 0 (got {sigma})")
    theta, mid, w, h = data_frame(x, sigma, up)
    rng = np.random.default_rng(seed)
    pts = _Points.of(x, sigma)
    rough = [_scored(m, x, sigma, _search(m, x, sigma, theta, mid, w, h, rng), pts=pts)
             for m in models]
    # a model far behind may have lost its search, not the data (the semicircular model
    # once stopped at a springing 31 m up while the circle fitted rise/w = 1.0000006):
    # it searches again from the best model's pose and half span, which every model shares
    lead = min(rough, key=lambda f: f.bic)
    rough = [f if f.bic - lead.bic <= _REFINE_WITHIN else min(
        f, _scored(f.model, x, sigma, _search(f.model, x, sigma, theta, mid, w, h, rng,
                                              lead.p[:4]), pts=pts), key=lambda g: g.bic)
        for f in rough]
    best = min(f.bic for f in rough)
    fits = [_refined(f, x, sigma, theta, w, pts) if f.bic - best <= _REFINE_WITHIN else f
            for f in rough]
    return sorted(fits, key=lambda f: f.bic)


def derived_stderr(fit: FittedModel, value: Callable[[np.ndarray], np.ndarray]
                   ) -> np.ndarray:
    """Standard errors of value(p) by the delta method (central differences)."""
    p = fit.p
    base = np.asarray(value(p), dtype=np.float64)
    grad = np.empty((base.size, len(p)))
    for j in range(len(p)):
        step = 1e-6 * max(abs(p[j]), float(p[3]))
        dp = np.zeros_like(p)
        dp[j] = step
        grad[:, j] = (np.ravel(value(p + dp)) - np.ravel(value(p - dp))) / (2 * step)
    var = np.einsum("ij,jk,ik->i", grad, fit.cov, grad)
    return np.sqrt(np.clip(var, 0.0, None)).reshape(base.shape)
