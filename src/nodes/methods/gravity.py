"""The Gravity method (paper §3.2.1): every output point is the weighted centroid of its
neighbours, c₀ = Σ cᵢ kᵢ / Σ kᵢ, repeated for a few iterations.

Three ways of choosing "its neighbours" (paper: ordered sets, unordered sets with a known
direction from Trend, fully unordered sets by stochastic sampling):

- :func:`gravity_ordered` — the input is a sequence; the neighbours of point i are the
  window i−h … i+h along it (uniform weights: O(n) with cumulative sums; ``distance``
  weights: a Gaussian of the offset along the sequence, σ = h/2).
- :func:`gravity_guided` — a guide polyline (e.g. the Trend skeleton) is refined: the
  guide orders the cloud (each point by its foot on the nearest guide piece); the
  neighbours of a guide vertex v are the points whose foot lies within ±radius/2 of v
  along the guide (widened to ≥ 30 points) and within ``radius`` of the guide, and v
  moves by the normal part (I − t tᵀ)(c₀ − v) only, so the curve cannot shrink along
  itself. Free ends are re-inserted on their end lines after each pass; junctions (and,
  with ``joints="meet"``, corners) stay (paper preset) or move to the least-squares
  intersection of the incident branches' end lines (auto).
- :func:`gravity_stochastic` — fully unordered: the seeds are a random, well-spaced subset
  of the cloud (one random point per cell of side ``step × radius``) and move to the
  weighted centroid of the cloud points within ``radius`` (mean shift); with
  ``anti_shrink`` the move is restricted to the normal space of the local principal
  direction (the unordered analogue of reinserting the ends).

Weights kᵢ: ``"uniform"``, ``"distance"`` (Gaussian exp(−d²/2s²), s = radius/2, or h/2
in index units for ordered input) or a per-point array (e.g. a Points attribute).

Neighbourhood size (paper: "depends on the width or density"): ``radius=0`` means
automatic. ``preset="paper"`` uses 5 × resolution (the mean nearest-neighbour distance;
for ordered input the window h = 2), i.e. a density-based neighbourhood, uniform weights;
``preset="auto"`` uses 0.7 × the width-based group radius ρ of
:func:`curveflow.nodes.methods.crawling.group_scale` (ρ ≈ 5σ for a noise band σ) and, for
ordered input, h = 3·σ̂/spacing (σ̂ the roughness noise estimate of
:func:`curveflow.nodes.methods.normal_vector.auto_window`). The node's auto preset also
switches ordered input to ``distance`` weights and unordered input to the local quadratic
fit (uniform weights: measured better than Gaussian ones together with the fit); with the
fit, the auto radius grows (≤ 1.5×) until a window holds 160 points and the result is
corrected for the inward density bias κσ² of a bent band (see :func:`gravity_stochastic`).

Speed (unordered modes): neighbours come from one batched kNN query per pass
(``distance_upper_bound`` = radius, ≤ 256 neighbours), processed in chunks of 20 000
centres. When a ball would hold more than ~128 points (~48 above 200 000 points) the
neighbours are drawn from a random subsample of the cloud instead, and at most
``max_seeds`` (10 000) seeds are kept: 10⁶ points, 3 passes take ~2 s (paper preset) and
~0.5 s (auto) on one core (``benchmarks/bench_methods.py``).

End points (paper: "endpoints tend to vanish … mitigated by extrapolating and
reinserting them after each step"): for open ordered input the first/last point is
replaced after every iteration by the extrapolation of a line fitted to the next h
smoothed points, at the index-regression intercept (τⱼ = α + βj, end = g + α t).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial import cKDTree

from curveflow.nodes.geometry import (
    CHI_MEDIAN,
    arc_length,
    as_coords,
    ball_count,
    corner_pieces,
    end_line,
    fit_line,
    meet_lines,
    moving_average,
    points_at,
    resolution,
    spaced_subset,
)
from curveflow.nodes.methods.crawling import group_scale
from curveflow.nodes.methods.normal_vector import auto_window

__all__ = ["gravity_guided", "gravity_ordered", "gravity_stochastic"]

Weights = str | np.ndarray
_K_CAP = 256
_CHUNK = 20_000
_COUNT_CAP = 50_000  # ball counts are taken on ≤ this many points and scaled
_BIG = 200_000  # clouds above this many points are thinned harder (speed)
_POOL_BALL_BIG = 48  # target pool points per neighbourhood ball on big clouds
_QUAD_COUNT = 160  # quadratic fit: points per window, sd(a₀) = 1.5σ/√N ≤ 0.12σ
_QUAD_GROW = 1.5  # … reached by growing the auto radius at most this much
_GUIDED_MIN_COUNT = 30  # guided: a window widens (≤ 1.5 r) to hold this many points
_CORNER_ANGLE = 30.0  # guided "meet": corners cut like fit.bspline's default corner_angle
_JOINT_PULL = 0.05  # guided "meet": ε of the pull towards the old joint position


def _point_weights(weights: Weights, n: int) -> np.ndarray | None:
    if isinstance(weights, str):
        if weights not in ("uniform", "distance"):
            raise ValueError(f"weights must be 'uniform', 'distance' or a per-point array "
                             f"(got {weights!r})")
        return None
    w = np.asarray(weights, dtype=np.float64).reshape(-1)
    if len(w) != n or not np.isfinite(w).all() or (w < 0).any() or not (w > 0).any():
        raise ValueError(f"per-point weights must be {n} finite values ≥ 0, not all zero")
    return w


def _is_gaussian(weights: Weights) -> bool:
    return isinstance(weights, str) and weights == "distance"


# --- ordered ------------------------------------------------------------------------


def _window_mean(x: np.ndarray, w: np.ndarray | None, h: int, closed: bool,
                 gaussian: bool) -> np.ndarray:
    """Weighted window means along the sequence; open ends use symmetric, truncated
    windows (uniform) so no point is pulled along the curve."""
    if gaussian:
        wx = x if w is None else x * w[:, None]
        mode = "wrap" if closed else "nearest"
        num = gaussian_filter1d(wx, sigma=h / 2, axis=0, mode=mode, truncate=2.0)
        if w is None:
            return num
        return num / gaussian_filter1d(w, sigma=h / 2, mode=mode, truncate=2.0)[:, None]
    return moving_average(x, h, closed, ends="shrink", weights=w)


def _reinsert_ends(y: np.ndarray, m: int) -> np.ndarray:
    """Replace y[0] and y[-1] by line extrapolations of y[1..m] / y[-m-1..-2]."""
    y = y.copy()
    m = int(np.clip(m, 2, len(y) - 2))
    j = np.arange(1, m + 1, dtype=np.float64)
    for end, seg in ((0, y[1:m + 1]), (-1, y[-2:-m - 2:-1])):
        g, t = fit_line(seg)
        tau = (seg - g) @ t
        _, alpha = np.polyfit(j, tau, 1)
        y[end] = g + alpha * t
    return y


def gravity_ordered(
    xyz: np.ndarray, *, closed: bool = False, iterations: int = 3, half_window: int = 0,
    weights: Weights = "uniform", reinsert_ends: bool = True, preset: str = "paper",
) -> np.ndarray:
    """Gravity centroids of an ordered sequence (one output point per input point).

    Parameters
    ----------
    xyz : (n, d) float64 ordered points.
    closed : the sequence wraps around.
    iterations : passes (paper: 3).
    half_window : h, the neighbours of i are i−h … i+h; 0 = automatic from ``preset``.
    weights : ``"uniform"``, ``"distance"`` or an (n,) array of weights ≥ 0.
    reinsert_ends : open sequences: re-extrapolate the two end points after each pass.

    Returns
    -------
    (n, d) float64 smoothed sequence, same order.
    """
    x = as_coords(xyz, "gravity (ordered)", 5, spread=True)
    n = len(x)
    pw = _point_weights(weights, n)
    if half_window == 0:
        h = 2 if preset == "paper" else auto_window(x, closed, factor=3.0)
    else:
        h = int(half_window)
    if h < 1:
        raise ValueError(f"half_window must be ≥ 1, or 0 for automatic (got {half_window})")
    h = min(h, max(1, (n - 1) // (2 if closed else 4)))
    y = x
    for _ in range(iterations):
        y = _window_mean(y, pw, h, closed, _is_gaussian(weights))
        if reinsert_ends and not closed:
            y = _reinsert_ends(y, h)
    return y


# --- neighbourhood centroids ----------------------------------------------------------


def _radius(x: np.ndarray, radius: float, preset: str, rng: np.random.Generator) -> float:
    if radius > 0:
        return float(radius)
    if preset == "paper":
        return 5.0 * resolution(x, sample=20_000, seed=int(rng.integers(2**31)))
    return 0.7 * group_scale(x, 2.5, rng)


def _neighbour_pool(x: np.ndarray, w: np.ndarray | None, radius: float,
                    rng: np.random.Generator, target: int = 128
                    ) -> tuple[np.ndarray, np.ndarray | None, float]:
    """The cloud, or a random subsample of it when a ball of ``radius`` would hold more
    than ``target`` points (~48 for clouds over 200 000 points: the centroid of 48 random
    ball points is nearly as good and 3× cheaper), and the expected pool points per ball."""
    count = ball_count(x, radius, rng, cap=_COUNT_CAP)
    target = target if len(x) <= _BIG else _POOL_BALL_BIG
    if count <= target:
        return x, w, count
    keep = rng.choice(len(x), max(int(len(x) * target / count), 64), replace=False)
    return x[keep], None if w is None else w[keep], target


@dataclass(frozen=True)
class _Fit:
    """One pass of :func:`_local_fit`: moved centres (m, d), neighbour counts (m,) and,
    for the quadratic fit, the weighted residual covariance (m, d, d) across the
    fitted parabola (None otherwise)."""

    centres: np.ndarray
    counts: np.ndarray
    rescov: np.ndarray | None = None


def _quad_fit(rel: np.ndarray, w: np.ndarray, t: np.ndarray, scale: float
              ) -> tuple[np.ndarray, np.ndarray]:
    """Weighted least squares v(u) = a₀ + a₁u + a₂u² (u along t in units of ``scale``,
    v the (m, k, d) offsets across t). Returns coefficients (m, 3, d) and residuals
    (m, k, d)."""
    u = np.einsum("mkd,md->mk", rel, t)
    vn = rel - u[:, :, None] * t[:, None, :]
    un = u / scale
    a = np.stack([np.ones_like(un), un, un * un], axis=2)  # (m, k, 3)
    aw = a * w[:, :, None]
    m_ = np.einsum("mki,mkj->mij", aw, a) + 1e-9 * np.eye(3)
    coef = np.linalg.solve(m_, np.einsum("mki,mkd->mid", aw, vn))
    return coef, vn - np.einsum("mki,mid->mkd", a, coef)


def _principal(rel: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(m, d) weighted principal directions of the (m, k, d) neighbourhoods."""
    mu = np.einsum("mk,mkd->md", w, rel) / np.maximum(w.sum(axis=1), 1e-300)[:, None]
    dm = rel - mu[:, None, :]
    return np.linalg.eigh(np.einsum("mki,mkj->mij", dm * w[:, :, None], dm))[1][:, :, -1]


