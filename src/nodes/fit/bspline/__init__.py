"""Smoothing B-spline fit of an ordered point sequence (open or periodic).

The paper's methods output discrete point sets; "additional data processing algorithms
are required to produce a continuous curve" (§3.1). This is that step: a penalised
least-squares B-spline (P-spline, Eilers & Marx 1996) on a fixed knot vector, with the
smoothing weight chosen by Mallows' C_p / UBRE (the noise level given, or measured
point by point where it varies along the section: Σ = diag(σ̂ᵢ²)), or by generalised
cross-validation (GCV, Craven & Wahba 1979), or plain least squares.

One module per step: :mod:`.noise` (σ of the sequence, and along it), :mod:`.knots` (parameters and
knot vectors), :mod:`.system` (design matrix, penalty, banded normal equations, λ),
:mod:`.curve` (the fit of one sequence, sampling a curve), :mod:`.skeleton` (one spline
per skeleton branch, cut at corners).

Why not ``scipy.interpolate.make_splprep`` / ``splprep``: FITPACK's knot search needs
≈ 30 s for 100 000 points, repeated points break ``splprep``, and in scipy 1.17
``make_splprep(s=0, bc_type='periodic')`` silently returns a non-periodic spline. Here
one sparse design matrix (:meth:`scipy.interpolate.BSpline.design_matrix`), one m × m
banded normal matrix and ≈ 30 banded Cholesky factorisations of it (one per trial λ) fit
100 000 points in a fraction of a second.
"""

from curveflow.nodes.fit.bspline.curve import fit_bspline, sample_curve, sample_parameters
from curveflow.nodes.fit.bspline.noise import estimate_noise
from curveflow.nodes.fit.bspline.skeleton import fit_skeleton, inferred_intervals

__all__ = ["estimate_noise", "fit_bspline", "fit_skeleton", "inferred_intervals",
           "sample_curve", "sample_parameters"]
