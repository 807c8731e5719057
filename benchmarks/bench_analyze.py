"""Confusion matrix of ``analyze.cloud``'s distribution type on the fixed-seed suites.

Run: ``python benchmarks/bench_analyze.py [--first-seed S] [--shapes]`` — prints Markdown
confusion matrices for the classification suite (72 clouds, the one the test asserts
≥ 90 % on) and the harder held-out suite (108 clouds, σ up to 0.03, up to 5 % outliers,
n 400–5000). ``--first-seed S``: both suites drawn from seeds S … (the classification
suite) and S + 1000 … (the hard one) instead of the published ones; ``--shapes``: every
cloud around a shape of its own type's family (``synth_cloud``'s ``shape_seed``), not the
type's one published shape the thresholds were set on.
"""

from __future__ import annotations

import argparse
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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--first-seed", type=int, default=None)
    ap.add_argument("--shapes", action="store_true")
    args = ap.parse_args()
    s0 = args.first_seed
    how = ("the published seeds" if s0 is None else f"seeds from {s0}") + \
        (", fresh shapes" if args.shapes else ", the published shapes")
    print(f"analyze.cloud's distribution type on {how}")
    first = ({}, {}) if s0 is None else ({"seed0": s0}, {"seed0": s0 + 1000})
    show("classification suite", classification_suite(**first[0], shapes=args.shapes))
    show("hard suite", hard_suite(**first[1], shapes=args.shapes))


if __name__ == "__main__":
    main()
