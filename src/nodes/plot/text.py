"""The words on a figure: metric lines and panel headers."""

from __future__ import annotations

from curveflow.nodes.types import Metrics

__all__ = ["case_name", "metrics_text", "panel_metrics"]

_HEADLINE = {"d_percent": "d% {:.1f}", "coverage_percent": "coverage {:.1f}%",
             "hausdorff": "Hausdorff {:.3g}", "seconds": "{:.2f} s"}
_PANEL = {"d_percent": "d% {:.1f}", "coverage_percent": "cov {:.0f}%",
          "hausdorff": "H {:.2g}"}


def metrics_text(metrics: Metrics | None, label: bool = True) -> str:
    """The headline figures (d%, coverage, Hausdorff, seconds) when present, else all."""
    if metrics is None:
        return ""
    vals = metrics.values
    shown = [fmt.format(vals[k]) for k, fmt in _HEADLINE.items() if k in vals]
    if not shown:
        shown = [f"{k} = {v:.4g}" for k, v in vals.items()]
    prefix = f"{metrics.label}: " if label and metrics.label else ""
    return prefix + ", ".join(shown)


def panel_metrics(metrics: Metrics | None) -> str:
    """A short line for a small panel: ``d% 85.2 · cov 90% · H 0.019`` (else the first
    three figures)."""
    if metrics is None:
        return ""
    vals = metrics.values
    shown = [fmt.format(vals[k]) for k, fmt in _PANEL.items() if k in vals]
    if not shown:
        shown = [f"{k} {v:.3g}" for k, v in list(vals.items())[:3]]
    return " · ".join(shown)


def case_name(case: str) -> str:
    """A case label as a header: ``smooth_joints/2D`` → ``smooth joints, 2D``."""
    return ", ".join(p.replace("_", " ") for p in str(case).split("/") if p)
