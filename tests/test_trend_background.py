"""Trend's branches through the scattered background (methods/trend/background.py): a
branch ending free whose band holds hardly more points than the background puts there
is dropped; clean clouds keep every branch."""

from __future__ import annotations

import numpy as np
import pytest

from curveflow.nodes.geometry import polyline_distance
from curveflow.nodes.methods.trend import trend_skeleton
from curveflow.nodes.methods.trend.background import off_background
from curveflow.nodes.synth.clouds import synth_cloud


def _scene(rng: np.random.Generator, background: int) -> tuple[np.ndarray, np.ndarray,
                                                                list[tuple[int, int]]]:
    """A dense band along y = 0 (x ∈ [0, 1]), ``background`` points uniform in the unit
    square, and a trace: the band's branch (vertices 0–20), an arm from its middle up
    to y = 0.4 and a separate piece at y = 0.8."""
    band = np.column_stack([rng.uniform(0, 1, 2000), 0.005 * rng.standard_normal(2000)])
    pts = np.vstack([band, rng.uniform([0, -0.1], [1, 1], (background, 2))])
    main = np.column_stack([np.linspace(0, 1, 21), np.zeros(21)])
    arm = np.column_stack([np.full(12, 0.5), np.linspace(0.05, 0.4, 12)])
    piece = np.column_stack([np.linspace(0.2, 0.6, 9), np.full(9, 0.8)])
    V = np.vstack([main, arm, piece])
    edges = [(i, i + 1) for i in range(20)] + [(10, 21)] + \
        [(i, i + 1) for i in range(21, 32)] + [(i, i + 1) for i in range(33, 41)]
    return pts, V, edges


def test_branches_through_the_background_are_dropped() -> None:
    pts, V, edges = _scene(np.random.default_rng(93000), background=200)
    kept = off_background(V, edges, pts, r=0.05)
    assert sorted(kept) == sorted(edges[:20])


def test_a_cloud_without_background_keeps_every_branch() -> None:
    pts, V, edges = _scene(np.random.default_rng(93001), background=0)
    assert off_background(V, edges, pts, r=0.05) == edges


def test_an_arm_the_points_hold_is_kept() -> None:
    # the arm is a real branch (its own dense band), in the same background
    rng = np.random.default_rng(93002)
    pts, V, edges = _scene(rng, background=200)
    arm = np.column_stack([np.full(600, 0.5) + 0.005 * rng.standard_normal(600),
                           rng.uniform(0.0, 0.4, 600)])
    pts = np.vstack([pts, arm])
    kept = off_background(V, edges, pts, r=0.05)
    assert sorted(kept) == sorted(edges[:32])


@pytest.mark.parametrize(("kind", "sigma", "seed"), [
    # fresh unordered clouds with 8 % outliers; before: a second component 0.49 off
    # (d% −990.7 for Trend → spline), an arm from a junction out to the outliers 0.27
    # off (−488.8)
    ("open", 0.01, 91952), ("smooth_joints", 0.01, 91953)])
def test_trend_on_clouds_with_outliers_stays_on_the_curve(kind, sigma, seed) -> None:
    pts, ref = synth_cloud(kind, dim=2, n=1000, noise=sigma, outliers=0.08, seed=seed,
                           shape_seed=seed)
    res = trend_skeleton(pts.xyz)
    assert len(res.branches) == 1
    assert polyline_distance(res.branches[0], ref.branches).max() < 0.02  # 0.002, 0.009
