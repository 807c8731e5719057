"""fit.primitives depends on its input only: not on what the process ran before it.

SciPy's MINPACK read one value past the Jacobian (see curveflow.nodes.primitives.lm),
so the same cloud gave another chain after other clouds had been fitted (the angular
cloud below: 3 pieces, BIC 1630.49 alone, 1630.52–1630.57 after other work or with
the heap filled differently). glibc's MALLOC_PERTURB_ fills freed and new heap blocks
with a given byte: a result that changes with it reads memory it never wrote.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np

import curveflow.nodes  # noqa: F401  (registers the nodes)
from curveflow.graph.registry import REGISTRY
from curveflow.nodes.primitives.lm import levenberg_marquardt
from curveflow.nodes.synth.clouds import synth_cloud

SPEC = REGISTRY.get("fit.primitives")
# the cloud of the report: unordered, so order_points runs too
CLOUD = {"kind": "angular", "dim": 2, "n": 1500, "noise": 0.015, "seed": 81035}
SCRIPT = """
import numpy as np
import curveflow.nodes
from curveflow.graph.registry import REGISTRY
from curveflow.nodes.synth.clouds import synth_cloud
spec = REGISTRY.get("fit.primitives")
out = spec.run(spec.params(), points=synth_cloud(**{cloud!r})[0])
print(np.concatenate([c.sample(400).ravel() for c in out["curves"]]).tobytes().hex())
"""


def _fingerprint(out: dict) -> str:
    return np.concatenate([c.sample(400).ravel() for c in out["curves"]]).tobytes().hex()


def _in_fresh_process(perturb: str | None) -> str:
    env = {k: v for k, v in os.environ.items() if k != "MALLOC_PERTURB_"}
    if perturb is not None:
        env["MALLOC_PERTURB_"] = perturb
    done = subprocess.run([sys.executable, "-c", SCRIPT.format(cloud=CLOUD)], env=env,
                          capture_output=True, text=True, check=True, timeout=600)
    return done.stdout.strip()


def test_the_same_cloud_gives_the_same_curves_whatever_ran_before() -> None:
    # this process has run other fits (and other tests) first; the fresh ones have not,
    # and two of them start from a heap filled with another byte
    other = synth_cloud("smooth_joints", dim=2, n=1500, noise=0.02, seed=81700)[0]
    SPEC.run(SPEC.params(), points=other)
    here = _fingerprint(SPEC.run(SPEC.params(), points=synth_cloud(**CLOUD)[0]))
    fresh = [_in_fresh_process(p) for p in (None, "77", "200")]
    assert fresh == [here] * 3


def test_levenberg_marquardt_keeps_scipys_answer_on_a_well_posed_fit() -> None:
    # the extra zero column changes nothing but the LM parameter's lower bound: the
    # optimum of a well-posed problem is SciPy's to its tolerance
    from scipy.optimize import least_squares

    rng = np.random.default_rng(81701)
    t = np.linspace(0.0, 3.0, 200)
    y = 2.0 * np.exp(-0.7 * t) + 0.01 * rng.standard_normal(len(t))

    def fun(b: np.ndarray) -> np.ndarray:
        return b[0] * np.exp(-b[1] * t) - y

    def jac(b: np.ndarray) -> np.ndarray:
        e = np.exp(-b[1] * t)
        return np.column_stack([e, -b[0] * t * e])

    ours = levenberg_marquardt(fun, np.array([1.0, 0.1]), jac)
    scipys = least_squares(fun, np.array([1.0, 0.1]), jac=jac, method="lm", x_scale="jac")
    assert ours.x.shape == (2,) and ours.jac.shape == (200, 2) and ours.grad.shape == (2,)
    np.testing.assert_allclose(ours.x, scipys.x, rtol=1e-7)
    assert abs(ours.cost - scipys.cost) <= 1e-9 * scipys.cost
