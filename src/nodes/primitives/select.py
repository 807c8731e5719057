"""Lines, arcs and ellipses fitted to one ordered branch, their number and kind chosen
by a criterion against the measured noise.

Pipeline (each model's score is BIC = RSS/σ̂² + p·ln n, σ̂ measured from the points,
p the chain's free parameters, n the points fitted — the inliers only):

1. :func:`~curveflow.nodes.primitives.robust.robust_segmentation` — outliers found
   first (a running-median test against each point's neighbours in the sequence, then
   RANSAC-started fits of the segments, repeated), so they cannot create pieces; then
   :func:`~curveflow.nodes.primitives.segment.segment_sequence` on the inliers — the
   BIC-optimal partition into independent lines and arcs (dynamic programming);
2. each segment fitted robustly (:mod:`~curveflow.nodes.primitives.models`: RANSAC
   start, orthogonal-distance refinement), then all of them as one connected chain with
   a corner at every joint (:func:`~curveflow.nodes.primitives.chain.fit_chain`);
   points farther than 4σ̂ from it are left out from then on; given a ``rival`` (the
   free-form curve auto.fit will compare the chain with), the fit gives up here when
   this most flexible chain already fails the form test against it, or when it folds
   back over the points (:meth:`_Search.plausible`) and dropping a piece does not
   mend it;
3. joints: a corner is made smooth (tangent-continuous), or an arc a line, when the
   nested chain's BIC is lower — a likelihood-ratio test whose price is ln n per
   parameter; tried in the order of the Wald statistics (Δh / se)² or (κ / se)²,
   least significant first, and only below 10 ln n (the quadratic approximation is
   poor near joints, measured off by up to 4×, but not by 10);
4. merges: two neighbouring pieces become one line or arc, and a run of up to four
   curved pieces joined smoothly becomes one elliptical arc, when the chain's BIC falls
   (a move is tried only when an unconstrained fit of the new piece to its points
   could lower the BIC at all, each point counted at the nearer of that piece and the
   neighbours drawn on into the run, which the chain fit lets take points back); a
   short inner piece (a fillet rounding a corner), or one drawn mostly across a gap in
   the points (an occlusion), is dropped, a line bent into an arc, or a piece whose
   points it misfits split in two, when that lowers the BIC;
   moves are screened on at most 1500 points spread along the branch and decided on
   all of them;
5. steps 3–4 repeat until no move lowers the BIC; the final chain is refitted on the
   points within 4σ̂ of it.

A **closed** branch (``closed``: a column, pier or rib section) gets a closed chain
(:class:`~curveflow.nodes.primitives.chain.ChainSpec` ``closed``): the first chain is
closed with a corner where the stored order starts, or is one closed circle or ellipse
when that has the lower BIC; the seam is a joint like every other (its turn's Wald
statistic by the delta method, :func:`~curveflow.nodes.primitives.chain.seam_turn`),
merges and drops run round it (the pieces either side of the stored start, one
primitive cut by it, merge back and the seam moves to a real joint), and the
one-piece loops are tried again when no other move is left.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.geometry import as_coords, crosses_itself, doubles_back
from curveflow.nodes.primitives.chain import (
    SIZE,
    ChainFit,
    ChainSpec,
    chain_distances,
    fit_chain,
    initial_beta,
    piece_stderr,
    seam_turn,
    turn_index,
)
from curveflow.nodes.primitives.choose import (
    ResidualTest,
    block_variance_ratio,
    longest_run,
    residual_test,
)
from curveflow.nodes.primitives.models import fit_piece
from curveflow.nodes.primitives.pieces import Arc, EllipseArc, Line, Piece
from curveflow.nodes.primitives.robust import robust_segmentation
from curveflow.nodes.primitives.segment import MIN_PIECE_SIGMAS, sequence_length

__all__ = ["KINDS", "FoldsBack", "GaveUp", "LeavesItsPlane", "NoiseVaries", "PrimitiveFit",
           "RivalFitsBetter", "TooManyPieces", "fit_primitives", "noise_spread",
           "plane_departure"]

KINDS = ("line", "arc", "ellipse")
MIN_POINTS = 8  # the fewest points of a piece
_TRIM = 4.0  # points farther than this many σ̂ from the chain are left out
_MAX_ELLIPSE_RUN = 4
_WALD_SCREEN = 10.0  # nested moves are tried while the Wald z² < this × ln n
_TRIAL_NFEV = 60  # evaluations allowed to a trial fit (a good move converges in ≈ 10)
# the search's fits stop when a step lowers the RSS by less than this many σ̂²: the
# BICs it compares differ by ≥ ln n per parameter, and LM creeping on at SciPy's
# default ftol (1e-8 of the RSS) took up to 140 evaluations per refit
_BIC_PRECISION = 0.01
# The final fit starts from the search's chain, converged on (nearly) the same points:
# it stops when a step lowers the RSS by less than _FINAL_PRECISION σ̂², or after
# _FINAL_NFEV evaluations. Past that LM only creeps along a flat valley: on a free-form
# cornice (a near-degenerate ellipse) SciPy's default ftol ran 1,700 evaluations, 5 s,
# to lower the RSS by 0.45 σ̂² in all — an RMS change of the curve at the points of
# 0.03 σ̂ over 400 points, nothing a drawing or the BIC can see.
_FINAL_PRECISION = 0.001
_FINAL_NFEV = 100
_MIN_RADIUS_SIGMAS = 3.0
_MAX_LENGTH_RATIO = 1.3  # a piece longer than this × its points' stretch folds back


class GaveUp(InputError):
    """fit_primitives stopped before the search: no chain of primitives is wanted."""


class TooManyPieces(GaveUp):
    """The first segmentation needs more pieces than allowed (a free-form curve)."""

    def __init__(self, count: int, limit: int):
        super().__init__(f"the segmentation needs {count} pieces, more than max_pieces = "
                         f"{limit}: a free-form curve, not a drawing of primitives")
        self.count, self.limit = count, limit


class LeavesItsPlane(GaveUp):
    """The points depart from their plane systematically (:func:`plane_departure`)."""

    def __init__(self, ratio: float, bound: float, blocks: int):
        super().__init__(f"the points leave their plane systematically: block means of "
                         f"their offsets from it vary {ratio:.2f} × as much as independent "
                         f"scatter would make them (the bound for {blocks} blocks: "
                         f"{bound:.2f}); planar lines and arcs cannot follow the section")
        self.ratio, self.bound, self.blocks = ratio, bound, blocks


def plane_departure(depth: np.ndarray) -> tuple[float, float, int]:
    """Do ordered points leave their plane systematically? A variance-ratio test of
    their offsets z (n,) from it, in sequence order.

    The offsets are cut into B = ⌊n/w⌋ blocks of w = round(√n) consecutive points. If
    they are independent scatter (noise, the thickness of a section's slab: any
    variance s², any distribution with a finite one), each block mean z̄_b has variance
    s²/w, so R = w · mean_b(z̄_b²) / mean(z²) ≈ χ²_B / B: mean 1, standard deviation
    √(2/B). A section that rises out of the plane by a smooth r(s) of RMS ρ adds
    ≈ w ρ² / (s² + ρ²) to R, which the block means do not average away. Returns (R,
    the bound 1 + 3√(2/B), B); R above the bound is a systematic departure. w = √n
    balances the blocks' averaging (w) against their number (B): detected from
    ρ²/s² ≈ 3√2 / n^¾ (≈ 0.05 at 400 points). Measured on planar arch sections in
    3D, noise across the plane equal to that in it: R ≈ 0.7–1.3.
    """
    return block_variance_ratio(depth, centred=False)


class NoiseVaries(GaveUp):
    """The scatter varies along the section (``fit.choose_form`` would turn the
    primitives down: :func:`~curveflow.nodes.primitives.choose.block_variance_ratio`)."""

    def __init__(self, ratio: float, bound: float, blocks: int,
                 about: str = "the first chain of primitives", also: str = ""):
        super().__init__(f"the scatter about {about} varies along the section: block "
                         f"means of its squared residuals vary {ratio:.2f} × as much as "
                         f"one noise level would make them (the bound for {blocks} "
                         f"blocks: {bound:.2f}){also}; pieces chosen by BIC against one "
                         "σ̂ would follow the noise where it is wide")
        self.ratio, self.bound, self.blocks = ratio, bound, blocks


def noise_spread(xy: np.ndarray, stride: int | None = None) -> tuple[float, float]:
    """How much the noise σ̂ᵢ measured along ordered points (:func:`~curveflow.nodes.
    fit.bspline.local_noise`) varies: (√(90th / 10th percentile of σ̂ᵢ²), the ratio
    from which ``fit.bspline`` reads it as varying and smooths against σ̂ᵢ: NOISE_SPREAD
    1.8, × SPREAD_POINTS / n on fewer than SPREAD_POINTS points). ``stride``: that of
    :func:`~curveflow.nodes.fit.bspline.noise.noise_and_stride` on ``xy`` when the
    caller has it (None: measured here)."""
    from curveflow.nodes.fit.bspline.curve import NOISE_SPREAD, SPREAD_POINTS
    from curveflow.nodes.fit.bspline.noise import local_noise, noise_and_stride

    x = np.asarray(xy, dtype=np.float64)
    v = local_noise(x, noise_and_stride(x, drop_spikes=True)[1] if stride is None else stride)
    quiet, noisy = np.percentile(v, [10.0, 90.0])
    return (float(np.sqrt(noisy / max(quiet, 1e-300))),
            NOISE_SPREAD * max(1.0, SPREAD_POINTS / len(x)))


class FoldsBack(GaveUp):
    """The first chain folds back over the points and no dropped piece mends it; or
    (``searched``) the chain the search ends with folds back: it crosses itself, comes
    back over itself or leaves its end points (:meth:`_Search.folds_back`)."""

    def __init__(self, lengths: Sequence[float], searched: bool = False):
        pieces = f"pieces {', '.join(f'{v:.3g}' for v in lengths)} long"
        super().__init__(
            f"the chain of primitives folds back over the points ({pieces}: it crosses "
            "itself, comes back over itself or its end strays from the end points) and "
            "no move of the search mends it: not a model of the section" if searched else
            f"the first chain of primitives folds back over the points ({pieces}: one "
            "sweeps a full turn, is tighter than the noise or runs beyond the stretch of "
            "points it is nearest to) and dropping a piece does not mend it: not a model "
            "of the section")
        self.lengths, self.searched = tuple(lengths), searched


class RivalFitsBetter(GaveUp):
    """A chain of the search (the first one, or the current one after ``moves``
    simplifications) already fits the points worse than the rival free-form curve."""

    def __init__(self, ratio: float, bound: float, m: int, moves: int = 0):
        which = (f"after {moves} simplifying move{'s' if moves > 1 else ''} the chain"
                 if moves else "the first chain")
        rest = ("the search goes on only to simplify it, and could not pass"
                if moves else "no search for a chain that would explain the section as "
                "well as it")
        super().__init__(f"{which} of primitives leaves {ratio:.3f} × the residual of the "
                         f"free-form curve on {m} points (RSS ratio; the form test allows "
                         f"{bound:.3f}): {rest}")
        self.ratio, self.bound, self.m, self.moves = ratio, bound, m, moves


@dataclass(frozen=True)
class PrimitiveFit:
    """The chosen chain.

    pieces : the primitives in order, each with its standard errors (``stderr``).
    corners : one flag per joint (True: corner, False: tangent-continuous).
    fit : the chain fit (parameters, covariance, RSS, n, BIC).
    inliers : (n,) bool mask of the input points fitted (within 4σ̂ of the chain).
    sigma : the σ̂ the criterion used.
    log : the model-selection decisions in plain language.
    """

    pieces: list[Piece]
    corners: tuple[bool, ...]
    fit: ChainFit
    inliers: np.ndarray
    sigma: float
    log: list[str] = field(default_factory=list)

    @property
    def bic(self) -> float:
        return self.fit.bic

    @property
    def rms(self) -> float:
        return self.fit.rms

    @property
    def n_params(self) -> int:
        return self.fit.spec.n_params


def _oriented(piece: Piece, forward: np.ndarray) -> Piece:
    """``piece`` travelled along ``forward`` (the data's direction)."""
    d = piece.end - piece.start
    return piece if d @ forward >= 0 else piece.reversed()


def _search_ftol(n: int, precision: float = _BIC_PRECISION) -> float:
    """Relative RSS precision of a fit to n points: ``precision`` σ̂² of RSS ≈ n σ̂²."""
    return precision / max(n, 1)


def _spec(kinds: Sequence[str], joints: Sequence[bool], closed: bool) -> ChainSpec:
    """The chain of ``kinds`` with corner flags ``joints`` (:attr:`ChainSpec.joints`:
    closed, one per piece, the seam's last)."""
    return ChainSpec.loop(kinds, joints) if closed else ChainSpec(tuple(kinds), tuple(joints))


def _refit(pts: np.ndarray, kinds: Sequence[str], corners: Sequence[bool],
           pieces: Sequence[Piece], sigma: float, max_nfev: int | None = None,
           closed: bool = False) -> ChainFit:
    """The chain of ``kinds`` and ``corners`` fitted to ``pts`` from ``pieces`` (of those
    kinds, fitted apart or to another chain). A smooth joint whose pieces meet at a turn
    τ that would swing the rest of the chain round it by more than σ̂ (|τ| × the length
    after it) is first fitted as a corner held at turn 0 (``fit_chain``'s
    ``flatten``), the chain then started from that fit: drawn from the pieces as they
    are, the rest of the chain would turn by τ (measured: a haunch line of a
    three-centred arch bent into an arc tangent to its neighbours, BIC 3436 from that
    start, 529 from the flattened corner)."""
    spec = _spec(kinds, corners, closed)
    ftol = _search_ftol(len(pts))
    tail = np.cumsum([p.length for p in pieces][::-1])[::-1]
    swing = [j for j, c in enumerate(spec.corners) if not c
             and _turn(pieces[j], pieces[j + 1]) * tail[j + 1] > sigma]
    if swing:
        loose = ChainSpec(spec.kinds, tuple(c or j in swing for j, c in enumerate(spec.corners)),
                          spec.closed, spec.seam_corner)
        pieces = fit_chain(pts, loose, initial_beta(loose, pieces), sigma, max_nfev=max_nfev,
                           ftol=ftol, flatten=swing).pieces
    return fit_chain(pts, spec, initial_beta(spec, pieces), sigma, max_nfev=max_nfev,
                     ftol=ftol)


def _flat_arc(line: Line) -> Arc:
    """The arc of curvature 10⁻⁶ / length (turning left) drawn over ``line``: the
    line as an arc whose curvature a chain fit may change."""
    d = line.end - line.start
    length = max(float(np.hypot(*d)), 1e-300)
    radius = 1e6 * length
    centre = line.start + radius * np.array([-d[1], d[0]]) / length
    a0 = float(np.arctan2(line.start[1] - centre[1], line.start[0] - centre[0]))
    return Arc(centre, radius, a0, length / radius)


def _middle(piece: Piece) -> tuple[np.ndarray, float]:
    """The piece's midpoint (by its parameter) and length."""
    return piece.point(np.array([0.5]))[0], piece.length


def _trimmed(piece: Piece, f0: float, f1: float) -> Piece:
    """The part of ``piece`` between fractions f0 < f1 of its parameter (a line's or
    arc's length, an elliptical arc's eccentric anomaly; beyond [0, 1]: the piece
    drawn on past its ends)."""
    if isinstance(piece, Line):
        a, b = piece.point(np.array([f0, f1]))
        return Line(a, b)
    angle = piece.start_angle if isinstance(piece, Arc) else piece.start_param
    field = "start_angle" if isinstance(piece, Arc) else "start_param"
    return replace(piece, **{field: angle + f0 * piece.sweep, "sweep": (f1 - f0) * piece.sweep})


def _from_foot(piece: Piece, p: np.ndarray) -> Piece:
    """``piece`` starting at the foot of the point p (2,) on it when that foot is
    interior, else ``piece`` as it is: where a dropped piece's next neighbour takes over
    from the one before it. Measured: a spike 0.21 out into the outliers at an apex of a
    zigzag (two lines 3.5° apart, out and back); dropped, its return leg drawn on from
    the apex overshot by as much, and the refit ran off 0.8 past the section and
    crossed itself (angular/2D σ 0.01, 1,500 points, 8 % outliers, seed 87582, form
    primitives, d% −16)."""
    f = float(piece.foot(np.asarray(p, dtype=np.float64)[None])[0][0])
    return _trimmed(piece, f, 1.0) if 0.0 < f < 1.0 else piece


def _fillet(before: Piece, after: Piece, t: float) -> tuple[Piece, Arc, Piece] | None:
    """``before`` and ``after``, meeting at a corner, cut back by t (at most half of
    each) and joined by the arc tangent to both there (its tangent lengths t, its
    sweep the corner's turn); None at a turn below 10⁻⁶ rad or of more than 179°."""
    ta = before.tangent(np.array([1.0]))[0]
    turn = _signed_turn(before, after)
    if not 1e-6 < abs(turn) < np.radians(179.0):
        return None
    t = min(t, 0.5 * before.length, 0.5 * after.length)
    cut_a = _trimmed(before, 0.0, 1.0 - t / before.length)
    cut_b = _trimmed(after, t / after.length, 1.0)
    p0 = cut_a.end
    radius = t / np.tan(abs(turn) / 2)
    centre = p0 + radius * np.sign(turn) * np.array([-ta[1], ta[0]])
    a0 = float(np.arctan2(p0[1] - centre[1], p0[0] - centre[0]))
    return cut_a, Arc(centre, radius, a0, turn), cut_b


def _signed_turn(before: Piece, after: Piece) -> float:
    """Angle (radians, counter-clockwise positive) from the end tangent of ``before``
    to the start tangent of ``after``."""
    t0, t1 = before.tangent(np.array([1.0]))[0], after.tangent(np.array([0.0]))[0]
    return float(np.arctan2(t0[0] * t1[1] - t0[1] * t1[0], t0 @ t1))


def _turn(before: Piece, after: Piece) -> float:
    """|Angle| (radians) between the end tangent of ``before`` and the start tangent of
    ``after``."""
    return abs(_signed_turn(before, after))


def _rotated(items: Sequence, a: int) -> list:
    """A cyclic sequence started at item a."""
    return [*items[a:], *items[:a]]


def _cyclic(sel: np.ndarray) -> np.ndarray:
    """Indices of the True entries of ``sel`` (n,), a stretch of a closed sequence
    that may run across its seam, in their order along the loop (started after the
    widest gap between them)."""
    idx = np.flatnonzero(sel)
    if len(idx) < 2:
        return idx
    gaps = np.append(np.diff(idx), idx[0] + len(sel) - idx[-1])
    return np.roll(idx, -(int(np.argmax(gaps)) + 1))


def _assignment(fit: ChainFit, pts: np.ndarray) -> np.ndarray:
    return np.argmin(np.stack([p.foot(pts)[1] for p in fit.pieces]), axis=0)


def _kappa_index(spec: ChainSpec, piece: int) -> int:
    i = 3
    for k in range(piece):
        if k > 0 and spec.corners[k - 1]:
            i += 1
        i += SIZE[spec.kinds[k]]
    if piece > 0 and spec.corners[piece - 1]:
        i += 1
    return i


def _loop_fits(pts: np.ndarray, sigma: float, kinds: Sequence[str], seed: int,
               skip: tuple[str, ...] = (), max_nfev: int | None = None,
               robust: bool = True) -> list[ChainFit]:
    """The one-piece loops — a closed arc (a full circle), a closed ellipse — of the
    ``kinds`` allowed (less ``skip``) fitted to ordered points going once round a loop,
    lowest BIC (against σ̂ = ``sigma``) first: each piece fitted alone
    (:func:`~curveflow.nodes.primitives.models.fit_piece`; ``robust``: RANSAC-started
    with threshold from σ̂, else on all the points), then as a closed chain
    (``max_nfev``)."""
    out = []
    for kind in ("arc", "ellipse"):
        if kind not in kinds or kind in skip:
            continue
        try:
            piece = fit_piece(kind, pts, sigma if robust else 0.0, seed,
                              max_nfev=max_nfev).piece
            spec = ChainSpec((kind,), (), closed=True)
            out.append(fit_chain(pts, spec, initial_beta(spec, [piece]), sigma,
                                 max_nfev=max_nfev, ftol=_search_ftol(len(pts))))
        except (ValueError, np.linalg.LinAlgError):
            continue
    return sorted(out, key=lambda f: f.bic)


class _Search:
    """State of the model search on one branch."""

    def __init__(self, pts: np.ndarray, sigma: float, kinds: Sequence[str], seed: int,
                 all_points: np.ndarray | None = None, closed: bool = False):
        self.pts, self.sigma, self.kinds, self.seed = pts, sigma, tuple(kinds), seed
        self.all, self.closed = all_points, closed
        self._full: dict = {}
        self.log: list[str] = []
        self.trials: list[tuple[str, float, float]] = []
        self.ln = float(np.log(len(pts)))
        # (midpoint, length) of each piece dropped by force (:meth:`reshapes`' fillets)
        self.forced: list[tuple[np.ndarray, float]] = []

    def plausible(self, fit: ChainFit, pts: np.ndarray | None = None) -> bool:
        """A chain that folds back over the points (a piece sweeping a full turn, an
        arc of radius below 3σ̂, an ellipse thinner than 2σ̂ or bending tighter than 3σ̂
        anywhere on its sweep, a piece longer than the stretch of points it is nearest
        to, a chain that crosses itself or comes back within 2σ̂ of itself more than a
        full turn of a 3σ̂ arc along it, :func:`~curveflow.nodes.geometry.doubles_back`)
        can lower the RSS by covering the noise band twice or looping round a cluster;
        such chains are not models of the curve (a bend that tight cannot be told from
        a corner; a section does not cross itself — measured: an arc of radius 3σ̂
        sweeping 345° in a sparse, noisy stretch of a free-form cornice, within the
        other bounds; an ellipse of semi-axes 8 σ̂ and 2.6 σ̂ sweeping 266° round the end
        of its long axis, where it bends with radius 0.9 σ̂, out along the band of an
        ogee at σ 3 % of its length and back: smooth_joints/2D, 400 points, seed 87212,
        d% 37.5 where the spline gives 76; two arcs of 263° spiralling round an arch's
        band, one inside the other, each nearest to one half of it: open/2D σ 0.01,
        1,500 points, 8 % outliers, seed 87502, d% −666, where outliers kept near the
        outer arc made its points' stretch read 3.4, twice the arch's). Nor is an open
        chain whose free end lies farther than 4σ̂ from its first or last point
        (:func:`_stray_ends`). ``pts``: the points the chain was fitted to (default the
        search points)."""
        pts = self.pts if pts is None else pts
        if self.folds_back(fit, pts):
            return False
        lab = _assignment(fit, pts)
        # a one-piece loop sweeps a full turn (to the closure's 1e-4 σ̂)
        turn = 2 * np.pi * (1 + 1e-6) if len(fit.pieces) == 1 and self.closed else 2 * np.pi
        for k, p in enumerate(fit.pieces):
            if isinstance(p, Arc | EllipseArc) and abs(p.sweep) >= turn:
                return False
            if isinstance(p, Arc) and p.radius < _MIN_RADIUS_SIGMAS * self.sigma:
                return False
            if isinstance(p, EllipseArc) and (min(p.a, p.b) < 2 * self.sigma or p.tightest_radius
                                              < _MIN_RADIUS_SIGMAS * self.sigma):
                return False
            own = pts[_cyclic(lab == k) if self.closed else lab == k]
            covered = sequence_length(own, self.sigma) if len(own) >= 2 else 0.0
            if p.length > _MAX_LENGTH_RATIO * covered + 4 * self.sigma:
                return False
        return True

    def folds_back(self, fit: ChainFit, pts: np.ndarray) -> bool:
        """The chain, fitted to the ordered points ``pts``, is no drawing of a section
        at all: an open chain's free end lies farther than 4σ̂ from its first or last
        point (:func:`_stray_ends`), or the chain crosses itself, or comes back within
        2σ̂ of itself more than a full turn of a 3σ̂ arc along it
        (:func:`~curveflow.nodes.geometry.doubles_back`)."""
        if not self.closed and _stray_ends(fit, pts, self.sigma):
            return True
        line = _chain_polyline(fit.pieces)
        if self.closed:  # the loop's two ends one vertex: round-off there is no crossing
            line[-1] = line[0]
        return crosses_itself(line) or doubles_back(
            line, 2 * self.sigma, 2 * np.pi * _MIN_RADIUS_SIGMAS * self.sigma, self.closed)

    def on_all(self, fit: ChainFit) -> ChainFit:
        """The chain refitted to all the points (warm start, at most _TRIAL_NFEV
        evaluations like every trial: where LM creeps on, along a joint the data barely
        fix, the RSS is flat and the BIC already as good as final; cached)."""
        key = (fit.spec, fit.beta.tobytes())
        if key not in self._full:
            self._full[key] = fit_chain(self.all, fit.spec, fit.beta, self.sigma,
                                        max_nfev=_TRIAL_NFEV,
                                        ftol=_search_ftol(len(self.all)))
        return self._full[key]

    def accept(self, cur: ChainFit, new: ChainFit, what: str) -> ChainFit | None:
        """``new`` if it is plausible and lowers the BIC on the search points and then
        on all the points (the search points screen, all the points decide). One
        that lowers the BIC but holds inner arcs tighter than 3σ̂ — corners the noise
        cannot resolve, which the move tightened — is tried with them dropped, their
        neighbours meeting at corners (measured: a pointed arch at σ = 1 % of the span
        whose apex was a short arc; every move that mended the jambs' joints tightened
        it below 3σ̂, and dropping it alone raised the BIC by 0.6)."""
        self.trials.append((what, cur.bic, new.bic))
        if not new.bic < cur.bic - 1e-9:
            return None
        if not self.plausible(new):
            tight = self._tight(new)
            return self._without(cur, new, tight, f"{what}, arc{'s' * (len(tight) > 1)} "
                                 f"tighter than {_MIN_RADIUS_SIGMAS:g}σ̂ dropped"
                                 ) if tight else None
        if self.all is not None:
            full_cur, full_new = self.on_all(cur), self.on_all(new)
            # the chain the points decide on must be a model of the curve too: refitted
            # to all of them it may fold back where the search points' fit did not
            # (smooth_joints/2D σ = 0.02, n = 2000, seed 86380: an end arc of radius
            # 1.7σ̂ curling 314° on all the points, accepted by its BIC, d% 68.1)
            if not full_new.bic < full_cur.bic - 1e-9 or not self.plausible(full_new, self.all):
                self.trials.append((f"{what}: rejected on all points", full_cur.bic,
                                    full_new.bic))
                return None
            self.log.append(f"{what}: BIC {full_cur.bic:.1f} → {full_new.bic:.1f}")
        else:
            self.log.append(f"{what}: BIC {cur.bic:.1f} → {new.bic:.1f}")
        return new

    def _tight(self, fit: ChainFit) -> list[int]:
        """The inner arcs (any, in a closed chain of three or more) of radius below
        3σ̂."""
        n = len(fit.pieces)
        inner = range(n) if fit.spec.closed and n >= 3 else range(1, n - 1)
        return [k for k in inner if isinstance(fit.pieces[k], Arc)
                and fit.pieces[k].radius < _MIN_RADIUS_SIGMAS * self.sigma]

    def _without(self, cur: ChainFit, fit: ChainFit, gone: Sequence[int], label: str,
                 force: bool = False) -> ChainFit | None:
        """:meth:`_try` of ``fit`` with the pieces ``gone`` dropped at once (inner
        pieces; their neighbours meet at corners; a closed chain restarts after the
        first piece dropped, its seam a corner there), against ``cur``."""
        spec = fit.spec
        n = len(spec.kinds)
        if not gone or n - len(gone) < 2:
            return None
        order = [(gone[0] + 1 + i) % n for i in range(n)] if spec.closed else range(n)
        keep = [k for k in order if k not in gone]
        pairs = zip(keep, keep[1:] + keep[:1] if spec.closed else keep[1:])
        corners = [spec.joints[a] if b == (a + 1) % n else True for a, b in pairs]
        return self._try(cur, [spec.kinds[k] for k in keep], corners,
                         [fit.pieces[k] for k in keep], label, force)

    def smooth_joints(self, cur: ChainFit) -> tuple[ChainFit, bool]:
        """Make a corner smooth, or an arc a line, when that lowers the BIC (the
        likelihood-ratio test of the nested model; tried in order of their Wald
        statistics, the least significant first)."""
        spec = cur.spec
        se = np.sqrt(np.clip(np.diag(cur.cov), 1e-300, None))
        tests = []
        for j, c in enumerate(spec.corners):
            if c:
                i = turn_index(spec, j)
                tests.append(((cur.beta[i] / se[i]) ** 2, "joint", j))
        if spec.closed and spec.seam_corner:  # the seam: a joint like the others
            turn, se_turn = seam_turn(cur)
            tests.append(((turn / max(se_turn, 1e-300)) ** 2, "joint", len(spec.kinds) - 1))
        if "line" in self.kinds:
            for k, kind in enumerate(spec.kinds):
                if kind == "arc":
                    i = _kappa_index(spec, k)
                    tests.append(((cur.beta[i] / se[i]) ** 2, "flat", k))
        for wald, what, j in sorted(tests):
            if wald > _WALD_SCREEN * self.ln:
                break  # far beyond what the nested model could match
            pieces = list(cur.pieces)
            if what == "joint":
                kinds, corners = spec.kinds, list(spec.joints)
                corners[j] = False
                label = (f"{'the seam' if j == len(spec.corners) else f'joint {j + 1}'} "
                         f"made smooth (turn z² = {wald:.1f})")
            else:
                pieces[j] = Line(pieces[j].start, pieces[j].end)
                kinds, corners = (*spec.kinds[:j], "line", *spec.kinds[j + 1:]), spec.joints
                label = f"piece {j + 1} made straight (curvature z² = {wald:.1f})"
            new = self.accept(cur, _refit(self.pts, kinds, corners, pieces, self.sigma,
                                          _TRIAL_NFEV, self.closed), label)
            if new is not None:
                return new, True
        return cur, False

    def _piece_on(self, kind: str, sel: np.ndarray, loop: bool = False
                  ) -> tuple[Piece, np.ndarray] | None:
        """The piece of ``kind`` fitted to the points ``sel`` (in order along the loop
        when closed) and their distances to it (m,); ``loop``: they go round the whole
        loop (the arc's or ellipse's sweep follows their order, no reorientation)."""
        pts = self.pts[_cyclic(sel) if self.closed else sel]
        if len(pts) < 8:
            return None
        try:
            # σ̂ = 0: no RANSAC start and no re-selection of inliers — the search's
            # points are the inliers already (within 4σ̂ of the chain)
            f = fit_piece(kind, pts, 0.0, self.seed, max_nfev=_TRIAL_NFEV)
        except (ValueError, np.linalg.LinAlgError):
            return None
        d = f.piece.foot(pts)[1]  # all the points, not only the piece fit's inliers
        return (f.piece if loop else _oriented(f.piece, pts[-1] - pts[0])), d

    def _try(self, cur: ChainFit, kinds: Sequence[str], corners: Sequence[bool],
             pieces: Sequence[Piece], label: str, force: bool = False) -> ChainFit | None:
        """The refitted chain if it is plausible and (unless ``force``) lowers the BIC."""
        try:
            new = _refit(self.pts, kinds, corners, pieces, self.sigma, _TRIAL_NFEV,
                         self.closed)
        except (ValueError, np.linalg.LinAlgError):
            return None
        if force and self.plausible(new):
            self.log.append(f"{label} (the chain looped on itself): BIC {cur.bic:.1f} → "
                            f"{new.bic:.1f}")
            return new
        return self.accept(cur, new, label)

    def merges(self, cur: ChainFit, across: bool = False) -> tuple[ChainFit, bool]:
        """Replace neighbouring pieces by one line, arc or elliptical arc when BIC falls.
        The joints around the new piece keep their kind, or, failing that, become
        corners (the pieces replaced may have held a corner inside). A closed chain's
        runs go round the seam too (:meth:`_merges_round`). ``across`` (open chains):
        only the elliptical runs of two or more inner pieces that hold a line or a
        corner, the ones left out otherwise (an end piece: a jamb, a free end; each
        run screened costs an ellipse fit, ≈ 0.2 s on 600 points)."""
        if cur.spec.closed:
            return self._merges_round(cur)
        spec = cur.spec
        lab = _assignment(cur, self.pts)
        d = chain_distances(cur.pieces, self.pts)
        k_n = len(spec.kinds)
        trials = [] if across else [(a, a + 2, kind) for a in range(k_n - 1)
                                    for kind in ("line", "arc") if kind in self.kinds]
        if "ellipse" in self.kinds:
            first, stop = (1, k_n - 1) if across else (0, k_n)  # the pieces a run may hold
            for a in range(first, stop):
                for b in range(a + 1, min(stop, a + _MAX_ELLIPSE_RUN) + 1):
                    run = spec.kinds[a:b]
                    smooth = "line" not in run and not any(spec.corners[a:b - 1])
                    if not (smooth or across):
                        break
                    if run != ("ellipse",) and (smooth != across) and (b - a > 1 or not across):
                        trials.append((a, b, "ellipse"))
        for a, b, kind in trials:
            sel = (lab >= a) & (lab < b)
            got = self._piece_on(kind, sel)
            if got is None:
                continue
            piece, d_new = got
            reach = self._neighbours_reach(cur, a, b, sel)
            rss_local = float(np.sum(np.minimum(d_new, reach) ** 2))
            removed = sum(SIZE[spec.kinds[k]] for k in range(a, b)) + sum(
                spec.corners[k] for k in range(a, b - 1))
            gain = (float(d[sel] @ d[sel]) - rss_local) / self.sigma**2
            if gain + (removed - SIZE[kind]) * self.ln <= 0:
                continue  # not even the unconstrained new piece lowers the BIC
            kinds = [*spec.kinds[:a], kind, *spec.kinds[b:]]
            before, after = list(spec.corners[:a]), list(spec.corners[b - 1:])
            pieces = [*cur.pieces[:a], piece, *cur.pieces[b:]]
            label = f"pieces {a + 1}–{b} ({'+'.join(spec.kinds[a:b])}) merged into one {kind}"
            variants = [(before, after)]
            sharp = ([*before[:-1], True] if before else [], [True, *after[1:]] if after else [])
            if sharp != (before, after):
                variants.append(sharp)
            for bf, af in variants:
                new = self._try(cur, kinds, [*bf, *af], pieces, label)
                if new is not None:
                    return new, True
        return cur, False

    def _neighbours_reach(self, cur: ChainFit, a: int, b: int, sel: np.ndarray
                          ) -> np.ndarray:
        """(m,) distance of the points ``sel`` of pieces a … b − 1 of an open chain to
        its pieces a − 1 and b drawn on into the run by its length (an arc or
        elliptical arc by at most the rest of a full turn); ∞ where there are none.

        A merge's screen counts each point at its distance to the new piece or to these,
        the nearer: the chain fit moves the joints, so the neighbours take back points
        the pieces replaced had taken from them (measured: an elliptical arch, seed
        9034, whose haunch arc ran 0.14 of the span down the jamb to a corner; the one
        ellipse fitted to the run's points bent to that stretch, RSS 403.5 σ̂² against
        the chain's 377.1, and the move to the true chain, BIC 633.8 → 625.6, was
        never tried)."""
        span = sum(p.length for p in cur.pieces[a:b])
        reach = np.full(int(sel.sum()), np.inf)
        for k, at_end in ((a - 1, True), (b, False)):
            if not 0 <= k < len(cur.pieces):
                continue
            p = cur.pieces[k]
            more = span / max(p.length, 1e-300)
            if not isinstance(p, Line):
                more = max(0.0, min(more, 2 * np.pi / max(abs(p.sweep), 1e-300) - 1.0))
            drawn = _trimmed(p, 0.0, 1.0 + more) if at_end else _trimmed(p, -more, 1.0)
            reach = np.minimum(reach, drawn.foot(self.pts[sel])[1])
        return reach

    def _merges_round(self, cur: ChainFit) -> tuple[ChainFit, bool]:
        """:meth:`merges` on a closed chain: a run of pieces a, a + 1, … (modulo their
        number, so across the seam) is tried as one piece, the chain restarted at the
        run; a run of every piece becomes a one-piece loop (a full circle or ellipse,
        smooth all round: its sweep a full turn)."""
        spec = cur.spec
        kinds, joints, k_n = spec.kinds, spec.joints, len(spec.kinds)
        lab = _assignment(cur, self.pts)
        d = chain_distances(cur.pieces, self.pts)
        # as in merges: pairs into a line or an arc first, then runs into an ellipse
        trials = [(a, 2, kind) for a in range(k_n if k_n > 2 else k_n - 1)
                  for kind in ("line", "arc") if kind in self.kinds
                  and not (kind == "line" and k_n == 2)]
        if "ellipse" in self.kinds:
            for size in range(1, min(k_n, _MAX_ELLIPSE_RUN) + 1):
                for a in range(k_n if size < k_n else 1):
                    run = [kinds[(a + i) % k_n] for i in range(size)]
                    inner = [joints[(a + i) % k_n]
                             for i in range(size - 1 if size < k_n else k_n)]
                    # the whole loop as one ellipse is smooth all round whatever
                    # the joints were (a lens of two arcs, cornered, round an ellipse)
                    if "line" not in run and run != ["ellipse"] and (
                            size == k_n or not any(inner)):
                        trials.append((a, size, "ellipse"))
        for a, size, kind in trials:
            rk, rj, rp = (_rotated(v, a) for v in (kinds, joints, cur.pieces))
            sel = np.isin(lab, [(a + i) % k_n for i in range(size)])
            got = self._piece_on(kind, sel, loop=size == k_n)
            if got is None:
                continue
            piece, d_new = got
            rss_local = float(d_new @ d_new)
            new_joints = [False] if size == k_n else rj[size - 1:]
            new_kinds = [kind, *rk[size:]]
            spent = spec.n_params - _spec(new_kinds, new_joints, True).n_params
            gain = (float(d[sel] @ d[sel]) - rss_local) / self.sigma**2
            if gain + spent * self.ln <= 0:
                continue  # not even the unconstrained new piece lowers the BIC
            pieces = [piece, *rp[size:]]
            names = "+".join(rk[:size])
            label = (f"pieces {a + 1}–{(a + size - 1) % k_n + 1} ({names}) merged into one "
                     f"{kind}" if size < k_n else f"the loop ({names}) merged into one "
                     f"closed {kind}")
            variants = [new_joints]
            if len(new_joints) > 1 and not (new_joints[0] and new_joints[-1]):
                variants.append([True, *new_joints[1:-1], True])
            for jj in variants:
                new = self._try(cur, new_kinds, jj, pieces, label)
                if new is not None:
                    return new, True
        return cur, False

    def loops(self, cur: ChainFit) -> tuple[ChainFit, bool]:
        """A closed chain replaced by a one-piece loop — a full circle, a full ellipse
        — when that lowers the BIC (the lower of the two tried first; a one-piece loop
        is tried as the other kind): the column section's models, tried outright (the
        search's merges reach them only through smooth neighbours; a lens of two
        cornered arcs round an ellipse never gets there)."""
        now = cur.spec.kinds if len(cur.spec.kinds) == 1 else ()
        # not robust: the search's points are inliers already (as in _piece_on)
        for new in _loop_fits(self.pts, self.sigma, self.kinds, self.seed, now,
                              _TRIAL_NFEV, robust=False):
            got = self.accept(cur, new, f"the loop drawn as one closed {new.spec.kinds[0]}")
            if got is not None:
                return got, True
        return cur, False

    def bends_and_splits(self, cur: ChainFit) -> tuple[ChainFit, bool]:
        """Make a line an arc, or split a piece that misfits its points (reduced χ²
        beyond 1 + 4√(2/m)) into two pieces of the kinds that fit each half best,
        meeting at a corner, when the BIC falls (the segmentation may have cut a short
        arc as a line, or missed a joint); failing those, draw an end arc's straight
        end as its line (:meth:`_end_lines`)."""
        spec = cur.spec
        lab = _assignment(cur, self.pts)
        d = chain_distances(cur.pieces, self.pts)
        if "arc" in self.kinds:
            for k, kind in enumerate(spec.kinds):
                if kind != "line":
                    continue
                sel = lab == k
                got = self._piece_on("arc", sel)
                if got is None or (float(d[sel] @ d[sel]) - float(got[1] @ got[1])
                                   ) / self.sigma**2 <= self.ln:
                    continue  # not even the unconstrained arc pays for its curvature
                kinds = (*spec.kinds[:k], "arc", *spec.kinds[k + 1:])
                pieces = [*cur.pieces[:k], got[0], *cur.pieces[k + 1:]]
                new = self._try(cur, kinds, spec.joints, pieces, f"piece {k + 1} bent into an arc")
                if new is not None:
                    return new, True
        for k in range(len(spec.kinds)):
            own = np.flatnonzero(lab == k)
            m = len(own)
            if m < 4 * MIN_POINTS:
                continue
            if self.closed:  # halves along the piece (its points may run across the seam)
                own = own[np.argsort(cur.pieces[k].foot(self.pts[own])[0], kind="stable")]
            chi = float(d[own] @ d[own]) / (m * self.sigma**2)
            if chi <= 1.0 + 4.0 * np.sqrt(2.0 / m):
                continue
            halves, kinds_k, rss_halves = [], [], 0.0
            for part in (own[: m // 2], own[m // 2:]):
                sel = np.zeros(len(self.pts), dtype=bool)
                sel[part] = True
                best = None
                for kind in ("line", "arc"):
                    if kind in self.kinds:
                        got = self._piece_on(kind, sel)
                        if got is not None and (best is None or got[1] @ got[1] < best[2]):
                            best = (kind, got[0], float(got[1] @ got[1]))
                if best is None:
                    break
                kinds_k.append(best[0])
                halves.append(best[1])
                rss_halves += best[2]
            added = sum(SIZE[kk] for kk in kinds_k) + 1 - SIZE[spec.kinds[k]]
            if len(halves) != 2 or (float(d[own] @ d[own]) - rss_halves) / self.sigma**2 \
                    <= added * self.ln:
                continue  # not even two unconstrained pieces pay for themselves
            kinds = (*spec.kinds[:k], *kinds_k, *spec.kinds[k + 1:])
            corners = (*spec.joints[:k], True, *spec.joints[k:])
            pieces = [*cur.pieces[:k], *halves, *cur.pieces[k + 1:]]
            new = self._try(cur, kinds, corners, pieces,
                            f"piece {k + 1} ({spec.kinds[k]}, χ²/m = {chi:.2f}) split in two")
            if new is not None:
                return new, True
        return self._end_lines(cur)

    def _end_lines(self, cur: ChainFit) -> tuple[ChainFit, bool]:
        """An open chain's end arc whose free end runs out straight: its outer quarter
        drawn as the tangent line it continues in (+1 parameter, the joint smooth), kept
        when the BIC falls. Within the noise an arc bends a short straight end into its
        own curve, so no piece misfits and nothing else splits it (measured: an ogee
        cornice — line, arc, reverse arc, line — at σ = 0.02, 2,000 points: on 86372,
        86379 and 86381 the search ended with one or both end lines bent into their
        arcs, BIC 11–24 above the true chain's; through auto.fit on 16 other clouds,
        86420–86435, d% 89.85 → 92.05, 4 better by 8–9 points, none worse)."""
        spec = cur.spec
        if spec.closed or "line" not in self.kinds:
            return cur, False
        last = len(spec.kinds) - 1
        for k in dict.fromkeys((0, last)):
            arc = cur.pieces[k]
            if spec.kinds[k] != "arc":
                continue
            if k == 0:
                line, rest = _trimmed(arc, 0.0, 0.25), _trimmed(arc, 0.25, 1.0)
                parts = [Line(line.start, line.end), rest]
                kinds, corners = ("line", *spec.kinds), (False, *spec.joints)
                pieces = [*parts, *cur.pieces[1:]]
            else:
                rest, line = _trimmed(arc, 0.0, 0.75), _trimmed(arc, 0.75, 1.0)
                parts = [rest, Line(line.start, line.end)]
                kinds, corners = (*spec.kinds, "line"), (*spec.joints, False)
                pieces = [*cur.pieces[:-1], *parts]
            new = self._try(cur, kinds, corners, pieces,
                            f"the {'first' if k == 0 else 'last'} piece's free end drawn "
                            "as its tangent line")
            if new is not None:
                return new, True
        return cur, False

    def reshapes(self, cur: ChainFit) -> tuple[ChainFit, bool]:
        """Two-step moves, tried when no single move lowers the BIC; each half of one
        alone may raise the BIC where both together lower it (measured, fresh arch
        sections at σ = 1 % of the span, 500 points: the true chain's BIC 7–15 below
        the one the single moves stopped at).

        - An inner line bent into an arc whose cornered ends are made smooth at once
          (+1 parameter, −1 per corner): a shallow haunch arc the segmentation cut as
          a line between corners. The arc starts as the line itself (curvature
          10⁻⁶ / length), the corners flattened by :func:`_refit` (an arc fitted to
          the line's points alone is often a tight hook: measured, radius 0.024 of
          the span sweeping 169° on a haunch of radius 0.2). An end line's bend and
          then its joint are single moves.
        - An arc set into a corner where a piece was dropped by force, tangent to
          both pieces (+1: the inverse of that drop, which a chain whose first pieces
          looped had to make whatever its BIC). It starts as the shortest piece the
          segmentation allows, 12σ̂ long, and the fit grows it.
        - A run of two to four pieces that holds a line or a corner drawn as one
          elliptical arc (:meth:`merges` tries runs of smooth arcs only): a half
          ellipse cut into lines and arcs.
        """
        spec = cur.spec
        joints, k_n = spec.joints, len(spec.kinds)
        if "arc" in self.kinds:
            for k, kind in enumerate(spec.kinds):
                if kind != "line":
                    continue
                if not spec.closed and k in (0, k_n - 1):
                    continue  # an end piece: the bend alone, then its joint, are single moves
                ends = [j for j in ((k - 1) % k_n if spec.closed else k - 1, k)
                        if 0 <= j < len(joints) and joints[j]]
                if not ends:
                    continue  # bends_and_splits tries the bend alone
                kinds = (*spec.kinds[:k], "arc", *spec.kinds[k + 1:])
                pieces = [*cur.pieces[:k], _flat_arc(cur.pieces[k]), *cur.pieces[k + 1:]]
                for smooth in ([ends] if len(ends) == 1 else [ends, ends[:1], ends[1:]]):
                    corners = [c and j not in smooth for j, c in enumerate(joints)]
                    label = (f"piece {k + 1} bent into an arc, joint"
                             f"{'s' if len(smooth) > 1 else ''} "
                             f"{' and '.join(str(j + 1) for j in smooth)} made smooth")
                    new = self._try(cur, kinds, corners, pieces, label)
                    if new is not None:
                        return new, True
        if "arc" in self.kinds:
            for j, corner in enumerate(spec.corners):
                got = _fillet(cur.pieces[j], cur.pieces[j + 1],
                              0.5 * MIN_PIECE_SIGMAS * self.sigma) if corner \
                    and self._forced_near(cur.pieces[j].end) else None
                if got is None:
                    continue
                kinds = (*spec.kinds[:j + 1], "arc", *spec.kinds[j + 1:])
                corners = [*spec.joints[:j], False, False, *spec.joints[j + 1:]]
                pieces = [*cur.pieces[:j], *got, *cur.pieces[j + 2:]]
                new = self._try(cur, kinds, corners, pieces,
                                f"an arc set into joint {j + 1}, tangent both sides")
                if new is not None:
                    return new, True
        if "ellipse" in self.kinds and not spec.closed:
            return self.merges(cur, across=True)
        return cur, False

    def _forced_near(self, corner: np.ndarray) -> bool:
        """A piece dropped without the BIC's consent (:meth:`drops` forced on a chain
        that looped) lay within its own length, or 12σ̂, of ``corner``."""
        return any(float(np.hypot(*(corner - mid))) <= max(length, MIN_PIECE_SIGMAS * self.sigma)
                   for mid, length in self.forced)

    def bridges_gap(self, cur: ChainFit, k: int) -> bool:
        """Piece k runs mostly where there are no points: more than half its length
        lies in gaps between the feet of its points (and its ends) longer than
        max(12σ̂, 5 × the median spacing of the points) — a piece the chain drew
        across an occlusion, e.g. a chord from an arc's last points to the top of a
        jamb, where the arc and the jamb would meet across the gap by themselves."""
        piece = cur.pieces[k]
        own = self.pts[_assignment(cur, self.pts) == k]
        if len(own) < 2:
            return True
        f = np.sort(piece.foot(own)[0])
        steps = np.diff(np.concatenate([[0.0], f, [1.0]])) * piece.length
        spacing = float(np.median(np.linalg.norm(np.diff(self.pts, axis=0), axis=1)))
        gap = max(MIN_PIECE_SIGMAS * self.sigma, 5.0 * spacing)
        return float(steps[steps > gap].sum()) > 0.5 * piece.length

    def drops(self, cur: ChainFit, force: bool = False) -> tuple[ChainFit, bool]:
        """Remove an inner piece shorter than 3 × the shortest piece the segmentation
        allows, or one that mostly bridges a gap in the points (:meth:`bridges_gap`);
        its neighbours then meet at a corner (the BIC decides). With ``force`` (an
        implausible chain), the first plausible result is kept whatever its BIC, the
        piece after the one dropped starting at the foot of the end before it
        (:func:`_from_foot`); an open chain's end piece whose free end strays from its
        end point (:func:`_stray_ends`) is tried first, the next piece drawn on to the
        end."""
        spec = cur.spec
        short = 3 * MIN_PIECE_SIGMAS * self.sigma
        k_n = len(spec.kinds)
        if force and not spec.closed and k_n >= 2:
            for k in _stray_ends(cur, self.pts, self.sigma):
                kinds, pieces = (list(v) for v in (spec.kinds, cur.pieces))
                corners = list(spec.corners[1:] if k == 0 else spec.corners[:-1])
                del kinds[k], pieces[k]
                new = self._try(cur, kinds, corners, pieces,
                                f"end piece {k + 1} ({spec.kinds[k]}) dropped", force)
                if new is not None:
                    self.forced.append(_middle(cur.pieces[k]))
                    return new, True
        # a closed chain of three or more: any piece (its neighbours meet across it)
        for k in range(k_n) if spec.closed and k_n >= 3 else range(1, k_n - 1):
            if cur.pieces[k].length > short and not force and not self.bridges_gap(cur, k):
                continue
            if spec.closed:  # restarted after piece k, which comes last and goes
                kinds, corners, pieces = (_rotated(v, k + 1)[:-1] for v in (
                    spec.kinds, spec.joints, cur.pieces))
                corners = [*corners[:-1], True]
            else:
                kinds = [*spec.kinds[:k], *spec.kinds[k + 1:]]
                corners = [*spec.corners[:k - 1], True, *spec.corners[k + 1:]]
                pieces = [*cur.pieces[:k], *cur.pieces[k + 1:]]
                if force:  # a spike's return leg: the chain goes on where it passes by
                    pieces[k] = _from_foot(pieces[k], pieces[k - 1].end)
            new = self._try(cur, kinds, corners, pieces,
                            f"piece {k + 1} ({spec.kinds[k]}) dropped", force)
            if new is not None:
                if force:
                    self.forced.append(_middle(cur.pieces[k]))
                return new, True
        if force:
            return self._drop_pointless(cur)
        return cur, False

    def _drop_pointless(self, cur: ChainFit) -> tuple[ChainFit, bool]:
        """An implausible chain that no single drop mends: drop at once every piece
        nearest to fewer than MIN_POINTS of the points, an open chain's end pieces
        excepted (the pieces the chain drew there loop off where no points hold them);
        their neighbours meet at corners (a closed chain restarts after the first piece
        dropped, its seam a corner there). Kept when that is plausible.

        Measured: an ogee at σ = 0.5 % of the span with 3 % outliers (seed 82537): the
        first chain's three pieces at a shoulder kept 0, 0 and 1 of the points within
        4σ̂ and looped 0.45 of the span out over no points; each single drop left the
        other two looping, so the search stopped there (d% −897)."""
        n = len(cur.spec.kinds)
        own = np.bincount(_assignment(cur, self.pts), minlength=n)
        droppable = range(n) if cur.spec.closed else range(1, n - 1)
        gone = [k for k in droppable if own[k] < MIN_POINTS]
        new = self._without(cur, cur, gone,
                            f"pieces {', '.join(str(k + 1) for k in sorted(gone))} dropped, "
                            f"fewer than {MIN_POINTS} points each", force=True)
        if new is None:
            return cur, False
        self.forced += [_middle(cur.pieces[k]) for k in gone]
        return new, True


def fit_primitives(xy: np.ndarray, sigma: float, kinds: Sequence[str] = KINDS,
                   seed: int = 0, max_rounds: int = 30, search_points: int = 1500,
                   max_pieces: int | None = None,
                   rival: np.ndarray | None = None, depth: np.ndarray | None = None,
                   closed: bool = False, noise_stride: int | None = None) -> PrimitiveFit:
    """Lines, arcs and elliptical arcs through ordered 2D points, chosen by BIC.

    Parameters
    ----------
    xy : (n, 2) float64 points in order along one open branch (outliers may remain:
        points farther than 4σ̂ from their neighbours' running median or from the
        robust pieces are left out before the segmentation, and points farther than
        4σ̂ from the chain after it).
    sigma : σ̂ > 0, the noise across the curve (units of xy), measured beforehand
        (e.g. :func:`curveflow.nodes.fit.bspline.estimate_noise`).
    kinds : the piece kinds allowed, a subset of ``("line", "arc", "ellipse")``.
    seed : seed of the RANSAC starts.
    search_points : the model search runs on at most this many points, evenly spread
        along the sequence (the criterion's power grows with n, its cost too); the
        chosen model is then fitted to all of them.
    max_pieces : raise :class:`TooManyPieces` (before the costly search) when the first
        segmentation needs more pieces than this; None: no limit.
    rival : (n,) distance of every point to the free-form curve the chain will be
        compared with (``fit.choose_form``, in the points' own space); raise
        :class:`RivalFitsBetter` (before the search) when the first chain — one piece per
        segment, a corner at every joint, the most flexible chain the search starts
        from — already fails the form test's residual half
        (:func:`~curveflow.nodes.primitives.choose.residual_test`) against it on the
        search points. The search then only trades residual for fewer parameters (the
        bends and splits it may add are rare and small), so it would not pass either;
        for the same reason the search gives up (RivalFitsBetter, with the number of
        moves) as soon as the chain it has simplified fails that test: every move after
        it would raise the residual further. Measured: the 2D cornice at σ = 0.01,
        1,500 points, 5 % outliers searched 23 s to a chain the comparison turned down
        (RSS ratio 1.25 against the bound 1.11).
        Raise :class:`NoiseVaries` (before the search) when the scatter about that chain
        and about the rival varies along the section
        (:func:`~curveflow.nodes.primitives.choose.block_variance_ratio` of the squared
        distances within 4σ̂ of each, both beyond their bounds): the comparison turns
        down a chain whose residuals are heteroscedastic (its pieces were priced
        against one σ̂), and the search's simpler chains leave the same varying
        scatter. Both curves, not the first chain alone: a chain that misfits one
        stretch leaves a systematic residual there too. Earlier still, before any fit,
        when the scatter about the rival varies so and the noise measured along the
        points does too (:func:`noise_spread` at or beyond fit.bspline's limit):
        measured (main 0226437, 600-point arch sections of seeds 9000–9039,
        33000–33039, 80250–80289): 6 of the 120 rivals' residuals vary, their points'
        spread 1.28–1.72, below the limit 1.8; on the 24 fresh worn cornices (seeds
        80200–80239) that reached the comparison every rival's does, spread 1.94–3.42.
        It saves the robust segmentation and the first chain (≈ 1.5 s on an 800-point
        cornice under load): auto.fit's speed-up over make_smoothing_spline there,
        median of 40, 1.6× → 4.1× (the same curves).
        Raise :class:`FoldsBack` when that chain, refitted to the points within 4σ̂ of
        it, folds back over them (``_Search.plausible``: two long lines meeting far
        off, a loop) and no dropped piece mends it: the search accepts only plausible
        chains, and one that covers the noise band twice fits it better than any
        plausible mend, so the search would return it unchanged, a chain
        ``fit.choose_form`` turns down for the curve it draws where there are no
        points. Measured: on the worn cornice at σ = 0.03 (1,500 and 5,000 points,
        outliers) the first chains were 39 and 121 long where the points sample 1.6
        and 1.5 and the search made no move (auto.fit 4.2 and 4.6 s, now 1.7 and
        2.1 s, same curves; load ≈ 3); on 120 arch sections (seeds 9000,
        33000 at 600 points, 34000 at 1,500, 10 types × σ 0.5/1 % × 0/3 % outliers)
        it gave up on one whose chain the comparison had turned down anyway.
    depth : (n,) offsets of the points from the plane ``xy`` was projected to (3D
        input; None: zeros): a point's distance to the planar chain is √(d² + depth²),
        the distance the form test measures. With a ``rival``, raise
        :class:`LeavesItsPlane` first (before any fit) when the offsets depart from the
        plane systematically (:func:`plane_departure`): the free-form curve follows the
        section out of its plane, no planar chain can.

    closed : the points go once round a loop (the last is followed by the first):
        the chain is closed — the last piece ends where the first starts, and the seam
        is a joint like the others, a corner or tangent-continuous by the same test,
        placed where the fit puts it. The segmentation cuts the sequence where it is
        stored; the first chain is closed with a corner at that cut, and the search's
        moves go round the seam (a merge of the last and first pieces moves the seam
        to another joint; the seam's turn is tested by its Wald statistic like every
        corner's), so the stored start costs nothing: wherever it lies, a piece running
        across it is merged back into one. A full circle ends as one closed arc, an
        ellipse loop as one closed elliptical arc (:meth:`_Search._merges_round`).
    noise_stride : the stride of :func:`~curveflow.nodes.fit.bspline.noise.
        noise_and_stride` on ``xy`` when the caller measured σ̂ with it (given to
        :func:`noise_spread`; None: measured there when needed).

    Returns
    -------
    PrimitiveFit (see the module docstring for the selection).
    """
    kinds = tuple(kinds)
    if not kinds or any(k not in KINDS for k in kinds):
        raise InputError(f"kinds must be a non-empty subset of {KINDS} (got {kinds})")
    if not sigma > 0:
        raise InputError(f"sigma must be > 0 (got {sigma})")
    x = as_coords(xy, "points to fit with primitives", 2 * MIN_POINTS, spread=True, dim=2)
    if rival is not None and depth is not None:
        ratio, bound, blocks = plane_departure(depth)
        if ratio > bound:
            raise LeavesItsPlane(ratio, bound, blocks)
    if rival is not None:
        # before any fit: the scatter about the rival varies along the section, and so
        # does the noise measured from the points alone (two estimates of one thing: a
        # rival misfitting a stretch, or corners in the points, make only one of them)
        r = np.asarray(rival, dtype=np.float64)
        ratio, bound, blocks = block_variance_ratio(r[r <= _TRIM * sigma] ** 2)
        if ratio > bound:
            spread, limit = noise_spread(x, noise_stride)
            if spread >= limit:
                raise NoiseVaries(ratio, bound, blocks, "the free-form curve",
                                  f", and the noise measured along the points varies "
                                  f"{spread:.2f} × (σ̂ of the noisiest tenth over the "
                                  f"quietest; fit.bspline's limit {limit:.2f})")
    seg_kinds = tuple(k for k in ("line", "arc") if k in kinds) or ("arc",)
    robust = robust_segmentation(x, sigma, seg_kinds, seed, trim=_TRIM)
    segs = robust.segments
    x_in = x[robust.inliers]
    if max_pieces is not None and len(segs) > max_pieces:
        raise TooManyPieces(len(segs), max_pieces)
    pieces, kk = [], []
    for s in segs:
        part = x_in[s.start:s.stop]
        f = fit_piece(s.kind, part, sigma, seed)
        pieces.append(_oriented(f.piece, part[-1] - part[0]))
        kk.append(s.kind)
    sub = x_in if len(x_in) <= search_points else x_in[_spread(len(x_in), search_points)]
    closed = bool(closed) and kk != ["line"]  # one line cannot close
    first = _refit(sub, kk, [True] * (len(kk) - (not closed)), pieces, sigma, closed=closed)
    # the rival test runs on all the points (at most search_points of them, spread), as
    # fit.choose_form's will: points the chain leaves out as outliers count too — but
    # not scattered ones only the rival comes near, which the comparison discounts when
    # the rival strays out to them (a superset of what it accepts: no false give-up)
    probe = np.arange(len(x)) if len(x) <= search_points else _spread(len(x), search_points)

    def on_probe(chain: ChainFit) -> np.ndarray:
        d = chain_distances(chain.pieces, x[probe])
        return d if depth is None else np.hypot(d, np.asarray(depth, np.float64)[probe])

    def against_rival(chain: ChainFit) -> ResidualTest:
        d = on_probe(chain)
        r = np.asarray(rival, dtype=np.float64)[probe]
        test = residual_test(d, r, sigma)
        only = test.keep & (d > _TRIM * sigma)
        if test.passed or longest_run(only) >= MIN_POINTS:
            return test
        return residual_test(d[~only], r[~only], sigma)

    first_test = None
    loop_note = ""
    if closed and len(kk) > 1:
        # a column section is most often one circle or ellipse: the first chain is the
        # lowest-BIC of the cornered chain and the one-piece loops, and one that the
        # rival test would pass (the flexible chain, far from converged round a loop,
        # may not: measured, a closed section at σ = 0.003, RSS ratio 1.229 against the
        # bound 1.212, where one ellipse passes)
        loops = _loop_fits(sub, sigma, kinds, seed)
        if loops and (loops[0].bic < first.bic or (
                rival is not None and not against_rival(first).passed
                and against_rival(loops[0]).passed)):
            loop_note = (f"; the first chain is one closed {loops[0].spec.kinds[0]} (BIC "
                         f"{loops[0].bic:.1f}, the cornered chain's {first.bic:.1f})")
            first = loops[0]
    if rival is not None:
        first_test = against_rival(first)
        _check_rival(first_test, 0)
        # the scatter varies along the section about the first chain *and* about the
        # rival: the data's noise, not a stretch one curve misfits (measured: the first
        # chain of a four-centred arch, 3 % outliers, seed 80281, misfit one: R 2.77
        # against 1.88; the rival's 1.29, the final chain's 1.13)
        d, r = on_probe(first), np.asarray(rival, dtype=np.float64)[probe]
        ratio, bound, blocks = block_variance_ratio(d[d <= _TRIM * sigma] ** 2)
        about_rival = block_variance_ratio(r[r <= _TRIM * sigma] ** 2)
        if ratio > bound and about_rival[0] > about_rival[1]:
            raise NoiseVaries(ratio, bound, blocks)
    keep = _in_turn(chain_distances(first.pieces, x) <= _TRIM * sigma, first.pieces, x,
                    sigma, closed)
    pts = x[keep]
    full = None
    if len(pts) > search_points:
        full, pts = pts, pts[_spread(len(pts), search_points)]
    search = _Search(pts, sigma, kinds, seed, full, closed)
    search.log.append(f"{len(segs)} pieces from the segmentation "
                      f"({', '.join(s.kind for s in segs)}); σ̂ = {sigma:.4g}, "
                      f"{int((~robust.inliers).sum())} points beyond {_TRIM:g}σ̂ of the "
                      f"robust pieces left out first ({robust.rounds} segmentations, the "
                      f"first of all the points: {robust.first} pieces), "
                      f"{int((~keep).sum())} beyond {_TRIM:g}σ̂ of the first chain"
                      + loop_note)
    cur = _refit(pts, first.spec.kinds, first.spec.joints, first.pieces, sigma,
                 closed=closed)
    if rival is not None and not search.plausible(cur):
        # every move of the search keeps the chain plausible, and a chain that covers
        # the band twice fits it better than any plausible mend: from here the search
        # would return this chain, which no comparison should use
        cur, _ = search.drops(cur, force=True)
        if not search.plausible(cur):
            raise FoldsBack([p.length for p in cur.pieces])
    steps = (search.smooth_joints, search.merges, search.drops, search.bends_and_splits,
             search.reshapes)
    if closed:
        steps = (*steps, search.loops)  # when nothing else moves
    for _ in range(max_rounds):
        if not search.plausible(cur):
            cur, moved = search.drops(cur, force=True)
            if moved:
                continue
        for step in steps:
            cur, moved = step(cur)
            if moved:
                break
        if not moved:
            break
        if rival is not None:
            _check_rival(against_rival(cur), len(search.log) - 1)
    start = cur if full is None else search.on_all(cur)
    keep = _in_turn(chain_distances(start.pieces, x) <= _TRIM * sigma, start.pieces, x,
                    sigma, closed)
    final = fit_chain(x[keep], start.spec, start.beta, sigma,
                      max_nfev=_FINAL_NFEV,
                      ftol=_search_ftol(int(keep.sum()), _FINAL_PRECISION))
    if not search.plausible(final, x[keep]) and search.plausible(start):
        # the refit to every point within 4σ̂ may fold back where the search's chain,
        # accepted only plausible, did not (measured: a 2D cornice at σ = 0.03, 400
        # points, whose small arc swept on to 365° round a sparse stretch, d% −39)
        search.log.append("the refit to all the points within "
                          f"{_TRIM:g}σ̂ folded back: the search's chain is kept")
        final = start
    if search.folds_back(final, x[keep]):
        # the search moves only to plausible chains: from a first chain that folds and
        # that no forced drop mends, it makes none (measured on 246 fresh sections with
        # form 'primitives': 5 such, drawn with d% −4589 … 47, arcs sweeping 52,423°)
        raise FoldsBack([p.length for p in final.pieces], searched=True)
    errs = piece_stderr(final)
    pieces = [_with_stderr(p, e) for p, e in zip(final.pieces, errs)]
    out = PrimitiveFit(pieces, final.spec.corners, final, keep, sigma, search.log)
    object.__setattr__(out, "_trials", search.trials)
    object.__setattr__(out, "_first_test", first_test)
    return out


def _in_turn(keep: np.ndarray, pieces: Sequence[Piece], x: np.ndarray, sigma: float,
             closed: bool, k: int = MIN_POINTS) -> np.ndarray:
    """``keep`` ((n,) bool, the points of ``x`` within 4σ̂ of an open chain of
    ``pieces``) without the points that would pin the chain's ends out of turn.

    The fit pins an open chain's start to its first point and its end to its last
    (:func:`~curveflow.nodes.primitives.chain.fit_chain`). While the first point kept
    lies farther along the chain than the median of the ``k`` kept after it by more
    than 4σ̂ (length along the chain to each point's foot on its nearest piece: the
    foot's fraction of that piece's length, of its eccentric anomaly on an elliptical
    arc), it is stored out of turn and left out; likewise the last one, behind the ``k``
    before it. Measured: a stray stored first, within the band but 0.4 along the arch,
    pinned the start where its normal met the first arc on the far side, which swept
    60° past the data (open/2D σ 0.02, 1,500 points, 5 % outliers, seed 86880, d%
    −165); a stray stored last, 0.2 behind the end, pulled a 3D arch section's end
    back and the chain's last arc out 0.9 over no points (open/3D σ 0.03, 400 points,
    8 %, seed 87550, d% −299). Points stored in turn — an end the robust segmentation
    trimmed — stay."""
    idx = np.flatnonzero(keep)
    if closed or len(idx) < 2 * k + 2:
        return keep
    ends = np.concatenate([idx[: 3 * k], idx[-3 * k:]])
    feet = np.stack([p.foot(x[ends]) for p in pieces])  # (pieces, 2, m)
    near = np.argmin(feet[:, 1], axis=0)
    sizes = np.array([p.length for p in pieces])
    start = np.concatenate([[0.0], np.cumsum(sizes)[:-1]])
    along = start[near] + feet[near, 0, np.arange(len(ends))] * sizes[near]
    head, tail = list(along[: 3 * k]), list(along[3 * k:])
    out = keep.copy()
    for seq, order, sign in ((head, idx[: 3 * k], 1.0), (tail[::-1], idx[-3 * k:][::-1], -1.0)):
        j = 0
        while j < 2 * k and sign * (seq[j] - float(np.median(seq[j + 1: j + 1 + k]))) \
                > _TRIM * sigma:
            out[order[j]] = False
            j += 1
    return out


def _stray_ends(fit: ChainFit, pts: np.ndarray, sigma: float) -> list[int]:
    """The end pieces (0, the last) of an open chain fitted to the ordered points
    ``pts`` (m, 2) whose free end lies farther than 4σ̂ from the first (last) point.

    The fit pins an open chain's ends to its first and last points along the end
    tangent only — (x₀ − start)·t₀ = 0, the point's offset across the curve is its
    noise — so the start may sit anywhere on the normal through the first point: near
    it (|x₀ − start| ≤ 4σ̂, as for any point kept), or on the far side of an end arc
    that has swung round (open/2D σ 0.03, 400 points, 8 % outliers, seed 87220: the
    first arc curled 212° under the arch, its start 27σ̂ from the first point, d% −201).
    Measured on 251 open chains of fresh sections (seeds 87500–87502, 87510–87512):
    99 % within 2.9σ̂, the worst 16.8σ̂ (that curl)."""
    ends = ((0, fit.pieces[0].start, pts[0]), (len(fit.pieces) - 1, fit.pieces[-1].end,
                                                pts[-1]))
    return [k for k, end, x in ends if float(np.hypot(*(end - x))) > _TRIM * sigma]


def _chain_polyline(pieces: Sequence[Piece], m: int = 240) -> np.ndarray:
    """The chain drawn as one polyline of about ``m`` vertices, spread by length (at
    least 4 per piece), each piece's end shared with the next's start."""
    total = sum(p.length for p in pieces) or 1.0
    parts = [p.point(np.linspace(0.0, 1.0, max(4, int(np.ceil(m * p.length / total)))))
             for p in pieces]
    return np.vstack([parts[0], *(q[1:] for q in parts[1:])])


def _check_rival(test: ResidualTest, moves: int) -> None:
    """Raise RivalFitsBetter when a chain of the search fails the form test's residual
    half against the rival (``moves``: the simplifications accepted before it)."""
    if not test.passed:
        raise RivalFitsBetter(test.rss_primitives / max(test.rss_spline, 1e-300),
                              test.bound, test.m, moves)


def _spread(n: int, m: int) -> np.ndarray:
    """Indices of m points evenly spread over a sequence of n (first and last kept)."""
    return np.unique(np.linspace(0, n - 1, m).round().astype(np.int64))


def _with_stderr(piece: Piece, se: dict) -> Piece:
    return replace(piece, stderr=se)
