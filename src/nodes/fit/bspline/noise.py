"""The noise σ of an ordered point sequence: the scatter across the curve, from local
quadratic fits to blocks of consecutive points (robust medians), for the whole sequence
(:func:`estimate_noise`) or point by point along it (:func:`local_noise`).

A block of consecutive points holds an outlier of the sequence (a spike: a point the
scan put far off the curve) whatever its distance, and one spike swamps the block's
RSS; with a fraction p of spikes, (1 − p)ʷ of the blocks of w points are clean, so the
median over blocks stands only while p < 1 − 0.5^(1/w) (3.4 % at w = 20).
:func:`block_scatter` leaves each block's spikes out of its fit first, for the callers
that then leave the outliers out themselves (``drop_spikes``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from curveflow.nodes.geometry import (
    CHI_MEDIAN,
    as_coords,
    median_chi2,
    quadratic_residuals,
    quadratic_scatter,
    scatter_sigma,
)

__all__ = ["StrideSearch", "block_scatter", "estimate_noise", "local_noise", "noise_and_stride",
           "stride_search"]

SPIKE_RESIDUAL = 6.0  # a spike: farther than this × its block's robust σ from its quadratic
SPIKE_DISTANCE = 5.0  # or than this × the median distance from the block's median point


def _robust_sigma(r: np.ndarray, kept: np.ndarray, d: int) -> np.ndarray:
    """(b,) σ per block from the residual norms r (b, w) of its kept points: their
    median / the median of the χ distribution with d − 1 degrees of freedom."""
    return np.nanmedian(np.where(kept, r, np.nan), axis=1) / CHI_MEDIAN[d - 1]


def block_scatter(groups: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The quadratic scatter of blocks of consecutive points, their spikes left out.

    Parameters
    ----------
    groups : (b, w, d) float64 blocks of ordered points.

    Returns
    -------
    rss : (b,) float64 :func:`~curveflow.nodes.geometry.quadratic_scatter`'s RSS where
        a block has no spike; else the RSS of its m kept points scaled to w points,
        RSS_m · median(χ²_{(w−3)(d−1)}) / median(χ²_{(m−3)(d−1)}) (so the blocks share
        one χ² law), or +inf when fewer than w/2 are kept.
    t : (b, w) float64 principal coordinates (of the refit, for blocks with spikes).
    kept : (b, w) bool, the points not taken for spikes.

    Notes
    -----
    A spike is a point farther than SPIKE_DISTANCE × the block's median distance from
    its coordinate-wise median point (a far spike would turn the block's PCA frame), or
    whose residual from the block's quadratic exceeds SPIKE_RESIDUAL × the block's
    robust σ (median residual norm / the χ_{d−1} median). Blocks with spikes are
    refitted without them, the residual test repeated on the refit (a point wrongly
    left out comes back), and refitted once more. Gaussian scatter passes a 6σ test
    but for 2 × 10⁻⁹ of its points, so clean blocks keep the plain fit, bitwise; a
    corner inside a block, which the quadratic does not follow, rarely reaches 6σ.

    In the blocks with spikes the refits also test each point's place along the block
    (:func:`_in_place`): a spike that lands in the band, but past the block's end or
    away from where its index puts it, is on the quadratic (beyond the block's end its
    leverage is ≈ 1) and passes the residual test, yet it turns the block's principal
    coordinates against the sequence, so the block reads as a blob and the stride
    doubles (measured: a closed 4021-point cloud with 10 % spikes, σ = 0.03, stride 64
    and σ̂ = 1.38 σ; now 16 and 0.97 σ). Only there: the place residuals of clean
    blocks are not Gaussian (the random gaps of the sampling add up along a block),
    and a 6σ test on them leaves out 1.6 × 10⁻⁴ of clean points (measured on 40 clean
    clouds, 2.6 million block points), which would move a clean σ̂.
    """
    _, w, d = groups.shape
    res, t = quadratic_residuals(groups)
    rss = (res ** 2).sum(axis=(1, 2))
    dist = np.linalg.norm(groups - np.median(groups, axis=1, keepdims=True), axis=2)
    near = dist <= SPIKE_DISTANCE * np.median(dist, axis=1, keepdims=True)
    r = np.linalg.norm(res, axis=2)
    kept = near & (r <= SPIKE_RESIDUAL * _robust_sigma(r, near, d)[:, None])
    spiky = np.flatnonzero(~kept.all(axis=1))
    if not len(spiky):
        return rss, t, kept
    g, near_s, floor = groups[spiky], near[spiky], max(w // 2, 4)

    def refit(k: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        use = k | (k.sum(axis=1) < floor)[:, None]  # too few kept: all (dropped below)
        return *quadratic_residuals(g, use.astype(np.float64)), use

    k = kept[spiky]
    for _ in range(2):  # the test again on the refit: a point wrongly left out comes back
        res_k, t_k, use = refit(k)
        r_k = np.linalg.norm(res_k, axis=2)
        k = near_s & (r_k <= SPIKE_RESIDUAL * _robust_sigma(r_k, use, d)[:, None]) \
            & _in_place(t_k, use)
    res_k, t_k, _use = refit(k)
    m = k.sum(axis=1)
    rss_k = (res_k ** 2 * k[:, :, None]).sum(axis=(1, 2))
    full = median_chi2((w - 3) * (d - 1))
    rss[spiky] = np.where(m >= floor, rss_k * full / median_chi2(np.maximum(m - 3, 1) * (d - 1)),
                          np.inf)
    t[spiky], kept[spiky] = t_k, k & (m >= floor)[:, None]
    return rss, t, kept


def _in_place(t: np.ndarray, use: np.ndarray) -> np.ndarray:
    """(b, w) bool: does each point sit along its block where its place in the sequence
    puts it? In a block that follows the sequence the principal coordinate grows
    steadily with the index j: the residual aⱼ of tⱼ from the least-squares line
    t ≈ α + βj over the points ``use`` (b, w) is within SPIKE_RESIDUAL × the robust
    σ of a (median |a| / the χ₁ median, over ``use``). t: (b, w) principal
    coordinates (cloud units)."""
    wt = use.astype(np.float64)
    j = np.arange(t.shape[1], dtype=np.float64)
    cnt = np.maximum(wt.sum(axis=1, keepdims=True), 1.0)
    j0 = j - (wt * j).sum(axis=1, keepdims=True) / cnt
    t0 = t - (wt * t).sum(axis=1, keepdims=True) / cnt
    beta = (wt * j0 * t0).sum(axis=1, keepdims=True) / np.maximum(
        (wt * j0 * j0).sum(axis=1, keepdims=True), 1e-300)
    a = np.abs(t0 - beta * j0)
    return a <= SPIKE_RESIDUAL * _robust_sigma(a, use, 2)[:, None]


def estimate_noise(xyz: np.ndarray, window: int = 20, drop_spikes: bool = False) -> float:
    """σ of the scatter perpendicular to an ordered curve, per normal direction.

    Parameters
    ----------
    xyz : (n, d) float64 ordered points, n ≥ 8.
    window : points per local fit.
    drop_spikes : leave each block's spikes out of its fit (:func:`block_scatter`):
        the σ̂ of the band itself, for a caller that then leaves the outliers out
        (fit.primitives, analyze.arch; fit.bspline once it has found spikes in the
        sequence, its step 5).

    Notes
    -----
    Consecutive blocks of ``window`` points get a local frame (PCA) and a quadratic
    y(x) fit of each normal coordinate; σ² = median(block RSS) / median(χ²_k),
    k = (window − 3)(d − 1), robust to outliers and corners. A block's principal axis
    must run along the sequence (|corr(index, principal coordinate)| ≥ 0.9 in the
    median block) for its frame to be meaningful; on dense clouds a block of
    consecutive points is a blob across the noise band, so blocks are taken from every
    s-th point with the smallest stride s = 1, 2, 4, … that passes.
    """
    return noise_and_stride(xyz, window, drop_spikes)[0]


def noise_and_stride(xyz: np.ndarray, window: int = 20, drop_spikes: bool = False
                     ) -> tuple[float, int]:
    """σ (see :func:`estimate_noise`) and the stride at which ordered blocks cohere."""
    found = stride_search(xyz, window, drop_spikes)
    return found.sigma, found.stride


COHERENT = 0.9  # the median block's |corr(index, principal coordinate)|
MIN_BLOCKS = 4  # fewer disjoint blocks: the search stops, the sequence read as one blob


@dataclass(frozen=True)
class StrideSearch:
    """What :func:`stride_search` found: σ̂ (per normal direction, units of the
    points), the stride s, the median block coherence at s and the number of disjoint
    blocks of ``window`` points at stride s the sequence holds."""

    sigma: float
    stride: int
    coherence: float
    blocks: int

    @property
    def coheres(self) -> bool:
        """The search ended at blocks that run along the sequence (median coherence
        ≥ COHERENT), not at too few of them (< MIN_BLOCKS)."""
        return self.coherence >= COHERENT and self.blocks >= MIN_BLOCKS


def stride_search(xyz: np.ndarray, window: int = 20, drop_spikes: bool = False
                  ) -> StrideSearch:
    """The smallest stride s = 1, 2, 4, … at which blocks of ``window`` points, every
    s-th of the sequence, run along it (:func:`estimate_noise`'s search), and σ̂ there.

    At most 512 evenly spread blocks per stride; the search stops at the first stride
    whose median block has |corr(index, principal coordinate)| ≥ COHERENT, or when
    fewer than MIN_BLOCKS disjoint blocks fit (then the last σ̂ stands, and
    ``coheres`` is False: no block long enough to leave the band's width behind fits
    the sequence four times — a blob, or points in no curve order)."""
    pts = as_coords(xyz, "points for noise estimation", 8)
    n, d = pts.shape
    w = int(min(window, n // 2))
    best, coherence, nb = None, 0.0, 0
    stride = 1
    while n // (w * stride) >= 1:
        nb = min(n // (w * stride), 512)  # at most 512 evenly spread blocks per stride
        start = np.linspace(0, n - w * stride, nb).astype(np.int64)
        blocks = pts[start[:, None] + stride * np.arange(w)]
        rss, x, kept = block_scatter(blocks) if drop_spikes else (*quadratic_scatter(blocks),
                                                                  None)
        best = scatter_sigma(rss, w, d)
        # the block's principal axis must follow the sequence, not cross the band
        coherence = float(np.median(_coherence(x, kept)))
        if coherence >= COHERENT or nb < MIN_BLOCKS:
            break
        stride *= 2
    return StrideSearch(float(best if best is not None else 0.0), stride, coherence,
                        int(n // (w * stride)))


def local_noise(xyz: np.ndarray, stride: int | None = None, window: int = 20,
                blocks: int = 512, drop_spikes: bool = False) -> np.ndarray:
    """σ̂ᵢ² of the scatter across an ordered curve at each of its points.

    Parameters
    ----------
    xyz : (n, d) float64 ordered points, n ≥ 8.
    stride : the smallest stride tried (default: that of :func:`noise_and_stride`, at
        which the median block follows the sequence).
    window : points per block.
    blocks : at most this many blocks, centred on evenly spread points.
    drop_spikes : leave each block's spikes out of its fit (:func:`block_scatter`, as
        :func:`estimate_noise`): the σ̂ᵢ of the band itself, for a caller that leaves
        the outliers out (fit.bspline); clean blocks give the plain σ̂ᵢ, bitwise.

    Returns
    -------
    (n,) float64 σ̂ᵢ² > 0 (squared units of ``xyz``), per normal direction.

    Notes
    -----
    Each block centre gets the block of w = ``window`` points at stride s centred on it
    (shifted inwards at the ends) and its quadratic residual rss
    (:func:`~curveflow.nodes.geometry.quadratic_scatter`, ≈ σ² χ²_k, k = (w − 3)(d − 1)).
    The stride is chosen per centre, the smallest s = ``stride``, 2·``stride``, … whose
    blocks follow the
    sequence there (running median of |corr(index, principal coordinate)| ≥ 0.9, as
    :func:`noise_and_stride` asks of the median block): where the scatter is wide for
    the spacing, consecutive points make a blob across the band whose PCA frame lies
    across the curve and hides the noise. σ̂² = running median of rss over 2⌊w/2⌋ + 1
    neighbouring centres / median(χ²_k) (one block at a corner or an outlier does not
    count), interpolated by index to every point: the noise read over ≈ 1/25 of the
    sequence, fine enough to follow a noise width that changes along it. Cost
    O(blocks · w d² · log n), vectorised.
    """
    pts = as_coords(xyz, "points for noise estimation", 8)
    n, d = pts.shape
    w = int(min(window, n // 2))
    centre = np.unique(np.linspace(0, n - 1, min(n, blocks)).round().astype(np.int64))
    h = min(w // 2, (len(centre) - 1) // 2)
    rss = np.full(len(centre), np.nan)
    stride = noise_and_stride(pts, window)[1] if stride is None else max(int(stride), 1)
    while stride > 1 and (w - 1) * stride >= n:
        stride //= 2
    while np.isnan(rss).any() and (w - 1) * stride < n:
        reach = (w - 1) * stride
        unset = np.flatnonzero(np.isnan(rss))
        # the running median at a centre reads the 2h + 1 centres around it (the ends
        # repeated): blocks only for the centres still unset and those around them
        window = np.clip(unset[:, None] + np.arange(-h, h + 1), 0, len(centre) - 1)
        near = np.zeros(len(centre), dtype=bool)
        near[window] = True
        start = np.clip(centre[near] - reach // 2, 0, n - 1 - reach)
        group = pts[start[:, None] + stride * np.arange(w)]
        level, t, kept = block_scatter(group) if drop_spikes else (*quadratic_scatter(group),
                                                                   None)
        coherence, block_rss = np.zeros(len(centre)), np.zeros(len(centre))
        coherence[near], block_rss[near] = _coherence(t, kept), level
        take = unset[(np.median(coherence[window], axis=1) >= COHERENT)
                     | ((w - 1) * 2 * stride >= n)]
        rss[take] = block_rss[take]
        stride *= 2
    s2 = _running_median(rss, h) / median_chi2((w - 3) * (d - 1))
    finite = np.isfinite(s2)  # not so where most blocks around had too few points kept
    top = float(s2[finite].max()) if finite.any() else 0.0
    s2 = np.maximum(np.where(finite, s2, top), 1e-24 * max(top, 1e-300))
    return np.interp(np.arange(n), centre, s2)


def _coherence(t: np.ndarray, kept: np.ndarray | None = None) -> np.ndarray:
    """(b,) |corr(index, principal coordinate)| of each block's (b, w) principal
    coordinates: ≈ 1 where the block runs along the sequence, low where its points make
    a blob across the noise band. ``kept`` (b, w): over those points only, in the
    blocks where some are not (:func:`block_scatter`'s spikes)."""
    idx = np.arange(t.shape[1]) - 0.5 * (t.shape[1] - 1)
    out = np.abs(t @ idx) / (np.linalg.norm(t, axis=1) * np.linalg.norm(idx) + 1e-300)
    part = np.flatnonzero(~kept.all(axis=1)) if kept is not None else []
    if len(part):
        wt = kept[part].astype(np.float64)
        cnt = np.maximum(wt.sum(axis=1, keepdims=True), 1.0)
        i0 = idx - (wt * idx).sum(axis=1, keepdims=True) / cnt
        t0 = t[part] - (wt * t[part]).sum(axis=1, keepdims=True) / cnt
        out[part] = np.abs((wt * t0 * i0).sum(axis=1)) / (np.sqrt(
            (wt * t0 * t0).sum(axis=1) * (wt * i0 * i0).sum(axis=1)) + 1e-300)
    return out


def _running_median(v: np.ndarray, h: int) -> np.ndarray:
    """Median of v over the 2h + 1 values centred on each (ends padded by repetition)."""
    return np.median(sliding_window_view(np.pad(v, h, mode="edge"), 2 * h + 1), axis=1)
