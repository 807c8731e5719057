"""A merge's screen counts the points the neighbours take back: the one piece that
would replace a run is judged on the run's points, each at its distance to that piece
or to the neighbouring pieces drawn on into the run, the nearer."""

from __future__ import annotations

from itertools import pairwise

from curveflow.nodes.arch.synth import arch_sample
from curveflow.nodes.primitives.chain import ChainSpec, fit_chain, initial_beta
from curveflow.nodes.primitives.nodes import fit_branch
from curveflow.nodes.primitives.select import KINDS


def test_a_half_ellipse_whose_haunch_ran_down_the_jamb_merges_into_one() -> None:
    """bench_primitives' elliptical section (600 points, σ = 1 % of the span, seed
    9034): before, the search stopped at line, ellipse, arc, line (BIC 633.8) — the
    arc ran 0.14 of the span down the right jamb to a corner, and the one ellipse fitted
    to the points of ellipse + arc bent to that stretch of jamb, so the screen never
    tried the merge that leads to the true chain (BIC 625.6)."""
    s = arch_sample("elliptical", n=600, sigma=0.01, outliers=0.0, seed=9034)
    fit, sigma = fit_branch(s.xyz, None, KINDS)
    assert tuple(p.kind for p in fit.pieces) == ("line", "ellipse", "line"), fit.log
    assert fit.corners == (False, False), fit.log
    true = ChainSpec(tuple(p.kind for p in s.pieces),
                     tuple(bool(a.tangent([1])[0] @ b.tangent([0])[0] < 1 - 1e-9)
                           for a, b in pairwise(s.pieces)))
    oracle = fit_chain(s.xyz[fit.inliers], true, initial_beta(true, s.pieces), sigma)
    assert fit.bic <= oracle.bic + 0.1, (fit.bic, oracle.bic)
