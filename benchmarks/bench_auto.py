"""Automatic method choice vs every fixed chain, and the goals against each other, on the
fixed-seed suites (curveflow.nodes.synth.suites).

Run: ``python benchmarks/bench_auto.py [--n 800]`` — prints a Markdown table (type ×
{each chain, auto}: mean d% / coverage % / seconds per cloud) and, per type, the best
fixed chain chosen with hindsight.

``python benchmarks/bench_auto.py --goals [--suite comparison|hard]`` — goal ``sketch``
against ``accurate`` (as ``curveflow fit`` runs them, analysis included): mean d%,
coverage, seconds per cloud and the share of clouds where sketch has the topology
(junctions, free ends, loops) of accurate.
"""

from __future__ import annotations

import argparse

import numpy as np

from curveflow.nodes.analyze.compare import compare_goals, compare_methods, summarise
from curveflow.nodes.synth.suites import comparison_suite, hard_suite


def chains_table(n: int) -> None:
    s = summarise(compare_methods(comparison_suite(n)))
    chains = s["chains"]
    print("| type | " + " | ".join(chains) + " | best fixed |")
    print("|---|" + "---|" * (len(chains) + 1))
    for k in s["kinds"]:
        cells = [f"{s['mean'][(k, ch)][0]:.1f} / {s['mean'][(k, ch)][1]:.1f} / "
                 f"{s['mean'][(k, ch)][2]:.2f}s" for ch in chains]
        print(f"| {k} | " + " | ".join(cells) + f" | {s['best'][k]} |")
    print("| **mean d%** | " + " | ".join(f"**{s['overall'][ch]:.1f}**" for ch in chains)
          + " | |")


def goals_table(clouds) -> None:
    rows = compare_goals(clouds, ("sketch", "accurate"))
    kinds = list(dict.fromkeys(r["kind"] for r in rows))
    print("| type | accurate d% / cov % / s | sketch d% / cov % / s | speed-up | "
          "same topology |")
    print("|---|---|---|---|---|")
    every = []
    for k in [*kinds, None]:
        acc = [r for r in rows if r["goal"] == "accurate" and k in (None, r["kind"])]
        sk = [r for r in rows if r["goal"] == "sketch" and k in (None, r["kind"])]
        same = np.mean([a["topology"] == b["topology"] for a, b in zip(acc, sk)])
        if k is None:
            every = [a["label"] for a, b in zip(acc, sk) if a["topology"] != b["topology"]]

        def cell(rs):
            return (f"{np.mean([r['d_percent'] for r in rs]):.1f} / "
                    f"{np.mean([r['coverage_percent'] for r in rs]):.1f} / "
                    f"{np.mean([r['seconds'] for r in rs]):.3f}")

        speed = np.sum([r["seconds"] for r in acc]) / np.sum([r["seconds"] for r in sk])
        print(f"| {k or '**all**'} | {cell(acc)} | {cell(sk)} | {speed:.2f}× | "
              f"{100 * same:.0f} % |")
    if every:
        print("\nTopology differs on: " + ", ".join(every))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=800)
    ap.add_argument("--goals", action="store_true", help="sketch against accurate")
    ap.add_argument("--suite", choices=["comparison", "hard"], default="comparison")
    args = ap.parse_args()
    if args.goals:
        goals_table(comparison_suite(args.n) if args.suite == "comparison" else hard_suite())
    else:
        chains_table(args.n)


if __name__ == "__main__":
    main()
