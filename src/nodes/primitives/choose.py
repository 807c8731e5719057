"""Primitives or free form: does a chain of lines, arcs and ellipses explain a section
as well as the best smoothing spline, within the noise?

The rule (``auto.fit``, goal ``accurate``): on the same points — the section's ordered
points, less those farther than 4σ̂ from both curves (outliers to both models; a
stretch one model misses stays in and counts against it) —

    RSS_prim ≤ RSS_spline · (1 + 3 √(2/m))

with RSS the sum of squared orthogonal distances and m the points compared. Why: when
the truth is made of primitives, both models leave only the noise (RSS ≈ m σ² each, the
spline's slightly less for its extra effective parameters, the primitives' no more
than a few σ² above it); when it is not, a chain of primitives leaves a systematic
residual the spline does not, and its RSS exceeds the spline's. 3√(2/m) is three
standard deviations of a χ²_m / m ratio: a primitive chain is turned down only when its
excess over the spline is beyond what the noise could make. The primitive chain's own
number and kind of pieces was already chosen by BIC against σ̂
(:func:`~curveflow.nodes.primitives.select.fit_primitives`), so it is as parsimonious
as the noise allows; the comparison needs no effective-parameter count of the
penalised spline. The spline wins ties of the test on degenerate input (m < 20).

The RSS sees only where the points are, not where a curve goes without them: a chain
whose pieces run out past the data and back (two lines meeting far off) fits every
point and draws a spike. So each form's *stray length* is measured too — the length of
curve farther than T = 4σ̂ + 2·res from every point (res: the mean nearest-neighbour
spacing) — and the primitives are used only when

    stray_prim ≤ stray_spline + A,  A = 2T where the spline strays too, T/2 where not

Where the data have a gap both forms cross it, and their stray lengths there differ
by little more than the stretch at each end of the gap within which "farther than T"
flips (≤ T per end): the 2T allowance. Where the spline crosses no gap (its stray
length 0) neither must the primitives: T/2 is left for a chain grazing the edge of the
band. Measured: on 80 arch sections (seeds 9000–9039, 33000–33039) the primitives
strayed at most 0.03 T; on fresh free-form cornices (seeds 78903–78904, 400 points)
chains with a spike of two lines meeting off the band strayed 0.54 T and 1.52 T where
the spline strayed 0, d% −72 and −82 (the spline chain 61 and 62).

Nor does the RSS see a chain that runs over the same stretch twice — a small closed
loop, or a piece doubling back along the band — when each pass stays within the noise
(free-form sections of 1,500 points with 5 % outliers drew both). A chain that
follows the section once is as long as the curve its points sample — the length of
the polyline through block means of the compared points in their order
(:func:`~curveflow.nodes.primitives.segment.sequence_length`, within a few %) — so the
primitives are used only when

    length_prim ≤ length_points + 2T

(the spline's own length is no reference: a chain that lost a stretch is shorter).

The stray length is read both ways: a spline that draws more than 2T of curve beyond
the primitives' stray length (an end carried out to a few stray points the cleaning
kept, and looping back) has no data under that stretch, and its residual is no
reference either — it passes near those points, so the residual half counts them
against the primitives. Then the residual half is taken without the points only the
spline comes within 4σ̂ of, provided they are scattered, not a stretch: no run of
MIN_POINTS (8, the fewest points fit.primitives gives a piece) consecutive ones in the
order — a stretch the primitives miss still counts against them. Measured: the 2D
cornice at σ = 0.01, 1,500 points, 5 % outliers — the spline chain ran out to the
outliers `preprocess.order` put at both ends of the sequence and strayed 1.14 (d% −56),
winning the residual half 1.25 × to the bound 1.11 on 11 such points (the longest run
5); without them the primitives pass (d% 77).

Last, the chain's number and kind of pieces were chosen by BIC against *one* σ̂: that
prices a piece right only where the noise is the same all along the section. Where the
scatter widens along it (a worn cornice far from the scanner, at grazing incidence),
the residuals of the wide stretch read as significant against the section's σ̂ and
buy pieces that follow the noise there (an ellipse looping round a sparse stretch, a
corner where the truth is smooth), while the RSS — lower for every piece bought —
cannot see it. So the primitives are used only where their residuals are
homoscedastic: the squared distances z = d² of the points within 4σ̂ of the chain (the
points its BIC priced), in sequence order, cut into B = ⌊m/w⌋ blocks of w = round(√m)
(:func:`block_variance_ratio`, the variance-ratio test
:func:`~curveflow.nodes.primitives.select.plane_departure` uses)

    R = w · var_b(z̄_b) / var(z) ≤ 1 + 3 √(2/(B − 1))

Independent residuals of any one variance give R ≈ χ²_{B−1}/(B − 1) (mean 1, standard
deviation √(2/(B − 1))); a noise width that changes along the section makes the block
means differ systematically. The free-form spline is then used: its λ is chosen by
the heteroscedastic C_p (``fit.bspline``), which charges each point its own noise.
Measured (main 0226437, 600-point arch sections, σ 0.5/1 %, 0/3 % outliers): on the
120 of seeds 9000–9039, 33000–33039 and 80250–80289 R = 0.54–1.63 against bounds
1.87–1.88 (no decision changed); on the 24 worn cornices of seeds 80200–80239 (400 and
800 points, σ 0.003–0.03) that reached the comparison, the chains' R = 1.97–6.41
against 1.82–2.00 (23 beyond), and with fit.primitives' matching early give-up
(:func:`~curveflow.nodes.primitives.select.fit_primitives`) auto.fit there chose the
spline on all 40: d% / coverage% 47.1 / 53.4 on average where the primitives it chose
on 20 gave 42.1 / 28.3. Neither a C_p comparison with a P-spline fitted to the same
points (RSS + 2σ̂²·p against RSS + 2σ̂²·tr S: the primitives' excess −71 to +54 007 σ̂²
where the spline chain is closer to the truth, −2 to 85 where the primitives are, −65
to 59 on the arches) nor the RSS alone separates them:
both weigh the points, and the wide stretch, where the chain over-fits, holds few.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import cKDTree

from curveflow.nodes.geometry import length, polyline_distance
from curveflow.nodes.geometry.neighbourhood import query_workers, resolution
from curveflow.nodes.primitives.segment import sequence_length
from curveflow.nodes.types import Curve

__all__ = ["FormChoice", "ResidualTest", "block_variance_ratio", "compare_forms", "curve_lines",
           "residual_test"]

TRIM_SIGMAS = 4.0
Z = 3.0


@dataclass(frozen=True)
class FormChoice:
    """The decision and the numbers behind it (lengths in cloud units)."""

    primitives: bool
    rss_primitives: float
    rss_spline: float
    bound: float
    m: int
    rms_primitives: float
    rms_spline: float
    sigma: float
    stray_primitives: float = 0.0
    stray_spline: float = 0.0
    stray_threshold: float = 0.0
    length_primitives: float = 0.0
    length_points: float = 0.0
    spline_only: int = 0
    spline_only_run: int = 0
    discounted: bool = False
    noise_ratio: float = 0.0
    noise_bound: float = np.inf
    noise_blocks: int = 0

    @property
    def noise_varies(self) -> bool:
        """The primitives' residuals are heteroscedastic (:func:`block_variance_ratio`)."""
        return self.noise_ratio > self.noise_bound

    @property
    def stray_allowance(self) -> float:
        """How much more the primitives may stray than the spline: 2T where the spline
        crosses a gap too (its stray length > 0), T/2 where it does not."""
        return (2.0 if self.stray_spline > 0 else 0.5) * self.stray_threshold

    @property
    def spline_strays(self) -> bool:
        """The spline draws more than 2T of curve beyond the primitives' stray length."""
        return self.stray_spline > self.stray_primitives + 2.0 * self.stray_threshold

    def reason(self) -> str:
        ratio = self.rss_primitives / max(self.rss_spline, 1e-300)
        nums = (f"on {self.m} points: RMS {self.rms_primitives:.3g} (primitives) vs "
                f"{self.rms_spline:.3g} (spline), σ̂ {self.sigma:.3g}; RSS ratio "
                f"{ratio:.3f}, bound 1 + 3√(2/m) = {self.bound:.3f}")
        fits = self.rss_primitives <= self.rss_spline * self.bound and self.m >= 20
        if self.noise_varies and not self.primitives:
            return ("the scatter about the primitives varies along the section: block "
                    f"means of their squared residuals vary {self.noise_ratio:.2f} × as "
                    "much as one noise level would make them (the bound for "
                    f"{self.noise_blocks} blocks: {self.noise_bound:.2f}), so the pieces "
                    "were chosen against a σ̂ too small where the scatter is wide, and "
                    "follow the noise there (" + nums + "): the free-form spline, "
                    "smoothed against the noise measured along the section, is used")
        if fits and not self.primitives and \
                self.stray_primitives <= self.stray_spline + self.stray_allowance:
            return (f"the primitives fit the points but are {self.length_primitives:.4g} "
                    f"long where the points sample a curve {self.length_points:.4g} long "
                    f"(allowed: 2 × {self.stray_threshold:.3g} more): the chain loops or "
                    "runs back over itself (" + nums + "): the free-form spline is used")
        if fits and not self.primitives:
            return ("the primitives fit the points but draw "
                    f"{self.stray_primitives:.3g} of curve farther than "
                    f"{self.stray_threshold:.3g} from every point (the spline "
                    f"{self.stray_spline:.3g}; allowed: {self.stray_allowance:.3g} more), "
                    "a piece running out where there are no data (" + nums + "): the "
                    "free-form spline is used")
        if self.discounted:
            return (f"the spline draws {self.stray_spline:.3g} of curve farther than "
                    f"{self.stray_threshold:.3g} from every point (the primitives "
                    f"{self.stray_primitives:.3g}; allowed: 2 × that distance more), "
                    "running out where there are no data; without the "
                    f"{self.spline_only} scattered points only it comes near (longest "
                    f"run {self.spline_only_run}) the primitives fit as well as it ("
                    + nums + ", all points): the exact primitives are used")
        if self.primitives:
            return ("lines, arcs and ellipses explain the section within the noise, as "
                    "well as the best spline does (" + nums + "): the exact primitives "
                    "are used")
        return ("a chain of primitives leaves a residual beyond the noise that the "
                "spline does not (" + nums + "): the free-form spline is used")

    def to_json(self) -> dict[str, float | int | bool]:
        return {"primitives": self.primitives, "rss_primitives": self.rss_primitives,
                "rss_spline": self.rss_spline, "bound": self.bound, "m": self.m,
                "rms_primitives": self.rms_primitives, "rms_spline": self.rms_spline,
                "sigma": self.sigma, "stray_primitives": self.stray_primitives,
                "stray_spline": self.stray_spline, "stray_threshold": self.stray_threshold,
                "length_primitives": self.length_primitives,
                "length_points": self.length_points, "spline_strays": self.spline_strays,
                "spline_only": self.spline_only, "spline_only_run": self.spline_only_run,
                "discounted": self.discounted, "noise_ratio": self.noise_ratio,
                "noise_bound": float(self.noise_bound), "noise_blocks": self.noise_blocks,
                "noise_varies": self.noise_varies}


