"""``hgdctl simulate``: one closed loop, its metrics, optionally JSON and a plot."""

from __future__ import annotations

import argparse
from pathlib import Path

from hgdctl.app.options import add_design_arguments


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``simulate``."""
    p = sub.add_parser(
        "simulate",
        help="run one closed loop and print its metrics",
        description="Simulate DESIGN's closed loop (plant + controller) and print the regulation metrics.",
    )
    add_design_arguments(p)
    p.add_argument("--json", metavar="FILE", help="write the metrics (and their conventions) as JSON")
    p.add_argument("--plot", metavar="FILE", help="write e, u and s against time as PNG")
    p.add_argument("--dt", type=float, help="a fixed RK4 step (s): runs simulation.method = rk4 at this step")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Simulate, print the metrics table, write the requested files; exit 0 when the run is ok."""
    from hgdctl.config.build import simulate
    from hgdctl.config.design import load_design
    from hgdctl.core.output import atomic_write, json_text
    from hgdctl.sim.metrics import KEYS, conventions, format_table, metrics

    design = load_design(args.design, args.overrides)
    result = simulate(design, dt=args.dt)
    if result.time.size < 2:  # stopped at once: no metrics to score
        print(f"{design.name}: {result.status} at t = {result.time[-1]:g} s, {result.integration}")
        return 1
    m = metrics(result)
    print(f"{design.name}: {result.status}, {result.integration}, ts = {result.ts:g} s")
    print(format_table({design.name: m}, log_period=m.log_period))
    if args.json:
        payload = {k: getattr(m, k) for k in KEYS}
        payload.update(
            log_period=m.log_period,
            conventions=conventions(m.log_period, m.peaks),
            status=result.status,
            design=design.name,
            dt=result.dt,
            method=result.method,
            integration=result.integration,
        )
        if result.stats is not None:
            payload.update(
                accepted=result.stats.accepted, rejected=result.stats.rejected, min_step=result.stats.min_step
            )
        atomic_write(args.json, json_text(payload))
    if args.plot:
        from hgdctl.app.plotting import plot_run  # matplotlib only when a plot is asked for

        plot_run(result, Path(args.plot))
    return 0 if result.status == "ok" else 1
