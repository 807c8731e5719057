"""auto.fit on noisy ordered sections that the geometry alone refuses.

At σ = 0.04 the cloud analysis judges an angular section by its geometry and refuses it
— no group size reaches elongation 2.5 (a group wide enough to cross the band spans a
corner), or its skeleton is short for the band — while the points come in a stored
order the Gravity chain follows (fresh shapes, 2026-12-18). The analysis now tests that
order (:mod:`curveflow.nodes.analyze.sequence`) and auto.fit runs Gravity along it; an
area, a blob or a tree in any order is still refused."""

from __future__ import annotations

import numpy as np
import pytest

from curveflow.graph.errors import InputError
from curveflow.graph.registry import REGISTRY
from curveflow.nodes.analyze.cloud import analyze_cloud
from curveflow.nodes.analyze.sequence import order_evidence
from curveflow.nodes.evaluate.deviation import deviation
from curveflow.nodes.fit.bspline.noise import noise_and_stride, stride_search
from curveflow.nodes.fit.nodes import _as_skeleton
from curveflow.nodes.synth.clouds import synth_cloud
from curveflow.nodes.types import Points

# Gravity → fit.bspline's d% on the stored order (the floors' chain), measured 2026-12-18
GRAVITY_D = {94900: 87.8, 94902: 89.8, 94903: 89.8}


def _fit(points: Points) -> dict:
    auto = REGISTRY.get("auto.fit")
    return auto.run(auto.params(), points=points)


@pytest.mark.parametrize("seed", sorted(GRAVITY_D))
def test_a_noisy_ordered_angular_section_is_fitted_along_its_order(seed: int) -> None:
    pts, ref = synth_cloud("angular", dim=2, n=1000, noise=0.04, ordered=True, seed=seed,
                           shape_seed=seed)
    a = analyze_cloud(pts.xyz, stored_ordered=True)
    assert not a.is_curve and a.follows_order, a.text  # the geometry alone refuses it
    out = _fit(pts)
    assert out["report"]["chain"] == "gravity_ordered"
    assert "geometry alone shows no curve" in out["report"].text
    lines = list(_as_skeleton(out["curves"]).branches)
    d = deviation(np.vstack(lines), ref.branches, pts.xyz, lines)["d_percent"]
    assert d >= 80, (seed, d, GRAVITY_D[seed])


def test_without_the_ordered_flag_the_order_is_reported_not_followed() -> None:
    # the same section with no ordered flag: still refused (the flag is the user's word
    # that the rows are a sequence), but the refusal says how to fit it along its order
    pts, _ = synth_cloud("angular", dim=2, n=1000, noise=0.04, ordered=True, seed=94900,
                         shape_seed=94900)
    a = analyze_cloud(pts.xyz, stored_ordered=False)
    assert a.along_order is not None and a.along_order.follows and not a.follows_order
    assert a.inliers.all()  # its strays are not taken out: the order is not used
    assert "--ordered" in a.text
    with pytest.raises(InputError, match=r"not a curve.*does follow one curve.*--ordered"):
        _fit(Points(pts.xyz))


_rng = np.random.default_rng(95100)


def _square_raster(n: int) -> np.ndarray:
    sq = _rng.uniform(0, 1, (n, 2))
    rows = np.floor(sq[:, 1] * int(np.sqrt(n))).astype(int)
    return sq[np.argsort(rows * 10 + np.where(rows % 2 == 0, sq[:, 0], 1 - sq[:, 0]))]


def _sorted_x(xyz: np.ndarray) -> np.ndarray:
    return xyz[np.argsort(xyz[:, 0])]


AREAS_IN_ORDER = {  # each fails one of the order's tests (module analyze.sequence)
    "square, random order": (_rng.uniform(0, 1, (3000, 2)), "no blocks"),
    "square, rows in serpentine order": (_square_raster(3000), "folds back"),
    "square sorted by x": (_sorted_x(_rng.uniform(0, 1, (3000, 2))), "no blocks"),
    "1 × 0.4 strip sorted by x": (
        _sorted_x(np.c_[_rng.uniform(0, 1, 3000), _rng.uniform(0, 0.4, 3000)]), "no blocks"),
    "plate sorted by x": (_sorted_x(np.c_[_rng.uniform(0, 1, (3000, 2)),
                                          _rng.uniform(0, 0.02, 3000)]), "no blocks"),
    "ball sorted by x": (_sorted_x(_rng.normal(size=(3000, 3))), "no blocks"),
}


