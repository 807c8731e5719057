"""The accuracy targets of benchmarks/bench_primitives.py on a small subset of fresh
seeds (not those of the published tables): arch sections whose truth is primitives, and
a free-form section against SciPy's make_smoothing_spline."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from curveflow.nodes.arch.synth import arch_sample

_spec = importlib.util.spec_from_file_location(
    "bench_primitives", Path(__file__).parents[1] / "benchmarks" / "bench_primitives.py")
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)


@pytest.mark.xfail(strict=True, reason=(
    "target d% ≥ 95 and coverage% ≥ 95 not reached: measured on these fresh seeds "
    "(2026-12-16, after the robust pre-pass) fit.primitives d%/coverage 91/91 "
    "(semicircular, 1 %, 3 % outliers; 91/70 before), 88/88 (lancet), 79/79 "
    "(three-centred); make_smoothing_spline d% −813/63/50, coverage 76/62/59"))
@pytest.mark.parametrize(("kind", "rel", "out", "seed"), [
    ("semicircular", 0.01, 0.03, 61001),
    ("pointed_lancet", 0.005, 0.0, 61002),
    ("three_centred", 0.01, 0.0, 61003),
])
def test_primitives_reach_95_on_arch_sections(kind, rel, out, seed) -> None:
    s = arch_sample(kind, n=500, sigma=rel, outliers=out, seed=seed)
    row = bench.run_case({"label": kind, "kind": kind, "xyz": s.xyz,
                          "reference": [s.reference]}, primitives=True)
    assert row["d_prim"] >= 95 and row["c_prim"] >= 95, row
    assert row["form"] == "primitives", row
