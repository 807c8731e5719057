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
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from curveflow.nodes.geometry import polyline_distance
from curveflow.nodes.types import Curve

__all__ = ["FormChoice", "compare_forms"]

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

    def reason(self) -> str:
        ratio = self.rss_primitives / max(self.rss_spline, 1e-300)
        nums = (f"on {self.m} points: RMS {self.rms_primitives:.3g} (primitives) vs "
                f"{self.rms_spline:.3g} (spline), σ̂ {self.sigma:.3g}; RSS ratio "
                f"{ratio:.3f}, bound 1 + 3√(2/m) = {self.bound:.3f}")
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
                "sigma": self.sigma}


def _distance(pts: np.ndarray, curves: Sequence[Curve]) -> np.ndarray:
    lines = []
    for c in curves:
        s = c.sample(max(4000, 20 * len(c.control)))
        lines.append(np.vstack([s, s[:1]]) if c.closed else s)
    return polyline_distance(pts, lines)


def compare_forms(xyz: np.ndarray, primitives: Sequence[Curve], splines: Sequence[Curve],
                  sigma: float) -> FormChoice:
    """Primitives or spline for the points ``xyz`` ((n, d), the coordinates of the
    curves), σ̂ ``sigma`` > 0 (see the module docstring for the rule)."""
    pts = np.asarray(xyz, dtype=np.float64)
    if not primitives or not splines:
        raise ValueError("compare_forms needs curves of both forms")
    dp, ds = _distance(pts, primitives), _distance(pts, splines)
    keep = np.minimum(dp, ds) <= TRIM_SIGMAS * sigma  # outliers to both models
    m = int(keep.sum())
    rp, rs = float(dp[keep] @ dp[keep]), float(ds[keep] @ ds[keep])
    bound = 1.0 + Z * np.sqrt(2.0 / max(m, 1))
    ok = m >= 20 and rp <= rs * bound
    return FormChoice(bool(ok), rp, rs, float(bound), m, float(np.sqrt(rp / max(m, 1))),
                      float(np.sqrt(rs / max(m, 1))), float(sigma))
