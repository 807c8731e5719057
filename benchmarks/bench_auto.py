"""Automatic method choice vs every fixed chain on the fixed-seed comparison suite.

Run: ``python benchmarks/bench_auto.py [--n 800]`` — prints a Markdown table
(type × {each chain, auto}: mean d% / coverage % / seconds per cloud) and, per type,
the best fixed chain chosen with hindsight.
"""

from __future__ import annotations

import argparse

from curveflow.nodes.analyze.compare import compare_methods, summarise
from curveflow.nodes.synth.suites import comparison_suite


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=800)
    args = ap.parse_args()
    s = summarise(compare_methods(comparison_suite(args.n)))
    chains = s["chains"]
    print("| type | " + " | ".join(chains) + " | best fixed |")
    print("|---|" + "---|" * (len(chains) + 1))
    for k in s["kinds"]:
        cells = [f"{s['mean'][(k, ch)][0]:.1f} / {s['mean'][(k, ch)][1]:.1f} / "
                 f"{s['mean'][(k, ch)][2]:.2f}s" for ch in chains]
        print(f"| {k} | " + " | ".join(cells) + f" | {s['best'][k]} |")
    print("| **mean d%** | " + " | ".join(f"**{s['overall'][ch]:.1f}**" for ch in chains)
          + " | |")


if __name__ == "__main__":
    main()
