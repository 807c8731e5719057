"""First segmentation of an ordered point sequence into lines and circular arcs.

Optimal partition by dynamic programming (Bellman 1961; as in Jackson et al. 2005,
"An algorithm for optimal partitioning of data on an interval") over candidate break
points every ``step`` points, minimising

    Σ_segments [ RSS_seg / σ̂² + p_kind · ln n ]

with RSS_seg the orthogonal residual of the best line or circle through the segment
and p_kind its parameter count in the chain it will become (a line: length and the
turn before it, 2; an arc: curvature, length and turn, 3) — a BIC with the noise
measured, not a tolerance. All O(M²) candidate segments are scored at once from prefix
sums of the coordinates' monomials up to degree 4: the line's RSS is the smallest
eigenvalue of the segment's 2 × 2 scatter matrix (exact), the circle's that of Taubin's
3 × 3 matrix (Taubin 1991, a first-order approximation of the geometric RSS that is
consistent for lines, which are circles of infinite radius). The chain fit
(:mod:`curveflow.nodes.primitives.chain`) then refines break points and joints.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from curveflow.nodes.geometry import length

__all__ = ["Segment", "segment_costs", "segment_sequence", "sequence_length"]

_MONO = [(a, b) for a in range(5) for b in range(5 - a)]  # x^a y^b, a + b ≤ 4
_PENALTY = {"line": 2, "arc": 3}


@dataclass(frozen=True)
class Segment:
    """Points [start, stop) of the sequence, fitted by ``kind`` with residual ``rss``."""

    start: int
    stop: int
    kind: str
    rss: float


def _prefix(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Prefix sums (n + 1, len(_MONO)) of the monomials of the normalised points, and
    the normalisation (centre, scale)."""
    mu = x.mean(axis=0)
    scale = float(np.abs(x - mu).max()) or 1.0
    u = (x - mu) / scale
    mono = np.stack([u[:, 0] ** a * u[:, 1] ** b for a, b in _MONO], axis=1)
    return np.vstack([np.zeros(len(_MONO)), np.cumsum(mono, axis=0)]), mu, scale


def _central(s: np.ndarray) -> dict[tuple[int, int], np.ndarray]:
    """Central moments μ_pq = Σ (x − x̄)^p (y − ȳ)^q, p + q ≤ 4, from raw sums s (…, 15)."""
    from math import comb

    idx = {ab: k for k, ab in enumerate(_MONO)}
    m = s[..., idx[(0, 0)]]
    xb = s[..., idx[(1, 0)]] / m
    yb = s[..., idx[(0, 1)]] / m
    out = {}
    for p, q in _MONO:
        if p + q < 2:
            continue
        acc = np.zeros_like(m)
        for a in range(p + 1):
            for b in range(q + 1):
                acc = acc + (comb(p, a) * comb(q, b) * (-xb) ** (p - a) * (-yb) ** (q - b)
                             * s[..., idx[(a, b)]])
        out[(p, q)] = acc
    out[(0, 0)] = m
    return out


