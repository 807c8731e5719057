"""The type and numbers of an arch, from a chain of fitted primitives.

Input: the pieces of one section (lines, arcs, elliptical arcs in order along it, each
with its standard errors ``stderr`` as :func:`~curveflow.nodes.primitives.select.
fit_primitives` gives them), the measured noise σ̂ and the direction "up" in the plane.
All tests compare a measured difference with ``z`` times its standard error (z = 3 by
default: a difference beyond 3 se is called real), never with a fixed length. The
standard errors are inflated by max(1, rms/σ̂) when the chain fits worse than the noise
(a misfit model's covariance is too optimistic), and floored at 1e-9 × span (exact input).

Decision rules (long version with the reasons: docs/arch.md):

1. **Frame.** Pieces are rotated so "up" is +y; the springing line is then horizontal.
2. **Arch run.** The arch is the run of curved pieces (arcs, ellipses) between the
   first and the last curved piece of the chain. Lines before and after it are
   *jambs* when they run down from the springing (their far end lower by more than
   it is off sideways: steeper than 45°); a level
   line (within 10°) next after a jamb is the *floor* joining the jambs' feet; any
   other is *other* (a sill, a wall beyond): none of them is part of the arch. A line
   inside the run that separates two arcs of one circle (same centre and radius
   within z se) is absorbed; any other line inside the run makes the arch
   ``unknown``.
3. **One circle.** Consecutive arcs whose centres and radii agree within z se are one
   arc (inverse-variance mean of centre and radius).
4. **Springings** are the two ends of the run (their abscissa that of the jamb's top
   where a jamb joins: a vertical line fixes it better); the springing line is at
   their mean height h_s. They must be level: |Δh| ≤ z se + t, else ``unknown``
   (rampant arch), where t = √(2 z σ̂ r) per springing is the tangent-joint slack: the
   height over which an arc of radius r leaving its vertical tangent stays within
   z σ̂ of it, along which no data can place the joint. **Span** = horizontal distance
   between the springings; **apex** = the highest point of the run; **rise** = apex
   height − h_s.
5. **Type**, from the curved pieces left to right (c_y: a centre's height above h_s,
   se(c_y) from the centre's and the springings' se and the slack t):

   - one arc: g = 2r − span, |g| ≤ z se(g) → *semicircular* (the arc is as wide as
     the opening: its jambs are its tangents — a width, which the jambs fix, not a
     height, which a tangent joint leaves open); else c_y < 0 → *segmental*,
     c_y > 0 → *horseshoe*;
   - one elliptical arc → *elliptical*;
   - two arcs meeting at a corner → *pointed*; q = mean radius / span:
     |q − 1| ≤ z se(q) *equilateral*, q > 1 *lancet*, q < 1 *drop*;
   - three arcs, outer radii equal within z se, crown radius larger → *three-centred*;
   - four arcs, outer pair and inner pair each of equal radius: the inner pair turning
     the other way (concave) → *ogee*; else inner radius larger → *four-centred*;
   - anything else → ``unknown``, with the pieces found as the reason.

   Left/right radii that differ beyond z se are reported (``symmetric: false``);
   centres expected on the springing line (single arc aside) that are not are noted in
   the explanation, the type is kept.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from curveflow.graph.errors import InputError
from curveflow.nodes.primitives.pieces import Arc, EllipseArc, Line, Piece

__all__ = ["ArchAnalysis", "analyze_arch", "geometric_up"]

_EXPLAIN = {
    "semicircular": "one arc with its centre on the springing line (a half circle)",
    "segmental": "one arc with its centre below the springing line (less than a half "
                 "circle)",
    "horseshoe": "one arc with its centre above the springing line (more than a half "
                 "circle)",
    "pointed_equilateral": "two arcs meeting at a point on the crown, radius equal to "
                           "the span",
    "pointed_lancet": "two arcs meeting at a point on the crown, radius larger than the "
                      "span",
    "pointed_drop": "two arcs meeting at a point on the crown, radius smaller than the "
                    "span",
    "three_centred": "three arcs joined smoothly, the crown arc flatter than the haunches",
    "four_centred": "four arcs: two haunch arcs and two flatter arcs meeting at a point",
    "elliptical": "one elliptical arc",
    "ogee": "four arcs: convex haunches reversing into concave arcs that meet at a point",
}


@dataclass(frozen=True)
class ArchAnalysis:
    """The result: ``data`` is the report's JSON (see :func:`analyze_arch`), ``text``
    its explanation in plain language."""

    data: dict[str, Any]
    text: str
    arch: list[Piece] = field(default_factory=list)


def _vec_se(se: Mapping[str, Any], key: str) -> np.ndarray:
    v = se.get(key)
    return np.zeros(2) if v is None else np.abs(np.asarray(v, dtype=np.float64).reshape(2))


def _rotate(piece: Piece, theta: float) -> Piece:
    """``piece`` rotated by θ about the origin, its vector standard errors rotated
    too (per component, correlations ignored: se'_i = √Σ_j R_ij² se_j²)."""
    c, s = np.cos(theta), np.sin(theta)
    rot = np.array([[c, -s], [s, c]])
    se = dict(piece.stderr)
    for key in ("start", "end", "centre"):
        if key in se:
            se[key] = np.sqrt((rot**2) @ _vec_se(piece.stderr, key) ** 2).tolist()
    if isinstance(piece, Line):
        return Line(rot @ piece.start, rot @ piece.end, se)
    if isinstance(piece, Arc):
        return Arc(rot @ piece.centre, piece.radius, piece.start_angle + theta, piece.sweep, se)
    return replace(piece, centre=rot @ piece.centre, rotation=piece.rotation + theta,
                   stderr=se)


def geometric_up(pieces: Sequence[Piece]) -> np.ndarray | None:
    """"Up" of an arch with no frame to tell it: from the length-weighted mean centre
    of its arcs and ellipses to the mean of their points (an arch bulges away from its
    centres); None without curved pieces."""
    curved = [p for p in pieces if not isinstance(p, Line)]
    if not curved:
        return None
    w = np.array([p.length for p in curved])
    centres = np.array([p.centre for p in curved])
    mid = np.array([p.point(np.linspace(0, 1, 65)).mean(axis=0) for p in curved])
    d = (w[:, None] * (mid - centres)).sum(axis=0)
    n = np.linalg.norm(d)
    return d / n if n > 0 else None


def _same_circle(a: Arc, b: Arc, z: float, floor: float) -> bool:
    sa, sb = _vec_se(a.stderr, "centre"), _vec_se(b.stderr, "centre")
    se_c = np.sqrt(sa**2 + sb**2) + floor
    se_r = np.hypot(float(a.stderr.get("radius", 0.0)), float(b.stderr.get("radius", 0.0)))
    return bool(np.all(np.abs(a.centre - b.centre) <= z * se_c)
                and abs(a.radius - b.radius) <= z * (se_r + floor))


def _merge_arcs(a: Arc, b: Arc) -> Arc:
    """One arc from the start of a to the end of b: inverse-variance mean of the two
    centres and radii (their standard errors combined the same way)."""
    def mean(x, y, sx, sy):
        wx, wy = 1.0 / np.maximum(sx, 1e-300) ** 2, 1.0 / np.maximum(sy, 1e-300) ** 2
        return (wx * x + wy * y) / (wx + wy), 1.0 / np.sqrt(wx + wy)

    c, se_c = mean(a.centre, b.centre, _vec_se(a.stderr, "centre"), _vec_se(b.stderr, "centre"))
    r, se_r = mean(a.radius, b.radius, float(a.stderr.get("radius", 0.0)),
                   float(b.stderr.get("radius", 0.0)))
    a0 = float(np.arctan2(*(a.start - c)[::-1]))
    a1 = float(np.arctan2(*(b.end - c)[::-1]))
    sign = np.sign(a.sweep or 1.0)
    sweep = sign * (np.mod(sign * (a1 - a0), 2 * np.pi) or 2 * np.pi)
    se = {"start": a.stderr.get("start"), "end": b.stderr.get("end"),
          "centre": np.asarray(se_c).tolist(), "radius": float(se_r)}
    return Arc(c, float(r), a0, float(sweep), {k: v for k, v in se.items() if v is not None})


def _top(piece: Piece) -> np.ndarray:
    """The highest point (largest y) of a piece."""
    pts = piece.point(np.linspace(0.0, 1.0, 4001))
    return pts[int(np.argmax(pts[:, 1]))]


def _unknown(reason: str, base: dict[str, Any]) -> ArchAnalysis:
    data = {**base, "type": "unknown", "reason": reason, "explanation":
            f"Arch type unknown: {reason}."}
    return ArchAnalysis(data, data["explanation"])


def analyze_arch(pieces: Sequence[Piece], sigma: float, up: np.ndarray | None = None,
                 residual_rms: float | None = None, z: float = 3.0,
                 up_from: str = "given") -> ArchAnalysis:
    """Classify the arch a chain of primitives draws (rules in the module docstring).

    Parameters
    ----------
    pieces : the chain in order along the section (plane coordinates), with stderr.
    sigma : σ̂ of the points the chain was fitted to (units of the pieces).
    up : (2,) direction of "up" in the plane; None: :func:`geometric_up`.
    residual_rms : RMS distance of the points to the chain (None: taken as σ̂).
    z : significance of every test, in standard errors.
    up_from : where ``up`` came from, for the explanation.

    Returns
    -------
    ArchAnalysis whose ``data`` has ``type``, ``span``, ``rise``, ``springings`` (two
    points), ``apex``, ``pieces`` (each piece's JSON with its ``role``: arch, jamb or
    other), ``residual_rms``, ``sigma``, ``up``, ``explanation`` and, for ``unknown``,
    ``reason`` — all points and pieces in the input's plane coordinates.
    """
    if not sigma > 0:
        raise InputError(f"analyze.arch: sigma must be > 0 (got {sigma})")
    if not z > 0:
        raise InputError(f"analyze.arch: z must be > 0 (got {z})")
    pieces = list(pieces)
    rms = float(sigma if residual_rms is None else residual_rms)
    base: dict[str, Any] = {"sigma": float(sigma), "residual_rms": rms,
                            "pieces": [{**p.to_json(), "role": "other"} for p in pieces]}
    how = up_from
    if up is None:
        up, how = geometric_up(pieces), "from the arch's curvature"
    if up is None:
        return _unknown("no arc or ellipse among the pieces (only straight lines)", base)
    up = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
    base["up"], base["up_from"] = up.tolist(), how
    theta = float(np.pi / 2 - np.arctan2(up[1], up[0]))  # rotates up onto +y
    inflate = max(1.0, rms / sigma)
    local = [_rotate(p, theta) for p in pieces]
    local = [replace(p, stderr=_scaled(p.stderr, inflate)) for p in local]
    curved = [k for k, p in enumerate(local) if not isinstance(p, Line)]
    first, last = curved[0], curved[-1]
    run = local[first:last + 1]
    extent = float(np.ptp(np.vstack([p.point(np.linspace(0, 1, 33)) for p in run]), axis=0).max())
    floor = 1e-9 * max(extent, 1e-300)
    # 2–3: lines inside the run between arcs of one circle are absorbed, those arcs merged
    merged: list[Piece] = []
    for p in run:
        if merged and isinstance(p, Arc) and isinstance(merged[-1], Arc) \
                and _same_circle(merged[-1], p, z, floor):
            merged[-1] = _merge_arcs(merged[-1], p)
        elif (len(merged) >= 2 and isinstance(p, Arc) and isinstance(merged[-1], Line)
              and isinstance(merged[-2], Arc) and _same_circle(merged[-2], p, z, floor)):
            merged.pop()
            merged[-1] = _merge_arcs(merged[-1], p)
        else:
            merged.append(p)
    inv = -theta
    roles = ["other"] * len(pieces)
    for k in range(first, last + 1):
        roles[k] = "arch"
    left, right = merged[0].start.copy(), merged[-1].end.copy()
    flipped = bool(left[0] > right[0])
    if flipped:  # travelled right to left: read it left to right
        merged = [p.reversed() for p in reversed(merged)]
        left, right = right, left
    for side, ks in (("start", range(first - 1, -1, -1)), ("end", range(last + 1, len(local)))):
        for k in ks:
            p = local[k]
            top = p.end if side == "start" else p.start
            bottom = p.start if side == "start" else p.end
            if not isinstance(p, Line) or top[1] - bottom[1] <= abs(top[0] - bottom[0]):
                if _is_floor(p, roles, k, side):
                    roles[k] = "floor"
                break
            roles[k] = "jamb"
    base["pieces"] = [{**p.to_json(), "role": r} for p, r in zip(pieces, roles)]
    base["arch_pieces"] = [_rotate(p, inv).to_json() for p in merged]
    if any(isinstance(p, Line) for p in merged):
        return _unknown("a straight piece inside the arch (between its curved pieces)", base)
    se_l = _vec_se(merged[0].stderr, "end" if flipped else "start") + floor
    se_r = _vec_se(merged[-1].stderr, "start" if flipped else "end") + floor
    # a vertical jamb fixes a springing's abscissa better than the arch's end does
    ends = ((first - 1, right, se_r), (last + 1, left, se_l)) if flipped else \
        ((first - 1, left, se_l), (last + 1, right, se_r))
    for i, side, se in ends:
        if 0 <= i < len(local) and roles[i] == "jamb":
            jamb = local[i]
            top = jamb.end if i < first else jamb.start
            key = "end" if i < first else "start"
            side[0], se[0] = top[0], _vec_se(jamb.stderr, key)[0] + floor
    tangent = [np.sqrt(2 * z * sigma * _bend_radius(p)) for p in (merged[0], merged[-1])]
    h_s = 0.5 * (left[1] + right[1])
    se_h = 0.5 * np.hypot(se_l[1], se_r[1])
    slack_h = 0.5 * np.hypot(*tangent)
    apex = max((_top(p) for p in merged), key=lambda q: q[1])
    span = float(right[0] - left[0])
    se_span = float(np.hypot(se_l[0], se_r[0]))
    back = lambda q: _rotate(Line(q, q), inv).start.tolist()  # noqa: E731
    base.update(span=span, rise=float(apex[1] - h_s), springings=[back(left), back(right)],
                apex=back(apex))
    if abs(left[1] - right[1]) > z * np.hypot(se_l[1], se_r[1]) + np.hypot(*tangent):
        return _unknown(f"the springings are not level (heights differ by "
                        f"{abs(left[1] - right[1]):.4g}, beyond {z:g} standard errors "
                        f"{np.hypot(se_l[1], se_r[1]):.2g} and the tangent-joint slack "
                        f"{np.hypot(*tangent):.2g}): a rampant arch?", base)
    if span <= 0:
        return _unknown("the springings do not span an opening", base)
    kind, notes, extra = _type(merged, h_s, se_h + slack_h / z, span, se_span, z, floor)
    if kind is None:
        return _unknown(notes[0], base)
    data = {**base, **extra, "type": kind}
    text = (f"{kind.replace('_', ' ')} arch: {_EXPLAIN[kind]}; span {span:.4g}, rise "
            f"{data['rise']:.4g}" + "".join(f"; {n}" for n in notes)
            + f". Fitted within {rms:.3g} RMS of the points (σ̂ {sigma:.3g}); 'up' "
            f"{how}; tests at {z:g} standard errors.")
    data["explanation"] = text
    return ArchAnalysis(data, text, [_rotate(p, inv) for p in merged])


def _is_floor(p: Piece, roles: list[str], k: int, side: str) -> bool:
    """A level line (within 10°, arch frame) right after a jamb, from its foot: the
    floor joining the jambs, below the springings."""
    before = k + 1 if side == "start" else k - 1
    if not (isinstance(p, Line) and 0 <= before < len(roles) and roles[before] == "jamb"):
        return False
    d = p.end - p.start
    return bool(abs(d[1]) <= np.tan(np.radians(10.0)) * abs(d[0]))


def _scaled(se: Mapping[str, Any], k: float) -> dict[str, Any]:
    return {key: (np.asarray(v, dtype=np.float64) * k).tolist() for key, v in se.items()}


def _bend_radius(p: Piece) -> float:
    """The radius of curvature at a piece's end (the larger ellipse axis)."""
    return float(p.radius if isinstance(p, Arc) else max(p.a, p.b))


def _radius_se(p: Arc, floor: float) -> float:
    return float(p.stderr.get("radius", 0.0)) + floor


def _centre_height(p: Arc | EllipseArc, h_s: float, se_h: float, floor: float
                   ) -> tuple[float, float]:
    return float(p.centre[1] - h_s), float(np.hypot(_vec_se(p.stderr, "centre")[1], se_h)
                                           + floor)


def _type(arch: list[Piece], h_s: float, se_h: float, span: float, se_span: float,
          z: float, floor: float) -> tuple[str | None, list[str], dict[str, Any]]:
    """(type or None, notes — the reason when None —, extra data) of a run of curved
    pieces, left to right, in the arch frame."""
    kinds = [p.kind for p in arch]
    notes: list[str] = []
    if kinds == ["ellipse"]:
        e = arch[0]
        dy, se = _centre_height(e, h_s, se_h, floor)
        if abs(dy) > z * se:
            notes.append(f"its centre is {dy:+.3g} from the springing line")
        return "elliptical", notes, {"axes": [e.a, e.b]}
    if any(k != "arc" for k in kinds):
        return None, [f"pieces {'+'.join(kinds)} form no classical arch"], {}
    radii = [p.radius for p in arch]
    heights = [_centre_height(p, h_s, se_h, floor) for p in arch]

    def equal(i: int, j: int) -> bool:
        return abs(radii[i] - radii[j]) <= z * np.hypot(_radius_se(arch[i], floor),
                                                       _radius_se(arch[j], floor))

    def on_line(idx: Sequence[int]) -> None:
        off = [i for i in idx if abs(heights[i][0]) > z * heights[i][1]]
        if off:
            notes.append("centre(s) " + ", ".join(f"{heights[i][0]:+.3g}" for i in off)
                         + " off the springing line")

    extra = {"radii": radii, "centre_heights": [h for h, _ in heights]}
    if len(arch) == 1:
        dy, se = heights[0]
        gap = 2 * radii[0] - span  # 0: the arc is as wide as the opening (a half circle)
        se_gap = float(np.hypot(2 * _radius_se(arch[0], floor), se_span))
        if abs(gap) <= z * se_gap:
            kind = "semicircular"
        else:
            kind = "segmental" if dy < 0 else "horseshoe"
        notes.append(f"radius {radii[0]:.4g}, diameter − span {gap:+.3g} ± {se_gap:.2g}, "
                     f"centre {dy:+.3g} from the springing line")
        return kind, notes, extra
    if len(arch) == 2:
        q = 0.5 * (radii[0] + radii[1]) / span
        se_q = float(np.hypot(0.5 * np.hypot(_radius_se(arch[0], floor),
                                         _radius_se(arch[1], floor)), q * se_span) / span)
        kind = ("pointed_equilateral" if abs(q - 1) <= z * se_q
                else "pointed_lancet" if q > 1 else "pointed_drop")
        if not equal(0, 1):
            notes.append(f"unequal radii {radii[0]:.4g} and {radii[1]:.4g}")
            extra["symmetric"] = False
        on_line([0, 1])
        notes.append(f"radius/span {q:.3f} ± {se_q:.2g}")
        return kind, notes, {**extra, "radius_to_span": q}
    turn = [np.sign(p.sweep) for p in arch]
    if len(arch) == 3 and turn[0] == turn[1] == turn[2]:
        if not equal(0, 2):
            notes.append(f"unequal haunch radii {radii[0]:.4g} and {radii[2]:.4g}")
            extra["symmetric"] = False
        if radii[1] <= max(radii[0], radii[2]):
            return None, ["three arcs whose crown arc is not the flattest"], {}
        on_line([0, 2])
        notes.append(f"haunch radius {radii[0]:.4g}, crown radius {radii[1]:.4g}")
        return "three_centred", notes, extra
    if len(arch) == 4:
        if not (equal(0, 3) and equal(1, 2)):
            notes.append("left and right radii differ")
            extra["symmetric"] = False
        on_line([0, 3])
        if turn[1] == turn[2] != turn[0] == turn[3]:
            notes.append(f"convex radius {radii[0]:.4g}, concave radius {radii[1]:.4g}")
            return "ogee", notes, extra
        if turn[0] == turn[1] == turn[2] == turn[3] and radii[1] > radii[0]:
            notes.append(f"haunch radius {radii[0]:.4g}, upper radius {radii[1]:.4g}")
            return "four_centred", notes, extra
    return None, [f"{len(arch)} arcs (radii {', '.join(f'{r:.4g}' for r in radii)}) form "
                  f"no classical arch"], {}
