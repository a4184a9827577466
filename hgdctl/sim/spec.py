"""Settings of a closed-loop run (the ``[simulation]`` table of a design file)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SimulationSpec:
    """The closed-loop run."""

    x0: tuple[float, ...] = (0.0, 0.0, 0.05, 0.0)
    """Initial state [q_m, dq_m, q_l, dq_l] (rad, rad/s)."""
    horizon: float = 0.2
    """Simulated time (s)."""
    dt: float = 0.0
    """RK4 step (s); 0 chooses it from the closed loop's largest Jacobian eigenvalue."""
    log_period: float = 1e-4
    """Logging period of the samples behind the sums in the metrics (s)."""
    ts: float = 0.0
    """Controller sampling period (s); 0 is the continuous-time controller."""
