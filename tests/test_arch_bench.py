"""The accuracy targets of benchmarks/bench_arch.py (issue 12, item 6) on one section
of every arch type, on fresh seeds (not those of the published table): σ = 1 % of the
span, 3 % outliers, unordered, jambs."""

from __future__ import annotations

import functools
import importlib.util
from pathlib import Path

import pytest

from curveflow.nodes.arch.shapes import ARCH_TYPES

_spec = importlib.util.spec_from_file_location(
    "bench_arch", Path(__file__).parents[1] / "benchmarks" / "bench_arch.py")
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)


@functools.cache
def _rows() -> tuple[dict, ...]:
    return tuple(bench.run_case(kind, False, 0.01, 0.03, 9001, 1500) for kind in ARCH_TYPES)


@pytest.mark.slow
def test_type_right_on_every_arch_type() -> None:
    wrong = [(r["kind"], r["type"]) for r in _rows() if not r["type_ok"]]
    assert len(wrong) <= 0.05 * len(ARCH_TYPES), wrong


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="a data limit, measured on this seed "
                   "(2026-12-17): radius/centre off by 14.7 %/2.30 % (three-centred "
                   "haunch; its standard errors 12.7 %/1.9 %), 3.21 %/3.57 % (four-centred; "
                   "se 5.8 %/6.6 %), 1.54 %/0.83 % (ogee; se 0.83 %), and the true model "
                   "fitted from the true parameters (bench_arch.oracle_fit) is off by as "
                   "much: 14.8 %/2.31 %, 3.21 %/3.57 %, 1.48 %/0.80 %; all others within "
                   "0.21 %/0.34 %")
def test_every_radius_and_centre_within_one_percent() -> None:
    off = [(r["kind"], round(100 * r["radius_err"], 2), round(100 * r["centre_err"], 2))
           for r in _rows() if r["radius_err"] > 0.01 or r["centre_err"] > 0.01]
    assert not off, off


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="a data limit, measured on this seed "
                   "(2026-12-17): d%/coverage 93.5–96.0 / 94.2–95.7, below 95 on 6 of 10 "
                   "types (semicircular, segmental, horseshoe, three-centred, elliptical, "
                   "ogee); the true model fitted from the true parameters "
                   "(bench_arch.oracle_fit) scores the same on every type to 0.1 point "
                   "(93.6–96.0 / 94.2–95.7, below 95 on the same 6)")
def test_d_percent_and_coverage_reach_95() -> None:
    low = [(r["kind"], round(r["d"], 1), round(r["coverage"], 1)) for r in _rows()
           if r["d"] < 95 or r["coverage"] < 95]
    assert not low, low
