"""The exact geometry of the classical arch types, as chains of primitives.

Every arch is drawn in its own frame: springing line y = 0, springings at
(∓span/2, 0), crown on x = 0; it runs from the left springing over the crown to the
right springing (clockwise, so arcs have negative sweeps). Jambs (vertical lines below
the springings) are added by :func:`with_jambs`. Constructions (after the usual
textbook ones, e.g. Sir Banister Fletcher's *A History of Architecture*, "arches"):

- **semicircular**: one arc, centre on the springing line, rise = span/2.
- **segmental**: one arc less than a half circle, centre below the springing line.
- **horseshoe**: one arc more than a half circle, centre above the springing line.
- **pointed** (two-centred): two arcs of radius ρ, centres on the springing line,
  meeting at a point on the crown; ρ = span *equilateral*, ρ > span *lancet*,
  span/2 < ρ < span *drop*.
- **three-centred** (basket-handle): two haunch arcs of radius r₁, centres on the
  springing line, and one crown arc of radius r₂ > r₁, centre below it, tangent at the
  joints (each joint on the line through both centres).
- **four-centred** (Tudor): two haunch arcs of radius r₁ (centres on the springing
  line) turning through φ, then two flatter arcs of radius r₂ (centres below the
  springing line) tangent to them, meeting at a point on the crown.
- **elliptical**: a half ellipse, major (or minor) axis on the springing line.
- **ogee**: on each side a convex arc (centre on the springing line) turning through φ,
  then a concave arc of the same radius curving the other way up to the crown point,
  where its direction is ψ < φ off the vertical (reverse curve, tangent at the
  inflection; the two sides meet at a point).
"""

from __future__ import annotations

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.primitives.pieces import Arc, EllipseArc, Line, Piece

__all__ = ["ARCH_TYPES", "arch_pieces", "four_centred_arcs", "ogee_arcs", "pointed_arcs",
           "single_arc", "three_centred_arcs", "with_jambs"]

ARCH_TYPES = ("semicircular", "segmental", "horseshoe", "pointed_equilateral",
              "pointed_lancet", "pointed_drop", "three_centred", "four_centred",
              "elliptical", "ogee")


def _mirror(piece: Piece) -> Piece:
    """The piece mirrored in x = 0, travelled in the opposite direction (so a left
    half mirrored is the right half, from the crown down)."""
    if isinstance(piece, Line):
        m = np.array([-1.0, 1.0])
        return Line(piece.end * m, piece.start * m)
    if isinstance(piece, Arc):
        c = piece.centre * [-1.0, 1.0]
        return Arc(c, piece.radius, np.pi - piece.end_angle, piece.sweep)
    raise TypeError(f"cannot mirror a {piece.kind}")


def _symmetric(left: list[Piece]) -> list[Piece]:
    return left + [_mirror(p) for p in reversed(left)]


def single_arc(span: float, rise: float) -> list[Piece]:
    """Segmental (rise < span/2) or horseshoe (rise > span/2) arc; no checks."""
    r = ((span / 2) ** 2 + rise**2) / (2 * rise)
    cy = rise - r
    alpha = np.arctan2(-cy, span / 2)
    return [Arc([0.0, cy], r, np.pi - alpha, 2 * alpha - np.pi)]


def pointed_arcs(span: float, ratio: float) -> list[Piece]:
    """Two-centred arch of radius ratio × span (ratio > 1/2); no checks."""
    r = ratio * span
    cx = r - span / 2
    beta = np.arccos(-cx / r)
    return _symmetric([Arc([cx, 0.0], r, np.pi, beta - np.pi)])


def three_centred_arcs(span: float, rise: float, r1: float) -> list[Piece]:
    """Three-centred arch, haunch radius r1 (0 < r1 < rise < span/2); no checks."""
    w = span / 2
    r2 = ((w - r1) ** 2 + rise**2 - r1**2) / (2 * (rise - r1))
    c1, c2 = np.array([-w + r1, 0.0]), np.array([0.0, rise - r2])
    gamma = float(np.arctan2(*(c1 - c2)[::-1]))
    side = Arc(c1, r1, np.pi, gamma - np.pi)
    crown = Arc(c2, r2, gamma, np.pi - 2 * gamma)
    return [side, crown, _mirror(side)]


