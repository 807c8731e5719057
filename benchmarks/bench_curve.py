"""Curve attributes and extrapolation: accuracy against closed forms, with peers.

Run: python benchmarks/bench_curve.py

1. curve.attributes on the twisted cubic (t, t², t³) (κ, τ known in closed form) and the
   parabola y = x² (arc length known): ours (exact derivatives) beside the usual
   finite-difference estimate from the same 1,001 samples (``np.gradient``, second
   order) and SciPy's ``quad`` for the arc length.
2. curve.extend on clean circular arcs and helices of random size, both ends: the
   largest radius / centre error of the added parts, beside SciPy's own extrapolation
   (``BSpline(..., extrapolate=True)``: the last polynomial piece continued) over the
   same parameter range.
3. Wall times (median of 5; noisy when the machine is busy).
"""

from __future__ import annotations

import time

import numpy as np
from scipy.integrate import quad
from scipy.interpolate import BSpline, make_interp_spline

from curveflow.nodes.curve.differential import arc_length_at, curve_attributes
from curveflow.nodes.curve.extend import extend_curve
from curveflow.nodes.types import Curve

RUNS = 5


def _twisted() -> Curve:
    ctrl = np.array([[0, 0, 0], [1 / 3, 0, 0], [2 / 3, 1 / 3, 0], [1, 1, 1]])
    return Curve(np.r_[np.zeros(4), np.ones(4)], ctrl, 3)


def _finite_differences(x: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d1 = np.gradient(x, t, axis=0, edge_order=2)
    d2 = np.gradient(d1, t, axis=0, edge_order=2)
    d3 = np.gradient(d2, t, axis=0, edge_order=2)
    cr = np.cross(d1, d2)
    k = np.linalg.norm(cr, axis=1) / np.linalg.norm(d1, axis=1) ** 3
    return k, np.sum(cr * d3, axis=1) / np.sum(cr * cr, axis=1)


def attributes() -> None:
    t = np.linspace(0, 1, 1001)
    curve = _twisted()
    at = curve_attributes(curve, t)
    cross2 = 36 * t**4 + 36 * t**2 + 4
    k_true = np.sqrt(cross2) / (1 + 4 * t**2 + 9 * t**4) ** 1.5
    tau_true = 12 / cross2
    k_fd, tau_fd = _finite_differences(curve.evaluate(t), t)
    print("twisted cubic (t, t², t³), 1,001 samples: largest relative error")
    print(f"  {'':<28} {'kappa':>9} {'tau':>9}")
    for name, k, tau in (("curve.attributes (exact)", at.curvature, at.torsion),
                         ("np.gradient on the samples", k_fd, tau_fd)):
        print(f"  {name:<28} {np.abs(k / k_true - 1).max():9.2e} "
              f"{np.abs(tau / tau_true - 1).max():9.2e}")
    par = Curve(np.r_[np.zeros(3), np.ones(3)], np.array([[0, 0], [0.5, 0], [1, 1]]), 2)
    x = np.linspace(0, 1, 1001)[1:]
    s_true = x * np.sqrt(1 + 4 * x**2) / 2 + np.arcsinh(2 * x) / 4
    ours = np.abs(arc_length_at(par, x) / s_true - 1).max()

    def speed(u: float) -> float:
        return float(np.linalg.norm(par.evaluate(np.array([u]), 1)))

    peer = max(abs(quad(speed, 0, v)[0] / s - 1) for v, s in zip(x[::100], s_true[::100]))
    print(f"parabola y = x² arc length: ours {ours:.2e}, scipy quad {peer:.2e} "
          "(largest relative error)")


def _clean(f, d2, t: np.ndarray) -> Curve:
    b = make_interp_spline(t, f(t), k=3, bc_type=([(2, d2(t[0]))], [(2, d2(t[-1]))]))
    return Curve(b.t, b.c, 3)


def _circle_fit(xy: np.ndarray) -> tuple[np.ndarray, float]:
    a = np.column_stack([2 * xy, np.ones(len(xy))])
    sol = np.linalg.lstsq(a, np.sum(xy**2, axis=1), rcond=None)[0]
    return sol[:2], float(np.sqrt(sol[2] + sol[:2] @ sol[:2]))


def extension() -> None:
    rng = np.random.default_rng(7)
    ours_r = ours_c = peer_r = 0.0
    times = []
    for _ in range(6):
        r, c0 = rng.uniform(0.3, 5), rng.uniform(-3, 3, 2)
        t0, span = rng.uniform(0, 6), rng.uniform(0.3, 2.5)

        def f(t, r=r, c0=c0):
            return c0 + r * np.column_stack([np.cos(t), np.sin(t)])

        def d2(t, r=r):
            return -r * np.array([np.cos(t), np.sin(t)])

        curve = _clean(f, d2, np.linspace(t0, t0 + span, 400))
        length = rng.uniform(0.2, 1.0) * r * span
        t1 = time.perf_counter()
        out = extend_curve(curve, start=length, end=length)
        times.append(time.perf_counter() - t1)
        poly = BSpline(curve.knots, curve.control, 3, extrapolate=True)
        for lo, hi in out.inferred:
            u = np.linspace(lo, hi, 3000)
            centre, radius = _circle_fit(out.evaluate(u))
            ours_r = max(ours_r, abs(radius / r - 1))
            ours_c = max(ours_c, float(np.linalg.norm(centre - c0)) / r)
            peer_r = max(peer_r, float(np.abs(np.linalg.norm(poly(u) - c0, axis=1) / r - 1)
                                       .max()))
    print("6 random clean arcs, both ends extended by 0.2–1 × the arc length:")
    print(f"  curve.extend: radius within {ours_r:.2e} R, centre within {ours_c:.2e} R; "
          f"median {np.median(times):.3f} s per curve")
    print(f"  scipy BSpline extrapolate=True over the same range: distance from the "
          f"circle up to {peer_r:.2e} R")
    hr, hc = 1.2, 0.3
    helix = _clean(lambda t: np.column_stack([hr * np.cos(t), hr * np.sin(t), hc * t]),
                   lambda t: np.array([-hr * np.cos(t), -hr * np.sin(t), 0.0]),
                   np.linspace(0, 3, 600))
    out = extend_curve(helix, start=1.0, end=2.0)
    worst = max(float(np.abs(np.hypot(*out.evaluate(np.linspace(lo, hi, 2000))[:, :2].T)
                             - hr).max()) for lo, hi in out.inferred)
    print(f"helix r = 1.2, c = 0.3 extended by 1 and 2: radius within {worst:.2e} "
          f"(the interpolant's own end torsion is good to ~3e-5)")


def timing() -> None:
    rng = np.random.default_rng(0)
    ctrl = np.cumsum(rng.normal(0, 0.1, (300, 3)), axis=0)
    knots = np.r_[np.zeros(3), np.linspace(0, 1, 298), np.ones(3)]
    curve = Curve(knots, ctrl, 3)
    u = np.linspace(0, 1, 10_000)
    times = []
    for _ in range(RUNS):
        t0 = time.perf_counter()
        curve_attributes(curve, u)
        times.append(time.perf_counter() - t0)
    print(f"curve_attributes, 300 control points, 10,000 samples: median "
          f"{np.median(times) * 1e3:.1f} ms")


def main() -> None:
    attributes()
    extension()
    timing()


if __name__ == "__main__":
    main()
