"""Deviation metrics against ground truth, and the study table."""

from __future__ import annotations

import numpy as np
import pytest

from curveflow.graph import Graph
from curveflow.nodes.evaluate.baselines import savgol_baseline, splprep_baseline
from curveflow.nodes.evaluate.deviation import deviation
from curveflow.nodes.synth.clouds import synth_cloud
from curveflow.nodes.types import Points


@pytest.fixture(scope="module")
def arch():
    return synth_cloud("open", dim=2, n=2000, noise=0.02, ordered=True, seed=3)


def test_reference_itself_scores_100_and_input_scores_0(arch) -> None:
    pts, ref = arch
    perfect = deviation(ref.points(), ref.branches, pts.xyz, list(ref.branches))
    assert perfect["d_percent"] == pytest.approx(100.0, abs=1e-9)
    assert perfect["coverage_percent"] == pytest.approx(100.0, abs=1e-9)
    assert perfect["hausdorff"] == pytest.approx(0.0, abs=1e-12)
    noisy = deviation(pts.xyz, ref.branches, pts.xyz)
    assert noisy["d_percent"] == pytest.approx(0.0, abs=1e-12)
    # B of 2D Gaussian offsets ≈ σ·sqrt(2/π)
    assert noisy["B"] == pytest.approx(0.02 * np.sqrt(2 / np.pi), rel=0.05)


def test_coverage_catches_a_shrunk_result(arch) -> None:
    pts, ref = arch
    line = ref.branches[0]
    half = line[: len(line) // 2]
    m = deviation(half, ref.branches, pts.xyz, [half])
    assert m["d_percent"] > 99  # d% alone rewards the truncated curve …
    assert m["coverage_percent"] < 0  # … coverage does not
    assert m["hausdorff"] > 0.3


def test_offset_line_distances_and_chamfer() -> None:
    x = np.linspace(0.0, 1.0, 1001)
    ref = np.column_stack([x, np.zeros_like(x)])
    shifted = ref[100:900] + [0.0, 0.01]  # 1 cm off and 20 % short
    noisy = ref + [0.0, 0.05]
    m = deviation(shifted, [ref], noisy, [shifted])
    assert m["G"] == pytest.approx(0.01) and m["B"] == pytest.approx(0.05)
    assert m["d_percent"] == pytest.approx(80.0)
    assert m["hausdorff"] == pytest.approx(np.hypot(0.101, 0.01), rel=1e-6)  # x ends at 0.899
    assert m["R"] > m["G"]  # the missing 20 % are far from the result
    assert m["chamfer"] == pytest.approx(0.5 * (m["G"] + m["R"]))


def test_dimension_mismatch_is_an_error(arch) -> None:
    pts, ref = arch
    with pytest.raises(ValueError, match="same dimension"):
        deviation(np.zeros((3, 3)), ref.branches, pts.xyz)


def test_baselines_smooth_noise(arch) -> None:
    pts, ref = arch
    for out in (savgol_baseline(pts.xyz), splprep_baseline(pts.xyz, 0.02)):
        m = deviation(out, ref.branches, pts.xyz, [out])
        assert m["d_percent"] > 30, m


def test_eval_nodes_and_table(tmp_path) -> None:
    g = Graph("study-mini", base_dir=tmp_path)
    s = g.add("synth.suite", kinds=["open", "closed"], dims=[2], n=500)
    e = g.add("eval.deviation", result=s.points, reference=s.reference, input=s.points,
              label=s.labels, method="identity")
    t = g.add("eval.table", metrics=e.metrics)
    g.add("export.table", table=t.table, path="t.md", csv_path="t.csv", title="mini")
    r = g.run(use_cache=False)
    rows = r[t.table].records()
    assert [row["case"] for row in rows] == ["open/2D", "closed/2D"]
    assert all(row["method"] == "identity" and row["d_percent"] == 0 for row in rows)
    md = (tmp_path / "t.md").read_text()
    assert md.startswith("# mini") and "| open/2D | identity |" in md
    assert (tmp_path / "t.csv").read_text().splitlines()[0].startswith("case,method,d_percent")


def test_empty_result_is_a_clear_error() -> None:
    from curveflow.graph import REGISTRY

    pts, ref = synth_cloud("open", n=100)
    spec = REGISTRY.get("eval.deviation")
    with pytest.raises(ValueError, match="result is empty"):
        spec.run(spec.params(), result=Points(np.zeros((0, 2))), reference=ref, input=pts)
