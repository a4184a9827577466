"""Settings of the harmonic drive plant (the ``[plant]`` table of a design file)."""

from __future__ import annotations

from dataclasses import dataclass

from hgdctl.model.params import LOAD_FRICTION, STATIC_RATIO


@dataclass(frozen=True)
class PlantSpec:
    """The nonlinear harmonic gear drive plant."""

    coefficients: str = "paper"
    """Coefficient set of (13): ``paper`` (printed in (51)), ``physical`` (Table 1) or
    ``consistent`` (energy-consistent two-mass variant)."""
    stiffness: str = "linear"
    """``linear`` (T_s = K_s theta, K_s = 5.4e5 N*m/rad) or ``piecewise`` (catalog curve)."""
    backlash: str = "deadzone"
    """``deadzone`` (zero torque inside the gap), ``paper`` (literal (12)) or ``none``."""
    backlash_width: float = 5e-4
    """Half-width j of the dead zone (rad, an angle: the paper's "0.5 mm" has no radius)."""
    dphi_amplitude: float = 0.0
    """Amplitude of the random transmission-error angle Delta phi (rad)."""
    dphi_hold: float = 1e-3
    """Hold time of each random Delta phi value (s)."""
    dphi_seed: int = 0
    """Seed of the Delta phi sequence."""
    friction: bool = True
    """Karnopp friction (8)-(11) on both inertias."""
    motor_friction: tuple[float, ...] = LOAD_FRICTION
    """s1, s2, s3 of the motor-side Coulomb level (N*m); lost in the paper's text, the
    load-side polynomial (52) is the assumed default."""
    load_friction: tuple[float, ...] = LOAD_FRICTION
    """s1, s2, s3 of the load-side Coulomb level f_c(q) = s1 q^2 + s2 q + s3 (N*m), (52)."""
    static_ratio: float = STATIC_RATIO
    """f_s / f_c, (9)."""
    v_stick: float = 1e-6
    """Karnopp zero-velocity band (rad/s)."""
    uncertainty: bool = False
    """Mismatched uncertainty Delta A x + Delta B u in every row (Table 3 case)."""
    uncertainty_scale: float = 0.1
    """Delta A = uncertainty_scale * A."""
    uncertainty_b_scale: float = 0.05
    """Delta B = uncertainty_b_scale * B (0.05 * 148.188 = 7.4094, as printed in (51))."""
    uncertainty_rows: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)
    """Per-row multipliers r_i of Delta A: row i of Delta A is uncertainty_scale * r_i * A_i."""
    u_max: float = 0.0
    """Voltage limit |u| <= u_max (V); 0 means no limit (the paper)."""
