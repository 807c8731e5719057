"""KD-tree queries run threaded only when the batch is big enough to pay for threads."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from curveflow.nodes.geometry.neighbourhood import PARALLEL_WORK, query_workers


def test_small_batches_stay_in_the_calling_thread_and_big_ones_use_every_core() -> None:
    assert query_workers(400, 8) == 1
    assert query_workers(500, 32) == 1
    assert query_workers(PARALLEL_WORK // 8, 8) == -1
    assert query_workers(100_000, 1) == -1
    assert query_workers(PARALLEL_WORK) == -1  # a ball query counts as 8 neighbours


def test_either_choice_gives_the_same_neighbours() -> None:
    rng = np.random.default_rng(3)
    x, q = rng.random((3000, 3)), rng.random((2500, 3))
    tree = cKDTree(x)
    d1, i1 = tree.query(q, k=8, workers=query_workers(10))
    d2, i2 = tree.query(q, k=8, workers=query_workers(len(q)))
    assert np.array_equal(i1, i2) and np.array_equal(d1, d2)


def test_every_kd_tree_query_in_the_library_asks_query_workers() -> None:
    from pathlib import Path

    src = Path(__file__).parents[1] / "src"
    fixed = [str(p.relative_to(src)) for p in src.rglob("*.py")
             if "workers=-1" in p.read_text(encoding="utf-8")]
    assert fixed == [], f"threaded whatever the batch size: {fixed}"
