"""Torsional stiffness of the flexspline: linear or the catalog's piecewise-linear curve."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca


def breaks(k: Any, t_break: Any) -> tuple[Any, Any]:
    """Torsion angles (rad) where the catalog curve changes slope: theta1 = T1/K1, theta2 = theta1 + (T2 - T1)/K2."""
    th1 = t_break[0] / k[0]
    return th1, th1 + (t_break[1] - t_break[0]) / k[1]


def _linear(theta: Any, k: Any, t_break: Any) -> Any:
    return k[0] * theta


def _piecewise(theta: Any, k: Any, t_break: Any) -> Any:
    th1, th2 = breaks(k, t_break)
    a = ca.fabs(theta)
    mag = ca.if_else(
        a <= th1, k[0] * a, ca.if_else(a <= th2, t_break[0] + k[1] * (a - th1), t_break[1] + k[2] * (a - th2))
    )
    return ca.sign(theta) * mag


#: Stiffness models by name: (theta, slopes K, break torques T) -> spring torque (N*m).
STIFFNESS_MODELS: dict[str, Callable[[Any, Any, Any], Any]] = {"linear": _linear, "piecewise": _piecewise}


def spring_torque(theta: Any, k: Any, t_break: Any, model: str) -> Any:
    """Spring torque T_s(theta) (N*m): ``linear`` K1 theta or the ``piecewise`` catalog curve (SX or DM).

    The catalog curve is odd, continuous, with slopes K1, K2, K3 and break torques
    T1, T2 at theta1 = T1/K1 and theta2 = theta1 + (T2 - T1)/K2 (`breaks`).
    """
    try:
        fn = STIFFNESS_MODELS[model]
    except KeyError:
        raise ValueError(f"unknown stiffness model {model!r}; use one of {', '.join(STIFFNESS_MODELS)}") from None
    return fn(theta, k, t_break)