@pytest.mark.parametrize("name", list(AREAS_IN_ORDER))
def test_an_area_flagged_ordered_is_still_refused(name: str) -> None:
    xyz, why = AREAS_IN_ORDER[name]
    a = analyze_cloud(xyz, stored_ordered=True)
    assert not a.is_curve and a.along_order is not None and not a.follows_order
    assert why in a.along_order.reason
    with pytest.raises(InputError, match=f"not a curve.*{why}"):
        _fit(Points(xyz, ordered=True))


def test_a_tree_in_branch_order_folds_back() -> None:
    # three branches stored one after another all meet at the junction: points there
    # have neighbours far along the order (measured 13-23 % on 95000-95001, σ 0.02-0.06)
    pts, _ = synth_cloud("branching", dim=2, n=1000, noise=0.04, ordered=True, seed=95101,
                         shape_seed=95101)
    e = order_evidence(pts.xyz)
    assert not e.follows and "folds back" in e.reason and e.fold_share > 0.05


def test_serpentine_scan_lines_are_sampling_not_noise() -> None:
    # 20 scan lines 0.05 apart, 50 points each, σ 0.002: consecutive points are 10 σ
    # apart, so the steps are the sampling's and the geometry's verdict stands
    xs = np.linspace(0, 1, 50)
    lines = [np.c_[xs if i % 2 == 0 else xs[::-1], np.full(50, 0.05 * i)] for i in range(20)]
    xyz = np.vstack(lines) + _rng.normal(0, 0.002, (1000, 2))
    e = order_evidence(xyz)
    assert not e.follows and "sampling, not the noise" in e.reason


def test_the_stride_search_says_whether_it_cohered() -> None:
    t = np.linspace(0, 1, 2000)
    line = np.c_[t, 0.2 * np.sin(3 * t)] + _rng.normal(0, 0.02, (2000, 2))
    found = stride_search(line)
    assert found.coheres and found.blocks >= 4 and found.coherence >= 0.9
    assert (found.sigma, found.stride) == noise_and_stride(line)
    assert abs(found.sigma - 0.02) < 0.004
    blob = stride_search(_rng.uniform(0, 1, (2000, 2)))
    assert not blob.coheres and blob.blocks < 4


def test_the_method_comparison_runs_the_ordered_chain_where_auto_fit_chooses_it() -> None:
    # the comparison's fixed chains all run on such a section (Normal Vector, the next
    # best, scored 77.0 on 94903), the ordered chain only as auto.fit's choice (89.8)
    from types import SimpleNamespace

    from curveflow.nodes.analyze.compare import compare_goals, compare_methods

    pts, ref = synth_cloud("angular", dim=2, n=1000, noise=0.04, ordered=True, seed=94903,
                           shape_seed=94903)
    cloud = SimpleNamespace(kind="angular", label="94903", points=pts, reference=ref)
    rows = {r["chain"]: r for r in compare_methods([cloud])}
    assert "gravity_ordered" not in rows and rows["auto"]["chosen"] == "gravity_ordered"
    assert rows["auto"]["d_percent"] >= max(r["d_percent"] for c, r in rows.items()
                                            if c != "auto") + 5
    goals = compare_goals([cloud])
    assert {g["chain"] for g in goals} == {"gravity_ordered"}
    assert all(g["topology"] == (0, 2, 0) for g in goals)  # one open curve, two free ends


def test_outliers_stored_in_the_sequence_are_left_out() -> None:
    # 3 % uniform outliers put in the stored order: those out of their place in it are
    # outliers to the analysis (measured on 95020: 27 of the 30, no curve point), so the
    # chain along the order does not average them in
    pts, _ = synth_cloud("angular", dim=2, n=1000, noise=0.04, outliers=0.03, ordered=True,
                         seed=95020, shape_seed=95020)
    a = analyze_cloud(pts.xyz, stored_ordered=True)
    assert a.follows_order
    truth = np.asarray(pts.attributes["outlier"], dtype=bool)
    flagged = ~np.asarray(a.inliers)
    assert (flagged & truth).sum() >= 0.8 * truth.sum()
    assert not (flagged & ~truth).any()
    assert a.data["along_order"]["n_strays"] >= 15
    assert "left out as outliers" in a.text
