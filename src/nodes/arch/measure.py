"""From what a section arrives as — points, or curves with or without primitives — to
the chain of primitives :func:`~curveflow.nodes.arch.classify.analyze_arch` reads.

- **Points** (ordered or not, 2D, outliers allowed): outliers dropped as
  :func:`~curveflow.nodes.analyze.cloud.analyze_cloud` finds them (isolated points and
  points beyond max(6σ̂, 2R) of the skeleton), unordered points ordered along the curve
  (:func:`~curveflow.nodes.preprocess.order.order_points`), σ̂ measured
  (:func:`~curveflow.nodes.fit.bspline.noise.estimate_noise`), then
  :func:`~curveflow.nodes.primitives.select.fit_primitives` with that σ̂.
- **Curves with pieces** (``Curve.pieces``, e.g. from fit.primitives): the pieces as
  they are, with their standard errors; σ̂ from the curve's meta (``sigma``) when it
  has one.
- **Free-form curves** (B-splines): ``samples`` points along each, fitted with
  primitives at the drawing tolerance σ = 1e-4 × the curve's length (the samples carry
  no noise, so the fit only has to reproduce the drawing) unless the curve's meta
  gives its σ̂.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.analyze.cloud import analyze_cloud
from curveflow.nodes.fit.bspline.noise import estimate_noise
from curveflow.nodes.preprocess.order import order_points
from curveflow.nodes.primitives.pieces import Piece, piece_from_json
from curveflow.nodes.primitives.select import fit_primitives
from curveflow.nodes.types import Curve, Points

__all__ = ["Chain", "chain_of_curve", "chain_of_points"]

_DRAWING_TOLERANCE = 1e-4  # σ of a noise-free curve's samples, × its length


@dataclass(frozen=True)
class Chain:
    """pieces (in order, with stderr), σ̂ and the RMS of the points to them (None when
    the pieces came as they are)."""

    pieces: list[Piece]
    sigma: float
    rms: float | None


def chain_of_points(xy: np.ndarray, ordered: bool, seed: int = 0) -> Chain:
    """Primitives fitted to a noisy 2D section (see the module docstring)."""
    xy = np.asarray(xy, dtype=np.float64)
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise InputError(f"analyze.arch: points must be 2D plane coordinates, shape "
                         f"(n, 2) (got {xy.shape}); cut a 3D scan with preprocess.section")
    a = analyze_cloud(xy, stored_ordered=ordered, seed=seed)
    x = xy[a.inliers]
    if not ordered:
        x = x[order_points(x, closed=False)[0]]
    sigma = estimate_noise(x)
    fit = fit_primitives(x, sigma, seed=seed)
    return Chain(fit.pieces, fit.sigma, fit.rms)


def chain_of_curve(curve: Curve, samples: int = 2000, seed: int = 0) -> Chain:
    """The primitives of a curve: its own pieces, or primitives fitted to its samples."""
    if curve.dim != 2:
        raise InputError("analyze.arch: curves must be 2D (plane coordinates of a "
                         f"section; got a {curve.dim}D curve)")
    sigma = curve.meta.get("sigma")
    if curve.pieces:
        pieces = [piece_from_json(p) for p in curve.pieces]
        length = sum(p.length for p in pieces)
        return Chain(pieces, float(sigma or _DRAWING_TOLERANCE * length), None)
    xy = curve.sample(samples)
    s = float(sigma or _DRAWING_TOLERANCE * curve.length())
    fit = fit_primitives(xy, s, seed=seed)
    return Chain(fit.pieces, s, fit.rms)


def chains_of(values: Sequence[Curve | Points], seed: int = 0) -> list[Chain]:
    """One chain per input value (points or curve)."""
    return [chain_of_points(v.xyz, v.ordered, seed) if isinstance(v, Points)
            else chain_of_curve(v, seed=seed) for v in values]
