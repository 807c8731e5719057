"""What every mode shares: the weights kᵢ, the density-based automatic radius and
the size above which clouds are thinned.
"""

from __future__ import annotations

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.geometry import resolution
from curveflow.nodes.methods.crawling import group_scale

__all__ = ["BIG", "Weights", "auto_radius", "is_gaussian", "point_weights"]

Weights = str | np.ndarray
BIG = 200_000  # clouds above this many points are thinned harder (speed)


def point_weights(weights: Weights, n: int) -> np.ndarray | None:
    """The per-point weights as an (n,) float64 array, or None for the named kinds
    (``"uniform"``, ``"distance"``: computed per neighbourhood)."""
    if isinstance(weights, str):
        if weights not in ("uniform", "distance"):
            raise InputError(f"weights must be 'uniform', 'distance' or a per-point array "
                             f"(got {weights!r})")
        return None
    w = np.asarray(weights, dtype=np.float64).reshape(-1)
    if len(w) != n or not np.isfinite(w).all() or (w < 0).any() or not (w > 0).any():
        got = f"{len(w)} values" if len(w) != n else \
            "NaN or infinite values" if not np.isfinite(w).all() else \
            f"a minimum of {w.min():g}" if (w < 0).any() else "all zeros"
        raise InputError(f"per-point weights must be {n} finite values ≥ 0, not all zero "
                         f"(got {got})")
    return w


def is_gaussian(weights: Weights) -> bool:
    """``weights="distance"``: a Gaussian of the distance (or offset)."""
    return isinstance(weights, str) and weights == "distance"


def auto_radius(x: np.ndarray, radius: float, preset: str, rng: np.random.Generator) -> float:
    """``radius`` if > 0, else the automatic one: ``"paper"`` 5 × resolution (density),
    ``"auto"`` 0.7 × the curve-scale radius ρ (width: ρ ≈ 5σ, so ≈ 3.5σ)."""
    if radius > 0:
        return float(radius)
    if preset == "paper":
        return 5.0 * resolution(x, sample=20_000, seed=int(rng.integers(2**31)))
    return 0.7 * group_scale(x, 2.5, rng)
