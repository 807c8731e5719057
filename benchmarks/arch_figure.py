"""The README's arch report: analyze.arch on a synthetic segmental section (σ = 0.5 %
of the span, 3 % outliers, jambs), its report printed and drawn.

    python benchmarks/arch_figure.py docs/img/arch_report.png
"""

from __future__ import annotations

import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from curveflow.graph import REGISTRY
from curveflow.nodes.arch.synth import arch_sample
from curveflow.nodes.primitives.pieces import piece_from_json
from curveflow.nodes.types import Points


def main(path: str) -> None:
    s = arch_sample("segmental", n=1000, sigma=0.005, outliers=0.03, seed=7, span=1.0)
    spec = REGISTRY.get("analyze.arch")
    r = spec.run(spec.params(), section=Points(s.xyz, ordered=True))["report"]
    keep = ("type", "span", "rise", "springings", "apex", "residual_rms", "sigma")
    short = {k: r[k] for k in keep}
    short["pieces"] = [{k: p[k] for k in ("kind", "role", "centre", "radius", "stderr")
                        if k in p} for p in r["pieces"]]
    print(json.dumps(short, indent=1, default=float))
    print(r["explanation"])
    fig, ax = plt.subplots(figsize=(7, 6), dpi=110)
    ax.plot(*s.xyz.T, ".", ms=2, color="0.6", label="section points")
    colours = {"arch": "tab:red", "jamb": "tab:blue", "other": "tab:green"}
    for p in r["pieces"]:
        piece = piece_from_json(p)
        ax.plot(*piece.point(np.linspace(0, 1, 200)).T, lw=2.5, color=colours[p["role"]])
        if p["kind"] == "arc" and p["role"] == "arch":
            c = p["centre"]
            ax.plot(*c, "+", ms=12, color="tab:red")
            ax.annotate(f"centre ({c[0]:.3f}, {c[1]:.3f})\nr = {p['radius']:.4f} "
                        f"± {p['stderr']['radius']:.1g}", c, xytext=(10, 10),
                        textcoords="offset points", fontsize=9)
    sp = np.array(r["springings"])
    ax.plot(*sp.T, "--", color="k", lw=1, label=f"springing line, span {r['span']:.3f}")
    ax.plot(*r["apex"], "^", color="k", ms=8, label=f"apex, rise {r['rise']:.3f}")
    ax.plot([], [], color="tab:red", lw=2.5, label="arch (arc)")
    ax.plot([], [], color="tab:blue", lw=2.5, label="jambs (lines)")
    ax.set_aspect("equal")
    ax.set_title(f"analyze.arch: {r['type']} arch", fontsize=12)
    ax.legend(loc="lower center", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "docs/img/arch_report.png")
