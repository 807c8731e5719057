"""Levenberg–Marquardt (SciPy's MINPACK) whose result depends on its arguments only.

SciPy's C translation of MINPACK (checked on 1.17.1) reads one value past the end of
the Jacobian: ``qrfac``, recomputing the norm of a column k whose remaining part has
nearly vanished (``0.05 (rdiag_k / wa_k)² ≤ ε``, a column nearly in the span of the
ones already factored), sums m − j values from row j + 1 (0-based), one more than the
column holds below the diagonal. The extra value is the next column's first entry,
or, for the last column, whatever the heap holds past the array (valgrind: "invalid
read of size 8, 0 bytes after" the Jacobian's block). That norm steers the column
pivoting, so the step, and every decision taken on the fit, then depends on what the
process allocated before: measured, a 6-piece chain fitted to the same points from the
same start gave six different RSS in 20 runs (7.12331–7.12366), and fit.primitives on
one angular cloud gave different chains after other clouds had been fitted.

The cure here: an extra parameter whose Jacobian column is exactly zero, placed last.
A zero column is never pivoted (pivots need a larger norm) and never renormed (the
recomputation skips a zero norm), so it stays the last column and the read past the
array never happens; the one-past read of any other column is its neighbour's first
entry, the same in every run. The extra parameter has no effect on the residuals and
its step is zero. What changes against the plain call: MINPACK's ``lmpar`` sees a
rank-deficient R and takes its lower bound on the LM parameter as 0, so the iterates
differ at the level of its tolerance (the fit's optimum does not move).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.optimize import OptimizeResult, least_squares

__all__ = ["levenberg_marquardt"]


def levenberg_marquardt(fun: Callable[..., np.ndarray], x0: np.ndarray,
                        jac: Callable[..., np.ndarray], args: tuple[Any, ...] = (),
                        max_nfev: int | None = None, ftol: float = 1e-8) -> OptimizeResult:
    """``least_squares(fun, x0, jac, args, method="lm", x_scale="jac", max_nfev, ftol)``
    with one zero Jacobian column appended (see the module notes); the result's ``x``
    (n,), ``jac`` (m, n) and ``grad`` (n,) are those of the n parameters given.
    ``max_nfev`` None: SciPy's default for n parameters, 100 n."""
    x0 = np.asarray(x0, dtype=np.float64)
    n = len(x0)

    def residuals(b: np.ndarray, *a: Any) -> np.ndarray:
        return fun(b[:n], *a)

    def jacobian(b: np.ndarray, *a: Any) -> np.ndarray:
        j = jac(b[:n], *a)
        out = np.zeros((j.shape[0], n + 1))
        out[:, :n] = j
        return out

    sol = least_squares(residuals, np.append(x0, 0.0), jac=jacobian, args=args,
                        method="lm", x_scale="jac",
                        max_nfev=100 * n if max_nfev is None else max_nfev, ftol=ftol)
    sol.x, sol.jac, sol.grad = sol.x[:n], sol.jac[:, :n], sol.grad[:n]
    sol.active_mask = sol.active_mask[:n]
    return sol
