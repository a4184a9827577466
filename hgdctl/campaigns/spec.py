"""Settings of a Monte Carlo campaign (the ``[montecarlo]`` table of a design file)."""

from __future__ import annotations

from dataclasses import dataclass

#: Default seconds allowed to reach a Dask scheduler.
SCHEDULER_TIMEOUT = 10.0


@dataclass(frozen=True)
class MonteCarloSpec:
    """The uncertainty set of a Monte Carlo campaign."""

    uncertainty_scale: tuple[float, ...] = (0.0, 0.1)
    """Range [min, max] of the Delta A scale."""
    uncertainty_b_scale: tuple[float, ...] = (0.0, 0.05)
    """Range [min, max] of the Delta B scale."""
    friction_scale: tuple[float, ...] = (0.8, 1.2)
    """Range [min, max] of the friction level multiplier."""
    backlash_width: tuple[float, ...] = (0.0, 1e-3)
    """Range [min, max] of j (rad)."""
    dphi_amplitude: tuple[float, ...] = (0.0, 0.0)
    """Range [min, max] of the Delta phi amplitude (rad)."""
    row_scale: tuple[float, ...] = ()
    """Per-row ranges of the Delta A multipliers r_i, [min1, max1, ..., min4, max4]; empty:
    every row takes the same drawn ``uncertainty_scale`` (r_i = 1)."""
    x0_spread: tuple[float, ...] = ()
    """Half-width of a uniform spread around x0, per state; empty: no spread."""
    max_abs_u: float = 1e6
    """Limit on max|u| (V) counted in the summary."""
    max_settling_time: float = 0.2
    """Limit on the settling time (s) counted in the summary."""