def _local_fit(tree: cKDTree, pool: np.ndarray, pw: np.ndarray | None, centres: np.ndarray,
               radius: float, gaussian: bool, tangents: np.ndarray | None = None,
               slab: bool = False, normal_only: bool = True, quadratic: bool = False,
               k_max: int = 256) -> _Fit:
    """Move every centre to the weighted centroid of the pool points within ``radius``.

    tangents : (m, d) unit directions; None = the weighted principal direction of the
        neighbourhood itself.
    slab : also require |(x − c)·t| ≤ radius/2.
    normal_only : keep only the part of the move across t.
    quadratic : instead of the centroid, the intercept a₀ of the weighted least-squares
        fit v(u) = a₀ + a₁u + a₂u² of the across-offsets v against the along-offset u
        (removes the inward bias O(r²κ) of a centroid on a bend; falls back to the
        centroid where a group has < 6 points).
    """
    if len(centres) > _CHUNK:  # bound the (m, k, d) temporaries
        parts = [_local_fit(tree, pool, pw, centres[i:i + _CHUNK], radius, gaussian,
                            None if tangents is None else tangents[i:i + _CHUNK],
                            slab, normal_only, quadratic, k_max)
                 for i in range(0, len(centres), _CHUNK)]
        cov = [p.rescov for p in parts]
        return _Fit(np.vstack([p.centres for p in parts]),
                    np.concatenate([p.counts for p in parts]),
                    None if cov[0] is None else np.concatenate(cov))
    k = min(k_max, tree.n)
    dist, idx = tree.query(centres, k=k, distance_upper_bound=radius, workers=-1)
    dist, idx = dist.reshape(len(centres), k), idx.reshape(len(centres), k)
    valid = np.isfinite(dist)
    rel = pool[np.where(valid, idx, 0)] - centres[:, None, :]
    w = valid.astype(np.float64)
    if gaussian:
        w *= np.exp(-0.5 * (np.where(valid, dist, 0.0) / (radius / 2)) ** 2)
    if pw is not None:
        w *= pw[np.where(valid, idx, 0)]
    if tangents is None and (normal_only or slab or quadratic):
        tangents = _principal(rel, w)
    if slab:
        w *= np.abs(np.einsum("mkd,md->mk", rel, tangents)) <= radius / 2
    wsum = w.sum(axis=1)
    counts = (w > 0).sum(axis=1)
    dv = np.einsum("mk,mkd->md", w, rel) / np.where(wsum > 0, wsum, 1.0)[:, None]
    rescov = None
    if quadratic:
        coef, res = _quad_fit(rel, w, tangents, radius)
        ok = counts >= 6
        along = np.einsum("md,md->m", dv, tangents)
        dv[ok] = coef[ok, 0, :] + along[ok, None] * tangents[ok]
        rescov = np.einsum("mki,mkj->mij", res * w[:, :, None], res)
        rescov /= np.maximum(wsum - 3.0, 1.0)[:, None, None]  # 3 fitted coefficients
    if normal_only and tangents is not None:
        dv = dv - tangents * np.einsum("md,md->m", dv, tangents)[:, None]
    dv[wsum <= 0] = 0.0
    return _Fit(centres + dv, counts, rescov)


