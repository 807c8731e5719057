"""fit.bspline on spiked ordered points: spikes beyond an open curve's end do not extend
it (outliers.detached_ends), and the σ̂ without the blocks' spikes reads the band where
spikes lie along a block (noise.block_scatter's place test)."""

from __future__ import annotations

import numpy as np
import pytest

from curveflow.nodes.fit.bspline import fit_bspline
from curveflow.nodes.fit.bspline.noise import block_scatter, noise_and_stride
from curveflow.nodes.fit.bspline.outliers import detached_ends
from curveflow.nodes.synth.clouds import synth_cloud


def _end_error(kind: str, n: int, sigma: float, spikes: float, seed: int) -> float:
    """The farther fitted end's distance from its true end, in σ."""
    pts, ref = synth_cloud(kind, 2, n, sigma, outliers=spikes, ordered=True, seed=seed)
    curve = fit_bspline(pts.xyz)
    ends = curve.evaluate(np.array(curve.domain))
    return float(np.linalg.norm(ends - ref.branches[0][[0, -1]], axis=1).max() / sigma)


@pytest.mark.parametrize(("kind", "n", "spikes", "seed"), [
    ("smooth_joints", 4943, 0.10, 82910),
    pytest.param("smooth_joints", 3829, 0.10, 83518, marks=pytest.mark.xfail(
        strict=True, reason="measured 3.4 σ, target 3 σ: the end's σ̂ᵢ is one block's "
        "(local_noise shifts the end blocks inwards), 0.07 = 2.3 σ with two spikes in it, "
        "so spikes within 4σ̂ᵢ of the end come back between refits")),
    ("smooth_joints", 3829, 0.03, 83518),
    ("variable_density", 2476, 0.10, 83503),
])
def test_spikes_beyond_an_end_do_not_extend_the_curve(kind: str, n: int, spikes: float,
                                                      seed: int) -> None:
    # on 5dea732 the farther end was 7.8, 8.7, 3.9 and 5.8 σ from the true end
    assert _end_error(kind, n, 0.03, spikes, seed) < 3.0


def test_detached_ends() -> None:
    rng = np.random.default_rng(3)
    u = np.sort(rng.random(500))  # spacing ≈ 0.002
    spikes = np.array([-0.3, -0.25, 1.2])  # beyond the start (two) and the end (one)
    out = detached_ends(np.concatenate([u, spikes]))
    assert out[-3:].all() and not out[:-3].any()
    assert not detached_ends(u).any()


def test_a_spike_along_the_block_is_left_out() -> None:
    # a block of 20 points along a line (σ = 0.01 across, spacing 0.01): one spike far
    # across (found by the residual test) and one on the line but past the block's end
    # (0.3, the 12th point's place 0.12), where the quadratic passes through it
    # (leverage ≈ 1); 5dea732 kept that one
    rng = np.random.default_rng(4)
    j = np.arange(20.0)
    block = np.column_stack([0.01 * j, 0.01 * rng.standard_normal(20)])
    block[5] = [0.05, 0.5]
    block[12] = [0.3, 0.0]
    _, _, kept = block_scatter(block[None])
    assert not kept[0, 5] and not kept[0, 12]
    assert kept[0].sum() == 18


def test_stride_of_a_dense_spiked_loop() -> None:
    # on 5dea732: stride 64, σ̂ 0.0415 (1.38 σ) on the points with spikes
    pts, _ = synth_cloud("closed", 2, 4021, 0.03, outliers=0.10, ordered=True, seed=82909)
    sigma, stride = noise_and_stride(pts.xyz, drop_spikes=True)
    clean, _ = synth_cloud("closed", 2, 4021, 0.03, ordered=True, seed=82909)
    assert stride <= 2 * noise_and_stride(clean.xyz)[1]
    assert abs(sigma / 0.03 - 1.0) < 0.1
