"""What the arch fits minimise, with its analytic Jacobian.

A model's parameters are p = (t_x, t_y, θ, w, shape…) (:mod:`~curveflow.nodes.arch.
models`): the arch ``build(w, shape)`` and two jamb rays, drawn in the local frame and
placed by world = R(θ)·local + t. The residuals are

- rᵢ = d(qᵢ), the distance of each point's local position qᵢ = R(θ)ᵀ(xᵢ − t) to the
  nearest piece, clamped to the pieces' extents (:meth:`Piece.foot`);
- with the ends (:class:`Objective`), eⱼ = ‖Eⱼ − yⱼ‖, the distance of each springing
  Eⱼ = R(θ)(∓w, 0) + t to its nearest data point yⱼ.

**Jacobian.** Point rows by the envelope theorem: with Pᵢ = P(fᵢ; p) the foot on the
chosen piece (fraction fᵢ along it) and n̂ᵢ = (qᵢ − Pᵢ)/rᵢ, moving the foot along the
piece changes rᵢ to first order by nothing (at an interior foot it is perpendicular to
n̂ᵢ, at a clamped end fᵢ stays 0 or 1), so fᵢ is held fixed:

- ∂rᵢ/∂t = −R(θ)n̂ᵢ,  ∂rᵢ/∂θ = n̂ᵢ·(q_y, −q_x)ᵢ  (∂q/∂θ = (q_y, −q_x));
- ∂rᵢ/∂w = −n̂ᵢ·Pᵢ/w on the arch (every construction scales with w: the shape
  parameters are ratios and angles), −n̂ᵢ·(∓1, 0) on the left / right jamb ray (its
  length is fixed);
- ∂rᵢ/∂s = −n̂ᵢ·∂P(fᵢ)/∂s on the arch, 0 on the rays; ∂P/∂s is the central difference
  of the construction at fixed fᵢ (step 1e-6 of max(1, |s|): the constructions of
  :mod:`~curveflow.nodes.arch.shapes` are a few closed-form scalars — centres, radii,
  angles —, smooth where they draw an arch: truncation O(h²) and rounding ~1e-16/h
  leave ≲ 1e-8 relative (steps of 1e-6 and 1e-4 agree to 2e-8 on every model); one-sided
  where the other side draws no valid arch).

The nearest piece is a discrete choice: each row uses the derivative of the piece it
chose (where two pieces are equally near — a joint — either one's; the distance is
continuous there, its derivative one-sided). rᵢ = 0 has no direction: its row is 0.
Where the shape draws no valid arch every rᵢ is 10w: the row is ∂(10w)/∂w = 10.
Ends rows: ∂eⱼ/∂t = m̂ⱼ, ∂eⱼ/∂θ = m̂ⱼ·R(θ)(0, ∓w), ∂eⱼ/∂w = m̂ⱼ·R(θ)(∓1, 0) with
m̂ⱼ = (Eⱼ − yⱼ)/eⱼ and yⱼ held (the nearest point is chosen, as the piece is).

**Speed.** The fits evaluate these hundreds of times on a few hundred points, so the
cost is numpy's per-call overhead: a chain of arcs is measured on (pieces × points)
arrays at once (the formulas of :meth:`Arc.foot`), the rays in closed form, and the
last evaluation's feet and springings are kept for the Jacobian at the same p.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import cKDTree

from curveflow.nodes.primitives.pieces import Arc, Line, Piece

if TYPE_CHECKING:
    from curveflow.nodes.arch.models import ArchModel

__all__ = ["Objective", "jamb_rays", "residuals", "rot", "to_local"]

_SHAPE_STEP = 1e-6


def rot(theta: float) -> np.ndarray:
    """The 2×2 rotation by θ (radians)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def to_local(x: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(n, 2) plane points in the frame of pose p: R(−θ)(x − t)."""
    return (x - p[:2]) @ rot(float(p[2]))


def jamb_rays(w: float, length: float) -> list[Line]:
    """The two jamb rays (long segments) down from the springings, local frame."""
    return [Line([-w, 0.0], [-w, -length]), Line([w, 0.0], [w, -length])]


def _arch_feet(arch: list[Piece], q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(m, n) clamped distance of each point to each arch piece and the foot's
    fraction along it: :meth:`Piece.foot`, for a chain of arcs at once (the same
    formulas on (m, n) arrays: a circle's foot is radial, clamped to the nearer end
    outside the sweep)."""
    if not all(isinstance(pc, Arc) for pc in arch):
        feet = [pc.foot(q) for pc in arch]
        return np.stack([d for _, d in feet]), np.stack([f for f, _ in feet])
    c, r, a0, sweep = _arc_arrays(arch)
    rel_q = q[None, :, :] - c[:, None, :]
    ang = np.arctan2(rel_q[..., 1], rel_q[..., 0])
    turn = np.where(sweep < 0, -1.0, 1.0)[:, None]
    rel = np.mod((ang - a0[:, None]) * turn, 2.0 * np.pi)
    span = np.abs(sweep)[:, None]
    inside = rel <= span
    ends = [c + r[:, None] * np.column_stack([np.cos(a), np.sin(a)]) for a in (a0, a0 + sweep)]
    d0, d1 = (np.hypot(*(q[None, :, :] - e[:, None, :]).transpose(2, 0, 1)) for e in ends)
    d_in = np.abs(np.hypot(rel_q[..., 0], rel_q[..., 1]) - r[:, None])
    f = np.where(inside, rel / np.maximum(span, 1e-300), np.where(d1 < d0, 1.0, 0.0))
    return np.where(inside, d_in, np.minimum(d0, d1)), f


def _arc_arrays(arcs: list[Piece]) -> tuple[np.ndarray, ...]:
    """Centres (m, 2), radii, start angles and sweeps (m,) of a list of arcs."""
    return (np.array([a.centre for a in arcs]), np.array([a.radius for a in arcs]),
            np.array([a.start_angle for a in arcs]), np.array([a.sweep for a in arcs]))


def _arch_points(arch: list[Piece], which: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(n, 2) the point at fraction fᵢ of arch piece whichᵢ (indices past the arch:
    its last piece)."""
    which = np.minimum(which, len(arch) - 1)
    if all(isinstance(pc, Arc) for pc in arch):
        c, r, a0, sweep = _arc_arrays(arch)
        a = a0[which] + f * sweep[which]
        return c[which] + r[which, None] * np.column_stack([np.cos(a), np.sin(a)])
    out = np.empty((len(f), 2))
    for j, pc in enumerate(arch):
        sel = which == j
        if sel.any():
            out[sel] = pc.point(f[sel])
    return out


def _nearest(arch: list[Piece], w: float, length: float, q: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per point (n,): distance to the nearest piece — arch pieces 0…m−1, then the
    left and right jamb rays (:func:`jamb_rays`) — its index, the foot's fraction
    along it; and the feet (n, 2)."""
    d_arch, f_arch = _arch_feet(arch, q)
    f_ray = np.clip(-q[:, 1] / length, 0.0, 1.0)  # both rays run from y = 0 down to −length
    dy = q[:, 1] + f_ray * length
    d_ray = np.stack([np.hypot(q[:, 0] + w, dy), np.hypot(q[:, 0] - w, dy)])
    dist = np.vstack([d_arch, d_ray])
    which = np.argmin(dist, axis=0)
    rows = np.arange(len(q))
    m = len(arch)
    f = np.where(which < m, f_arch[np.minimum(which, m - 1), rows], f_ray)
    feet = np.where((which < m)[:, None], _arch_points(arch, which, f),
                    np.column_stack([np.where(which == m, -w, w), -f_ray * length]))
    return dist[which, rows], which, f, feet


def residuals(p: np.ndarray, model: ArchModel, x: np.ndarray, length: float) -> np.ndarray:
    """(n,) orthogonal distance of each point to the nearest piece of the model (arch
    or jamb ray); 10 × w everywhere where the shape draws no valid arch."""
    return Objective(model, x, length)(p)


class Objective:
    """The residuals of ``model`` at points x (n, 2) and, with ``tree`` (a KD-tree of
    the points the springings are drawn to), the two ends terms: ``__call__(p)`` the
    (n [+ 2],) residuals, :meth:`jac` their (n [+ 2], k) Jacobian (module docstring).
    The last evaluation's feet are kept, so the Jacobian at the point just evaluated
    searches no feet again."""

    def __init__(self, model: ArchModel, x: np.ndarray, length: float,
                 tree: cKDTree | None = None) -> None:
        self.model, self.x, self.length, self.tree = model, x, length, tree
        self._data = None if tree is None else np.asarray(tree.data)
        self._key: bytes | None = None
        self._state: tuple = ()
        self._springs: tuple[np.ndarray, np.ndarray] = (np.zeros(0), np.zeros((0, 2)))

    def _feet(self, p: np.ndarray) -> tuple:
        """(arch, residuals, nearest piece, foot fractions, feet, local points) at p;
        (None, residuals) where the shape draws no valid arch. With the ends: their
        distances (2,) and unit vectors from their nearest points (2, 2) too."""
        key = np.asarray(p, dtype=np.float64).tobytes()
        if key != self._key:
            w, r = float(p[3]), rot(float(p[2]))
            arch = self.model.build(w, p[4:])
            if arch is None:
                self._state = (None, np.full(len(self.x), 10.0 * w))
            else:
                q = (self.x - p[:2]) @ r
                self._state = (arch, *_nearest(arch, w, self.length, q), q)
            if self.tree is not None:
                ends = np.outer([-w, w], r[:, 0]) + p[:2]
                d, i = self.tree.query(ends)
                off = ends - self._data[i]
                self._springs = (d, np.where(d[:, None] > 0,
                                             off / np.maximum(d, 1e-300)[:, None], 0.0))
            self._key = key
        return self._state

    def __call__(self, p: np.ndarray) -> np.ndarray:
        r = self._feet(p)[1]
        return r if self.tree is None else np.concatenate([r, self._springs[0]])

    def jac(self, p: np.ndarray) -> np.ndarray:
        state = self._feet(p)
        n, k = len(self.x), len(p)
        if state[0] is None:
            jac = np.zeros((n, k))
            jac[:, 3] = 10.0
        else:
            jac = self._point_rows(p, *state)
        if self.tree is None:
            return jac
        w, r = float(p[3]), rot(float(p[2]))
        m, side = self._springs[1], np.array([-1.0, 1.0])
        ends = np.zeros((2, k))
        ends[:, :2] = m
        ends[:, 2] = side * w * (m @ r[:, 1])  # ∂E/∂θ = R(θ)(0, ∓w)
        ends[:, 3] = side * (m @ r[:, 0])  # ∂E/∂w = R(θ)(∓1, 0)
        return np.concatenate([jac, ends])

    def _point_rows(self, p: np.ndarray, arch: list[Piece], d: np.ndarray,
                    which: np.ndarray, f: np.ndarray, foot: np.ndarray, q: np.ndarray
                    ) -> np.ndarray:
        w, n, k = float(p[3]), len(q), len(p)
        nrm = np.where(d[:, None] > 0, (q - foot) / np.maximum(d, 1e-300)[:, None], 0.0)
        jac = np.empty((n, k))
        jac[:, :2] = -nrm @ rot(float(p[2])).T
        jac[:, 2] = nrm[:, 0] * q[:, 1] - nrm[:, 1] * q[:, 0]
        on_arch = which < len(arch)
        ray = np.where(which == len(arch), -1.0, 1.0)
        jac[:, 3] = np.where(on_arch, -np.einsum("ij,ij->i", nrm, foot) / w, -nrm[:, 0] * ray)
        for j in range(4, k):
            motion = self._shape_motion(p, j, which, f, foot)
            jac[:, j] = np.where(on_arch, -np.einsum("ij,ij->i", nrm, motion), 0.0)
        return jac

    def _shape_motion(self, p: np.ndarray, j: int, which: np.ndarray, f: np.ndarray,
                      foot: np.ndarray) -> np.ndarray:
        """(n, 2) ∂P(fᵢ)/∂p_j of each foot on the arch (rows on the rays: anything)."""
        w, s = float(p[3]), np.asarray(p[4:], dtype=np.float64)
        step = _SHAPE_STEP * max(1.0, abs(float(s[j - 4])))
        moved = []
        for sign in (1.0, -1.0):
            t = s.copy()
            t[j - 4] += sign * step
            arch = self.model.build(w, t)
            moved.append(None if arch is None else _arch_points(arch, which, f))
        plus, minus = moved
        if plus is not None and minus is not None:
            return (plus - minus) / (2.0 * step)
        if plus is not None:
            return (plus - foot) / step
        if minus is not None:
            return (foot - minus) / step
        return np.zeros_like(foot)
