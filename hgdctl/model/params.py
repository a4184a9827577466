"""Table 1 parameters of the harmonic gear drive and the coefficient sets of (13)-(14).

Units: SI throughout (ohm, N*m/A, V*s/rad, kg*m^2, N*m/rad, N*m, rad).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

#: Table 1 of the paper.
R_ARMATURE = 5.6  # ohm
K_M = 0.517  # N*m/A
K_B = 0.517  # V*s/rad
J_M = 6.82e-4  # kg*m^2, wave generator (motor side)
J_L = 2.35e-2  # kg*m^2, flexspline (load side)
GEAR_RATIO = 80.0
#: Catalog torsional stiffness slopes (N*m/rad) and break torques (N*m).
K_S = (5.4e5, 8.8e5, 9.8e5)
T_BREAK = (235.0, 843.0)

#: Coefficients printed in (51) of the paper (the gains C were designed on these).
PAPER_COEFFICIENTS = {
    "phi21": 9.897e6,
    "phi22": 69.9855,
    "phi23": 7.918e8,
    "phi2u": 148.188,
    "phi41": 2.8723e5,
    "phi43": 2.297e7,
}

#: Load-side friction polynomial of (52), f_c(q) = s1 q^2 + s2 q + s3 (N*m).
LOAD_FRICTION = (1.5738e-6, -3.7901e-4, 0.0720)
STATIC_RATIO = 1.0388  # f_s = 1.0388 f_c, (9)


@dataclass(frozen=True)
class Coefficients:
    """Coefficients phi of the linear part of (13)-(14).

    Attributes
    ----------
    phi21, phi23 : float
        Spring coupling on the motor side (1/s^2).
    phi22 : float
        Back-EMF damping (1/s).
    phi2u : float
        Input gain (rad/(V*s^2)).
    phi41, phi43 : float
        Spring coupling on the load side (1/s^2).
    """

    phi21: float
    phi22: float
    phi23: float
    phi2u: float
    phi41: float
    phi43: float

    def matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the nominal (A, B) of (13) without the nonlinear torques."""
        a = np.array(
            [
                [0.0, 1.0, 0.0, 0.0],
                [-self.phi21, -self.phi22, self.phi23, 0.0],
                [0.0, 0.0, 0.0, 1.0],
                [self.phi41, 0.0, -self.phi43, 0.0],
            ]
        )
        b = np.array([[0.0], [self.phi2u], [0.0], [0.0]])
        return a, b


def physical_coefficients(
    r: float = GEAR_RATIO,
    k_s: float = K_S[0],
    j_m: float = J_M,
    j_l: float = J_L,
    k_m: float = K_M,
    k_b: float = K_B,
    resistance: float = R_ARMATURE,
) -> Coefficients:
    """Return the coefficients (14) computed from Table 1 (the paper's structure)."""
    return Coefficients(
        phi21=k_s / (r * j_m),
        phi22=k_m * k_b / (j_m * resistance),
        phi23=k_s / j_m,
        phi2u=k_m / (j_m * resistance),
        phi41=k_s / (r * j_l),
        phi43=k_s / j_l,
    )


def consistent_coefficients(
    r: float = GEAR_RATIO,
    k_s: float = K_S[0],
    j_m: float = J_M,
    j_l: float = J_L,
    k_m: float = K_M,
    k_b: float = K_B,
    resistance: float = R_ARMATURE,
) -> Coefficients:
    """Return an energy-consistent two-mass variant: the motor side sees K_s/r^2 and K_s/r."""
    return Coefficients(
        phi21=k_s / (r * r * j_m),
        phi22=k_m * k_b / (j_m * resistance),
        phi23=k_s / (r * j_m),
        phi2u=k_m / (j_m * resistance),
        phi41=k_s / (r * j_l),
        phi43=k_s / j_l,
    )


def _paper(**_drive_data: float) -> Coefficients:
    return Coefficients(**PAPER_COEFFICIENTS)


#: Coefficient sets of (13) by name: each takes the drive data (r, k_s, j_m, j_l, k_m, k_b, resistance)
#: as keywords; ``paper`` ignores them (the printed (51)).
COEFFICIENT_SETS: dict[str, Callable[..., Coefficients]] = {
    "paper": _paper,
    "physical": physical_coefficients,
    "consistent": consistent_coefficients,
}


def coefficients(name: str, **drive_data: float) -> Coefficients:
    """Return a named coefficient set: ``paper``, ``physical`` or ``consistent`` (see `COEFFICIENT_SETS`),
    of Table 1's drive or of the given drive data."""
    try:
        fn = COEFFICIENT_SETS[name]
    except KeyError:
        raise ValueError(f"unknown coefficient set {name!r}; use one of {', '.join(COEFFICIENT_SETS)}") from None
    return fn(**drive_data)


def matrices_with_current(
    c: Coefficients, k_m: float, j_m: float, k_b: float, resistance: float, inductance: float
) -> tuple[np.ndarray, np.ndarray]:
    """Return (A, B) of the five-state drive [q_m, dq_m, q_l, dq_l, i] with armature inductance L > 0.

    The motor torque is K_m i and L di/dt = u - R i - K_b dq_m; eliminating i as L -> 0 gives back
    (13): phi22 = K_m K_b / (J_m R) and phi2u = K_m / (J_m R).
    """
    a4, _ = c.matrices()
    a = np.zeros((5, 5))
    a[:4, :4] = a4
    a[1, 1] = 0.0  # the back-EMF damping is now in the current equation
    a[1, 4] = k_m / j_m
    a[4, 1] = -k_b / inductance
    a[4, 4] = -resistance / inductance
    b = np.zeros((5, 1))
    b[4, 0] = 1.0 / inductance
    return a, b


def phi2u_discrepancy() -> float:
    """Return the relative difference of the paper's phi2u from the Table 1 value."""
    return PAPER_COEFFICIENTS["phi2u"] / physical_coefficients().phi2u - 1.0