def _density_shift(y: np.ndarray, rescov: np.ndarray, radius: float) -> np.ndarray:
    """(m, d) outward shift κσₙ² n of fitted curve points ``y`` (m, d).

    The cloud is a band of offsets δ ~ N(0, σ²) drawn per unit *arc length*; per unit
    along-offset u at a point of curvature κ (unit normal n towards the centre) the
    inner side is denser by 1/(1 − κ n·δ), so any window fit — centroid or parabola —
    converges to E[n·δ] = κσₙ² inside the curve (σₙ² the variance along n). κn is
    measured on the fitted points themselves (a parabola through the points within
    2·radius: their noise is ~0.1σ and the window twice as long, so κ is an order of
    magnitude less noisy than the a₂ of one cloud window, whose error cost more than
    the bias it removed), σₙ² = nᵀ C n from the
    residual covariance C of the last cloud fit; κ is clipped to 1/radius (tighter
    bends are not resolved by the window).
    """
    tree = cKDTree(y)
    k = min(96, len(y))
    dist, idx = tree.query(y, k=k, distance_upper_bound=2.0 * radius, workers=-1)
    dist, idx = dist.reshape(len(y), k), idx.reshape(len(y), k)
    w = np.isfinite(dist).astype(np.float64)
    rel = y[np.where(w > 0, idx, 0)] - y[:, None, :]
    coef = _quad_fit(rel, w, _principal(rel, w), 2.0 * radius)[0]
    kv = 2.0 * coef[:, 2, :] / (2.0 * radius) ** 2  # curvature vector κ n
    kap = np.linalg.norm(kv, axis=1)
    n = kv / np.maximum(kap, 1e-300)[:, None]
    s2 = np.einsum("mi,mij,mj->m", n, rescov, n)
    shift = -(np.minimum(kap, 1.0 / radius) * s2)[:, None] * n
    shift[w.sum(axis=1) < 8] = 0.0  # too few fitted neighbours to measure κ
    return shift


