"""Curve attributes and extrapolation (paper Table 3 d, e): tangents, curvature,
torsion and arc length from a curve's exact derivatives (:mod:`.differential`), and
prolonging an open curve past its ends (:mod:`.extend`)."""

from . import nodes  # noqa: F401
