"""Coordinate checks: the one place where point arrays are validated on entry.

Every method and every port type checks its coordinates here, so a user sees the same
message (naming the input, showing the shape, count or bound) whichever node met the
bad data. All failures raise :class:`curveflow.graph.InputError`: bad coordinates are
the user's input, never a bug.
"""

from __future__ import annotations

import numpy as np

from curveflow.graph.errors import InputError

__all__ = ["as_coords", "check_coords"]


def check_coords(xyz: np.ndarray, what: str = "points", dim: int | None = None) -> None:
    """Raise :class:`InputError` unless ``xyz`` is an ``(n, 2)`` or ``(n, 3)`` array
    (``(n, dim)`` when ``dim`` is given) of finite values (n ≥ 0; the array is not
    converted or copied)."""
    dims = (2, 3) if dim is None else (dim,)
    if xyz.ndim != 2 or xyz.shape[1] not in dims:
        want = " or ".join(f"(n, {d})" for d in dims)
        raise InputError(f"{what} must be an {want} array (got shape {xyz.shape})")
    if xyz.size and not np.isfinite(xyz).all():
        bad = int((~np.isfinite(xyz)).any(axis=1).sum())
        raise InputError(f"{what} contains {bad} point(s) with NaN or infinite coordinates; "
                         "remove them first")


def as_coords(xyz: np.ndarray, what: str = "points", min_points: int = 1, *,
              spread: bool = False, dim: int | None = None) -> np.ndarray:
    """``xyz`` as a float64 ``(n, d)`` array, d ∈ {2, 3}, finite, n ≥ ``min_points``.

    Parameters
    ----------
    xyz : array-like (n, d), coordinates in cloud units.
    what : the name of the input in messages (e.g. ``"trend"``, ``"points to fit"``).
    min_points : least number of rows.
    spread : also require a positive extent (not all points identical): every method
        that looks for a curve needs one.
    dim : require exactly this many coordinates per point (default: 2 or 3).

    Returns
    -------
    (n, d) float64 array (``xyz`` itself when it already is one: never modify it).

    Raises
    ------
    InputError
        Wrong shape, fewer than ``min_points`` rows, NaN/inf, or (``spread``) zero extent.
    """
    arr = np.asarray(xyz, dtype=np.float64)
    check_coords(arr, what, dim)
    if len(arr) < min_points:
        raise InputError(f"{what} needs at least {min_points} points (got {len(arr)})")
    if spread and len(arr) and not (arr != arr[0]).any():  # every row equals the first
        raise InputError(f"{what} has zero extent: all {len(arr)} points coincide "
                         "(a zero-extent cloud has no curve to find)")
    return arr