def _require(counts: np.ndarray, radius: float, what: str) -> None:
    med = float(np.median(counts)) if len(counts) else 0.0
    if med < 3:
        raise ValueError(f"gravity ({what}): radius {radius:.4g} finds a median of {med:g} "
                         "neighbours per point; increase radius (or use radius=0 for "
                         "automatic)")


def _neighbourhoods(x: np.ndarray, weights: Weights, radius: float, preset: str,
                    rng: np.random.Generator, quadratic: bool = False
                    ) -> tuple[float, np.ndarray, np.ndarray | None, cKDTree, int]:
    """Radius, neighbour pool (with its weights), its KD-tree and the query size k of the
    unordered modes.

    With ``quadratic`` the pool keeps ``_QUAD_COUNT`` points per ball, and the automatic
    radius of ``preset="auto"`` grows (≤ ``_QUAD_GROW`` ×) until a ball holds that many.
    """
    pw = _point_weights(weights, len(x))
    r = _radius(x, radius, preset, rng)
    target = _QUAD_COUNT if quadratic else 128
    if quadratic and radius <= 0 and preset == "auto" and len(x) <= _BIG:
        count = ball_count(x, r, rng, cap=_COUNT_CAP)
        if count < _QUAD_COUNT:
            r *= min(_QUAD_COUNT / max(count, 1.0), _QUAD_GROW)
    pool, ppw, expect = _neighbour_pool(x, pw, r, rng, target)
    return r, pool, ppw, cKDTree(pool), int(np.clip(2.5 * expect, 16, _K_CAP))


