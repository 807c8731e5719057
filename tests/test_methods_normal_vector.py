"""Normal Vector method (paper §3.1.1): geometry, paper behaviour, improved preset
quality floors against savgol/splprep, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from curveflow.nodes.evaluate.baselines import savgol_baseline, splprep_baseline
from curveflow.nodes.evaluate.deviation import deviation
from curveflow.nodes.methods.nodes import normal_vector_node
from curveflow.nodes.methods.normal_vector import _run_mask, arc_windows, normal_vector
from curveflow.nodes.synth.clouds import synth_cloud


def _score(result, ref, inp, closed=False):
    """d% and coverage% from evaluate.deviation (result scored as a polyline)."""
    line = np.vstack([result, result[:1]]) if closed else result
    out = deviation(result, list(ref.branches), inp, result_lines=[line])
    return out["d_percent"], out["coverage_percent"]


def _run(pts, **params):
    spec = normal_vector_node
    return spec.run(spec.params(**params), points=pts)["points"]


# --- geometry of one step ----------------------------------------------------------------


def test_straight_line_does_not_move():
    x = np.column_stack([np.linspace(0, 1, 50), 0.3 * np.linspace(0, 1, 50)])
    y = normal_vector(x)
    np.testing.assert_allclose(y, x, atol=1e-12)


def test_single_spike_moves_half_its_sagitta_towards_chord():
    x = np.column_stack([np.arange(9.0), np.zeros(9)])
    x[4, 1] = 0.1
    y = normal_vector(x, iterations=1, adaptive="off")
    # w0 = 0.5 times X = sagitta 0.1 along the normal (straight down)
    np.testing.assert_allclose(y[4], [4.0, 0.05], atol=1e-12)
    # the neighbours move up by half of theirs (their circles bend the other way)
    assert y[3, 1] > 0 and y[5, 1] > 0


def test_3d_step_stays_in_plane_of_the_three_points():
    rng = np.random.default_rng(0)
    t = np.linspace(0, np.pi, 40)
    base = np.column_stack([np.cos(t), np.sin(t), np.zeros_like(t)])
    rot = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    x = (base + np.r_[[[0, 0, 0]] * 20, [[0, 0.02, 0]], [[0, 0, 0]] * 19]) @ rot.T
    y = normal_vector(x, iterations=1, adaptive="off")
    nrm = rot[:, 2]  # plane normal
    np.testing.assert_allclose((y - x) @ nrm, 0, atol=1e-12)


def test_clean_circle_paper_preset_contracts_little():
    t = np.linspace(0, 2 * np.pi, 100, endpoint=False)
    x = np.column_stack([np.cos(t), np.sin(t)])
    y = normal_vector(x, closed=True)
    r = np.linalg.norm(y, axis=1)
    # 5 × 0.5 × sagitta (≈ 1 − cos(2π/100) = 0.002) = 0.005 at most
    assert np.all(r < 1) and np.all(r > 0.994)


def test_run_mask():
    side = np.array([1, 1, 1, -1, -1, 1, -1, -1, -1, -1, 0, 0, 0], np.int8)
    m = _run_mask(side, 3, closed=False)
    assert m.tolist() == [1, 1, 1, 0, 0, 0, 1, 1, 1, 1, 0, 0, 0]
    # closed: a run wrapping over the seam counts
    side = np.array([1, 1, -1, 1, -1, 1], np.int8)
    assert _run_mask(side, 3, closed=True).tolist() == [1, 1, 0, 0, 0, 1]


def test_adaptive_weights_preserve_a_sharp_corner_better():
    rng = np.random.default_rng(1)
    s = np.linspace(-1, 1, 81)
    clean = np.column_stack([s, np.abs(s)])
    x = clean + rng.normal(0, 0.003, clean.shape)
    apex = 40
    off = normal_vector(x, adaptive="off", iterations=10)
    on = normal_vector(x, adaptive="paper", a=0.3, iterations=10)
    assert abs(on[apex, 1]) < abs(off[apex, 1])


# --- quality floors (improved preset) ------------------------------------------------------

KINDS_2D = ["open", "closed", "smooth_joints", "angular"]


@pytest.mark.parametrize("kind", KINDS_2D)
def test_improved_quality_floor_and_beats_baselines(kind):
    noise = 0.005
    pts, ref = synth_cloud(kind, dim=2, n=2000, noise=noise, seed=3, ordered=True)
    y = _run(pts, preset="improved").xyz
    d, cov = _score(y, ref, pts.xyz, pts.closed)
    d_sg, _ = _score(savgol_baseline(pts.xyz, closed=pts.closed), ref, pts.xyz, pts.closed)
    d_sp, _ = _score(splprep_baseline(pts.xyz, noise, pts.closed), ref, pts.xyz, pts.closed)
    assert d >= 80, f"d%={d:.1f}"
    assert cov >= 75, f"coverage%={cov:.1f}"
    assert d > d_sg, f"d%={d:.1f} vs savgol {d_sg:.1f}"
    assert d > d_sp, f"d%={d:.1f} vs splprep {d_sp:.1f}"


def test_paper_preset_smooths_but_weakly_on_dense_noisy_sequences():
    # documented measurement: immediate neighbours + 5 iterations only average ~3 points
    pts, ref = synth_cloud("open", dim=2, n=2000, noise=0.005, seed=3, ordered=True)
    d, _ = _score(_run(pts).xyz, ref, pts.xyz)
    assert 10 < d < 60


def test_3d_improved():
    pts, ref = synth_cloud("open", dim=3, n=2000, noise=0.005, seed=3, ordered=True)
    d, _ = _score(_run(pts, preset="improved").xyz, ref, pts.xyz)
    assert d >= 80, f"d%={d:.1f}"


def test_improved_end_points_within_2_sigma():
    noise = 0.005
    pts, ref = synth_cloud("open", dim=2, n=2000, noise=noise, seed=3, ordered=True)
    y = _run(pts, preset="improved").xyz
    ends = ref.ends
    e0 = min(np.linalg.norm(y[0] - ends, axis=1))
    e1 = min(np.linalg.norm(y[-1] - ends, axis=1))
    assert max(e0, e1) <= 2 * noise, f"end errors {e0:.4f}, {e1:.4f}"


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_improved_on_variable_density(dim, seed):
    # 10× density variation along the curve: a window of s points spans 10× more curve
    # in the sparse part. Measured (seeds 0–5): d% 90.0–93.5, coverage 86.0–93.2, worst
    # point 0.3–0.7 σ; with point-count windows d% 62–78, coverage 11–55, worst 2.4–3.3 σ.
    from curveflow.nodes.geometry import polyline_distance

    noise = 0.02
    pts, ref = synth_cloud("variable_density", dim=dim, n=2000, noise=noise, seed=seed,
                           ordered=True)
    y = _run(pts, preset="improved").xyz
    d, cov = _score(y, ref, pts.xyz)
    worst = polyline_distance(y, list(ref.branches)).max()
    assert d >= 85, f"d%={d:.1f}"
    assert cov >= 80, f"coverage%={cov:.1f}"
    assert worst <= 1.5 * noise, f"worst point {worst / noise:.2f} σ from the curve"


def test_arc_windows_shrink_where_sparse_and_keep_s_where_uniform():
    rng = np.random.default_rng(0)
    u = np.r_[np.linspace(0, 1, 1000), np.linspace(1.01, 2, 100)]  # spacing ×10 at u > 1
    x = np.column_stack([u, 0.01 * rng.standard_normal(len(u))])
    wl, wr = arc_windows(x, 40)
    assert wl.max() <= 40 and wr.max() <= 40 and wl.min() >= 1
    assert np.all(wl[200:900] >= 36) and np.all(wr[100:850] >= 36)  # uniform: ≈ s
    # sparse part: ℓ = s·h·10^(1/3) holds s·10^(1/3)/10 ≈ 9 points, not s
    assert np.all(wl[1050:] <= 12) and np.all(wr[1020:1090] <= 12)


# --- node contract and bad input ---------------------------------------------------------------


def test_node_keeps_count_order_flags_and_does_not_mutate():
    pts, _ = synth_cloud("closed", dim=2, n=500, noise=0.01, seed=0, ordered=True)
    before = pts.xyz.copy()
    out = _run(pts, preset="improved", iterations=3)
    assert len(out) == len(pts) and out.ordered and out.closed
    np.testing.assert_array_equal(pts.xyz, before)
    assert "t" in out.attributes


def test_unordered_input_is_rejected_with_hint():
    pts, _ = synth_cloud("open", dim=2, n=200, seed=0)
    with pytest.raises(ValueError, match=r"preprocess\.order"):
        _run(pts)


@pytest.mark.parametrize("n", [0, 1, 3])
def test_too_few_points(n):
    with pytest.raises(ValueError, match="at least 4"):
        normal_vector(np.zeros((n, 2)) + np.arange(n)[:, None])


def test_zero_extent_and_window_too_large():
    with pytest.raises(ValueError, match="zero-extent"):
        normal_vector(np.ones((10, 2)))
    with pytest.raises(ValueError, match="smaller window"):
        normal_vector(np.random.default_rng(0).normal(size=(10, 2)), closed=True, window=6)


def test_duplicate_points_do_not_crash():
    x = np.column_stack([np.linspace(0, 1, 60), np.sin(np.linspace(0, 3, 60))])
    x = np.repeat(x, 2, axis=0)
    y = normal_vector(x, adaptive="paper")
    assert np.isfinite(y).all()


def test_params_rejected():
    with pytest.raises(ValueError):
        normal_vector_node.params(w0=0)
    with pytest.raises(ValueError):
        normal_vector_node.params(nonsense=1)