@dataclass(frozen=True)
class ResidualTest:
    """The residual half of the rule: ``keep`` ((n,) bool, the points within 4σ̂ of
    either curve), their count m, both RSS over them and the bound 1 + 3√(2/m)."""

    keep: np.ndarray
    m: int
    rss_primitives: float
    rss_spline: float
    bound: float

    @property
    def passed(self) -> bool:
        return self.m >= 20 and self.rss_primitives <= self.rss_spline * self.bound


def residual_test(d_primitives: np.ndarray, d_spline: np.ndarray, sigma: float
                  ) -> ResidualTest:
    """RSS_prim ≤ RSS_spline · (1 + 3√(2/m)) over the points within 4σ̂ of either curve,
    from the (n,) distances of the same points to each (see the module docstring)."""
    keep = np.minimum(d_primitives, d_spline) <= TRIM_SIGMAS * sigma
    m = int(keep.sum())
    dp, ds = d_primitives[keep], d_spline[keep]
    return ResidualTest(keep, m, float(dp @ dp), float(ds @ ds),
                        float(1.0 + Z * np.sqrt(2.0 / max(m, 1))))


def block_variance_ratio(z: np.ndarray, centred: bool = True) -> tuple[float, float, int]:
    """Do the values z (n,), in sequence order, share one mean along the sequence? The
    variance-ratio test of their block means.

    z is cut into B = ⌊n/w⌋ blocks of w = round(√n) consecutive values (at least 2).
    If they are independent with one mean μ and variance s² (any distribution), each
    block mean z̄_b has variance s²/w, so R = w · Σ_b (z̄_b − z̄)² / (B − 1) / s² ≈
    χ²_{B−1} / (B − 1): mean 1, standard deviation √(2/(B − 1)); a mean that drifts
    along the sequence adds to R what the block means do not average away. Returns
    (R, the bound 1 + 3√(2/(B − 1)), B); R above it is a systematic change. With
    ``centred`` False the mean is taken as 0 (offsets from a fitted plane): R =
    w · mean_b(z̄_b²) / mean(z²), B degrees of freedom. Fewer than 2 blocks: R = 0.
    """
    v = np.asarray(z, dtype=np.float64)
    n = len(v)
    w = max(2, round(n**0.5))
    b = n // w
    dof = b - 1 if centred else b
    if dof < 1:
        return 0.0, np.inf, b
    means = v[: b * w].reshape(b, w).mean(axis=1)
    mu = float(v.mean()) if centred else 0.0
    s2 = float(np.mean((v - mu) ** 2))
    ratio = float(w * np.sum((means - mu) ** 2) / dof / max(s2, 1e-300))
    return ratio, float(1.0 + 3.0 * np.sqrt(2.0 / dof)), b


