"""Curve fitting: smoothing B-splines through ordered points (paper §3.1)."""

from . import nodes  # noqa: F401
