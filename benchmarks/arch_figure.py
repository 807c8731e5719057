"""The README's arch report: analyze.arch on a synthetic segmental section (σ = 0.5 %
of the span, 3 % outliers, jambs), its report printed and drawn, and its CAD drawing:
the section's exact curve (``analyze.arch``'s ``curves``) written by ``export.dxf``, read
back with ezdxf and drawn by ezdxf's own renderer (``ezdxf.addons.drawing``), each
entity labelled with what the file holds.

    python benchmarks/arch_figure.py docs/img/arch_report.png docs/img/arch_report_dxf.png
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


def main(path: str, dxf_path: str | None = None) -> None:
    s = arch_sample("segmental", n=1000, sigma=0.005, outliers=0.03, seed=7, span=1.0)
    spec = REGISTRY.get("analyze.arch")
    out = spec.run(spec.params(), section=Points(s.xyz, ordered=True))
    r = out["report"]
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
    if dxf_path:
        draw_dxf(out["curves"], dxf_path)


def draw_dxf(curves, path: str) -> None:
    """The DXF ``export.dxf`` writes for ``curves``, read back and drawn by ezdxf."""
    import tempfile

    import ezdxf
    from ezdxf.addons.drawing import Frontend, RenderContext
    from ezdxf.addons.drawing.config import BackgroundPolicy, ColorPolicy, Configuration
    from ezdxf.addons.drawing.matplotlib import MatplotlibBackend

    spec = REGISTRY.get("export.dxf")
    with tempfile.TemporaryDirectory() as tmp:
        dxf = f"{tmp}/arch.dxf"
        spec.run(spec.params(path=dxf, entities="spline"), curves=list(curves),
                 layers=["arch"] * len(curves))
        doc = ezdxf.readfile(dxf)
    msp = doc.modelspace()
    fig, ax = plt.subplots(figsize=(7, 6), dpi=110)
    config = Configuration(background_policy=BackgroundPolicy.WHITE,
                           color_policy=ColorPolicy.BLACK, min_lineweight=3.0)
    Frontend(RenderContext(doc), MatplotlibBackend(ax), config).draw_layout(msp)
    for e in msp:
        if e.dxftype() == "ARC":
            c, r = np.asarray(e.dxf.center)[:2], e.dxf.radius
            mid = np.radians(e.dxf.start_angle + ((e.dxf.end_angle - e.dxf.start_angle)
                                                  % 360) / 2)
            at = c + r * np.array([np.cos(mid), np.sin(mid)])
            text = (f"ARC  centre ({c[0]:.4f}, {c[1]:.4f})\nradius {r:.4f}, "
                    f"{e.dxf.start_angle:.2f}° → {e.dxf.end_angle:.2f}°")
            ax.annotate(text, at, xytext=(0, -14), textcoords="offset points",
                        ha="center", va="top", fontsize=9)
            ax.plot(*c, "+", ms=10, color="k")
        elif e.dxftype() == "LINE":
            a, b = np.asarray(e.dxf.start)[:2], np.asarray(e.dxf.end)[:2]
            text = f"LINE\n({a[0]:.3f}, {a[1]:.3f})\n→ ({b[0]:.3f}, {b[1]:.3f})"
            right = a[0] > 0
            ax.annotate(text, (a + b) / 2, xytext=(-8 if right else 8, 0),
                        textcoords="offset points", ha="right" if right else "left",
                        va="center", fontsize=8)
    kinds = sorted(e.dxftype() for e in msp)
    ax.set_title(f"export.dxf of the report's curve, read back by ezdxf: {', '.join(kinds)}",
                 fontsize=11)
    ax.set_aspect("equal")
    ax.margins(0.08)
    fig.tight_layout()
    fig.savefig(path)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "docs/img/arch_report.png",
         sys.argv[2] if len(sys.argv) > 2 else None)
