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
  angles — and their differences are exact to ~1e-10; one-sided where the other side
  draws no valid arch).

The nearest piece is a discrete choice: each row uses the derivative of the piece it
chose (where two pieces are equally near — a joint — either one's; the distance is
continuous there, its derivative one-sided). rᵢ = 0 has no direction: its row is 0.
Where the shape draws no valid arch every rᵢ is 10w: the row is ∂(10w)/∂w = 10.
Ends rows: ∂eⱼ/∂t = m̂ⱼ, ∂eⱼ/∂θ = m̂ⱼ·R(θ)(0, ∓w), ∂eⱼ/∂w = m̂ⱼ·R(θ)(∓1, 0) with
m̂ⱼ = (Eⱼ − yⱼ)/eⱼ and yⱼ held (the nearest point is chosen, as the piece is).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import cKDTree

from curveflow.nodes.primitives.pieces import Line, Piece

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


def _nearest(pieces: list[Piece], q: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per point (n,): distance to the nearest piece, that piece's index, the foot's
    fraction along it."""
    feet = [pc.foot(q) for pc in pieces]
    dist = np.stack([d for _, d in feet])
    which = np.argmin(dist, axis=0)
    rows = np.arange(len(q))
    return dist[which, rows], which, np.stack([f for f, _ in feet])[which, rows]


def _points(pieces: list[Piece], which: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(n, 2) the point at fraction fᵢ of piece whichᵢ."""
    out = np.empty((len(f), 2))
    for j, pc in enumerate(pieces):
        sel = which == j
        if sel.any():
            out[sel] = pc.point(f[sel])
    return out


def residuals(p: np.ndarray, model: ArchModel, x: np.ndarray, length: float) -> np.ndarray:
    """(n,) orthogonal distance of each point to the nearest piece of the model (arch
    or jamb ray); 10 × w everywhere where the shape draws no valid arch."""
    w = float(p[3])
    arch = model.build(w, p[4:])
    if arch is None:
        return np.full(len(x), 10.0 * w)
    return _nearest([*arch, *jamb_rays(w, length)], to_local(x, p))[0]


class Objective:
    """The residuals of ``model`` at points x (n, 2) and, with ``tree`` (a KD-tree of
    the points the springings are drawn to), the two ends terms: ``__call__(p)`` the
    (n [+ 2],) residuals, :meth:`jac` their (n [+ 2], k) Jacobian (module docstring).
    The last evaluation's feet are kept, so the Jacobian at the point just evaluated
    searches no feet again."""

    def __init__(self, model: ArchModel, x: np.ndarray, length: float,
                 tree: cKDTree | None = None) -> None:
        self.model, self.x, self.length, self.tree = model, x, length, tree
        self._key: bytes | None = None
        self._state: tuple = ()

    def _feet(self, p: np.ndarray) -> tuple:
        key = np.asarray(p, dtype=np.float64).tobytes()
        if key != self._key:
            w = float(p[3])
            arch = self.model.build(w, p[4:])
            if arch is None:
                self._state = (None, np.full(len(self.x), 10.0 * w))
            else:
                q = to_local(self.x, p)
                self._state = (arch, *_nearest([*arch, *jamb_rays(w, self.length)], q), q)
            self._key = key
        return self._state

    def _ends(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Springings (2, 2) in the plane, their distances (2,) and unit vectors from
        the nearest points (2, 2)."""
        w = float(p[3])
        ends = np.array([[-w, 0.0], [w, 0.0]]) @ rot(float(p[2])).T + p[:2]
        d, i = self.tree.query(ends)
        off = ends - self.tree.data[i]
        return ends, d, np.where(d[:, None] > 0, off / np.maximum(d, 1e-300)[:, None], 0.0)

    def __call__(self, p: np.ndarray) -> np.ndarray:
        r = self._feet(p)[1]
        return r if self.tree is None else np.r_[r, self._ends(p)[1]]

    def jac(self, p: np.ndarray) -> np.ndarray:
        state = self._feet(p)
        n, k = len(self.x), len(p)
        jac = np.zeros((n, k))
        if state[0] is None:
            jac[:, 3] = 10.0
        else:
            jac = self._point_rows(p, *state)
        if self.tree is None:
            return jac
        w, r = float(p[3]), rot(float(p[2]))
        _, _, m = self._ends(p)
        ends = np.zeros((2, k))
        ends[:, :2] = m
        side = np.array([-1.0, 1.0])
        ends[:, 2] = np.einsum("ij,ij->i", m, np.c_[0.0 * side, w * side] @ r.T)
        ends[:, 3] = np.einsum("ij,ij->i", m, np.c_[side, 0.0 * side] @ r.T)
        return np.vstack([jac, ends])

    def _point_rows(self, p: np.ndarray, arch: list[Piece], d: np.ndarray,
                    which: np.ndarray, f: np.ndarray, q: np.ndarray) -> np.ndarray:
        w, n, k = float(p[3]), len(q), len(p)
        pieces = [*arch, *jamb_rays(w, self.length)]
        foot = _points(pieces, which, f)
        nrm = np.where(d[:, None] > 0, (q - foot) / np.maximum(d, 1e-300)[:, None], 0.0)
        jac = np.empty((n, k))
        jac[:, :2] = -nrm @ rot(float(p[2])).T
        jac[:, 2] = nrm[:, 0] * q[:, 1] - nrm[:, 1] * q[:, 0]
        on_arch = which < len(arch)
        ray = np.where(which == len(arch), -1.0, 1.0)
        jac[:, 3] = np.where(on_arch, -np.einsum("ij,ij->i", nrm, foot) / w, -nrm[:, 0] * ray)
        for j in range(4, k):
            jac[:, j] = np.where(on_arch, -np.einsum("ij,ij->i", nrm,
                                                     self._shape_motion(p, j, which, f, foot)),
                                 0.0)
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
            on = np.minimum(which, len(arch) - 1) if arch is not None else which
            moved.append(None if arch is None else _points(arch, on, f))
        plus, minus = moved
        if plus is not None and minus is not None:
            return (plus - minus) / (2.0 * step)
        if plus is not None:
            return (plus - foot) / step
        if minus is not None:
            return (foot - minus) / step
        return np.zeros_like(foot)
