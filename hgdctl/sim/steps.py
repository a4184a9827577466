"""The fixed-step policy of the RK4 simulator: step from the fastest mode, stability checked along the run."""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

#: RK4's stability limit on the negative real axis, |lambda| h <= 2.785.
RK4_REAL_LIMIT = 2.785
#: Automatic step, accuracy: |lambda_max| h at x0 is kept at or below this.
AUTO_STEP_RATIO = 0.5
#: Automatic step, stability: |lambda_max| h along the run is kept at or below this (< 2.785).
AUTO_STABILITY_RATIO = 2.0
#: Automatic step: at most this many refinements after the first (pilot) run.
AUTO_STEP_REFINEMENTS = 3
#: The step check looks at the states up to this many times more often than the log.
DENSE_CHECK = 20
#: The automatic step is never refined below this (s); a loop that needs less is warned about.
MIN_AUTO_STEP = 1e-8
#: The automatic step never exceeds this (s).
MAX_AUTO_STEP = 1e-5


def max_spectral_radius(jac: np.ndarray, chunk: int = 256) -> float:
    """Exact max over k of the spectral radius of jac[k] (N x m x m), computing few eigenvalues.

    rho(J) <= ||D^-1 J D||_inf for any diagonal D; with D balancing the first matrix the
    bound is tight, and matrices whose bound is below the best radius found are skipped.
    """
    _, (scale, _) = scipy.linalg.matrix_balance(jac[0], permute=False, separate=True)
    bound = np.max(np.sum(np.abs(jac * (scale[None, None, :] / scale[None, :, None])), axis=2), axis=1)
    order = np.argsort(-bound)
    best = 0.0
    for start in range(0, order.size, chunk):
        idx = order[start : start + chunk]
        if bound[idx[0]] <= best:
            break
        best = max(best, float(np.max(np.abs(np.linalg.eigvals(jac[idx])))))
    return best


def nice_floor(h: float) -> float:
    """Largest 1, 2 or 5 times a power of ten not above h."""
    exp = math.floor(math.log10(h))
    for mant in (5.0, 2.0, 1.0):
        if mant * 10**exp <= h * (1 + 1e-12):
            return mant * 10**exp
    return 10**exp  # pragma: no cover
