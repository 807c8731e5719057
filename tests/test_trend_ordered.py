"""Trend on an ordered section (methods/trend/ordered.py): the pieces chained in the
stored order, the ends prolonged through the stored points the trace did not reach."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from curveflow.nodes.analyze.cloud import analyze_cloud
from curveflow.nodes.geometry import length, polyline_distance
from curveflow.nodes.methods.trend import trend_skeleton
from curveflow.nodes.methods.trend.ordered import ordered_branch, stored_positions
from curveflow.nodes.methods.trend_nodes import trend_node
from curveflow.nodes.preprocess.order import order_points
from curveflow.nodes.synth.clouds import synth_cloud
from curveflow.nodes.types import Points


def _line(a: float, b: float, m: int = 11) -> np.ndarray:
    return np.column_stack([np.linspace(a, b, m), np.zeros(m)])


def test_pieces_are_chained_in_sequence_order_and_reach_the_ends():
    seq = _line(0.0, 1.0, 201)
    # three pieces out of order, one reversed, a short duplicate inside the first,
    # the whole stopping 0.1 (2 r) short of both ends
    pieces = [_line(0.10, 0.30), _line(0.70, 0.40), _line(0.75, 0.90), _line(0.15, 0.20, 4)]
    V = np.vstack(pieces)
    paths, k = [], 0
    for P in pieces:
        paths.append(list(range(k, k + len(P))))
        k += len(P)
    W, out = ordered_branch(V, paths, seq, r=0.05)
    assert len(out) == 1
    branch = W[out[0]]
    assert np.all(np.diff(branch[:, 0]) > 0)  # one pass along the order
    np.testing.assert_allclose(branch[[0, -1]], seq[[0, -1]], atol=1e-12)


def test_the_untraced_stretch_comes_from_the_stored_points_without_folding_back():
    rng = np.random.default_rng(76800)
    noise = 0.002 * rng.standard_normal(201)
    seq = _line(0.0, 1.0, 201) + np.column_stack([np.zeros(201), noise])
    V = _line(-0.02, 0.5)  # past the first stored point: stays; 0.5 short: the points
    W, out = ordered_branch(V, [list(range(len(V)))], seq, r=0.05)
    branch = W[out[0]]
    np.testing.assert_array_equal(branch[: len(V)], V)
    tail = branch[len(V):]
    assert np.all(np.diff(tail[:, 0]) > 0) and tail[-1, 0] >= 0.995  # advancing, to the end
    # each stored point projected onto its neighbours' line: the noise averaged out
    assert np.sqrt(np.mean(tail[:, 1] ** 2)) <= 0.5 * np.sqrt(np.mean(noise**2))


def test_the_tail_does_not_run_off_to_strays_stored_past_the_end():
    # outliers put in sequence past the section's end (preprocess.order puts strays at
    # its ends): the tail carried the end out to them, a hook the spline looped out on
    rng = np.random.default_rng(76801)
    strays = np.array([1.0, 0.3]) + 0.02 * rng.standard_normal((8, 2))
    seq = np.vstack([_line(0.0, 1.0, 201), strays])
    V = _line(0.0, 0.8)
    W, out = ordered_branch(V, [list(range(len(V)))], seq, r=0.05)
    branch = W[out[0]]
    # before: the tail ran to the strays (|y| up to 0.343); now it stops 0.035 short of
    # the section's end (the last windows of _tail lean towards the strays): within r
    assert np.abs(branch[:, 1]).max() <= 0.03, branch[np.abs(branch[:, 1]) > 0.03]
    assert branch[-1, 0] >= 1.0 - 0.05


def test_an_end_the_trace_reached_stays():
    seq = _line(0.0, 1.0, 201)
    V = _line(0.03, 0.97)  # short by less than r: the trace's own end extension stands
    W, out = ordered_branch(V, [list(range(len(V)))], seq, r=0.05)
    np.testing.assert_array_equal(W[out[0]], V)


def test_a_junction_is_left_as_traced():
    V = np.array([[0.0, 0.0], [0.5, 0.0], [1.0, 0.0], [0.5, 0.5]])
    paths = [[0, 1], [1, 2], [1, 3]]
    W, out = ordered_branch(V, paths, _line(0.0, 1.0), r=0.1)
    assert out == paths and W is V


@pytest.mark.parametrize(("dim", "n", "seed"), [(2, 400, 76703), (3, 400, 76715),
                                                (2, 1500, 76704), (3, 1500, 76716)])
def test_an_ordered_variable_density_section_is_one_branch_to_its_ends(dim, n, seed):
    # σ = 0.003, density ratio 10: the tracer stops in the sparse stretch or short of
    # the sparse tip (by 0.36, 0.097, 0.019, 0.010; 0.41, 0.13, 0.025, 0.045 before the
    # refinement's end extension kept runs of points beyond a gap); the order gives the
    # section as one curve through its stored points to its first and last ones
    # (measured ≤ 0.0104 from them), never farther than the free trace's ends
    pts, _ = synth_cloud("variable_density", dim=dim, n=n, noise=0.003, density_ratio=10.0,
                         seed=seed)
    x = pts.xyz[order_points(pts.xyz)[0]]
    res = trend_skeleton(x, ordered=True)
    assert len(res.branches) == 1
    ends = res.branches[0][[0, -1]]
    gap = np.linalg.norm(ends[:, None] - x[[0, -1]][None], axis=2).min(axis=0)
    free = trend_skeleton(x)
    free_ends = np.vstack([b[[0, -1]] for b in free.branches])
    short = np.linalg.norm(free_ends[:, None] - x[[0, -1]][None], axis=2).min(axis=0)
    assert gap.max() <= 0.025, gap  # measured ≤ 0.024
    assert np.all(gap <= short + 1e-12), (gap, short)
    if n == 400:  # where the free trace stops in the sparse stretch
        assert (short - gap).max() >= 0.015, (gap, short)


def test_the_node_passes_the_order_of_an_open_section():
    pts, _ = synth_cloud("variable_density", dim=2, n=400, noise=0.003, density_ratio=10.0,
                         seed=76703)
    x = pts.xyz[order_points(pts.xyz)[0]]
    ordered = trend_node.run(trend_node.params(), points=Points(x, ordered=True))
    free = trend_node.run(trend_node.params(), points=Points(x))
    a, b = ordered["skeleton"].branches, free["skeleton"].branches
    assert len(a) == 1
    assert len(b) != 1 or not np.array_equal(a[0], b[0])


def test_the_stored_points_between_two_pieces_join_them_round_a_bend():
    # a unit-radius arc over 180°: pieces traced on 0°–60° and 120°–180°, the bend
    # between them sampled only by the stored points (σ = 0.005); a straight join cuts
    # the 60° bend short by its sagitta 1 − cos 30° = 0.13
    rng = np.random.default_rng(85200)
    th = np.linspace(0.0, np.pi, 361)
    seq = np.column_stack([np.cos(th), np.sin(th)]) + 0.005 * rng.standard_normal((361, 2))
    arc = lambda a, b: np.column_stack([np.cos(np.linspace(a, b, 25)),  # noqa: E731
                                        np.sin(np.linspace(a, b, 25))])
    pieces = [arc(0.0, np.pi / 3), arc(2 * np.pi / 3, np.pi)]
    V = np.vstack(pieces)
    W, out = ordered_branch(V, [list(range(25)), list(range(25, 50))], seq, r=0.05)
    branch = W[out[0]]
    mid = branch[(branch[:, 0] > -0.4) & (branch[:, 0] < 0.4)]
    assert len(mid) > 10
    assert np.abs(np.linalg.norm(mid, axis=1) - 1.0).max() < 0.02


def _circle(a: float, b: float, m: int) -> np.ndarray:
    th = np.radians(np.linspace(a, b, m))
    return np.column_stack([np.cos(th), np.sin(th)])


def test_the_pieces_of_a_closed_section_are_chained_round_one_loop():
    # a unit circle stored from 0° round to 360° (σ = 0.005); traced in three pieces,
    # the last across the storage's own start (320°–370°), gaps of 20° between them
    rng = np.random.default_rng(86200)
    seq = _circle(0.0, 359.0, 360) + 0.005 * rng.standard_normal((360, 2))
    pieces = [_circle(20, 150, 27), _circle(300, 170, 27), _circle(320, 370, 11)]
    V = np.vstack(pieces)
    paths = [list(range(0, 27)), list(range(27, 54)), list(range(54, 65))]
    W, out = ordered_branch(V, paths, seq, r=0.05, closed=True)
    assert len(out) == 1 and out[0][0] == out[0][-1]
    loop = W[out[0]]
    assert np.abs(np.linalg.norm(loop, axis=1) - 1.0).max() < 0.02  # the gaps on the circle
    turn = np.unwrap(np.arctan2(loop[:, 1], loop[:, 0]))
    assert abs(abs(turn[-1] - turn[0]) - 2 * np.pi) < 1e-9  # once round, no fold back
    assert np.all(np.diff(turn) * np.sign(turn[-1] - turn[0]) > 0)
    gap = np.linalg.norm(loop[1:] - loop[:-1], axis=1).max()
    assert gap < 0.1  # the pieces' 5° steps; the 20° gaps (0.35) through the stored points


def test_an_ordered_closed_section_is_one_loop_across_its_sparse_stretches():
    # closed/2D σ = 0.003, n = 400: the tracer stops at sparse stretches of the loop
    # (6 pieces before the order closed them into one; coverage −135.8 % after the
    # spline)
    pts, ref = synth_cloud("closed", dim=2, n=400, noise=0.003, ordered=True, seed=86100)
    assert pts.ordered and pts.closed
    out = trend_node.run(trend_node.params(), points=pts)
    (loop,) = out["skeleton"].branches
    assert out["points"].closed
    reach = polyline_distance(ref.branches[0], [loop])
    assert reach.max() < 0.01, reach.max()  # measured 0.0071; 0.088 in 6 pieces before


def test_a_spur_off_the_loop_of_a_closed_section_is_left_out():
    # closed/2D σ = 0.02, 600 points, fresh shape 91308: the trace closed its loop and
    # left a spur of 6 vertices 0.03 off it; the section is one loop
    seq = _circle(0.0, 359.0, 360)
    loop = _circle(0.0, 360.0, 73)
    spur = np.array([[1.0, 0.0], [1.05, 0.02], [1.1, 0.03]])
    V = np.vstack([loop[:-1], spur[1:]])
    paths = [[*range(72), 0], [0, 72, 73]]
    _, out = ordered_branch(V, paths, seq, r=0.05, closed=True)
    assert out == [paths[0]]
    pts, _ = synth_cloud("closed", dim=2, n=600, noise=0.02, ordered=True, seed=91308,
                         shape_seed=91308)
    assert len(trend_skeleton(pts.xyz, ordered=True, closed=True).branches) == 1


def test_a_stray_stored_out_of_turn_keeps_its_neighbours_position():
    # a straight sequence stored in order, with one point at position 3 that lies
    # beside position 60: the vertex next to it belongs at 60, the stray's 3 is out
    # of turn; open and round a loop (where positions wrap)
    x = np.column_stack([np.arange(100) * 0.01, np.zeros(100)])
    x[3] = [0.601, 0.001]
    tree = cKDTree(x)
    v = np.array([[0.6015, 0.0]])
    assert abs(int(stored_positions(tree, v)[0]) - 60) <= 1
    assert abs(int(stored_positions(tree, v, closed=True)[0]) - 60) <= 1
    assert int(stored_positions(tree, np.array([[0.2, 0.0]]))[0]) == 20
    # near the seam of a loop the positions either side of it are in turn
    assert int(stored_positions(tree, np.array([[0.0, 0.0]]), closed=True)[0]) == 0


def test_an_ordered_scan_with_strays_in_the_band_is_traced_along_all_of_it():
    # variable_density/2D σ = 0.01, 5,000 points, 8 % outliers (fresh seed 86901): the
    # outliers the analysis keeps lie in the noise band, stored anywhere in the order;
    # one was the nearest stored point to a piece's end, and the chain dropped a third
    # of the section (the skeleton ran straight across it: auto.fit d% −924)
    pts, ref = synth_cloud("variable_density", dim=2, n=5000, noise=0.01, outliers=0.08,
                           ordered=True, seed=86901)
    a = analyze_cloud(pts.xyz, stored_ordered=True)
    res = trend_skeleton(pts.xyz[a.inliers], ordered=True)
    assert len(res.branches) == 1
    gap = cKDTree(res.branches[0]).query(ref.branches[0])[0]
    assert gap.max() < 0.05, gap.max()
    # … and a piece traced through strays near the sparse tip, its vertices' stored
    # positions all over the sequence (rank correlation 0.08), is left out of the
    # chain: it was laid before the main piece and the skeleton zig-zagged there
    # (auto.fit d% 68.8, the fixed Trend chain 90.9)
    far = polyline_distance(res.branches[0], [ref.branches[0]])
    assert far.max() < 0.045, far.max()  # 0.062 with it, 0.029 without


def test_a_piece_whose_positions_do_not_follow_the_order_fails_the_check():
    from curveflow.nodes.methods.trend.ordered import _follows_order

    rng = np.random.default_rng(87400)
    rising = np.sort(rng.integers(0, 5000, 40))
    assert _follows_order(rising) and _follows_order(rising[::-1])
    assert not _follows_order(rng.permutation(rising))
    assert _follows_order(rng.permutation(rising[:7])), "too short to tell"


def test_a_hairpin_at_the_sections_end_is_cut_to_the_stretch_that_follows_the_order():
    # the piece turns back at the section's first point and traces the band back up
    # 3·r beside itself (a hairpin of a sparse, wide tip): its head runs against the
    # order and is left out, so the branch passes along the section once
    seq = _line(0.0, 1.0, 201)
    fold = np.column_stack([np.linspace(0.15, 0.0, 7), np.full(7, 0.03)])
    V = np.vstack([fold, _line(0.0, 1.0, 41)[1:]])
    W, out = ordered_branch(V, [list(range(len(V)))], seq, r=0.05)
    branch = W[out[0]]
    # from the fold's turn at the section's first point (0, 0.03) on along the order
    np.testing.assert_array_equal(branch[0], [0.0, 0.03])
    assert np.abs(branch[1:, 1]).max() < 1e-12  # the fold back is gone
    assert np.all(np.diff(branch[:, 0]) > 0)
    np.testing.assert_allclose(branch[-1], seq[-1], atol=1e-12)


def test_of_a_hairpins_two_sides_the_one_on_the_stored_points_is_kept():
    # the fold runs back along the stored points, the stretch after it 0.03 beside
    # them (the tracer's first pass wandered through the band): the fold is kept, up to
    # its top, then the rest from its vertex nearest there
    seq = _line(0.0, 1.0, 201)
    fold = _line(0.15, 0.0, 7)
    beside = np.column_stack([np.linspace(0.025, 0.15, 6), np.full(6, 0.03)])
    V = np.vstack([fold, beside, _line(0.175, 1.0, 34)])
    W, out = ordered_branch(V, [list(range(len(V)))], seq, r=0.05)
    branch = W[out[0]]
    assert np.abs(branch[:, 1]).max() < 1e-12  # the side beside the points is gone
    assert np.all(np.diff(branch[:, 0]) > 0)
    np.testing.assert_allclose(branch[[0, -1]], seq[[0, -1]], atol=1e-12)


def test_a_short_hook_at_an_end_is_kept_for_the_stored_points_to_settle():
    seq = _line(0.0, 1.0, 201)
    V = np.vstack([[0.03, 0.004], _line(0.0, 1.0, 41)])  # 0.03 back: a hook within r
    W, out = ordered_branch(V, [list(range(len(V)))], seq, r=0.05)
    np.testing.assert_array_equal(W[out[0]], V)


def test_a_piece_is_turned_by_most_of_its_steps_not_by_one_end_vertex():
    # traced against the order but for its last vertex, whose nearest stored point is
    # far on (a loop's end vertex across the seam: closed/2D σ = 0.01, 400 points,
    # fresh shape 91410, positions 323, 321, …, 4, 397): by its end positions it ran
    # with the order, and the loop went round twice
    seq = _line(0.0, 1.0, 201)
    V = np.vstack([_line(0.9, 0.1, 33), [[0.95, 0.0]]])
    W, out = ordered_branch(V, [list(range(len(V)))], seq, r=0.05)
    branch = W[out[0]]
    assert np.all(np.diff(branch[:, 0]) > 0)  # one pass along the order
    np.testing.assert_allclose(branch[[0, -1]], seq[[0, -1]], atol=1e-12)


def test_a_short_tail_through_a_sparse_tip_is_smoothed_across_the_end_line():
    # the trace stops 0.06 (1.2·r) short; the stored points beyond are a sparse tip
    # whose noise (σ = 0.03) is as wide as it is long: smoothed along their own
    # principal lines they zig-zagged across the band (a hook the spline looped on)
    rng = np.random.default_rng(91600)
    tip = np.column_stack([np.sort(rng.uniform(0.94, 1.0, 12)), 0.03 * rng.standard_normal(12)])
    seq = np.vstack([_line(0.0, 0.94, 189)[:-1], tip])
    V = _line(0.0, 0.94, 48)
    W, out = ordered_branch(V, [list(range(len(V)))], seq, r=0.05)
    tail = W[out[0]][len(V):]
    assert len(tail) and tail[-1, 0] >= 0.98
    assert np.abs(tail[:, 1]).max() <= 0.5 * np.abs(tip[:, 1]).max()


@pytest.mark.parametrize(("kind", "sigma", "n", "seed", "far_max"), [
    # fresh shapes; the skeleton's farthest vertex from the truth before: 0.100 (a
    # hairpin at the sparse tip run off to a stray), 0.077 (round the loop twice),
    # 0.038 (a hook through the tip's stored points); measured after 0.030, 0.008, 0.007
    ("variable_density", 0.02, 1000, 91201, 0.04),
    ("closed", 0.01, 400, 91410, 0.02),
    ("variable_density", 0.01, 600, 91306, 0.015)])
def test_ordered_sections_of_fresh_shapes_keep_their_skeleton_in_the_band(
        kind, sigma, n, seed, far_max):
    pts, ref = synth_cloud(kind, dim=2, n=n, noise=sigma, ordered=True, seed=seed,
                           shape_seed=seed)
    res = trend_skeleton(pts.xyz, ordered=True, closed=pts.closed)
    assert len(res.branches) == 1
    assert polyline_distance(res.branches[0], ref.branches).max() <= far_max
    truth = float(np.linalg.norm(np.diff(ref.branches[0], axis=0), axis=1).sum())
    assert abs(length(res.branches[0]) / truth - 1.0) < 0.06