def gravity_stochastic(
    xyz: np.ndarray, *, iterations: int = 3, radius: float = 0.0, step: float = 0.33,
    weights: Weights = "uniform", anti_shrink: bool = True, quadratic: bool = False,
    preset: str = "paper", max_seeds: int = 10_000, seed: int = 0,
) -> np.ndarray:
    """Gravity centroids of a fully unordered cloud around well-spaced random seeds.

    Parameters
    ----------
    xyz : (n, d) float64, order ignored.
    iterations : mean-shift passes (paper: 3).
    radius : neighbourhood radius in cloud units; 0 = automatic from ``preset``.
    step : seed spacing as a fraction of ``radius`` (smaller → more output points).
    weights : ``"uniform"``, ``"distance"`` or an (n,) array.
    anti_shrink : move seeds only across the local principal direction (no drift or
        shrinkage along the curve, ends stay).
    quadratic : local quadratic fit instead of the plain centroid (see
        :func:`_local_fit`); removes the shrinkage on bends. It also keeps 160 points
        per window, grows the automatic ``preset="auto"`` radius to reach them, and
        ends with the density correction (Notes).
    max_seeds : cap on the number of seeds (output points): when the spaced subset is
        larger, a random ``max_seeds`` of it are kept.
    seed : random seed of the seed selection and subsampling.

    Returns
    -------
    (m, d) float64 unordered curve points, m ≈ curve length / (step × radius).

    Notes
    -----
    With ``quadratic`` the error of a point has two parts, each worth about 0.1σ at
    σ = 0.02 on the n = 2000 test clouds (measured with the reference curve; d% ≥ 85
    needs a mean distance ≤ 0.12σ in 2D):

    - *Variance.* The intercept of a parabola fitted to N points uniform along the
      window has sd 1.5σ/√N (the centroid's σ/√N × √(9/4)), so 0.12σ needs N ≈ 160.
      The width-based radius 0.7ρ ≈ 3.5σ holds fewer on a long sparse band (the 2D
      ellipse: ~100), and the pool was thinned to 128 per ball. So the pool keeps 160
      per ball (clouds ≤ 200 000 points; bigger ones keep the 48-point speed
      shortcut), and when the median ball holds fewer the auto radius grows to hold
      160, by at most 1.5× (≈ 5σ): beyond that the terms the parabola does not model
      cost more on tight bends (measured: 2D ogee d% falls from 86.6 at 0.7ρ to 82.7
      at 1.2ρ).
    - *Bias.* Offsets δ ~ N(0, σ²) drawn per unit arc length crowd on the inner side of
      a bend: per unit along-offset the density is ∝ 1/(1 − κ n·δ), so every window
      fit converges to E[n·δ] = κσₙ² inside the curve (measured 0.05–0.15σ inward,
      growing with κ). :func:`_density_shift` moves each point out by κσₙ², with κn
      from a parabola through the fitted points within 2·radius (the a₂ of a single
      cloud window was measured too noisy: σ²·δκ cost more than the bias it removed)
      and σₙ² from the residuals of the last cloud fit.

    Measured d% (``preset="auto"`` node, n = 2000, σ = 0.02, seeds 0–5, min / mean):
    2D open 84.7 / 87.2 → 88.2 / 89.5, closed 80.3 / 83.5 → 86.1 / 87.8, smooth joints
    79.7 / 83.3 → 85.7 / 88.2; 3D open 86.0 / 87.1 → 86.9 / 88.4, closed 82.1 / 84.3 →
    86.2 / 87.8, smooth joints 82.0 / 84.7 → 86.5 / 88.1. Each part is needed: without
    the correction the 2D minimum is 82.7 (closed, ogee), without the radius growth
    82.6 (closed).
    """
    x = as_coords(xyz, "gravity (stochastic)", 5, spread=True)
    rng = np.random.default_rng(seed)
    r, pool, ppw, tree, k_max = _neighbourhoods(x, weights, radius, preset, rng, quadratic)
    cand = pool if len(pool) <= 8 * max_seeds else \
        pool[rng.choice(len(pool), 8 * max_seeds, replace=False)]
    y = cand[spaced_subset(cand, step * r, rng)]
    if len(y) > max_seeds:  # very dense output: a random part of the spaced seeds
        y = y[np.sort(rng.choice(len(y), max_seeds, replace=False))]
    for it in range(iterations):
        fit = _local_fit(tree, pool, ppw, y, r, _is_gaussian(weights),
                         normal_only=anti_shrink, quadratic=quadratic, k_max=k_max)
        if it == 0:
            _require(fit.counts, r, "stochastic")
        y = fit.centres
    if quadratic and fit.rescov is not None and len(y) >= 8:
        y = y + _density_shift(y, fit.rescov, r)
    return y


def _tangents(line: np.ndarray, closed: bool) -> np.ndarray:
    if closed:
        t = np.roll(line, -1, axis=0) - np.roll(line, 1, axis=0)
    else:
        t = np.gradient(line, axis=0)
    nrm = np.linalg.norm(t, axis=1, keepdims=True)
    return t / np.where(nrm > 0, nrm, 1.0)


# --- guided ------------------------------------------------------------------------


@dataclass(frozen=True)
class _Piece:
    """A stretch of one guide branch between joints: vertex indices into the branch."""

    branch: int
    idx: np.ndarray  # (k,) int64
    closed: bool  # a whole loop without corners


def _pieces(lines: list[np.ndarray], closed: list[bool], split: bool) -> list[_Piece]:
    """Guide branches cut at their corners (turn > ``_CORNER_ANGLE``, as fit.bspline
    cuts them) when ``split``; pieces share the corner vertex."""
    out = []
    for b, (y, cl) in enumerate(zip(lines, closed)):
        cut = corner_pieces(y, cl, _CORNER_ANGLE, min_vertices=7) if split else None
        if cut is None:
            out.append(_Piece(b, np.arange(len(y)), cl))
        else:
            out += [_Piece(b, idx, False) for idx in cut]
    return out


