"""Exact 2D primitives: straight lines, circular arcs and elliptical arcs.

Each piece is a frozen dataclass in plane coordinates (units of the cloud) that knows
its points, unit tangents, length, the clamped orthogonal distance of points to it (the
distance to the nearest point *of the piece*, not of the infinite line, full circle or
full ellipse) and its plain-JSON form. Angles inside the dataclasses are radians; the
JSON form (what a :class:`~curveflow.nodes.types.Curve` carries in ``pieces`` and what
exporters read) uses degrees, as CAD does.

Orientation: a piece runs from ``start`` to ``end``; an arc or elliptical arc with a
positive sweep turns counter-clockwise (to the left).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.types import frozen_array

__all__ = ["Arc", "EllipseArc", "Line", "Piece", "ellipse_foot", "piece_from_json"]

_TAU = 2.0 * np.pi


def _rot(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def _row_norm(v: np.ndarray) -> np.ndarray:
    """(m,) Euclidean norms of the rows of v (m, 2): the arithmetic of
    ``np.linalg.norm(v, axis=1)``, bit for bit, without its dispatch (the chain fit calls
    it some 10⁵ times)."""
    return np.sqrt(np.add.reduce(v * v, axis=1))


def _clamped_foot(piece: Any, pts: np.ndarray, rel: np.ndarray, d_in: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Fractions and distances of the nearest points of an angular piece (an arc or
    elliptical arc of |sweep| radians) given each point's foot angle ``rel`` on the
    full curve, measured from the start in the direction of travel and wrapped into
    [0, 2π), and its distance ``d_in`` to the full curve: inside the range the foot
    itself, outside it the nearer end point."""
    span = abs(piece.sweep)
    inside = rel <= span
    d0 = _row_norm(pts - piece.start)
    d1 = _row_norm(pts - piece.end)
    f = np.where(inside, rel / max(span, 1e-300), np.where(d1 < d0, 1.0, 0.0))
    return f, np.where(inside, d_in, np.minimum(d0, d1))


