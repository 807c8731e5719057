"""The arch report of section points: every arch model of :mod:`~curveflow.nodes.arch.
models` fitted, the best by BIC named, its numbers with their standard errors.

The report has the schema of :func:`~curveflow.nodes.arch.classify.analyze_arch` (the
rules that read an exact chain of pieces): ``type``, ``span``, ``rise``,
``springings``, ``apex``, ``pieces`` (jambs and arch pieces, each with its ``role`` and
``stderr``), ``arch_pieces``, ``radii``, ``centre_heights``, ``residual_rms``,
``sigma``, ``up``, ``up_from``, ``explanation`` (``reason`` when unknown), ``floor``
(when the section has one: :mod:`~curveflow.nodes.arch.floor`; its points are left
out of the fit, its line is among the pieces with the role ``floor``), plus
``stderr`` (of span, rise, springings, apex), ``tilt`` (degrees between the fitted up
and the given or estimated one) and ``models`` (each model's BIC, ΔBIC to the best,
RMS and parameters).

Type of the winning model: ``circle`` is *segmental* when its rise is below the
half-span and *horseshoe* above it (a rise equal to it within the noise is the
``semicircular`` model, which has one parameter fewer and wins the BIC then);
``pointed`` is *equilateral* when |ρ/span − 1| ≤ z·se(ρ/span), else *lancet* (> 1) or
*drop* (< 1).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from curveflow.nodes.arch.classify import _EXPLAIN, ArchAnalysis
from curveflow.nodes.arch.floor import split_floor
from curveflow.nodes.arch.models import (
    MISFIT_RMS,
    MISFIT_SHARE,
    TRUNCATE,
    FittedModel,
    chord_up,
    derived_stderr,
    fit_arch,
    jamb_rays,
    placed,
    to_local,
)
from curveflow.nodes.primitives.pieces import Arc, EllipseArc, Line, Piece

__all__ = ["arch_report"]

_JAMB_MIN_POINTS = 5


def _type(fit: FittedModel, z: float) -> tuple[str, str]:
    """(arch type, the numbers that decided it)."""
    name, p = fit.model.name, fit.p
    if name == "circle":
        return ("segmental" if p[4] < 1 else "horseshoe"), f"rise/half-span {p[4]:.4g}"
    if name == "pointed":
        q, se = float(p[4]), float(np.sqrt(max(fit.cov[4, 4], 0.0)))
        kind = ("pointed_equilateral" if abs(q - 1) <= z * se
                else "pointed_lancet" if q > 1 else "pointed_drop")
        return kind, f"radius/span {q:.4f} ± {se:.2g}"
    return name, ""


def _apex_local(pieces: list[Piece]) -> np.ndarray:
    pts = np.vstack([pc.point(np.linspace(0.0, 1.0, 2001)) for pc in pieces])
    return pts[int(np.argmax(pts[:, 1]))]


def _numbers(fit: FittedModel, p: np.ndarray) -> np.ndarray:
    """Springings (2×2), apex (2), span, rise — in the plane — as one vector."""
    w = float(p[3])
    local = fit.local(p)
    apex = _apex_local(local)
    rot = np.array([[np.cos(p[2]), -np.sin(p[2])], [np.sin(p[2]), np.cos(p[2])]])
    pts = np.array([[-w, 0.0], [w, 0.0], apex]) @ rot.T + p[:2]
    return np.r_[pts.ravel(), 2 * w, apex[1]]


def _piece_numbers(pc: Piece) -> np.ndarray:
    if isinstance(pc, Arc):
        return np.r_[pc.centre, pc.radius]
    return np.r_[pc.centre, pc.a, pc.b]


def _with_stderr(fit: FittedModel) -> list[Piece]:
    """The arch pieces in the plane, each with the standard errors of its centre and
    radius (arcs) or axes (ellipses)."""
    out = []
    for i, pc in enumerate(fit.world()):
        se = derived_stderr(fit, lambda q, i=i: _piece_numbers(fit.world(q)[i]))
        if isinstance(pc, Arc):
            out.append(Arc(pc.centre, pc.radius, pc.start_angle, pc.sweep,
                           {"centre": se[:2].tolist(), "radius": float(se[2])}))
        else:
            out.append(EllipseArc(pc.centre, pc.a, pc.b, pc.rotation, pc.start_param,
                                  pc.sweep, {"centre": se[:2].tolist(),
                                             "axes": se[2:].tolist()}))
    return out


def _jambs(fit: FittedModel, x: np.ndarray, sigma: float) -> list[Line | None]:
    """The left and right jambs (upwards on the left, downwards on the right) as
    lines from the springing to the lowest point the ray explains best, or None where
    fewer than 5 points lie on a ray."""
    q = to_local(x, fit.p)
    w = float(fit.p[3])
    rays = jamb_rays(w, 10.0 * float(np.ptp(q, axis=0).max()))
    d_arch = np.min([pc.foot(q)[1] for pc in fit.local()], axis=0)
    out: list[Line | None] = []
    for side, ray in zip((-1, 1), rays):
        d = ray.foot(q)[1]
        on = (d <= TRUNCATE * sigma) & (d < d_arch) & (q[:, 1] < 0)
        if on.sum() < _JAMB_MIN_POINTS:
            out.append(None)
            continue
        top, bottom = np.array([side * w, 0.0]), np.array([side * w, float(q[on, 1].min())])
        a, b = (bottom, top) if side < 0 else (top, bottom)
        out.append(placed(Line(a, b), fit.p[:2], float(fit.p[2])))
    return out


def _models_table(fits: list[FittedModel]) -> list[dict[str, Any]]:
    best = fits[0].bic
    return [{"model": f.model.name, "bic": f.bic, "delta_bic": f.bic - best, "rms": f.rms,
             "beyond_4_sigma": f.outside, "stray_length": f.stray, "k": f.model.k,
             "refined": bool(np.isfinite(f.cov).all()),
             "parameters": dict(zip(("t_x", "t_y", "tilt", "half_span", *f.model.shape),
                                    f.p.tolist()))} for f in fits]


def arch_report(x: np.ndarray, sigma: float, up: np.ndarray | None = None,
                up_from: str | None = None, z: float = 3.0, seed: int = 0) -> ArchAnalysis:
    """The arch report of ordered section points x (n, 2) with noise σ̂ (module
    docstring). ``up``: the plane's up direction (None: from the section's ends);
    ``up_from`` says where it came from."""
    x, floor = split_floor(x, sigma, chord_up(x) if up is None else up)
    fits = fit_arch(x, sigma, up, seed)
    best = fits[0]
    p = best.p
    how = up_from if up is not None and up_from else \
        "perpendicular to the chord between the section's ends"
    fitted_up = np.array([-np.sin(p[2]), np.cos(p[2])])
    ref_up = fitted_up if up is None else np.asarray(up, dtype=np.float64)
    tilt = float(np.degrees(np.arctan2(ref_up[0] * fitted_up[1] - ref_up[1] * fitted_up[0],
                                       ref_up @ fitted_up)))
    nums = _numbers(best, p)
    se = derived_stderr(best, lambda q: _numbers(best, q))
    arch = _with_stderr(best)
    left, right = _jambs(best, x, sigma)
    # a jamb's top is its springing (the bottom is where the points stop, not a parameter)
    if left:
        left = Line(left.start, left.end, {"end": se[0:2].tolist()})
    if right:
        right = Line(right.start, right.end, {"start": se[2:4].tolist()})
    jambs = (left, right)
    pieces = ([{**left.to_json(), "role": "jamb"}] if left else []) \
        + [{**pc.to_json(), "role": "arch"} for pc in arch] \
        + ([{**right.to_json(), "role": "jamb"}] if right else []) \
        + ([{**floor.to_json(), "role": "floor"}] if floor else [])
    local = best.local()
    data: dict[str, Any] = {
        "span": float(nums[6]), "rise": float(nums[7]),
        "springings": [nums[0:2].tolist(), nums[2:4].tolist()], "apex": nums[4:6].tolist(),
        "stderr": {"span": float(se[6]), "rise": float(se[7]),
                   "springings": [se[0:2].tolist(), se[2:4].tolist()],
                   "apex": se[4:6].tolist()},
        "pieces": pieces, "arch_pieces": [pc.to_json() for pc in arch],
        "radii": [pc.radius for pc in local if isinstance(pc, Arc)],
        "centre_heights": [float(pc.centre[1]) for pc in local],
        "residual_rms": best.rms, "sigma": float(sigma), "up": fitted_up.tolist(),
        "up_from": how, "tilt": tilt, "symmetric": True, "models": _models_table(fits)}
    if floor:
        data["floor"] = floor.to_json()
    if best.model.name == "elliptical":
        data["axes"] = [local[0].a, local[0].b]
    if best.rms > MISFIT_RMS * sigma or best.outside > MISFIT_SHARE:
        reason = (f"no arch model explains the points within the noise: the best, "
                  f"{best.model.name}, leaves an RMS of {best.rms:.3g} ({best.rms / sigma:.2f} "
                  f"σ̂, σ̂ {sigma:.3g}) and {100 * best.outside:.1f} % of the points beyond "
                  f"{TRUNCATE:g} σ̂ (limits {MISFIT_RMS:g} σ̂ and {100 * MISFIT_SHARE:g} %): "
                  f"a rampant, deformed or composite arch?")
        data.update(type="unknown", reason=reason, explanation=f"Arch type unknown: {reason}.")
        return ArchAnalysis(data, data["explanation"], arch)
    kind, why = _type(best, z)
    if kind.startswith("pointed_"):
        data["radius_to_span"] = float(p[4])
    runner = fits[1] if len(fits) > 1 else None
    text = (f"{kind.replace('_', ' ')} arch: {_EXPLAIN[kind]}; span {data['span']:.4g} ± "
            f"{data['stderr']['span']:.2g}, rise {data['rise']:.4g} ± "
            f"{data['stderr']['rise']:.2g}" + (f"; {why}" if why else "")
            + f"; jambs: {sum(j is not None for j in jambs)}"
            + ("; a floor below the springings, left out" if floor else "")
            + ". Chosen by BIC among "
            f"{len(fits)} constrained arch models fitted to the points"
            + (f" (next: {runner.model.name}, ΔBIC {runner.bic - best.bic:.1f})"
               if runner else "")
            + f"; RMS {best.rms:.3g} of the points within {TRUNCATE:g} σ̂ "
            f"({100 * best.outside:.1f} % beyond), σ̂ {sigma:.3g}; 'up' {how}, fitted "
            f"tilt {tilt:+.2f}°.")
    data.update(type=kind, explanation=text)
    return ArchAnalysis(data, text, arch)
