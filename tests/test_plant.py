"""Plant: coefficient sets and the nonlinear pieces, against hand-computed answers."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from hgdctl.model import params as P
from hgdctl.model.plant import Plant, backlash_angle, karnopp, spring_torque
from hgdctl.model.spec import PlantSpec

#: Relative tolerance on closed-form coefficient formulas (exact arithmetic otherwise).
FORMULA_RTOL = 1e-12


def _last_digit(printed: float) -> float:
    """One unit of the last printed digit of a number as typed in (51)."""
    text = f"{printed:.6e}".split("e")
    mant = text[0].rstrip("0")
    decimals = len(mant.split(".")[1]) if "." in mant else 0
    return 10.0 ** (int(text[1]) - decimals)


def test_physical_coefficients_follow_table1_formulas() -> None:
    c = P.physical_coefficients()
    assert c.phi21 == pytest.approx(5.4e5 / (80 * 6.82e-4), rel=FORMULA_RTOL)
    assert c.phi22 == pytest.approx(0.517 * 0.517 / (6.82e-4 * 5.6), rel=FORMULA_RTOL)
    assert c.phi23 == pytest.approx(5.4e5 / 6.82e-4, rel=FORMULA_RTOL)
    assert c.phi2u == pytest.approx(0.517 / (6.82e-4 * 5.6), rel=FORMULA_RTOL)
    assert c.phi41 == pytest.approx(5.4e5 / (80 * 2.35e-2), rel=FORMULA_RTOL)
    assert c.phi43 == pytest.approx(5.4e5 / 2.35e-2, rel=FORMULA_RTOL)


def test_paper_coefficients_match_table1_to_printed_digits_except_phi2u() -> None:
    paper, phys = P.coefficients("paper"), P.physical_coefficients()
    for name in ("phi21", "phi22", "phi23", "phi41", "phi43"):
        printed = getattr(paper, name)
        # (51) truncates as often as it rounds: within one unit of its last printed digit.
        assert abs(getattr(phys, name) - printed) <= _last_digit(printed), name
    assert abs(phys.phi2u - paper.phi2u) > 10 * _last_digit(paper.phi2u)
    assert P.phi2u_discrepancy() == pytest.approx(148.188 / 135.3686636 - 1, rel=1e-6)
    assert 0.094 < P.phi2u_discrepancy() < 0.095


def test_paper_open_loop_has_the_unstable_real_mode() -> None:
    A, _ = P.coefficients("paper").matrices()
    eig = np.linalg.eigvals(A)
    real = eig[np.abs(eig.imag) < 1e-6].real
    assert real.max() == pytest.approx(34.5, abs=0.1)
    assert np.abs(eig.imag).max() == pytest.approx(5733, rel=1e-3)


def _f(expr_fn, *names):
    syms = [ca.SX.sym(n) for n in names]
    return ca.Function("f", syms, [expr_fn(*syms)])


def test_piecewise_stiffness_is_continuous_with_catalog_slopes() -> None:
    k, tb = ca.DM(P.K_S), ca.DM(P.T_BREAK)
    f = _f(lambda th: spring_torque(th, k, tb, "piecewise"), "th")
    th1 = P.T_BREAK[0] / P.K_S[0]
    th2 = th1 + (P.T_BREAK[1] - P.T_BREAK[0]) / P.K_S[1]
    d = 1e-9
    for th, t_break in ((th1, P.T_BREAK[0]), (th2, P.T_BREAK[1])):
        assert float(f(th)) == pytest.approx(t_break, rel=1e-12)
        # no jump: the difference across the break is bounded by the slopes times the offset
        assert abs(float(f(th + d)) - float(f(th - d))) <= 2 * d * max(P.K_S) * (1 + 1e-6)
        assert float(f(-th)) == pytest.approx(-t_break, rel=1e-12)
    h = 1e-7
    for th, slope in ((0.5 * th1, P.K_S[0]), (0.5 * (th1 + th2), P.K_S[1]), (2 * th2, P.K_S[2])):
        assert (float(f(th + h)) - float(f(th - h))) / (2 * h) == pytest.approx(slope, rel=1e-6)


def test_deadzone_gives_zero_spring_torque_inside_the_gap() -> None:
    j = 5e-4
    f = _f(lambda th, dp: backlash_angle(th, dp, ca.DM(j), "deadzone"), "th", "dp")
    for th in np.linspace(-0.99 * j, 0.99 * j, 7):
        assert float(f(th, 0.0)) == 0.0
    assert float(f(3 * j, 0.0)) == pytest.approx(2 * j, rel=1e-12)
    assert float(f(-3 * j, 0.0)) == pytest.approx(-2 * j, rel=1e-12)
    assert float(f(j + 0.2e-4, 1e-4)) == 0.0  # shifted by Delta phi
    paper = _f(lambda th, dp: backlash_angle(th, dp, ca.DM(j), "paper"), "th", "dp")
    assert float(paper(0.2 * j, 0.0)) == pytest.approx(0.2 * j)  # literal (12): Delta e = 0 inside


def test_karnopp_holds_inside_static_level_and_slides_with_velocity_sign() -> None:
    f = _f(lambda v, psi, fc: karnopp(v, psi, fc, ca.DM(1.0388), ca.DM(1e-6)), "v", "psi", "fc")
    fc = 0.072
    fs = 1.0388 * fc
    assert float(f(0.0, 0.9 * fs, fc)) == pytest.approx(-0.9 * fs)  # sticking: cancels psi
    assert float(f(5e-7, -0.5 * fs, fc)) == pytest.approx(0.5 * fs)
    assert float(f(0.0, 2 * fs, fc)) == pytest.approx(-fs)  # breakaway
    assert float(f(0.0, -2 * fs, fc)) == pytest.approx(fs)
    assert float(f(1e-3, 5 * fs, fc)) == pytest.approx(-fc)  # sliding: -sgn(v) f_c, not sgn(q)
    assert float(f(-1e-3, 5 * fs, fc)) == pytest.approx(fc)


def test_sticking_inertia_has_zero_acceleration() -> None:
    plant = Plant(PlantSpec(backlash="none"))
    f = plant.function()
    # At rest with zero torsion the load is stuck: its friction cancels everything else.
    xdot = np.array(f([0.0, 0.0, 0.0, 0.0], 0.0, 0.0, plant.params.values)).ravel()
    assert xdot[3] == 0.0
    assert xdot[1] == 0.0


def test_plant_rhs_matches_hand_computation_at_x0() -> None:
    spec = PlantSpec(uncertainty=True)
    plant = Plant(spec)
    x0 = np.array([0.0, 0.0, 0.05, 0.0])
    xdot = np.array(plant.function()(x0, 0.0, 0.0, plant.params.values)).ravel()
    A = plant.A
    t_nl = P.K_S[0] * spec.backlash_width  # dead zone: spring sees theta + j for theta = -0.05
    f_c = np.polyval(P.LOAD_FRICTION, 0.0)  # motor at q_m = 0
    f_s = P.STATIC_RATIO * f_c
    acc2 = 1.1 * (A @ x0)[1] - t_nl / P.J_M
    acc2 -= np.sign(acc2) * f_s / P.J_M  # breakaway friction opposes the drive torque
    f_cl = np.polyval(P.LOAD_FRICTION, 0.05)
    acc4 = 1.1 * (A @ x0)[3] + t_nl / P.J_L
    acc4 -= np.sign(acc4) * P.STATIC_RATIO * f_cl / P.J_L
    assert xdot[1] == pytest.approx(acc2, rel=1e-12)
    assert xdot[3] == pytest.approx(acc4, rel=1e-12)
    assert math.isclose(xdot[0], 0.0) and math.isclose(xdot[2], 0.0)


def test_per_row_delta_a_multiplies_each_row() -> None:
    rows = np.array([0.0, 2.0, 0.5, -1.0])
    plant = Plant(PlantSpec(uncertainty=True, uncertainty_rows=tuple(rows), friction=False, backlash="none"))
    x = np.array([0.1, 20.0, 0.05, -3.0])
    xdot = np.array(plant.function()(x, 0.0, 0.0, plant.params.values)).ravel()
    expected = plant.A @ x + 0.1 * rows * (plant.A @ x)
    assert np.allclose(xdot, expected, rtol=1e-12)
