"""Karnopp friction (8)-(11) of the harmonic drive's inertias."""

from __future__ import annotations

import casadi as ca


def karnopp(v: ca.SX, psi: ca.SX, f_c: ca.SX, static_ratio: ca.SX, v_stick: ca.SX) -> ca.SX:
    """Karnopp friction torque (10)-(11) on one inertia (N*m).

    Sticking (|v| < v_stick, |psi| <= f_s): -psi; breakaway: -sgn(psi) f_s; sliding:
    -sgn(v) f_c (the paper's sgn(q) is a typo). ``psi`` is the net non-friction torque on
    the inertia. In every branch |friction| <= f_s = static_ratio * f_c.
    """
    f_s = static_ratio * f_c
    stuck = ca.if_else(ca.fabs(psi) <= f_s, -psi, -ca.sign(psi) * f_s)
    return ca.if_else(ca.fabs(v) < v_stick, stuck, -ca.sign(v) * f_c)


def coulomb_level(coef: ca.SX, q: ca.SX) -> ca.SX:
    """Position-dependent Coulomb level f_c(q) = s1 q^2 + s2 q + s3 (N*m), (52); coef = [s1, s2, s3]."""
    return coef[0] * q**2 + coef[1] * q + coef[2]
