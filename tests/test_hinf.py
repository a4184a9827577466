"""u0 by H-infinity: the gain against an independent Riccati solution, the achieved norm, gamma_opt."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from hgdctl.app.cli import main
from hgdctl.config.build import build, nominal_spec
from hgdctl.config.design import load_design
from hgdctl.control.nominal import design_nominal
from hgdctl.control.spec import NominalSpec

DESIGNS = Path(__file__).resolve().parents[1] / "designs"
#: The gain from two formulations of the same Riccati equation (scaled and unscaled disturbance weight).
GAIN_RTOL = 1e-6
#: The achieved closed-loop norm may exceed gamma by rounding only.
NORM_RTOL = 1e-6
#: gamma_opt of the library's bisection against this test's own.
GAMMA_OPT_RTOL = 1e-3


def _hinf_norm(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> float:
    """||C (sI - A)^-1 B||_inf by bisection on the Hamiltonian's imaginary-axis eigenvalues (a second method)."""
    assert np.max(np.linalg.eigvals(A).real) < 0

    def above(g: float) -> bool:  # True when ||G|| < g
        H = np.block([[A, B @ B.T / g**2], [-C.T @ C, -A.T]])
        ev = np.linalg.eigvals(H)
        return not np.any(np.abs(ev.real) < 1e-9 * max(1.0, np.abs(ev).max()))

    lo, hi = 1e-12, 1.0
    while not above(hi):
        hi *= 2.0
    while hi - lo > 1e-9 * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if above(mid) else (mid, hi)
    return hi


def _feasible(A, B, Bw, Q, R, g) -> np.ndarray | None:
    """This test's own check of gamma: scipy's unscaled Riccati form, X >= 0 and a stable closed loop."""
    try:
        X = scipy.linalg.solve_continuous_are(
            A, np.hstack([B, Bw]), Q, scipy.linalg.block_diag(R, -(g**2) * np.eye(Bw.shape[1]))
        )
    except (np.linalg.LinAlgError, ValueError):
        return None
    if np.min(np.linalg.eigvalsh(0.5 * (X + X.T))) < -1e-8 * np.abs(X).max():
        return None
    acl = A + (Bw @ Bw.T / g**2 - B @ np.linalg.solve(R, B.T)) @ X
    return X if np.max(np.linalg.eigvals(acl).real) < 0 else None


CASES = {
    # A lightly damped 2-state example with disturbance on both states.
    "two_state": (
        np.array([[0.0, 1.0], [-4.0, -0.2]]),
        np.array([[0.0], [1.0]]),
        np.array([0.3, 1.0]),
        (2.0, 1.0),
        0.5,
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_hinf_gain_norm_and_gamma_opt_by_independent_methods(case: str) -> None:
    import control

    A, B, bw, q, r = CASES[case]
    Bw, Q, R = np.diag(bw), np.diag(q), np.array([[r]])
    nd = design_nominal(NominalSpec(method="hinf", Q=q, R=r, hinf_bw=tuple(bw)), control.ss(A, B, np.eye(2), 0))
    # gamma_opt: this test's own bisection on scipy's unscaled form.
    lo, hi = 1e-6, 1e6
    while hi / lo > 1 + 1e-6:
        mid = np.sqrt(lo * hi)
        lo, hi = (lo, mid) if _feasible(A, B, Bw, Q, R, mid) is not None else (mid, hi)
    assert nd.gamma_opt == pytest.approx(hi, rel=GAMMA_OPT_RTOL)
    assert nd.gamma == pytest.approx(1.01 * nd.gamma_opt, rel=1e-12)
    X = _feasible(A, B, Bw, Q, R, nd.gamma)
    assert X is not None
    assert np.allclose(nd.K, np.linalg.solve(R, B.T @ X), rtol=GAIN_RTOL)
    acl = A - B @ nd.K
    Cz = np.vstack([np.sqrt(Q), np.sqrt(R) @ nd.K])
    assert _hinf_norm(acl, Bw, Cz) <= nd.gamma * (1 + NORM_RTOL)


def test_drive_hinf_default_disturbance_directions_and_the_achieved_norm() -> None:
    d = load_design(DESIGNS / "drive-48v.toml", ['nominal.method="hinf"'])
    parts = build(d)
    spec = nominal_spec(d, parts.plant)
    A, B = parts.plant.A, parts.plant.B
    want = d.plant.uncertainty_scale * np.linalg.norm(A, axis=1) + d.plant.uncertainty_b_scale * np.abs(B).ravel()
    assert np.allclose(spec.hinf_bw, want, rtol=1e-15)
    nd = parts.nominal
    Q, R = np.diag(d.nominal.Q), np.array([[d.nominal.R]])
    Bw = np.diag(want)[:, want > 0]
    Cz = np.vstack([np.sqrt(Q), np.sqrt(R) @ nd.K])
    assert _hinf_norm(A - B @ nd.K, Bw, Cz) <= nd.gamma * (1 + NORM_RTOL)
    assert nd.gamma_opt < nd.gamma


def test_gamma_below_the_optimum_is_one_line_exit_2(capsys) -> None:
    rc = main(
        ["simulate", str(DESIGNS / "drive-48v.toml"), "--set", 'nominal.method="hinf"', "--set", "nominal.gamma=1.0"]
    )
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "nominal.gamma: 1 is below the optimum gamma_opt" in err
