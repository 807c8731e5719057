"""Confusion matrix of ``analyze.cloud``'s distribution type on the fixed-seed suites.

Run: ``python benchmarks/bench_analyze.py`` — prints Markdown confusion matrices for the
classification suite (72 clouds, the one the test asserts ≥ 90 % on) and the harder
held-out suite (108 clouds, σ up to 0.03, up to 5 % outliers, n 400–5000).
"""

from __future__ import annotations

import time

from curveflow.nodes.analyze.cloud import analyze_cloud
from curveflow.nodes.synth.clouds import KINDS
from curveflow.nodes.synth.suites import classification_suite, hard_suite


def confusion(clouds) -> tuple[dict, int, int, float]:
    m: dict = {}
    ok = tot = 0
    t0 = time.perf_counter()
    for c in clouds:
        got = analyze_cloud(c.points.xyz).data["distribution"] or "not_a_curve"
        m[(c.kind, got)] = m.get((c.kind, got), 0) + 1
        ok += got == c.kind
        tot += 1
    return m, ok, tot, time.perf_counter() - t0


def show(name: str, clouds) -> None:
    m, ok, tot, sec = confusion(clouds)
    cols = [*KINDS, "not_a_curve"]
    print(f"\n### {name}: {ok}/{tot} = {100 * ok / tot:.1f} % correct ({sec:.1f} s)\n")
    print("| true \\ found | " + " | ".join(cols) + " |")
    print("|---|" + "---|" * len(cols))
    for k in KINDS:
        print(f"| {k} | " + " | ".join(str(m.get((k, c), 0)) for c in cols) + " |")


if __name__ == "__main__":
    show("classification suite", classification_suite())
    show("hard suite", hard_suite())
