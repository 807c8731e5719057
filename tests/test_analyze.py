"""analyze.cloud (Table 3 attributes) and auto.fit (targeted method selection)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from curveflow.graph import REGISTRY
from curveflow.nodes.analyze.cloud import analyze_cloud
from curveflow.nodes.analyze.compare import compare_methods, summarise
from curveflow.nodes.evaluate.deviation import deviation
from curveflow.nodes.evaluate.nodes import as_polylines
from curveflow.nodes.preprocess.order import order_points
from curveflow.nodes.synth.clouds import synth_cloud
from curveflow.nodes.synth.suites import classification_suite, comparison_suite
from curveflow.nodes.types import Points


def test_classification_accuracy_on_fixed_suite():
    clouds = list(classification_suite())
    assert len(clouds) >= 60
    wrong = [(c.label, analyze_cloud(c.points.xyz).data["distribution"]) for c in clouds]
    wrong = [(lab, got) for (lab, got), c in zip(wrong, clouds) if got != c.kind]
    acc = 1 - len(wrong) / len(clouds)
    assert acc >= 0.9, wrong


def test_report_node_is_json_and_explains():
    pts, _ = synth_cloud("branching", dim=2, n=1500, noise=0.01, seed=3)
    spec = REGISTRY.get("analyze.cloud")
    rep = spec.run(spec.params(), points=pts)["report"]
    json.dumps(rep.to_json())
    assert rep["distribution"] == "branching" and rep["n_junctions"] == 1
    assert "branching" in rep.text and rep["is_curve"]


def test_dimension_and_plane_of_a_tilted_section():
    pts, _ = synth_cloud("closed", dim=2, n=1500, noise=0.01, seed=4)
    normal = np.array([1.0, 2.0, 2.0]) / 3.0
    u = np.cross(normal, [0.0, 0.0, 1.0])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    xyz = np.array([5.0, -2.0, 1.0]) + pts.xyz[:, :1] * u + pts.xyz[:, 1:] * v
    xyz += 0.002 * np.random.default_rng(0).standard_normal(xyz.shape)
    d = analyze_cloud(xyz).data
    assert d["dimension"] == 2 and d["distribution"] == "closed"
    assert abs(np.dot(d["plane"]["normal"], normal)) > 0.999
    d3 = analyze_cloud(synth_cloud("closed", dim=3, n=1500, noise=0.01, seed=4)[0].xyz).data
    assert d3["dimension"] == 3


def test_organised_flag_follows_the_stored_order():
    ordered, _ = synth_cloud("open", n=1000, noise=0.01, ordered=True, seed=5)
    shuffled, _ = synth_cloud("open", n=1000, noise=0.01, ordered=False, seed=5)
    assert analyze_cloud(ordered.xyz).data["organised"]
    assert not analyze_cloud(shuffled.xyz).data["organised"]


@pytest.mark.parametrize("kind", ["open", "closed", "smooth_joints", "angular"])
@pytest.mark.parametrize("sigma", [0.005, 0.02])
@pytest.mark.parametrize("dim", [2, 3])
def test_noise_estimate_within_factor_1_5(kind, sigma, dim):
    pts, _ = synth_cloud(kind, dim=dim, n=2000, noise=sigma, seed=6)
    est = analyze_cloud(pts.xyz).data["noise"]
    assert sigma / 1.5 <= est <= 1.5 * sigma


def test_resolution_and_outliers():
    from curveflow.nodes.geometry import polyline_distance

    pts, ref = synth_cloud("open", n=2000, noise=0.01, outliers=0.05, seed=7)
    a = analyze_cloud(pts.xyz)
    truth = pts.attributes["outlier"]
    far = truth & (polyline_distance(pts.xyz, list(ref.branches)) > 0.1)
    flagged = ~a.inliers
    assert (flagged & truth).sum() >= 0.9 * flagged.sum()  # precision
    assert (flagged & far).sum() >= 0.6 * far.sum()  # isolated outliers are found
    assert 0 < a.data["outlier_fraction"] <= 0.05
    assert a.data["resolution"] > 0


@pytest.mark.parametrize("kind", ["open", "closed", "branching", "angular",
                                  "variable_density"])
@pytest.mark.parametrize("dim", [2, 3])
def test_scattered_outliers_are_found_and_inliers_kept(kind, dim):
    # 5 % uniform outliers form a scatter whose points neighbour each other: the
    # isolation test alone found ~11 % of them; the skeleton-distance pass finds most
    from curveflow.nodes.geometry import polyline_distance

    pts, ref = synth_cloud(kind, dim=dim, n=2000, noise=0.01, outliers=0.05, seed=3)
    truth = pts.attributes["outlier"]
    far = truth & (polyline_distance(pts.xyz, list(ref.branches)) > 0.1)
    flagged = ~analyze_cloud(pts.xyz).inliers
    assert (flagged & far).sum() >= 0.7 * far.sum()
    assert (flagged & ~truth).sum() <= 0.005 * (~truth).sum()



@pytest.mark.parametrize("dim", [2, 3])
def test_the_sparse_tips_of_ordered_sections_are_no_outliers(dim):
    # at 400 points (density ratio 10) the sparse end has about one point per skeleton
    # voxel, so the skeleton has no vertex there and the distance test flagged it
    # (20 and 21 of these 2000 clean points before); in an ordered section those
    # points continue their sequence neighbours' line and spacing: they are its end
    from curveflow.nodes.preprocess.order import order_points

    flagged = kept_unordered = 0
    for seed in range(76200, 76205):
        pts, _ = synth_cloud("variable_density", dim=dim, n=400, noise=0.003, seed=seed)
        x = pts.xyz[order_points(pts.xyz)[0]]
        a = analyze_cloud(x, stored_ordered=True)
        assert a.organised
        flagged += int((~a.inliers).sum())
        shuffled = analyze_cloud(x[np.random.default_rng(seed).permutation(len(x))])
        kept_unordered += int(shuffled.inliers.sum())
    assert flagged <= 8  # measured 2 (2D) and 7 (3D) of 2000
    assert kept_unordered < 2000 - flagged  # the rule needs the order


@pytest.mark.parametrize(("dim", "seed"), [(2, 76525), (3, 76537)])
def test_an_ordered_loop_the_skeleton_broke_is_closed(dim, seed):
    # at 400 points a Poisson gap of the sampling breaks the skeleton (its leaves
    # farther apart than the loop test's reach; read as open / smooth joints before),
    # but the stored order steps across the gap
    from curveflow.nodes.preprocess.order import order_points

    pts, _ = synth_cloud("closed", dim=dim, n=400, noise=0.003, seed=seed)
    x = pts.xyz[order_points(pts.xyz)[0]]
    assert analyze_cloud(x, stored_ordered=True).distribution == "closed"


@pytest.mark.parametrize("kind", ["open", "smooth_joints", "variable_density"])
@pytest.mark.parametrize("dim", [2, 3])
def test_an_ordered_open_section_is_not_closed_by_its_order(kind, dim):
    from curveflow.nodes.preprocess.order import order_points

    for seed in (76540, 76541):
        pts, _ = synth_cloud(kind, dim=dim, n=400, noise=0.003, seed=seed)
        x = pts.xyz[order_points(pts.xyz)[0]]
        assert not analyze_cloud(x, stored_ordered=True).closed


@pytest.mark.parametrize("kind", ["open", "closed", "variable_density"])
@pytest.mark.parametrize("dim", [2, 3])
def test_an_ordered_section_still_loses_its_outliers(kind, dim):
    # outliers stored in sequence lie off their neighbours' line, and where the
    # skeleton has support its distance test stands
    from curveflow.nodes.geometry import polyline_distance
    from curveflow.nodes.preprocess.order import order_points

    pts, ref = synth_cloud(kind, dim=dim, n=2000, noise=0.01, outliers=0.05, seed=76020)
    idx, _ = order_points(pts.xyz)
    x, truth = pts.xyz[idx], pts.attributes["outlier"][idx]
    far = truth & (polyline_distance(x, list(ref.branches)) > 0.1)
    a = analyze_cloud(x, stored_ordered=True)
    assert a.organised
    flagged = ~a.inliers
    assert (flagged & far).sum() >= 0.8 * far.sum()
    assert (flagged & ~truth).sum() <= 0.005 * (~truth).sum()


_rng = np.random.default_rng(1)
NOT_CURVES = {
    "square blob": _rng.uniform(0, 1, (3000, 2)),
    "ball": _rng.normal(size=(3000, 3)),
    "plane patch": np.column_stack([_rng.uniform(0, 1, (3000, 2)), 0.001 * _rng.normal(
        size=3000)]),
    "two points": np.array([[0.0, 0.0], [1.0, 1.0]]),
}


@pytest.mark.parametrize("name", list(NOT_CURVES))
def test_not_a_curve_is_reported_and_refused(name):
    xyz = NOT_CURVES[name]
    d = analyze_cloud(xyz).data
    assert d["is_curve"] is False and d["reason"]
    spec = REGISTRY.get("auto.fit")
    with pytest.raises(ValueError, match="not a curve"):
        spec.run(spec.params(), points=Points(xyz))


def test_auto_fit_node_outputs():
    pts, _ = synth_cloud("branching", dim=3, n=1500, noise=0.01, seed=8)
    spec = REGISTRY.get("auto.fit")
    out = spec.run(spec.params(goal="topology"), points=pts)
    assert len(out["curves"]) == 3
    assert out["report"]["chain"] in ("trend", "trend_gravity")
    assert "Trend" in out["report"].text


@pytest.fixture(scope="module")
def comparison():
    return summarise(compare_methods(comparison_suite(800)))


def test_auto_within_3_points_of_best_fixed_chain_per_type(comparison):
    s = comparison
    for k in s["kinds"]:
        best = s["best"][k]
        d_best, cov_best, _ = s["mean"][(k, best)]
        d_auto, cov_auto, _ = s["mean"][(k, "auto")]
        assert d_auto >= d_best - 3.0, (k, best, d_best, d_auto)
        assert cov_auto >= cov_best - 3.0, (k, best, cov_best, cov_auto)


def test_auto_beats_every_fixed_chain_on_average(comparison):
    s = comparison
    for ch in s["chains"]:
        if ch != "auto":
            assert s["overall"]["auto"] > s["overall"][ch], (ch, s["overall"])


def test_sections_of_the_hbim_scan_are_read_as_angular_profiles():
    """A section of the synthetic vault (walls, floor, semicircular vault) is a planar
    curve of the corridor's perimeter with sharp floor/wall corners."""
    scan, sec = REGISTRY.get("synth.scan"), REGISTRY.get("preprocess.section")
    cloud = scan.run(scan.params(n=300_000, seed=0))["points"]
    sections = sec.run(sec.params(origin=(1.0, 0, 0), normal=(1, 0, 0), thickness=0.2,
                                  spacing=4.0, count=5), points=cloud)["sections"]
    perimeter = 4.0 + 2 * 3.0 + np.pi * 2.0  # floor, two walls, vault of radius 2 m
    for s in sections:
        a = analyze_cloud(s.xyz)
        d = a.data
        assert d["is_curve"] and d["dimension"] == 2
        # the corridor's perimeter is a loop: closed where order_points' loop test finds
        # it whole (fit.primitives and the spline chain close it by the same test),
        # open where occlusion holes cut it; angular (floor/wall corners) either way
        assert "angular" in d["features"], d["features"]
        assert a.closed == order_points(s.xyz[a.inliers])[1]
        assert d["distribution"] == ("closed" if a.closed else "angular"), d["distribution"]
        # occlusion holes can cut a piece out of a section, never add length
        assert 0.75 * perimeter < d["length"] < 1.06 * perimeter, d["length"]
        for c in d["corners"]:  # corners sit where the floor meets a wall
            y, z = c["position"]
            assert abs(abs(y) - 2.0) < 0.1 and abs(z) < 0.1, c


