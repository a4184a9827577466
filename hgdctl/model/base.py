"""What every plant gives the layers above: symbols, dimensions, pieces of its dynamics.

A plant is one CasADi SX expression xdot = f(x, u, d; p) with named runtime parameters
p (`hgdctl.core.symbolic.ParamSet`), a disturbance input d held per log interval (the
drive's transmission-error angle; possibly of size 0) and a regulated scalar output y(x)
(the drive's transmission error e). Its dimensions are read off its symbols: no layer
above types in a state or input count.

The pieces follow (15) of the paper: xdot = A x + B u + Delta A x + Delta B u + torques,
with (A, B) the controller's nominal model and "torques" the unmodelled nonlinear part.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from hgdctl.core.symbolic import ParamSet


@dataclass(frozen=True)
class PlantTerms:
    """The pieces of a plant's right-hand side, each an n-vector SX in (x, u, d, parameters)."""

    nominal: ca.SX
    """A x + B u (the nominal linear model)."""
    delta_a: ca.SX
    """Delta A x (mismatched uncertainty of the state matrix)."""
    delta_b: ca.SX
    """Delta B (n x m, multiplies u)."""
    torques: ca.SX
    """The nonlinear remainder (friction, backlash, stiffness) as accelerations."""
    xdot: ca.SX
    """The whole right-hand side."""


class PlantModel(ABC):
    """A plant for simulation, verification and export.

    Subclasses set, in ``__init__``: ``x`` (n x 1), ``u`` (m x 1), ``d`` (nd x 1) symbols,
    ``params`` (a `ParamSet` whose ``values`` are this plant's), ``terms`` (`PlantTerms`),
    and the nominal ``A`` (n x n), ``B`` (n x m) as arrays.
    """

    x: ca.SX
    u: ca.SX
    d: ca.SX
    params: ParamSet
    terms: PlantTerms
    A: np.ndarray
    B: np.ndarray
    #: Names of the states, inputs and output, with units (for plots, tables and C comments).
    state_names: tuple[str, ...] = ()
    state_units: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ("u",)
    output_name: str = "y"
    #: Indices of velocity states: set to 0 in part of the verification's sample points (sticking).
    velocity_states: tuple[int, ...] = ()
    #: Indices of the positions an encoder measures (`hgdctl.model.sensing`); ``velocity_states[i]`` is the
    #: derivative of ``measured_states[i]`` where both are given.
    measured_states: tuple[int, ...] = ()

    @property
    def n(self) -> int:
        """Number of states."""
        return int(self.x.numel())

    @property
    def m(self) -> int:
        """Number of inputs."""
        return int(self.u.numel())

    @property
    def nd(self) -> int:
        """Number of disturbance inputs held per log interval."""
        return int(self.d.numel())

    @abstractmethod
    def output(self, x: Any) -> Any:
        """The regulated output y(x) (SX in, SX out; the one definition of it)."""

    def output_function(self) -> ca.Function:
        """``y(x) -> output`` as a CasADi Function (map it over logged states)."""
        x = ca.SX.sym("x", self.n)
        return ca.Function("output", [x], [self.output(x)], ["x"], ["y"])

    def output_row(self) -> np.ndarray:
        """The output's gradient at x = 0, a 1 x n row (the C of the nominal StateSpace)."""
        x = ca.SX.sym("x", self.n)
        jac = ca.Function("jy", [x], [ca.jacobian(self.output(x), x)])
        return np.array(jac(np.zeros(self.n))).reshape(1, -1)

    def function(self) -> ca.Function:
        """Return ``f(x, u, d, p) -> xdot`` as a CasADi Function."""
        return ca.Function(
            "plant", [self.x, self.u, self.d, self.params.sym], [self.terms.xdot], ["x", "u", "d", "p"], ["xdot"]
        )

    def nominal_ss(self) -> Any:
        """Return the nominal model (A, B, y-row, 0) as a `control.StateSpace`."""
        import control

        names = self.state_names or tuple(f"x{i + 1}" for i in range(self.n))
        return control.ss(
            self.A,
            self.B,
            self.output_row(),
            0.0,
            inputs=list(self.input_names),
            outputs=[self.output_name],
            states=list(names),
        )

    def disturbance_sequence(self, n: int, period: float) -> np.ndarray:
        """The disturbance d per log interval, shape (n, nd) (default: zeros)."""
        return np.zeros((n, self.nd))

    def nonlinear_bound(self, limits: np.ndarray, radius: float, box: bool) -> tuple[float, str]:
        """A certified sup of ||torques|| over the region, and how it was obtained.

        ``limits`` are the largest |x_i| in the region, ``radius`` its largest ||x||; ``box``
        tells a box region from a ball. The default is exact when the plant has no
        nonlinear remainder; a plant with one must override this.
        """
        if all(self.terms.torques[i].is_zero() for i in range(self.n)):
            return 0.0, "exact: the plant has no nonlinear remainder"
        raise NotImplementedError(f"{type(self).__name__} has nonlinear torques but no nonlinear_bound")
