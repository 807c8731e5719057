"""The fixed-seed suite of synthetic clouds used to measure the classifier and the
automatic method choice (tests/test_analyze.py, benchmarks/bench_analyze.py,
benchmarks/bench_auto.py)."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

from curveflow.nodes.synth.clouds import KINDS, synth_cloud
from curveflow.nodes.types import Points, Skeleton

__all__ = ["SuiteCloud", "classification_suite", "compare_methods", "comparison_suite",
           "hard_suite", "summarise"]


@dataclass(frozen=True)
class SuiteCloud:
    kind: str
    dim: int
    noise: float
    n: int
    outliers: float
    seed: int
    points: Points
    reference: Skeleton

    @property
    def label(self) -> str:
        return f"{self.kind}/{self.dim}D/σ={self.noise}/n={self.n}/out={self.outliers}"


def _clouds(noises, sizes, seed0: int) -> Iterator[SuiteCloud]:
    i = 0
    for kind in KINDS:
        for dim in (2, 3):
            for noise in noises:
                for n, out in sizes:
                    pts, ref = synth_cloud(kind, dim=dim, n=n, noise=noise, outliers=out,
                                           seed=seed0 + i)
                    yield SuiteCloud(kind, dim, noise, n, out, seed0 + i, pts, ref)
                    i += 1


def classification_suite() -> Iterator[SuiteCloud]:
    """72 clouds: 6 kinds × 2D/3D × σ ∈ {0.005, 0.01, 0.02} × (n = 800 clean,
    n = 2500 with 2 % outliers); seeds 0–71."""
    return _clouds((0.005, 0.01, 0.02), ((800, 0.0), (2500, 0.02)), 0)


def hard_suite() -> Iterator[SuiteCloud]:
    """108 clouds: σ ∈ {0.003, 0.01, 0.03} × (400 clean, 1500 with 5 % outliers,
    5000 with 1 %); seeds 1000–1107 (not used to tune the thresholds)."""
    return _clouds((0.003, 0.01, 0.03), ((400, 0.0), (1500, 0.05), (5000, 0.01)), 1000)


def comparison_suite(n: int = 800) -> Iterator[SuiteCloud]:
    """24 clouds for the method comparison: 6 kinds × 2D/3D × σ ∈ {0.005, 0.02}."""
    return _clouds((0.005, 0.02), ((n, 0.0),), 500)


def _score(curves, cloud: SuiteCloud) -> tuple[float, float]:
    import numpy as np

    from curveflow.nodes.evaluate.deviation import deviation

    lines = [c.sample(400) for c in curves]
    d = deviation(np.vstack(lines), list(cloud.reference.branches), cloud.points.xyz, lines)
    return float(d["d_percent"]), float(d["coverage_percent"])


def compare_methods(clouds, goal: str = "accurate") -> list[dict]:
    """Run every chain and the automatic choice on each cloud.

    Returns one record per (cloud, chain) with ``kind``, ``label``, ``chain`` (a chain
    name or ``"auto"``), ``d_percent``, ``coverage_percent``, ``seconds``. A chain that
    fails scores 0 / 0 (no usable result). The auto record reuses the run of the chain
    it chose (same seed, identical output) and adds the analysis time.
    """
    import time

    from curveflow.nodes.analyze.cloud import analyze_cloud
    from curveflow.nodes.analyze.select import CHAINS, choose_chain, run_chain

    rows = []
    for c in clouds:
        t0 = time.perf_counter()
        a = analyze_cloud(c.points.xyz, stored_ordered=c.points.ordered)
        chosen = choose_chain(a.data, goal)[0]
        t_an = time.perf_counter() - t0
        got = {}
        for ch in CHAINS:
            t = time.perf_counter()
            try:
                d, cov = _score(run_chain(c.points, ch, a)[0], c)
            except ValueError:
                d, cov = 0.0, 0.0
            got[ch] = (d, cov, time.perf_counter() - t)
            rows.append({"kind": c.kind, "label": c.label, "chain": ch, "d_percent": d,
                         "coverage_percent": cov, "seconds": got[ch][2]})
        d, cov, s = got[chosen]
        rows.append({"kind": c.kind, "label": c.label, "chain": "auto", "chosen": chosen,
                     "d_percent": d, "coverage_percent": cov, "seconds": s + t_an})
    return rows


def summarise(rows: list[dict]) -> dict:
    """Mean d%, coverage and seconds per (kind, chain); per kind the best fixed chain by
    mean d%; the overall mean per chain."""
    import numpy as np

    kinds = list(dict.fromkeys(r["kind"] for r in rows))
    chains = list(dict.fromkeys(r["chain"] for r in rows))
    mean = {}
    for k in kinds:
        for ch in chains:
            sel = [r for r in rows if r["kind"] == k and r["chain"] == ch]
            mean[(k, ch)] = tuple(float(np.mean([r[f] for r in sel])) for f in
                                  ("d_percent", "coverage_percent", "seconds"))
    best = {k: max((ch for ch in chains if ch != "auto"), key=lambda ch: mean[(k, ch)][0])
            for k in kinds}
    overall = {ch: float(np.mean([mean[(k, ch)][0] for k in kinds])) for ch in chains}
    return {"kinds": kinds, "chains": chains, "mean": mean, "best": best, "overall": overall}
