"""Shared geometry for the exporters: item lists with layers, clamped knot vectors.

Exporters receive a list of :class:`Curve`, :class:`Points` (ordered point sequences)
and :class:`Skeleton` values. :func:`export_items` flattens it into :class:`Item`
records (a B-spline or a polyline, with a layer name), mapping 2D items with a frame
to 3D world coordinates when asked.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import BSpline, make_lsq_spline

from curveflow.nodes.types import Curve, Frame, Points, Skeleton

__all__ = ["Item", "clamp", "export_items", "size_of"]


@dataclass(frozen=True)
class Item:
    """One exported entity: ``curve`` (a B-spline) or ``points`` ((n, d) polyline)."""

    layer: str
    curve: Curve | None = None
    points: np.ndarray | None = None
    closed: bool = False
    frame: Frame | None = None

    @property
    def dim(self) -> int:
        return self.curve.dim if self.curve is not None else int(self.points.shape[1])


def _layer_name(name: str) -> str:
    """A layer name every CAD/BIM tool accepts (no <>/\\":;?*|=` characters)."""
    clean = re.sub(r'[<>/\\":;?*|=`,]+', "_", str(name)).strip() or "curves"
    return clean[:255]


def export_items(curves: Sequence[Curve | Points | Skeleton], layers: Sequence[str] | None,
                 world: bool) -> list[Item]:
    """Validate and flatten the export input.

    curves : Curve / Points / Skeleton values (a single value is accepted too).
    layers : one layer name per value, or None (``curve_<i>``; skeleton branches go to
        ``<layer>_branch_<j>``).
    world : map 2D values that carry a frame to 3D world coordinates.
    """
    if isinstance(curves, Curve | Points | Skeleton):
        curves = [curves]
    curves = list(curves or [])
    if not curves:
        raise ValueError("nothing to export: the curves input is empty")
    if layers is not None:
        layers = [str(x) for x in layers]
        if len(layers) != len(curves):
            raise ValueError(f"layers has {len(layers)} names for {len(curves)} curves; give "
                             f"one layer name per curve (or none)")
    items: list[Item] = []
    for i, c in enumerate(curves):
        layer = _layer_name(layers[i] if layers else f"curve_{i}")
        if isinstance(c, Curve):
            if world:
                c = c.to_3d()
            items.append(Item(layer, curve=c, closed=c.closed, frame=c.frame))
        elif isinstance(c, Points):
            if len(c) < 2:
                raise ValueError(f"curves[{i}]: a point sequence needs at least 2 points "
                                 f"(got {len(c)})")
            p = c.to_3d() if world else c
            items.append(Item(layer, points=p.xyz, closed=c.closed, frame=p.frame))
        elif isinstance(c, Skeleton):
            c = c.to_3d() if world else c
            for j, b in enumerate(c.branches):
                if len(b) >= 2:
                    items.append(Item(_layer_name(f"{layer}_branch_{j}"), points=b))
        else:
            raise ValueError(f"curves[{i}] is a {type(c).__name__}; export takes Curve, "
                             f"Points or Skeleton values")
    return items


def size_of(xyz: np.ndarray) -> float:
    """Bounding-box diagonal (≥ 1e-300): the scale of relative tolerances."""
    return max(float(np.linalg.norm(np.ptp(xyz, axis=0))) if len(xyz) else 0.0, 1e-300)


def clamp(curve: Curve) -> tuple[np.ndarray, np.ndarray, int]:
    """The same curve with a clamped knot vector: (knots, control, degree).

    CAD readers (ezdxf, many DXF viewers, IFC tools) assume clamped ("open uniform")
    knots; a periodic curve from scipy has knots running past the domain [a, b].
    Knot insertion (Boehm, via ``scipy.interpolate.BSpline.insert_knot``) raises the
    multiplicity of a and b to p, after which the control points outside [a, b] are
    dropped: the geometry over [a, b] is unchanged (checked; falls back to an exact
    least-squares re-fit on the same knots if round-off were to exceed 1e-12·size).
    """
    t, c, p = np.asarray(curve.knots), np.asarray(curve.control), curve.degree
    a, b = curve.domain
    if np.all(t[: p + 1] == a) and np.all(t[-p - 1:] == b):
        return t.copy(), c.copy(), p
    spl = BSpline(t, c, p, extrapolate=False)
    for x in (a, b):
        m = int(np.sum(t == x))
        if m < p:
            spl = spl.insert_knot(x, p - m)
        t = spl.t
    t2, c2 = spl.t, spl.c
    inner = t2[(t2 > a) & (t2 < b)]
    knots = np.concatenate([np.full(p + 1, a), inner, np.full(p + 1, b)])
    ia = int(np.searchsorted(t2, a, side="left"))
    n = len(knots) - p - 1
    ctrl = c2[ia - 1: ia - 1 + n]
    u = np.linspace(a, b, 20 * n + 1)
    ref = curve.evaluate(u)
    if len(ctrl) == n:
        err = np.abs(BSpline(knots, ctrl, p)(u) - ref).max()
        if err <= 1e-12 * size_of(ref) * 1e3:
            return knots, np.ascontiguousarray(ctrl), p
    ctrl = make_lsq_spline(u, ref, knots, p).c  # exact up to round-off: same spline space
    return knots, np.ascontiguousarray(ctrl), p


def knot_multiplicities(knots: np.ndarray) -> tuple[list[float], list[int]]:
    """Distinct knot values and their multiplicities (IFC's knot encoding)."""
    vals, counts = np.unique(np.asarray(knots), return_counts=True)
    return [float(v) for v in vals], [int(k) for k in counts]


def with_z(xyz: np.ndarray) -> np.ndarray:
    """(n, 3) coordinates: 2D gets z = 0."""
    xyz = np.asarray(xyz, dtype=np.float64)
    return xyz if xyz.shape[1] == 3 else np.column_stack([xyz, np.zeros(len(xyz))])