def test_a_noisy_dirty_section_is_still_a_curve():
    # σ = 0.03 and 5 % scattered outliers: a few outliers in every neighbourhood used to
    # swamp λ₂, so no neighbourhood looked elongated and the cloud was refused
    pts, _ = synth_cloud("angular", dim=2, n=8000, noise=0.03, outliers=0.05, seed=7)
    a = analyze_cloud(pts.xyz)
    assert a.data["is_curve"], a.data["reason"]


def _raster_section(angle_deg: float, seed: int, sigma: float = 0.003, thickness: float = 0.05
                    ) -> tuple[np.ndarray, np.ndarray]:
    """A barrel vault (radius 2, 4 long) scanned in straight raster lines in its
    (length, arc) parameter plane — 0°: each line sweeps the whole profile, 90°: the
    lines run along the vault — sliced across at mid-length. Returns the section's
    (y, z) points in scan order and the permutation that puts them in curve order."""
    rng = np.random.default_rng(seed)
    radius, arc = 2.0, 2.0 * np.pi
    a = np.deg2rad(angle_deg)
    along, across = np.array([np.sin(a), np.cos(a)]), np.array([np.cos(a), -np.sin(a)])
    box = np.array([[0, 0], [4, 0], [0, arc], [4, arc]])
    t = np.arange((box @ along).min() - 1, (box @ along).max() + 1, 0.005)
    lines = [o * across + t[:, None] * along
             for o in np.arange((box @ across).min(), (box @ across).max(), 0.01)]
    uv = np.vstack([p[(p[:, 0] >= 0) & (p[:, 0] <= 4) & (p[:, 1] >= 0) & (p[:, 1] <= arc)]
                    for p in lines])
    theta = uv[:, 1] / radius
    xyz = np.column_stack([uv[:, 0], radius * np.cos(theta), radius * np.sin(theta)])
    xyz += sigma * rng.standard_normal(xyz.shape)
    cut = np.abs(xyz[:, 0] - 2.0) < thickness / 2
    return xyz[cut][:, 1:], np.argsort(theta[cut])


