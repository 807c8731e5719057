"""benchmarks/bench_floors.py runs the quality floors' chains and their peers."""

from __future__ import annotations

import importlib.util
from pathlib import Path

_spec = importlib.util.spec_from_file_location(
    "bench_floors", Path(__file__).parents[1] / "benchmarks" / "bench_floors.py")
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)


def test_a_row_scores_the_chain_and_its_peers_on_the_same_cloud() -> None:
    (row,) = bench.rows("open", 2, range(88600, 88601), 600, 0.02)
    assert row["seed"] == 88600
    assert 80 <= row["d"] <= 100 and 70 <= row["cov"] <= 100
    assert all(-1000 < row[p] <= 100 for p in ("mss", "savgol", "splprep"))
    (tree,) = bench.rows("branching", 2, range(88600, 88601), 600, 0.02)
    assert "mss" not in tree  # no single order: no baselines


def test_shapes_draws_each_cloud_around_a_shape_of_its_own() -> None:
    (pub,) = bench.rows("angular", 2, range(88600, 88601), 600, 0.02)
    (own,) = bench.rows("angular", 2, range(88600, 88601), 600, 0.02, shapes=True)
    assert own["d"] != pub["d"] and own["mss"] != pub["mss"]
    assert 60 <= own["d"] <= 100
