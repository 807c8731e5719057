"""Measuring a cloud's input attributes (paper §2, Tables 2 and 3) from the points alone.

The paper selects an approximation method from the input attributes of Table 3:
organisation (1 a/b), point distribution (2 a–f: open, closed, smoothly joined,
branching, angular joints, density/width variation) and spatial dimension (3 a/b), plus
resolution, noise and outliers (§2, §3.1.3). The paper classifies by eye; here every
attribute is measured and comes with the number behind it. :func:`analyze_cloud` runs
the pipeline; its steps live in :mod:`~curveflow.nodes.analyze.scale` (1a, 2),
:mod:`~curveflow.nodes.analyze.skeleton` (4, 5) and
:mod:`~curveflow.nodes.analyze.profile` (6–9).

Pipeline (choices the paper leaves open, all made here):

1. **outliers**, in two passes. (a) Before anything else, isolated points: the distance
   to the 8th neighbour exceeds 3 × its median over the cloud *and* 3 × the median over
   the point's own neighbours (absolute and relative, so the sparse end of a
   variable-density cloud is not flagged). That misses outliers whose neighbours are
   outliers too (a scatter of them). (b) Once the skeleton is known (step 4: every
   edge of its spanning forest before pruning, all components), every point farther
   from it than T = max(6 σ̂ₗ, R) is an outlier as well: σ̂ₗ the noise where the point's
   foot falls (σ̂ scaled by the band's local width over its median width, never below
   σ̂: :func:`outlier_distances`), 6 σ̂ₗ beyond the noise band (a Gaussian band leaves
   ~10⁻⁸ of its points out), R beyond the skeleton's own error at ends, corners and
   junctions — unless the point lies on a stretch the skeleton lost
   (its neighbours a band ≤ 3σ̂ wide, itself off the skeleton, the point on its line:
   the sparse end of a variable-density curve, where the skeleton's voxels lack
   support). In an ordered section (step 9 finds the stored order organised) a
   flagged point is kept when it continues its kept sequence neighbours along a
   sparse stretch — their line within T, their median step ≥ h, its own step ≤ 3 ×
   theirs (:func:`_continues_sequence`): the order says the sparse tip is the
   section's end. Measured over 216 synthetic clouds
   (``python benchmarks/sweep_outliers.py``, 2026-12-17): 93.1 % of the outliers
   farther than max(0.1, 6σ) from the true curve are found, 0.014 % of the inliers
   flagged (with the former single T = max(6 σ̂, 2 R): 81.0 % and 0.012 %; by (a)
   alone 11 %). With that former T, the same clouds put in curve order
   (``preprocess.order``, seeds 7 and 76001): 87.8 % and 85.6 % found, 0.009 % and
   0.013 % of the inliers flagged (88.4 %, 86.0 %, 0.026 %, 0.026 % without the
   sequence rule: it keeps ~0.5 % of the far outliers, those within T of their kept
   neighbours' line where kept outliers make the stretch look sparse).
2. **local scale** — kNN neighbourhoods of k = 8, 12, 16, … points around 400 sample
   points; the smallest k whose median elongation √(λ₁/λ₂) ≥ 2.5 is the *curve scale*
   k* (λ from the neighbours within 5 × the median distance of the principal line, so
   a few scattered outliers do not swamp λ₂). A cloud that never reaches it at any
   k ≤ n/2 is no curve (it fills an area, a surface or a volume). With k_fit = k*, a
   quadratic y(x) fitted to each neighbourhood in its PCA frame gives the noise σ̂ (per
   normal direction, as ``synth_cloud``'s ``noise``):
   σ̂² = median(RSS) / median(χ²_{(k−3)(d−1)}).
3. **dimension** — PCA of the inliers; 3D input is planar (→ 2D, with its plane) when
   the RMS distance to the best plane is ≤ max(2 σ̂, 0.005 × extent).
4. **skeleton** — voxel centroids (cell h = R/2, R the median radius of the k*
   neighbourhoods), each projected twice onto the principal line of its k_fit
   neighbours (which collapses the noise band onto its centre line), minimum spanning
   tree of the projected centroids (edges ≤ max(3h, 10R)), leaf twigs shorter than
   max(1.5 R, 0.03 L) pruned (L = tree length).
5. **topology** — junctions: tree nodes of degree ≥ 3 merged within 2R; *branching*
   when ≥ 1 junction remains. Loops: two leaves within g = max(3h, 2R) of each other but
   ≥ max(3g, L/2) apart along the tree; *closed* when the main path is such a loop,
   or, in an ordered section, when two consecutive points step across the gap between
   the main path's ends (:func:`_closed_by_order`: a sparse loop's skeleton breaks at
   a sampling gap wider than g), or when, without junctions, the inliers pass
   :func:`~curveflow.nodes.preprocess.order.order_points`' loop test (asked through
   :func:`~curveflow.nodes.preprocess.order.goes_round` of the main path): the test
   fit.primitives and preprocess.order close a section by, so the analysis, the
   spline chain and the primitives agree (an unordered sparse loop broke the skeleton
   at a gap, and only the primitives closed it). That test is asked with the points
   of step 1b within T of the segment across the path's gap, and once the path closes
   (either way) they are inliers (:func:`_in_loop_gap`: the few points a sampling gap
   holds lie past the skeleton's ends; left out, they widened the gap the test must
   see bridged).
6. **main path** — the tree diameter (or the loop), resampled at spacing R/4; at the
   corner scale a = clip(3R, 0.05 ℓ, 0.12 ℓ) (ℓ the path length) the corner angle θ
   between the side chords [s − a, s − R] and [s + R, s + a]. A *corner* is a peak
   θ ≥ 65° whose sides are straight (curvedness ψ ≤ 0.12: the turn within one side
   chord relative to θ; an arc has ψ ≈ 1/2, see :func:`~curveflow.nodes.analyze.
   profile.corner_profile`).
7. **inflections** — the tangent direction of the main path in its best plane, unwrapped;
   its monotone legs of ≥ 30° turn (zig-zag filter). Two or more legs = the curvature
   changes sign: segments joined smoothly with varying curvature (Table 2, type 3).
8. **density / width** — inliers projected onto the main path, counted in 6–20 bins of
   equal arc length; CV of the counts with the Poisson part removed,
   √max(CV² − 1/mean, 0); width CV = CV of the per-bin RMS distance to the path. In an
   ordered section without junctions (step 9) the density is counted along the stored
   order instead (feet on the polyline of its block means, :func:`~curveflow.nodes.
   analyze.profile.sequence_positions`): the order covers the stretches too sparse for the skeleton,
   which the main path misses (a density-ratio-8 section: the path covered 0.69 of its
   1.13 length, and its CV was 0.33 against 0.70 along the true curve).
9. **organisation** — the stored order follows the curve when the median distance
   between consecutive stored inliers, over the local spacing max(resolution, σ̂, L/n),
   is ≤ 5 *and* the order runs along the main path in one pass: projected onto it, the
   sequence passes each of 9 probes (10 %–90 % of the path) once, with a dead band of
   ± 2 max(σ̂, resolution) (:func:`~curveflow.nodes.analyze.profile.organisation`), a
   pass being a run of ≥ 3 points (a kept stray out of the order and back is none). A
   scan section in scan-line order has small steps but sweeps the curve once per scan
   line, or zig-zags: the step test alone called it organised.
10. **along the order** — a cloud flagged ordered that steps 2 or 4 refuse gets its
    stored order tested (:func:`~curveflow.nodes.analyze.sequence.order_evidence`:
    coherent blocks, noise-sized steps, ≥ 20 σ̂ long, no folds); ``along_order`` holds
    what it found, and auto.fit runs Gravity along an order that holds.

Decision order for the single ``distribution`` label (a cloud may carry several
``features``): not a curve → branching → closed → angular → variable_density →
smooth_joints → open. Variable density is tested before smooth joints because an
uneven cloud along a wave also turns both ways; a user who needs both sees both flags.
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from dataclasses import dataclass, field, fields, is_dataclass, replace
from functools import cached_property
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from curveflow.nodes.analyze.profile import (
    LEG_DEG,
    ORDERED_STEP,
    Organisation,
    Profile,
    grown_feet,
    order_feet,
    organisation,
    path_profile,
)
from curveflow.nodes.analyze.scale import (
    ELONGATION,
    OUT_FACTOR,
    OUT_K,
    CloudScale,
    cloud_scale,
    isolated_outliers,
)
from curveflow.nodes.analyze.sequence import OrderEvidence, order_evidence
from curveflow.nodes.analyze.skeleton import CloudSkeleton, cloud_skeleton
from curveflow.nodes.geometry import (
    as_coords,
    line_coordinates,
    pca,
    polyline_distance,
    project_to_polyline,
    resolution,
)
from curveflow.nodes.geometry.neighbourhood import query_workers
from curveflow.nodes.geometry.scale import sorted_median
from curveflow.nodes.preprocess.order import goes_round

__all__ = ["CloudAnalysis", "Plane", "analyze_cloud"]

# Tolerances, one place (the steps' own are in scale, skeleton and profile).
MIN_POINTS = 10
_FAR_SIGMAS = 6.0  # a point farther than max(6 σ̂ₗ, R) from the skeleton is an outlier
_FAR_RADII = 1.0
_WIDTH_K = 48  # σ̂ₗ: the band width over the 48 points nearest an edge midpoint
_SPUR_RADII = 2.0  # analyze.prune: a spur within max(6 σ̂, 2 R) of the skeleton is noise
_BAND_SIGMAS = 3.0  # a stretch the skeleton lost: a band of neighbours ≤ 3 σ̂ wide
_SEQ_K = 4  # an ordered point is checked against 4 kept sequence neighbours each side
_SEQ_STEP = 3.0  # …and may be ≤ 3 × their median step from the nearest of them
_SEQ_PASSES = 4  # rescued points support the next ones, ≤ 4 passes
_PLANAR_SIGMAS = 2.0
_PLANAR_EXTENT = 0.005
DENSITY_CV = 0.35
UNFLAGGED_HINT = ("if the points are a sequence along the section, flag them ordered "
                  "(curveflow fit --ordered; io.read_points' ordered) to fit along it")


@dataclass(frozen=True)
class Plane:
    """The best plane of a planar 3D cloud: ``origin``, unit ``normal``, in-plane axes
    ``u``, ``v`` (each (3,) float64)."""

    origin: np.ndarray
    normal: np.ndarray
    u: np.ndarray
    v: np.ndarray

    def to_json(self) -> dict[str, list[float]]:
        return {k: np.asarray(getattr(self, k)).tolist() for k in ("origin", "normal", "u", "v")}


@dataclass(frozen=True)
class CloudAnalysis:
    """Result of :func:`analyze_cloud`: the measured attributes, typed.

    Attributes the pipeline did not reach (it stops once the cloud is seen to be no
    curve) are None. ``data`` is the JSON view (the Report node's output), ``text`` the
    plain-language explanation.

    n_points, input_dim, stored_ordered : the input and the ``ordered`` flag it came with.
    inliers : (n,) bool mask of the points that are not outliers.
    is_curve, reason : whether a curve fitting method applies, and why not.
    resolution : mean nearest-neighbour distance; outlier_fraction : 1 − mean(inliers)
        (isolated points only, while the skeleton is not known).
    scale : the curve scale and noise (:class:`~curveflow.nodes.analyze.scale.CloudScale`).
    dimension, planarity_rms, planarity_tolerance, plane : 2 or 3, the RMS distance to
        the best plane, the tolerance it was compared with, the plane when planar 3D.
    skeleton : :class:`~curveflow.nodes.analyze.skeleton.CloudSkeleton`.
    organisation, profile : the stored order, and corners, legs and density along the
        main path (:class:`~curveflow.nodes.analyze.profile.Organisation`,
        :class:`~curveflow.nodes.analyze.profile.Profile`).
    features : every distribution type that applies, the first being ``distribution``.
    outlier_distance, outlier_distance_max : the skeleton distance T = max(6 σ̂, R)
        beyond which a point is an outlier where the band has its median width, and the
        largest local T (where it is widest; :func:`outlier_distances`).
    spur_band : max(6 σ̂, 2 R), the band ``analyze.prune`` takes a spur inside for noise
        (a twig of the skeleton, whose error at ends and junctions is up to 2 R).
    along_order : where the geometry refused the cloud, whether its stored order follows
        one curve all the same
        (:class:`~curveflow.nodes.analyze.sequence.OrderEvidence`); else None. Used
        (``follows_order``) only for a cloud flagged ordered.
    """

    n_points: int
    input_dim: int
    stored_ordered: bool | None
    inliers: np.ndarray = field(repr=False)
    is_curve: bool = False
    reason: str = ""
    resolution: float | None = None
    outlier_fraction: float | None = None
    scale: CloudScale | None = None
    dimension: int | None = None
    planarity_rms: float | None = None
    planarity_tolerance: float | None = None
    plane: Plane | None = None
    skeleton: CloudSkeleton | None = None
    organisation: Organisation | None = None
    profile: Profile | None = None
    features: tuple[str, ...] = ()
    outlier_distance: float | None = None
    outlier_distance_max: float | None = None
    spur_band: float | None = None
    along_order: OrderEvidence | None = None

    @property
    def distribution(self) -> str | None:
        """The one Table 2 type (None for no curve)."""
        return self.features[0] if self.is_curve else None

    @property
    def noise(self) -> float | None:
        """σ̂ per normal direction."""
        return self.scale.noise if self.scale is not None else None

    @property
    def length(self) -> float | None:
        return self.skeleton.length if self.skeleton is not None else None

    @property
    def organised(self) -> bool:
        return self.organisation is not None and self.organisation.organised

    @property
    def paths(self) -> tuple[np.ndarray, ...]:
        """Ordered skeleton polylines (the main path first); empty for no curve."""
        return self.skeleton.paths if self.is_curve and self.skeleton is not None else ()

    @property
    def closed(self) -> bool:
        """The main path is a closed loop."""
        return bool(self.is_curve and self.skeleton is not None and self.skeleton.closed)

    @cached_property
    def data(self) -> dict[str, Any]:
        """The JSON view: every attribute reached, with the numbers behind it."""
        d: dict[str, Any] = {"n_points": self.n_points, "input_dim": self.input_dim,
                             "stored_ordered": self.stored_ordered}
        for name in ("outlier_fraction", "resolution"):
            if getattr(self, name) is not None:
                d[name] = getattr(self, name)
        if self.scale is not None:
            d["scale"] = self.scale.to_json()
            if self.scale.noise is not None and self.dimension is not None:
                d["noise"] = self.scale.noise
        if self.dimension is not None:
            d.update(dimension=self.dimension, planarity_rms=self.planarity_rms,
                     planarity_tolerance=self.planarity_tolerance)
        if self.plane is not None:
            d["plane"] = self.plane.to_json()
        sk = self.skeleton
        if sk is not None:
            d.update(length=sk.length, n_junctions=sk.n_junctions,
                     junctions=np.asarray(sk.junctions).tolist(), n_loops=sk.n_loops,
                     n_leaves=sk.n_leaves, n_components=sk.n_components,
                     skeleton_cell=sk.cell)
        if self.organisation is not None:
            d.update(self.organisation.to_json())
        if self.profile is not None:
            d.update(corner_scale=self.profile.corner_scale,
                     corners=[c.to_json() for c in self.profile.corners],
                     inflection_legs=list(self.profile.legs), **self.profile.density.to_json())
        d.update(is_curve=self.is_curve, reason=self.reason, distribution=self.distribution,
                 features=list(self.features))
        for name in ("outlier_distance", "outlier_distance_max", "spur_band"):
            if getattr(self, name) is not None:
                d[name] = getattr(self, name)
        if self.along_order is not None:
            d["along_order"] = self.along_order.to_json()
        return d

    @cached_property
    def text(self) -> str:
        """The plain-language explanation."""
        if self.is_curve:
            return _explain(self)
        order = self.along_order
        if self.follows_order:
            assert order is not None
            return f"The geometry alone shows no curve: {self.reason}. " + order.text
        if order is not None and order.follows:  # not flagged ordered
            return (f"Not a curve: {self.reason}. {order.text} "
                    f"{UNFLAGGED_HINT[0].upper()}{UNFLAGGED_HINT[1:]}.")
        return f"Not a curve: {self.reason}." + (
            " " + order.text if order is not None and self.stored_ordered else "")

    @property
    def follows_order(self) -> bool:
        """No curve to the geometry, but the points came flagged ordered and their
        stored order follows one (``along_order``)."""
        return bool(self.stored_ordered and self.along_order is not None
                    and self.along_order.follows)


def _plane(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centroid, singular values / √n (RMS extents per axis), axes (rows)."""
    mu = x.mean(axis=0)
    _, s, vt = np.linalg.svd(x - mu, full_matrices=False)
    return mu, s / np.sqrt(len(x)), vt


def _inlier_mask(x: np.ndarray, sub: np.ndarray, tree: cKDTree, isolated: np.ndarray
                 ) -> np.ndarray:
    """(n,) mask of the non-isolated points of ``x`` when the test ran on the subsample
    ``x[sub]`` (``tree`` its KD-tree): the rest are tested against the subsample with
    the absolute criterion only."""
    if len(sub) == len(x):
        return ~isolated
    k = min(OUT_K, len(sub) - 1)
    dk, _ = tree.query(x, k=k, workers=query_workers(len(x), k))
    med = float(sorted_median(tree.query(x[sub], k=k + 1,
                                         workers=query_workers(len(sub), k + 1))[0][:, -1]))
    mask = dk[:, -1] <= OUT_FACTOR * med
    mask[sub] = ~isolated
    return mask


def outlier_distances(x: np.ndarray, pool: np.ndarray, edges: np.ndarray, sigma: float,
                      r: float, pool_distance: np.ndarray | None = None) -> np.ndarray:
    """(n,) the distance T from the skeleton beyond which each point of ``x`` (n, d) is
    an outlier: T = max(6 σ̂ₗ, R), σ̂ₗ the noise where the point's foot falls.

    σ̂ₗ = σ̂ · max(1, wₗ / w̃): wₗ the median skeleton distance of the 48 points of
    ``pool`` (the non-isolated points) nearest the midpoint of the skeleton edge
    (``edges``, (e, 2, d)) nearest the point, w̃ the median of wₗ over the edges. A
    band of even width has wₗ ≈ w̃ and T = max(6 σ̂, R) (σ̂ the median noise ``sigma``,
    R the neighbourhood radius ``r``); where it widens (the worn end of a cornice, 3×
    wider than its sharp end; a corner the skeleton cuts; a loop's gap or an end, where
    points lie past the skeleton) σ̂ₗ follows the points. Only widening counts: a median
    of 48 distances scatters by ~15 %, and T below 6 σ̂ would cut the noise tail. A
    fixed count, not k_fit: on a variable-density cloud k_fit reaches 256 and wₗ would
    average the wide end with the narrow one.

    Why not one T for the cloud: the farthest true point from the skeleton is ≤ 5.4 σ̂
    (≤ 0.87 R) on even bands, but up to 12 σ̂ (2.3 R) at the wide end of a
    variable-width one (ordered clouds of the six types × 2D/3D × σ 0.003–0.03 × n
    500/2000 × 0/5 % outliers, seed 7). The former T = max(6 σ̂, 2 R) covered the wide
    end, but R ≈ 4.5–7 σ̂ everywhere (the curve scale is where a neighbourhood is 2.5×
    longer than wide, so R ≥ 4.3 σ̂), so on an even band it let through points up to
    ~13 σ̂ out, and the fit followed them. R stays as a floor for the skeleton's own
    error at ends and junctions. On those 144 clouds, unordered and in curve order
    (288 runs), of the 5432 outliers farther than max(0.1, 6σ) from the curve the
    former T kept 675 and this one 204; of the points on the curve it flagged 94 and
    this one 65. The lost-stretch exception keeps its reach of max(6 σ̂, 2 R)
    (:func:`_on_lost_stretch` asks whether the skeleton covers a stretch, not whether a
    point is past the noise band).

    ``pool_distance``: the (m,) distances of ``pool`` from ``edges`` when the caller
    has them already (else computed)."""
    mid = edges.mean(axis=1)
    k = int(min(_WIDTH_K, len(pool)))
    dist = polyline_distance(pool, edges) if pool_distance is None else pool_distance
    _, nn = cKDTree(pool).query(mid, k=k, workers=query_workers(len(mid), k))
    w = sorted_median(dist[nn.reshape(len(mid), -1)])
    widen = np.maximum(w / max(float(sorted_median(w)), 1e-300), 1.0)
    _, j = cKDTree(mid).query(x, workers=query_workers(len(x), 1))
    return np.maximum(_FAR_SIGMAS * sigma * widen[j], _FAR_RADII * r)


def _on_lost_stretch(q: np.ndarray, pool: np.ndarray, edges: np.ndarray,
                     far: np.ndarray,
                     sigma: float) -> np.ndarray:
    """(c,) mask of the points ``q`` (c, d), each farther than ``far`` from the skeleton
    ``edges``, that lie on a stretch of curve the skeleton lost: their OUT_K nearest
    points of ``pool`` (the non-isolated points, the query point itself left out) form
    a band: elongated (√(λ₁/λ₂) ≥ ELONGATION, the curve-scale test) and no wider than
    the noise (√λ₂ ≤ 3σ̂, ``sigma``: the sparse end of a variable-width band is up to
    1.5× as wide as its median), whose mean is farther than ``far`` from the skeleton too and
    whose principal line passes within min(``far``, 4.5σ̂) of the point (three standard
    deviations of that widest band: the point lies in the band, not beside it — eight
    scattered outliers can line up by chance, and the loose ``far`` let a stray 7σ̂ off
    their line and 0.46 off the curve in: open/2D σ = 0.02, 1,500 points, 5 % outliers,
    fresh seed 86880, where the ordered spline then ran through it to the far side of
    the arch, d% −10835).

    The skeleton keeps only voxels with support within R, so where the cloud is sparser
    than R (the sparse end of a variable-density curve) it has no vertex, and the
    distance-to-skeleton test would flag a whole stretch of the curve. There the local
    line of the point's own neighbours stands in for the skeleton. An outlier beside a
    stretch the skeleton does follow has its neighbours on that stretch (their mean
    within ``far`` of it), and a scatter of outliers forms no such band (its groups
    are round or wide, or the point lies off their line)."""
    k = min(OUT_K, len(pool) - 2)
    if not len(q) or k < 3:
        return np.zeros(len(q), bool)
    d, nn = cKDTree(pool).query(q, k=k + 1, workers=query_workers(len(q), k + 1))
    nn = np.where((d[:, :1] == 0.0), nn[:, 1:], nn[:, :-1])  # the point itself out
    mu, lam, v = pca(pool[nn])
    t = v[:, :, 0]
    off = np.linalg.norm(line_coordinates(q, mu, t)[1], axis=1)
    band = (lam[:, 0] >= ELONGATION**2 * lam[:, 1]) & (lam[:, 1] <= (_BAND_SIGMAS * sigma) ** 2)
    line = band & (off <= np.minimum(far, 1.5 * _BAND_SIGMAS * sigma))
    line[line] = polyline_distance(mu[line], edges) > far[line]
    return line


def _continues_sequence(x: np.ndarray, keep: np.ndarray, cand: np.ndarray, far: np.ndarray,
                        cell: float, closed: bool) -> np.ndarray:
    """(c,) mask of the candidates ``cand`` (indices into ``x``, the points in their
    stored order) that continue the ordered sequence of the kept points ``keep`` ((n,)
    bool): their _SEQ_K kept sequence neighbours on each side (2·_SEQ_K on one side
    at an end of an open sequence; wrapped round on a loop) form a band (√(λ₁/λ₂) ≥
    ELONGATION, √λ₂ ≤ ``far``: they are inliers, within ``far`` of the skeleton, so
    only their line is asked for — over 2·_SEQ_K sparse points a curved stretch is
    wider than 3σ̂) along a sparse stretch (their median step ≥ ``cell``, the
    skeleton's voxel size h = R/2: about one point per voxel, where the skeleton's
    support rule — ≥ 3 points within R — fails), the candidate lies within ``far`` of
    the band's line, and
    its step to the nearest of them is at most _SEQ_STEP × the median step between
    consecutive ones (the spacing of the stretch it continues; the median, as a kept
    point may be an outlier within ``far`` of the skeleton).

    In an ordered section the order itself says where the curve runs: a sparse tip the
    skeleton lost (its voxels lack support) is the section's end, and its points follow
    their sequence neighbours' line and spacing. An outlier stored in sequence lies
    off that line (farther than ``far`` from the curve where its foot falls), and one
    stored past an end of the section (beyond the curve along its tangent) leaves a step
    several times the spacing. Where the skeleton has support, its distance test
    stands: a kept outlier within ``far`` of it must not vouch for its neighbour."""
    kept = np.flatnonzero(keep)
    k2 = 2 * _SEQ_K
    if not len(cand) or len(kept) < k2 + 1:
        return np.zeros(len(cand), bool)
    pos = np.searchsorted(kept, cand)
    off = np.arange(k2) - _SEQ_K
    if closed:
        j = (pos[:, None] + off) % len(kept)
    else:
        j = np.clip(pos - _SEQ_K, 0, len(kept) - k2)[:, None] + np.arange(k2)
    nb = x[kept[j]]
    mu, lam, v = pca(nb)
    t = v[:, :, 0]
    dist = np.linalg.norm(line_coordinates(x[cand], mu, t)[1], axis=1)
    step = sorted_median(np.linalg.norm(np.diff(nb, axis=1), axis=2))
    near = np.linalg.norm(nb - x[cand][:, None, :], axis=2).min(axis=1)
    band = (lam[:, 0] >= ELONGATION**2 * lam[:, 1]) & (lam[:, 1] <= far**2)
    return band & (step >= cell) & (dist <= far) & (near <= _SEQ_STEP * step)


def _closed_by_order(seq: np.ndarray, sk: CloudSkeleton, far: float,
                     feet: np.ndarray | None = None) -> bool:
    """Does the ordered sequence ``seq`` ((n, d), the inliers in their stored order)
    close the open main path of ``sk`` into a loop?

    The skeleton breaks where the sampling leaves a gap wider than its support (a
    Poisson gap of a sparse loop), and its two leaves are then farther apart than the
    loop test's reach. The order still crosses the gap: two consecutive points whose
    feet lie within ``far`` of opposite ends of the path (s ≤ T and s ≥ L − T), no
    farther apart than the path's ends are (+ 2T). An open curve's order runs from one
    end to the other and never steps across. Only for a path without junctions whose
    ends are within a quarter of its length (the organisation test's loop). ``feet``:
    the arc lengths of the feet of ``seq`` on the main path when the caller has them."""
    if sk.closed or sk.n_junctions or len(seq) < 3:
        return False
    main = sk.paths[0]
    s = project_to_polyline(seq, main)[0] if feet is None else feet
    total = float(np.linalg.norm(np.diff(main, axis=0), axis=1).sum())
    gap = float(np.linalg.norm(main[-1] - main[0]))
    if gap > 0.25 * total:
        return False
    lo, hi = s <= far, s >= total - far
    jump = (lo[:-1] & hi[1:]) | (hi[:-1] & lo[1:])
    step = np.linalg.norm(np.diff(seq, axis=0), axis=1)
    return bool(np.any(jump & (step <= gap + 2.0 * far)))


def _in_loop_gap(x: np.ndarray, lost: np.ndarray, main: np.ndarray, far: np.ndarray
                 ) -> np.ndarray:
    """Indices of the points ``lost`` ((n,) bool over ``x``: not isolated, but farther
    than ``far`` (n,) from the skeleton) within ``far`` of the segment joining the ends
    of the main path ``main`` (m, d), the loop's gap.

    A sparse loop's skeleton breaks where a sampling gap leaves its voxels without
    support, and the few points inside the gap lie farther than T from its two ends:
    the distance test flags them. Once the path is closed that segment is part of the
    skeleton, and they are as near it as the rest of the band is to the path (left out,
    they widen the gap: closed/2D σ = 0.003, n = 400, seed 82306 lost the 2 points of a
    0.10 gap, and order_points' loop test on the inliers then found a gap no probe
    bridged)."""
    idx = np.flatnonzero(lost)
    if not len(idx):
        return idx
    d = polyline_distance(x[idx], [main[[-1, 0]]])
    return idx[d <= far[idx]]


def _no_curve_scale(scale: CloudScale, d: int) -> str:
    e = max(scale.elongation)
    if d == 3 and max(scale.flatness) >= ELONGATION:
        what = "the points fill a surface patch (locally flat, no dominant direction)"
    else:
        what = f"the points fill an area or volume (locally {'2D' if d == 2 else '3D'})"
    return (f"{what}: no neighbourhood size makes them elongated "
            f"(best median √(λ₁/λ₂) = {e:.2f} < {ELONGATION})")


def _dimension(xi: np.ndarray, d: int, sigma: float) -> dict[str, Any]:
    extent = float(np.ptp(xi, axis=0).max())
    mu, rms, axes = _plane(xi)
    tol = max(_PLANAR_SIGMAS * sigma, _PLANAR_EXTENT * extent)
    if d == 2:
        return {"dimension": 2, "planarity_rms": 0.0, "planarity_tolerance": tol}
    planar = bool(rms[2] <= tol)
    return {"dimension": 2 if planar else 3, "planarity_rms": float(rms[2]),
            "planarity_tolerance": tol,
            "plane": Plane(mu, axes[2], axes[0], axes[1]) if planar else None}


def _features(sk: CloudSkeleton, prof: Profile) -> tuple[str, ...]:
    feats = []
    if sk.n_junctions >= 1:
        feats.append("branching")
    if sk.closed:
        feats.append("closed")
    if prof.corners:
        feats.append("angular")
    if prof.density.density_cv >= DENSITY_CV:
        feats.append("variable_density")
    if len(prof.legs) >= 2:
        feats.append("smooth_joints")
    return tuple(feats) or ("open",)


def analyze_cloud(xyz: np.ndarray, *, stored_ordered: bool | None = None, seed: int = 0,
                  max_points: int = 20_000) -> CloudAnalysis:
    """Classify a cloud as the paper's Table 3 does, from the points alone.

    The same points with the same arguments are analysed once per process: the last
    :data:`RECENT` analyses are kept under a digest of the coordinates and the
    arguments, their arrays read-only (so auto.fit's own analysis and the
    ``analyze.inliers`` step of the chain it expands into share one; the result is a
    pure function of its arguments, so nothing but the time changes).

    Parameters
    ----------
    xyz : (n, d) float64, d ∈ {2, 3}, finite; coordinates in cloud units (usually m).
    stored_ordered : the ``ordered`` flag the points came with (reported next to the
        measured organisation; does not change it).
    seed : seed of the random subsamples (equal seeds give equal reports).
    max_points : the neighbourhood analysis runs on a random subsample of at most this
        many points (the resolution is measured on all of them).

    Returns
    -------
    :class:`CloudAnalysis`; its ``data`` (JSON) holds, all lengths in cloud units:
    ``is_curve`` / ``reason``; ``n_points``, ``input_dim``; ``organised`` (bool) with
    ``consecutive_ratio``; ``dimension`` (2 or 3) with ``planarity_rms`` and
    ``planarity_tolerance`` and, for planar 3D input, ``plane`` (origin, normal, u, v);
    ``distribution`` (one of open, closed, smooth_joints, branching, angular,
    variable_density) and ``features`` (every type that applies); ``n_junctions`` and
    ``junctions``; ``corners`` (positions, angles); ``inflection_legs`` (degrees);
    ``density_cv``, ``width_cv``; ``resolution`` (mean nearest-neighbour distance);
    ``noise`` (σ̂ per normal direction); ``outlier_fraction``; ``length`` (skeleton
    length); ``scale`` (the neighbourhood sizes used).

    Notes
    -----
    See the module docstring for the pipeline and thresholds. Cost: O(n log n) for the
    resolution and outliers, then O(max_points · k) — about 0.1–0.3 s for 20 000 points.
    """
    x = as_coords(xyz, "points to analyse", min_points=0)
    h = hashlib.blake2b(np.ascontiguousarray(x, dtype=np.float64).tobytes(), digest_size=20)
    h.update(repr((x.shape, stored_ordered, seed, max_points)).encode())
    key = h.digest()
    with _RECENT_LOCK:
        if key in _RECENT:
            _RECENT.move_to_end(key)
            return _RECENT[key]
    analysis = _read_only(_analyze(x, stored_ordered, seed, max_points))
    with _RECENT_LOCK:
        _RECENT[key] = analysis
        while len(_RECENT) > RECENT:
            _RECENT.popitem(last=False)
    return analysis


#: analyses :func:`analyze_cloud` keeps in memory (a 1,000,000-point one holds ~1 MB)
RECENT = 8
_RECENT: OrderedDict[bytes, CloudAnalysis] = OrderedDict()
_RECENT_LOCK = threading.Lock()


def forget_analyses() -> None:
    """Forget the analyses :func:`analyze_cloud` keeps (a benchmark timing it anew)."""
    with _RECENT_LOCK:
        _RECENT.clear()


def _read_only(value: Any) -> Any:
    """``value`` with every array in it (in dataclass fields, tuples, lists, dicts)
    made read-only, so a kept analysis cannot be changed by one of its users."""
    if isinstance(value, np.ndarray):
        value.flags.writeable = False
    elif is_dataclass(value) and not isinstance(value, type):
        for f in fields(value):
            _read_only(getattr(value, f.name))
    elif isinstance(value, (tuple, list)):
        for v in value:
            _read_only(v)
    elif isinstance(value, dict):
        for v in value.values():
            _read_only(v)
    return value


def _distinct_rows(x: np.ndarray, enough: int) -> int:
    """min(the number of distinct rows of ``x`` (n, d), ``enough``): the first
    4 × ``enough`` rows usually hold that many; every row is sorted only when not."""
    if len(np.unique(x[: 4 * enough], axis=0)) >= enough:
        return enough
    return min(len(np.unique(x, axis=0)), enough)


def _refused(f: dict[str, Any], reason: str, x: np.ndarray) -> CloudAnalysis:
    """The analysis of a cloud ``x`` the geometry shows no curve in (``f`` the
    attributes reached), with the evidence of its stored order, asked of all its
    non-isolated points (:func:`~curveflow.nodes.analyze.sequence.order_evidence`).
    Only a cloud flagged ordered is fitted along it (``follows_order``), and then the
    points out of their place in it (``strays``) are outliers too; for one not flagged,
    an order that follows a curve is reported, with how to use it."""
    keep = np.flatnonzero(f["inliers"])
    if len(keep) < MIN_POINTS:
        return CloudAnalysis(**f, reason=reason)
    along = order_evidence(x[keep])
    if f["stored_ordered"] and along.follows and along.strays is not None \
            and along.strays.any():
        inliers = f["inliers"].copy()
        inliers[keep[along.strays]] = False
        f.update(inliers=inliers, outlier_fraction=float(1.0 - inliers.mean()))
    return CloudAnalysis(**f, reason=reason, along_order=along)


def _analyze(x: np.ndarray, stored_ordered: bool | None, seed: int,
             max_points: int) -> CloudAnalysis:
    """:func:`analyze_cloud`'s pipeline on checked coordinates ``x``."""
    n, d = x.shape
    f: dict[str, Any] = {"n_points": int(n), "input_dim": int(d),
                         "stored_ordered": stored_ordered, "inliers": np.ones(n, bool)}
    if n == 0:
        return CloudAnalysis(**f, reason="the cloud is empty (0 points)")
    distinct = _distinct_rows(x, MIN_POINTS)
    if distinct < MIN_POINTS:
        return CloudAnalysis(**f, reason=f"only {distinct} distinct point(s); at least "
                             f"{MIN_POINTS} are needed to see a curve")
    rng = np.random.default_rng(seed)
    sub = np.sort(rng.choice(n, max_points, replace=False)) if n > max_points else np.arange(n)
    w = x[sub]
    tree_all = cKDTree(w)
    out, _ = isolated_outliers(w, tree_all)
    f["inliers"] = _inlier_mask(x, sub, tree_all, out)
    f["outlier_fraction"] = float(out.mean())
    xi = w[~out]
    if _distinct_rows(xi, MIN_POINTS) < MIN_POINTS:
        return CloudAnalysis(**f, reason="almost every point is an isolated outlier")
    f["resolution"] = resolution(x, sample=100_000, rng=rng) if n > max_points else \
        resolution(xi)
    scale = f["scale"] = cloud_scale(xi, rng)
    if scale.k_curve is None:
        return _refused(f, _no_curve_scale(scale, d), x)
    sigma = float(scale.noise)  # type: ignore[arg-type]
    f.update(_dimension(xi, d, sigma))
    xp = xi[scale.pool]
    r = float(scale.radius)  # type: ignore[arg-type]
    sk = f["skeleton"] = cloud_skeleton(xp, cKDTree(xp), r, int(scale.k_fit))  # type: ignore
    if sk.length < 4.0 * max(r, sigma):
        return _refused(f, f"the skeleton is only {sk.length:.3g} long for a band {r:.3g} "
                        "wide: a compact blob, not a curve", x)
    base = max(_FAR_SIGMAS * sigma, _FAR_RADII * r)
    spur = max(_FAR_SIGMAS * sigma, _SPUR_RADII * r)
    dist = polyline_distance(x, sk.edges)  # xi = x[sub][~out]: its distances are among these
    far = outlier_distances(x, xi, sk.edges, sigma, r, dist[sub][~out])
    inliers = f["inliers"] & (dist <= far)
    lost = np.flatnonzero(f["inliers"] & ~inliers)
    # a stretch is lost when its points lie beyond the skeleton's own error (2 R), not
    # just beyond the noise band: the band's edge beside a stretch it covers is no gap
    inliers[lost] = _on_lost_stretch(x[lost], xi, sk.edges,
                                     np.maximum(far[lost], spur), sigma)
    seq = x[inliers]
    feet = order_feet(seq, sk.paths[0], sk.closed)
    org = organisation(seq, sk.paths[0], sk.closed, f["resolution"], sigma, sk.length, feet)
    if org.organised and org.strays.any():
        # the stored points out of the order (near the band, their feet far along it
        # from their neighbours') are outliers of the sequence: an ordered method would
        # step out to them and back, the density along the order count their detours
        inliers[np.flatnonzero(inliers)[: len(org.strays)][org.strays]] = False
        feet = feet[~org.strays] if len(feet) == len(seq) else \
            order_feet(x[inliers], sk.paths[0], sk.closed)
        org = organisation(x[inliers], sk.paths[0], sk.closed, f["resolution"], sigma,
                           sk.length, feet)
    if org.organised:
        # the order says where the curve runs: rescue, from the kept points outward,
        # the flagged points that continue their sequence neighbours
        changed, before = False, inliers.copy()
        for _ in range(_SEQ_PASSES):
            lost = np.flatnonzero(~inliers)
            back = _continues_sequence(x, inliers, lost, far[lost], sk.cell, sk.closed)
            if not back.any():
                break
            inliers[lost[back]] = True
            changed = True
        if changed:  # the rescued points' feet added to the organisation's
            feet = grown_feet(x, before, inliers, feet, sk.paths[0], sk.closed)
        # on the open path: the feet of all the points (the organisation's, and the
        # rescued ones'), unless there were too many to look at
        whole = not sk.closed and len(feet) == np.count_nonzero(inliers)
        if _closed_by_order(x[inliers], sk, base, feet if whole else None):
            sk = f["skeleton"] = replace(sk, closed=True, n_loops=sk.n_loops + 1)
            inliers[_in_loop_gap(x, f["inliers"] & ~inliers, sk.paths[0], far)] = True
            changed, feet = True, None  # a loop now: its feet are measured round it
        if changed:  # else the same points on the same path: the same organisation
            org = organisation(x[inliers], sk.paths[0], sk.closed, f["resolution"], sigma,
                               sk.length, feet)
    if not sk.closed and not sk.n_junctions:
        # asked with the points in the gap between the path's ends: if it closes, the
        # gap's segment is skeleton and they are on the loop (else they make it no loop)
        trial = inliers.copy()
        trial[_in_loop_gap(x, f["inliers"] & ~inliers, sk.paths[0], far)] = True
        if goes_round(sk.paths[0], x[trial]):
            sk = f["skeleton"] = replace(sk, closed=True, n_loops=sk.n_loops + 1)
            inliers = trial
            org = organisation(x[inliers], sk.paths[0], sk.closed, f["resolution"], sigma,
                               sk.length)
    # one curve in its stored order (a tree's order cannot follow all of its arms)
    order = (x[inliers], sigma) if org.organised and not sk.n_junctions else None
    prof = f["profile"] = path_profile(xi, sk.paths[0], sk.closed, r, sk.n_junctions > 0,
                                       order)
    f.update(inliers=inliers, outlier_fraction=float(1.0 - inliers.mean()),
             outlier_distance=base, outlier_distance_max=float(far.max()),
             spur_band=spur, organisation=org)
    return CloudAnalysis(**f, is_curve=True, features=_features(sk, prof))


_TYPE_TEXT = {
    "open": "an open curve (Table 2, type 1)",
    "closed": "a closed loop (Table 2, type 2)",
    "smooth_joints": "smoothly joined segments with varying curvature (Table 2, type 3)",
    "branching": "a branching network (Table 2, type 4)",
    "angular": "segments meeting at sharp angles (Table 2, type 5)",
    "variable_density": "a curve with varying point density/width (Table 2, type 6)",
}


def _explain(a: CloudAnalysis) -> str:
    """The plain-language explanation of a curve's analysis (all attributes set)."""
    sk, prof, org = a.skeleton, a.profile, a.organisation
    assert sk is not None and prof is not None and org is not None and a.scale is not None
    lines = [f"The cloud is {_TYPE_TEXT[a.features[0]]}."]
    lines.append(
        f"{a.n_points:,} points; resolution (mean nearest-neighbour distance) "
        f"{a.resolution:.4g}; noise σ ≈ {a.scale.noise:.3g} (local quadratic fits); "
        f"{100 * a.outlier_fraction:.1f} % outliers (isolated points, or farther "
        f"than {a.outlier_distance:.3g} from the skeleton, up to "
        f"{a.outlier_distance_max:.3g} where the band is wider).")
    how = "organised: the stored order follows the curve" if org.organised else \
        "unorganised: the stored order does not follow the curve"
    lines.append(f"It is {how} (median step between consecutive points = "
                 f"{org.consecutive_ratio:.1f} × the local spacing, ≤ {ORDERED_STEP:g} for "
                 f"an order; the order passes each probe of the curve {org.crossings:g}×, "
                 "1 for one pass).")
    if a.input_dim == 2:
        lines.append("It is 2D (planar input).")
    elif a.plane is not None:
        nrm = ", ".join(f"{v:.3f}" for v in a.plane.normal)
        lines.append(f"It is planar (2D): RMS distance {a.planarity_rms:.3g} from the "
                     f"best plane (normal {nrm}) ≤ tolerance {a.planarity_tolerance:.3g}.")
    else:
        lines.append(f"It is 3D: RMS distance {a.planarity_rms:.3g} from the best plane "
                     f"exceeds the tolerance {a.planarity_tolerance:.3g}.")
    lines.append(f"Skeleton length {sk.length:.3g}; {sk.n_junctions} junction(s); "
                 f"{'a closed loop' if 'closed' in a.features else 'no loop'}; "
                 f"{len(prof.corners)} sharp corner(s)"
                 + (" at " + ", ".join(f"{c.angle_deg:.0f}°" for c in prof.corners)
                    if prof.corners else "")
                 + f"; {len(prof.legs)} turning leg(s) ≥ {LEG_DEG:.0f}° "
                 f"(two or more = the curvature changes sign).")
    lines.append(f"Point density along the curve varies with CV "
                 f"{prof.density.density_cv:.2f} (≥ {DENSITY_CV} = variable density); "
                 f"width CV {prof.density.width_cv:.2f}.")
    if len(a.features) > 1:
        lines.append("Also shows: " + ", ".join(a.features[1:]) + ".")
    return "\n".join(lines)
