"""Resolution, ordering and resampling against known geometry."""

from __future__ import annotations

import numpy as np
import pytest

from curveflow.nodes.geometry import resample_polyline, resolution
from curveflow.nodes.preprocess.order import order_points
from curveflow.nodes.synth.clouds import synth_cloud


def test_resolution_of_a_grid_with_duplicates() -> None:
    g = np.stack(np.meshgrid(np.arange(20) * 0.1, np.arange(20) * 0.1), -1).reshape(-1, 2)
    assert resolution(np.vstack([g, g[:50]])) == pytest.approx(0.1)
    with pytest.raises(ValueError, match="distinct"):
        resolution(np.zeros((5, 3)))


def kendall_like(t: np.ndarray) -> float:
    """Fraction of consecutive steps that go forward (direction-free)."""
    step = np.sign(np.diff(t))
    return max((step > 0).mean(), (step < 0).mean())


@pytest.mark.parametrize("kind", ["open", "smooth_joints", "angular"])
@pytest.mark.parametrize("dim", [2, 3])
def test_order_recovers_open_curves(kind, dim) -> None:
    pts, _ = synth_cloud(kind, dim=dim, n=2000, noise=0.01, seed=2)
    idx, closed = order_points(pts.xyz)
    assert not closed
    assert sorted(idx) == list(range(len(pts)))  # no point dropped
    t = pts.attributes["t"][idx]
    # the true parameter along the found order is monotone up to noise-scale swaps
    assert abs(np.corrcoef(t, np.arange(len(t)))[0, 1]) > 0.999


@pytest.mark.parametrize("dim", [2, 3])
def test_order_detects_and_orders_closed_curves(dim) -> None:
    pts, _ = synth_cloud("closed", dim=dim, n=2000, noise=0.01, seed=4)
    idx, closed = order_points(pts.xyz)
    assert closed
    t = pts.attributes["t"][idx]
    length = pts.attributes["t"].max()
    step = (np.diff(t) + length / 2) % length - length / 2  # cyclic parameter steps
    assert abs(abs(step.sum()) - length) < 0.02 * length  # exactly one winding
    assert np.percentile(np.abs(step), 99) < 0.01 * length  # no long jumps


def test_order_node_flags_result() -> None:
    from curveflow.graph import REGISTRY

    pts, _ = synth_cloud("closed", n=500, noise=0.01)
    spec = REGISTRY.get("preprocess.order")
    out = spec.run(spec.params(), points=pts)["points"]
    assert out.ordered and out.closed and len(out) == 500


def test_resample_uniform_spacing() -> None:
    line = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    out = resample_polyline(line, count=31)
    steps = np.linalg.norm(np.diff(out, axis=0), axis=1)
    np.testing.assert_allclose(steps[steps > 0.099], 0.1, atol=1e-9)
    np.testing.assert_allclose(out[[0, -1]], line[[0, -1]])
    square = np.array([[0.0, 0], [1, 0], [1, 1], [0, 1]])
    assert len(resample_polyline(square, spacing=0.5, closed=True)) == 8


def test_end_line_points_out_of_the_polyline_and_skips_a_hooked_end() -> None:
    from curveflow.nodes.geometry import end_line

    t = np.linspace(0.0, 1.0, 21)
    line = np.column_stack([t, 0.5 * t])
    line[0] += [0.0, 0.05]  # the end vertex hooks off the line
    g, u = end_line(line, 0.0, 0.5)
    np.testing.assert_allclose(u, -np.array([1.0, 0.5]) / np.hypot(1.0, 0.5), atol=1e-12)
    assert abs(g[1] - 0.5 * g[0]) < 1e-12  # the fit never saw the hooked vertex
    assert end_line(line[:2], 0.0, 0.5) is None


@pytest.mark.parametrize("kind", ["open", "smooth_joints", "angular"])
@pytest.mark.parametrize("dim", [2, 3])
def test_order_runs_on_across_gaps(kind, dim) -> None:
    """Occlusion gaps cut the band into pieces the kNN graph does not connect: each
    piece is ordered on its own and the pieces chained end to end across the gaps, so
    the order still follows the curve (before, the pieces off the largest one were
    projected onto its end ray and interleaved: jumps across the whole curve)."""
    pts, _ = synth_cloud(kind, dim=dim, n=2400, noise=0.01, seed=21)
    t_all = pts.attributes["t"]
    lo, hi = t_all.min(), t_all.max()
    span = hi - lo
    # two gaps of 6 % and 4 % of the curve, and a few strays
    cut = ((t_all > lo + 0.30 * span) & (t_all < lo + 0.36 * span)) | (
        (t_all > lo + 0.70 * span) & (t_all < lo + 0.74 * span))
    xyz, t = pts.xyz[~cut], t_all[~cut]
    idx, closed = order_points(xyz)
    assert not closed and sorted(idx) == list(range(len(xyz)))
    rank = np.argsort(np.argsort(t[idx]))  # rank correlation: the gaps are jumps in t
    assert abs(np.corrcoef(rank, np.arange(len(t)))[0, 1]) > 0.999
    steps = np.linalg.norm(np.diff(xyz[idx], axis=0), axis=1)
    gap = max(np.linalg.norm(xyz[t < lo + 0.30 * span][np.argmax(t[t < lo + 0.30 * span])]
                             - xyz[t > lo + 0.36 * span][np.argmin(t[t > lo + 0.36 * span])]),
              1e-9)
    assert steps.max() < 1.5 * gap + 0.1  # the longest step is a gap, not a crossing
