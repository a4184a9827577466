"""The amplifier between the controller and the motor: a voltage limit and an armature-current limit.

Both the plant (what the motor receives) and the controller (which clamps its output as
firmware clamps the PWM duty) use this one definition. With the armature inductance
neglected (L = 0) the current is i = (u - K_b dq_m) / R, so |i| <= i_max is the voltage band
|u - K_b dq_m| <= R i_max; with L > 0 the current is a state and the amplifier's current loop
stops driving it further once |i| reaches i_max (di/dt <= 0 at the limit).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from hgdctl.core.symbolic import ParamSet


@dataclass(frozen=True)
class Amplifier:
    """Voltage and current limits of the drive's amplifier (0 = no such limit)."""

    u_max: float = 0.0
    """Voltage limit |u| <= u_max (V)."""
    i_max: float = 0.0
    """Armature-current limit |i| <= i_max (A)."""
    resistance: float = 1.0
    """Armature resistance R (ohm)."""
    k_b: float = 0.0
    """Back-EMF constant K_b (V*s/rad)."""
    velocity: int = 1
    """Index of the motor velocity dq_m in the state."""
    current: int | None = None
    """Index of the armature current in the state (None when L = 0)."""

    @property
    def limited(self) -> bool:
        """Whether any limit is set."""
        return self.u_max > 0 or self.i_max > 0

    def declare(self, ps: ParamSet, prefix: str = "") -> dict[str, ca.SX]:
        """Add the limits as runtime parameters of ``ps``; return their symbols."""
        syms: dict[str, ca.SX] = {}
        if self.u_max > 0:
            syms["u_max"] = ps.add(f"{prefix}u_max", self.u_max)
        if self.i_max > 0:
            syms["i_max"] = ps.add(f"{prefix}i_max", self.i_max)
            syms["R"] = ps.add(f"{prefix}amp_R", self.resistance)
            syms["k_b"] = ps.add(f"{prefix}amp_k_b", self.k_b)
        return syms

    def clamp(self, u: ca.SX, x: ca.SX, syms: dict[str, ca.SX]) -> ca.SX:
        """The voltage applied for a command u at state x (symbols from `declare`)."""
        out = u
        if "i_max" in syms:
            emf = syms["k_b"] * x[self.velocity]
            if self.current is None:
                band = syms["R"] * syms["i_max"]
                out = ca.fmin(emf + band, ca.fmax(emf - band, out))
            else:
                i = x[self.current]
                hold = syms["R"] * i + emf  # the voltage that keeps di/dt = 0
                out = ca.if_else(
                    i >= syms["i_max"], ca.fmin(out, hold), ca.if_else(i <= -syms["i_max"], ca.fmax(out, hold), out)
                )
        if "u_max" in syms:
            out = ca.fmin(syms["u_max"], ca.fmax(-syms["u_max"], out))
        return out
