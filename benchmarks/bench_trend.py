"""Speed of the Trend method (paper §3.1.3) on large synthetic clouds.

Run: ``python benchmarks/bench_trend.py``. Prints points, seconds and the target for a
100 000-point and a 1 000 000-point branching 3D cloud (targets: 3 s and 30 s on a
2-core machine), plus the skeleton found and d% / coverage% against the true curve, and
the CPU seconds of the process (``time.process_time``, less sensitive to the load of a
shared machine than the wall time), then the same for the 10,000-point section of
``bench_serve.py`` (a noisy arch, σ = 5 mm on a 1 m span) at the radii its edits use.
"""

from __future__ import annotations

import time

import numpy as np

from curveflow.nodes.evaluate.deviation import deviation
from curveflow.nodes.methods.trend import trend_skeleton
from curveflow.nodes.synth.clouds import synth_cloud

TARGETS = {100_000: 3.0, 1_000_000: 30.0}


def main() -> None:
    print(f"{'points':>10} {'seconds':>8} {'cpu s':>7} {'target':>7}  result")
    for n, target in TARGETS.items():
        pts, ref = synth_cloud("branching", dim=3, n=n, noise=0.02, seed=0)
        c0, t0 = time.process_time(), time.perf_counter()
        res = trend_skeleton(pts.xyz)
        dt, cpu = time.perf_counter() - t0, time.process_time() - c0
        m = deviation(res.vertices(), list(ref.branches), pts.xyz[::max(1, n // 20000)],
                      list(res.branches))
        ok = "ok" if dt <= target else "SLOW"
        print(f"{n:>10,} {dt:>8.2f} {cpu:>7.2f} {target:>7.1f}  {ok}: "
              f"{len(res.branches)} branches, {len(res.junctions)} junction(s), "
              f"d%={m['d_percent']:.1f}, coverage%={m['coverage_percent']:.1f}")
    section()


def arch_section(n: int = 10_000) -> np.ndarray:
    """(n, 2) float64: a noisy semi-elliptic arch section (half axes 0.5 and 0.35, σ =
    5 mm), the cloud of bench_serve.py."""
    rng = np.random.default_rng(0)
    t = np.sort(rng.uniform(0.15, np.pi - 0.15, n))
    return np.column_stack([0.5 * np.cos(t), 0.35 * np.sin(t)]) + rng.normal(0, 0.005, (n, 2))


def section(repeat: int = 3) -> None:
    """Trend on bench_serve's 10,000-point section, radius 0.03–0.06 (best of
    ``repeat`` per radius; the median over the radii is printed)."""
    xy = arch_section()
    wall, cpu = [], []
    for r in np.linspace(0.03, 0.06, 7):
        best = (np.inf, np.inf)
        for _ in range(repeat):
            c0, t0 = time.process_time(), time.perf_counter()
            trend_skeleton(xy, radius=float(r))
            best = min(best, (time.perf_counter() - t0, time.process_time() - c0))
        wall.append(best[0])
        cpu.append(best[1])
    print(f"{len(xy):>10,} {np.median(wall):>8.3f} {np.median(cpu):>7.3f}       -  "
          "bench_serve's section, radius 0.03–0.06 (median of 7 radii, best of "
          f"{repeat})")


if __name__ == "__main__":
    main()
