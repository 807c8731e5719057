"""order_points through a stretch sampled more thinly than the rest.

The spanning tree's cut (edges longer than 8 × the median edge) breaks such a stretch
into specks; projected onto the end ray of a bending route they came out in a zig-zag
and the sequence started mid-stretch, and a sparse loop's specks in the gap between its
route's ends left the loop test a gap no probe found bridged. The specks that continue
a route past its end are now chained on in their own order (order._run_on)."""

from __future__ import annotations

import numpy as np
import pytest

from curveflow.nodes.geometry import project_to_polyline
from curveflow.nodes.preprocess import order
from curveflow.nodes.preprocess.order import order_points
from curveflow.nodes.synth.clouds import synth_cloud


def test_the_sparse_end_of_a_worn_cornice_comes_in_order() -> None:
    # the lead's example: the 15 points of x < -0.3 (the curve's sparse end, density
    # 1/10 of its dense part) came at positions 5-20 in a zig-zag (x -0.317, -0.321,
    # -0.404, -0.329, -0.46, ...) and the sequence started at x = -0.30
    pts, ref = synth_cloud("variable_density", dim=2, n=400, noise=0.003, seed=83802)
    idx, closed = order_points(pts.xyz)
    assert not closed
    x = pts.xyz[idx, 0]
    if x[0] > x[-1]:
        idx, x = idx[::-1], x[::-1]
    tail = np.flatnonzero(x < -0.3)
    np.testing.assert_array_equal(tail, np.arange(len(tail)))  # one end of the sequence
    t, _ = project_to_polyline(pts.xyz[idx[: len(tail) + 5]], ref.branches[0])
    assert np.all(np.diff(t) > -2 * 0.003)  # in curve order, up to noise-scale swaps


@pytest.mark.parametrize(("dim", "n", "noise", "seed"), [
    (2, 400, 0.003, 83988), (2, 300, 0.002, 83990), (3, 300, 0.002, 84013),
    (3, 400, 0.003, 84001)])
def test_a_sparse_loop_is_found_and_goes_round_once(dim: int, n: int, noise: float,
                                                    seed: int) -> None:
    # closed, density ratio 4, no outliers (fresh seeds): the old order called each open
    pts, ref = synth_cloud("closed", dim=dim, n=n, noise=noise, density_ratio=4.0,
                           seed=seed)
    idx, closed = order_points(pts.xyz)
    assert closed
    t = pts.attributes["t"][np.append(idx, idx[0])]  # round and back to the start
    length = float(np.linalg.norm(np.diff(ref.branches[0], axis=0), axis=1).sum())
    step = (np.diff(t) + length / 2) % length - length / 2
    assert abs(abs(step.sum()) - length) < 1e-6 * length  # exactly one winding
    assert np.abs(step).max() < 0.05 * length  # no jump across the loop


@pytest.mark.parametrize("seed", [84040, 84041, 84042, 84043])
def test_an_open_curve_of_the_same_sampling_stays_open(seed: int) -> None:
    kind = "open" if seed % 2 == 0 else "smooth_joints"
    pts, _ = synth_cloud(kind, dim=2 + seed % 2, n=300, noise=0.002, density_ratio=4.0,
                         seed=seed)
    idx, closed = order_points(pts.xyz)
    assert not closed
    rank = np.argsort(np.argsort(pts.attributes["t"][idx]))  # density varies along t
    assert abs(np.corrcoef(rank, np.arange(len(rank)))[0, 1]) > 0.999


def test_a_stray_ahead_of_a_route_end_is_not_chained_on() -> None:
    # a straight band ending at x = 1 and one stray point 0.05 ahead of it: the stray
    # is within the run's reach (8 × its median step) but its own neighbours are far
    rng = np.random.default_rng(84199)
    x = np.sort(rng.uniform(0.0, 1.0, 300))
    band = np.column_stack([x, 0.002 * rng.standard_normal(300)])
    xyz = np.vstack([band, [[1.02, 0.0]]])
    _, spacing, _, tree = order._knn_mst(xyz, 8)
    free = np.zeros(len(xyz), dtype=bool)
    free[-1] = True
    line = band[-20:]
    assert order._run_on(xyz, line, (free, spacing), tree, 8) == []
    spacing_near = spacing.copy()
    spacing_near[-1] = 0.0  # the same point with neighbours along the band is taken
    assert order._run_on(xyz, line, (free.copy(), spacing_near), tree, 8) == [300]
