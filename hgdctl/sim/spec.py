"""Settings of a closed-loop run (the ``[simulation]`` table of a design file)."""

from __future__ import annotations

from dataclasses import dataclass

#: Default of ``max_steps``: about 3.6 minutes of the compiled loop at the 4.6e6 RK4 steps/s measured
#: for the paper's drive (README, Simulation), a bound that a mistyped horizon or gain cannot pass silently.
MAX_STEPS = 1_000_000_000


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
    max_steps: int = MAX_STEPS
    """Most RK4 steps one run may take; a run estimated to need more is refused before it starts."""