@pytest.mark.parametrize("angle", [0.0, 30.0])
@pytest.mark.parametrize("seed", [21, 22])
def test_a_section_in_scan_line_order_is_not_organised(angle, seed):
    # consecutive scan points are close (the old step test called this ordered), but the
    # order sweeps the profile once per scan line (0°) or zig-zags along it (30°)
    section, curve_order = _raster_section(angle, seed)
    scan = analyze_cloud(section).data
    assert scan["consecutive_ratio"] <= 5.0 and not scan["organised"], scan["order_crossings"]
    ordered = analyze_cloud(section[curve_order]).data
    assert ordered["organised"] and ordered["order_crossings"] == 1


def test_ordered_synthetic_curves_of_every_kind_are_organised():
    from curveflow.nodes.synth.clouds import KINDS

    for kind in (k for k in KINDS if k != "branching"):
        for dim, sigma, n in ((2, 0.003, 400), (3, 0.03, 5000)):
            pts, _ = synth_cloud(kind, dim=dim, n=n, noise=sigma, ordered=True, seed=31)
            d = analyze_cloud(pts.xyz).data
            assert d["organised"], (kind, dim, sigma, d["consecutive_ratio"],
                                    d["order_crossings"])


@pytest.mark.parametrize("kind", ["open", "closed", "smooth_joints", "angular",
                                  "variable_density"])
