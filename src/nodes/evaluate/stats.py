"""Run statistics that method nodes report next to their results."""

from __future__ import annotations

import time

from curveflow.nodes.types import Metrics

__all__ = ["run_stats", "sum_stats"]


def run_stats(t0: float, n_in: int, n_out: int, **extra: float) -> Metrics:
    """Seconds since ``t0`` (``time.perf_counter``), the point counts in and out, and
    any ``extra`` figures of the run (e.g. ``n_bridges``)."""
    return Metrics({"seconds": time.perf_counter() - t0, "n_in": float(n_in),
                    "n_out": float(n_out), **{k: float(v) for k, v in extra.items()}},
                   "run")


def sum_stats(*stats: Metrics) -> Metrics:
    """Stats of a chain of steps: seconds add up; ``n_in`` of the first, ``n_out`` of the
    last."""
    seconds = sum(s.values.get("seconds", 0.0) for s in stats)
    return Metrics({"seconds": seconds, "n_in": stats[0].values.get("n_in", 0.0),
                    "n_out": stats[-1].values.get("n_out", 0.0)}, "run")