def segment_costs(x: np.ndarray, bounds: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """RSS of the best line and of the best (Taubin) circle on every segment
    [bounds[i], bounds[j]) with i < j, as (M, M) arrays (NaN where i ≥ j), in the
    units of x squared, and the circle's radius (units of x; NaN also where round-off
    in the prefix-sum moments leaves r² < 0 — a segment of coincident points far from
    the origin — which the segmentation reads as no arc)."""
    pre, _, scale = _prefix(x)
    m = len(bounds)
    i, j = np.triu_indices(m, 1)
    s = pre[bounds[j]] - pre[bounds[i]]
    mu = _central(s)
    cnt = mu[(0, 0)]
    # line: smallest eigenvalue of [[μ20, μ11], [μ11, μ02]]
    tr, det = mu[(2, 0)] + mu[(0, 2)], mu[(2, 0)] * mu[(0, 2)] - mu[(1, 1)] ** 2
    line = 0.5 * (tr - np.sqrt(np.maximum(tr * tr - 4 * det, 0.0)))
    # circle (Taubin): z = u² + v² on centred data, Zs = (z − z̄) / (2√z̄)
    zbar = (mu[(2, 0)] + mu[(0, 2)]) / cnt
    szz = mu[(4, 0)] + 2 * mu[(2, 2)] + mu[(0, 4)] - cnt * zbar**2
    szu = mu[(3, 0)] + mu[(1, 2)]
    szv = mu[(2, 1)] + mu[(0, 3)]
    h = 2.0 * np.sqrt(np.maximum(zbar, 1e-300))
    k = np.empty((len(i), 3, 3))
    k[:, 0, 0] = szz / h**2
    k[:, 0, 1] = k[:, 1, 0] = szu / h
    k[:, 0, 2] = k[:, 2, 0] = szv / h
    k[:, 1, 1], k[:, 2, 2] = mu[(2, 0)], mu[(0, 2)]
    k[:, 1, 2] = k[:, 2, 1] = mu[(1, 1)]
    ev, vec = np.linalg.eigh(k)
    arc = ev[:, 0]
    # circle A z + B u + C v + D = 0 with A = a₀/h, D = −A z̄: r² = (B² + C²)/(4A²) + z̄
    big_a = vec[:, 0, 0] / h
    r2 = (vec[:, 1, 0] ** 2 + vec[:, 2, 0] ** 2) / np.maximum(4 * big_a**2, 1e-300) + zbar
    out_l, out_a, out_r = (np.full((m, m), np.nan) for _ in range(3))
    out_l[i, j] = np.maximum(line, 0.0) * scale**2
    out_a[i, j] = np.minimum(np.maximum(arc, 0.0) * scale**2, out_l[i, j])
    out_r[i, j] = np.sqrt(np.where(r2 >= 0.0, r2, np.nan)) * scale
    return out_l, out_a, out_r


def _block_length(x: np.ndarray, b: int) -> float:
    """Length of the polyline through the means of consecutive blocks of ``b`` points
    of x (n, d) (the last block the rest), scaled from the span of the blocks' centres
    to the whole sequence: the means lie (b − 1)/2 points in from either end, a share
    ≈ b/n of the length short (a fifth of a 60-point piece in blocks of 12)."""
    n = len(x)
    starts = np.arange(0, n, b)
    sizes = np.diff(np.append(starts, n))
    means = np.add.reduceat(x, starts, axis=0) / sizes[:, None]
    span = starts[-1] + (sizes[-1] - 1) / 2 - (b - 1) / 2  # in points, first to last centre
    return length(means) * ((n - 1) / span if span > 0 else 1.0)


def sequence_length(x: np.ndarray, sigma: float) -> float:
    """Length of the curve an ordered noisy sequence samples: the polyline through the
    means of blocks of b consecutive points (raw chords zig-zag across the noise),
    scaled from its blocks' centres to the whole sequence (:func:`_block_length`).

    A chord between block means of spacing Δ = bL/n is lengthened by their noise
    σ/√b by a factor ≈ 1 + σ²n²/(b³L²); b = (10σn/L)^(2/3) keeps that below 1 %.
    L and b are found together: L from blocks of max(1, n/200) points, b from L, L
    from b, … until b repeats (at most 8 rounds). One round was not enough where the
    noise is wide against the spacing: the first L, from blocks of one point under
    400 points, is mostly zig-zag, and the b it gives too small (a half ellipse of
    length 2.55, 400 points at random, σ 3 % of it: +72 % from one round; an ogee
    section 1.05 long, 400 points, σ 3 %, 8 % outliers: 6.05 — there an elliptical arc
    curled 286° round the outliers, which the pieces' coverage check of
    :mod:`~curveflow.nodes.primitives.select` and the chain length test of
    :func:`~curveflow.nodes.primitives.choose.compare_forms` both measure against this
    length, and auto.fit drew it: smooth_joints/2D seed 86900, d% 41.0, now 81.4).
    Measured on half ellipses, 200–5000 points at random, σ 0.1–5 % of the length:
    +1 to +3 % on average (the chords' remaining noise and the random spacing), the
    worst +10 % (200 points, σ 0.1 %: blocks of one or two points).
    """
    n = len(x)
    total = _block_length(x, max(1, n // 200))
    tried: set[int] = set()
    for _ in range(8):
        b = int(np.clip(round((10.0 * sigma * n / max(total, 1e-300)) ** (2.0 / 3.0)),
                        1, max(1, n // 8)))
        if b in tried:
            break
        tried.add(b)
        total = _block_length(x, b)
    return total


_MAX_SWEEP = np.radians(300.0)
MIN_PIECE_SIGMAS = 12.0  # the shortest piece, in noise σ̂: a shorter one is a blob


def segment_sequence(x: np.ndarray, sigma: float, max_candidates: int = 160,
                     min_points: int = 8, kinds: tuple[str, ...] = ("line", "arc")
                     ) -> list[Segment]:
    """The BIC-optimal partition of ordered points x (n, 2) into lines and arcs.

    Parameters
    ----------
    x : (n, 2) float64 ordered points without outliers.
    sigma : noise σ̂ > 0 (units of x), as measured.
    max_candidates : at most this many candidate break points.
    min_points : the fewest points of a segment.
    kinds : the piece kinds allowed (``("line",)`` for polylines).

    Returns
    -------
    Segments in order, covering [0, n).

    Notes
    -----
    A segment must span at least ``MIN_PIECE_SIGMAS`` σ̂ of curve length (12 σ̂): on a
    shorter stretch the noise band is as wide as it is long, a fitted line or circle
    turns to follow the noise and its RSS falls far below (m − p)σ², which the
    criterion would reward. Candidates lie every quarter of that length (or every
    n/max_candidates points), so segments span at least four candidate steps; the
    chain fit moves the break points continuously afterwards.
    """
    n = len(x)
    per_length = n / max(sequence_length(x, sigma), 1e-300)
    shortest = max(min_points, int(np.ceil(MIN_PIECE_SIGMAS * sigma * per_length)))
    step = max(1, int(np.ceil(shortest / 4)), int(np.ceil(n / max_candidates)))
    bounds = np.unique(np.concatenate([np.arange(0, n, step), [n]]))
    if len(bounds) > 2 and bounds[-1] - bounds[-2] < step // 2:
        bounds = np.delete(bounds, -2)
    rss_l, rss_a, radius = segment_costs(x, bounds)
    ii, jj = np.indices(rss_l.shape)
    # an arc that would turn through more than 300° over its segment loops on itself;
    # one of radius below 3σ̂ cannot be told from a corner; a NaN radius is no circle
    loops = ((bounds[jj] - bounds[ii]) / per_length > _MAX_SWEEP * radius) | (
        radius < 3.0 * sigma) | np.isnan(radius)
    rss_a[loops] = np.nan
    short = (bounds[jj] - bounds[ii] < shortest) & (jj > ii) & ~((ii == 0) &
                                                                  (jj == len(bounds) - 1))
    rss_l[short] = rss_a[short] = np.nan
    ln = np.log(n)
    cost = {"line": rss_l / sigma**2 + _PENALTY["line"] * ln,
            "arc": rss_a / sigma**2 + _PENALTY["arc"] * ln}
    allowed = [k for k in ("line", "arc") if k in kinds]
    stack = np.stack([cost[k] for k in allowed])
    best_kind = np.argmin(np.where(np.isnan(stack), np.inf, stack), axis=0)
    seg_cost = np.nanmin(np.where(np.isnan(stack), np.inf, stack), axis=0)
    m = len(bounds)
    total = np.full(m, np.inf)
    total[0] = 0.0
    back = np.zeros(m, dtype=np.int64)
    for j in range(1, m):
        c = total[:j] + seg_cost[:j, j]
        back[j] = int(np.argmin(c))
        total[j] = c[back[j]]
    cuts = [m - 1]
    while cuts[-1] > 0:
        cuts.append(int(back[cuts[-1]]))
    cuts = cuts[::-1]
    out = []
    for a, b in pairwise(cuts):
        kind = allowed[int(best_kind[a, b])]
        rss = float((rss_l if kind == "line" else rss_a)[a, b])
        out.append(Segment(int(bounds[a]), int(bounds[b]), kind, rss))
    return out