@pytest.mark.parametrize("dim, sigma, n", [(2, 0.01, 1500), (3, 0.03, 400)])
def test_an_ordered_section_with_strays_in_its_order_is_organised(kind, dim, sigma, n):
    # 2 % of the stored points replaced by uniform outliers, in place: the ones the
    # outlier test keeps (near the band, their feet anywhere along it) are excursions
    # of one point out of the order, not passes (fresh seeds 88200-88202: 46 of 90 such
    # sections read as unorganised, median 3 crossings)
    pts, _ = synth_cloud(kind, dim=dim, n=n, noise=sigma, outliers=0.02, ordered=True,
                         seed=88233)
    d = analyze_cloud(pts.xyz).data
    assert d["organised"], (d["consecutive_ratio"], d["order_crossings"])
    assert not analyze_cloud(pts.xyz[np.random.default_rng(0).permutation(n)]).data.get(
        "organised")


def test_points_out_of_an_organised_order_are_outliers_of_the_sequence():
    # five stored points swapped for points of the band far along the curve: the
    # distance test keeps them (they lie in the band), the order does not
    xy = _noisy_arc(5, n=800, sigma=0.005)
    xy = xy[np.argsort(np.arctan2(xy[:, 1], xy[:, 0]) % (2 * np.pi))]
    strays = np.array([100, 250, 251, 500, 700])
    xy[strays] = xy[[600, 20, 700, 60, 150]] + [[0.002, 0.0]]
    a = analyze_cloud(xy, stored_ordered=True)
    assert a.data["organised"] and not a.inliers[strays].any()
    assert np.delete(a.inliers, strays).all()


