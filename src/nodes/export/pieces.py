"""Exact primitives (``Curve.pieces``) as the exporters write them.

A curve fitted with primitives (:mod:`curveflow.nodes.primitives`) carries, beside its
exact rational B-spline, the JSON of its lines, circular arcs and elliptical arcs, each
with the parameter interval ``domain`` [u0, u1] it occupies. Angles in the JSON are
degrees; a 2D piece lives in the (x, y) plane, a 3D one (after ``Curve.to_3d``) in
``plane`` (unit u, v), where its angles are measured from u towards v.

:func:`placed` turns one JSON piece into a :class:`Segment` or :class:`Conic` in the
item's coordinates (2D or 3D): what every writer needs (centre, in-plane axes, normal,
radii, parameter range in radians, end points). :func:`trim_pieces` cuts a curve's
pieces to a parameter interval (the exporters cut a curve at its inferred intervals:
a piece that straddles a cut is split there, exactly — the cut point is the curve's own
point there, its angle read back in the piece's plane). :func:`piece_props` flattens
the pieces' parameters and standard errors into the scalar properties IFC property sets
and 3DM user strings hold.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.types import Curve

__all__ = ["Conic", "Segment", "piece_props", "placed", "trim_pieces"]

TAU = 2.0 * np.pi
#: |sweep| within this of 2π (radians) is a full circle / ellipse
FULL = 1e-9


@dataclass(frozen=True)
class Segment:
    """A straight line from ``start`` to ``end`` ((d,) each)."""

    start: np.ndarray
    end: np.ndarray
    kind: str = "line"

    def sample(self, n: int) -> np.ndarray:
        f = np.linspace(0.0, 1.0, max(n, 2))[:, None]
        return self.start + f * (self.end - self.start)


@dataclass(frozen=True)
class Conic:
    """A circular or elliptical arc p(t) = c + a·cos t·U + b·sin t·V for t from ``t0``
    through the signed ``sweep`` (radians; > 0 turns from U towards V).

    centre (d,); U, V (d,) orthonormal in-plane axes (U along semi-axis a; for an arc U
    is the plane's u); a, b the semi-axes (a = b = radius for an arc); kind ``arc`` or
    ``ellipse``.
    """

    centre: np.ndarray
    U: np.ndarray
    V: np.ndarray
    a: float
    b: float
    t0: float
    sweep: float
    kind: str

    @property
    def full(self) -> bool:
        return abs(abs(self.sweep) - TAU) <= FULL

    @property
    def normal(self) -> np.ndarray:
        """(3,) unit normal U × V (the sense in which a positive sweep turns)."""
        u, v = _xyz(self.U), _xyz(self.V)
        n = np.cross(u, v)
        return n / np.linalg.norm(n)

    def point(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64).reshape(-1, 1)
        return self.centre + self.a * np.cos(t) * self.U + self.b * np.sin(t) * self.V

    @property
    def start(self) -> np.ndarray:
        return self.point(self.t0)[0]

    @property
    def end(self) -> np.ndarray:
        return self.point(self.t0 + self.sweep)[0]

    def sample(self, n: int) -> np.ndarray:
        return self.point(self.t0 + np.linspace(0.0, 1.0, max(n, 2)) * self.sweep)

    def param_of(self, xyz: np.ndarray) -> float:
        """The angle t of a point on the conic (its foot, for a point near it)."""
        q = np.asarray(xyz, dtype=np.float64) - self.centre
        return float(np.arctan2((q @ self.V) / self.b, (q @ self.U) / self.a))

    def length(self) -> float:
        t = self.t0 + np.linspace(0.0, self.sweep, 513)
        d = np.hypot(self.a * np.sin(t), self.b * np.cos(t))
        h = abs(self.sweep) / 512
        return float(h / 3 * (d[0] + d[-1] + 4 * d[1:-1:2].sum() + 2 * d[2:-1:2].sum()))


def _xyz(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v if len(v) == 3 else np.r_[v, 0.0]


def _plane(piece: Mapping[str, Any], dim: int) -> tuple[np.ndarray, np.ndarray]:
    """The plane axes (u, v) of a piece in ``dim`` coordinates."""
    if dim == 2:
        return np.array([1.0, 0.0]), np.array([0.0, 1.0])
    pl = piece.get("plane")
    if pl:
        return np.asarray(pl["u"], dtype=np.float64), np.asarray(pl["v"], dtype=np.float64)
    return np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])


def _point(piece: Mapping[str, Any], key: str, dim: int) -> np.ndarray:
    p = np.asarray(piece[key], dtype=np.float64)
    return p[:dim] if len(p) >= dim else np.r_[p, np.zeros(dim - len(p))]


def placed(piece: Mapping[str, Any], dim: int) -> Segment | Conic:
    """The geometry of one JSON piece in ``dim`` (2 or 3) coordinates."""
    kind = piece["kind"]
    if kind == "line":
        return Segment(_point(piece, "start", dim), _point(piece, "end", dim))
    u, v = _plane(piece, dim)
    c = _point(piece, "centre", dim)
    if kind == "arc":
        r = float(piece["radius"])
        return Conic(c, u, v, r, r, np.radians(piece["start_angle"]),
                     np.radians(piece["sweep"]), "arc")
    if kind == "ellipse":
        rot = np.radians(piece["rotation"])
        a, b = (float(x) for x in piece["axes"])
        U = np.cos(rot) * u + np.sin(rot) * v
        V = -np.sin(rot) * u + np.cos(rot) * v
        return Conic(c, U, V, a, b, np.radians(piece["start_param"]),
                     np.radians(piece["sweep"]), "ellipse")
    raise InputError(f"Curve.pieces holds a piece of unknown kind {kind!r} (expected "
                     f"line, arc or ellipse)")


def _rel(g: Conic, xyz: np.ndarray) -> float:
    """Angle of a point from the conic's start, in its direction of travel, [0, 2π)."""
    sign = 1.0 if g.sweep >= 0 else -1.0
    return float(np.mod((g.param_of(xyz) - g.t0) * sign, TAU))


def _trimmed(piece: Mapping[str, Any], curve: Curve, lo: float, hi: float) -> dict:
    """``piece`` restricted to [lo, hi] ⊆ its domain (see :func:`trim_pieces`)."""
    d0, d1 = (float(x) for x in piece["domain"])
    out = {**piece, "domain": [lo, hi]}
    if lo <= d0 and hi >= d1:
        return out
    dim = curve.dim
    g = placed(piece, dim)
    if isinstance(g, Segment):
        start = g.start if lo <= d0 else curve.evaluate(np.array([lo]))[0]
        end = g.end if hi >= d1 else curve.evaluate(np.array([hi]))[0]
        return {**out, "start": start.tolist(), "end": end.tolist(),
                "length": float(np.linalg.norm(end - start))}
    span = abs(g.sweep)
    r0 = 0.0 if lo <= d0 else min(_rel(g, curve.evaluate(np.array([lo]))[0]), span)
    r1 = span if hi >= d1 else min(_rel(g, curve.evaluate(np.array([hi]))[0]), span)
    sign = 1.0 if g.sweep >= 0 else -1.0
    cut = Conic(g.centre, g.U, g.V, g.a, g.b, g.t0 + sign * r0, sign * (r1 - r0), g.kind)
    key = "start_angle" if g.kind == "arc" else "start_param"
    return {**out, key: float(np.degrees(cut.t0)),
            "sweep": float(np.degrees(cut.sweep)), "start": cut.start.tolist(),
            "end": cut.end.tolist(), "length": cut.length()}


def trim_pieces(pieces: Sequence[Mapping[str, Any]], curve: Curve, lo: float, hi: float
                ) -> tuple[dict, ...]:
    """The pieces of ``curve`` over its parameter interval [lo, hi], in order.

    A piece whose ``domain`` lies inside is kept as it is; one that straddles lo or hi
    is cut there: a line gets the curve's point there as its end, an arc or elliptical
    arc a new start angle and sweep (the cut point's angle in the piece's plane, so
    the trimmed piece lies on the same circle or ellipse); its ``domain``, end points
    and ``length`` follow. Standard errors stay those of the fitted piece. Pieces
    overlapping the interval by less than 1e-12 of the curve's domain are dropped.
    """
    a, b = curve.domain
    eps = 1e-12 * (b - a)
    out = []
    for piece in pieces:
        d0, d1 = (float(x) for x in piece["domain"])
        x0, x1 = max(d0, lo), min(d1, hi)
        if x1 - x0 > eps:
            out.append(_trimmed(piece, curve, x0, x1))
    return tuple(out)


_SKIP = {"kind", "domain", "plane", "stderr"}


def _flat(v: Any) -> float | str:
    if isinstance(v, list | tuple):
        return ", ".join(f"{float(x):.12g}" for x in v)
    return float(v) if isinstance(v, int | float) else str(v)


def piece_props(pieces: Sequence[Mapping[str, Any]]) -> dict[str, float | str]:
    """Scalar properties of the pieces: ``piece_count``, then per piece i (1-based)
    ``piece_<i>_kind`` and each parameter (``piece_<i>_radius``, ``…_centre`` as
    ``"x, y, z"``, angles in degrees) and standard error (``piece_<i>_stderr_radius``
    …), in the coordinates the pieces are written in (standard errors in the section
    plane's)."""
    out: dict[str, float | str] = {"piece_count": float(len(pieces))}
    for i, piece in enumerate(pieces, 1):
        out[f"piece_{i}_kind"] = str(piece["kind"])
        for key, v in piece.items():
            if key not in _SKIP:
                out[f"piece_{i}_{key}"] = _flat(v)
        for key, v in dict(piece.get("stderr") or {}).items():
            out[f"piece_{i}_stderr_{key}"] = _flat(v)
    return out