def _joints(pieces: list[_Piece], lines: list[np.ndarray], closed: list[bool],
            fixed_ends: list[tuple[bool, bool]]) -> list[list[tuple[int, int]]]:
    """Groups of (piece, side) that meet in one vertex: corners (two pieces of a branch)
    and junctions (the fixed ends of branches with identical coordinates there)."""
    first = {(p.branch, int(p.idx[0])): i for i, p in enumerate(pieces) if not p.closed}
    groups = [[(i, -1), (first[p.branch, int(p.idx[-1])], 0)] for i, p in enumerate(pieces)
              if not p.closed and (p.branch, int(p.idx[-1])) in first]
    ends: list[tuple[int, int]] = []
    for i, p in enumerate(pieces):
        if p.closed or closed[p.branch]:
            continue
        m = len(lines[p.branch])
        if p.idx[0] == 0 and fixed_ends[p.branch][0]:
            ends.append((i, 0))
        if p.idx[-1] == m - 1 and fixed_ends[p.branch][1]:
            ends.append((i, -1))
    if ends:
        at = np.array([lines[pieces[i].branch][pieces[i].idx[s]] for i, s in ends])
        _, grp = np.unique(at, axis=0, return_inverse=True)
        grp = np.asarray(grp).reshape(-1)
        groups += [[ends[k] for k in np.flatnonzero(grp == g)] for g in range(grp.max() + 1)]
    return groups


