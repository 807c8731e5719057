"""From what a section arrives as to what the arch analysis reads.

- **Points** (ordered or not, 2D, outliers allowed): outliers dropped as
  :func:`~curveflow.nodes.analyze.cloud.analyze_cloud` finds them (isolated points and
  points beyond max(6σ̂ₗ, R) of the skeleton), unordered points ordered along the curve
  by their foot on the skeleton's main path (its analysis found it anyway; measured:
  more reliable on jambed arches than :func:`~curveflow.nodes.preprocess.order.
  order_points`, the fallback without a skeleton, which on one pointed section
  zig-zagged between the jambs and made σ̂ 16× too large), σ̂ measured
  (:func:`~curveflow.nodes.fit.bspline.noise.estimate_noise`): a :class:`Section`,
  which the constrained arch models are fitted to (:mod:`~curveflow.nodes.arch.report`).
- **Free-form curves** (B-splines): ``samples`` points along each, a :class:`Section`
  with σ̂ from the curve's meta (``sigma``) or else the drawing tolerance 1e-4 × the
  curve's length (the samples carry no noise: the models must reproduce the drawing).
- **Curves with pieces** (``Curve.pieces``, e.g. from fit.primitives): a :class:`Chain`
  of the pieces as they are, with their standard errors, read by the rules of
  :func:`~curveflow.nodes.arch.classify.analyze_arch` (an exact chain needs no fit);
  σ̂ from the curve's meta when it has one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.analyze.cloud import analyze_cloud
from curveflow.nodes.fit.bspline.noise import estimate_noise
from curveflow.nodes.geometry.projection import project_to_polyline
from curveflow.nodes.preprocess.order import order_points
from curveflow.nodes.primitives.pieces import Line, Piece, piece_from_json
from curveflow.nodes.types import Curve, Points

__all__ = ["Chain", "Section", "section_of"]

_DRAWING_TOLERANCE = 1e-4  # σ of a noise-free curve's samples, × its length


@dataclass(frozen=True)
class Chain:
    """pieces of an exact chain (in order, with stderr) and σ̂."""

    pieces: list[Piece]
    sigma: float

    @property
    def size(self) -> float:
        """Curved length: the arch of a section is its most curved value."""
        return float(sum(p.length for p in self.pieces if not isinstance(p, Line)))


@dataclass(frozen=True)
class Section:
    """(n, 2) points ordered along the section (outliers dropped) and their σ̂."""

    xy: np.ndarray
    sigma: float

    @property
    def size(self) -> float:
        """Length of the ordered points' polyline, less the noise's zig-zag
        (≈ n σ̂): comparable with a chain's curved length."""
        steps = np.linalg.norm(np.diff(self.xy, axis=0), axis=1).sum()
        return float(max(steps - len(self.xy) * self.sigma, 0.0))


def section_of_points(xy: np.ndarray, ordered: bool, seed: int = 0) -> Section:
    """A noisy 2D section cleaned, ordered and its noise measured (module docstring)."""
    xy = np.asarray(xy, dtype=np.float64)
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise InputError(f"analyze.arch: points must be 2D plane coordinates, shape "
                         f"(n, 2) (got {xy.shape}); cut a 3D scan with preprocess.section")
    a = analyze_cloud(xy, stored_ordered=ordered, seed=seed)
    x = xy[a.inliers]
    if not ordered:
        sk = a.skeleton
        if sk is not None and sk.paths and not sk.closed:
            x = x[np.argsort(project_to_polyline(x, sk.paths[0])[0], kind="stable")]
        else:
            x = x[order_points(x, closed=False)[0]]
    return Section(x, float(estimate_noise(x, drop_spikes=True)))


def section_of_curve(curve: Curve, samples: int = 2000) -> Chain | Section:
    """An exact chain of a curve's own pieces, or its samples (module docstring)."""
    if curve.dim != 2:
        raise InputError("analyze.arch: curves must be 2D (plane coordinates of a "
                         f"section; got a {curve.dim}D curve)")
    sigma = curve.meta.get("sigma")
    if curve.pieces:
        pieces = [piece_from_json(p) for p in curve.pieces]
        length = sum(p.length for p in pieces)
        return Chain(pieces, float(sigma or _DRAWING_TOLERANCE * length))
    return Section(curve.sample(samples),
                   float(sigma or _DRAWING_TOLERANCE * curve.length()))


def section_of(values: Sequence[Curve | Points], seed: int = 0) -> list[Chain | Section]:
    """What each input value (points or curve) is read as."""
    return [section_of_points(v.xyz, v.ordered, seed) if isinstance(v, Points)
            else section_of_curve(v) for v in values]
