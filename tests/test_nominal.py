"""Nominal laws: mu-law eigenvalues, pole placement, and LQR against the Riccati equation."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from hgdctl.control.nominal import design_nominal, mu_gain
from hgdctl.control.spec import NominalSpec
from hgdctl.core.errors import DesignError
from hgdctl.model.plant import Plant
from hgdctl.model.spec import PlantSpec

#: Relative tolerance on the paper's printed eigenvalues (3-4 printed digits).
PRINTED_RTOL = 2e-3
#: Relative tolerance of pole placement / Riccati residuals (well-scaled by the norm).
SOLVE_RTOL = 1e-6


@pytest.fixture(scope="module")
def sys():
    return Plant(PlantSpec()).nominal_ss()


def test_mu_law_eigenvalues_match_the_paper(sys) -> None:
    nd = design_nominal(NominalSpec(), sys)
    expected = np.array([-2368, -143 - 5072j, -143 + 5072j, -5])
    expected = expected[np.lexsort((expected.imag, expected.real))]
    assert np.allclose(nd.poles, expected, rtol=PRINTED_RTOL, atol=1.0)
    # mu = C x decays at rate k: C (A - B K) = -k C.
    C = np.array([[221.07, 0.0833, -1.515, 1.0]])
    assert np.allclose(C @ (sys.A - sys.B @ nd.K), -5 * C, rtol=1e-9, atol=1e-6)
    assert nd.beta0 == 0.0 and nd.beta1 == pytest.approx(np.linalg.norm(nd.K))


def test_place_hits_requested_poles(sys) -> None:
    poles = np.array([-150 + 5000j, -150 - 5000j, -2400, -60])
    nd = design_nominal(NominalSpec(method="place", poles=tuple(poles.real), poles_im=tuple(poles.imag)), sys)
    want = poles[np.lexsort((poles.imag, poles.real))]
    assert np.allclose(nd.poles, want, rtol=SOLVE_RTOL)


def test_lqr_gain_solves_the_riccati_equation(sys) -> None:
    Q = np.diag([1e6, 1.0, 1e8, 1.0])
    R = np.array([[1e-6]])
    nd = design_nominal(NominalSpec(method="lqr", Q=tuple(np.diag(Q)), R=1e-6), sys)
    A, B = np.asarray(sys.A), np.asarray(sys.B)
    P = scipy.linalg.solve_continuous_are(A, B, Q, R)  # independent solver
    assert np.allclose(nd.K, np.linalg.solve(R, B.T @ P), rtol=SOLVE_RTOL)
    residual = A.T @ P + P @ A - P @ B @ np.linalg.solve(R, B.T @ P) + Q
    assert np.linalg.norm(residual) <= SOLVE_RTOL * np.linalg.norm(Q)
    assert np.all(nd.poles.real < 0)


def test_singular_cb_is_refused_naming_the_key(sys) -> None:
    with pytest.raises(DesignError, match=r"nominal\.C: C B = 0 is singular"):
        mu_gain(np.asarray(sys.A), np.asarray(sys.B), np.array([1.0, 0.0, 0.0, 0.0]), 5.0, "d.toml")