def test_probe_crossings_count_runs_not_single_strays():
    from curveflow.nodes.analyze.profile import _probe_crossings

    s = np.linspace(0.0, 1.0, 200)
    probes = np.array([0.25, 0.5, 0.75])
    strays = s.copy()
    strays[[20, 100, 101, 180]] = [0.95, 0.02, 0.98, 0.05]  # one, two, one point out
    assert _probe_crossings(strays, probes, 0.01, None).tolist() == [1, 1, 1]
    back = s.copy()
    back[120:123] = 0.02  # a run of three back to the start: a pass there and back
    assert _probe_crossings(back, probes, 0.01, None).tolist() == [3, 3, 1]
    sweeps = np.concatenate([s, s[::-1], s])  # three scan lines
    assert _probe_crossings(sweeps, probes, 0.01, None).tolist() == [3, 3, 3]


def _noisy_arc(seed: int, radius: float = 0.5, span: float = 1.5 * np.pi, n: int = 500,
               sigma: float = 0.01) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = rng.uniform(0.0, span, n)
    xy = radius * np.column_stack([np.cos(t), np.sin(t)])
    return xy + sigma * rng.standard_normal(xy.shape)


@pytest.mark.parametrize("seed", [2001, 2002, 2003, 2004, 2005, 2006])
def test_topology_goal_keeps_a_plain_noisy_arc_one_curve(seed):
    # a 270° arc: the trace split it at false corners (and, with a spur, at a false
    # junction) although the analysis found neither
    spec = REGISTRY.get("auto.fit")
    out = spec.run(spec.params(goal="topology"), points=Points(_noisy_arc(seed)))
    assert out["report"]["n_junctions"] == 0
    assert len(out["curves"]) == 1


def test_prune_removes_noise_spurs_and_joins_the_arc():
    from curveflow.nodes.analyze.topology import prune_spurs
    from curveflow.nodes.types import Skeleton

    arc = np.column_stack([np.linspace(0, 2, 41), np.zeros(41)])
    left, right = arc[:21], arc[20:]
    spur = np.array([[1.0, 0.0], [1.05, 0.04], [1.1, 0.05]])  # 0.11 long, inside the band
    branch = np.array([[1.0, 0.0], [1.0, 0.5], [1.0, 1.0]])  # a real arm
    nodes = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [1.1, 0.05], [1.0, 1.0]])
    flags = (np.zeros(20, bool), np.r_[True, np.zeros(19, bool)], np.zeros(2, bool),
             np.zeros(2, bool))
    sk = Skeleton(nodes, (left, right, spur, branch), [[0, 1], [1, 2], [1, 3], [1, 4]],
                  inferred=flags)
    kept = prune_spurs(sk, band=0.2)
    assert len(kept.branches) == 3 and len(kept.junctions) == 1  # the arm stays
    bare = prune_spurs(Skeleton(nodes[:4], (left, right, spur), [[0, 1], [1, 2], [1, 3]],
                                inferred=flags[:3]), band=0.2)
    assert len(bare.branches) == 1 and len(bare.junctions) == 0
    np.testing.assert_allclose(bare.branches[0], arc)  # joined through the old junction
    assert bare.inferred[0].sum() == 1 and bare.inferred[0][20]
    # a junction the analysis did not find goes with its shortest arm
    assert len(prune_spurs(sk, band=0.2, junctions=[]).junctions) == 0
    assert len(prune_spurs(sk, band=0.2, junctions=[[1.02, 0.01]]).junctions) == 1


