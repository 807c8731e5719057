"""A curvature comb (porcupine plot) of a curve, as plot.overlay draws it.

At ``count`` points at equal arc-length steps a tooth runs from C(u) along −N (away from
the centre of curvature, on the convex side, as CAD curvature graphs draw it) with
length κ · scale; the tips are joined by the comb's envelope. κ and N come from the
curve's exact derivatives (:func:`~curveflow.nodes.curve.differential.curve_attributes`).
A straight stretch has no tooth.

Scale (:func:`comb_scale`): the longest tooth is :data:`TOOTH` of the drawing's larger
side — unless a few spikes (a fit's end wiggle, a near-corner) reach more than
:data:`CLIP` × the 95th percentile of κ: then that percentile sets the scale (its tooth
is :data:`TOOTH` of the drawing) and the spikes are clipped at :data:`CLIP` × that
length, so one spike does not flatten the rest of the comb; the legend says how many.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from curveflow.nodes.curve.differential import curve_attributes
from curveflow.nodes.fit.bspline import sample_parameters
from curveflow.nodes.types import Curve

__all__ = ["CLIP", "TEETH", "TOOTH", "Comb", "comb_scale", "curvature_comb"]

#: the longest tooth, as a fraction of the drawing's larger side
TOOTH = 0.12
#: teeth per curve
TEETH = 200
#: a tooth longer than CLIP × the 95th-percentile tooth is a spike, clipped there
CLIP = 1.5
COMB = "#7b3294"  # purple: apart from the red result, the blue inferred dashes, viridis


@dataclass(frozen=True)
class Comb:
    """base, tips : (count, d) float64 tooth ends; curvature : (count,) κ (1 / units);
    clipped : (count,) bool, the tooth was cut at the clip length; closed : the
    envelope closes (a closed curve)."""

    base: np.ndarray
    tips: np.ndarray
    curvature: np.ndarray
    clipped: np.ndarray | None = None
    closed: bool = False


def curvature_comb(curve: Curve, scale: float = 1.0, count: int = TEETH) -> Comb:
    """The comb of ``curve``: teeth C(u) − κ(u) · scale · N(u) at ``count`` parameters
    at equal arc-length steps (units²: ``scale`` turns a curvature into a length).
    NaN attributes (a stationary parameter) give no tooth."""
    at = curve_attributes(curve, sample_parameters(curve, count=count))
    k = np.nan_to_num(at.curvature)
    normal = np.nan_to_num(at.normal)
    return Comb(at.points, at.points - (k * scale)[:, None] * normal, k, closed=curve.closed)


def comb_scale(curvature: np.ndarray, size: float, fraction: float = TOOTH
               ) -> tuple[float, float]:
    """(scale, clip): tooth length = min(κ · scale, clip), so the longest tooth is
    ``fraction`` × ``size`` (see the module docstring for spikes); (0, 0) for a
    straight curve."""
    k = np.asarray(curvature, dtype=np.float64)
    k = k[np.isfinite(k)]
    kmax = float(k.max(initial=0.0))
    if not kmax > 0:
        return 0.0, 0.0
    ref = float(np.percentile(k, 95))
    if kmax <= CLIP * ref or not ref > 0:
        ref = kmax
    scale = fraction * size / ref
    return scale, CLIP * ref * scale
