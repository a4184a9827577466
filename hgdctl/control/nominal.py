"""[2] The nominal law u0 = -K x on the linear nominal (A, B), wrapping python-control.

``place`` wraps `control.place`, ``lqr`` wraps `control.lqr` (use them directly for
more options); ``mu`` is the paper's equivalent-control law u0 = (CB)^-1 (-CAx + mu_dot)
with mu = C x and mu_dot = -k mu, that is K = (CB)^-1 (CA + kC).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from hgdctl.control.spec import NominalSpec
from hgdctl.core.errors import DesignError

#: |CB| below this is treated as singular (units of C B).
SINGULAR_CB = 1e-12


@dataclass(frozen=True)
class NominalDesign:
    """A nominal state feedback and what it does on the nominal model."""

    method: str
    """``mu``, ``place`` or ``lqr``."""
    K: np.ndarray
    """Gain (m x n), u0 = -K x (V per unit of state)."""
    poles: np.ndarray
    """Closed-loop eigenvalues of A - B K, sorted by real part (1/s)."""
    damping: np.ndarray
    """Damping ratio of each pole."""
    beta0: float
    """beta0 of Assumption 3, |u0| <= beta0 + beta1 ||x|| (V); 0 for a linear law."""
    beta1: float
    """beta1 of Assumption 3 (V per unit ||x||): ||K||."""
    closed_loop: control.StateSpace
    """The nominal closed loop (A - B K, B, C_e, 0)."""


def mu_gain(A: np.ndarray, B: np.ndarray, C: np.ndarray, k: float, source: str = "<design>") -> np.ndarray:
    """Return K = (CB)^-1 (CA + kC) of the paper's mu = C x law."""
    C = np.atleast_2d(C)
    if B.shape[1] != 1:
        raise DesignError(source, "nominal.method", f"the mu law is single-input; the model has {B.shape[1]} inputs")
    cb = (C @ B).item()
    if abs(cb) < SINGULAR_CB:
        raise DesignError(source, "nominal.C", f"C B = {cb:.3g} is singular; C must weight the input row of B")
    return (C @ A + k * C) / cb


def _mu(spec: NominalSpec, A: np.ndarray, B: np.ndarray, source: str) -> np.ndarray:
    return mu_gain(A, B, np.array(spec.C), spec.k, source)


def _place(spec: NominalSpec, A: np.ndarray, B: np.ndarray, source: str) -> np.ndarray:
    im = spec.poles_im or (0.0,) * len(spec.poles)
    poles = np.array(spec.poles) + 1j * np.array(im)
    try:
        return np.atleast_2d(control.place(A, B, poles))
    except ValueError as exc:
        raise DesignError(source, "nominal.poles", f"cannot place these poles: {exc}") from None


def _lqr(spec: NominalSpec, A: np.ndarray, B: np.ndarray, source: str) -> np.ndarray:
    Q = np.diag(spec.Q) if spec.Q else np.eye(A.shape[0])
    K, _, _ = control.lqr(A, B, Q, spec.R * np.eye(B.shape[1]))
    return np.atleast_2d(K)


#: Nominal design methods by name: (spec, A, B, source) -> K (m x n).
NOMINAL_METHODS = {"mu": _mu, "place": _place, "lqr": _lqr}


def design_nominal(spec: NominalSpec, sys: control.StateSpace, source: str = "<design>") -> NominalDesign:
    """Compute the nominal gain K for a `NominalSpec` on the nominal ``sys``.

    Parameters
    ----------
    spec : NominalSpec
        Method and its data (C, k / poles / Q, R).
    sys : control.StateSpace
        The nominal linear model (A, B, C_e).
    source : str
        Design file name for error messages.
    """
    A, B = np.asarray(sys.A), np.asarray(sys.B)
    try:
        method = NOMINAL_METHODS[spec.method]
    except KeyError:
        raise DesignError(source, "nominal.method", f"unknown method {spec.method!r}") from None
    K = np.atleast_2d(method(spec, A, B, source))
    K = np.real_if_close(K).astype(float)
    acl = A - B @ K
    poles = np.linalg.eigvals(acl)
    poles = poles[np.lexsort((poles.imag, poles.real))]
    damping = -poles.real / np.abs(poles)
    cl = control.ss(acl, B, sys.C, sys.D)
    return NominalDesign(
        method=spec.method,
        K=K,
        poles=poles,
        damping=damping,
        beta0=0.0,
        beta1=float(np.linalg.norm(K)),
        closed_loop=cl,
    )