def curve_lines(curves: Sequence[Curve]) -> list[np.ndarray]:
    """The curves densely sampled as polylines (a closed one repeats its start)."""
    out = []
    for c in curves:
        s = c.sample(max(4000, 20 * len(c.control)))
        out.append(np.vstack([s, s[:1]]) if c.closed else s)
    return out


def stray_length(lines: Sequence[np.ndarray], tree: cKDTree, threshold: float) -> float:
    """Length of the polylines ``lines`` ((m_i, d) each) whose both ends lie farther
    than ``threshold`` from every point of ``tree``."""
    total = 0.0
    for v in lines:
        far = tree.query(v, workers=query_workers(len(v), 1))[0] > threshold
        seg = np.linalg.norm(np.diff(v, axis=0), axis=1)
        total += float(seg[far[1:] & far[:-1]].sum())
    return total


def compare_forms(xyz: np.ndarray, primitives: Sequence[Curve], splines: Sequence[Curve],
                  sigma: float) -> FormChoice:
    """Primitives or spline for the points ``xyz`` ((n, d), the coordinates of the
    curves), σ̂ ``sigma`` > 0 (see the module docstring for the rule)."""
    pts = np.asarray(xyz, dtype=np.float64)
    if not primitives or not splines:
        raise ValueError("compare_forms needs curves of both forms")
    lp, ls = curve_lines(primitives), curve_lines(splines)
    dp, ds = polyline_distance(pts, lp), polyline_distance(pts, ls)
    test = residual_test(dp, ds, sigma)
    keep, m, rp, rs, bound = test.keep, test.m, test.rss_primitives, test.rss_spline, test.bound
    tree = cKDTree(pts)
    t = TRIM_SIGMAS * sigma + 2.0 * resolution(pts, sample=2000, tree=tree)
    sp, ss = stray_length(lp, tree, t), stray_length(ls, tree, t)
    lenp = sum(map(length, lp))
    lenx = sequence_length(pts[keep], sigma) if m >= 20 else lenp
    near = dp <= TRIM_SIGMAS * sigma  # the chain's own inliers: its BIC's points
    ratio, rbound, blocks = block_variance_ratio(dp[near] ** 2)
    choice = FormChoice(False, rp, rs, float(bound), m, float(np.sqrt(rp / max(m, 1))),
                        float(np.sqrt(rs / max(m, 1))), float(sigma), sp, ss, float(t),
                        float(lenp), float(lenx), noise_ratio=ratio, noise_bound=rbound,
                        noise_blocks=blocks)
    discounted = False
    if not test.passed and choice.spline_strays:
        from curveflow.nodes.primitives.select import MIN_POINTS  # select imports choose

        only = test.keep & (dp > TRIM_SIGMAS * sigma)
        run = longest_run(only)
        choice = replace(choice, spline_only=int(only.sum()), spline_only_run=run)
        discounted = run < MIN_POINTS and residual_test(dp[~only], ds[~only], sigma).passed
    ok = ((test.passed or discounted) and sp <= ss + choice.stray_allowance
          and lenp <= lenx + 2.0 * t and not choice.noise_varies)
    return replace(choice, primitives=bool(ok), discounted=bool(ok and discounted))


def longest_run(flags: np.ndarray) -> int:
    """The length of the longest run of consecutive True in ``flags`` (n,) bool."""
    f = np.concatenate([[0], np.asarray(flags, dtype=np.int8), [0]])
    edges = np.flatnonzero(np.diff(f))
    return int((edges[1::2] - edges[::2]).max()) if len(edges) else 0