@pytest.mark.parametrize("seed", [41, 42, 43])
def test_sketch_of_a_branching_3d_crack_keeps_every_branch(seed):
    from curveflow.nodes.analyze.compare import topology

    pts, _ = synth_cloud("branching", dim=3, n=2000, noise=0.01, seed=seed)
    spec = REGISTRY.get("auto.fit")
    tol = 2.0 * analyze_cloud(pts.xyz).scale.radius
    sketch = spec.run(spec.params(goal="sketch"), points=pts)
    accurate = spec.run(spec.params(goal="accurate"), points=pts)
    assert topology(sketch["curves"], tol) == topology(accurate["curves"], tol) == (1, 3, 0)
    assert sketch["report"]["chain"].startswith("trend")


def test_the_same_points_are_analysed_once_and_the_analysis_cannot_be_changed(monkeypatch):
    """auto.fit analyses the cloud to choose its chain, and the chain's analyze.inliers
    step (a dirty cloud) analyses the same points again: one analysis serves both."""
    import curveflow.nodes.analyze.cloud as cloud

    pts, _ = synth_cloud("open", dim=3, n=1500, noise=0.01, outliers=0.05, seed=77002)
    calls: list[int] = []
    analyse = cloud._analyze
    monkeypatch.setattr(cloud, "_analyze", lambda x, *a: calls.append(len(x)) or analyse(x, *a))
    cloud._RECENT.clear()
    xyz = np.array(pts.xyz)
    a = cloud.analyze_cloud(xyz, seed=3)
    assert cloud.analyze_cloud(xyz.copy(), seed=3) is a and calls == [len(xyz)]
    assert cloud.analyze_cloud(xyz, seed=4) is not a and len(calls) == 2  # other arguments
    assert xyz.flags.writeable, "the caller's array is left as it was"
    with pytest.raises(ValueError, match="read-only"):
        a.inliers[0] = not a.inliers[0]
    with pytest.raises(ValueError, match="read-only"):
        a.skeleton.paths[0][0, 0] += 1.0
    cloud._RECENT.clear()
    calls.clear()
    auto = REGISTRY.get("auto.fit")
    out = auto.run(auto.params(), points=Points(pts.xyz, ordered=True))
    assert out["curves"] and out["report"].data["outlier_fraction"] > 0, "a dirty cloud"
    assert calls == [len(pts)], "auto.fit and its analyze.inliers step: one analysis"


def test_a_clump_of_outliers_off_a_loop_is_no_branch():
    # closed/2D σ = 0.01, 1500 points, 5 % outliers (fresh seed 86831): a few outliers
    # 0.13 off the ellipse hung on the analysis skeleton by one 0.12 jump; counted,
    # the jump made them a branch, the cloud "branching", and auto.fit drew the strays
    # as a curve of their own (d% −368.6)
    pts, _ = synth_cloud("closed", dim=2, n=1500, noise=0.01, outliers=0.05, ordered=True,
                         seed=86831)
    a = analyze_cloud(pts.xyz, stored_ordered=True)
    assert a.data["n_junctions"] == 0 and a.data["distribution"] == "closed", a.data
    auto = REGISTRY.get("auto.fit")
    curves = auto.run(auto.params(), points=pts)["curves"]
    assert len(curves) == 1 and curves[0].closed


def test_a_stray_off_its_scattered_neighbours_line_is_no_lost_stretch():
    # open/2D σ = 0.02, 1500 points, 5 % outliers (fresh seed 86880): a stray 0.46
    # inside the arch whose eight nearest points, all outliers, happened to line up
    # (elongation 2.8, width 2.3 σ̂) was taken for a stretch the skeleton lost, 7 σ̂ off
    # their line; the ordered spline then ran through it (auto.fit d% −153.9)
    pts, ref = synth_cloud("open", dim=2, n=1500, noise=0.02, outliers=0.05, ordered=True,
                           seed=86880)
    a = analyze_cloud(pts.xyz, stored_ordered=True)
    assert not a.inliers[1208]
    auto = REGISTRY.get("auto.fit")
    out = auto.run(auto.params(), points=pts)
    [curve] = out["curves"]
    res, lines = as_polylines(curve)
    assert deviation(res, ref.branches, pts.xyz, lines)["d_percent"] >= 70