def four_centred_arcs(span: float, rise: float, r1: float, phi: float) -> list[Piece]:
    """Four-centred arch, haunch radius r1 turning through φ (radians); no checks:
    the caller ensures the upper radius exceeds r1."""
    w = span / 2
    c1 = np.array([-w + r1, 0.0])
    e = np.array([np.cos(phi), -np.sin(phi)])
    d = np.array([0.0, rise]) - c1
    r2 = (d @ d + 2 * r1 * (d @ e) + r1**2) / (2 * (d @ e + r1))
    c2 = c1 + (r2 - r1) * e
    a_apex = float(np.arctan2(rise - c2[1], -c2[0]))
    return _symmetric([Arc(c1, r1, np.pi, -phi),
                       Arc(c2, r2, np.pi - phi, a_apex - (np.pi - phi))])


def ogee_arcs(span: float, phi: float, psi: float) -> list[Piece]:
    """Ogee arch, haunch turn φ and crown angle ψ < φ (radians); no checks."""
    r = span / (2 * (1 - 2 * np.cos(phi) + np.cos(psi)))
    c1 = np.array([-span / 2 + r, 0.0])
    u = np.array([-np.cos(phi), np.sin(phi)])
    c2 = c1 + 2 * r * u
    return _symmetric([Arc(c1, r, np.pi, -phi), Arc(c2, r, -phi, phi - psi)])


def arch_pieces(kind: str, span: float = 1.0, rise: float | None = None,
                ratio: float | None = None, r1: float | None = None,
                phi: float | None = None, psi: float | None = None) -> list[Piece]:
    """The arch of type ``kind`` (one of :data:`ARCH_TYPES`) as pieces, springing to
    springing.

    Parameters (lengths in the units of ``span``, angles in degrees):

    - segmental, horseshoe, elliptical, three-centred, four-centred: ``rise`` (crown
      height above the springing line); defaults 0.3, 0.7, 0.35, 0.33, 0.3 × span;
    - pointed_*: ``ratio`` = arc radius / span (defaults 1, 1.5, 0.7);
    - three-centred: ``r1`` haunch radius (default 0.2 × span);
    - four-centred: ``r1`` (default 0.15 × span) and ``phi`` haunch turn (default 60°);
    - ogee: ``phi`` (default 60°) and ``psi`` (default 20°).
    """
    w = float(span)
    if not w > 0:
        raise InputError(f"span must be > 0 (got {span})")
    if kind == "semicircular":
        return [Arc([0.0, 0.0], w / 2, np.pi, -np.pi)]
    if kind == "segmental":
        h = w * 0.3 if rise is None else rise
        if not 0 < h < w / 2:
            raise InputError(f"a segmental arch needs 0 < rise < span/2 (got {h})")
        return single_arc(w, h)
    if kind == "horseshoe":
        h = w * 0.7 if rise is None else rise
        if not h > w / 2:
            raise InputError(f"a horseshoe arch needs rise > span/2 (got {h})")
        return single_arc(w, h)
    if kind.startswith("pointed_"):
        default = {"pointed_equilateral": 1.0, "pointed_lancet": 1.5, "pointed_drop": 0.7}
        if kind not in default:
            raise InputError(f"unknown arch type {kind!r}")
        q = default[kind] if ratio is None else ratio
        if not q > 0.5:
            raise InputError(f"a pointed arch needs radius/span > 0.5 (got {q})")
        return pointed_arcs(w, q)
    if kind == "three_centred":
        h = w * 0.33 if rise is None else rise
        a = w * 0.2 if r1 is None else r1
        if not 0 < a < h < w / 2:
            raise InputError(f"a three-centred arch needs 0 < r1 < rise < span/2 "
                             f"(got r1 {a}, rise {h})")
        return three_centred_arcs(w, h, a)
    if kind == "four_centred":
        h = w * 0.3 if rise is None else rise
        a = w * 0.15 if r1 is None else r1
        return four_centred_arcs(w, h, a, np.radians(60.0 if phi is None else phi))
    if kind == "elliptical":
        h = w * 0.35 if rise is None else rise
        return [EllipseArc([0.0, 0.0], w / 2, h, 0.0, np.pi, -np.pi)]
    if kind == "ogee":
        f, g = (60.0 if phi is None else phi), (20.0 if psi is None else psi)
        if not 0 < g < f < 90:
            raise InputError(f"an ogee arch needs 0 < psi < phi < 90° (got phi {f}, psi {g})")
        return ogee_arcs(w, np.radians(f), np.radians(g))
    raise InputError(f"unknown arch type {kind!r} (expected one of {', '.join(ARCH_TYPES)})")


def with_jambs(pieces: list[Piece], height: float) -> list[Piece]:
    """``pieces`` with a vertical jamb of ``height`` below each springing: the chain
    then runs up the left jamb, over the arch and down the right jamb."""
    a, b = pieces[0].start, pieces[-1].end
    return [Line(a - [0.0, height], a), *pieces, Line(b, b - [0.0, height])]
