"""Bad input and bad params of the numeric functions raise InputError (a user error: exit
2, no traceback) naming the field and showing the value; bugs stay other exceptions."""

from __future__ import annotations

import numpy as np
import pytest

from curveflow.graph import InputError
from curveflow.nodes.evaluate.deviation import deviation
from curveflow.nodes.fit.bspline import fit_bspline, fit_skeleton, sample_curve
from curveflow.nodes.geometry import moving_average
from curveflow.nodes.methods.crawling import crawling
from curveflow.nodes.methods.gravity import gravity_guided, gravity_ordered, gravity_stochastic
from curveflow.nodes.methods.normal_vector import normal_vector
from curveflow.nodes.methods.trend import trend_skeleton
from curveflow.nodes.preprocess import scan
from curveflow.nodes.synth.clouds import synth_cloud
from curveflow.nodes.synth.scan import vault_scan

RNG = np.random.default_rng(0)
LINE = np.column_stack([np.linspace(0, 1, 200), RNG.normal(0, 0.01, 200)])

CASES = [
    (lambda: trend_skeleton(LINE, radius=-1.0), ["radius", "-1"]),
    (lambda: trend_skeleton(LINE, step_factor=2.0), ["step_factor", "2"]),
    (lambda: trend_skeleton(LINE, radius=1e-5), ["radius", "increase radius"]),
    (lambda: crawling(LINE, neighbours=2), ["neighbours", "2"]),
    (lambda: crawling(LINE, step=9.0), ["step", "9"]),
    (lambda: gravity_ordered(LINE, half_window=-2), ["half_window", "-2"]),
    (lambda: gravity_stochastic(LINE, weights="heavy"), ["weights", "heavy"]),
    (lambda: gravity_stochastic(LINE, weights=-np.ones(200)), ["weights", "-1"]),
    (lambda: gravity_guided(LINE, [LINE[:, :1]]), ["guide", "1D"]),
    (lambda: gravity_guided(LINE, [LINE], joints="glue"), ["joints", "glue"]),
    (lambda: normal_vector(LINE, window=-1), ["window", "-1"]),
    (lambda: fit_bspline(LINE, degree=9), ["degree", "9"]),
    (lambda: fit_bspline(LINE, smoothing="spline"), ["smoothing", "spline"]),
    (lambda: fit_bspline(LINE, tolerance=1e-9), ["tolerance", "1e-09"]),
    (lambda: fit_bspline(LINE, n_control=1), ["n_control", "1"]),
    (lambda: sample_curve(fit_bspline(LINE), count=1), ["count", "1"]),
    (lambda: synth_cloud("spiral"), ["kind", "spiral"]),
    (lambda: vault_scan(n=100, sigma=-1.0), ["sigma", "-1"]),
    (lambda: scan.voxel_downsample(LINE, -0.1), ["voxel", "-0.1"]),
    (lambda: deviation(LINE, [LINE[:, :1].repeat(3, axis=1)], LINE), ["2D", "3D"]),
]


@pytest.mark.parametrize("call, words", CASES, ids=[w[0] for _, w in CASES])
def test_user_errors_are_input_errors_naming_field_and_value(call, words):
    with pytest.raises(InputError) as err:
        call()
    for w in words:
        assert w in str(err.value), f"{w!r} not in {err.value}"


def test_skeleton_fit_names_the_branch_and_keeps_the_cause():
    smooth = np.column_stack([np.linspace(0, 1, 200), np.zeros(200)])
    branches = [smooth, smooth[:6] + [0.0, 1.0]]
    with pytest.raises(InputError, match="skeleton branch 1") as err:
        fit_skeleton(branches, np.array([[0, 1], [2, 3]]), smoothing="lsq", n_control=50)
    assert isinstance(err.value.__cause__, InputError)


def test_programming_errors_are_not_input_errors():
    with pytest.raises(ValueError) as err:
        moving_average(LINE, 2, ends="mirror")
    assert not isinstance(err.value, InputError)
