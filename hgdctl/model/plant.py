"""[1] The nonlinear harmonic gear drive plant as one CasADi SX expression.

State x = [q_m, dq_m, q_l, dq_l] (rad, rad/s), input u (V), output the transmission
error e = q_m / r - q_l (rad). The dynamics are (13)-(14) with

- the linear part A x + B u of the chosen coefficient set (the nominal model);
- Karnopp friction (8)-(11) on each inertia, sliding branch -sgn(dq) f_c (the paper's
  sgn(q) is a typo) with a position-dependent Coulomb level;
- the spring torque T_s(theta_eff) of the linear or piecewise (catalog) stiffness,
  with theta_eff the torsion angle through the backlash model, minus the linear
  spring already in A (so linear stiffness + dead zone gives K_s * Delta e = T_ul);
- the mismatched uncertainty Delta A x + Delta B u in every row;
- an optional voltage limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import control
import numpy as np

from hgdctl.config.design import PlantSpec
from hgdctl.core.symbolic import ParamSet
from hgdctl.model import params as P

NX = 4


def held_uniform(rng: np.random.Generator, amplitude: float, n: int, hold: float) -> np.ndarray:
    """The random Delta phi model: n samples uniform in +-amplitude, each value held ``hold`` samples."""
    k = max(1, round(hold))
    return np.repeat(rng.uniform(-amplitude, amplitude, size=n // k + 1), k)[:n]


def deadzone(y: ca.SX, j: ca.SX) -> ca.SX:
    """Dead zone DZ_j(y): y - j above j, 0 inside the band, y + j below -j."""
    return ca.if_else(y > j, y - j, ca.if_else(y < -j, y + j, 0))


def backlash_angle(theta: ca.SX, dphi: ca.SX, j: ca.SX, model: str) -> ca.SX:
    """Torsion angle seen by the spring, theta + Delta e, for a backlash model (12).

    ``deadzone``: DZ_j(theta - dphi) (zero torque inside the gap); ``paper``: the literal
    (12) (Delta e = 0 inside the band); ``none``: theta.
    """
    if model == "deadzone":
        return deadzone(theta - dphi, j)
    if model == "paper":
        y = theta - dphi
        de = ca.if_else(y > j, -dphi - j, ca.if_else(y < -j, -dphi + j, 0))
        return theta + de
    if model == "none":
        return theta
    raise ValueError(f"unknown backlash model {model!r}")


def spring_torque(theta: ca.SX, k: ca.SX, t_break: ca.SX, model: str) -> ca.SX:
    """Spring torque T_s(theta) (N*m): ``linear`` K1 theta or the ``piecewise`` catalog curve.

    The catalog curve is odd, continuous, with slopes K1, K2, K3 and break torques
    T1, T2 at theta1 = T1/K1 and theta2 = theta1 + (T2 - T1)/K2.
    """
    if model == "linear":
        return k[0] * theta
    if model == "piecewise":
        th1 = t_break[0] / k[0]
        th2 = th1 + (t_break[1] - t_break[0]) / k[1]
        a = ca.fabs(theta)
        mag = ca.if_else(
            a <= th1, k[0] * a, ca.if_else(a <= th2, t_break[0] + k[1] * (a - th1), t_break[1] + k[2] * (a - th2))
        )
        return ca.sign(theta) * mag
    raise ValueError(f"unknown stiffness model {model!r}")


def karnopp(v: ca.SX, psi: ca.SX, f_c: ca.SX, static_ratio: ca.SX, v_stick: ca.SX) -> ca.SX:
    """Karnopp friction torque (10)-(11) on one inertia (N*m).

    Sticking (|v| < v_stick, |psi| <= f_s): -psi; breakaway: -sgn(psi) f_s; sliding:
    -sgn(v) f_c. ``psi`` is the net non-friction torque on the inertia.
    """
    f_s = static_ratio * f_c
    stuck = ca.if_else(ca.fabs(psi) <= f_s, -psi, -ca.sign(psi) * f_s)
    return ca.if_else(ca.fabs(v) < v_stick, stuck, -ca.sign(v) * f_c)


@dataclass(frozen=True)
class PlantTerms:
    """The pieces of the plant's right-hand side, each a 4-vector SX."""

    nominal: ca.SX
    """A x + B u (the nominal linear model), rad/s^2."""
    delta_a: ca.SX
    """Delta A x."""
    delta_b: ca.SX
    """Delta B (multiplies u)."""
    torques: ca.SX
    """Friction and spring-correction accelerations (backlash, piecewise stiffness)."""
    xdot: ca.SX
    """The whole right-hand side."""