@dataclass(frozen=True)
class Line:
    """The straight segment from ``start`` to ``end`` ((2,) float64 each)."""

    start: np.ndarray
    end: np.ndarray
    stderr: Mapping[str, Any] = field(default_factory=dict, compare=False)
    kind: str = field(default="line", init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", frozen_array(np.reshape(self.start, 2)))
        object.__setattr__(self, "end", frozen_array(np.reshape(self.end, 2)))

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.end - self.start))

    def point(self, f: np.ndarray) -> np.ndarray:
        """(m, 2) points at fractions f ∈ [0, 1] of the length."""
        f = np.asarray(f, dtype=np.float64).reshape(-1, 1)
        return self.start + f * (self.end - self.start)

    def tangent(self, f: np.ndarray) -> np.ndarray:
        d = (self.end - self.start) / max(self.length, 1e-300)
        return np.tile(d, (np.size(f), 1))

    def curvature(self, f: np.ndarray) -> np.ndarray:
        return np.zeros(np.size(f))

    def foot(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fractions (m,) of the nearest points of the segment and distances (m,)."""
        d = self.end - self.start
        f = np.clip((pts - self.start) @ d / max(float(d @ d), 1e-300), 0.0, 1.0)
        return f, _row_norm(pts - self.point(f))

    def reversed(self) -> Line:
        return Line(self.end, self.start, self.stderr)

    def to_json(self) -> dict[str, Any]:
        return {"kind": "line", "start": self.start.tolist(), "end": self.end.tolist(),
                "length": self.length, "stderr": dict(self.stderr)}


@dataclass(frozen=True)
class Arc:
    """Circular arc: centre (2,), radius r > 0, start angle a₀ and signed sweep s
    (radians, s > 0 counter-clockwise, |s| ≤ 2π): p(f) = c + r(cos(a₀ + f s), sin(a₀ + f s))."""

    centre: np.ndarray
    radius: float
    start_angle: float
    sweep: float
    stderr: Mapping[str, Any] = field(default_factory=dict, compare=False)
    kind: str = field(default="arc", init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre", frozen_array(np.reshape(self.centre, 2)))
        for name in ("radius", "start_angle", "sweep"):
            object.__setattr__(self, name, float(getattr(self, name)))

    # the ends are read many times per chain evaluation: computed once (a frozen
    # instance never changes; cached_property writes to the instance's __dict__)
    @cached_property
    def start(self) -> np.ndarray:
        return self.point(np.array([0.0]))[0]

    @cached_property
    def end(self) -> np.ndarray:
        return self.point(np.array([1.0]))[0]

    @property
    def length(self) -> float:
        return abs(self.sweep) * self.radius

    @property
    def end_angle(self) -> float:
        return self.start_angle + self.sweep

    def point(self, f: np.ndarray) -> np.ndarray:
        a = self.start_angle + np.asarray(f, dtype=np.float64).reshape(-1) * self.sweep
        cs = np.empty((len(a), 2))
        cs[:, 0], cs[:, 1] = np.cos(a), np.sin(a)
        return self.centre + self.radius * cs

    def tangent(self, f: np.ndarray) -> np.ndarray:
        a = self.start_angle + np.asarray(f, dtype=np.float64).reshape(-1) * self.sweep
        return np.sign(self.sweep or 1.0) * np.column_stack([-np.sin(a), np.cos(a)])

    def curvature(self, f: np.ndarray) -> np.ndarray:
        """Signed curvature (> 0 turning left) at fractions f."""
        return np.full(np.size(f), np.sign(self.sweep or 1.0) / self.radius)

    def foot(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q = pts - self.centre
        ang = np.arctan2(q[:, 1], q[:, 0])
        rel = np.mod((ang - self.start_angle) * np.sign(self.sweep or 1.0), _TAU)
        return _clamped_foot(self, pts, rel, np.abs(_row_norm(q) - self.radius))

    def reversed(self) -> Arc:
        return Arc(self.centre, self.radius, self.end_angle, -self.sweep, self.stderr)

    def to_json(self) -> dict[str, Any]:
        return {"kind": "arc", "centre": self.centre.tolist(), "radius": self.radius,
                "start_angle": float(np.degrees(self.start_angle)),
                "sweep": float(np.degrees(self.sweep)),
                "start": self.start.tolist(), "end": self.end.tolist(),
                "length": self.length, "stderr": dict(self.stderr)}


@dataclass(frozen=True)
class EllipseArc:
    """Elliptical arc: centre (2,), semi-axes a (along the direction ``rotation``) and
    b, start eccentric anomaly t₀ and signed sweep s (radians):
    p(f) = c + R(rotation)·(a cos(t₀ + f s), b sin(t₀ + f s))."""

    centre: np.ndarray
    a: float
    b: float
    rotation: float
    start_param: float
    sweep: float
    stderr: Mapping[str, Any] = field(default_factory=dict, compare=False)
    kind: str = field(default="ellipse", init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre", frozen_array(np.reshape(self.centre, 2)))
        for name in ("a", "b", "rotation", "start_param", "sweep"):
            object.__setattr__(self, name, float(getattr(self, name)))

    @cached_property
    def start(self) -> np.ndarray:
        return self.point(np.array([0.0]))[0]

    @cached_property
    def end(self) -> np.ndarray:
        return self.point(np.array([1.0]))[0]

    def _local(self, t: np.ndarray, nu: int = 0) -> np.ndarray:
        c, s = np.cos(t), np.sin(t)
        xy = [(c, s), (-s, c), (-c, -s)][nu]
        return np.column_stack([self.a * xy[0], self.b * xy[1]]) @ _rot(self.rotation).T

    def point(self, f: np.ndarray) -> np.ndarray:
        t = self.start_param + np.asarray(f, dtype=np.float64).reshape(-1) * self.sweep
        return self.centre + self._local(t)

    def tangent(self, f: np.ndarray) -> np.ndarray:
        t = self.start_param + np.asarray(f, dtype=np.float64).reshape(-1) * self.sweep
        d = np.sign(self.sweep or 1.0) * self._local(t, 1)
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def curvature(self, f: np.ndarray) -> np.ndarray:
        t = self.start_param + np.asarray(f, dtype=np.float64).reshape(-1) * self.sweep
        d1, d2 = self._local(t, 1), self._local(t, 2)
        cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
        return np.sign(self.sweep or 1.0) * cross / np.linalg.norm(d1, axis=1) ** 3

    @property
    def tightest_radius(self) -> float:
        """The smallest radius of curvature over the swept part, ρ(t) = (a² sin²t +
        b² cos²t)^(3/2) / (ab) (b²/a at an end of the a axis, a²/b of the b axis): the
        bracket is monotone between multiples of π/2, so its least value is at an end
        of the sweep or at a multiple of π/2 inside it."""
        lo, hi = sorted((self.start_param, self.start_param + self.sweep))
        quarter = np.pi / 2
        t = np.concatenate([[lo, hi], np.arange(np.ceil(lo / quarter), np.floor(hi / quarter)
                                                + 1) * quarter])
        bracket = (self.a * np.sin(t)) ** 2 + (self.b * np.cos(t)) ** 2
        return float(bracket.min() ** 1.5 / (self.a * self.b))

    @property
    def length(self) -> float:
        t = self.start_param + np.linspace(0.0, self.sweep, 513)
        d = np.linalg.norm(self._local(t, 1), axis=1)
        h = abs(self.sweep) / 512
        return float(h / 3 * (d[0] + d[-1] + 4 * d[1:-1:2].sum() + 2 * d[2:-1:2].sum()))

    def foot(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        loc = (pts - self.centre) @ _rot(self.rotation)
        t, d_in = ellipse_foot(loc, self.a, self.b)
        rel = np.mod((t - self.start_param) * np.sign(self.sweep or 1.0), _TAU)
        return _clamped_foot(self, pts, rel, d_in)

    def reversed(self) -> EllipseArc:
        return EllipseArc(self.centre, self.a, self.b, self.rotation,
                          self.start_param + self.sweep, -self.sweep, self.stderr)

    def to_json(self) -> dict[str, Any]:
        return {"kind": "ellipse", "centre": self.centre.tolist(), "axes": [self.a, self.b],
                "rotation": float(np.degrees(self.rotation)),
                "start_param": float(np.degrees(self.start_param)),
                "sweep": float(np.degrees(self.sweep)),
                "start": self.start.tolist(), "end": self.end.tolist(),
                "length": self.length, "stderr": dict(self.stderr)}


Piece = Line | Arc | EllipseArc


def piece_from_json(d: Mapping[str, Any]) -> Piece:
    """The piece a :meth:`to_json` dictionary describes (2D plane coordinates)."""
    kind = d.get("kind")
    se = dict(d.get("stderr", {}))
    if kind == "line":
        return Line(np.asarray(d["start"])[:2], np.asarray(d["end"])[:2], se)
    if kind == "arc":
        return Arc(np.asarray(d["centre"])[:2], d["radius"], np.radians(d["start_angle"]),
                   np.radians(d["sweep"]), se)
    if kind == "ellipse":
        a, b = d["axes"]
        return EllipseArc(np.asarray(d["centre"])[:2], a, b, np.radians(d["rotation"]),
                          np.radians(d["start_param"]), np.radians(d["sweep"]), se)
    raise InputError(f"unknown piece kind {kind!r} (expected line, arc or ellipse)")


def ellipse_foot(loc: np.ndarray, a: float, b: float, iterations: int = 64
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Nearest points of the full ellipse (x/a)² + (y/b)² = 1 to points in its frame.

    Parameters
    ----------
    loc : (m, 2) float64 points in the ellipse's own frame (centre at the origin,
        axis a along x).
    a, b : semi-axes > 0.

    Returns
    -------
    t : (m,) eccentric anomaly of each nearest point, (a cos t, b sin t).
    dist : (m,) orthogonal distances.

    Notes
    -----
    Eberly's robust method ("Distance from a point to an ellipse", 2013), vectorised:
    by symmetry each point is moved into the first quadrant; with e₀ ≥ e₁ the
    semi-axes sorted, the nearest point is x_i = r_i y_i / (s + r_i) (r₀ = (e₀/e₁)²,
    r₁ = 1) where s is the unique root of G(s) = Σ (r_i z_i / (s + r_i))² − 1 on
    [z₁ − 1, ‖(r₀ z₀, z₁)‖ − 1] (z_i = y_i / e_i). G is convex and decreasing there, so
    Newton's method from the left end rises monotonically to the root (Eberly bisects;
    Newton needs ≈ 5–10 steps instead of 64; it stops when no iterate moves by more
    than 10⁻¹⁵ of itself). Points on an axis are handled in
    closed form.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        return _ellipse_foot(np.asarray(loc, dtype=np.float64), float(a), float(b),
                             iterations)


def _ellipse_foot(loc: np.ndarray, a: float, b: float, iterations: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    swap = b > a
    e0, e1 = (b, a) if swap else (a, b)
    y = np.abs(loc[:, ::-1] if swap else loc)
    sx = np.where((loc[:, ::-1] if swap else loc) < 0, -1.0, 1.0)
    y0, y1 = y[:, 0], y[:, 1]
    x0, x1 = np.empty_like(y0), np.empty_like(y1)
    # generic case: y1 > 0 and y0 > 0
    z0, z1 = y0 / e0, y1 / e1
    g = z0 * z0 + z1 * z1 - 1.0
    r0 = (e0 / e1) ** 2
    n0 = r0 * z0
    hi = np.where(g < 0, 0.0, np.hypot(n0, z1) - 1.0)
    r1 = np.where(y1 > 0, 1.0, 2.0)  # rows off the generic case: keep the iteration finite
    s = z1 - 1.0  # G(s) ≥ 0 here; G is convex and decreasing: Newton rises monotonically
    for _ in range(iterations):
        a0, a1 = n0 / (s + r0), z1 / (s + r1)
        gs = a0 * a0 + a1 * a1 - 1.0
        slope = -2.0 * (a0 * a0 / (s + r0) + a1 * a1 / (s + r1))
        step = np.where(slope < 0, -gs / np.where(slope < 0, slope, -1.0), 0.0)
        s_new = np.minimum(s + np.maximum(step, 0.0), hi)
        # converged when no iterate moves: at the root round-off makes some steps a
        # few 1e-15 *negative*, which the monotone update ignores — tested on the
        # step itself, those rows kept all 64 iterations going (measured: 932 of
        # 2,158 calls in a chain search, against 6–11 iterations for the others)
        moved = np.abs(s_new - s) > 1e-15 * (1.0 + np.abs(s_new))
        s = s_new
        if not moved.any():
            break
    gen = (y1 > 0) & (y0 > 0)
    x0[gen] = (r0 * y0 / (s + r0))[gen]
    x1[gen] = (y1 / (s + r1))[gen]
    on0 = (y1 > 0) & ~(y0 > 0)  # on the minor axis
    x0[on0], x1[on0] = 0.0, e1
    on1 = ~(y1 > 0)  # on the major axis
    numer, denom = e0 * y0, e0 * e0 - e1 * e1
    inner = on1 & (numer < denom)
    xde = np.where(inner, numer / max(denom, 1e-300), 1.0)
    x0[on1] = np.where(inner, e0 * xde, e0)[on1]
    x1[on1] = np.where(inner, e1 * np.sqrt(np.clip(1.0 - xde * xde, 0.0, None)), 0.0)[on1]
    dist = np.hypot(x0 - y0, x1 - y1)
    near = np.column_stack([x0, x1]) * sx
    if swap:
        near = near[:, ::-1]
    t = np.arctan2(near[:, 1] / b, near[:, 0] / a)
    return t, dist
