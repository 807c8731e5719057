"""Every method chain and the automatic choice, scored on clouds with known curves.

This is how the comparison tables of ``docs/results.md`` are made (``python
benchmarks/bench_auto.py``), and how a user can check the choice on their own labelled
clouds: give :func:`compare_methods` any iterable of objects with ``kind``, ``label``,
``points`` and ``reference`` (e.g. :mod:`curveflow.nodes.synth.suites`).
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from typing import Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from curveflow.graph.errors import UserError
from curveflow.nodes.analyze.chains import CHAINS, ORDERED, PRIMITIVES, run_chain
from curveflow.nodes.analyze.cloud import analyze_cloud
from curveflow.nodes.analyze.select import choose_chain
from curveflow.nodes.evaluate.deviation import deviation
from curveflow.nodes.geometry import length
from curveflow.nodes.types import Curve

__all__ = ["SPLINE_CHAINS", "compare_goals", "compare_methods", "score", "summarise",
           "topology"]

# the paper's method chains; ORDERED only runs on sections flagged ordered (the comparison
# runs it where auto.fit chooses it)
SPLINE_CHAINS = tuple(c for c in CHAINS if c not in (PRIMITIVES, ORDERED))


def score(curves: list[Any], cloud: Any) -> tuple[float, float]:
    """(d%, coverage %) of ``curves`` against ``cloud.reference`` (400 samples a curve)."""
    lines = [c.sample(400) for c in curves]
    d = deviation(np.vstack(lines), list(cloud.reference.branches), cloud.points.xyz, lines)
    return float(d["d_percent"]), float(d["coverage_percent"])


def compare_methods(clouds: Iterable[Any], goal: str = "accurate",
                    chains: Iterable[str] = SPLINE_CHAINS) -> list[dict[str, Any]]:
    """Run every chain and the automatic choice on each cloud.

    Returns one record per (cloud, chain) with ``kind``, ``label``, ``chain`` (a chain
    name or ``"auto"``), ``d_percent``, ``coverage_percent``, ``seconds``, ``error``. A
    chain that refuses the cloud (e.g. "no branch found") scores 0 / 0 with the message
    in ``error``. The auto
    record reuses the run of the chain it chose (same seed, identical output) and adds
    the analysis time.
    """
    rows = []
    chains = tuple(chains)
    for c in clouds:
        t0 = time.perf_counter()
        a = analyze_cloud(c.points.xyz, stored_ordered=c.points.ordered)
        chosen = choose_chain(a, goal)[0]
        t_an = time.perf_counter() - t0
        got = {}
        for ch in dict.fromkeys((*chains, chosen)):
            t = time.perf_counter()
            error = ""
            try:
                d, cov = score(run_chain(c.points, ch, a)[0], c)
            except UserError as exc:
                d, cov, error = 0.0, 0.0, str(exc)
            got[ch] = (d, cov, time.perf_counter() - t)
            if ch in chains:
                rows.append({"kind": c.kind, "label": c.label, "chain": ch, "d_percent": d,
                             "coverage_percent": cov, "seconds": got[ch][2], "error": error})
        d, cov, s = got[chosen]
        rows.append({"kind": c.kind, "label": c.label, "chain": "auto", "chosen": chosen,
                     "d_percent": d, "coverage_percent": cov, "seconds": s + t_an})
    return rows


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean d%, coverage and seconds per (kind, chain); per kind the best fixed chain by
    mean d%; the overall mean per chain."""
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


def topology(curves: list[Curve], tol: float) -> tuple[int, int, int]:
    """(junctions, free ends, closed loops) of fitted curves: the ends of the open curves
    at least ``tol`` long are grouped when within ``tol``; a group of one is a free end,
    of three or more a junction (two: a corner or a joint, no topology). Shorter pieces
    (a spline split at a corner next to its end) carry no topology."""
    long = [c for c in curves if c.closed or length(c.sample(50)) >= tol]
    ends = np.array([p for c in long if not c.closed
                     for p in (c.evaluate(np.array([c.domain[0]]))[0],
                               c.evaluate(np.array([c.domain[1]]))[0])])
    loops = sum(bool(c.closed) for c in long)
    if not len(ends):
        return 0, 0, loops
    pairs = cKDTree(ends).query_pairs(tol, output_type="ndarray")
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(ends),) * 2)
    _, label = connected_components(g, directed=False)
    size = np.bincount(label)
    return int((size >= 3).sum()), int((size == 1).sum()), loops


def _radius(a: Any) -> float:
    """The neighbourhood radius R of the analysis ``a``; for a section only its stored
    order shows as a curve (no curve scale), 5 σ̂ of the order (R is 4.3–7 σ̂ at the
    curve scale)."""
    if a.scale is not None and a.scale.radius is not None:
        return float(a.scale.radius)
    return 5.0 * float(a.along_order.sigma)


def compare_goals(clouds: Iterable[Any], goals: Iterable[str] = ("sketch", "accurate")
                  ) -> list[dict[str, Any]]:
    """Run auto.fit's choice for every goal on each cloud, as ``curveflow fit`` would.

    Returns one record per (cloud, goal): ``kind``, ``label``, ``goal``, ``chain``,
    ``d_percent``, ``coverage_percent``, ``seconds`` (analysis and chain) and
    ``topology`` (:func:`topology` of the curves, ends grouped within 2 R).
    """
    rows = []
    for c in clouds:
        for goal in goals:
            t0 = time.perf_counter()
            a = analyze_cloud(c.points.xyz, stored_ordered=c.points.ordered)
            chain = choose_chain(a, goal)[0]
            curves = run_chain(c.points, chain, a, goal=goal)[0]
            seconds = time.perf_counter() - t0
            d, cov = score(curves, c)
            rows.append({"kind": c.kind, "label": c.label, "goal": goal, "chain": chain,
                         "d_percent": d, "coverage_percent": cov, "seconds": seconds,
                         "topology": topology(curves, 2.0 * _radius(a))})
    return rows