class Plant:
    """The harmonic gear drive plant built from a `PlantSpec`.

    Parameters
    ----------
    spec : PlantSpec
        Coefficients, nonlinear models and uncertainty.

    Attributes
    ----------
    A, B : ndarray
        Nominal linear model (the controller's model).
    params : ParamSet
        Runtime parameters of the symbolic dynamics (``params.values`` are this spec's).
    """

    def __init__(self, spec: PlantSpec) -> None:
        self.spec = spec
        self.coefficients = P.coefficients(spec.coefficients)
        self.A, self.B = self.coefficients.matrices()
        self.r = P.GEAR_RATIO
        self.params = ps = ParamSet("plant")
        self._A = ps.add("A", self.A, sparse=True)
        self._B = ps.add("B", self.B, sparse=True)
        self._j_m = ps.add("J_m", P.J_M)
        self._j_l = ps.add("J_l", P.J_L)
        # Reciprocals: a multiplication costs a fraction of a division in the inner loop.
        self._inv_j_m = ps.add("inv_J_m", 1.0 / P.J_M)
        self._inv_j_l = ps.add("inv_J_l", 1.0 / P.J_L)
        self._k = ps.add("K_s", np.array(P.K_S))
        self._t_break = ps.add("T_break", np.array(P.T_BREAK))
        self._fm = ps.add("motor_friction", np.array(spec.motor_friction))
        self._fl = ps.add("load_friction", np.array(spec.load_friction))
        self._friction_scale = ps.add("friction_scale", 1.0 if spec.friction else 0.0)
        self._static_ratio = ps.add("static_ratio", spec.static_ratio)
        self._v_stick = ps.add("v_stick", spec.v_stick)
        self._j = ps.add("backlash_width", spec.backlash_width)
        self._da = ps.add("uncertainty_scale", spec.uncertainty_scale if spec.uncertainty else 0.0)
        self._db = ps.add("uncertainty_b_scale", spec.uncertainty_b_scale if spec.uncertainty else 0.0)
        self._rows = ps.add("uncertainty_rows", np.array(spec.uncertainty_rows))
        self._u_max = ps.add("u_max", spec.u_max)
        # The motor side sees the spring torque reflected through the gear in the
        # consistent variant only; the paper's structure applies it unscaled.
        self._motor_coupling = 1.0 / self.r if spec.coefficients == "consistent" else 1.0
        self.x = ca.SX.sym("x", NX)
        self.u = ca.SX.sym("u")
        self.dphi = ca.SX.sym("dphi")
        self.terms = self.build(self.x, self.u, self.dphi)

    def nominal_ss(self) -> control.StateSpace:
        """Return the nominal model as a `control.StateSpace` with output e (rad)."""
        c = np.array([[1.0 / self.r, 0.0, -1.0, 0.0]])
        return control.ss(self.A, self.B, c, 0.0, inputs=["u"], outputs=["e"], states=["q_m", "dq_m", "q_l", "dq_l"])

    def error(self, x: ca.SX | np.ndarray) -> ca.SX | np.ndarray:
        """Transmission error e = q_m / r - q_l (rad)."""
        return x[0] * (1.0 / self.r) - x[2]

    def saturate(self, u: ca.SX) -> ca.SX:
        """Voltage applied by the drive: u clipped to +-u_max when u_max > 0."""
        if self.spec.u_max == 0:
            return u
        return ca.fmin(self._u_max, ca.fmax(-self._u_max, u))

    def build(self, x: ca.SX, u: ca.SX, dphi: ca.SX) -> PlantTerms:
        """Return the plant's right-hand side and its pieces in the parameter symbols."""
        spec = self.spec
        A, B = self._A, self._B
        j_m, j_l, k, fm, fl = self._j_m, self._j_l, self._k, self._fm, self._fl
        ua = self.saturate(u)

        theta = x[0] * (1.0 / self.r) - x[2]
        theta_eff = backlash_angle(theta, dphi, self._j, spec.backlash)
        # Spring torque beyond the linear K1 * theta already contained in A.
        t_nl = spring_torque(theta_eff, k, self._t_break, spec.stiffness) - k[0] * theta

        ax = A @ x
        nominal = ax + B * ua
        delta_a = self._da * (self._rows * ax)
        delta_b = self._db * B
        no_fric = nominal + delta_a + delta_b * ua
        ijm, ijl = self._inv_j_m, self._inv_j_l
        acc_m = no_fric[1] - self._motor_coupling * t_nl * ijm
        acc_l = no_fric[3] + t_nl * ijl
        f_cm = self._friction_scale * (fm[0] * x[0] ** 2 + fm[1] * x[0] + fm[2])
        f_cl = self._friction_scale * (fl[0] * x[2] ** 2 + fl[1] * x[2] + fl[2])
        fric_m = karnopp(x[1], j_m * acc_m, f_cm, self._static_ratio, self._v_stick)
        fric_l = karnopp(x[3], j_l * acc_l, f_cl, self._static_ratio, self._v_stick)
        torques = ca.vertcat(0, (fric_m - self._motor_coupling * t_nl) * ijm, 0, (t_nl + fric_l) * ijl)
        xdot = nominal + delta_a + delta_b * ua + torques
        return PlantTerms(nominal=nominal, delta_a=delta_a, delta_b=delta_b, torques=torques, xdot=xdot)

    def function(self) -> ca.Function:
        """Return ``f(x, u, dphi, p) -> xdot`` as a CasADi Function."""
        return ca.Function(
            "plant",
            [self.x, self.u, self.dphi, self.params.sym],
            [self.terms.xdot],
            ["x", "u", "dphi", "p"],
            ["xdot"],
        )

    def dphi_sequence(self, n: int, period: float) -> np.ndarray:
        """Return the seeded random Delta phi held for ``dphi_hold``, sampled every ``period``.

        Uniform in +-dphi_amplitude, one new value per hold time (rad).
        """
        spec = self.spec
        if spec.dphi_amplitude == 0.0 or spec.backlash == "none":
            return np.zeros(n)
        return held_uniform(np.random.default_rng(spec.dphi_seed), spec.dphi_amplitude, n, spec.dphi_hold / period)
