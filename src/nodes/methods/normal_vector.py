"""The Normal Vector method (paper §3.1.1): iterative smoothing of an ordered point
sequence by moving every point along the normal of its local three-point circle.

Paper behaviour (``window=1``, ``adaptive="paper"``, ``unshrink=False``)
---------------------------------------------------------------------------
1. Open sequences are padded with two extrapolated points at each end (closed ones wrap).
2. For point p_i with predecessor p_{i-1} and successor p_{i+1}, take the circle through
   the three points (in 3D: in their plane). Its centre gives the normal direction
   n_i = (c_i - p_i) / |c_i - p_i| and the curvature k_i = 1 / |c_i - p_i|.
3. Move p_i ← p_i + w_i · X_i · n_i.
4. After each iteration, every *original* point is classified as lying left or right of
   the current curve; runs of ≥ 3 consecutive original points on the same side get
   w_i = 1 / (1 + a·k_i) for the next iteration, the others w_i = w0 (= 0.5).

Choices the paper leaves open (documented here, tested):

- **distance X** is the normal component of the offset from p_i to the midpoint of the
  chord m_i = (p_{i-1} + p_{i+1}) / 2: X_i = (m_i - p_i)·n_i ≥ 0. For evenly spaced
  points it equals |m_i - p_i|, the circle's sagitta, so w = 1 moves the point onto the
  chord; unlike |m_i - p_i| it ignores the tangential part of the noise. The move is
  always along n_i, never tangential, so points keep their place along the curve.
- **collinear triples** (|a × b|² ≤ 1e-12·|a|²|b|²) have no circle: zero displacement,
  curvature 0.
- **extrapolation**: the padding points continue the least-squares line through the
  first (last) ``max(3, 2·window + 1)`` points, at their mean spacing, beyond the
  projection of the end point; re-extrapolated every iteration. (A point reflection
  through the end would make the end's neighbours collinear and freeze it.)
- **side test**: 2D uses the sign of the cross product tangent × (x_j - y_j) (left or
  right); 3D uses the sign of (x_j - y_j) · n_j, n_j the principal normal towards the
  circle centre (inside / outside of the bend in the local osculating plane). Points with
  zero curvature have no side and never start a run.
- **weights** are re-evaluated after every iteration (points leaving a run go back to
  w0).

Cost: one pass is ~30 vectorised O(n) array operations (slices of a padded array, no
per-point loop, no ``np.roll`` copies), run over blocks of 8,192 points so that the
temporaries stay in the CPU cache (at 10⁶ points memory traffic, not arithmetic, is the
cost); 10⁶ points × 5 passes take ≈ 0.41–0.45 s in 2D and 3D on the shared 2-core test
machine (``benchmarks/bench_methods.py``).

Improvements (selectable; all off in the paper preset)
------------------------------------------------------
- ``window=s > 1`` (or ``0`` = automatic): the predecessor/successor become the means of
  the s points before/after p_i (computed with cumulative sums, O(n)). One step then
  averages over 2s points instead of 2, which is what noisy, dense scans need.
  ``0`` picks s from the data: s ≈ 10 × (noise / spacing), with the noise measured
  as the roughness of the sequence (see :func:`auto_window`), and then bounds every
  point's window in arc length (:func:`arc_windows`): wl_i, wr_i ≤ s points *and* no
  further than ℓ_i ≈ s·h̃·(h_i/h̃)^{1/3} along the curve, so that where the spacing h_i
  is 10× the median h̃ (variable density) the means do not reach 10× as far and
  flatten the bends. Open ends are then extrapolated from a regression of the
  projections on the index (robust end point and spacing, :func:`_end_lines`), and
  the twicing mean is cut at the ends instead of repeating the end residual.
- ``adaptive="scaled"``: w_i = w0 / (1 + a·k_i) (never *more* smoothing in the
  over-contracted zones, which the literal formula gives when a·k < 1).
- ``unshrink=True``: a final residual pass ("twicing") adds back the window mean of the
  normal components of (x - y), which removes the O(s²·k) shrinkage of the smoothing
  at bends and corners.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.geometry import as_coords, moving_average

__all__ = ["arc_windows", "auto_window", "normal_vector"]

_COLLINEAR = 1e-12
_ARC_ALPHA = 1.0 / 3.0  # spacing exponent of the arc-length bound (see arc_windows)
_BLOCK = 8192  # columns per cache-sized block of _circle_step


def _box_neighbours(p: np.ndarray, s: int, pad: int) -> tuple[np.ndarray, np.ndarray]:
    """Means of the s points before / after each interior point of a padded (d, n+2·pad)
    array; returns two (d, n) arrays."""
    n = p.shape[1] - 2 * pad
    if s == 1:
        return p[:, pad - 1:pad - 1 + n], p[:, pad + 1:pad + 1 + n]
    cs = np.zeros((p.shape[0], p.shape[1] + 1))
    np.cumsum(p, axis=1, out=cs[:, 1:])
    left = (cs[:, pad:pad + n] - cs[:, pad - s:pad - s + n]) / s
    right = (cs[:, pad + s + 1:pad + s + 1 + n] - cs[:, pad + 1:pad + 1 + n]) / s
    return left, right


def _end_lines(y: np.ndarray, f0: int, f1: int, regress: bool
               ) -> list[tuple[np.ndarray, np.ndarray, float, float]]:
    """Least-squares lines through the first f0 / last f1 points of a (d, n) open
    sequence: (centroid g (d, 1), outward unit direction t (d,), position c of the end
    along t, spacing h > 0), so the padding points are g + t·(c + k·h), k = 1, 2, ….

    ``regress=False`` (paper preset): c is the end point's projection and h its distance
    to the innermost fit point's over f − 1. ``regress=True`` (arc-length windows): c
    and h are the intercept and slope of the least-squares fit τ_j ≈ c − h·j of the
    projections τ_j against the index j (j = 0 at the end), so a noisy end point or one
    that the ordering left inside the band neither shortens nor crowds the padding.
    """
    out = []
    for seg in (y[:, :f0], y[:, -f1:][:, ::-1]):
        g = seg.mean(axis=1, keepdims=True)
        d = seg - g
        _, _, vt = np.linalg.svd(d.T, full_matrices=False)
        t = vt[0]
        tau = t @ d
        if regress:
            j = np.arange(len(tau)) - 0.5 * (len(tau) - 1)
            slope = float(j @ tau) / max(float(j @ j), 1e-300)  # τ is centred
            if slope > 0:  # orient t outward (τ grows towards the end, j = 0)
                t, tau, slope = -t, -tau, -slope
            h = max(-slope, 1e-12)
            out.append((g, t, 0.5 * (len(tau) - 1) * h, h))
            continue
        if tau[-1] > tau[0]:  # orient t outward (from the interior towards the end)
            t, tau = -t, -tau
        h = max((tau[0] - tau[-1]) / max(len(tau) - 1, 1), 1e-12)
        out.append((g, t, tau[0], h))
    return out


def _pad(y: np.ndarray, closed: bool, pad: int, fit: int | tuple[int, int],
         regress: bool = False) -> np.ndarray:
    """(d, n) → (d, n + 2·pad): wrapped (closed) or line-extrapolated (open) ends; the
    lines are fitted to the first / last ``fit`` points (one count, or one per end), see
    :func:`_end_lines`."""
    n = y.shape[1]
    if closed:
        if pad <= n:
            return np.concatenate([y[:, n - pad:], y, y[:, :pad]], axis=1)
        idx = np.arange(-pad, n + pad) % n
        return y[:, idx]
    f0, f1 = (fit, fit) if isinstance(fit, int) else fit
    ends = []
    for (g, t, c, h), first in zip(_end_lines(y, min(f0, n), min(f1, n), regress),
                                   (True, False)):
        k = np.arange(pad, 0, -1) if first else np.arange(1, pad + 1)
        ends.append(g + t[:, None] * (c + k * h))
    return np.concatenate([ends[0], y, ends[1]], axis=1)


def _circle_step(left: np.ndarray, p: np.ndarray, right: np.ndarray, out: np.ndarray,
                 k: np.ndarray | None) -> None:
    """Displacement X·n towards the centre of the circle through (left, p, right) and
    its curvature k; (d, m) blocks.

    With a = left − p, b = right − p the centre offset c satisfies a·c = |a|²/2 and
    b·c = |b|²/2, so for the chord midpoint m = (a + b)/2, m·c = (|a|² + |b|²)/4, and
    the step X·n = c (m·c)/|c|² with c = αa + βb (α = |b|²(|a|²−a·b)/(2|a×b|²),
    β = |a|²(|b|²−a·b)/(2|a×b|²)) reduces to

        step = [a (|a|²−a·b)/|a|² + b (|b|²−a·b)/|b|²] · (|a|²+|b|²) / (2|a−b|²),

    which needs no division by |a×b|² and is exactly 0 for collinear triples (the
    limit of a circle of infinite radius). k = 2 √(|a×b|² / (|a|²|b|²|a−b|²)).
    Coincident neighbours (|a|, |b| or |a−b| = 0) get zero displacement.

    Called on blocks of ``_BLOCK`` columns (see :func:`normal_vector`) so that its
    ~20 temporaries stay in the CPU cache; writes the step into ``out`` and the
    curvature into ``k`` (skipped when None).
    """
    a = np.subtract(left, p, out=out)
    b = right - p
    aa = np.einsum("ij,ij->j", a, a)
    bb = np.einsum("ij,ij->j", b, b)
    ab = np.einsum("ij,ij->j", a, b)
    with np.errstate(divide="ignore", invalid="ignore"):
        s_ = aa + bb
        q = s_ - ab
        q -= ab  # |a − b|²
        if k is not None:
            den = aa * bb
            np.multiply(den, q, out=k)
            den -= ab * ab
            np.maximum(den, 0.0, out=den)
            np.divide(den, k, out=k)
            np.sqrt(k, out=k)
            k *= 2.0
        q *= 2.0
        np.divide(s_, q, out=q)  # (|a|²+|b|²) / (2|a−b|²)
        u = np.subtract(aa, ab, out=s_)
        u /= aa
        u *= q
        v = np.subtract(bb, ab, out=aa)
        v /= bb
        v *= q
    a *= u
    b *= v
    a += b
    # u and v carry q as a factor, so their finiteness covers q's
    bad = ~np.isfinite(u + v)
    if bad.any():
        a[:, bad] = 0.0
        if k is not None:
            k[bad] = 0.0


def _run_mask(side: np.ndarray, min_run: int, closed: bool) -> np.ndarray:
    """True where ``side`` (−1/0/+1) belongs to a run of ≥ min_run equal non-zero values."""
    n = len(side)
    shift = 0
    if closed:
        change = np.flatnonzero(side != np.roll(side, 1))
        if len(change) == 0:
            return np.full(n, side[0] != 0 and n >= min_run)
        shift = int(change[0])
        side = np.roll(side, -shift)
    starts = np.flatnonzero(np.r_[True, side[1:] != side[:-1]])
    lengths = np.diff(np.r_[starts, n])
    mask = np.repeat((lengths >= min_run) & (side[starts] != 0), lengths)
    return np.roll(mask, shift) if shift else mask


def auto_window(xyz: np.ndarray, closed: bool = False, factor: float = 10.0,
                sigma: float | None = None) -> int:
    """Half-width s of the neighbour means for ``window=0``.

    The roughness of the sequence, ρ = median |p_i − (p_{i−1} + p_{i+1})/2| ≈ 1.44·σ (2D)
    or 1.88·σ (3D) for Gaussian noise σ ≫ spacing, and the spacing h = median distance
    between points ``g`` apart on a 15-point running mean give s = round(factor·σ̂ / h) clipped to
    [1, n/12]. For clean, sparse sequences this returns 1 (the paper's neighbours).
    ``factor=10`` suits the Normal Vector method with ``unshrink`` (measured on noisy
    arcs and circles: 8–12 is the plateau). ``sigma``: the noise σ the caller has
    measured, used instead of the roughness estimate (whose constants assume scatter in
    every direction: for scatter across the curve only it reads ≈ 0.57 σ in 2D and
    0.77 σ in 3D; Gravity's ordered window passes the σ̂ per normal direction).
    """
    x = np.asarray(xyz, dtype=np.float64)
    n = len(x)
    mid = 0.5 * (x[:-2] + x[2:])
    # p_i - mid_i has per-axis std sqrt(1.5)·σ; median of its norm = sqrt(1.5)·σ·c_d
    c_d = 1.1774 if x.shape[1] == 2 else 1.5382
    if sigma is None:
        sigma = np.median(np.linalg.norm(x[1:-1] - mid, axis=1)) / (1.2247 * c_d)
    k = min(15, max(n // 8, 1))
    cs = np.cumsum(np.vstack([np.zeros((1, x.shape[1])), x]), axis=0)
    sm = (cs[k:] - cs[:-k]) / k
    g = max(k, 1)
    h = np.median(np.linalg.norm(sm[g:] - sm[:-g], axis=1)) / g if len(sm) > g else 0.0
    if h <= 0:
        return 1
    return int(np.clip(round(factor * sigma / h), 1, max(1, n // 12)))


def _window_sums(p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Sums of the columns lo_i … hi_i − 1 of a (d, N) array: one cumulative sum and
    two gathers, O(N) whatever the window widths."""
    cs = np.zeros((p.shape[0], p.shape[1] + 1))
    np.cumsum(p, axis=1, out=cs[:, 1:])
    return np.take(cs, hi, axis=1) - np.take(cs, lo, axis=1)


def _end_fit(wl: np.ndarray, wr: np.ndarray) -> tuple[int, int]:
    """Points in the end-line fits of :func:`_pad`: the first (last) point's window."""
    return max(3, 2 * int(wr[0]) + 1), max(3, 2 * int(wl[-1]) + 1)


def arc_windows(xyz: np.ndarray, s: int, closed: bool = False, *, passes: int = 2,
                alpha: float = _ARC_ALPHA) -> tuple[np.ndarray, np.ndarray]:
    """Per-point neighbour counts for ``window=0``: at most s points, and no more than
    an arc length ℓ_i on either side of point i.

    Parameters
    ----------
    xyz : (n, d) float64 ordered points.
    s : global half-width in points (from :func:`auto_window`), 1 ≤ s.
    closed : the sequence wraps around.
    passes : arc-length estimates (the first from means of 2s + 1 points, each
        further one from means over the previous pass's windows); 2 is enough.
    alpha : exponent of the spacing in ℓ_i (0 = one arc length everywhere).

    Returns
    -------
    wl, wr : (n,) int64 in [1, s]: point i's neighbour means are taken over
        p_{i−wl_i} … p_{i−1} and p_{i+1} … p_{i+wr_i}.

    Notes
    -----
    :func:`auto_window` gives s ≈ 10 σ̂/h̃ from *global* medians; a window of s points
    spans s·h_i of curve, so where the spacing h_i is 10× the median (the sparse part
    of a variable-density scan) the means reach 10× as far, cut the bends and the step
    and twicing pass flatten the curve there. The window is therefore also bounded in
    arc length:

    - t_i, the arc length along the sequence, is the length of the polyline through
      the running means m_i = mean(p_{i−wl_i} … p_{i+wr_i}). Its steps carry the noise
      only as (p_{i+wr+1} − p_{i−wl})/(wl + wr + 1), ≈ √2·σ/(2s + 1) ≈ 0.07·h̃ per
      axis for the automatic s, so t is the arc length to a few per cent even where
      the raw steps are pure noise. Open ends continue t at the spacing of the padding
      points (the end-line fits of :func:`_end_lines`), closed ones periodically.
    - ℓ_i = s·h̃·(h_i/h̃)^α with h̃ the median step (so uniform sampling keeps
      wl = wr = s) and h_i the mean step over point i's window. The bias–variance
      balance of a local mean, bias ∝ κ ℓ² against variance ∝ σ² h/ℓ, puts the best ℓ
      at ∝ (σ² h / κ²)^{1/5}: a longer arc where the points are sparse, though far less
      than proportionally. α = 1/3 measured best on the variable-density clouds
      (0.2–0.5 is a plateau; α = 1, a pure point count, is the failure above).
    - wl_i = min(s, #{j < i : t_i − t_j ≤ ℓ_i}), wr_i likewise (``searchsorted`` on
      the sorted t, O(n log n) once, not per iteration). The cap s keeps the dense
      parts and corners as they were: there the running-mean polyline cuts the corner,
      so t under-measures the arc and an uncapped window would grow and round it.

    A second pass repeats the estimate with means over the new, shorter windows,
    which no longer cut the bends of the sparse stretches.
    """
    y = np.ascontiguousarray(np.asarray(xyz, dtype=np.float64).T)
    n = y.shape[1]
    s = int(np.clip(s, 1, max(1, (n - 1) // 2 if closed else n // 4)))
    wl = np.full(n, s, np.int64)
    wr = wl.copy()
    ip = np.arange(n)
    ell = 0.0
    k = np.arange(s, 0, -1)
    for it in range(passes):
        pad = int(max(wl.max(), wr.max()))
        fit = _end_fit(wl, wr)
        p = _pad(y, closed, pad, fit, regress=True)
        m = _window_sums(p, ip + pad - wl, ip + pad + wr + 1) / (wl + wr + 1)
        dm = np.diff(m, axis=1, append=m[:, :1]) if closed else np.diff(m, axis=1)
        step = np.sqrt(np.einsum("ij,ij->j", dm, dm))
        if it == 0:
            ell = s * float(np.median(step))
        if not ell > 0:  # a degenerate sequence: keep the point-count window
            break
        t = np.concatenate([[0.0], np.cumsum(step)])
        if closed:  # t[n] is the loop length
            ext = np.concatenate([t[n - s:n] - t[n], t[:n], t[:s] + t[n]])
            t = t[:n]
        else:  # continue t at the padding points' spacing
            (*_, h0), (*_, h1) = _end_lines(y, min(fit[0], n), min(fit[1], n), True)
            ext = np.concatenate([t[0] - h0 * k, t, t[-1] + h1 * k[::-1]])
        li: float | np.ndarray = ell
        if alpha and it > 0:  # spacing over the previous windows
            hi = (ext[s + ip + wr] - ext[s + ip - wl]) / (wl + wr)
            li = ell * (hi / np.median(hi)) ** alpha
        wl = np.clip(s + ip - np.searchsorted(ext, t - li, "left"), 1, s)
        wr = np.clip(np.searchsorted(ext, t + li, "right") - 1 - s - ip, 1, s)
    return wl, wr


def normal_vector(
    xyz: np.ndarray,
    *,
    closed: bool = False,
    iterations: int = 5,
    w0: float = 0.5,
    a: float = 1.0,
    adaptive: Literal["paper", "scaled", "off"] = "paper",
    min_run: int = 3,
    window: int = 1,
    unshrink: bool = False,
) -> np.ndarray:
    """Smooth an ordered sequence with the Normal Vector method.

    Parameters
    ----------
    xyz : (n, d) float64, d ∈ {2, 3}
        Ordered points (the row order follows the curve), coordinates in cloud units.
    closed : the last point connects back to the first (neighbours wrap around).
    iterations : number of smoothing passes (paper: 5).
    w0 : initial uniform weight (paper: 0.5); 1 moves a point onto its chord.
    a : curvature sensitivity of the adaptive weight w = 1/(1 + a·k), in cloud length
        units (a·k is dimensionless). Useful range: 0.1–10 × the feature radius.
    adaptive : ``"paper"`` w = 1/(1 + a·k), ``"scaled"`` w = w0/(1 + a·k), ``"off"``.
    min_run : minimum run of same-side original points that triggers the adaptive
        weight (paper: 3).
    window : half-width s of the neighbour means (paper: 1 = immediate neighbours;
        0 = automatic, see :func:`auto_window`).
    unshrink : add back the window-averaged normal residual after the last pass.

    Returns
    -------
    (n, d) float64 smoothed points, same order and count as the input.

    Notes
    -----
    Each pass costs O(n·d) vectorised operations (no loop over points).
    """
    x = as_coords(xyz, f"normal_vector ({'closed' if closed else 'open'} sequence)",
                  3 if closed else 4, spread=True)
    n, d = x.shape
    if iterations < 0:
        raise InputError(f"iterations must be ≥ 0 (got {iterations})")
    s = auto_window(x, closed) if window == 0 else int(window)
    if s < 1:
        raise InputError(f"window must be ≥ 1, or 0 for automatic (got {window})")
    if closed and 2 * s + 1 > n:
        raise InputError(f"window {s} needs at least {2 * s + 1} points on a closed curve "
                         f"(got {n}); use a smaller window")
    xt = np.ascontiguousarray(x.T)
    arc = arc_windows(x, s, closed) if window == 0 else None  # (wl, wr) per point
    if arc is None:
        pad, fit = max(2, s), max(3, 2 * s + 1)
    else:
        pad, fit = max(2, int(arc[0].max()), int(arc[1].max())), _end_fit(*arc)
        ip = np.arange(pad, pad + n)
        lo_l, hi_r = ip - arc[0], ip + 1 + arc[1]
        inv_l, inv_r = 1.0 / arc[0], 1.0 / arc[1]
        cs = np.zeros((d, n + 2 * pad + 1))  # cumulative sums of the padded sequence
    y = xt.copy()
    w = np.full(n, float(w0))
    want_k = adaptive != "off"
    step = np.empty((d, min(n, _BLOCK)))
    k = np.empty(n)
    side = np.empty(n, np.int8)
    t_buf = np.empty_like(y) if d == 2 else None
    for _ in range(iterations):
        p = _pad(y, closed, pad, fit, arc is not None)  # a copy: points move from the old places
        if arc is None:
            left, right = _box_neighbours(p, s, pad)
        else:  # means of the wl_i points before and the wr_i points after p_i
            np.cumsum(p, axis=1, out=cs[:, 1:])
            left = cs[:, pad:pad + n] - np.take(cs, lo_l, axis=1)
            left *= inv_l
            right = np.take(cs, hi_r, axis=1)
            right -= cs[:, pad + 1:pad + 1 + n]
            right *= inv_r
        for i0 in range(0, n, _BLOCK):  # cache-sized blocks: memory traffic is the cost
            sl = slice(i0, min(i0 + _BLOCK, n))
            st = step[:, : sl.stop - i0]
            _circle_step(left[:, sl], y[:, sl], right[:, sl], st, k[sl] if want_k else None)
            st *= w[sl]  # still ∝ the centre offset (w > 0): the 3D side direction
            y[:, sl] += st  # y is a private copy
            if want_k and d == 3:  # inside/outside of the bend: along the centre offset
                np.sign(np.einsum("ij,ij->j", xt[:, sl] - y[:, sl], st), out=side[sl],
                        casting="unsafe")
        if not want_k:
            continue
        if d == 2:  # left/right of the moved curve: sign of its tangent × (x − y)
            t = t_buf
            np.subtract(y[:, 2:], y[:, :-2], out=t[:, 1:-1])
            t[:, 0] = y[:, 1] - (y[:, -1] if closed else y[:, 0])
            t[:, -1] = (y[:, 0] if closed else y[:, -1]) - y[:, -2]
            for i0 in range(0, n, _BLOCK):
                sl = slice(i0, min(i0 + _BLOCK, n))
                r = xt[:, sl] - y[:, sl]
                c0, c1 = t[0, sl] * r[1], t[1, sl] * r[0]
                np.subtract((c0 > c1).view(np.int8), (c0 < c1).view(np.int8), out=side[sl])
        mask = _run_mask(side, min_run, closed)
        num = w0 if adaptive == "scaled" else 1.0
        for i0 in range(0, n, _BLOCK):
            sl = slice(i0, min(i0 + _BLOCK, n))
            kk = k[sl]
            kk *= a
            kk += 1.0
            np.divide(num, kk, out=kk)
            w[sl] = np.where(mask[sl], kk, w0)
    if unshrink and iterations > 0:
        # twicing: window mean of the residual vectors x - y, minus its tangential part
        # (vector form: per-point normals flip sign on flat stretches)
        if arc is None:
            mean = np.ascontiguousarray(moving_average((xt - y).T, s, closed, "edge").T)
            p = _pad(y, closed, pad, fit)
            t = p[:, pad + s:pad + s + n] - p[:, pad - s:pad - s + n]
        elif closed:  # the same over the arc-length windows i − wl_i … i + wr_i
            rp = _pad(xt - y, True, pad, 1)
            mean = _window_sums(rp, lo_l, hi_r) / (arc[0] + arc[1] + 1)
        else:  # open: cut at the ends (a padding point has no residual of its own)
            lo, hi = np.maximum(lo_l - pad, 0), np.minimum(hi_r - pad, n)
            mean = _window_sums(xt - y, lo, hi) / (hi - lo)
        if arc is not None:
            p = _pad(y, closed, pad, fit, True)
            t = np.take(p, hi_r - 1, axis=1) - np.take(p, lo_l, axis=1)
        t = t / np.maximum(np.sqrt(np.einsum("ij,ij->j", t, t)), 1e-300)
        y = y + mean - t * np.einsum("ij,ij->j", mean, t)
    return np.ascontiguousarray(y.T)