def _feet(x: np.ndarray, pieces: list[np.ndarray], closed: list[bool], step: float
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Piece id, foot arc length and distance of every point on the nearest piece
    (nearest of samples every ``step`` along the pieces: arc error ≤ step/2)."""
    samples, pid, arc = [], [], []
    for i, (y, cl) in enumerate(zip(pieces, closed)):
        yy = np.vstack([y, y[:1]]) if cl else y
        s = arc_length(yy)
        a = np.linspace(0.0, s[-1], max(int(np.ceil(s[-1] / step)), 1) + 1)
        samples.append(points_at(yy, a, s))
        pid.append(np.full(len(a), i))
        arc.append(a)
    dist, j = cKDTree(np.vstack(samples)).query(x, workers=-1)
    return np.concatenate(pid)[j], np.concatenate(arc)[j], dist


def _guide_radius(x: np.ndarray, pieces: list[np.ndarray], closed: list[bool],
                  rng: np.random.Generator) -> float:
    """3.5 σ̂, σ̂ the noise width measured as the median distance of (≤ 5000 random)
    points to the guide: median |N(0, σ²)| = 0.674σ across a 2D band, median of the
    Rayleigh distance 1.177σ across a 3D tube (``CHI_MEDIAN``). The same 3.5σ as the
    unordered auto radius (0.7 ρ, ρ ≈ 5σ), measured around the guide instead of by
    group elongation."""
    sub = x if len(x) <= 5000 else x[rng.choice(len(x), 5000, replace=False)]
    extent = float(np.ptp(np.vstack(pieces), axis=0).max())
    med = float(np.median(_feet(sub, pieces, closed, 0.005 * extent)[2]))
    return 3.5 * med / CHI_MEDIAN[x.shape[1] - 1]


def _foot_centroids(x: np.ndarray, pw: np.ndarray | None, pieces: list[np.ndarray],
                    closed: list[bool], r: float, gaussian: bool, min_count: int
                    ) -> np.ndarray:
    """(Σk, d) normal moves of all piece vertices (stacked) to their window centroids.

    The neighbours of vertex v (arc s_v on its piece) are the points whose foot lies on
    the same piece with |s − s_v| ≤ w and whose distance to the guide is ≤ r; w = r/2
    (the slab half width), widened to hold ``min_count`` points (≤ 1.5 r).
    """
    d = x.shape[1]
    pid, foot, dist = _feet(x, pieces, closed, 0.05 * r)
    near = dist <= r
    pid, foot, src = pid[near], foot[near], np.flatnonzero(near)
    arcs = [arc_length(y, cl) for y, cl in zip(pieces, closed)]
    span = max(a[-1] for a in arcs) + 4.0 * r + 1.0  # one sort key: piece·span + arc
    keys, ids = [pid * span + foot], [src]
    for i, cl in enumerate(closed):  # loops: the points near the seam once more, shifted
        if cl:
            length = arcs[i][-1]
            lo, hi = (pid == i) & (foot < 1.5 * r), (pid == i) & (foot > length - 1.5 * r)
            keys += [pid[lo] * span + foot[lo] + length, pid[hi] * span + foot[hi] - length]
            ids += [src[lo], src[hi]]
    key, ids = np.concatenate(keys), np.concatenate(ids)
    order = np.argsort(key, kind="stable")
    key, ids = key[order], ids[order]
    vkey = np.concatenate([i * span + a[:len(y)] for i, (a, y) in enumerate(zip(arcs, pieces))])
    w = np.full(len(vkey), 0.5 * r)
    if min_count > 0:
        cnt = np.searchsorted(key, vkey + w, "right") - np.searchsorted(key, vkey - w)
        w = np.where(cnt < min_count, np.minimum(1.5 * r, w * min_count / np.maximum(cnt, 1)), w)
    lo, hi = np.searchsorted(key, vkey - w), np.searchsorted(key, vkey + w, "right")
    n = hi - lo
    cid = np.repeat(np.arange(len(vkey)), n)  # window of every gathered point
    pos = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n) + np.repeat(lo, n)
    pts = ids[pos]
    V = np.vstack(pieces)
    T = np.vstack([_tangents(y, cl) for y, cl in zip(pieces, closed)])
    rel = x[pts] - V[cid]
    k = np.ones(len(pts)) if pw is None else pw[pts]
    if gaussian:  # Gaussian of the foot offset, s = w/2
        k = k * np.exp(-0.5 * ((key[pos] - vkey[cid]) / (0.5 * w[cid])) ** 2)
    ksum = np.bincount(cid, k, len(V))
    mean = np.column_stack([np.bincount(cid, k * rel[:, j], len(V)) for j in range(d)])
    mean /= np.where(ksum > 0, ksum, 1.0)[:, None]
    mean -= T * np.einsum("md,md->m", mean, T)[:, None]  # normal part only
    mean[ksum <= 0] = 0.0
    return mean


def gravity_guided(
    xyz: np.ndarray, branches: list[np.ndarray], *, closed_branches: list[bool] | None = None,
    fixed_ends: list[tuple[bool, bool]] | None = None, iterations: int = 3,
    radius: float = 0.0, weights: Weights = "uniform", preset: str = "paper",
    joints: Literal["fixed", "meet"] | None = None, seed: int = 0,
) -> list[np.ndarray]:
    """Refine guide polylines: each vertex moves, across the guide, to the centroid of
    the cloud points whose foot on the guide lies in its window.

    With a known direction (the guide, e.g. a Trend skeleton) the unordered cloud is
    ordered by the foot of every point on the guide (paper §3.2.1, "unordered sets with
    known movement direction"): the neighbours of a vertex at arc s_v are the points of
    its piece with |s − s_v| ≤ w and distance ≤ r to the guide, and the vertex moves by
    the normal part (I − t tᵀ)(c₀ − v) of c₀ = Σ cᵢkᵢ / Σ kᵢ, so the curve cannot
    shrink along itself.

    Parameters
    ----------
    xyz : (n, d) float64 cloud (> 200 000 points: a random 200 000 are used).
    branches : guide polylines, each (m_i, d) float64, e.g. the branches of a Trend
        skeleton (a loop may repeat its first vertex at the end).
    closed_branches : per branch, it is a loop.
    fixed_ends : per branch, (start, end) is a junction (ends of several branches at
        identical coordinates form one junction).
    iterations : passes (paper: 3); every pass re-projects the cloud on the moved guide.
    radius : r in cloud units; 0 = automatic: ``"paper"`` 5 × resolution (density),
        ``"auto"`` 3.5 σ̂ with σ̂ the noise width measured around the guide (width).
    weights : ``"uniform"``, ``"distance"`` (Gaussian of the foot offset, s = w/2) or an
        (n,) array.
    preset : the automatic ``radius`` and ``joints``. Either way the window half width
        is w = r/2 (the slab of the earlier rule), widened to hold ≥ 30 points (≤ 1.5 r):
        with fewer, the centroids of a sparse stretch are so noisy that the next pass's
        feet on the jagged guide get fewer points still (measured: 2D variable density,
        paper radius, 3 passes: d% 1.8 without the floor, 51 with it).
    joints : ``"fixed"`` (paper default): junction vertices stay; ``"meet"`` (auto
        default): branches are also cut at their corners (turn > 30°, as fit.bspline
        cuts them) and every junction or corner vertex moves to the least-squares
        intersection of the incident pieces' end lines.
    seed : random seed of the subsampling.

    Returns
    -------
    list of refined (m_i, d) float64 polylines (same vertex counts, same orientation).

    Notes
    -----
    Why not the slab |(x − v)·t| ≤ r/2 of a ball around v (our first version): near a
    junction it holds the other branches' points, which pulled the first vertices off
    their branch; on a bend the inner side of the band is compressed along t, so a slab
    holds more inner points and its centroid shrinks by ≈ κσ² (plus the chord bias
    κw²/6 that any window has); and it was computed on a neighbour pool thinned to ~128
    points per ball (a speed shortcut of the unordered modes), a centroid error of
    ≈ σ/8 per vertex — more than the error of the Trend guide it should refine. Foot
    windows fix all three: a point belongs to the piece it is nearest to, its window
    position is its foot (uniform along the curve whatever its side), and every point
    of the cloud is used (each falls in ~3 windows, so a pass costs O(n)).

    Free ends (paper: "endpoints … mitigated by extrapolating and reinserting them after
    each step"): after every pass an open end is re-inserted on the line fitted to its
    piece's vertices within 1.5 r, at its previous position along that line (its own
    window is one-sided). Junctions and corners (``"meet"``) take the intersection of
    end lines fitted to the vertices 0.5 r–2 r from them, so no centroid of a mixed
    neighbourhood sets them; fixed junctions keep whatever error the guide had there.
    """
    x = as_coords(xyz, "gravity (guided)", 5, spread=True)
    if not branches:
        raise ValueError("gravity (guided): the guide skeleton has no branches; run "
                         "method.trend first or use mode='stochastic'")
    if joints not in (None, "fixed", "meet"):
        raise ValueError(f"joints must be 'fixed', 'meet' or None (got {joints!r})")
    joints = joints or ("fixed" if preset == "paper" else "meet")
    rng = np.random.default_rng(seed)
    pw = _point_weights(weights, len(x))
    if len(x) > _BIG:
        keep = np.sort(rng.choice(len(x), _BIG, replace=False))
        x, pw = x[keep], None if pw is None else pw[keep]
    closed = list(closed_branches or [False] * len(branches))
    fixed = list(fixed_ends or [(False, False)] * len(branches))
    lines, dups = [], []
    for line, cl in zip(branches, closed):
        y = np.array(line, dtype=np.float64)
        if y.ndim != 2 or y.shape[1] != x.shape[1]:
            raise ValueError(f"guide is {y.shape[-1]}D but the cloud is {x.shape[1]}D")
        dup = cl and len(y) > 1 and np.allclose(y[0], y[-1])
        lines.append(y[:-1] if dup else y)
        dups.append(dup)
    pieces = _pieces(lines, closed, joints == "meet")
    groups = _joints(pieces, lines, closed, fixed) if joints == "meet" else []
    pclosed = [p.closed for p in pieces]

    def coords() -> list[np.ndarray]:
        return [lines[p.branch][p.idx] for p in pieces]

    if radius > 0:
        r = float(radius)
    elif preset == "paper":
        r = _radius(x, 0.0, "paper", rng)
    else:
        r = _guide_radius(x, coords(), pclosed, rng)
    free = [(i, s) for i, p in enumerate(pieces) if not closed[p.branch] and len(p.idx) >= 4
            for s, at in ((0, 0), (-1, len(lines[p.branch]) - 1))
            if p.idx[s] == at and not fixed[p.branch][s]]
    pinned = [] if joints == "meet" else \
        [(i, s) for i, p in enumerate(pieces) if not closed[p.branch]
         for s, at in ((0, 0), (-1, len(lines[p.branch]) - 1))
         if p.idx[s] == at and fixed[p.branch][s]]
    for _ in range(iterations):
        old = coords()
        move = _foot_centroids(x, pw, old, pclosed, r, _is_gaussian(weights),
                               _GUIDED_MIN_COUNT)
        new = np.split(np.vstack(old) + move, np.cumsum([len(y) for y in old])[:-1])
        for i, s in free:  # re-insert the free ends on their end lines
            ln = end_line(new[i] if s == 0 else new[i][::-1], 0.0, 1.5 * r)
            if ln is not None:
                g, t = ln
                new[i][s] = g + ((old[i][s] - g) @ t) * t
        for i, s in pinned:
            new[i][s] = old[i][s]
        for grp in groups:
            fits = [end_line(new[i] if s == 0 else new[i][::-1], 0.5 * r, 2.0 * r)
                    for i, s in grp]
            fits = [f for f in fits if f is not None]
            at = old[grp[0][0]][grp[0][1]]
            # where the end lines meet, held at the old joint (weight ε) along directions
            # they leave free (parallel lines); a jump of more than r is refused
            J = meet_lines([g for g, _ in fits], [t for _, t in fits], prior=at,
                           weight=_JOINT_PULL)
            J = J if np.linalg.norm(J - at) <= r else at
            for i, s in grp:
                new[i][s] = J
        lines = [y.copy() for y in lines]
        for p, y in zip(pieces, new):
            lines[p.branch][p.idx] = y
    return [np.vstack([y, y[:1]]) if dup else y for y, dup in zip(lines, dups)]


Mode = Literal["ordered", "guided", "stochastic"]
