"""Does a stored order follow one curve where the geometry alone sees none?

At high noise the cloud analysis (:mod:`curveflow.nodes.analyze.cloud`) can refuse an
ordered section that is a curve: a neighbourhood wide enough to cross the noise band
spans a corner or a bend, so no group size is elongated (step 2), or the skeleton of
the band comes out short for its width (step 4). The points' stored order still says
where the curve runs — the Gravity chain on the order scores d% 83–95 on such
sections (angular, smoothly joined, 2D and 3D, σ = 0.04 of a unit-sized shape,
2026-12-18). :func:`order_evidence` measures whether the order can be trusted with
that, from the sequence alone; each test has a case it rules out:

1. **the order coheres**: blocks of 20 points, every s-th of the sequence, run along it
   (the median block's |corr(index, principal coordinate)| ≥ 0.9) for some stride s
   while at least 4 disjoint such blocks fit
   (:func:`~curveflow.nodes.fit.bspline.noise.stride_search`, whose σ̂ is then the noise
   across the order; each block's spikes left out, so an outlier stored in the sequence
   does not turn its block across the band). Points in no curve order never cohere, nor
   does an area sorted along one axis (a plate or a wide strip by x): a block runs along
   the sequence only once it is longer than the area is wide, and then fewer than four
   fit — the test is an aspect ratio the order must show.
2. **the noise sets the steps**: the median step between consecutive points is ≤
   STEP_SIGMAS (3) × σ̂. Noise-dominated consecutive points are 1.13 σ (2D) or 1.77 σ
   (3D) apart on average; where the steps exceed the band, the geometry's neighbourhoods
   resolve a curve unless it folds closer than its own sampling (a surface scanned line
   by line, taken in serpentine order), and there the order is no evidence of one curve.
3. **long for its band**: the Gravity-smoothed sequence (``gravity_ordered``, the auto
   preset's fixed window with uniform weights) is ≥ MIN_LENGTH (20) σ̂ long. The geometry asks
   for a skeleton 4 band radii long, and at its curve scale the radius is ≈ 4.3–7 σ̂: ≈
   20 σ̂.
4. **no folds**: of up to 2,000 points spread along the sequence, at most FOLD_SHARE
   (5 %) have a neighbour within ρ = 3 σ̂ that lies more than 4ρ from them along the
   smoothed sequence (arc length, counted both ways round, so a loop's ends are near
   each other). Both counted among the points within IN_PLACE (4) σ̂ of their own
   smoothed position (all but 3 × 10⁻⁴ of a Gaussian band in 2D or 3D): an outlier
   stored in the sequence is out of its place, and one that lands in the band of another
   stretch is no fold (3 % of uniform outliers put 5–9 % of the points of angular
   sections at σ 0.04 next to one). A surface scanned in rows spaced like the noise
   passes 1–3 — each row is a band — but each row's points have the next row's within ρ
   (62–68 % of them, measured on 1,000- to 20,000-point rasters).

Set on fresh shapes 94900–94903 and 95000–95001 (σ 0.02–0.06, n 500–3000,
2026-12-18): the refused ordered sections give L ≥ 24 σ̂, median steps ≤ 1.95 σ̂ and
no folds; trees stored branch by branch fold (7–23 %); squares, balls, plates and
strips in random or sorted order fail test 1, rows of a square in raster order test 4,
scan lines sampled coarser than their noise test 2. Checked on 95010–95013 and, with
3 % outliers, 95020–95023 (``benchmarks/sweep_ordered.py``; docs/analysis.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from curveflow.nodes.fit.bspline.noise import stride_search
from curveflow.nodes.geometry import arc_length
from curveflow.nodes.geometry.neighbourhood import query_workers
from curveflow.nodes.methods.gravity.ordered import gravity_ordered

__all__ = ["OrderEvidence", "order_evidence"]

STEP_SIGMAS = 3.0
MIN_LENGTH = 20.0  # σ̂
FOLD_RADIUS = 3.0  # σ̂
FOLD_REACH = 4.0  # × the fold radius, along the sequence
FOLD_SHARE = 0.05
IN_PLACE = 4.0  # σ̂: a point farther from its smoothed position is out of its place
STRAY = 6.0  # σ̂: … and beyond the noise band: an outlier of the sequence
_FOLD_PROBES = 2000
_FOLD_K = 16


@dataclass(frozen=True)
class OrderEvidence:
    """What :func:`order_evidence` measured. ``follows``: the order is one curve;
    ``reason``: the first test it failed (empty when it follows). Lengths in cloud
    units; ``sigma`` per normal direction. ``strays``: (n,) bool, once the smoothed
    sequence is known, the points farther than STRAY (6) σ̂ from their own smoothed
    position — outliers stored in the sequence, beyond the noise band where they sit
    (the analysis's own 6 σ̂), which the chain along the order should not average in."""

    follows: bool
    reason: str
    sigma: float
    stride: int
    coherence: float
    blocks: int
    median_step: float
    length: float | None = None
    fold_share: float | None = None
    strays: np.ndarray | None = field(default=None, repr=False)

    def to_json(self) -> dict[str, Any]:
        d = {k: v for k, v in self.__dict__.items() if k != "strays"}
        if self.strays is not None:
            d["n_strays"] = self._n_strays
        return d

    @property
    def text(self) -> str:
        """One sentence for the report."""
        if not self.follows:
            return f"Nor does the stored order follow one curve: {self.reason}."
        assert self.length is not None and self.fold_share is not None
        strays = self._n_strays
        left = (f"; {strays} point(s) farther than {STRAY:g} σ from their place in it are "
                "left out as outliers") if strays else ""
        return (f"The stored order follows one curve: blocks of consecutive points "
                f"(stride {self.stride}) run along it, noise σ ≈ {self.sigma:.3g} across "
                f"it, steps {self.median_step / self.sigma:.2f} σ, length "
                f"{self.length:.3g} ({self.length / self.sigma:.0f} σ) with "
                f"{100 * self.fold_share:.1f} % of its points near another stretch{left}.")

    @property
    def _n_strays(self) -> int:
        return int(np.count_nonzero(self.strays)) if self.strays is not None else 0


def order_evidence(x: np.ndarray, closed: bool = False) -> OrderEvidence:
    """Test whether the sequence ``x`` ((n, d) float64, n ≥ 8, in stored order) follows
    one curve (the module docstring's four tests, in order; the first failed one is
    the reason). ``closed``: the sequence is flagged a loop (its smoothing wraps).
    Cost: one stride search, one Gravity pass, a KD-tree of the points in their place
    and its query for ≤ 2,000 probes."""
    found = stride_search(x, drop_spikes=True)
    sig = found.sigma
    step = float(np.median(np.linalg.norm(np.diff(x, axis=0), axis=1)))
    common: dict[str, Any] = {"sigma": sig, "stride": found.stride,
                              "coherence": found.coherence, "blocks": found.blocks,
                              "median_step": step}
    if not found.coheres or not sig > 0:
        return OrderEvidence(False, "no blocks of consecutive points run along the sequence "
                             f"while 4 of them fit (median coherence {found.coherence:.2f} "
                             f"at stride {found.stride}): an area, or points in no curve "
                             "order", **common)
    if step > STEP_SIGMAS * sig:
        return OrderEvidence(False, f"consecutive points are {step / sig:.1f} σ apart "
                             f"(> {STEP_SIGMAS:g} σ): the sampling, not the noise, is what "
                             "the geometry did not resolve, and the order may fold", **common)
    y = gravity_ordered(x, closed=closed, preset="auto")
    s = arc_length(y)
    total = float(s[-1])
    off = np.linalg.norm(x - y, axis=1)
    common["strays"] = off > STRAY * sig
    if total < MIN_LENGTH * sig:
        return OrderEvidence(False, f"the smoothed sequence is only {total / sig:.1f} σ long "
                             f"(< {MIN_LENGTH:g} σ): a blob", length=total, **common)
    # folds among the points in their place: an outlier stored in the sequence lies far
    # from its smoothed position, and may land in the band of another stretch
    placed = np.flatnonzero(off <= IN_PLACE * sig)
    if len(placed) < _FOLD_K:
        return OrderEvidence(False, f"fewer than {_FOLD_K} points lie within {IN_PLACE:g} σ "
                             "of the smoothed sequence", length=total, **common)
    probe = placed[np.unique(np.linspace(0, len(placed) - 1,
                                         min(len(placed), _FOLD_PROBES)).astype(np.int64))]
    rho = FOLD_RADIUS * sig
    k = min(_FOLD_K, len(placed))
    d, nn = cKDTree(x[placed]).query(x[probe], k=k, distance_upper_bound=rho,
                                     workers=query_workers(len(probe), k))
    near = np.isfinite(d)
    along = np.abs(s[placed[np.minimum(nn, len(placed) - 1)]] - s[probe][:, None])
    along = np.minimum(along, total - along)
    share = float((near & (along > FOLD_REACH * rho)).any(axis=1).mean())
    if share > FOLD_SHARE:
        return OrderEvidence(False, f"{100 * share:.0f} % of its points have a neighbour "
                             f"within {FOLD_RADIUS:g} σ that lies far along the order: it "
                             "folds back on itself (an area scanned in rows)", length=total,
                             fold_share=share, **common)
    return OrderEvidence(True, "", length=total, fold_share=share, **common)
